# The boundary-layer study (issue 14): the robust term's layer eps against the motor time constant,
# on paper-sim-feasible, for the paper's law as tuned (adaptive: theta_hat sat(S/eps); eps = 0 is the
# printed sign(S)), the integral variant (adaptive_integral), PD and SE(3) (these two have no layer:
# they fly the same at every eps, a reference line).
#
#   quadsim sweep --spec studies/boundary-layer.yaml --out out/study-boundary-layer
#   .venv/bin/python scripts/boundary_layer_study.py out/study-boundary-layer --figure docs/figures/boundary-layer-study.png
#
# Axes of the figure: the steady altitude error (steady_error_z: mean of e_z after the transient) on
# one side, chattering on the other (saturation_after: share of inner-loop updates with the mixer
# saturated after the transient; rotor_hf_power: the true rotor speeds' mean power above 20 Hz after
# the transient, (rad/s)^2, quadsim.sim.highband). The layer is that of the position loop (law (13));
# the attitude loop keeps the scenario's.
scenario: paper-sim-feasible
runs: 1
grid:
  - keys: [controller.type]
    values: [adaptive, adaptive_integral, pd, se3]
  - keys: [controller.position.adaptive.boundary_layer, controller.integral.position.boundary_layer]
    values: [0.0, 0.005, 0.01, 0.02, 0.04]
  - keys: [plant.motor.time_constant]
    values: [0.01, 0.02, 0.04]
