# indoor-attitude: the indoor attitude experiment of figs. 8-10.
# The paper: the vehicle hovers indoors and is pushed "along phi, theta and psi approximately at 9 s
# and 13 s, 9 s and 13 s, and 13 s and 17 s"; the angles "return almost close to zero after a short
# transient". Its vehicle, disturbance sizes and indoor sensors are not given.
# What we model: take-off and hold (0, 0, 1) m (3 s ramp), measured state from motion capture, and
# rectangular torque pulses of 0.1 s (environment.torque, body frame): roll +1.5 N m at 9 s and
# -1.5 N m at 13 s, pitch -1.5 / +1.5 N m at 9 / 13 s (0.15 N m s each: a 6 rad/s kick on
# I = 0.025 kg m^2, beyond the rotors' ~1.6 N m roll authority while it acts), yaw +0.3 / -0.3 N m
# at 13 / 17 s (0.67 rad/s on I_z = 0.045). Measured: peaks 0.10-0.13 rad roll/pitch and 0.09 rad
# yaw (13 s; 0.03 at 17 s), back inside 0.05 rad within 0.6 s (roll, pitch) and 0.8 s (yaw), for
# both controllers (seeds 1, 2, 3: yaw within 1 s, 0.05 rad from 1.5 s on).
# Vehicle (not the paper's simulation plant: its 5 kg with 2-5 kg m^2 on a 0.2 m arm cannot be
# steered, paper-notes): a 1.5 kg, 450 mm class quadrotor, arm 0.23 m, I = (0.025, 0.025, 0.045)
# kg m^2, alpha = 1.2e-5 N s^2 (hover 554 rad/s), alpha_d = 1.92e-7 N m s^2 (alpha_d/alpha =
# 0.016 m, a real propeller), rotor speeds [100, 950] rad/s (2.9x hover thrust), 20 ms motor lag,
# rotor inertia 3e-5 kg m^2, drag L = (0.3, 0.3, 0.45) N s/m, M = (0.005, 0.005, 0.01) N m s/rad.
# The controller's nominal model equals the vehicle: the paper states no model error for its
# experiments (the uncertainty here is the pushes and the measurement error).
# Sensors: mocap 100 Hz, 10 ms latency, 0.5 mm and 0.002 rad white error (Vicon/OptiTrack class);
# gyro from the IMU (ADIS16448 densities, 333 Hz). Velocity: velocity_source truth_noise, the
# true velocity at the mocap capture time plus 0.02 m/s white noise, i.e. what an on-board
# estimator fusing IMU and mocap gives; differencing the poses (differentiated, tau 20 ms) adds
# ~25 ms of lag, and the adaptive term's extra gain then rings (attitude peaks 0.16 rad in calm
# hover against 0.02). The measured state is published at 1 kHz (each value held from its latest
# sample): at the IMU's 333 Hz default the node graph drops a run's last step whenever
# (steps - 1) mod 3 = 1 (seen at 0.5 s and 0.503 s; reported).
# Departures from the paper's design parameters, and why:
# - mixer priority roll_pitch ("airmode", controller.attitude.mixer_priority; the default is thrust
#   first): the pushes exceed the rotors' roll authority, and raising the collective for roll/pitch
#   room is what recovers from them; with thrust first the position RMSE after the transient grows
#   from 0.037 to 0.052 m (adaptive; PD 0.050 -> 0.065) and the peak tilt from 9.5 to 12.8 deg. The
#   vehicle has an exact model and holds 1 m, so no uncommanded climb follows (the reason for the
#   default, docs/paper-departures.md).
# - position kp1 = kd1 = 6.25 on x, y (printed 25), 25 on z. With an exact nominal model the printed
#   25 puts the lateral velocity loop's crossover near 25 rad/s, faster than the attitude chain
#   (command filter, 20 ms motor lag) can follow: PD then swings to 0.43 rad and saturates the mixer
#   in 14056 of 20000 updates. In the paper's own study the plant is 4x the nominal, so the printed
#   gains act there as 25/4 = 6.25 (what paper-sim-feasible flies). z acts through thrust alone and
#   keeps 25. k1 = L/m (exact drag compensation, as in the other presets).
# - attitude command filter 20 rad/s (default 40): its feed-forward turns each 10 ms setpoint step
#   caused by velocity noise into torque spikes; at 40 rad/s the adaptive run saturates the mixer
#   in 4093 of 20000 updates in calm hover, at 20 rad/s in none.
# - adaptation: Gamma 1000 (both loops), boundary layer eps = 0.01, bounds [0, 0.2] (x, y),
#   [0, 10] (z) m/s^2 and [0, 25] rad/s^2. Inside the layer the robust term is the gain theta/eps
#   on S = p12 e1 + p22 e2 (p22 = 0.093 for x, y; 0.021 for z; 0.010 attitude), so the bounds cap
#   the added derivative gain theta p22/eps at 1.9 (x, y), 21 (z) and 26 (attitude): larger ones
#   make those loops ring with the mocap delay (x, y at 0.5: with some seeds roll swings +-0.18 rad
#   for half a second after a push, and the yaw, starved by the saturated mixer, is still 0.1 rad
#   off 1 s later). Tilt clamp 0.6 rad; the arcsin mapping uses the measured yaw (a yaw push must
#   not turn the thrust the wrong way).
name: indoor-attitude
description: Figs. 8-10 indoors on motion capture; torque pushes on roll, pitch (9, 13 s) and yaw (13, 17 s).
duration: 20.0
dt: 0.001
seed: 8
plant:
  vehicle: {mass: 1.5, inertia: [0.025, 0.025, 0.045], arm_length: 0.23, lift_coefficient: 1.2e-5,
            drag_torque_coefficient: 1.92e-7, gravity: 9.81, min_rotor_speed: 100.0, max_rotor_speed: 950.0}
  linear_drag: [0.3, 0.3, 0.45]
  angular_drag: [0.005, 0.005, 0.01]
  rotor_inertia: 3.0e-5
  motor: {lag_enabled: true, time_constant: 0.02, limits_enabled: true}
  ground: true
  initial: {position: [0.0, 0.0, 0.0], yaw: 0.0}
