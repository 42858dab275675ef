"""quadsim.sim.batched_exogenous: the batched exogenous inputs equal each vehicle's DynamicsCore's,
float for float, and each exogenous kernel compiled equals its Python form.

The reference is the scalar path itself: each vehicle's own :class:`DynamicsCore` (built as the
direct loop builds it, :class:`quadsim.sim.flight.Stages`), stepped, its ``exogenous`` read at
every step. Runs are long enough to cross a turbulence noise block (NOISE_BLOCK steps).
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest

from quad_common.kernels import jit
from quad_dynamics import core as dyn
from quad_dynamics import schedules as sch
from quad_dynamics import wind as wnd
from quad_dynamics.core import DynamicsCore
from quad_dynamics.plant import InertiaDrift, PayloadStep, PlantParams
from quad_dynamics.schedules import StepTerm
from quadsim.sim.batched_exogenous import ROWS, ExogenousBatch, unsupported
from quadsim.sim.flight import Stages
from quadsim.sim.scenario import load_raw, scenario_from_mapping, shipped_scenarios

pytestmark = pytest.mark.slow  # compiles the stage's loops and flies whole scenarios

STEPS = wnd.NOISE_BLOCK + 400
"""Steps compared: across the first turbulence noise block."""
BLOCKS = (1, 255, 256, 3000, 333)
"""Block sizes taken in turn (odd ones, one across the noise block boundary)."""


def _reference(core: DynamicsCore, steps: int) -> list[list[float]]:
    """The Exogenous the core hands its plant at steps 0 .. steps - 1, as rows of 13 floats."""
    rows = []
    rest = (0.0, 0.0, 0.0, 0.0)
    for _ in range(steps):
        e = core.exogenous
        rows.append([*e.wind, *e.force, *e.torque, e.mass, *e.inertia])
        core.step(rest)
    return rows


def _batched(eb: ExogenousBatch, steps: int, k0: int = 0) -> np.ndarray:
    out = []
    k, i = k0, 0
    while k < k0 + steps:
        b = min(BLOCKS[i % len(BLOCKS)], k0 + steps - k)
        out.append(eb.block(k, b))
        k += b
        i += 1
    return np.concatenate(out)


def _assert_equal(scenarios: list, steps: int = STEPS) -> None:
    """ExogenousBatch over the scenarios' cores equals each core, float for float (== on lists)."""
    eb = ExogenousBatch([Stages(sc).dynamics for sc in scenarios])
    got = _batched(eb, steps)
    assert got.shape == (steps, ROWS, len(scenarios))
    for i, sc in enumerate(scenarios):
        want = _reference(Stages(sc).dynamics, steps)
        assert got[:, :, i].tolist() == want, f"vehicle {i} ({sc.name})"


def _scenario(name: str, edit=None, seed: int = 0):
    data, source = load_raw(name)
    data = copy.deepcopy(data)
    data["seed"] = seed
    if edit is not None:
        edit(data)
    return scenario_from_mapping(data, source)


# ------------------------------------------------------------------------------ every term kind

TERMS = [
    {"kind": "constant", "axis": "all", "value": 0.25},
    {"kind": "step", "axis": "x", "t0": 0.5, "value": -1.5},
    {"kind": "impulse", "axis": "y", "t0": 1.0, "width": 0.25, "value": 2.0},
    {"kind": "ramp", "axis": "z", "t0": 0.2, "t1": 3.7, "v0": -0.5, "v1": 1.25},
    {"kind": "sine", "axis": 0, "amplitude": 0.7, "frequency_hz": 1.3, "phase": 0.4, "offset": -0.1},
    {"kind": "random", "axis": "y", "low": -1.0, "high": 2.0, "period": 0.37},
    {"kind": "random", "axis": "all", "low": 0.0, "high": 0.5, "period": 0.21, "tau": 0.3, "seed_offset": 3},
    {"kind": "random", "axis": "z", "low": -0.2, "high": 0.2, "period": 1.0, "tau": 0.05},
]
"""Every kind, several on one axis and on all: ``Schedule.value``'s general sum."""


def _scaled(terms: list[dict], f: float) -> list[dict]:
    """The terms with their values (not their times) times f: each vehicle its own values."""
    out = []
    for t in terms:
        t = dict(t)
        for key in ("value", "v0", "v1", "amplitude", "offset", "low", "high"):
            if key in t:
                t[key] = t[key] * f
        out.append(t)
    return out


