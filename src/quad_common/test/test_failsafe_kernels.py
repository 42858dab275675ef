"""The failsafe's whole-update kernels (quad_position_ctrl.failsafe, quad_attitude_ctrl.failsafe)
equal the wrapper classes the nodes and the direct loop run, in Python and compiled, float for float.

The inputs are recorded while the direct loop flies ``hover`` (measured state from motion
capture, both failsafes on) through a motion-capture dropout (the position loop holds open loop,
lands, recovers); the replay then also makes the reference, the attitude setpoints and the
attitude loop's measured state stale over windows (the newest valid one held, its stamp ageing),
so every branch runs: hold and land with the state valid and lost, and recovery. A fresh wrapper
and the kernel (the batched loop's call, its state in a tuple) take the same inputs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import pytest

from quad_attitude_ctrl.controller import NO_FILTER
from quad_attitude_ctrl.failsafe import (
    INITIAL_STATE,
    AttitudeFailsafe,
    attitude_failsafe_update,
    se3_attitude_failsafe_update,
)
from quad_common.failsafe import MODES
from quad_common.kernels import jit
from quad_position_ctrl.failsafe import (
    PositionFailsafe,
    initial_state,
    position_failsafe_update,
    se3_position_failsafe_update,
)
from quadsim.sim.config import graph_config
from quadsim.sim.flight import fly
from quadsim.sim.scenario import load_scenario

pytestmark = pytest.mark.slow  # compiles the four kernels

MOCAP = ["sensors.measured.source=mocap", "sensors.measured.rate_hz=1000.0"]
FAILSAFE = ["controller.position.failsafe.enabled=true", "controller.attitude.failsafe.enabled=true"]
DROPOUT = "sensors.faults=[{sensor: mocap, kind: dropout, start: 1.0, end: 4.0}]"
REF_STALE = (5.0, 8.0)
"""The reference held (s): hold at the hold point, land (it sinks), recovery."""
ATT_SP_STALE = (5.5, 8.5)
"""The attitude and thrust setpoints held."""
ATT_ODOM_STALE = (0.5, 3.0)
"""The attitude loop's measured state held: open-loop hold and land."""


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, tuple):
        return isinstance(b, tuple) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, float) or isinstance(b, float):
        fa, fb = float(a), float(b)
        if math.isnan(fa):
            return math.isnan(fb)
        return fa == fb and math.copysign(1.0, fa) == math.copysign(1.0, fb)
    return bool(a == b)


def _compiled(k: Callable[..., Any], arity: int) -> Callable[..., Any]:
    names = ", ".join(f"a{i}" for i in range(arity))
    scope: dict[str, Any] = {"K": k}
    exec(f"def call({names}):\n    return K({names})\n", scope)
    return jit(scope["call"])


def _record(law: str, monkeypatch: pytest.MonkeyPatch) -> tuple[Any, list[tuple], list[tuple]]:
    over = [*MOCAP, *FAILSAFE, DROPOUT]
    if law == "se3":
        over.append("controller.type=se3")
    sc = load_scenario("hover", over, duration=9.0)
    pos: list[tuple] = []
    att: list[tuple] = []
    p_update, a_update = PositionFailsafe.update, AttitudeFailsafe.update

    def p_rec(self: PositionFailsafe, *args: Any) -> Any:
        pos.append(args)
        return p_update(self, *args)

    def a_rec(self: AttitudeFailsafe, *args: Any) -> Any:
        att.append(args)
        return a_update(self, *args)

    monkeypatch.setattr(PositionFailsafe, "update", p_rec)
    monkeypatch.setattr(AttitudeFailsafe, "update", a_rec)
    fly(sc)
    monkeypatch.undo()
    return sc, pos, att


def _stale(calls: list[tuple], windows: dict[int, tuple[float, float]]) -> list[tuple]:
    """``calls`` with input j (by position after the stamp) held over its window (s)."""
    last: dict[int, Any] = {}
    out = []
    for call in calls:
        stamp = call[0]
        args = list(call)
        for j, (t0, t1) in windows.items():
            if t0 <= stamp * 1e-9 < t1 and j in last:
                args[j] = last[j]
            else:
                last[j] = args[j]
        out.append(tuple(args))
    return out


def _modes(codes: list[int]) -> set[str]:
    return {MODES[c].value for c in codes}


