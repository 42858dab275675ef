# The quick robustness benchmark (issue 27): every experiment family on `hover` (the paper's plant,
# perfect model, take off and hold 1 m, 10 s) for the four shipped controllers, small N; what CI
# runs (minutes). `quadsim bench --suite quick`; what each key means: quadsim.study.bench.
suite: quick
version: 1
scenarios: [hover]
controllers: [pd, adaptive, adaptive_integral, se3]
trials: 8
seed: 0
fail_distance: 1.0
when_to_fail: {trials: 8, steps: 3}
experiments:
  uncertainty: {intensity: 0.3, range: [0.0, 0.9]}
  wind: {intensity: 2.0, range: [0.0, 30.0]}
  force: {intensity: 5.0, range: [0.0, 100.0]}
  torque: {intensity: 0.5, range: [0.0, 20.0]}
  rotor_efficiency: {intensity: 0.2, range: [0.0, 1.0]}
  delay: {intensity: 0.02, range: [0.0, 0.3]}
