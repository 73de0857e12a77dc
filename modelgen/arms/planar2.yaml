# A planar two-link flexible arm pushing on a wall in its own plane: the case the paper's
# conclusion speaks of ("there exists no free motion subsystem for a constrained planar
# manipulator"). All numbers are illustrative, chosen for a small laboratory arm.
#
# Base frame: x horizontal toward the wall, y up, z out of the plane of motion.
name: planar2
description: planar two-link flexible arm against a vertical wall at x = 0.85 m
gravity: [0.0, -9.81, 0.0]
chain:
  - {type: joint, name: theta1, axis: [0, 0, 1], drive_inertia: 0.05}   # shoulder
  - type: elastic_link
    name: link1
    length: 0.5
    elastic_length: 0.4
    EI: 150.0                      # N m^2
    tip_mass: 0.8                  # kg, elbow drive and housing
    bending: [y]                   # in the plane of motion only
    deflections: [dy1]
  - {type: joint, name: theta2, axis: [0, 0, 1], drive_inertia: 0.03}   # elbow
  - type: elastic_link
    name: link2
    length: 0.4
    elastic_length: 0.35
    EI: 80.0
    tip_mass: 0.5                  # kg, wrist sensor and tool
    bending: [y]
    deflections: [dy2]
  - {type: offset, translation: [0.1, 0.0, 0.0]}                        # rigid tool
end_effector:
  point: [0.0, 0.0, 0.0]
task:
  constraint: "x - 0.85"
  nominal_posture_deg: {theta1: 30, theta2: -60}
controller:
  period: 0.01
  law: simplified
  K_tp: 4.0
  K_ti: 4.0                      # position integral: holds the tool against gravity
  K_fp: 2.0                      # stronger than ADAM: gravity droops this arm away from the wall
  K_fi: 8.0                      # force integral: settles at f_d
  Lambda: {theta1: 200.0, theta2: 100.0}
  singular_jacobian: 0.02
  singular_coupling: 0.01
