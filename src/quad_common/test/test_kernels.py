"""quad_common.kernels: every kernel compiled by numba gives its Python form's floats.

The arguments are the ones the kernels really get: each kernel is recorded while the single loop
flies shipped scenarios that reach its branches (ground contact and take-off, motor lag and
limits, the command filter, payload, Dryden wind, the integral variant, idle on the ground), then
called compiled on the same arguments. Equal means equal: the same floats, signed zeros and the
same booleans, not approximately.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from quad_common import kernels
from quad_common.kernels import hypot, jit, remainder

pytestmark = pytest.mark.slow  # compiles every kernel

_FLIGHTS = (
    ("paper-sim-feasible", ["controller.type=adaptive_integral"], 1.0),
    ("takeoff-land", ["controller.position.ground_idle=true", "controller.attitude.idle_at_zero_thrust=true"],
     3.0),
    ("outdoor-wind", [], 0.5),
    ("payload-step", ["controller.type=pd"], 0.5),
    ("indoor-attitude", ["controller.attitude.adaptive.robust_term=super_twisting"], 0.5),
)
_KEEP = 40
"""Calls kept per kernel (spread over the flights)."""


def _record(monkeypatch: pytest.MonkeyPatch) -> dict[Callable[..., Any], list[tuple]]:
    """Wrap every kernel wherever a module holds it; the recorded argument tuples per kernel."""
    calls: dict[Callable[..., Any], list[tuple]] = {k: [] for k in kernels.KERNELS}
    counts: dict[Callable[..., Any], int] = dict.fromkeys(kernels.KERNELS, 0)

    def wrap(k: Callable[..., Any]) -> Callable[..., Any]:
        def rec(*args: Any) -> Any:
            counts[k] += 1
            n = counts[k]
            if len(calls[k]) < _KEEP and (n < 10 or n % 97 == 0):
                calls[k].append(args)
            return k(*args)

        return rec

    wrappers = {k: wrap(k) for k in kernels.KERNELS}
    for mod in list(sys.modules.values()):
        name = getattr(mod, "__name__", "")
        if not name.startswith(("quad_", "quadsim")):
            continue
        for attr, value in list(vars(mod).items()):
            if callable(value) and value in wrappers:
                monkeypatch.setattr(mod, attr, wrappers[value])
    return calls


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
    exec(f"def call({names}):\n    return K({names})\n", scope)  # a jit function calling the kernel
    return jit(scope["call"])


def test_every_kernel_compiled_equals_its_python_form(monkeypatch: pytest.MonkeyPatch) -> None:
    import quadsim.sim.batch  # noqa: F401  (imports every kernel module the batch uses)
    from quadsim.sim.flight import fly
    from quadsim.sim.scenario import load_scenario

    scs = [load_scenario(name, over, duration=d) for name, over, d in _FLIGHTS]
    calls = _record(monkeypatch)
    for sc in scs:
        fly(sc)
    monkeypatch.undo()
    flown = {k: c for k, c in calls.items() if c}
    names = {f"{k.__module__}.{k.__name__}" for k in flown}
    must_fly = ("rk4_step", "contact", "position_law", "attitude_law", "command_filter", "mix", "adapt")
    for must in (*must_fly, "robust"):
        assert any(n.endswith("." + must) for n in names), must
    checked = 0
    for k, args_list in flown.items():
        by_arity: dict[int, Callable[..., Any]] = {}
        for args in args_list:
            f = by_arity.get(len(args)) or by_arity.setdefault(len(args), _compiled(k, len(args)))
            want = k(*args)
            got = f(*(tuple(a) if isinstance(a, list) else a for a in args))  # the batch passes tuples
            assert _same(want, got), (k.__name__, args, want, got)
            checked += 1
    assert checked > 200


def test_remainder_compiled_is_math_remainder_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    tp = 2.0 * math.pi
    edge = [0.0, -0.0, math.pi, -math.pi, tp, -tp, 2 * tp, 3 * math.pi, -3 * math.pi, 5 * math.pi]
    edge += [0.5 * math.pi, -0.5 * math.pi]
    edge += [math.nextafter(math.pi, 0.0), math.nextafter(math.pi, 4.0), math.nextafter(-math.pi, 0.0)]
    edge += [math.nextafter(tp, 0.0), 1e-300, -1e-300, 5e-324, 1e6 + 0.1, -7e5, 1e300]
    xs = [*rng.uniform(-20.0, 20.0, 20_000).tolist(), *rng.uniform(-1e-3, 1e-3, 1000).tolist(), *edge]
    f = _compiled(remainder, 2)
    for y in (tp, 1.0, 0.5, 3.0):
        for x in xs:
            assert _same(math.remainder(x, y), f(x, y)), (x, y)
    assert math.isnan(f(math.nan, tp))


def test_hypot_compiled_is_cpythons_bit_for_bit() -> None:
    """CPython's own hypot, not the C library's (which differs in the last bit now and then)."""
    rng = np.random.default_rng(4)
    big = rng.uniform(-7e6, 7e6, (20_000, 2)).tolist()
    wide = (rng.standard_normal((20_000, 2)) * 10.0 ** rng.uniform(-320, 300, (20_000, 2))).tolist()
    edge = [(0.0, 0.0), (-0.0, 0.0), (5e-324, 5e-324), (1e308, 1e308), (3.0, 4.0), (math.inf, math.nan)]
    f = _compiled(hypot, 2)
    for x, y in [*big, *wide, *edge]:
        assert _same(math.hypot(x, y), f(x, y)), (x, y)


def test_kernels_do_not_import_numba() -> None:
    """The nodes import the cores without numba (0.3-0.5 s of start-up): only jit loads it."""
    import subprocess

    code = (
        "import sys, quad_dynamics.core, quad_position_ctrl.config, quad_attitude_ctrl.config;"
        "import quad_sensors.sensors, quad_common.validate;"
        "print('numba' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
