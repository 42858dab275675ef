# paper-sim-feasible: the study of figs. 2-7 changed only where a real vehicle could not fly it.
# Kept from paper-sim: mass 5 kg, arm 0.2 m, alpha, the linear drag L, the four-fold model error
# (controller nominal = 1/4 of the plant's mass and inertia), the inertia drift (same ratios),
# the force disturbances in [-3, 4] N, the [2, 2, 2] m/s wind, the paper's PD gains, the yaw step.
# Changed, and why:
# - reference omega 10 -> 1 rad/s: sin(10 t) at 1 m asks ~100 m/s^2 lateral (84 deg tilt, ~10x hover
#   thrust) and is faster than the attitude loop's bandwidth (sqrt(50) ~ 7 rad/s); 1 rad/s asks 1 m/s^2.
# - inertia 10x smaller, (0.2, 0.3, 0.5) kg m^2 drifting to (0.3, 0.4, 0.4), with the angular drag and
#   the torque disturbances scaled by the same 1/10: four rotors on a 0.2 m arm give at most ~6 N m, so
#   the printed inertia (2 to 5 kg m^2) cannot be steered at the printed gains.
# - alpha_d 0.0032 -> 5.6e-7 N m s^2 (alpha_d/alpha = 0.016 m, a real propeller; the printed 91 m
#   turns any rotor imbalance into an enormous yaw torque).
# - rotational air velocity 2 rad/s -> 0: with M it is a constant torque of 6 to 10 N m, beyond any
#   rotor authority; the translational wind [2, 2, 2] m/s is kept.
# - motor lag (20 ms) and rotor-speed limits [100, 950] rad/s on (~2.6x hover thrust), with the
#   prioritising mixer (thrust first at a low collective, the default mixer_priority: the roll/pitch
#   first "airmode" raised the collective above what the position loop asked, and that lift turned a
#   strong updraft into a vertical runaway, docs/paper-departures.md); starts on the ground.
# - the horizontal circle starts at t = 2 s (reference.lateral_delay) and opens with c = 1 s^-3 instead
#   of 5 (reference.lateral_rate; the climb keeps c = 5): the vehicle lifts off in ~1 s, and opened at
#   once with c = 5 the circle asked for up to 6 m/s^2 of radial acceleration while the vehicle was
#   still leaving the ground, so rotors and tilt saturated for the first 3 s with every controller and
#   x overshot to 2.2 m (against a 1 m circle): the saturation figures measured the start, not the
#   controller. Opened with c = 5 at t = 2 s it still saturated (PD 24 %, adaptive 28 % of the whole
#   run, x overshooting 1.3 m at 8 s); with c = 1 (peak radial acceleration ~2 m/s^2) the mixer is
#   saturated in 0.5-0.7 % of the updates after 5 s (PD, adaptive).
# - adaptation: per-axis bound estimates with projection to [0, 15] (x, y) and [0, 35] (z) m/s^2 and
#   [0, 2] rad/s^2 (attitude), Gamma 1000 / 100 and a boundary layer eps = 0.02; the printed scalar
#   estimate with Gamma = 1 grows too slowly to matter in 20 s and chatters (paper-notes). Inside the
#   layer the robust term is a gain theta/eps on S: with the 20 ms motor lag, eps below 0.01 makes
#   the loop ring (eps 0.005: the mixer saturated in 60 % of the updates after 5 s, the study
#   studies/boundary-layer.yaml); the price: the steady altitude error d / (kp + theta_max p12 / eps),
#   0.32 m at 0.02 (0.21 m at 0.01), which adaptive_integral below removes.
#   The x, y bounds are sized to what those axes must absorb, in the nominal model's m/s^2: the mass
#   error (m - m_nom)/m_nom |a_d| = 3 x 1 m/s^2, the force disturbance 4 N / 1.25 kg = 3.2 and the
#   wind drag L w / m_nom = 3.2 (x) and 8 (y), i.e. 9.4 (x) and 14.2 (y): 15 for both. Bounds of 3
#   (before) saturated within seconds and left adaptive no better than PD in x after the transient
#   (RMSE t > 5 s 0.21 m against PD's 0.19). Measured now (adaptive / PD, the circle from 2 s): RMSE
#   0.13 / 0.19, 0.24 / 0.36, 0.33 / 0.74 m (x, y, z) over the whole run, 0.12 / 0.19, 0.21 / 0.34,
#   0.32 / 0.78 m after 5 s.
# - the arcsin mapping uses the measured yaw: with real yaw authority the 1 rad yaw step takes ~2 s,
#   and mapping with psi_d would point the thrust the wrong way meanwhile.
# - k1 = L/m_nom: the printed 25 leaves the position loop almost undamped (kd - (k1 - L/m) = 0.4).
# - tilt limit (controller.position.max_tilt) 0.6 rad (34 deg), what the wind needs with little to
#   spare. The thrust that holds the circle is m (a_d + g e3) - L (w - v) - d; with the [2, 2, 2] m/s
#   wind the updraft's drag carries 12 N of the weight while the cross wind and the disturbances ask up
#   to 23 N sideways: up to 0.57 rad of tilt in steady flight. Over the README's Monte Carlo set (200
#   samples) the steady need reaches 0.89 rad (p90 0.67), and every run that fails at 0.6 (31 of 200,
#   adaptive) is one of the 52 samples that need more than 0.6. The vehicle could tilt further (at
#   0.8 rad its 126 N still hold 88 N vertically), and 0.8 takes the Monte Carlo's failures from 15.5 %
#   to 2.5 % (adaptive) and from 13 % to 10.5 % (adaptive_integral; 4 % with the clamp holds), but it
#   costs the integral variant its nominal tracking (RMSE after 5 s 5.4 / 6.6 cm in x / y against
#   4.7 / 4.7 at 0.6: the lateral loop, near its ringing edge at eps = 0.01, rings more when the clamp
#   no longer caps it), so 0.6 stays: `--set controller.position.max_tilt=0.8` flies the other choice.
name: paper-sim-feasible
description: The paper's study with a 1 rad/s trajectory, consistent inertia, motor limits and lag; 4x model error.
duration: 20.0
dt: 0.001
seed: 1
plant:
  vehicle: {mass: 5.0, inertia: [0.2, 0.3, 0.5], arm_length: 0.2, lift_coefficient: 3.5e-5,
            drag_torque_coefficient: 5.6e-7, gravity: 9.81, min_rotor_speed: 100.0, max_rotor_speed: 950.0}
  linear_drag: [2.0, 5.0, 6.0]
  angular_drag: [0.3, 0.5, 0.3]
  air_angular_velocity: [0.0, 0.0, 0.0]
  rotor_inertia: 1.0e-4
  motor: {lag_enabled: true, time_constant: 0.02, limits_enabled: true}
  ground: true
  inertia_drift: {enabled: true, t_start: 0.0, t_end: 20.0, inertia_end: [0.3, 0.4, 0.4]}