environment:
  torque:
    terms:
      - {kind: impulse, axis: x, t0: 9.0, width: 0.1, value: 1.5}
      - {kind: impulse, axis: x, t0: 13.0, width: 0.1, value: -1.5}
      - {kind: impulse, axis: y, t0: 9.0, width: 0.1, value: -1.5}
      - {kind: impulse, axis: y, t0: 13.0, width: 0.1, value: 1.5}
      - {kind: impulse, axis: z, t0: 13.0, width: 0.1, value: 0.3}
      - {kind: impulse, axis: z, t0: 17.0, width: 0.1, value: -0.3}
reference:
  kind: hover
  position: [0.0, 0.0, 1.0]
  t_ramp: 3.0
sensors:
  mocap: {rate_hz: 100.0, latency: 0.01, position_noise_std: 0.0005, attitude_noise_std: 0.002}
  measured: {source: mocap, rate_hz: 1000.0, velocity_source: truth_noise, velocity_noise_std: 0.02}
controller:
  type: adaptive
  nominal: {mass: 1.5, inertia: [0.025, 0.025, 0.045], arm_length: 0.23, lift_coefficient: 1.2e-5,
            drag_torque_coefficient: 1.92e-7, gravity: 9.81, min_rotor_speed: 100.0, max_rotor_speed: 950.0}
  position:
    rate: 100.0
    kp: [6.25, 6.25, 25.0]
    kd: [6.25, 6.25, 25.0]
    k1: [0.2, 0.2, 0.3]
    max_tilt: 0.6
    mapping_yaw: measured
    adaptive: {gamma: 1000.0, shape: per_axis, boundary_layer: 0.01, maximum: [0.2, 0.2, 10.0]}
  attitude:
    rate: 1000.0
    kp: [50.0, 50.0, 50.0]
    kd: [50.0, 50.0, 50.0]
    filter_frequency: 20.0
    mixer_limits: true
    mixer_priority: roll_pitch
    adaptive: {gamma: 1000.0, shape: per_axis, boundary_layer: 0.01, maximum: [25.0, 25.0, 25.0]}
  # --controller adaptive_integral (not in the paper; docs/paper-departures.md): the same laws with the
  # integral term d_hat' = gamma_I S on every axis of the position loop, theta_hat adapting only outside
  # the layer. gamma_I per axis puts the same integral action on e as in paper-sim-feasible: the lateral
  # S weights p12 = 0.08 (kp = 6.25) are 4x those of z (0.02), so gamma_I is 100 laterally, 1000 in z
  # (lateral 1000 saturated the mixer in 82-85 % of the updates in hover-disturbed and payload-step).
  # The attitude loop keeps the paper's term.
  integral:
    position: {boundary_layer: 0.01, integral_gain: [100.0, 100.0, 1000.0], integral_limit: [3.0, 3.0, 10.0],
               dead_zone: true}
    attitude: {boundary_layer: 0.01, integral_gain: [0.0, 0.0, 0.0], integral_limit: [0.0, 0.0, 0.0],
               dead_zone: false}
  # --controller se3: the same closed-loop poles per axis as the paper loop's gains above.
  se3:
    position: {kx: [6.25, 6.25, 25.0], kv: [6.25, 6.25, 25.0]}
    attitude: {kR: [50.0, 50.0, 50.0], kOm: [50.0, 50.0, 50.0]}
# With --plant rotorpy: RotorPy 3.0.0's aerodynamics for this 1.5 kg vehicle, scaled from RotorPy's
# AscTec Hummingbird (0.5 kg; rotorpy.vehicles.hummingbird_params): parasitic drag with the frontal
# area (mass^(2/3): x 2.08), rotor drag and induced inflow in the Hummingbird's ratio to the thrust
# coefficient (k_d = 21.4 k_eta, k_z = 41.7 k_eta), translational lift with the hover thrust per
# rotor (x 3). Our linear drag, aerodynamic moment and gyroscopic term do not exist there.
rotorpy:
  aero: {enabled: true, c_Dx: 0.0104, c_Dy: 0.0104, c_Dz: 0.0208, k_d: 2.57e-4, k_z: 5.0e-4, k_h: 0.0102, k_flap: 0.0}
