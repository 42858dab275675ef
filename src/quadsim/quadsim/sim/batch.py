"""The direct loop vectorised over vehicles: many perturbed runs of one scenario stepped together.

:func:`fly_batch` flies N scenarios that share a :func:`structure` (the same step, length, loop
decimations, controller type, enabled features, schedule term kinds and reference) as numpy
arrays of shape (N,) per scalar component (grouped as (3, N) / (4, N) where the same formula acts
on every axis), and returns one :class:`quadsim.sim.flight.FlightResult` per scenario whose
:class:`~quadsim.sim.flight.FlightLog` holds the values :func:`quadsim.sim.flight.fly` logs, float for float.

Exactness. Every per-vehicle number goes through the operations of the scalar cores in the same
order (``quad_dynamics.plant.Plant.step`` and ``.._contact``, ``DynamicsCore._prepare`` and
``.check``, the schedules' ``value``, ``PositionController.update``, ``AttitudeController.update``
with its ``CommandFilter``, ``AdaptiveBound``, ``Mixer.mix``): numpy's float64 ``+ - * /`` and
``sqrt`` round like Python floats, branches become masks that pick the same value, and
``w |w|`` is ``w * abs(w)`` (the same product for every w, signed zeros included). numpy's
``arcsin`` and ``arctan2`` are not libm's (they differ in the last bit on a few per cent of
arguments on this machine), so those go through ``math.asin`` / ``math.atan2`` element by element
(three per vehicle and step: cheap next to the rest). ``np.sin`` / ``np.cos`` equal ``math.sin`` /
``math.cos`` here; that is checked once at import and, where it does not hold, the element-wise
``math`` functions are used instead. ``math.remainder(x, 2 pi)`` is ``x - n 2 pi`` with
``n = rint(x / 2 pi)`` where that is provably exact (``|n| <= 2`` and the result inside
``(-pi, pi)``), ``math.remainder`` otherwise. The constants (sliding weights, filter
coefficients, mixer factors, ``tan(max_tilt)``, ...) are read from the cores built for each
vehicle, so they are the same floats.

What is not batched (:func:`unsupported` says so, naming the key; the sweep then flies such a
run on ``fly``): measured state sources other than ``truth`` (and the measured state switched
off), Dryden turbulence, random schedule terms (force, torque, gusts), controller types other
than ``adaptive`` and ``pd``, and any parameter field this module does not know of that is set
away from its default. With the ``truth`` source the measured state is the plant state itself:
``MeasuredState`` draws no velocity noise for it (``velocity_noise_std`` and the other sensors
leave every logged value unchanged), so there is no random number to reproduce.

Stopping. A vehicle whose state leaves the envelope (``DynamicsCore.check``) stops at that step
with its status, its log ends there, and it is dropped from the arrays; the others fly on.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Hashable, Sequence
from typing import Any

import numpy as np

from quad_attitude_ctrl.controller import AttitudeController, AttitudeCtrlParams
from quad_common.adaptive import AdaptiveParams
from quad_common.frames import matrix_from_quat
from quad_common.vehicle import VehicleParams
from quad_dynamics.core import EnvelopeParams, EnvironmentParams, Status
from quad_dynamics.plant import (
    InertiaDrift,
    InitialState,
    MotorParams,
    PayloadStep,
    Plant,
    PlantParams,
    RotorEfficiency,
)
from quad_dynamics.schedules import (
    ConstantTerm,
    ImpulseTerm,
    RampTerm,
    ScheduleParams,
    SineTerm,
    StepTerm,
    axis_index,
)
from quad_dynamics.wind import WindParams
from quad_position_ctrl.controller import PositionController, PositionCtrlParams
from quad_reference.trajectories import make_reference, to_wire
from quad_sensors.measured import MeasuredParams
from quad_sensors.mocap import latency_steps
from quadsim.sim.config import graph_config
from quadsim.sim.flight import FlightLog, FlightResult
from quadsim.sim.highband import HighBandBatch
from quadsim.sim.scenario import ControllerParams, Scenario

__all__ = ["BatchError", "fly_batch", "structure", "unsupported"]


class BatchError(ValueError):
    """The scenarios cannot fly in one batch, or one uses a feature that is not batched; the
    message starts with the scenario key."""


# --------------------------------------------------------------------------------------------
# What can be batched
# --------------------------------------------------------------------------------------------

_BATCHED_TYPES = ("adaptive", "adaptive_integral", "pd")
"""Controller types the batched path flies."""
_TERMS = (ConstantTerm, StepTerm, ImpulseTerm, RampTerm, SineTerm)
"""Schedule term kinds the batched path evaluates."""


def _names(text: str) -> frozenset[str]:
    return frozenset(text.split())


_KNOWN_FIELDS: dict[type, frozenset[str]] = {
    Scenario: _names(
        "name description duration dt seed plant environment envelope sensors reference controller"
        # telemetry_rate changes what a bag holds, not the flight; rotorpy is for --plant rotorpy
        " telemetry_rate rotorpy"
    ),
    PlantParams: _names(
        "vehicle linear_drag angular_drag rotor_inertia air_angular_velocity motor ground"
        " inertia_drift payload initial rotor_efficiency"
    ),
    VehicleParams: _names(
        "mass inertia arm_length lift_coefficient drag_torque_coefficient gravity"
        " min_rotor_speed max_rotor_speed"
    ),
    MotorParams: _names("lag_enabled time_constant limits_enabled"),
    InertiaDrift: _names("enabled t_start t_end inertia_end"),
    PayloadStep: _names("enabled time mass inertia"),
    InitialState: _names("position yaw"),
    RotorEfficiency: _names("enabled time factors"),
    EnvironmentParams: _names("wind force torque"),
    WindParams: _names("mean gusts turbulence"),
    ScheduleParams: _names("terms"),
    EnvelopeParams: _names("max_distance max_speed max_body_rate"),
    MeasuredParams: _names("enabled rate_hz source velocity_source velocity_noise_std velocity_tau delay"),
    # se3: the gains of ``type: se3`` (being added), unused by the adaptive and pd laws
    ControllerParams: _names("type nominal position attitude se3 integral"),
    PositionCtrlParams: _names("rate kp kd k1 adaptive max_tilt min_vertical_force mapping_yaw"),
    AttitudeCtrlParams: _names(
        "rate kp kd adaptive filter_frequency filter_damping mixer_limits mixer_priority"
    ),
    AdaptiveParams: _names(
        "enabled gamma lyapunov_weight shape boundary_layer robust_sign initial minimum maximum"
        " integral_gain integral_limit dead_zone hold_when_saturated ground_hold_height leakage"
    ),
    ConstantTerm: _names("axis kind value"),
    StepTerm: _names("axis kind t0 value"),
    ImpulseTerm: _names("axis kind t0 width value"),
    RampTerm: _names("axis kind t0 t1 v0 v1"),
    SineTerm: _names("axis kind amplitude frequency_hz phase offset"),
}
"""The fields of each parameter class this module reproduces; any other field must keep its default."""


def _unknown_field(obj: Any, key: str) -> str | None:
    """A reason when ``obj`` is of a class not listed, or sets a field not listed away from its default."""
    known = _KNOWN_FIELDS.get(type(obj))
    if known is None:
        return f"{key}: {type(obj).__name__} is not batched"
    for f in dataclasses.fields(obj):
        if f.name in known:
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            return f"{key}.{f.name} is not batched"
        if getattr(obj, f.name) != default:
            return f"{key}.{f.name} is not batched"
    return None


def _schedules(sc: Scenario) -> tuple[tuple[str, ScheduleParams], ...]:
    env = sc.environment
    return (
        ("environment.wind.gusts", env.wind.gusts),
        ("environment.force", env.force),
        ("environment.torque", env.torque),
    )


def unsupported(scenario: Scenario) -> str | None:
    """None when :func:`fly_batch` reproduces ``scenario`` exactly, else a one-line reason that
    starts with the scenario key (e.g. ``sensors.measured.source: mocap is not batched``)."""
    sc = scenario
    ctype = sc.controller.type
    if ctype not in _BATCHED_TYPES:
        return f"controller.type: {ctype} is not batched"
    m = sc.sensors.measured
    if not m.enabled:
        return "sensors.measured.enabled: false (no measured state) is not batched"
    if m.source != "truth":
        return f"sensors.measured.source: {m.source} is not batched"
    wind = sc.environment.wind
    if wind.turbulence.enabled:
        return "environment.wind.turbulence: Dryden turbulence is not batched"
    for key, sched in _schedules(sc):
        for i, term in enumerate(sched.terms):
            if not isinstance(term, _TERMS):
                kind = getattr(term, "kind", type(term).__name__)
                return f"{key}.terms[{i}].kind: {kind} terms are not batched"
    c = sc.controller
    eff = c.effective()
    p = sc.plant
    checks: list[tuple[Any, str]] = [
        (sc, "scenario"),
        (p, "plant"),
        (p.vehicle, "plant.vehicle"),
        (p.motor, "plant.motor"),
        (p.inertia_drift, "plant.inertia_drift"),
        (p.payload, "plant.payload"),
        (p.initial, "plant.initial"),
        (p.rotor_efficiency, "plant.rotor_efficiency"),
        (sc.environment, "environment"),
        (wind, "environment.wind"),
        (sc.envelope, "envelope"),
        (m, "sensors.measured"),
        (c, "controller"),
        (c.nominal, "controller.nominal"),
        (c.position, "controller.position"),
        (c.position.adaptive, "controller.position.adaptive"),
        (c.attitude, "controller.attitude"),
        (c.attitude.adaptive, "controller.attitude.adaptive"),
        (eff.position.adaptive, "controller.position.adaptive (as flown)"),
        (eff.attitude.adaptive, "controller.attitude.adaptive (as flown)"),
    ]
    for key, sched in _schedules(sc):
        checks.append((sched, key))
        checks.extend((term, f"{key}.terms[{i}]") for i, term in enumerate(sched.terms))
    for obj, key in checks:
        why = _unknown_field(obj, key)
        if why is not None:
            return why.removeprefix("scenario.")
    return None


def _layer(eps: float) -> str:
    return "sat(S/eps)" if eps > 0.0 else "sign(S)"


def _on(x: float) -> str:
    return "on" if x > 0.0 else "off"


def _integral(a: AdaptiveParams) -> str:
    on = any(g > 0.0 and lim > 0.0 for g, lim in zip(a.integral_gain, a.integral_limit, strict=True))
    return "on" if a.enabled and on else "off"


def structure(scenario: Scenario) -> Hashable:
    """What must be equal for scenarios to fly in one batch: a tuple of (scenario key, value).

    The step, the number of steps, the loop decimations, the controller type and every switch
    that selects a different formula (adaptation on/off, its shape, boundary layer or sign, the
    command filter on/off, mixer limits, mapping yaw, motor lag and limits, ground, turbulence),
    the kind and axis of every schedule term, the measured-state source and the reference.
    Every other number may differ between the vehicles of a batch: masses, inertias, drags,
    coefficients, rotor limits, wind mean, term values, inertia drift and payload (on or off and
    their values), nominal model, gains, adaptive parameters, filter frequency and damping,
    tilt limit, envelope, initial position and yaw, noise settings, seed.
    """
    sc = scenario
    r = sc.rates()
    c = sc.controller
    ctrl = c.effective() if c.type in _BATCHED_TYPES else c
    pa, aa = ctrl.position.adaptive, ctrl.attitude.adaptive
    p = sc.plant
    m = sc.sensors.measured
    items: list[tuple[str, Hashable]] = [
        ("dt", sc.dt),
        ("duration", f"{sc.steps} steps"),
        ("controller.position.rate", r.position),
        ("controller.attitude.rate", r.attitude),
        ("sensors.measured.rate_hz", r.measured),
        ("sensors.measured.enabled", m.enabled),
        ("sensors.measured.source", m.source),
        ("sensors.measured.delay", m.delay),
        ("controller.type", c.type),
        ("controller.position.adaptive.enabled", pa.enabled),
        ("controller.position.adaptive.shape", pa.shape),
        ("controller.position.adaptive.boundary_layer", _layer(pa.boundary_layer)),
        ("controller.position.adaptive.integral", _integral(pa)),
        ("controller.position.adaptive.dead_zone", pa.dead_zone),
        ("controller.position.adaptive.hold_when_saturated", pa.hold_when_saturated),
        ("controller.position.adaptive.ground_hold_height", _on(pa.ground_hold_height)),
        ("controller.position.adaptive.leakage", _on(pa.leakage)),
        ("controller.position.mapping_yaw", ctrl.position.mapping_yaw),
        ("controller.attitude.adaptive.enabled", aa.enabled),
        ("controller.attitude.adaptive.shape", aa.shape),
        ("controller.attitude.adaptive.boundary_layer", _layer(aa.boundary_layer)),
        ("controller.attitude.adaptive.integral", _integral(aa)),
        ("controller.attitude.adaptive.dead_zone", aa.dead_zone),
        ("controller.attitude.adaptive.hold_when_saturated", aa.hold_when_saturated),
        ("controller.attitude.adaptive.ground_hold_height", _on(aa.ground_hold_height)),
        ("controller.attitude.adaptive.leakage", _on(aa.leakage)),
        ("controller.attitude.filter_frequency", "on" if ctrl.attitude.filter_frequency > 0.0 else "off"),
        ("controller.attitude.mixer_limits", ctrl.attitude.mixer_limits),
        ("controller.attitude.mixer_priority", ctrl.attitude.mixer_priority),
        ("plant.motor.lag_enabled", p.motor.lag_enabled),
        ("plant.motor.limits_enabled", p.motor.limits_enabled),
        ("plant.ground", p.ground),
        ("plant.rotor_efficiency.enabled", p.rotor_efficiency.enabled),
        ("environment.wind.turbulence", sc.environment.wind.turbulence.enabled),
    ]
    for key, sched in _schedules(sc):
        kinds = tuple((getattr(t, "kind", type(t).__name__), axis_index(t.axis)) for t in sched.terms)
        items.append((f"{key}.terms", kinds))
    items.append(("reference", sc.reference))
    return tuple(items)


# --------------------------------------------------------------------------------------------
# Element-wise functions that must round like libm
# --------------------------------------------------------------------------------------------


def _map1(fn: Callable[[float], float]) -> Callable[[np.ndarray], np.ndarray]:
    def f(x: np.ndarray) -> np.ndarray:
        return np.fromiter(map(fn, x.ravel().tolist()), np.float64, x.size).reshape(x.shape)

    return f


def _map2(fn: Callable[[float, float], float]) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    def f(y: np.ndarray, x: np.ndarray) -> np.ndarray:
        out = np.fromiter(map(fn, y.ravel().tolist(), x.ravel().tolist()), np.float64, y.size)
        return out.reshape(y.shape)

    return f


_asin = _map1(math.asin)
_atan2 = _map2(math.atan2)


def _same_as_math(npf: Callable[[np.ndarray], np.ndarray], mf: Callable[[float], float]) -> bool:
    """Whether ``npf`` rounds like ``mf`` on a spread of arguments (sizes 1 to 4096)."""
    rng = np.random.default_rng(12345)
    for scale in (1e-6, 0.01, 1.0, 3.2, 40.0, 300.0):
        for n in (1, 7, 64, 4096):
            x = rng.uniform(-scale, scale, n)
            if not np.array_equal(npf(x), np.fromiter(map(mf, x.tolist()), np.float64, n)):
                return False
    return True


_sin: Callable[[np.ndarray], np.ndarray] = np.sin if _same_as_math(np.sin, math.sin) else _map1(math.sin)
_cos: Callable[[np.ndarray], np.ndarray] = np.cos if _same_as_math(np.cos, math.cos) else _map1(math.cos)

_TWO_PI = 2.0 * math.pi
_PI = math.pi  # == _TWO_PI / 2 exactly


def _remainder_2pi(x: np.ndarray) -> np.ndarray:
    """``math.remainder(x, 2 pi)`` element-wise, float for float.

    With n = rint(x / 2 pi): n = 0 gives x itself; for |n| <= 2 the product n 2 pi is exact and,
    when the rounded difference lies strictly inside (-pi, pi) and is not zero, so does the exact
    one (rounding is monotonic and pi is a float), which is then the remainder and representable:
    the subtraction returns it exactly. Every other element goes to ``math.remainder``.
    """
    n = np.rint(x / _TWO_PI)
    zero = n == 0.0
    r = np.where(zero, x, x - n * _TWO_PI)
    bad = ~zero & ((np.abs(n) > 2.0) | ~(np.abs(r) < _PI) | (r == 0.0))
    if bad.any():
        idx = np.flatnonzero(bad)
        r[idx] = [math.remainder(v, _TWO_PI) for v in x[idx].tolist()]
    return r


def _clip(x: np.ndarray, lo: Any, hi: Any) -> np.ndarray:
    """``lo if x < lo else (hi if x > hi else x)``."""
    return np.where(x < lo, lo, np.where(x > hi, hi, x))


# --------------------------------------------------------------------------------------------
# The batch
# --------------------------------------------------------------------------------------------

_BLOCK = 256
"""Steps of exogenous inputs evaluated at once."""

_STATUS = (Status.RUNNING, Status.NONFINITE, Status.FLYAWAY, Status.OVERSPEED, Status.OVERSPIN)

# Rows of the exogenous block (per step): wind 0-2, force 3-5, torque 6-8, mass 9, inertia 10-12.
_EXO_ROWS = 13


def _col(values: Sequence[float]) -> np.ndarray:
    return np.array(values, dtype=np.float64)


def _cols(rows: Sequence[Sequence[float]]) -> np.ndarray:
    """(len(rows[0]), N) from N rows."""
    return np.array(rows, dtype=np.float64).T.copy()


class _Adaptive:
    """Per-vehicle constants of one loop's AdaptiveBound, as (3, N) / (N,) arrays."""

    def __init__(self, bounds: list[Any], dts: list[float]) -> None:
        b0 = bounds[0]
        self.on = b0.on
        self.scalar = b0._scalar
        self.layer = b0._eps > 0.0
        self.p12 = _cols([b.p12 for b in bounds])
        self.p22 = _cols([b.p22 for b in bounds])
        self.eps = _col([b._eps for b in bounds])
        self.gdt = _col([b._gamma * dt for b, dt in zip(bounds, dts, strict=True)])
        self.lo = _cols([b._lo for b in bounds])
        self.hi = _cols([b._hi for b in bounds])
        self.sgn = _col([b._sgn for b in bounds])
        self.estimate = _cols([b.estimate for b in bounds])
        self.integral_on = b0._integral_on
        self.dead_zone = b0._dz
        self.gidt = _cols([tuple(g * dt for g in b._gi) for b, dt in zip(bounds, dts, strict=True)])
        self.il = _cols([b._il for b in bounds])
        self.integral = _cols([b.integral for b in bounds])
        self.holds = b0.holds
        self.ground = b0.ground_height > 0.0
        self.ground_height = _col([b.ground_height for b in bounds])
        self.leak = b0._leak > 0.0
        self.leakdt = _col([b._leak * dt for b, dt in zip(bounds, dts, strict=True)])
        self.initial = _cols([b.params.initial for b in bounds])

    fields = (
        "p12", "p22", "eps", "gdt", "lo", "hi", "sgn", "estimate", "gidt", "il", "integral",
        "ground_height", "leakdt", "initial",
    )  # fmt: skip

    def compact(self, keep: np.ndarray) -> None:
        for name in self.fields:
            setattr(self, name, getattr(self, name)[..., keep])

    def robust(self, s: np.ndarray) -> np.ndarray | float:
        """``AdaptiveBound.robust`` on (3, N) sliding variables."""
        if not self.on:
            return 0.0
        if self.layer:
            w = _clip(s / self.eps, -1.0, 1.0)
        else:
            w = np.where(s > 0.0, 1.0, np.where(s < 0.0, -1.0, 0.0))
        r = self.sgn * self.estimate * w
        return r + self.integral if self.integral_on else r

    def update(self, s: np.ndarray, sat: np.ndarray | None, z: np.ndarray) -> None:
        """``AdaptiveBound.update`` (estimate += Gamma |S| dt less the leakage, projected; the
        integral term), held where ``sat`` (3, N) S > 0 and where the altitude ``z`` (N,) is below
        the ground hold height (``AdaptiveBound.held_on_ground``)."""
        if not self.on:
            return
        est0, int0 = self.estimate, self.integral
        a = np.abs(s)
        if self.integral_on:
            self.integral = _clip(self.integral + self.gidt * s, -self.il, self.il)
        if self.dead_zone:
            a = np.where(a > self.eps, a, 0.0)
        inc = self.gdt * (a[0] + a[1] + a[2]) if self.scalar else self.gdt * a
        if self.leak:
            inc = inc - self.leakdt * (est0 - self.initial)
        self.estimate = _clip(est0 + inc, self.lo, self.hi)
        held = None
        if self.holds and sat is not None:
            held = sat * s > 0.0
            if self.scalar:
                held = np.broadcast_to(held.any(axis=0), held.shape)
        if self.ground:
            grounded = z < self.ground_height
            held = grounded if held is None else held | grounded
        if held is not None:
            self.estimate = np.where(held, est0, self.estimate)
            self.integral = np.where(held, int0, self.integral)