def _everything(i: int):
    """Dryden on, gusts, force and torque with every term kind, payload and drift; vehicle i's own."""
    f = 1.0 + 0.3 * i

    def edit(data):
        env = data.setdefault("environment", {})
        env["wind"] = {
            "mean": [2.0 * f, -1.0, 0.5],
            "gusts": {"terms": _scaled(TERMS[1:], 0.5 * f)},
            "turbulence": {"sigma_u": 1.5 * f, "sigma_v": 1.0, "sigma_w": 0.5 * f, "L_u": 20.0 + i},
        }
        env["force"] = {"terms": _scaled(TERMS, f)}
        env["torque"] = {"terms": _scaled(TERMS[::-1], 0.1 * f)}
        plant = data.setdefault("plant", {})
        plant["payload"] = {
            "enabled": True,
            "time": 1.5 + 0.5 * i,
            "mass": 0.3 * f,
            "inertia": [0.01, 0.02, 0],
        }
        plant["inertia_drift"] = {
            "enabled": True,
            "t_start": 0.5,
            "t_end": 3.0 + i,
            "inertia_end": [0.3, 0.4, 1],
        }

    return _scenario("hover", edit, seed=17 + i)


def _specialised(i: int):
    """The schedules' specialised evaluators: one term on all axes (gusts), one sine per axis
    (force), one term per axis of mixed kinds (torque), constants only (gusts of vehicle 2);
    turbulence along u only, with a given airspeed, in calm air (no mean)."""
    f = 1.0 + 0.5 * i

    def edit(data):
        env = data.setdefault("environment", {})
        gusts = (
            [{"kind": "constant", "axis": "x", "value": 0.5}, {"kind": "constant", "value": -0.25}]
            if i == 2
            else [{"kind": "random", "axis": "all", "low": -1.0, "high": 1.0, "period": 0.5, "tau": 0.2}]
        )
        env["wind"] = {
            "mean": [0.0, 0.0, 0.0],
            "gusts": {"terms": gusts},
            "turbulence": {"sigma_u": 1.0 * f, "airspeed": 3.0},
        }
        env["force"] = {
            "terms": [
                {"kind": "sine", "axis": ax, "amplitude": f, "frequency_hz": 0.5 + ax, "offset": 0.1 * ax}
                for ax in (2, 0, 1)
            ]
        }
        env["torque"] = {
            "terms": [
                {"kind": "ramp", "axis": "x", "t0": 0.0, "t1": 2.0, "v0": 0.0, "v1": f},
                {"kind": "random", "axis": "z", "low": 0.0, "high": f, "period": 0.1},
            ]
        }

    return _scenario("hover", edit, seed=101 + i)


def _steady(i: int):
    """No gusts and a mean with a negative zero (the wind is the mean as it is), vertical turbulence
    only on vehicle 1, no schedules on vehicle 2."""

    def edit(data):
        env = data.setdefault("environment", {})
        env["wind"] = {"mean": [-0.0, 1.0 + i, -0.0]}
        if i == 1:
            env["wind"]["turbulence"] = {"sigma_w": 0.7}
        if i == 2:
            env["force"] = env["torque"] = {"terms": []}
        else:
            env["force"] = {"terms": [{"kind": "sine", "axis": "all", "amplitude": 1.0, "offset": -0.0}]}

    return _scenario("hover", edit, seed=7 + i)


@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_shipped_scenarios(name):
    """Each shipped scenario, three vehicles of different seeds."""
    _assert_equal([_scenario(name, seed=s) for s in (0, 1, 12345)])


@pytest.mark.parametrize("make", [_everything, _specialised, _steady])
def test_variants(make):
    """Every term kind (deterministic and random), Dryden on, payload and drift; N = 3 vehicles of
    different seeds and values."""
    _assert_equal([make(i) for i in range(3)])


def test_mixed_batch():
    """Vehicles of different scenarios (structures, durations) in one batch."""
    _assert_equal([_scenario(name, seed=3) for name in sorted(shipped_scenarios())] + [_everything(1)])


