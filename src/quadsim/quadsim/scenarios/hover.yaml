# hover: the paper's plant with a perfect model and perfect measurements.
# Starts on the ground at the origin, climbs to (0, 0, 1) m along a smooth 2 s ramp and holds it.
# The controller's nominal model equals the plant, no disturbance, no wind, no noise.
# Departure from the paper: k1 = L/m (exact drag compensation) instead of the printed 25,
# which would leave the altitude loop with a damping ratio of 0.12 (see docs/paper-departures.md).
name: hover
description: Take off from the origin and hold (0, 0, 1) m; perfect model, no disturbance, no noise.
duration: 10.0
dt: 0.001
seed: 0
plant:
  ground: true
  initial: {position: [0.0, 0.0, 0.0], yaw: 0.0}
reference:
  kind: hover
  position: [0.0, 0.0, 1.0]
  t_ramp: 2.0
sensors:
  measured: {source: truth, velocity_noise_std: 0.0, rate_hz: 1000.0}
controller:
  type: adaptive
  position:
    rate: 100.0
    k1: [0.4, 1.0, 1.2]
    adaptive: {gamma: 1000.0, boundary_layer: 0.01}
  attitude:
    rate: 1000.0
    adaptive: {gamma: 100.0, boundary_layer: 0.01, maximum: [20.0, 20.0, 20.0]}
