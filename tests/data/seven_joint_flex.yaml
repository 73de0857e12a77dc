# A 7-joint arm with three elastic links finishing a vertical wall: the test case for
# controllers whose free subsystem is larger than 3 x 3 (emitted code solves the damped Gram
# matrix of M21f, here 4 x 4, by a fixed-size LDL^T).
#
# Base frame: x horizontal along the wall, y horizontal toward the wall, z up. The wall is
# the plane y = 0.45 m. Four shoulder-to-wrist joints turn about horizontal axes parallel to
# the wall normal (a planar 4R arm in the x-z plane, parallel to the wall): their axes are
# normal to the wall, so they are free (the contact force does not reach them). A short
# elastic tool arm points at the wall, then a three-joint wrist pushes the tool onto it.
# Free deflections: the in-plane bending of the two long links (dz1, dz2) and both bending
# directions of the tool arm (dy3, dz3), whose tip moves parallel to the wall.
#
# Links are aluminium tubes (E = 70 GPa, wall 2 mm): I = pi/64 (D^4 - d^4), no twist.
#   link1: D = 50 mm -> I = 8.70e-8 m^4, EI = 6090 N m^2
#   link2: D = 40 mm -> I = 4.32e-8 m^4, EI = 3020 N m^2
#   link3: D = 30 mm -> I = 1.73e-8 m^4, EI = 1210 N m^2
# Tip masses are the next joint's drive and housing; drive inertias are reflected rotor
# inertias of geared drives (rotors of 1e-6 to 1e-5 kg m^2 times reductions of 50 to 160,
# squared).
name: seven_flex
description: 7-joint wall-finishing arm with three elastic aluminium links
gravity: [0.0, 0.0, -9.81]
chain:
  - {type: joint, name: q1, axis: [0, 1, 0], drive_inertia: 0.25}   # shoulder
  - type: elastic_link
    name: link1
    length: 0.6
    elastic_length: 0.5
    EI: 6090.0
    tip_mass: 2.5                  # kg, elbow drive
    deflections: [dy1, dz1]
  - {type: joint, name: q2, axis: [0, 1, 0], drive_inertia: 0.15}   # elbow
  - type: elastic_link
    name: link2
    length: 0.5
    elastic_length: 0.4
    EI: 3020.0
    tip_mass: 1.5                  # kg, forearm drive
    deflections: [dy2, dz2]
  - {type: joint, name: q3, axis: [0, 1, 0], drive_inertia: 0.05}   # forearm
  - {type: offset, translation: [0.12, 0.0, 0.0]}
  - {type: point_mass, name: housing4, mass: 0.8}
  - {type: joint, name: q4, axis: [0, 1, 0], drive_inertia: 0.04}   # tool-arm turn
  # the tool arm points at the wall: its frame's x axis along the base's y
  - {type: offset, rotation: {axis: [0, 0, 1], angle_deg: 90}}
  - type: elastic_link
    name: link3
    length: 0.3
    elastic_length: 0.25
    EI: 1210.0
    tip_mass: 1.0                  # kg, the wrist
    # the short tool arm passes its tip's translation to the wrist, not its slope (the
    # lumped model's choice for a short, stiffly flanged end piece)
    slope_coupling: false
    deflections: [dy3, dz3]
  - {type: joint, name: q5, axis: [0, 0, 1], drive_inertia: 0.02}   # wrist yaw
  - {type: offset, translation: [0.12, 0.0, 0.0]}
  - {type: joint, name: q6, axis: [0, 1, 0], drive_inertia: 0.01}   # wrist pitch
  - {type: offset, translation: [0.08, 0.0, 0.0]}
  - {type: joint, name: q7, axis: [0, 0, 1], drive_inertia: 0.005}  # tool yaw
  - {type: offset, translation: [0.06, 0.0, 0.0]}
  - {type: point_mass, name: tool, mass: 0.4}                       # grinder head
end_effector:
  point: [0.0, 0.0, 0.0]
task:
  constraint: "y - 0.45"
  nominal_posture_deg: {q1: -30, q2: 50, q3: 20, q4: -40, q5: 30, q6: 20, q7: 0}
  decomposition: {range_deg: 15, samples: 60}
controller:
  period: 0.005
  K_tp: 4.0
  K_ti: 1.0
  K_fp: 0.3
  K_fi: 1.0
  K_v: 20.0
  K_p: 1.0
  Lambda: {q1: 400.0, q2: 300.0, q3: 150.0, q4: 100.0, q5: 60.0, q6: 40.0, q7: 20.0}
  singular_jacobian: 0.02
  # kg m: the pseudo-inverse of M21f is damped where its couplings fall below about 1 % of
  # the largest (12 kg m at the nominal posture)
  singular_coupling: 0.1