environment:
  wind: {mean: [2.0, 2.0, 2.0]}
  force:
    terms:
      - {kind: sine, axis: x, offset: 0.5, amplitude: 3.5, frequency_hz: 0.5}
      - {kind: sine, axis: y, offset: 0.5, amplitude: 3.5, frequency_hz: 0.3}
      - {kind: sine, axis: z, offset: 0.5, amplitude: 3.5, frequency_hz: 0.7}
  torque:
    terms:
      - {kind: sine, axis: x, offset: 0.05, amplitude: 0.35, frequency_hz: 0.4}
      - {kind: sine, axis: y, offset: 0.05, amplitude: 0.35, frequency_hz: 0.6}
      - {kind: sine, axis: z, offset: 0.05, amplitude: 0.35, frequency_hz: 0.2}
reference:
  kind: paper
  amplitude: 1.0
  omega: 1.0
  rate: 5.0
  height: 1.0
  yaw_final: 1.0
  lateral_delay: 2.0
  lateral_rate: 1.0
sensors:
  measured: {source: truth, velocity_noise_std: 0.0, rate_hz: 1000.0}
controller:
  type: adaptive
  nominal: {mass: 1.25, inertia: [0.05, 0.075, 0.125], arm_length: 0.2, lift_coefficient: 3.5e-5,
            drag_torque_coefficient: 5.6e-7, gravity: 9.81, min_rotor_speed: 100.0, max_rotor_speed: 950.0}
  position:
    rate: 100.0
    kp: [25.0, 25.0, 25.0]
    kd: [25.0, 25.0, 25.0]
    k1: [1.6, 4.0, 4.8]
    max_tilt: 0.6
    mapping_yaw: measured
    adaptive: {gamma: 1000.0, shape: per_axis, boundary_layer: 0.02, maximum: [15.0, 15.0, 35.0]}
  attitude:
    rate: 1000.0
    kp: [50.0, 50.0, 50.0]
    kd: [50.0, 50.0, 50.0]
    mixer_limits: true
    adaptive: {gamma: 100.0, shape: per_axis, boundary_layer: 0.02, maximum: [2.0, 2.0, 2.0]}
  # --controller adaptive_integral (not in the paper; docs/paper-departures.md, the study in
  # studies/boundary-layer.yaml): the position loop's robust term gets the integral term
  # d_hat' = gamma_I S (projected onto +-integral_limit), theta_hat adapts only outside the layer and the
  # layer is 0.01. The integral carries the constant part of the uncertainty (29.4 m/s^2 in z from the
  # mass error, the wind drag), so the layer no longer costs a steady error and theta_hat stays below
  # its bound. Chosen by measurement (this file's scenario, 5-20 s): eps 0.01 with gamma_I 1000 gives
  # RMSE 0.044 / 0.049 / 0.024 m and a mean e_z of 1 cm; eps 0.005-0.0075 with gamma_I 1000 or gamma_I
  # 2000 rang (mixer saturated 12-86 %); eps 0.015-0.03 left 6-9 cm in x, y. Measured and not used:
  # super-twisting (robust_term: super_twisting) saturated the mixer in 47-97 % of the updates for
  # every gain tried; a layer set in position units (eps = p12 eps_x, eps_x 2-10 cm) in 49-77 %.
  # The attitude loop keeps the paper's term (an integral there changed no position RMSE by 1 mm).
  # Anti-windup (the variant's default): d_hat and theta_hat held on the ground (ground_hold_height
  # 0.02 m, both loops); on the README's Monte Carlo set (200 samples) 26 failures with it, 32 without.
  # Measured and not used: the holds while a clamp acts (hold_when_saturated) gave 35 (16 at tilt 0.8).
  integral:
    position: {boundary_layer: 0.01, integral_gain: [1000.0, 1000.0, 1000.0],
               integral_limit: [15.0, 15.0, 40.0], dead_zone: true}
    attitude: {boundary_layer: 0.02, integral_gain: [0.0, 0.0, 0.0], integral_limit: [0.0, 0.0, 0.0],
               dead_zone: false}
# With --plant rotorpy: RotorPy 3.0.0's aerodynamics for this 5 kg vehicle, scaled from RotorPy's
# AscTec Hummingbird (0.5 kg; rotorpy.vehicles.hummingbird_params): parasitic drag with the frontal
# area (mass^(2/3): x 4.64), rotor drag and induced inflow in the Hummingbird's ratio to the thrust
# coefficient (k_d = 21.4 k_eta, k_z = 41.7 k_eta), translational lift with the hover thrust per
# rotor (x 10). Our linear drag, aerodynamic moment and gyroscopic term do not exist there.
rotorpy:
  aero: {enabled: true, c_Dx: 0.023, c_Dy: 0.023, c_Dz: 0.046, k_d: 7.5e-4, k_z: 1.46e-3, k_h: 0.034, k_flap: 0.0}
