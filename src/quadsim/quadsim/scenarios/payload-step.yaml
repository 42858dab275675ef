# payload-step: a payload attached in flight, the case the paper's introduction motivates
# (unknown and changing mass and inertia: "payload" is the paper's own word for the 5 kg).
# What we model: the vehicle, sensors and controller of indoor-attitude (see its header: 1.5 kg
# quadrotor on mocap, kp1 = 25 on z, adaptive eps = 0.01 with the z bound 10 m/s^2) holding
# (0, 0, 1) m after a 3 s climb; at 8 s a 0.5 kg payload is attached (plant.payload: +33 % mass,
# and +0.0025 kg m^2 about x and y: 0.5 kg hung 7 cm below the centre of mass, 0.5 x 0.07^2). The
# controller's nominal model stays the empty vehicle (1.5 kg).
# Closed forms (at rest, no integral term): PD settles dm g / (m_nom kp) = 0.5 x 9.81 / (1.5 x 25)
# = 0.131 m low; adaptive, with its z estimate at the bound theta_max = 10 m/s^2 (it only grows,
# and reaches it), settles dm g / (m_nom (kp + theta_max p12 / eps)) = 4.905 / (1.5 x 45)
# = 0.073 m low (p12 = 0.02 for kp = kd = 25). Measured over 15-20 s: 0.133 m (PD) and 0.075 m
# (adaptive); x, y within 5 mm for both. The boundary layer makes the robust term a bounded extra
# gain (indoor-attitude's header says why the bound cannot be larger): it cuts the sag by 1.8x;
# only the printed sign(S) (eps = 0) would remove it, at the price of a thrust chattering by
# +-m_nom theta_max at 100 Hz.
name: payload-step
description: Hold 1 m on motion capture while a 0.5 kg payload is attached at 8 s; nominal model without it.
duration: 20.0
dt: 0.001
seed: 3
plant:
  vehicle: {mass: 1.5, inertia: [0.025, 0.025, 0.045], arm_length: 0.23, lift_coefficient: 1.2e-5,
            drag_torque_coefficient: 1.92e-7, gravity: 9.81, min_rotor_speed: 100.0, max_rotor_speed: 950.0}
  linear_drag: [0.3, 0.3, 0.45]
  angular_drag: [0.005, 0.005, 0.01]
  rotor_inertia: 3.0e-5
  motor: {lag_enabled: true, time_constant: 0.02, limits_enabled: true}
  ground: true
  initial: {position: [0.0, 0.0, 0.0], yaw: 0.0}
  payload: {enabled: true, time: 8.0, mass: 0.5, inertia: [0.0025, 0.0025, 0.0]}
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
