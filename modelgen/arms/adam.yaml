# ADAM (Aerospace Dual Arm Manipulator), left arm: 2 elastic links, 7 rotary joints, of which
# joints 1, 2 and 4 move and 3, 5, 6 and 7 are held (joint 6 at pi/2).
# Source: "Vibration Suppression Control of Constrained Spatial Flexible Manipulators", Table 1,
# with the frames, geometry and drive data that the paper leaves unstated fixed as in the
# project's ADAM reference. Values marked (assumed) are such choices, not measured data.
#
# Base frame: x up, y horizontal toward the wall (the wall normal), z along the wall.
# At zero joint angles the arm hangs straight down; every link frame then has x_i = -x,
# y_i = +y, z_i = -z, which is the base frame turned by 180 degrees about y.
name: adam
description: ADAM left arm, lumped-parameter model (paper Table 1 + assumed geometry)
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
sensors:                               # paper Section 6: root strain gauges, wrist force sensor
  estimator: kalman                    # the emitted estimator; 'static' for the paper's way
  rate_cutoff: 10.0                    # Hz, the static estimator's filtered difference (assumed)
  strain_gauges:                       # half bridges at the elastic parts' roots; fibre: the steel rods' radii (13 and 10 mm diameters, assumed)
    - {name: sg3y, link: link3, at: 0.0, direction: y, fibre: 0.0065, bridge_factor: 2.0, noise: 2.0e-6, range: 2.0e-3}  # noise (assumed)
    - {name: sg3z, link: link3, at: 0.0, direction: z, fibre: 0.0065, bridge_factor: 2.0, noise: 2.0e-6, range: 2.0e-3}  # noise (assumed)
    - {name: sg5y, link: link5, at: 0.0, direction: y, fibre: 0.005, bridge_factor: 2.0, noise: 2.0e-6, range: 2.0e-3}  # noise (assumed)
    - {name: sg5z, link: link5, at: 0.0, direction: z, fibre: 0.005, bridge_factor: 2.0, noise: 2.0e-6, range: 2.0e-3}  # noise (assumed)
  encoders:                            # at the joint side of the drives (assumed)
    - {joint: theta1, counts_per_turn: 65536}
    - {joint: theta2, counts_per_turn: 65536}
    - {joint: theta4, counts_per_turn: 65536}
  force: {axes: [x, y, z], noise: 0.05, cutoff: 20.0}   # N, Hz (assumed)
