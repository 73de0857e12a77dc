arm: slider.yaml
compare: [tangent, tangent-suppressed]
defaults:
  duration: 2.0
  period: 0.01
  settle: 0.0
  wall: {stiffness: 10000.0, friction: 0.2, friction_band: 0.001}
  drive:
    type: velocity_servo
    gains: {x1: 400.0, theta2: 20.0}
  initial:
    joints: {x1: 0.05, theta2: 0.0}
    deflections: static
    contact: touch
  reference:
    force: {initial: 0.0, changes: []}
    position: {origin: start, initial: [0.0, 0.0, 0.0], changes: []}
  controller: {}
experiments:
  push:
    description: the force steps to 10 N
    reference:
      force: {initial: 0.0, changes: [{time: 0.0, value: 10.0}]}
  tangent:
    description: settled at 10 N, p_d steps 0.05 m along y
    settle: 1.0
    reference:
      force: {initial: 10.0, changes: []}
      position: {origin: start, initial: [0.0, 0.0, 0.0], changes: [{time: 0.0, offset: [0.0, 0.05, 0.0]}]}
  tangent-suppressed:
    description: the same with K_v = 20
    settle: 1.0
    reference:
      force: {initial: 10.0, changes: []}
      position: {origin: start, initial: [0.0, 0.0, 0.0], changes: [{time: 0.0, offset: [0.0, 0.05, 0.0]}]}
    controller: {K_v: 20.0}
