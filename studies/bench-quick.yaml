# The quick robustness benchmark (issue 27): every experiment family on `hover` (the paper's 5 kg
# plant, perfect model, take off and hold 1 m), 6 s flights with the motor lag and rotor limits on,
# the four shipped controllers, small N: minutes on two cores (CI flies it shortened:
# src/quadsim/test/test_bench.py). `quadsim bench --suite quick`; the keys: docs/bench.md.
suite: quick
version: 1
scenarios: [hover]
controllers: [pd, adaptive, adaptive_integral, se3]
duration: 6.0
set: ["plant.motor={lag_enabled: true, time_constant: 0.02, limits_enabled: true}"]
trials: 6
seed: 0
fail_distance: 1.0
when_to_fail: {trials: 6, steps: 3}
experiments:
  uncertainty: {intensity: 0.3, range: [0.0, 0.95]}
  wind: {intensity: 2.0, range: [0.0, 40.0]}
  force: {intensity: 10.0, range: [0.0, 400.0]}
  torque: {intensity: 1.0, range: [0.0, 40.0]}
  rotor_efficiency: {intensity: 0.2, range: [0.0, 1.0]}
  delay: {intensity: 0.02, range: [0.0, 0.3]}
