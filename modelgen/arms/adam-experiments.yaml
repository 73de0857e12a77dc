# The three ADAM experiments of "Vibration Suppression Control of Constrained Spatial Flexible
# Manipulators" (Sec. 6, Figs. 5-7), as data. Conventions and assumed values: the project's ADAM
# reference (section 4: drives and sensors, section 6: the experiments).
#
# Units are SI: m, s, N, N/m, N m s/rad; angles in degrees where a key ends in `_deg`.
# Time t = 0 is each experiment's start event; a `settle` phase runs before it.
#
# The format, every key with its unit and default: docs/experiments-format.md. In short: each
# entry under `experiments:` is merged over `defaults:` (mappings merge key by key, lists and
# numbers replace); the wall's plane is the arm file's task.constraint (ADAM: y - 0.375);
# `merit:` may set the windows of the figures of merit (default: 0-0.5, 0.5-1 s and the last
# second, settled over the last second); `compare:` declares comparison plots.

arm: adam.yaml
compare:
  - [z, z-suppressed]             # paper Figs. 6 and 7
  - [z, z-suppressed, z-suppressed-sensed, z-suppressed-static]   # full state against the sensors

defaults:
  duration: 3.0
  period: 0.01
  settle: 0.0
  output_substeps: 5
  wall:                       # the plane: task.constraint of adam.yaml
    stiffness: 10000.0
    friction: 0.2
    friction_band: 0.001
  drive:
    type: velocity_servo
    gains: {theta1: 300.0, theta2: 300.0, theta4: 75.0}   # Lambda (assumed)
  initial:
    joints_deg: {theta1: 0.0, theta2: 30.0, theta4: -30.0}
    deflections: static
    contact: touch
  reference:
    force: {initial: 0.0, changes: []}
    position: {origin: start, initial: [0.0, 0.0, 0.0], changes: []}
  controller: {}

experiments:
  y:
    description: >-
      Force regulation without vibration suppression (paper Fig. 5): at rest touching the
      wall with zero force; at t = 0 the desired force steps to 10 N, p_d the start position.
    reference:
      force: {initial: 0.0, changes: [{time: 0.0, value: 10.0}]}
    controller: {K_v: 0.0}

  z:
    description: >-
      Motion along the wall without suppression (paper Fig. 6): settled in contact under the
      force loop (f_d = 10 N); at t = 0 p_d steps 0.1 m along +z.
    settle: 3.0
    reference:
      force: {initial: 10.0, changes: []}
      position: {origin: start, initial: [0.0, 0.0, 0.0],
                 changes: [{time: 0.0, offset: [0.0, 0.0, 0.1]}]}
    controller: {K_v: 0.0}

  z-suppressed:
    description: >-
      The same motion with vibration suppression on the free subsystem (paper Fig. 7),
      K_v = 32 I.
    settle: 3.0
    reference:
      force: {initial: 10.0, changes: []}
      position: {origin: start, initial: [0.0, 0.0, 0.0],
                 changes: [{time: 0.0, offset: [0.0, 0.0, 0.1]}]}
    controller: {K_v: 32.0}

  z-suppressed-sensed:
    description: >-
      z-suppressed with the controller fed by ADAM's sensors (adam.yaml, sensors: root strain
      gauges on links 3 and 5, encoders, the wrist force sensor; noise assumed) through the
      Kalman estimator.
    settle: 3.0
    reference:
      force: {initial: 10.0, changes: []}
      position: {origin: start, initial: [0.0, 0.0, 0.0],
                 changes: [{time: 0.0, offset: [0.0, 0.0, 0.1]}]}
    controller: {K_v: 32.0}
    sensors: {estimator: kalman, noise: 1.0}

  z-suppressed-static:
    description: >-
      The same with the paper's static estimator (the deflections from the static strain
      relation, rates by a filtered difference).
    settle: 3.0
    reference:
      force: {initial: 10.0, changes: []}
      position: {origin: start, initial: [0.0, 0.0, 0.0],
                 changes: [{time: 0.0, offset: [0.0, 0.0, 0.1]}]}
    controller: {K_v: 32.0}
    sensors: {estimator: static, noise: 1.0}
