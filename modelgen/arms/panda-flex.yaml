# The Franka Emika Panda with two elastic links (aluminium tubes, see urdf/panda.flex.yaml)
# pushing on a wall in front of it. The description was made from the shipped URDF with
#   modelgen import-urdf urdf/panda.urdf --tip panda_link8 --flex urdf/panda.flex.yaml \
#       -o panda-flex.yaml
# (run in this folder); the task section at the end was added by hand.
# Arm description written by modelgen.urdf (see docs/arm-format.md).
# note: panda_link8 carries the links past the tip (panda_hand, panda_hand_tcp, panda_leftfinger, panda_rightfinger) at their neutral position, joints panda_finger_joint1, panda_finger_joint2 locked at 0
name: panda
description: 'imported from the URDF panda.urdf (robot ''panda'', chain ''panda_link0'' to ''panda_link8'') with the flex file panda.flex.yaml'
gravity: [0.0, 0.0, -9.81]
chain:
  - {type: body, name: panda_link0, mass: 0.629769, com: [-0.041018, -0.00014, 0.049974], inertia: [0.00315, 0.00388, 0.004285, 8.2904e-07, 0.00015, 8.2299e-06]}
  - {type: offset, translation: [0.0, 0.0, 0.333]}
  - {type: joint, name: panda_joint1, axis: [0.0, 0.0, 1.0], limits: {lower: -2.8973, upper: 2.8973, velocity: 2.175, effort: 87.0}, damping: 0.003}
  - {type: body, name: panda_link1, mass: 4.970684, com: [0.003875, 0.002081, -0.04762], inertia: [0.70337, 0.70661, 0.009117, -0.000139, 0.006772, 0.019169]}
  - {type: offset, rotation: {axis: [-1.0, 0.0, 0.0], angle: 1.57079632679}}
  - {type: joint, name: panda_joint2, axis: [0.0, 0.0, 1.0], limits: {lower: -1.7628, upper: 1.7628, velocity: 2.175, effort: 87.0}, damping: 0.003}
  - {type: body, name: panda_link2_rigid, mass: 0.646926, com: [-0.003141, -0.02872, 0.003495], inertia: [0.007962, 0.02811, 0.025995, -0.003925, 0.010254, 0.000704]}
  - {type: offset, rotation: {axis: [0.0, 0.0, -1.0], angle: 1.57079632679}}
  - {type: elastic_link, name: panda_link2, length: 0.316, elastic_length: 0.25, EI: 2357.0, GJ: 1751.0, tip_mass: 0.0, deflections: [dy_link2, dz_link2]}
  - {type: offset, rotation: {axis: [0.57735026919, 0.57735026919, 0.57735026919], angle: 2.09439510239}}
  - {type: joint, name: panda_joint3, axis: [0.0, 0.0, 1.0], limits: {lower: -2.8973, upper: 2.8973, velocity: 2.175, effort: 87.0}, damping: 0.003}
  - {type: body, name: panda_link3, mass: 3.228604, com: [0.027518, 0.039252, -0.066502], inertia: [0.037242, 0.036155, 0.01083, -0.004761, -0.011396, -0.012805]}
  - {type: offset, translation: [0.0825, 0.0, 0.0], rotation: {axis: [1.0, 0.0, 0.0], angle: 1.57079632679}}
  - {type: joint, name: panda_joint4, axis: [0.0, 0.0, 1.0], limits: {lower: -3.0718, upper: -0.0698, velocity: 2.175, effort: 87.0}, damping: 0.003}
  - {type: body, name: panda_link4_rigid, mass: 3.587895, com: [-0.05317, 0.104419, 0.027454], inertia: [0.025853, 0.019552, 0.028323, 0.007796, -0.001332, 0.008641]}
  - {type: offset, rotation: {axis: [0.0, 0.0, 1.0], angle: 1.78242313556}}
  - {type: elastic_link, name: panda_link4, length: 0.392762332715, elastic_length: 0.3, EI: 2357.0, GJ: 1751.0, tip_mass: 0.0, deflections: [dy_link4, dz_link4]}
  - {type: offset, rotation: {axis: [-0.496070802118, 0.613968142205, -0.613968142205], angle: 2.22059402765}}
  - {type: joint, name: panda_joint5, axis: [0.0, 0.0, 1.0], limits: {lower: -2.8973, upper: 2.8973, velocity: 2.61, effort: 12.0}, damping: 0.003}
  - {type: body, name: panda_link5, mass: 1.225946, com: [-0.011953, 0.041065, -0.038437], inertia: [0.035549, 0.029474, 0.008627, -0.002117, -0.004037, 0.000229]}
  - {type: offset, rotation: {axis: [1.0, 0.0, 0.0], angle: 1.57079632679}}
  - {type: joint, name: panda_joint6, axis: [0.0, 0.0, 1.0], limits: {lower: -0.0175, upper: 3.7525, velocity: 2.61, effort: 12.0}, damping: 0.003}
  - {type: body, name: panda_link6, mass: 1.666555, com: [0.060149, -0.014117, -0.010517], inertia: [0.001964, 0.004354, 0.005433, 0.000109, -0.001158, 0.000341]}
  - {type: offset, translation: [0.088, 0.0, 0.0], rotation: {axis: [1.0, 0.0, 0.0], angle: 1.57079632679}}
  - {type: joint, name: panda_joint7, axis: [0.0, 0.0, 1.0], limits: {lower: -2.8973, upper: 2.8973, velocity: 2.61, effort: 12.0}, damping: 0.003}
  - {type: body, name: panda_link7, mass: 1.495522, com: [0.00172087429763, 0.00136035441716, 0.100485281149], inertia: [0.0165298537126, 0.0141072486422, 0.00667695555664, 0.000394892297119, -0.000706695710615, -0.00105110532705]}
end_effector: {point: [0.0, 0.0, 0.107]}
task:
  constraint: "x - 0.45"             # a vertical wall 0.45 m in front of the base; arm on x < 0.45
  # elbow up, hand pointing down at the wall: the hand's origin (panda_link8) at x = 0.4499 m
  nominal_posture_deg: {panda_joint1: 0, panda_joint2: -20, panda_joint3: 0, panda_joint4: -120,
                        panda_joint5: 0, panda_joint6: 100, panda_joint7: 45}
controller:
  period: 0.01                   # s, as ADAM (the Panda's own interface runs at 1 kHz)
  law: simplified
  K_tp: 4.0                      # 1/s, as ADAM
  K_ti: 4.0                      # 1/s^2: holds the hand on the wall against gravity
  K_fp: 4.0                      # the servo gives only J^T n K_fp (f_d - f_n): stronger than ADAM
  K_fi: 20.0                     # 1/s: the force integral settles at f_d
  # Velocity-servo gains (assumed): each servo gives the joint's rated effort (URDF: 87 N m,
  # 12 N m) at a velocity error of 2.5 % of its velocity limit (2.175, 2.61 rad/s).
  Lambda: {panda_joint1: 1600.0, panda_joint2: 1600.0, panda_joint3: 1600.0,
           panda_joint4: 1600.0, panda_joint5: 184.0, panda_joint6: 184.0, panda_joint7: 184.0}
  singular_jacobian: 0.02        # m/rad
  singular_coupling: 0.01        # kg m
