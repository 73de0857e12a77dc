# Experiments for arms/planar2.yaml (same format as adam-experiments.yaml): force regulation
# against the wall, and a motion along it under force control. With no free subsystem the
# force loop alone settles every deflection. The wall's plane is the arm file's
# task.constraint; the experiments give its stiffness and friction.
arm: planar2.yaml

defaults:
  duration: 3.0
  period: 0.01
  settle: 0.0
  output_substeps: 5
  wall:                       # the plane: task.constraint of planar2.yaml (x - 0.85)
    stiffness: 10000.0
    friction: 0.2
    friction_band: 0.001
  drive:
    type: velocity_servo
    gains: {theta1: 200.0, theta2: 100.0}
  initial:
    joints_deg: {theta1: 30.0, theta2: -60.0}
    deflections: static
    contact: touch
  reference:
    force: {initial: 0.0, changes: []}
    position: {origin: start, initial: [0.0, 0.0, 0.0], changes: []}
  controller: {}

experiments:
  force:
    description: at rest touching the wall; at t = 0 the desired force steps to 10 N.
    reference:
      force: {initial: 0.0, changes: [{time: 0.0, value: 10.0}]}

  along-wall:
    description: settled in contact (f_d = 10 N); at t = 0 p_d steps 0.05 m up the wall.
    settle: 2.0
    reference:
      force: {initial: 10.0, changes: []}
      position: {origin: start, initial: [0.0, 0.0, 0.0],
                 changes: [{time: 0.0, offset: [0.0, 0.05, 0.0]}]}