def _cached(cache: dict, key: Any, make: Callable[[], Any]) -> Any:
    obj = cache.get(key)
    if obj is None:
        obj = cache[key] = make()
    return obj


class _Batch:
    """State and stepping of one batch (see the module docstring)."""

    def __init__(self, scenarios: list[Scenario]) -> None:
        self.scenarios = scenarios
        sc0 = scenarios[0]
        n = len(scenarios)
        self.n_total = n
        self.ids = np.arange(n)
        self.dt = dt = sc0.dt
        self.steps = sc0.steps
        rates = sc0.rates()
        self.n_pos, self.n_att, self.n_meas = rates.position, rates.attitude, rates.measured
        configs = [graph_config(sc) for sc in scenarios]
        self.reference = make_reference(configs[0].reference.reference)
        pos_cache: dict = {}
        att_cache: dict = {}
        pcs = [
            _cached(
                pos_cache,
                (g.position.controller, g.position.nominal),
                lambda g=g: PositionController(g.position.controller, g.position.nominal),
            )
            for g in configs
        ]
        acs = [
            _cached(
                att_cache,
                (g.attitude.controller, g.attitude.nominal),
                lambda g=g: AttitudeController(g.attitude.controller, g.attitude.nominal),
            )
            for g in configs
        ]
        plants = [Plant(g.dynamics.plant, dt) for g in configs]
        self._setup_plant(plants, [g.dynamics.plant for g in configs], [g.dynamics.envelope for g in configs])
        self._setup_exogenous([g.dynamics for g in configs])
        self._setup_position(pcs)
        self._setup_attitude(acs)
        # Logs, by original vehicle index.
        self.n_updates = len(range(0, self.steps, self.n_pos))
        self.log_pos = np.zeros((n, self.n_updates, 3))
        self.log_euler = np.zeros((n, self.n_updates, 3))
        self.log_sp = np.zeros((n, self.n_updates, 3))
        self.log_thrust = np.zeros((n, self.n_updates))
        self.log_t: list[float] = []
        self.log_ref: list[tuple] = []
        self.tilt_clamps = np.zeros(n, dtype=np.int64)
        self.mixer_saturations = np.zeros(n, dtype=np.int64)
        self.attitude_updates = np.zeros(n, dtype=np.int64)
        self.log_saturated = np.zeros((n, self.n_updates), dtype=np.int64)
        self.log_updates = np.zeros((n, self.n_updates), dtype=np.int64)
        self.highband = HighBandBatch(dt, n, self.n_updates)
        # Outcome per original vehicle.
        self.status = [Status.COMPLETED] * n
        self.end_step = np.full(n, self.steps, dtype=np.int64)
        self.n_logged = np.zeros(n, dtype=np.int64)
        self.final_pos_est: list[tuple] = [(0.0, 0.0, 0.0)] * n
        self.final_att_est: list[tuple] = [(0.0, 0.0, 0.0)] * n
        self.final_pos_int: list[tuple] = [(0.0, 0.0, 0.0)] * n
        self.final_att_int: list[tuple] = [(0.0, 0.0, 0.0)] * n

    # ---------------------------------------------------------------------------- set-up

    def _setup_plant(
        self, plants: list[Plant], params: list[PlantParams], envelopes: list[EnvelopeParams]
    ) -> None:
        p0 = params[0]
        self.lag = p0.motor.lag_enabled
        self.limits = p0.motor.limits_enabled
        self.ground = p0.ground
        consts = [pl._step_constants for pl in plants]
        self.LD = _cols([c[0] for c in consts])
        self.MD = _cols([c[1] for c in consts])
        self.WA = _cols([c[2] for c in consts])
        self.g = _col([c[3] for c in consts])
        self.alpha = _col([c[4] for c in consts])
        self.arm_alpha = _col([c[5] for c in consts])
        self.alpha_d = _col([c[6] for c in consts])
        self.ir = _col([c[7] for c in consts])
        self.inv_tau = _col([c[8] for c in consts])
        self.wmin = _col([pl._wmin for pl in plants])
        self.wmax = _col([pl._wmax for pl in plants])
        self.S = _cols([pl.x for pl in plants])
        self.S_new = np.empty_like(self.S)
        self.on_ground = np.array([pl.on_ground for pl in plants], dtype=bool)
        self.max_d2 = _col([e.max_distance**2 for e in envelopes])
        self.max_v2 = _col([e.max_speed**2 for e in envelopes])
        self.max_w2 = _col([e.max_body_rate**2 for e in envelopes])
        self.cmd = np.zeros((4, len(plants)))
        self._buf_n = -1
        # Rotor efficiency (Plant.efficiency): the factors from each vehicle's first step, 1 before.
        self.eff_on = p0.rotor_efficiency.enabled
        self.eff_factors = _cols([p.rotor_efficiency.factors for p in params])
        self.eff_k = np.array([p.rotor_efficiency.first_step(self.dt) or 0 for p in params], dtype=np.int64)
        self.eff_now = np.ones_like(self.eff_factors)
        self._per_vehicle = [
            "LD", "MD", "WA", "g", "alpha", "arm_alpha", "alpha_d", "ir", "inv_tau", "wmin", "wmax",
            "S", "S_new", "on_ground", "max_d2", "max_v2", "max_w2", "cmd", "ids",
            "eff_factors", "eff_k", "eff_now",
        ]  # fmt: skip

    def _setup_exogenous(self, dyn: list[Any]) -> None:
        """Per-vehicle coefficients of wind, force/torque schedules, mass and inertia models."""
        n = len(dyn)
        plants = [d.plant for d in dyn]
        envs = [d.environment for d in dyn]
        self.exo_params: dict[str, np.ndarray] = {}
        ep = self.exo_params
        ep["mean"] = _cols([tuple(float(v) for v in e.wind.mean) for e in envs])
        self.has_gusts = bool(envs[0].wind.gusts.terms)
        self.sched_terms: dict[str, list[tuple[str, int, dict[str, np.ndarray]]]] = {}
        for name, get in (
            ("gusts", lambda e: e.wind.gusts),
            ("force", lambda e: e.force),
            ("torque", lambda e: e.torque),
        ):
            terms = []
            for i, t0 in enumerate(get(envs[0]).terms):
                ts = [get(e).terms[i] for e in envs]
                kind = t0.kind
                if kind == "constant":
                    prm = {"value": _col([float(t.value) for t in ts])}
                elif kind == "step":
                    prm = {"t0": _col([float(t.t0) for t in ts]), "value": _col([float(t.value) for t in ts])}
                elif kind == "impulse":
                    prm = {
                        "t0": _col([float(t.t0) for t in ts]),
                        "t1": _col([float(t.t0 + t.width) for t in ts]),
                        "value": _col([float(t.value) for t in ts]),
                    }
                elif kind == "ramp":
                    prm = {
                        "t0": _col([float(t.t0) for t in ts]),
                        "t1": _col([float(t.t1) for t in ts]),
                        "v0": _col([float(t.v0) for t in ts]),
                        "v1": _col([float(t.v1) for t in ts]),
                        "slope": _col(
                            [(float(t.v1) - float(t.v0)) / (float(t.t1) - float(t.t0)) for t in ts]
                        ),
                    }
                elif kind == "sine":
                    co = [t.coefficients() for t in ts]
                    prm = {"off": _col([c[0] for c in co]), "a": _col([c[1] for c in co]),
                           "w": _col([c[2] for c in co]), "ph": _col([c[3] for c in co])}  # fmt: skip
                else:  # pragma: no cover - unsupported() rejects it
                    raise BatchError(f"environment.{name}.terms[{i}].kind: {kind} terms are not batched")
                terms.append((kind, axis_index(t0.axis), prm))
            self.sched_terms[name] = terms
        # Mass model (DynamicsCore._mass_model).
        ep["pay_on"] = np.array([p.payload.enabled for p in plants], dtype=bool)
        ep["drift_on"] = np.array([p.inertia_drift.enabled for p in plants], dtype=bool)
        ep["m0"] = _col([p.vehicle.mass for p in plants])
        ep["m1"] = _col([p.vehicle.mass + p.payload.mass for p in plants])
        ep["t_pay"] = _col([p.payload.time for p in plants])
        # Inertia model (DynamicsCore._inertia_model), the same precomputed floats.
        bi = [p.vehicle.inertia for p in plants]
        ep["b"] = _cols(bi)
        ep["t_start"] = _col([p.inertia_drift.t_start for p in plants])
        ep["t_end"] = _col([p.inertia_drift.t_end for p in plants])
        ep["span"] = _col([p.inertia_drift.t_end - p.inertia_drift.t_start for p in plants])
        d = [
            tuple(e - b for e, b in zip(p.inertia_drift.inertia_end, b_, strict=True))
            for p, b_ in zip(plants, bi, strict=True)
        ]
        ep["d"] = _cols(d)
        ep["f"] = _cols(
            [tuple(b + 1.0 * dd for b, dd in zip(b_, d_, strict=True)) for b_, d_ in zip(bi, d, strict=True)]
        )
        ep["pay_i"] = _cols([p.payload.inertia for p in plants])
        self.exo = np.empty((_BLOCK, _EXO_ROWS, n))
        self.exo_start = 0
        self.exo_len = 0

    def _schedule_block(self, name: str, t: np.ndarray, out: np.ndarray) -> bool:
        """Fill out (3, B, N) with ``Schedule.value`` at the times t (B, 1); False when no terms."""
        terms = self.sched_terms[name]
        if not terms:
            return False
        acc: list[Any] = [0.0, 0.0, 0.0]
        for kind, ax, prm in terms:
            if kind == "constant":
                v = np.broadcast_to(prm["value"], (t.shape[0], prm["value"].size))
            elif kind == "step":
                v = np.where(t >= prm["t0"], prm["value"], 0.0)
            elif kind == "impulse":
                v = np.where((prm["t0"] <= t) & (t < prm["t1"]), prm["value"], 0.0)
            elif kind == "ramp":
                t0, t1 = prm["t0"], prm["t1"]
                v = np.where(
                    t <= t0, prm["v0"], np.where(t >= t1, prm["v1"], prm["v0"] + prm["slope"] * (t - t0))
                )
            else:  # sine
                v = prm["off"] + prm["a"] * _sin(prm["w"] * t + prm["ph"])
            for i in (0, 1, 2) if ax == 3 else (ax,):
                acc[i] = acc[i] + v
        for i in range(3):
            out[i] = acc[i]
        return True

    def _fill_exogenous(self, k0: int) -> None:
        """The exogenous inputs of steps k0 .. k0 + _BLOCK - 1 (DynamicsCore._prepare)."""
        b = min(_BLOCK, self.steps - k0)
        n = self.S.shape[1]
        ep = self.exo_params
        t = (np.arange(k0, k0 + b, dtype=np.float64) * self.dt)[:, None]
        e = self.exo[:b]
        tmp = np.empty((3, b, n))
        # wind = mean (+ gusts)
        if self.has_gusts and self._schedule_block("gusts", t, tmp):
            for i in range(3):
                e[:, i, :] = ep["mean"][i] + tmp[i]
        else:
            for i in range(3):
                e[:, i, :] = ep["mean"][i]
        for row, name in ((3, "force"), (6, "torque")):
            if self._schedule_block(name, t, tmp):
                for i in range(3):
                    e[:, row + i, :] = tmp[i]
            else:
                e[:, row : row + 3, :] = 0.0
        # mass and inertia: DynamicsCore._mass_model, _inertia_model (per vehicle: drift, payload)
        pay = ep["pay_on"] & (t >= ep["t_pay"]) if ep["pay_on"].any() else None
        e[:, 9, :] = ep["m0"] if pay is None else np.where(pay, ep["m1"], ep["m0"])
        drift = ep["drift_on"] & (t > ep["t_start"]) if ep["drift_on"].any() else None
        for i in range(3):
            bi = ep["b"][i]
            if drift is not None:
                s = (t - ep["t_start"]) / ep["span"]
                s = np.where(s > 1.0, 1.0, s)
                ramp = bi + s * ep["d"][i]
                ii = np.where(drift, np.where(t >= ep["t_end"], ep["f"][i], ramp), bi)
            else:
                ii = np.broadcast_to(bi, (b, n))
            if pay is not None:
                ii = np.where(pay, ii + ep["pay_i"][i], ii)
            e[:, 10 + i, :] = ii
        self.exo_start = k0
        self.exo_len = b

    def _setup_position(self, pcs: list[PositionController]) -> None:
        pc0 = pcs[0]
        self.measured_yaw = pc0._measured_yaw
        self.pos_m = _col([c.nominal.mass for c in pcs])
        self.pos_g = _col([c.nominal.gravity for c in pcs])
        self.pos_kp = _cols([c.params.kp for c in pcs])
        self.pos_kd = _cols([c.params.kd for c in pcs])
        self.pos_k1 = _cols([c.params.k1 for c in pcs])
        self.fz_min = _col([c.params.min_vertical_force * c.nominal.mass * c.nominal.gravity for c in pcs])
        self.tan_tilt = _col([c._tan_tilt for c in pcs])
        self.u1_lo = _col([c._u1_range[0] for c in pcs])
        self.u1_hi = _col([c._u1_range[1] for c in pcs])
        self.pos_bound = _Adaptive([c.bound for c in pcs], [c.dt for c in pcs])
        self.sp = np.zeros((3, len(pcs)))  # phi_d, theta_d, psi_d
        self.thrust_sp = np.zeros(len(pcs))
        self._per_vehicle += [
            "pos_m",
            "pos_g",
            "pos_kp",
            "pos_kd",
            "pos_k1",
            "fz_min",
            "tan_tilt",
            "u1_lo",
            "u1_hi",
            "sp",
            "thrust_sp",
        ]

    def _setup_attitude(self, acs: list[AttitudeController]) -> None:
        ac0 = acs[0]
        self.att_kp = _cols([c.params.kp for c in acs])
        self.att_kd = _cols([c.params.kd for c in acs])
        self.att_i = _cols([c.nominal.inertia for c in acs])
        self.att_bound = _Adaptive([c.bound for c in acs], [c.dt for c in acs])
        mx = [c.mixer for c in acs]
        self.mix_limits = mx[0]._limits
        self.thrust_first = mx[0]._thrust_first
        self.kt = _col([m._kt for m in mx])
        self.kr = _col([m._kr for m in mx])
        self.ky = _col([m._ky for m in mx])
        self.smin = _col([m._smin for m in mx])
        self.smax = _col([m._smax for m in mx])
        self.has_filter = ac0.filter is not None
        n = len(acs)
        if self.has_filter:
            fs = [c.filter for c in acs]
            self.f_p00 = _col([f._phi[0][0] for f in fs])
            self.f_p01 = _col([f._phi[0][1] for f in fs])
            self.f_p10 = _col([f._phi[1][0] for f in fs])
            self.f_p11 = _col([f._phi[1][1] for f in fs])
            self.f_g0 = _col([f._gam[0] for f in fs])
            self.f_g1 = _col([f._gam[1] for f in fs])
            self.f_wn2 = _col([f._wn2 for f in fs])
            self.f_c = _col([f._c for f in fs])
        else:
            self.f_p00 = self.f_p01 = self.f_p10 = self.f_p11 = np.zeros(n)
            self.f_g0 = self.f_g1 = self.f_wn2 = self.f_c = np.zeros(n)
        self.f_x = np.zeros((3, n))
        self.f_xd = np.zeros((3, n))
        self.f_started = False
        self._per_vehicle += [
            "att_kp", "att_kd", "att_i", "kt", "kr", "ky", "smin", "smax",
            "f_p00", "f_p01", "f_p10", "f_p11", "f_g0", "f_g1", "f_wn2", "f_c", "f_x", "f_xd",
        ]  # fmt: skip
        self.odom = np.zeros((13, n))
        self._per_vehicle += ["odom"]
        # SensorSuite's delay line (MeasuredParams.delay): the last L measured states, oldest first.
        d = self.scenarios[0].sensors.measured.delay
        self.delay_len = latency_steps(d, self.dt, "measured.delay") // self.n_meas + 1 if d > 0.0 else 0
        self.delay_line = np.zeros((self.delay_len, 13, n))
        self.delay_count = 0
        if self.delay_len:
            self._per_vehicle += ["delay_line"]
        self.use_odom = self.n_meas > 1 or self.delay_len > 0

    # ---------------------------------------------------------------------------- loops

    def _position_update(self, k: int, j: int) -> None:
        """Reference and PositionController.update for every vehicle; log entry j."""
        dt = self.dt
        ref = to_wire(self.reference.sample(k * dt), k * round(dt * 1e9))
        pd, vd, ad = ref.position, ref.velocity, ref.acceleration
        rw, rz = ref.orientation[0], ref.orientation[3]
        psi_d = (2.0 * math.atan2(rz, rw) + math.pi) % (2.0 * math.pi) - math.pi
        o = self.odom if self.use_odom else self.S
        # The measured odometry's twist is in base_link (DynamicsCore.truth) ...
        px, py, pz, vx, vy, vz, qw, qx, qy, qz = o[:10]
        vx2, vy2, vz2 = 2.0 * vx, 2.0 * vy, 2.0 * vz
        bx = (1.0 - 2.0 * (qy * qy + qz * qz)) * vx + (qx * qy + qw * qz) * vy2 + (qx * qz - qw * qy) * vz2
        by = (qx * qy - qw * qz) * vx2 + (1.0 - 2.0 * (qx * qx + qz * qz)) * vy + (qy * qz + qw * qx) * vz2
        bz = (qx * qz + qw * qy) * vx2 + (qy * qz - qw * qx) * vy2 + (1.0 - 2.0 * (qx * qx + qy * qy)) * vz
        # ... and the controller turns it back into the world frame.
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = matrix_from_quat((qw, qx, qy, qz))
        v = np.stack(
            (r00 * bx + r01 * by + r02 * bz, r10 * bx + r11 * by + r12 * bz, r20 * bx + r21 * by + r22 * bz)
        )
        e1 = np.stack((pd[0] - px, pd[1] - py, pd[2] - pz))
        e2 = np.stack((vd[0] - v[0], vd[1] - v[1], vd[2] - v[2]))
        bound = self.pos_bound
        s = bound.p12 * e1 + bound.p22 * e2
        rob = bound.robust(s)
        inner = np.array(ad)[:, None] + self.pos_k1 * v + self.pos_kp * e1 + self.pos_kd * e2 + rob
        m = self.pos_m
        fx = m * inner[0]
        fy = m * inner[1]
        fz = m * (inner[2] + self.pos_g)
        fx0, fy0 = fx, fy
        fz_min = self.fz_min
        floored = fz < fz_min
        fz = np.where(floored, fz_min, fz)
        fh = np.sqrt(fx * fx + fy * fy)
        fh_max = fz * self.tan_tilt
        over = fh > fh_max
        clamped = floored | over
        if over.any():
            scale = fh_max / fh
            fx = np.where(over, fx * scale, fx)
            fy = np.where(over, fy * scale, fy)
        # arcsin mapping
        if self.measured_yaw:
            psi_map = _atan2(r10, r00)
            sp, cp = _sin(psi_map), _cos(psi_map)
        else:
            sp, cp = math.sin(psi_d), math.cos(psi_d)
        nrm = np.sqrt(fx * fx + fy * fy + fz * fz)
        ux, uy = fx / nrm, fy / nrm
        phi_d = _asin(_clip(ux * sp - uy * cp, -1.0, 1.0))
        theta_d = _asin(_clip((ux * cp + uy * sp) / _cos(phi_d), -1.0, 1.0))
        u1 = fx * r02 + fy * r12 + fz * r22
        u1 = np.where(u1 < 0.0, 0.0, u1)
        sat = None
        if bound.holds:
            sz = np.where(floored | (u1 < self.u1_lo), -1.0, np.where(u1 > self.u1_hi, 1.0, 0.0))
            sat = np.stack((np.where(over, np.sign(fx0), 0.0), np.where(over, np.sign(fy0), 0.0), sz))
        bound.update(s, sat, pz)
        self.sp[0] = phi_d
        self.sp[1] = theta_d
        self.sp[2] = psi_d
        self.thrust_sp = u1
        # log (true state of this step)
        S = self.S
        tw, tx, ty, tz = S[6:10]
        sth = _clip(2.0 * (tw * ty - tz * tx), -1.0, 1.0)
        ids = self.ids
        self.log_t.append(k * dt)
        self.log_ref.append(pd)
        lp, le, ls = self.log_pos, self.log_euler, self.log_sp
        full = ids.size == self.n_total
        sel = slice(None) if full else ids
        lp[sel, j, :] = S[0:3].T
        le[sel, j, 0] = _atan2(2.0 * (tw * tx + ty * tz), 1.0 - 2.0 * (tx * tx + ty * ty))
        le[sel, j, 1] = _asin(sth)
        le[sel, j, 2] = _atan2(2.0 * (tw * tz + tx * ty), 1.0 - 2.0 * (ty * ty + tz * tz))
        ls[sel, j, :] = self.sp.T
        self.log_thrust[sel, j] = u1
        self.tilt_clamps[sel] += clamped
        self.log_saturated[sel, j] = self.mixer_saturations[sel]
        self.log_updates[sel, j] = self.attitude_updates[sel]
        self.highband.mark(j)

    def _attitude_update(self) -> None:
        """AttitudeController.update (filter, law (14), mixer) for every vehicle -> self.cmd."""
        o = self.odom if self.use_odom else self.S
        qw, qx, qy, qz, p, q, r = o[6:13]
        phi = _atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        theta = _asin(_clip(2.0 * (qw * qy - qz * qx), -1.0, 1.0))
        psi = _atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        cf, sf = _cos(phi), _sin(phi)
        ct, st = _cos(theta), _sin(theta)
        dpsi = (sf * q + cf * r) / ct
        dth = cf * q - sf * r
        dphi = p + st * dpsi
        sp = self.sp
        if self.has_filter:
            if not self.f_started:
                self.f_x = sp.copy()
                self.f_started = True
            x, xdot = self.f_x, self.f_xd
            ri = sp.copy()
            ri[2] = x[2] + _remainder_2pi(sp[2] - x[2])
            xn = self.f_p00 * x + self.f_p01 * xdot + self.f_g0 * ri
            xdn = self.f_p10 * x + self.f_p11 * xdot + self.f_g1 * ri
            acc = self.f_wn2 * (ri - xn) - self.f_c * xdn
            self.f_x, self.f_xd = xn, xdn
            xd, dxd, ddxd = xn, xdn, acc
        else:
            xd, dxd, ddxd = sp, np.zeros_like(sp), 0.0
        e3 = np.stack((xd[0] - phi, xd[1] - theta, _remainder_2pi(xd[2] - psi)))
        e4 = np.stack((dxd[0] - dphi, dxd[1] - dth, dxd[2] - dpsi))
        bound = self.att_bound
        s = bound.p12 * e3 + bound.p22 * e4
        rob = bound.robust(s)
        v = ddxd + self.att_kp * e3 + self.att_kd * e4 + rob
        v0, v1, v2 = v
        ix, iy, iz = self.att_i
        u2 = ix * (v0 - st * v2)
        u3 = iy * (cf * v1 + ct * sf * v2)
        u4 = iz * (-sf * v1 + cf * ct * v2)
        flags = self._mix(self.thrust_sp, u2, u3, u4)
        sat = None if flags is None else flags[0]
        clamps = None
        if bound.holds and flags is not None:
            _, rp, yaw = flags
            sg, w = np.sign, np.where
            clamps = np.stack((w(rp, sg(u2), 0.0), w(rp, sg(u3), 0.0), w(yaw, sg(u4), 0.0)))
        bound.update(s, clamps, o[2])
        ids = self.ids
        sel = slice(None) if ids.size == self.n_total else ids
        self.attitude_updates[sel] += 1
        if sat is not None:
            self.mixer_saturations[sel] += sat

    def _mix(
        self, u1: np.ndarray, u2: np.ndarray, u3: np.ndarray, u4: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Mixer.mix into self.cmd; the saturation flags (any, roll/pitch, yaw; None without limits)."""
        t = u1 * self.kt
        a = u2 * self.kr
        b = u3 * self.kr
        c = u4 * self.ky
        cmd = self.cmd
        if not self.mix_limits:
            sq = np.stack((t - b + c, t - a - c, t + b + c, t + a - c))
            neg = ~(sq >= 0.0)
            np.negative(sq, out=sq, where=neg)
            np.sqrt(sq, out=cmd)
            np.negative(cmd, out=cmd, where=neg)
            return None
        smin, smax = self.smin, self.smax
        room = smax - smin
        m = np.abs(a)
        mb = np.abs(b)
        m = np.where(mb > m, mb, m)
        rp_sat = 2.0 * m > room
        if rp_sat.any():
            scale = room / (2.0 * m)
            a = np.where(rp_sat, a * scale, a)
            b = np.where(rp_sat, b * scale, b)
            m = np.where(rp_sat, 0.5 * room, m)
        lo, hi = smin + m, smax - m
        low = t < lo
        high = ~low & (t > hi)
        if self.thrust_first:
            under = t < smin
            t = np.where(under, smin, np.where(high, hi, t))
            room_lo = t - smin
            need = low & (m > room_lo)
            if need.any():
                scale = room_lo / np.where(need, m, 1.0)
                a = np.where(need, a * scale, a)
                b = np.where(need, b * scale, b)
                rp_sat = rp_sat | need
            thrust_sat = under | high
        else:
            t = np.where(low, lo, np.where(high, hi, t))
            thrust_sat = low | high
        s1 = t - b
        s2 = t - a
        s3 = t + b
        s4 = t + a
        first = s1 >= s3
        hi13, lo13 = np.where(first, s1, s3), np.where(first, s3, s1)
        first = s2 >= s4
        hi24, lo24 = np.where(first, s2, s4), np.where(first, s4, s2)
        c_hi = smax - hi13
        v = lo24 - smin
        c_hi = np.where(v < c_hi, v, c_hi)
        c_lo = smin - lo13
        v = hi24 - smax
        c_lo = np.where(v > c_lo, v, c_lo)
        up = c > c_hi
        down = ~up & (c < c_lo)
        c = np.where(up, c_hi, np.where(down, c_lo, c))
        sq = np.stack((s1 + c, s2 - c, s3 + c, s4 - c))
        np.sqrt(np.where(sq < 0.0, 0.0, sq), out=cmd)
        yaw_sat = up | down
        return rp_sat | thrust_sat | yaw_sat, rp_sat, yaw_sat

    # ---------------------------------------------------------------------------- plant

    def _rotor_terms(
        self, w: np.ndarray, sq: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u1, 2 u1, hz) of rotor speeds w (4, N); the torques into u (3, N)."""
        np.multiply(w, np.abs(w), out=sq)
        if self.eff_on:
            sq *= self.eff_now  # x 1.0 before the loss: the same floats as no factor
        s1, s2, s3, s4 = sq
        u1 = self.alpha * (s1 + s2 + s3 + s4)
        np.multiply(self.arm_alpha, s4 - s2, out=u[0])
        np.multiply(self.arm_alpha, s3 - s1, out=u[1])
        np.multiply(self.alpha_d, s1 - s2 + s3 - s4, out=u[2])
        w1, w2, w3, w4 = w
        return u1, 2.0 * u1, self.ir * (w2 - w1 - w3 + w4)

    def _deriv(
        self,
        v: np.ndarray,
        qv: np.ndarray,
        om: np.ndarray,
        u1: np.ndarray,
        u1x2: np.ndarray,
        u: np.ndarray,
        hz: np.ndarray,
        exo: np.ndarray,
        a: np.ndarray,
        gq: np.ndarray,
        d: np.ndarray,
    ) -> None:
        """Stage derivatives of Plant.step: dv/dt into a, 2 dq/dt into gq, dOmega/dt into d."""
        qw, qx, qy, qz = qv
        p, q, r = om
        np.multiply(u1x2, qx * qz + qw * qy, out=a[0])
        np.multiply(u1x2, qy * qz - qw * qx, out=a[1])
        np.multiply(u1, 1.0 - 2.0 * (qx * qx + qy * qy), out=a[2])
        a -= self.LD * (v - exo[0:3])
        a += exo[3:6]
        a /= exo[9]
        a[2] -= self.g
        np.subtract(-qx * p - qy * q, qz * r, out=gq[0])
        np.subtract(qw * p + qy * r, qz * q, out=gq[1])
        np.add(qw * q - qx * r, qz * p, out=gq[2])
        np.subtract(qw * r + qx * q, qy * p, out=gq[3])
        ix, iy, iz = exo[10:13]
        izr = iz * r + hz
        np.subtract(q * izr, r * iy * q, out=d[0])
        np.subtract(r * ix * p, p * izr, out=d[1])
        np.subtract(p * iy * q, q * ix * p, out=d[2])
        np.subtract(u, d, out=d)
        d -= self.MD * (om - self.WA)
        d += exo[6:9]
        d /= exo[10:13]

    def _plant_step(self, exo: np.ndarray) -> None:
        """Plant.step (RK4, quaternion renormalised, ground contact) of every vehicle into S."""
        x = self.S
        n = x.shape[1]
        c = self.cmd
        if self.limits:
            c = _clip(c, self.wmin, self.wmax)
        lag = self.lag
        if not lag:
            x[13:17] = c
        pos, vel, quat, om, w = x[0:3], x[3:6], x[6:10], x[10:13], x[13:17]
        h = self.dt
        hh = 0.5 * h
        hq = 0.5 * hh
        hq4 = 0.5 * h
        h6 = h / 6.0
        h12 = 0.5 * h6
        if self._buf_n != n:
            self._buffers(n)
        sq, u, k_a, k_g, k_d = self._sq, self._u, self._ka, self._kg, self._kd
        k_w: list[np.ndarray] = []
        st_v = [vel]
        st_q = [quat]
        st_o = [om]
        st_w = [w]
        u1, u1x2, hz = self._rotor_terms(w, sq, u)
        self.plant_thrust = u1
        for i, f in enumerate((hh, hh, h)):
            self._deriv(st_v[i], st_q[i], st_o[i], u1, u1x2, u, hz, exo, k_a[i], k_g[i], k_d[i])
            st_v.append(vel + f * k_a[i])
            st_q.append(quat + (hq if i < 2 else hq4) * k_g[i])
            st_o.append(om + f * k_d[i])
            if lag:
                k_w.append((c - st_w[i]) * self.inv_tau)
                st_w.append(w + f * k_w[i])
                u1, u1x2, hz = self._rotor_terms(st_w[i + 1], sq, u)
        self._deriv(st_v[3], st_q[3], st_o[3], u1, u1x2, u, hz, exo, k_a[3], k_g[3], k_d[3])
        xn = self.S_new
        np.add(pos, h6 * (vel + 2.0 * (st_v[1] + st_v[2]) + st_v[3]), out=xn[0:3])
        np.add(vel, h6 * (k_a[0] + 2.0 * (k_a[1] + k_a[2]) + k_a[3]), out=xn[3:6])
        nq = quat + h12 * (k_g[0] + 2.0 * (k_g[1] + k_g[2]) + k_g[3])
        nw, nx, ny, nz = nq
        norm = np.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        np.negative(norm, out=norm, where=nw < 0.0)
        np.divide(nq, norm, out=xn[6:10])
        np.add(om, h6 * (k_d[0] + 2.0 * (k_d[1] + k_d[2]) + k_d[3]), out=xn[10:13])
        if lag:
            k_w.append((c - st_w[3]) * self.inv_tau)
            np.add(w, h6 * (k_w[0] + 2.0 * (k_w[1] + k_w[2]) + k_w[3]), out=xn[13:17])
        else:
            np.add(w, 0.0, out=xn[13:17])
        if self.ground:
            self._contact(xn, x, exo)
        self.S, self.S_new = xn, x

    def _buffers(self, n: int) -> None:
        """Work arrays of the RK4 stages for n vehicles."""
        self._buf_n = n
        self._sq = np.empty((4, n))
        self._u = np.empty((3, n))
        self._ka = [np.empty((3, n)) for _ in range(4)]
        self._kg = [np.empty((4, n)) for _ in range(4)]
        self._kd = [np.empty((3, n)) for _ in range(4)]

    def _contact(self, xn: np.ndarray, before: np.ndarray, exo: np.ndarray) -> None:
        """Plant._contact for the vehicles at or below z = 0."""
        down = ~(xn[2] > 0.0)
        if not down.any():
            self.on_ground[:] = False
            return
        self.on_ground[~down] = False
        idx = np.flatnonzero(down)
        xn[2, idx] = 0.0
        vz = xn[5, idx]
        xn[5, idx] = np.where(vz < 0.0, 0.0, vz)
        qx, qy = xn[7, idx], xn[8, idx]
        bz = 1.0 - 2.0 * (qx * qx + qy * qy)
        lift = self.plant_thrust[idx] * bz + exo[5, idx]
        rest = lift <= exo[9, idx] * self.g[idx]
        self.on_ground[idx[~rest]] = False
        ri = idx[rest]
        if ri.size == 0:
            return
        hold = ri[self.on_ground[ri]]
        if hold.size:
            xn[0:2, hold] = before[0:2, hold]
            xn[6:10, hold] = before[6:10, hold]
        qw, qx, qy, qz = xn[6:10, ri]
        yaw = _atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        xn[3:6, ri] = 0.0
        xn[10:13, ri] = 0.0
        # quat_from_euler(0.0, 0.0, yaw)
        cf, sf = math.cos(0.5 * 0.0), math.sin(0.5 * 0.0)
        ct, st = cf, sf
        cp, sp = _cos(0.5 * yaw), _sin(0.5 * yaw)
        xn[6, ri] = cp * ct * cf + sp * st * sf
        xn[7, ri] = cp * ct * sf - sp * st * cf
        xn[8, ri] = cp * st * cf + sp * ct * sf
        xn[9, ri] = sp * ct * cf - cp * st * sf
        self.on_ground[ri] = True

    def _check(self) -> np.ndarray | None:
        """DynamicsCore.check: None when every vehicle runs, else per vehicle the index in _STATUS."""
        px, py, pz, vx, vy, vz, qw, _, _, _, wp, wq, wr, w1, w2, w3, w4 = self.S
        total = px + py + pz + vx + vy + vz + wp + wq + wr + qw + w1 + w2 + w3 + w4
        bad = ~np.isfinite(total)
        far = px * px + py * py + pz * pz > self.max_d2
        fast = vx * vx + vy * vy + vz * vz > self.max_v2
        spin = wp * wp + wq * wq + wr * wr > self.max_w2
        if not (bad | far | fast | spin).any():
            return None
        return np.where(bad, 1, np.where(far, 2, np.where(fast, 3, np.where(spin, 4, 0))))

    # ---------------------------------------------------------------------------- run

    def _finish(self, rows: np.ndarray, step: int, codes: np.ndarray | None, logged: int) -> None:
        """Record the outcome of the active vehicles at positions ``rows``."""
        pe = self.pos_bound.estimate[:, rows].T.tolist()
        ae = self.att_bound.estimate[:, rows].T.tolist()
        pi = self.pos_bound.integral[:, rows].T.tolist()
        ai = self.att_bound.integral[:, rows].T.tolist()
        for n_row, row in enumerate(rows.tolist()):
            i = int(self.ids[row])
            self.status[i] = _STATUS[int(codes[row])] if codes is not None else Status.COMPLETED
            self.end_step[i] = step
            self.n_logged[i] = logged
            self.final_pos_est[i] = tuple(pe[n_row])
            self.final_att_est[i] = tuple(ae[n_row])
            self.final_pos_int[i] = tuple(pi[n_row])
            self.final_att_int[i] = tuple(ai[n_row])

    def _compact(self, keep: np.ndarray) -> None:
        for name in self._per_vehicle:
            setattr(self, name, getattr(self, name)[..., keep])
        self.pos_bound.compact(keep)
        self.att_bound.compact(keep)
        self.highband.compact(keep)
        ep = self.exo_params
        for key in ep:
            ep[key] = ep[key][..., keep]
        for terms in self.sched_terms.values():
            for _, _, prm in terms:
                for key in prm:
                    prm[key] = prm[key][keep]
        self.exo = self.exo[:, :, keep]

    def _delay_push(self) -> None:
        """Record the measured state of this step; the odometry is the oldest the line holds."""
        n = self.delay_len
        np.copyto(self.delay_line[self.delay_count % n], self.S[0:13])
        self.delay_count += 1
        np.copyto(self.odom, self.delay_line[self.delay_count % n if self.delay_count >= n else 0])

    def run(self) -> None:
        steps = self.steps
        n_pos, n_att, n_meas = self.n_pos, self.n_att, self.n_meas
        j = 0
        hb = self.highband
        for k in range(steps):
            if k - self.exo_start >= self.exo_len:
                self._fill_exogenous(k)
            if hb.push(self.S[13:17]):
                hb.flush(self.ids)
            if self.delay_len and k % n_meas == 0:
                self._delay_push()
            elif n_meas > 1 and k % n_meas == 0:
                np.copyto(self.odom, self.S[0:13])
            if k % n_pos == 0:
                self._position_update(k, j)
                j += 1
            if k % n_att == 0:
                self._attitude_update()
            if self.eff_on:
                self.eff_now = np.where(k >= self.eff_k, self.eff_factors, 1.0)
            self._plant_step(self.exo[k - self.exo_start])
            code = self._check()
            if code is not None:
                stop = code != 0
                hb.flush(self.ids)
                self._finish(np.flatnonzero(stop), k + 1, code, j)
                if stop.all():
                    self.ids = self.ids[:0]
                    return
                self._compact(~stop)
        hb.flush(self.ids)
        self._finish(np.arange(self.ids.size), steps, None, j)

    def results(self, wall: float) -> list[FlightResult]:
        out = []
        dt = self.dt
        for i, sc in enumerate(self.scenarios):
            n = int(self.n_logged[i])
            log = FlightLog(
                t=self.log_t[:n],
                position=list(map(tuple, self.log_pos[i, :n].tolist())),
                reference=self.log_ref[:n],
                euler=list(map(tuple, self.log_euler[i, :n].tolist())),
                setpoint=list(map(tuple, self.log_sp[i, :n].tolist())),
                thrust=self.log_thrust[i, :n].tolist(),
                tilt_clamps=int(self.tilt_clamps[i]),
                mixer_saturations=int(self.mixer_saturations[i]),
                attitude_updates=int(self.attitude_updates[i]),
                saturated=self.log_saturated[i, :n].tolist(),
                updates=self.log_updates[i, :n].tolist(),
                rotor_hf=self.highband.energy[i, :n].tolist(),
                pos_integral=self.final_pos_int[i],
                att_integral=self.final_att_int[i],
            )
            if n:
                log.pos_estimate = self.final_pos_est[i]
            if log.attitude_updates:
                log.att_estimate = self.final_att_est[i]
            steps = int(self.end_step[i])
            out.append(FlightResult(sc, self.status[i], steps, steps * dt, wall, log))
        return out


def fly_batch(scenarios: Sequence[Scenario]) -> list[FlightResult]:
    """Fly ``scenarios`` together; one FlightResult per scenario, in order, equal to ``fly``'s.

    Every result's log, status, steps and end time are those :func:`quadsim.sim.flight.fly` gives
    for that scenario alone; ``wall_time`` is the wall time of the whole batch (set-up, stepping
    and building the logs), the same for every result. BatchError (naming the key) when a
    scenario is not batched (:func:`unsupported`) or the structures differ (:func:`structure`).
    """
    wall0 = time.perf_counter()
    scs = list(scenarios)
    if not scs:
        return []
    for i, sc in enumerate(scs):
        why = unsupported(sc)
        if why is not None:
            raise BatchError(f"{why} (scenario {i}, {sc.name!r})")
    s0 = structure(scs[0])
    for i, sc in enumerate(scs[1:], 1):
        s = structure(sc)
        if s != s0:
            for (key, a), (_, b) in zip(s0, s, strict=True):  # type: ignore[arg-type]
                if a != b:
                    raise BatchError(
                        f"{key}: scenario {i} ({sc.name!r}) has {b!r}, scenario 0 ({scs[0].name!r}) "
                        f"has {a!r}; they cannot fly in one batch"
                    )
    batch = _Batch(scs)
    with np.errstate(all="ignore"):  # diverging vehicles overflow before check() drops them
        batch.run()
    results = batch.results(0.0)
    wall = time.perf_counter() - wall0
    for r in results:
        r.wall_time = wall
    return results