def test_compact():
    """Dropping vehicles keeps the others' inputs (and their turbulence) going, float for float."""
    scs = [_everything(i) for i in range(3)] + [_scenario("outdoor-wind", seed=9)]
    eb = ExogenousBatch([Stages(sc).dynamics for sc in scs])
    first = _batched(eb, 1000)
    eb.compact(np.array([True, False, True, True]))
    assert eb.n == 3
    middle = _batched(eb, 3500, k0=1000)
    eb.compact(np.array([False, True, False]))
    last = _batched(eb, 200, k0=4500)
    for i, want in enumerate(_reference(Stages(sc).dynamics, 4700) for sc in scs):
        assert first[:, :, i].tolist() == want[:1000]
        if i != 1:
            assert middle[:, :, [0, 2, 3].index(i)].tolist() == want[1000:4500]
        if i == 2:
            assert last[:, :, 0].tolist() == want[4500:]
    eb.compact(np.zeros(1, dtype=bool))
    assert eb.block(4700, 5).shape == (5, ROWS, 0)


def test_at_step_by_step():
    """at(k): step by step, as the batched loop takes them, with a compact between two blocks' steps."""
    scs = [_everything(0), _scenario("outdoor-wind", seed=2), _specialised(1)]
    eb = ExogenousBatch([Stages(sc).dynamics for sc in scs])
    want = [_reference(Stages(sc).dynamics, 600) for sc in scs]
    for k in range(300):
        assert eb.at(k).tolist() == [list(r) for r in zip(*(w[k] for w in want), strict=True)]
        assert eb.at(k).shape == (ROWS, 3)
    eb.compact(np.array([True, False, True]))
    for k in range(300, 600):
        assert eb.at(k).tolist() == [list(r) for r in zip(want[0][k], want[2][k], strict=True)]


def test_blocks_in_order_and_cores_untouched():
    """Blocks follow each other from step 0; the cores are only read (they fly on the same)."""
    sc = _scenario("outdoor-wind", seed=5)
    core = Stages(sc).dynamics
    eb = ExogenousBatch([core])
    with pytest.raises(ValueError, match="in order"):
        eb.block(10, 5)
    got = _batched(eb, 500)
    assert _reference(core, 500) == got[:, :, 0].tolist()
    with pytest.raises(ValueError, match="step 0"):
        ExogenousBatch([core])
    out = np.full((8, ROWS, 1), np.nan)
    assert eb.block(500, 5, out=out) is not None and np.isfinite(out[:5]).all() and np.isnan(out[5:]).all()


def test_unsupported():
    """Nothing shipped is refused; a term kind or field this module does not know is, by its key."""
    for sc in [_scenario(n) for n in shipped_scenarios()] + [_everything(0), _specialised(2), _steady(1)]:
        assert unsupported(sc.plant, sc.environment) is None

    @dataclasses.dataclass(frozen=True)
    class Delayed(StepTerm):
        delay: float = 0.0

    sc = _everything(0)
    env = sc.environment
    bad = dataclasses.replace(env, torque=sch.ScheduleParams(terms=(*env.torque.terms, Delayed(delay=1.0))))
    why = unsupported(sc.plant, bad)
    assert why is not None and why.startswith(f"environment.torque.terms[{len(env.torque.terms)}]")


# ------------------------------------------------------------------------------ kernels: jit == Python


def _compiled(fn):
    return jit(lambda *args: fn(*args))


def _times(rng: np.random.Generator, marks: list[float], n: int = 400) -> list[float]:
    """Random times around the marks (and exactly on them), some negative, some far."""
    t = list(rng.uniform(-1.0, 12.0, n)) + marks + [m + d for m in marks for d in (-1e-12, 1e-12)]
    return [float(x) for x in t] + [0.0, -0.0, 1e6]


def _same(py, jt, args_list) -> None:
    for args in args_list:
        a, b = py(*args), jt(*args)
        assert a == b and repr(a) == repr(b), (args, a, b)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_schedule_kernels_compiled_equal(seed):
    rng = np.random.default_rng(seed)
    for _ in range(5):
        t0, w = float(rng.uniform(0, 5)), float(rng.uniform(0.001, 2))
        v0, v1 = (float(v) for v in rng.normal(0, 3, 2))
        cases = [
            (sch.constant_value, sch.ConstantTerm(value=v0).coefficients(), []),
            (sch.step_value, sch.StepTerm(t0=t0, value=v0).coefficients(), [t0]),
            (sch.impulse_value, sch.ImpulseTerm(t0=t0, width=w, value=v0).coefficients(), [t0, t0 + w]),
            (sch.ramp_value, sch.RampTerm(t0=t0, t1=t0 + w, v0=v0, v1=v1).coefficients(), [t0, t0 + w]),
            (
                sch.sine_value,
                sch.SineTerm(amplitude=v0, frequency_hz=w * 3, phase=v1, offset=t0).coefficients(),
                [],
            ),
        ]
        for fn, c, marks in cases:
            _same(fn, _compiled(fn), [(c, t) for t in _times(rng, marks)])
        for tau in (0.0, w / 3):
            term = sch.RandomTerm(low=-abs(v0), high=abs(v1), period=w, tau=tau, seed_offset=seed)
            ct = term.prepare(rng, 9.0)
            py = ct.function()
            jt = _compiled(sch.random_value)
            y = ct.y if ct.y.size else ct.u
            marks = [j * w for j in range(int(9.0 / w) + 2)]
            for t in _times(rng, marks):
                a, b = py(t), jt(ct.coefficients, ct.u, y, t)
                assert a == b and repr(a) == repr(b), (tau, t, a, b)
    add = _compiled(sch.add_to_axis)
    for axis in (0, 1, 2, 3):
        acc = tuple(float(v) for v in rng.normal(0, 1, 3))
        args = [(acc, axis, float(v)) for v in rng.normal(0, 1, 20)]
        _same(sch.add_to_axis, add, [*args, (acc, axis, -0.0)])


