# ADAM, the precise plant: the arm of adam.yaml as the paper's ADAMS model checks the law
# on (Section 6: beam elements, the rods' mass), which `modelgen reproduce` runs the
# experiments against a second time with the controller made from adam.yaml (the lumped
# model), unchanged. Each elastic link is 5 Euler-Bernoulli beam elements (bending in both
# planes and torsion) of a solid steel rod, 13 mm (link 3) and 10 mm (link 5), with the rod's
# own mass, and stiffness-proportional structural damping; everything else (joints, tip masses,
# geometry, drives, task, controller) is adam.yaml's. Each link's interior nodes are reduced to
# the rod's two lowest clamped modes (modes: 2, Craig-Bampton; the tip node's coordinates kept):
# 17 coordinates instead of 53, the four lowest locked-joint frequencies within 2e-4 of a
# converged frame FEM and the experiments' figures of merit within 2e-4 of all 53 (see
# docs/arm-format.md); delete the two `modes` lines for every node. Values marked (assumed) are
# choices, not measured data.
name: adam_plant
field: beam                            # every elastic link in the beam field
description: ADAM left arm, precise plant (beam field, steel rods with mass, 5 elements per link, 2 clamped modes kept)
gravity: [-9.81, 0.0, 0.0]          # m/s^2, along -x (x is up)
base:
  rotation: {axis: [0, 1, 0], angle_deg: 180}   # link frame at zero angles (assumed)
chain:
  - {type: joint, name: theta1, axis: [0, 1, 0], drive_inertia: 0.1}    # about the wall normal; drive inertia (assumed)
  - {type: joint, name: theta2, axis: [0, 0, 1], drive_inertia: 0.1}    # shoulder pitch; drive inertia (assumed)
  - {type: joint, name: joint3, axis: [1, 0, 0], fixed_angle: 0.0}      # held at 0; roll axis (assumed)
  - type: elastic_link                  # link 3 (paper Table 1); rigid part proximal (assumed)
    name: link3
    length: 0.5
    elastic_length: 0.359
    EI: 288.1                           # N m^2, both bending directions (round section)
    GJ: 224.32                          # N m^2 (no twist coordinate in the reference model)
    tip_mass: 0.7                       # kg, point mass at the elbow (no rotary inertia)
    slope_coupling: true
    deflections: [dy3, dz3]
    density: 7850.0                     # kg/m^3, steel
    diameter: 0.013                     # m, 13 mm solid round rod (paper)
    elements: 5                         # beam elements, as the paper's ADAMS model
    modes: 2                            # the interior nodes' two lowest clamped modes kept
    damping_ratio: 0.02                 # of the link's own first mode (assumed)
  - {type: joint, name: theta4, axis: [0, 0, 1], drive_inertia: 0.05}   # elbow; drive inertia (assumed)
  - {type: joint, name: joint5, axis: [1, 0, 0], fixed_angle: 0.0}      # held at 0; roll axis (assumed)
  - type: elastic_link                  # link 5 (paper Table 1)
    name: link5
    length: 0.5
    elastic_length: 0.394
    EI: 100.8
    GJ: 78.54
    tip_mass: 0.5                       # kg, includes hand and wrist force sensor (assumed)
    slope_coupling: true
    deflections: [dy5, dz5]
    density: 7850.0                     # kg/m^3, steel
    diameter: 0.010                     # m, 10 mm solid round rod (paper)
    elements: 5                         # beam elements, as the paper's ADAMS model
    modes: 2                            # the interior nodes' two lowest clamped modes kept
    damping_ratio: 0.02                 # of the link's own first mode (assumed)
  - {type: joint, name: joint6, axis: [0, 0, 1], fixed_angle_deg: 90}   # held at pi/2 (paper)
  - {type: joint, name: joint7, axis: [1, 0, 0], fixed_angle: 0.0}      # held at 0; roll axis (assumed)
  - {type: offset, translation: [0.125, 0.0, 0.0]}                      # rigid massless hand (assumed)
end_effector:
  point: [0.0, 0.0, 0.0]               # the hand's end: where the contact force acts
task:
  constraint: "y - 0.375"              # the wall, paper Eq. (25); the arm is on the side y < 0.375
  nominal_posture_deg: {theta1: 0, theta2: 30, theta4: -30}   # forearm vertical, hand at the wall
controller:                            # paper Section 6 and the ADAM reference, section 5
  period: 0.01                         # s, sampling time
  law: simplified                      # Eq. (17)-(18); 'full' for Eq. (16)
  K_tp: 4.0                            # 1/s, position gain (4 I)
  K_ti: 0.0                            # 1/s^2
  K_fp: 0.4                            # dimensionless, force gain
  K_fi: 0.0                            # 1/s, force integral gain (raise it to remove the force offset)
  K_v: 0.0                             # 1/s, vibration suppression rate gain; 32 in experiment z-suppressed
  K_p: 0.0                             # 1/s^2, vibration suppression position gain
  Lambda: {theta1: 300.0, theta2: 300.0, theta4: 75.0}   # N m s/rad, servo velocity gains (assumed)
  singular_jacobian: 0.02              # m/rad, damping threshold of the j_theta inverse
  singular_coupling: 0.01              # kg m, damping threshold of the M21f pseudo-inverse
