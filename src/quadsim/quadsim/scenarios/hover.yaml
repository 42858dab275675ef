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
# With --plant rotorpy: RotorPy 3.0.0's aerodynamics for this 5 kg vehicle, scaled from RotorPy's
# AscTec Hummingbird (0.5 kg; rotorpy.vehicles.hummingbird_params): parasitic drag with the frontal
# area (mass^(2/3): x 4.64), rotor drag and induced inflow in the Hummingbird's ratio to the thrust
# coefficient (k_d = 21.4 k_eta, k_z = 41.7 k_eta), translational lift with the hover thrust per
# rotor (x 10). Our linear drag, aerodynamic moment and gyroscopic term do not exist there.
rotorpy:
  aero: {enabled: true, c_Dx: 0.023, c_Dy: 0.023, c_Dz: 0.046, k_d: 7.5e-4, k_z: 1.46e-3, k_h: 0.034, k_flap: 0.0}