@pytest.mark.parametrize("law", ["paper", "se3"])
def test_position_failsafe_update_equals_the_wrapper(law: str, monkeypatch: pytest.MonkeyPatch) -> None:
    sc, calls, _ = _record(law, monkeypatch)
    calls = _stale(calls, {2: REF_STALE})
    cfg = graph_config(sc).position
    wrapper = cfg.make_controller()
    assert isinstance(wrapper, PositionFailsafe)
    fresh = cfg.make_controller()
    fc, lc = fresh.coefficients, fresh.law.coefficients
    kernel = se3_position_failsafe_update if law == "se3" else position_failsafe_update
    compiled = _compiled(kernel, 13 if law == "se3" else 16)
    state = initial_state(cfg.nominal)
    est = integ = (0.0, 0.0, 0.0)
    if law == "paper":
        ac = fresh.law.bound.coefficients
        est, integ = fresh.law.bound.estimate, fresh.law.bound.integral
    codes = []
    for stamp, odom, ref in calls:
        out = wrapper.update(stamp, odom, ref)
        o, r = odom, ref
        fields = (o.position, o.orientation, o.linear_velocity, o.stamp_ns,
                  r.position, r.orientation, r.velocity, r.acceleration, r.stamp_ns, stamp)  # fmt: skip
        args = (fc, lc, state, *fields) if law == "se3" else (fc, lc, ac, state, est, integ, *fields)
        want = kernel(*args)
        got = compiled(*args)
        assert _same(want, got), (stamp, want, got)
        angles, u1, clamped, e1 = want[:4]
        if law == "se3":
            state, code = want[4], want[5]
        else:
            est, integ, state, code = want[4:]
            assert _same(est, out.adaptation.estimate) and _same(integ, wrapper.law.bound.integral)
        assert _same((angles, u1, clamped, e1), (out.attitude.angles, out.thrust.thrust,
                                                 out.tilt_clamped, out.position_error)), stamp  # fmt: skip
        assert MODES[code].value == out.mode and _same(state, wrapper.state), stamp
        codes.append(code)
    assert _modes(codes) == {"nominal", "hold", "land"}
    # open-loop hold and land (the state lost), closed-loop ones (the reference lost), recoveries
    lost = [c for (s, _o, _r), c in zip(calls, codes, strict=True) if 1.0 <= s * 1e-9 < 4.0]
    held = [c for (s, _o, _r), c in zip(calls, codes, strict=True) if REF_STALE[0] <= s * 1e-9 < REF_STALE[1]]
    assert {"hold", "land"} <= _modes(lost) and {"hold", "land"} <= _modes(held)
    assert codes[-1] == 0


@pytest.mark.parametrize("law", ["paper", "se3"])
def test_attitude_failsafe_update_equals_the_wrapper(law: str, monkeypatch: pytest.MonkeyPatch) -> None:
    sc, _, calls = _record(law, monkeypatch)
    calls = _stale(calls, {1: ATT_ODOM_STALE, 2: ATT_SP_STALE, 3: ATT_SP_STALE})
    cfg = graph_config(sc).attitude
    wrapper = cfg.make_controller()
    assert isinstance(wrapper, AttitudeFailsafe)
    fresh = cfg.make_controller()
    fc, lc, mc = fresh.coefficients, fresh.law.coefficients, fresh.law.mixer.coefficients
    filt = fresh.law.filter.coefficients if fresh.law.filter is not None else NO_FILTER
    kernel = se3_attitude_failsafe_update if law == "se3" else attitude_failsafe_update
    compiled = _compiled(kernel, 16 if law == "se3" else 20)
    state = INITIAL_STATE
    fx = fxd = est = integ = (0.0, 0.0, 0.0)
    started = False
    if law == "paper":
        ac = fresh.law.bound.coefficients
        est, integ = fresh.law.bound.estimate, fresh.law.bound.integral
    codes = []
    for stamp, odom, sp, thrust in calls:
        out = wrapper.update(stamp, odom, sp, thrust)
        o = odom
        if law == "se3":
            args = (fc, lc, mc, filt, state, fx, fxd, started, o.orientation, o.angular_velocity, o.stamp_ns,
                    sp.angles, sp.stamp_ns, thrust.thrust, thrust.stamp_ns, stamp)  # fmt: skip
        else:
            args = (fc, lc, ac, mc, filt, state, est, integ, fx, fxd, started, o.orientation,
                    o.angular_velocity, o.position[2], o.stamp_ns, sp.angles, sp.stamp_ns, thrust.thrust,
                    thrust.stamp_ns, stamp)  # fmt: skip
        want = kernel(*args)
        got = compiled(*args)
        assert _same(want, got), (stamp, want, got)
        if law == "se3":
            m, torque, e3, _er, _eo, fx, fxd, started, u1, state, code = want
        else:
            m, torque, e3, est, integ, fx, fxd, started, u1, state, code = want
            assert _same(est, out.adaptation.estimate) and _same(integ, wrapper.law.bound.integral)
        assert _same((m, torque, u1, e3), (tuple(out.mix), out.wrench.torque, out.wrench.thrust,
                                           out.attitude_error)), stamp  # fmt: skip
        if wrapper.law.filter is not None:
            assert _same((fx, fxd), (wrapper.law.filter.x, wrapper.law.filter.xd))
        assert MODES[code].value == out.mode and _same(state, wrapper.state), stamp
        codes.append(code)
    lost = [c for (s, *_), c in zip(calls, codes, strict=True) if ATT_ODOM_STALE[0] <= s * 1e-9 < 3.0]
    held = [c for (s, *_), c in zip(calls, codes, strict=True) if ATT_SP_STALE[0] <= s * 1e-9 < 8.5]
    assert {"hold", "land"} <= _modes(lost) and {"hold", "land"} <= _modes(held)
    assert codes[-1] == 0
