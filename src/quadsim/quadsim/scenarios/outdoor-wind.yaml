# outdoor-wind: the outdoor attitude experiment of figs. 11-13.
# The paper: the vehicle flies outdoors "in the presence of strong wind disturbance uncertainty" and
# roll, pitch and yaw "are stabilized close to zero". Wind speed, vehicle and sensors are not given.
# What we model: the vehicle of indoor-attitude (1.5 kg, see its header) takes off and holds
# (0, 0, 1) m on GPS and barometer, in a world wind (environment.wind) of
# - mean (5, 2, 0) m/s (5.4 m/s; the drag L = 0.3 N s/m turns it into 1.5 N along x, a lean of
#   ~0.1 rad into the wind),
# - Dryden turbulence, MIL-F-8785C low altitude for W20 = 10 m/s (19 kt, between light and moderate):
#   sigma_u = sigma_v = 1.963, sigma_w = 1.0 m/s, L_u = L_v = 23.05 m, L_w = 3.048 m (the altitude
#   is floored at 10 ft; quad_dynamics.wind.dryden_low_altitude(1.0, 10.0) gives these), V = |mean|,
# - gusts: +3 m/s along x from 8.5 to 11 s and -2 m/s along y from 14.5 to 16 s (0.5 s ramps).
# The claim is about attitude: measured after 5 s, the tracking error (setpoint - actual) has an
# RMS of 0.031 / 0.040 rad (roll / pitch) with PD and 0.044 / 0.048 rad adaptive, roll and pitch
# vary about their mean lean (0.06, -0.15 rad) with a std of 0.05 rad and never exceed 0.26 rad,
# yaw stays within 0.01 rad (seeds 1-3: RMS at most 0.048, tilt at most 0.28 rad).
# Sensors and departures:
# - GPS 10 Hz with 0.02 m white horizontal error (vertical 0.05 m, unused: z is the barometer's).
#   quad_sensors.gps has only white noise; a standalone receiver's error is metres that wander
#   slowly (not modelled), its fix-to-fix jitter is centimetres. Its default 0.5 m white error
#   would put 0.5 m x kp1 = 3 m/s^2 (0.3 rad of tilt) of noise on every fix: an RTK-class 0.02 m is
#   the white error a real outdoor controller sees. Velocity: truth_noise with 0.03 m/s (a GPS
#   Doppler / estimator velocity), drawn per GPS fix (east, north) and per baro sample (up).
# - Barometer 50 Hz, 0.3 Pa white (about 2.5 cm; DPS310 class). The default 1 Pa (8 cm) at the
#   z gains kp1 = kd1 = 25 swings the thrust setpoint from 0.8 to 26 N (measured) and, through the
#   thrust floor of the tilt clamp, the attitude. No dynamic-pressure error from the wind.
# - Attitude from the IMU's AHRS estimate (0.002 rad), rates from its gyro; measured state at 1 kHz
#   (see indoor-attitude).
# - Controller: as indoor-attitude, except the adaptive z bound [0, 3] m/s^2 (indoors 10): the
#   barometer is slower than the 100 Hz mocap and at 5 the altitude loop rings. With x, y at 0.5
#   instead of 0.2 the attitude error RMS grows to 0.074 rad (the extra lateral gain amplifies the
#   10 Hz GPS steps). The adaptive term buys position (x RMSE 0.20 against PD's 0.23 m) for a
#   rougher attitude (error RMS 0.044 against 0.031 rad).
name: outdoor-wind
description: Figs. 11-13 outdoors on GPS and barometer in 5.4 m/s wind, Dryden turbulence and gusts.
duration: 20.0
dt: 0.001
seed: 11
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
  wind:
    mean: [5.0, 2.0, 0.0]
    turbulence: {sigma_u: 1.963, sigma_v: 1.963, sigma_w: 1.0, L_u: 23.05, L_v: 23.05, L_w: 3.048}
    gusts:
      terms:
        - {kind: ramp, axis: x, t0: 8.0, t1: 8.5, v0: 0.0, v1: 3.0}
        - {kind: ramp, axis: x, t0: 11.0, t1: 11.5, v0: 0.0, v1: -3.0}
        - {kind: ramp, axis: y, t0: 14.0, t1: 14.5, v0: 0.0, v1: -2.0}
        - {kind: ramp, axis: y, t0: 16.0, t1: 16.5, v0: 0.0, v1: 2.0}
reference:
  kind: hover
  position: [0.0, 0.0, 1.0]
  t_ramp: 3.0
sensors:
  gps: {rate_hz: 10.0, horizontal_noise_std: 0.02, vertical_noise_std: 0.05}
  baro: {rate_hz: 50.0, noise_std: 0.3}
  mocap: {enabled: false}
  measured: {source: gps_baro, rate_hz: 1000.0, velocity_source: truth_noise, velocity_noise_std: 0.03}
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
    adaptive: {gamma: 1000.0, shape: per_axis, boundary_layer: 0.01, maximum: [0.2, 0.2, 3.0]}
  attitude:
    rate: 1000.0
    kp: [50.0, 50.0, 50.0]
    kd: [50.0, 50.0, 50.0]
    filter_frequency: 20.0
    mixer_limits: true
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
