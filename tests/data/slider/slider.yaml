name: slider
description: a linear axis normal to a wall, a roll joint about it, one elastic link hanging down (a test arm)
gravity: [0.0, 0.0, -9.81]
base:
  rotation: {axis: [0, 1, 0], angle_deg: 90}   # the link frame's x down, its z along the wall normal x
chain:
  - {type: joint, name: x1, kind: prismatic, axis: [0, 0, 1], drive_inertia: 2.0, limits: {lower: -0.3, upper: 0.3}}
  - {type: joint, name: theta2, axis: [0, 0, 1], drive_inertia: 0.05}
  - type: elastic_link
    name: link3
    length: 0.5
    elastic_length: 0.4
    EI: 60.0
    tip_mass: 0.5
    deflections: [dy3, dz3]
  - {type: offset, translation: [0.0, 0.0, 0.1]}
end_effector:
  point: [0.0, 0.0, 0.0]
task:
  constraint: "x - 0.15"
  nominal_posture: {x1: 0.05, theta2: 0.0}
controller:
  period: 0.01
  law: simplified
  K_tp: 4.0
  K_ti: 0.0
  K_fp: 0.4
  K_fi: 0.0
  K_v: 0.0
  K_p: 0.0
  Lambda: {x1: 400.0, theta2: 20.0}
  singular_jacobian: 0.02
  singular_coupling: 0.01
