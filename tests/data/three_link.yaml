# A three-joint spatial arm written from docs/arm-format.md, as a new user would: a waist about
# the vertical, a shoulder and an elbow about horizontal axes, two elastic links (the forearm
# stiffer vertically than sideways) and a tool at the hand. z is up.
name: three_link
description: 3-joint arm on a pedestal, two elastic links and a tool
gravity: [0, 0, -9.81]
base:
  translation: [0, 0, 0.6]
chain:
  - {type: joint, name: theta1, axis: [0, 0, 1], drive_inertia: 0.08}   # waist, vertical
  - {type: offset, translation: [0.05, 0.0, 0.1]}                       # shoulder off the waist axis
  - {type: joint, name: theta2, axis: [0, 1, 0], drive_inertia: 0.08}   # shoulder
  - {type: joint, name: roll2, axis: [1, 0, 0], fixed_angle: 0.0}       # held
  - type: elastic_link
    name: link2
    length: 0.45
    elastic_length: 0.35
    EI: 150.0
    tip_mass: 0.6
    deflections: [dy2, dz2]
  - {type: joint, name: theta3, axis: [0, 1, 0], drive_inertia: 0.03}   # elbow
  - type: elastic_link
    name: link3
    length: 0.4
    elastic_length: 0.3
    EI: {y: 60.0, z: 80.0}
    tip_mass: 0.3
    deflections: [dy3, dz3]
  - {type: offset, translation: [0.08, 0, 0], rotation: {axis: [0, 0, 1], angle_deg: 90}}
  - {type: point_mass, name: tool, mass: 0.15, position: [0.02, 0, 0]}
end_effector:
  point: [0.02, 0, 0]
