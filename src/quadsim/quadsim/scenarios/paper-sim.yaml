# paper-sim: the simulation study of figs. 2-7 as printed (section III of the paper).
# Plant: m = 5 kg, d = 0.2 m, alpha = 3.5e-5, alpha_d = 0.0032, I = diag(2, 3, 5),
# L = diag(2, 5, 6), M = diag(3, 5, 3); no motor lag, no rotor-speed limits (the paper applies
# U directly: with limits off our signed-speed mixer reproduces any wrench exactly).
# "Mass and inertia four times larger than the actual values": the plant is as listed and the
# controller's nominal model is one quarter of it (the text does not say which side is larger).
# Inertia drifts 2->3, 3->4, 5->4 kg m^2 over the run (printed "3 to 4" for I_z, listed as 5).
# theta_L (force) and theta_A (torque) vary in [-3, 4] N and N m: sines 0.5 + 3.5 sin(2 pi f t).
# Air velocities [2, 2, 2] m/s (wind) and [2, 2, 2] rad/s (rotational air velocity).
# Gains as printed: kp1 = kd1 = k1 = 25, kp2 = kd2 = 50, L1 = L2 = I, Gamma1 = Gamma2 = 1, the
# printed scalar bound estimate and sign(S). Reference: the printed sin(10 t) circle and the
# 1/(s+1)^6 yaw step. No ground (the paper's simulation has none); perfect measurements.
# The printed case is known not to fly (paper-notes): the run reports where and why it stops.
name: paper-sim
description: The paper's simulation study (figs. 2-7) exactly as printed, 4x model error; expected to diverge.
duration: 20.0
dt: 0.001
seed: 1
plant:
  vehicle: {mass: 5.0, inertia: [2.0, 3.0, 5.0], arm_length: 0.2, lift_coefficient: 3.5e-5,
            drag_torque_coefficient: 0.0032, gravity: 9.81}
  linear_drag: [2.0, 5.0, 6.0]
  angular_drag: [3.0, 5.0, 3.0]
  air_angular_velocity: [2.0, 2.0, 2.0]
  rotor_inertia: 1.0e-4
  motor: {lag_enabled: false, limits_enabled: false}
  ground: false
  inertia_drift: {enabled: true, t_start: 0.0, t_end: 20.0, inertia_end: [3.0, 4.0, 4.0]}
environment:
  wind: {mean: [2.0, 2.0, 2.0]}
  force:
    terms:
      - {kind: sine, axis: x, offset: 0.5, amplitude: 3.5, frequency_hz: 0.5}
      - {kind: sine, axis: y, offset: 0.5, amplitude: 3.5, frequency_hz: 0.3}
      - {kind: sine, axis: z, offset: 0.5, amplitude: 3.5, frequency_hz: 0.7}
  torque:
    terms:
      - {kind: sine, axis: x, offset: 0.5, amplitude: 3.5, frequency_hz: 0.4}
      - {kind: sine, axis: y, offset: 0.5, amplitude: 3.5, frequency_hz: 0.6}
      - {kind: sine, axis: z, offset: 0.5, amplitude: 3.5, frequency_hz: 0.2}
reference:
  kind: paper
  amplitude: 1.0
  omega: 10.0
  rate: 5.0
  height: 1.0
  yaw_final: 1.0
sensors:
  measured: {source: truth, velocity_noise_std: 0.0, rate_hz: 1000.0}
controller:
  type: adaptive
  nominal: {mass: 1.25, inertia: [0.5, 0.75, 1.25], arm_length: 0.2, lift_coefficient: 3.5e-5,
            drag_torque_coefficient: 0.0032, gravity: 9.81}
  position:
    rate: 100.0
    kp: [25.0, 25.0, 25.0]
    kd: [25.0, 25.0, 25.0]
    k1: [25.0, 25.0, 25.0]
    max_tilt: 1.55
    adaptive: {gamma: 1.0, shape: scalar, boundary_layer: 0.0, maximum: [1.0e+6, 1.0e+6, 1.0e+6]}
  attitude:
    rate: 1000.0
    kp: [50.0, 50.0, 50.0]
    kd: [50.0, 50.0, 50.0]
    mixer_limits: false
    adaptive: {gamma: 1.0, shape: scalar, boundary_layer: 0.0, maximum: [1.0e+6, 1.0e+6, 1.0e+6]}
  # adaptive_integral's ground hold off: there is no ground to rest on (the vehicle sags below the
  # hold height from the start, and the hold would keep its estimates for the whole run).
  integral:
    position: {ground_hold_height: 0.0}
    attitude: {boundary_layer: 0.02, integral_gain: [0.0, 0.0, 0.0], integral_limit: [0.0, 0.0, 0.0],
               dead_zone: false, ground_hold_height: 0.0}
envelope: {max_distance: 100.0, max_speed: 50.0, max_body_rate: 50.0}
# With --plant rotorpy: RotorPy 3.0.0's aerodynamics for this 5 kg vehicle, scaled from RotorPy's
# AscTec Hummingbird (0.5 kg; rotorpy.vehicles.hummingbird_params): parasitic drag with the frontal
# area (mass^(2/3): x 4.64), rotor drag and induced inflow in the Hummingbird's ratio to the thrust
# coefficient (k_d = 21.4 k_eta, k_z = 41.7 k_eta), translational lift with the hover thrust per
# rotor (x 10). Our linear drag, aerodynamic moment and gyroscopic term do not exist there.
rotorpy:
  aero: {enabled: true, c_Dx: 0.023, c_Dy: 0.023, c_Dz: 0.046, k_d: 7.5e-4, k_z: 1.46e-3, k_h: 0.034, k_flap: 0.0}
