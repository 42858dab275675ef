# The paper robustness benchmark (issue 27): the paper's flyable study (`paper-sim-feasible`: 1 rad/s
# circle, 4x model error, wind, motor lag and limits) and `hover-disturbed` (1.5 kg vehicle on motion
# capture under force and torque steps), for any controllers; the table of docs/results.md.
#
#   quadsim bench --suite paper                                   # the four shipped controllers
#   quadsim bench pd adaptive rotorpy.controllers.quadrotor_control:SE3Control --suite paper
#   .venv/bin/python scripts/bench_table.py out/bench/paper --write docs/results.md
#
# Every controller gets the scenario's reference and feed-forward, its nominal model and the gains
# its section of the scenario declares (controller.position / attitude / se3 / integral, or a
# plugin's params). Intensities are the same numbers on both scenarios (one is a 5 kg, the other a
# 1.5 kg vehicle: the when-to-fail column says how much each takes). Every shipped controller flies
# every cell on the batched loop; a controller of one's own does where it has an array form
# (docs/controllers.md), else the single loop (bench.json says which, per cell).
suite: paper
version: 1
scenarios: [paper-sim-feasible, hover-disturbed]
controllers: [pd, adaptive, adaptive_integral, se3]
trials: 200
seed: 0
fail_distance: 1.0
when_to_fail: {trials: 50, steps: 5}
experiments:
  uncertainty: {intensity: 0.2, range: [0.0, 0.9]}
  wind: {intensity: 1.0, range: [0.0, 16.0]}
  force: {intensity: 2.0, range: [0.0, 64.0]}
  torque: {intensity: 0.1, range: [0.0, 4.0]}
  rotor_efficiency: {intensity: 0.2, range: [0.0, 1.0]}
  delay: {intensity: 0.01, range: [0.0, 0.256]}
