# hover-disturbed: the disturbed-hover tests of the paper (section V, the demonstration videos).
# The paper: "maintain desired height 1 m while the quadrotor can hover around the zero set
# position", "injecting uncertain external disturbances along z, phi, theta and psi". Sizes and
# shapes are not given.
# What we model: the vehicle, sensors and controller of indoor-attitude (see its header: 1.5 kg
# quadrotor on mocap, nominal model = vehicle, kp1 = kd1 = 6.25 (x, y) and 25 (z), kp2 = kd2 = 50,
# adaptive eps = 0.01 with bounds [0.2, 0.2, 10] m/s^2 and 25 rad/s^2), holding (0, 0, 1) m after a
# 3 s climb, with
# - z: a downward force step of 3 N at 5 s (world, 20 % of the weight: a tether pulling down),
# - roll: a torque step of 0.05 N m at 10 s (body; e.g. an off-centre load),
# - pitch: a 0.1 s pulse of 1 N m at 12 s and a 0.02 N m sine at 0.3 Hz throughout,
# - yaw: a torque step of 0.02 N m at 15 s.
# The law has no integral term, so each constant disturbance leaves a steady error. Closed forms
# (nominal = vehicle, at rest, the adaptive estimate at its bound theta_max, inside the boundary
# layer where the robust term is the gain theta_max/eps on S = p12 e1 + p22 e2): the altitude error
# from the 3 N step is F / (m kp) = 0.080 m with PD and F / (m (kp + theta_max p12/eps))
# = 3 / (1.5 (25 + 10 x 0.02 / 0.01)) = 0.044 m adaptive. Measured over 20-25 s: z error 0.082 /
# 0.047 m, y error (from the roll step through the attitude offset tau / (I kp2)) 0.074 / 0.047 m,
# yaw 0.009 rad for both (PD / adaptive). With the boundary layer the adaptive term is a bounded
# extra gain, not an integrator: it reduces these offsets (by 1.8x in z, 1.6x in y), it does not
# remove them; the bounds cannot be larger without the loops ringing (indoor-attitude's header).
name: hover-disturbed
description: Hold 1 m on motion capture under force and torque steps, pulses and sines on z, roll, pitch, yaw.
duration: 25.0
dt: 0.001
seed: 5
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
  force:
    terms:
      - {kind: step, axis: z, t0: 5.0, value: -3.0}
  torque:
    terms:
      - {kind: step, axis: x, t0: 10.0, value: 0.05}
      - {kind: impulse, axis: y, t0: 12.0, width: 0.1, value: 1.0}
      - {kind: sine, axis: y, amplitude: 0.02, frequency_hz: 0.3}
      - {kind: step, axis: z, t0: 15.0, value: 0.02}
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