@pytest.mark.parametrize("seed", [0, 1])
def test_wind_kernels_compiled_equal(seed):
    rng = np.random.default_rng(seed)
    mean = tuple(float(v) for v in rng.normal(0, 3, 3))
    turb = wnd.DrydenParams(sigma_u=1.3, sigma_v=0.8, sigma_w=0.4, L_u=15.0, L_v=9.0, L_w=3.0)
    w = wnd.make_wind(wnd.WindParams(mean=mean, turbulence=turb), rng, 0.001)
    c = w.dryden
    step, wind = _compiled(wnd.dryden_step), _compiled(wnd.turbulent_wind)
    for _ in range(300):
        x = tuple(float(v) for v in rng.normal(0, 2, 5))
        e = tuple(float(v) for v in rng.normal(0, 0.1, 5))
        a, b = wnd.dryden_step(c, x, e), step(c, x, e)
        assert a == b, (x, e)
        s, u = tuple(float(v) for v in rng.normal(0, 3, 3)), a[0]
        assert wnd.turbulent_wind(c, s, u) == wind(c, s, u)


@pytest.mark.parametrize("seed", [0, 1])
def test_mass_inertia_kernels_compiled_equal(seed):
    rng = np.random.default_rng(seed)
    mass, inertia = _compiled(dyn.mass_at), _compiled(dyn.inertia_at)
    for _ in range(6):
        t0 = float(rng.uniform(0, 3))
        t1 = t0 + float(rng.uniform(0.01, 5))
        tp = float(rng.uniform(0, 6))
        p = PlantParams(
            inertia_drift=InertiaDrift(
                enabled=bool(rng.integers(2)),
                t_start=t0,
                t_end=t1,
                inertia_end=tuple(rng.uniform(0.1, 4, 3).tolist()),
            ),
            payload=PayloadStep(
                enabled=bool(rng.integers(2)),
                time=tp,
                mass=float(rng.uniform(-0.5, 1)),
                inertia=(0.1, 0, 0.2),
            ),
        )
        mm, im = dyn.mass_model(p), dyn.inertia_model(p)
        ts = _times(rng, [t0, t1, tp])
        _same(dyn.mass_at, mass, [(mm, t) for t in ts])
        _same(dyn.inertia_at, inertia, [(im, t) for t in ts])
        # and the kernels are PlantParams' own floats
        assert [dyn.mass_at(mm, t) for t in ts] == [p.mass_at(t) for t in ts]
        assert [dyn.inertia_at(im, t) for t in ts] == [p.inertia_at(t) for t in ts]


def test_noise_block_draws():
    """A Wind draws its turbulence noise as DrydenNoise does (the batched loop's copy of it)."""
    turb = wnd.DrydenParams(sigma_u=1.0, sigma_v=1.0, sigma_w=1.0)
    w = wnd.make_wind(wnd.WindParams(mean=(3.0, 4.0, 0.0), turbulence=turb), np.random.default_rng(4), 0.01)
    src = w.turbulence_noise()
    x = src.initial_state()
    noise = np.concatenate([src.block(), src.block()])
    c = w.dryden
    for k in range(2 * wnd.NOISE_BLOCK):
        turbulence, x = wnd.dryden_step(c, x, tuple(noise[k].tolist()))
        assert w.step() == wnd.turbulent_wind(c, w.mean, turbulence), k
    assert math.isfinite(sum(x))
