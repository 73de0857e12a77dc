# The three ADAM experiments of "Vibration Suppression Control of Constrained Spatial Flexible
# Manipulators" (Sec. 6, Figs. 5-7), as data. Conventions and assumed values: the project's ADAM
# reference (section 4: drives and sensors, section 6: the experiments).
#
# Units are SI: m, s, N, N/m, N m s/rad; angles in degrees where a key ends in `_deg`.
# Time t = 0 is each experiment's start event; a `settle` phase runs before it.
#
# Each entry under `experiments:` is merged over `defaults:` (mappings merge key by key, lists
# and numbers replace), so a new experiment only states what differs. Keys:
#   description       free text
#   duration          [s] simulated time after the start event
#   period            [s] controller sample period (zero-order hold on the velocity command)
#   settle            [s] time before t = 0 under the reference's values for t < 0 (0: none)
#   output_substeps   state output this many times per sample (finer plots and figures of merit)
#   wall              stiffness [N/m], friction (Coulomb mu), friction_band [m/s]. The wall's
#                     plane is the arm file's task.constraint (ADAM: y - 0.375, the arm on the
#                     side y < 0.375); a wall may restate it as normal (3-vector) and offset [m]
#                     (the plane normal . p = offset, the arm on the side normal . p < offset),
#                     which must then describe the same plane and side
#   drive             type: velocity_servo (paper Eq. 11, gains: Lambda per joint [N m s/rad]),
#                     ideal (theta_dot = theta_dot_com) or free (no torque)
#   initial           joints_deg (or joints, in rad): the posture; deflections: static (under
#                     gravity at that posture) or a mapping of values; contact: touch (correct
#                     the joints by the least-norm change that puts the end-effector on the wall
#                     with zero force) or none (use the posture as given)
#   reference         force: desired contact force f_d [N]; position: desired end-effector
#                     position p_d = origin + offset, origin `start` (the end-effector position
#                     at the beginning of the simulation, settle phase included) or [x, y, z].
#                     Each is `initial` (value for t < first change) and `changes`, a list of
#                     {time [s], value (force) or offset (position), ramp [s] (0: a step)}.
#   controller        gain overrides over the arm file's `controller:` section
#                     (K_tp, K_ti, K_fp, K_fi, K_v, K_p: a number or a list per direction)
#
# `compare:` (top level) declares comparison plots of the deflections: a list of experiment
# names (one plot, `<a>-vs-<b>.png`), or a list of such lists; the report states how the RMS
# of each deflection changes from the first to the others.

arm: adam.yaml
compare: [z, z-suppressed]        # paper Figs. 6 and 7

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
