# takeoff-land: the take-off and landing experiment of fig. 14.
# The paper: indoors, with position from the visual tracker, "climb 1.5 m, hover and then land";
# the path follows the reference with "slight deviation in transient phase due to the presence of
# position measurement error associated with visual tracking system".
# What we model: the vehicle, sensors and controller of indoor-attitude (see its header: 1.5 kg
# quadrotor, mocap at 100 Hz with 10 ms latency and 0.5 mm / 0.002 rad error, the same gains and
# adaptive settings, nominal model = vehicle) with ground contact, and the takeoff_land reference:
# 1 s on the ground, a 3 s climb to 1.5 m, 5 s of hover, a 3 s descent to z = 0 (land_below 0:
# the reference ends on the ground at rest, the touch-down is soft), then 4 s on the ground.
# Measured: largest position error during the flight 4 mm (x, y) and 14 mm (z, late in the
# descent), both controllers; touch-down at 11.6 s.
# On the ground the rotors idle: controller.position.ground_idle (not in the paper) commands zero
# thrust and a level attitude while the reference is on the ground and not rising and the measured
# altitude is below 2 cm; with controller.attitude.idle_at_zero_thrust the attitude loop then
# commands no torque and the mixer clamps every rotor to its 100 rad/s minimum. Without it the
# position law has no landed state: it keeps asking for about m g (11-18 N against a 14.7 N weight),
# the rotors stay near hover speed (450-630 rad/s) and the vehicle hops by up to 4 mm.
name: takeoff-land
description: Fig. 14 indoors on motion capture; climb to 1.5 m, hover, land; the rotors idle once on the ground.
duration: 16.0
dt: 0.001
seed: 14
plant:
  vehicle: {mass: 1.5, inertia: [0.025, 0.025, 0.045], arm_length: 0.23, lift_coefficient: 1.2e-5,
            drag_torque_coefficient: 1.92e-7, gravity: 9.81, min_rotor_speed: 100.0, max_rotor_speed: 950.0}
  linear_drag: [0.3, 0.3, 0.45]
  angular_drag: [0.005, 0.005, 0.01]
  rotor_inertia: 3.0e-5
  motor: {lag_enabled: true, time_constant: 0.02, limits_enabled: true}
  ground: true
  initial: {position: [0.0, 0.0, 0.0], yaw: 0.0}
reference:
  kind: takeoff_land
  t_wait: 1.0
  height: 1.5
  t_climb: 3.0
  t_hover: 5.0
  t_descend: 3.0
  land_below: 0.0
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
    ground_idle: true
    adaptive: {gamma: 1000.0, shape: per_axis, boundary_layer: 0.01, maximum: [0.2, 0.2, 10.0]}
  attitude:
    rate: 1000.0
    kp: [50.0, 50.0, 50.0]
    kd: [50.0, 50.0, 50.0]
    filter_frequency: 20.0
    mixer_limits: true
    idle_at_zero_thrust: true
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
