# Experiments for arms/panda-flex.yaml (same format as adam-experiments.yaml): the Franka Panda
# with two elastic links, its hand against a vertical wall 0.45 m in front of the base
# (task.constraint of panda-flex.yaml, x - 0.45; the arm on the side x < 0.45). The
# decomposition leaves only panda_joint7 free (it turns the hand about the axis through the
# contact point) and every deflection constrained, so the force loop alone settles the
# deflections; there is no vibration-suppression experiment.
#
# The wall is a padded board (10 kN/m, as ADAM's); the drives are the velocity servos of the
# arm file's controller section (Lambda: each joint's rated effort at a velocity error of
# 2.5 % of its velocity limit).
#
# The law commands the hand's motion and force only. With seven joints the arm keeps a
# four-dimensional self-motion at a fixed hand position (three of it with joint 7 left out),
# which nothing but the servos' damping holds against gravity: it drifts slowly, by about
# 0.4 deg/s at panda_joint6 and less elsewhere, while the hand stays where the law puts it.
# That is why the controller section has K_fi > 0: without a force integral there is no rest
# state near these postures, and the report's static prediction says so.
arm: panda-flex.yaml

defaults:
  duration: 3.0
  period: 0.01
  settle: 0.0
  output_substeps: 5
  wall:                       # the plane: task.constraint of panda-flex.yaml (x - 0.45)
    stiffness: 10000.0
    friction: 0.2
    friction_band: 0.001
  drive:
    type: velocity_servo
    gains: {panda_joint1: 1600.0, panda_joint2: 1600.0, panda_joint3: 1600.0,
            panda_joint4: 1600.0, panda_joint5: 184.0, panda_joint6: 184.0,
            panda_joint7: 184.0}
  initial:                    # the task's nominal posture: elbow up, the hand pointing down
    joints_deg: {panda_joint1: 0.0, panda_joint2: -20.0, panda_joint3: 0.0,
                 panda_joint4: -120.0, panda_joint5: 0.0, panda_joint6: 100.0,
                 panda_joint7: 45.0}
    deflections: static
    contact: touch
  reference:
    force: {initial: 0.0, changes: []}
    position: {origin: start, initial: [0.0, 0.0, 0.0], changes: []}
  controller: {}

experiments:
  push:
    description: >-
      At rest touching the wall with zero force; at t = 0 the desired force steps to 15 N,
      p_d the start position.
    reference:
      force: {initial: 0.0, changes: [{time: 0.0, value: 15.0}]}

  along-wall:
    description: >-
      Settled in contact under the force loop (f_d = 15 N); at t = 0 p_d moves 0.05 m along
      the wall (+y, horizontal) in a 0.5 s ramp, the force held.
    settle: 2.0
    reference:
      force: {initial: 15.0, changes: []}
      position: {origin: start, initial: [0.0, 0.0, 0.0],
                 changes: [{time: 0.0, offset: [0.0, 0.05, 0.0], ramp: 0.5}]}
