"""The direct loop over many vehicles: many perturbed runs of one scenario stepped together.

:func:`fly_batch` flies N scenarios that share a :func:`structure` (the same step, length, loop
rates, measured-state timing, controller type and reference) and returns one
:class:`quadsim.sim.flight.FlightResult` per scenario whose :class:`~quadsim.sim.flight.FlightLog`
holds the values :func:`quadsim.sim.flight.fly` logs, float for float.

Nothing here restates a law. Each vehicle's cores are built as the single loop builds them
(:class:`quadsim.sim.flight.Stages`), and the batch steps them through the cores' own kernels
(:mod:`quad_common.kernels`), each vehicle with its own public coefficients, in loops over vehicles
that numba compiles: the plant's ``rk4_step``, ``contact`` and ``envelope_code``; the position and
attitude laws (paper or SE(3)) with their adaptive term, command filter and mixer, inside their
failsafes where the scenario has them; the exogenous inputs (:mod:`quadsim.sim.batched_exogenous`)
and the sensors and measured state (:mod:`quadsim.sim.batched_sensors`), each vehicle with its own
random streams drawn as its single flight draws them. numba keeps IEEE double arithmetic (no
fast-math) and calls the C library's ``sin``, ``atan2`` ... as CPython does, so every vehicle's
numbers are its single flight's (``test_batch`` compares every shipped scenario and controller,
float for float). A controller of one's own written on arrays (``batchable``) is called once per
update with every vehicle's state. Where a stage refuses a configuration, each vehicle's own
``DynamicsCore`` or ``SensorSuite`` is stepped in its place (exact, slower).

What this module keeps of its own: grouping (:func:`structure`), the loop schedule of
:func:`quadsim.sim.flight.fly` over arrays, each loop's newest valid measured state per vehicle,
dropping vehicles that leave the envelope, logging. :func:`unsupported` names what does not batch,
with its reason. When the vehicles of a batch get their first valid measured state at different
updates (a fault at the very start), the schedules differ and the batch flies vehicle by vehicle.
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Hashable, Sequence
from typing import Any

import numpy as np

from quad_attitude_ctrl.controller import NO_FILTER, attitude_law, command_filter
from quad_attitude_ctrl.failsafe import attitude_failsafe_update, se3_attitude_failsafe_update
from quad_attitude_ctrl.se3 import se3_attitude_law
from quad_common import controllers
from quad_common.adaptive import AdaptiveParams, adaptive_coefficients
from quad_common.failsafe import MODES
from quad_common.frames import euler_from_quat
from quad_common.kernels import HAVE_NUMBA, jit, kernel, vehicles
from quad_common.validate import Limits, attitude_in_bounds, odom_bounds, odom_in_bounds, predicate
from quad_common.wire import Odom
from quad_dynamics.core import STATUS_CODES, Status, envelope_code, truth_of
from quad_dynamics.plant import Exogenous, acceleration, contact, rk4_step
from quad_position_ctrl.controller import position_law
from quad_position_ctrl.failsafe import position_failsafe_update, se3_position_failsafe_update
from quad_position_ctrl.se3 import se3_position_law
from quad_reference.trajectories import to_wire
from quadsim.sim.batched_exogenous import ExogenousBatch
from quadsim.sim.batched_exogenous import unsupported as exogenous_unsupported
from quadsim.sim.batched_sensors import MeasuredBatch
from quadsim.sim.batched_sensors import structure as sensor_structure
from quadsim.sim.batched_sensors import unsupported as sensor_stage_unsupported
from quadsim.sim.flight import FlightLog, FlightResult, Stages
from quadsim.sim.highband import HighBandBatch
from quadsim.sim.scenario import Scenario

__all__ = ["BatchError", "fly_batch", "structure", "unsupported"]


class BatchError(ValueError):
    """The scenarios cannot fly in one batch, or one uses a feature that is not batched; the
    message starts with the scenario key."""


class _Desync(Exception):
    """The vehicles of a batch stopped sharing the loop schedule (one got a valid measured state
    and another not); the batch is then flown vehicle by vehicle."""


# --------------------------------------------------------------------------------------------
# What can be batched
# --------------------------------------------------------------------------------------------

_BATCHED_TYPES = ("adaptive", "adaptive_integral", "pd", "se3")
"""Controller types the batched path flies: the laws whose kernels it calls."""


@functools.lru_cache(maxsize=64)
def _array_form(spec: str, output: str) -> str | None:
    """None when the controller ``spec`` batches (a position-level class with ``batchable = True``:
    its ``update`` takes the state of many vehicles as arrays), else why not."""
    try:
        loaded = controllers.load(spec, {"output": output})
    except controllers.ControllerError as exc:
        return exc.reason
    arrays = getattr(loaded.cls, "batchable", False)
    if loaded.adapter or loaded.level is not controllers.Level.POSITION or not arrays:
        return "only a position-level class with an array form batches (batchable; docs/controllers.md)"
    return None


def unsupported(scenario: Scenario) -> str | None:
    """None when :func:`fly_batch` reproduces ``scenario`` exactly, else a one-line reason that
    starts with the scenario key (e.g. ``controller.type: se3 is not batched``)."""
    sc = scenario
    c = sc.controller
    if not HAVE_NUMBA:  # pragma: no cover - numba is pinned
        return "numba is not installed: the batched loop compiles the kernels with it"
    if c.type not in _BATCHED_TYPES:
        why = _array_form(c.type, c.output)
        if why is not None:
            return f"controller.type: {c.type} is not batched: {why}"
    if not sc.sensors.measured.enabled:
        return "sensors.measured.enabled: false (no measured state: nothing flies)"
    return None


def _hashable(value: Any) -> Hashable:
    return json.dumps(value, sort_keys=True, default=repr)


def structure(scenario: Scenario) -> Hashable:
    """What must be equal for scenarios to fly in one batch: a tuple of (scenario key, value).

    The step, the number of steps, the loop decimations, the measured state's timing (its source,
    rate, delay, the rates and latencies of the sensors behind it: when the first measured state
    arrives), the controller type (and, for a controller of one's own, its parameters and nominal
    model: one instance flies the batch), whether each loop has a failsafe, and the reference. Injected
    faults may differ: each vehicle keeps its own newest valid measured state and its stamp (a
    batch whose vehicles get their first valid state at different position updates is flown
    vehicle by vehicle instead). Everything else may
    differ between the vehicles of a batch, switches included: each vehicle runs the kernels with
    its own coefficients."""
    sc = scenario
    r = sc.rates()
    s = sc.sensors
    shipped = sc.controller.type in _BATCHED_TYPES
    m = s.measured
    items: list[tuple[str, Hashable]] = [
        ("dt", sc.dt),
        ("duration", f"{sc.steps} steps"),
        ("controller.position.rate", r.position),
        ("controller.attitude.rate", r.attitude),
        ("sensors.measured.rate_hz", r.measured),
        ("sensors.imu.rate_hz", r.imu),
        ("sensors.measured.source", m.source),
        ("sensors.measured.delay", m.delay),
        ("sensors.mocap", (s.mocap.rate_hz, s.mocap.latency) if s.mocap.enabled else None),
        ("sensors.gps.rate_hz", s.gps.rate_hz if s.gps.enabled else None),
        ("sensors.baro.rate_hz", s.baro.rate_hz if s.baro.enabled else None),
        ("controller.type", sc.controller.type),
        ("controller.params", None if shipped else _hashable(sc.controller.params)),
        ("controller.nominal", None if shipped else sc.controller.nominal),
        ("controller.position.failsafe.enabled", sc.controller.position.failsafe.enabled),
        ("controller.attitude.failsafe.enabled", sc.controller.attitude.failsafe.enabled),
        ("reference", sc.reference),
    ]
    return tuple(items)


# --------------------------------------------------------------------------------------------
# The loops over vehicles: the cores' kernels, compiled
# --------------------------------------------------------------------------------------------


@kernel
def _state_of(S, i):  # type: ignore[no-untyped-def]
    """Vehicle i's plant state, the 17-tuple of quad_dynamics.plant, from S (17, N)."""
    return (
        S[0, i], S[1, i], S[2, i], S[3, i], S[4, i], S[5, i], S[6, i], S[7, i], S[8, i],
        S[9, i], S[10, i], S[11, i], S[12, i], S[13, i], S[14, i], S[15, i], S[16, i],
    )  # fmt: skip


@kernel
def _exogenous_of(exo, i):  # type: ignore[no-untyped-def]
    """Vehicle i's exogenous inputs (quad_dynamics.plant.Exogenous) from their rows (13, N)."""
    return Exogenous(
        (exo[0, i], exo[1, i], exo[2, i]),
        (exo[3, i], exo[4, i], exo[5, i]),
        (exo[6, i], exo[7, i], exo[8, i]),
        exo[9, i],
        (exo[10, i], exo[11, i], exo[12, i]),
    )


@jit
def _plant_loop(pcs, S, cmd, exo, k, eff_k, eff, on_ground, limits, codes):  # type: ignore[no-untyped-def]
    """rk4_step, contact and envelope_code (quad_dynamics) of every vehicle: S (17, N) in place,
    the envelope code of each into ``codes``; the number of vehicles that left it."""
    stopped = 0
    for i in range(S.shape[1]):
        x = _state_of(S, i)
        e = _exogenous_of(exo, i)
        pc = pcs[i]
        eff_on = eff_k[i] >= 0 and k >= eff_k[i]
        xn, thrust, _ = rk4_step(
            pc, x, (cmd[0, i], cmd[1, i], cmd[2, i], cmd[3, i]), e, eff_on,
            (eff[0, i], eff[1, i], eff[2, i], eff[3, i]),
        )  # fmt: skip
        if pc.ground:
            xn, og = contact(pc, xn, x, thrust, e, on_ground[i])
            on_ground[i] = og
        for r in range(17):
            S[r, i] = xn[r]
        c = envelope_code(xn, limits[0, i], limits[1, i], limits[2, i])
        codes[i] = c
        if c != 0:
            stopped += 1
    return stopped


@jit
def _acceleration_loop(pcs, S, cmd, exo, k, eff_k, eff, on_ground, out):  # type: ignore[no-untyped-def]
    """quad_dynamics.plant.acceleration of every vehicle into ``out`` (3, N)."""
    for i in range(S.shape[1]):
        e = _exogenous_of(exo, i)
        x = _state_of(S, i)
        eff_on = eff_k[i] >= 0 and k >= eff_k[i]
        a = acceleration(
            pcs[i], x, (cmd[0, i], cmd[1, i], cmd[2, i], cmd[3, i]), e, eff_on,
            (eff[0, i], eff[1, i], eff[2, i], eff[3, i]), on_ground[i],
        )  # fmt: skip
        out[0, i], out[1, i], out[2, i] = a[0], a[1], a[2]


@jit
def _truth_loop(S, out):  # type: ignore[no-untyped-def]
    """quad_dynamics.core.truth_of of every vehicle into ``out`` (13, N): the ground-truth odometry."""
    for i in range(S.shape[1]):
        p, q, v, w = truth_of((S[0, i], S[1, i], S[2, i], S[3, i], S[4, i], S[5, i], S[6, i], S[7, i],
                               S[8, i], S[9, i], S[10, i], S[11, i], S[12, i]))  # fmt: skip
        out[0, i], out[1, i], out[2, i] = p
        out[3, i], out[4, i], out[5, i], out[6, i] = q
        out[7, i], out[8, i], out[9, i] = v
        out[10, i], out[11, i], out[12, i] = w


@jit
def _position_loop(pcs, acs, est, integ, odom, pd, rq, vd, ad, sp, u1, clamped):  # type: ignore[no-untyped-def]
    """quad_position_ctrl.controller.position_law of every vehicle from the measured ``odom``
    (13, N) and the reference: setpoints into ``sp`` (3, N) and ``u1``, the estimates in place."""
    for i in range(odom.shape[1]):
        angles, t, c, _, e, d, _ = position_law(
            pcs[i], acs[i], (est[0, i], est[1, i], est[2, i]), (integ[0, i], integ[1, i], integ[2, i]),
            (odom[0, i], odom[1, i], odom[2, i]), (odom[3, i], odom[4, i], odom[5, i], odom[6, i]),
            (odom[7, i], odom[8, i], odom[9, i]), pd, rq, vd, ad,
        )  # fmt: skip
        sp[0, i], sp[1, i], sp[2, i] = angles
        u1[i] = t
        clamped[i] = c
        est[0, i], est[1, i], est[2, i] = e
        integ[0, i], integ[1, i], integ[2, i] = d


@jit
def _attitude_loop(cs, acs, mcs, fcs, est, integ, fx, fxd, started, odom, sp, u1, cmd, saturated):  # type: ignore[no-untyped-def]
    """quad_attitude_ctrl.controller.attitude_law of every vehicle: rotor commands into ``cmd``
    (4, N), whether the mixer saturated into ``saturated``, estimates and filters in place."""
    for i in range(odom.shape[1]):
        m, _, _, e, d, x, xd = attitude_law(
            cs[i], acs[i], mcs[i], fcs[i],
            (est[0, i], est[1, i], est[2, i]), (integ[0, i], integ[1, i], integ[2, i]),
            (fx[0, i], fx[1, i], fx[2, i]), (fxd[0, i], fxd[1, i], fxd[2, i]), started[i],
            (odom[3, i], odom[4, i], odom[5, i], odom[6, i]), (odom[10, i], odom[11, i], odom[12, i]),
            odom[2, i], (sp[0, i], sp[1, i], sp[2, i]), u1[i],
        )  # fmt: skip
        w = m[0]
        cmd[0, i], cmd[1, i], cmd[2, i], cmd[3, i] = w[0], w[1], w[2], w[3]
        saturated[i] = m[1] or m[2] or m[3]
        est[0, i], est[1, i], est[2, i] = e
        integ[0, i], integ[1, i], integ[2, i] = d
        fx[0, i], fx[1, i], fx[2, i] = x
        fxd[0, i], fxd[1, i], fxd[2, i] = xd
        started[i] = True


@jit
def _se3_position_loop(pcs, odom, pd, rq, vd, ad, sp, u1, clamped):  # type: ignore[no-untyped-def]
    """quad_position_ctrl.se3.se3_position_law of every vehicle (as :func:`_position_loop`)."""
    for i in range(odom.shape[1]):
        angles, t, c, _, _ = se3_position_law(
            pcs[i], (odom[0, i], odom[1, i], odom[2, i]), (odom[3, i], odom[4, i], odom[5, i], odom[6, i]),
            (odom[7, i], odom[8, i], odom[9, i]), pd, rq, vd, ad,
        )  # fmt: skip
        sp[0, i], sp[1, i], sp[2, i] = angles
        u1[i] = t
        clamped[i] = c


@jit
def _se3_attitude_loop(cs, mcs, fcs, fx, fxd, started, odom, sp, u1, cmd, saturated):  # type: ignore[no-untyped-def]
    """The command filter and quad_attitude_ctrl.se3.se3_attitude_law of every vehicle (as
    :func:`_attitude_loop`)."""
    for i in range(odom.shape[1]):
        c = cs[i]
        angles = (sp[0, i], sp[1, i], sp[2, i])
        if c.filter_on:
            xd, dxd, ddxd = command_filter(
                fcs[i], (fx[0, i], fx[1, i], fx[2, i]), (fxd[0, i], fxd[1, i], fxd[2, i]), started[i], angles
            )
            fx[0, i], fx[1, i], fx[2, i] = xd
            fxd[0, i], fxd[1, i], fxd[2, i] = dxd
        else:
            xd, dxd, ddxd = angles, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        started[i] = True
        m, _, _, _, _ = se3_attitude_law(
            c, mcs[i], xd, dxd, ddxd, (odom[3, i], odom[4, i], odom[5, i], odom[6, i]),
            (odom[10, i], odom[11, i], odom[12, i]), u1[i],
        )  # fmt: skip
        w = m[0]
        cmd[0, i], cmd[1, i], cmd[2, i], cmd[3, i] = w[0], w[1], w[2], w[3]
        saturated[i] = m[1] or m[2] or m[3]


@jit
def _position_fs_loop(fcs, pcs, acs, fb, fi, ff, est, integ, odom, odom_ns, pd, rq, vd, ad, now, sp, u1, clamped, modes):  # type: ignore[no-untyped-def]  # noqa: E501
    """quad_position_ctrl.failsafe.position_failsafe_update of every vehicle: law (13) inside its
    failsafe; the failsafe state (``fb``, ``fi``, ``ff``: its bool, int and float parts) and the
    mode code in place."""
    for i in range(odom.shape[1]):
        state = (fb[i], fi[i], ff[0, i], ff[1, i], ff[2, i], ff[3, i], ff[4, i])
        angles, t, c, _, e, d, st, mode = position_failsafe_update(
            fcs[i], pcs[i], acs[i], state, (est[0, i], est[1, i], est[2, i]),
            (integ[0, i], integ[1, i], integ[2, i]), (odom[0, i], odom[1, i], odom[2, i]),
            (odom[3, i], odom[4, i], odom[5, i], odom[6, i]), (odom[7, i], odom[8, i], odom[9, i]),
            odom_ns[i], pd, rq, vd, ad, now, now,
        )  # fmt: skip
        est[0, i], est[1, i], est[2, i] = e
        integ[0, i], integ[1, i], integ[2, i] = d
        _position_fs_outputs(i, angles, t, c, st, mode, sp, u1, clamped, fb, fi, ff, modes)


@jit
def _se3_position_fs_loop(fcs, pcs, fb, fi, ff, odom, odom_ns, pd, rq, vd, ad, now, sp, u1, clamped, modes):  # type: ignore[no-untyped-def]
    """quad_position_ctrl.failsafe.se3_position_failsafe_update of every vehicle (as
    :func:`_position_fs_loop`)."""
    for i in range(odom.shape[1]):
        state = (fb[i], fi[i], ff[0, i], ff[1, i], ff[2, i], ff[3, i], ff[4, i])
        angles, t, c, _, st, mode = se3_position_failsafe_update(
            fcs[i], pcs[i], state, (odom[0, i], odom[1, i], odom[2, i]),
            (odom[3, i], odom[4, i], odom[5, i], odom[6, i]), (odom[7, i], odom[8, i], odom[9, i]),
            odom_ns[i], pd, rq, vd, ad, now, now,
        )  # fmt: skip
        _position_fs_outputs(i, angles, t, c, st, mode, sp, u1, clamped, fb, fi, ff, modes)


@jit
def _attitude_fs_loop(fcs, cs, acs, mcs, flt, fb, fi, ff, est, integ, fx, fxd, started, odom, odom_ns, sp, u1, sp_ns, now, cmd, saturated, modes):  # type: ignore[no-untyped-def]  # noqa: E501
    """quad_attitude_ctrl.failsafe.attitude_failsafe_update of every vehicle (as
    :func:`_attitude_loop`), the failsafe state and mode code in place."""
    for i in range(odom.shape[1]):
        state = (fb[i], fi[i], ff[0, i], ff[1, i])
        m, _, _, e, d, x, xd, s, _, st, mode = attitude_failsafe_update(
            fcs[i], cs[i], acs[i], mcs[i], flt[i], state, (est[0, i], est[1, i], est[2, i]),
            (integ[0, i], integ[1, i], integ[2, i]), (fx[0, i], fx[1, i], fx[2, i]),
            (fxd[0, i], fxd[1, i], fxd[2, i]), started[i], (odom[3, i], odom[4, i], odom[5, i], odom[6, i]),
            (odom[10, i], odom[11, i], odom[12, i]), odom[2, i], odom_ns[i], (sp[0, i], sp[1, i], sp[2, i]),
            sp_ns, u1[i], sp_ns, now,
        )  # fmt: skip
        est[0, i], est[1, i], est[2, i] = e
        integ[0, i], integ[1, i], integ[2, i] = d
        _fs_outputs(i, m, x, xd, s, st, mode, cmd, saturated, fx, fxd, started, fb, fi, ff, modes)


@jit
def _se3_attitude_fs_loop(fcs, cs, mcs, flt, fb, fi, ff, fx, fxd, started, odom, odom_ns, sp, u1, sp_ns, now, cmd, saturated, modes):  # type: ignore[no-untyped-def]  # noqa: E501
    """quad_attitude_ctrl.failsafe.se3_attitude_failsafe_update of every vehicle (as
    :func:`_attitude_fs_loop`)."""
    for i in range(odom.shape[1]):
        state = (fb[i], fi[i], ff[0, i], ff[1, i])
        m, _, _, _, _, x, xd, s, _, st, mode = se3_attitude_failsafe_update(
            fcs[i], cs[i], mcs[i], flt[i], state, (fx[0, i], fx[1, i], fx[2, i]),
            (fxd[0, i], fxd[1, i], fxd[2, i]), started[i], (odom[3, i], odom[4, i], odom[5, i], odom[6, i]),
            (odom[10, i], odom[11, i], odom[12, i]), odom_ns[i], (sp[0, i], sp[1, i], sp[2, i]), sp_ns, u1[i],
            sp_ns, now,
        )  # fmt: skip
        _fs_outputs(i, m, x, xd, s, st, mode, cmd, saturated, fx, fxd, started, fb, fi, ff, modes)


@kernel
def _position_fs_outputs(i, angles, t, c, st, mode, sp, u1, clamped, fb, fi, ff, modes):  # type: ignore[no-untyped-def]
    """Vehicle i's setpoints, failsafe state and mode into the arrays."""
    sp[0, i], sp[1, i], sp[2, i] = angles
    u1[i] = t
    clamped[i] = c
    fb[i], fi[i] = st[0], st[1]
    ff[0, i], ff[1, i], ff[2, i], ff[3, i], ff[4, i] = st[2], st[3], st[4], st[5], st[6]
    modes[i] = mode


@kernel
def _fs_outputs(i, m, x, xd, s, st, mode, cmd, saturated, fx, fxd, started, fb, fi, ff, modes):  # type: ignore[no-untyped-def]
    """Vehicle i's rotor command, saturation, filter, failsafe state and mode into the arrays."""
    w4 = m[0]
    cmd[0, i], cmd[1, i], cmd[2, i], cmd[3, i] = w4[0], w4[1], w4[2], w4[3]
    saturated[i] = m[1] or m[2] or m[3]
    fx[0, i], fx[1, i], fx[2, i] = x
    fxd[0, i], fxd[1, i], fxd[2, i] = xd
    started[i] = s
    fb[i], fi[i] = st[0], st[1]
    ff[0, i], ff[1, i] = st[2], st[3]
    modes[i] = mode


@jit
def _euler_loop(S, out):  # type: ignore[no-untyped-def]
    """quad_common.frames.euler_from_quat of every vehicle's true attitude into ``out`` (3, N)."""
    for i in range(S.shape[1]):
        e = euler_from_quat((S[6, i], S[7, i], S[8, i], S[9, i]))
        out[0, i], out[1, i], out[2, i] = e


# --------------------------------------------------------------------------------------------
# Inputs from each vehicle's own cores (until a batched stage reproduces them)
# --------------------------------------------------------------------------------------------


class _CoreExogenous:
    """Each vehicle's own :class:`~quad_dynamics.core.DynamicsCore` samples its exogenous inputs
    (wind, force, torque, mass, inertia) step by step, as in its single flight."""

    def __init__(self, stages: list[Stages]) -> None:
        self.cores = [s.dynamics for s in stages]
        self.out = np.empty((13, len(stages)))

    def at(self, k: int) -> np.ndarray:
        """The inputs of step k, (13, N): wind 0-2, force 3-5, torque 6-8, mass 9, inertia 10-12."""
        out = self.out
        for i, c in enumerate(self.cores):
            if k:
                c._prepare(k)
            (w0, w1, w2), (f0, f1, f2), (t0, t1, t2), m, (i0, i1, i2) = c.exogenous
            out[:, i] = (w0, w1, w2, f0, f1, f2, t0, t1, t2, m, i0, i1, i2)
        return out

    def compact(self, keep: np.ndarray) -> None:
        self.cores = [c for c, k in zip(self.cores, keep.tolist(), strict=True) if k]
        self.out = self.out[:, keep]


class _CoreMeasured:
    """Each vehicle's own :class:`~quad_sensors.sensors.SensorSuite` samples the true state, and
    each loop keeps the newest measured state valid for it, with its stamp, as
    :func:`quadsim.sim.flight.fly` does."""

    def __init__(self, stages: list[Stages]) -> None:
        self.suites = [s.sensors for s in stages]
        self.imu_decimation = self.suites[0].decimations.get("imu", 0)
        self.step_ns = stages[0].dynamics.step_ns
        n = len(stages)
        self.truth = np.empty((13, n))
        self.odom = np.zeros((13, n))
        """The newest measured state valid for the position loop, (13, N)."""
        self.att_odom = np.zeros((13, n))
        """The newest valid for the attitude loop."""
        self.odom_ns = np.zeros(n, dtype=np.int64)
        """Their stamps, ns."""
        self.att_ns = np.zeros(n, dtype=np.int64)
        self.has_pos = np.zeros(n, dtype=np.bool_)
        """The position loop has had a valid measured state."""
        self.has_att = np.zeros(n, dtype=np.bool_)
        self.checks = []
        for s in stages:
            pl = Limits.for_vehicle(s.config.position.nominal)
            al = Limits.for_vehicle(s.config.attitude.nominal)
            self.checks.append((predicate("odom", pl), predicate("odom_attitude", al), pl == al))

    def _take(self, i: int, stamp: int, m: Odom) -> None:
        """Measured state ``m`` of vehicle ``i``, kept for each loop it is valid for (fly's rules)."""
        p_ok, a_ok, same = self.checks[i]
        row = (*m.position, *m.orientation, *m.linear_velocity, *m.angular_velocity)
        if p_ok(m):
            self.odom[:, i] = row
            self.odom_ns[i] = stamp
            self.has_pos[i] = True
            if same or a_ok(m):
                self.att_odom[:, i] = row
                self.att_ns[i] = stamp
                self.has_att[i] = True
        elif a_ok(m):
            self.att_odom[:, i] = row
            self.att_ns[i] = stamp
            self.has_att[i] = True

    def step(self, k: int, S: np.ndarray, acc: np.ndarray | None) -> None:
        """Sample step k (the kept states change where a vehicle published a valid one)."""
        _truth_loop(S, self.truth)
        tr = self.truth.T.tolist()
        ac = acc.T.tolist() if acc is not None else None
        stamp = k * self.step_ns
        for i, suite in enumerate(self.suites):
            t = tr[i]
            truth = Odom(
                stamp, (t[0], t[1], t[2]), (t[3], t[4], t[5], t[6]), (t[7], t[8], t[9]), (t[10], t[11], t[12])
            )
            a = (ac[i][0], ac[i][1], ac[i][2]) if ac is not None else (0.0, 0.0, 0.0)
            m = suite.step(k, truth, a).measured
            if m is not None:
                self._take(i, stamp, m)

    def compact(self, keep: np.ndarray) -> None:
        flags = keep.tolist()
        self.suites = [s for s, k in zip(self.suites, flags, strict=True) if k]
        self.checks = [c for c, k in zip(self.checks, flags, strict=True) if k]
        for name in ("truth", "odom", "att_odom", "odom_ns", "att_ns", "has_pos", "has_att"):
            setattr(self, name, getattr(self, name)[..., keep])


class _StageMeasured(_CoreMeasured):
    """The measured state from the batched sensor stage (:class:`~quadsim.sim.batched_sensors.MeasuredBatch`,
    the sensors' kernels compiled), each loop's newest valid one kept as in :class:`_CoreMeasured`:
    the fast bounds check (:func:`quad_common.validate.odom_in_bounds`) compiled, the field-by-field
    rules of :func:`quad_common.validate.predicate` for a state it does not pass."""

    def __init__(self, stages: list[Stages], dt: float) -> None:
        super().__init__(stages)
        self.stage = MeasuredBatch(self.suites, dt)
        self.imu_decimation = self.stage.imu_decimation
        self._setup_bounds(stages)

    def _setup_bounds(self, stages: list[Stages]) -> None:
        """Each vehicle's fast-check bounds, position loop then attitude loop."""
        bounds = []
        for s in stages:
            bounds.append(odom_bounds(Limits.for_vehicle(s.config.position.nominal)))
            bounds.append(odom_bounds(Limits.for_vehicle(s.config.attitude.nominal)))
        self._bounds = bounds
        self.bounds = vehicles(bounds)
        self.ok = np.zeros((2, len(stages)), dtype=np.bool_)

    def step(self, k: int, S: np.ndarray, acc: np.ndarray | None) -> None:
        mask = self.stage.step(k, S, acc)
        if mask is None or not mask.any():
            return
        self._keep(k, self.stage.odom, mask)

    def _keep(self, k: int, o: np.ndarray, mask: np.ndarray) -> None:
        """Keep the published states ``o`` (13, N) of the vehicles in ``mask``, each for the loops
        it is valid for."""
        ok = self.ok
        stamp = k * self.step_ns
        if _valid_loop(self.bounds, o, mask, ok, self.odom, self.att_odom, self.odom_ns, self.att_ns, stamp,
                       self.has_pos, self.has_att):  # fmt: skip
            return
        for i in np.flatnonzero(mask & ~(ok[0] & ok[1])).tolist():  # the exact rules decide
            c = o[:, i].tolist()
            pos, q = (c[0], c[1], c[2]), (c[3], c[4], c[5], c[6])
            self._take(i, stamp, Odom(stamp, pos, q, (c[7], c[8], c[9]), (c[10], c[11], c[12])))

    def compact(self, keep: np.ndarray) -> None:
        super().compact(keep)
        self.stage.compact(keep)
        self._compact_bounds(keep)

    def _compact_bounds(self, keep: np.ndarray) -> None:
        flags = keep.tolist()
        self._bounds = [b for i, b in enumerate(self._bounds) if flags[i // 2]]
        self.bounds = vehicles(self._bounds)
        self.ok = self.ok[:, keep]


class _TruthMeasured(_StageMeasured):
    """The ``truth`` source without delay: the measured state is the true state at the measured
    rate (what :class:`~quad_sensors.sensors.SensorSuite` publishes for it, no sensor sample
    entering it), so no sensor is sampled; the kept states and checks as in :class:`_StageMeasured`."""

    def __init__(self, stages: list[Stages], dt: float) -> None:
        _CoreMeasured.__init__(self, stages)
        self.imu_decimation = 0  # no IMU sample feeds this measured state: no acceleration needed
        self.n_meas = self.suites[0].decimations["measured"]
        self._setup_bounds(stages)
        self.mask = np.ones(len(stages), dtype=np.bool_)
        self.stage = None

    def step(self, k: int, S: np.ndarray, acc: np.ndarray | None) -> None:
        if k % self.n_meas:
            return
        _truth_loop(S, self.truth)
        self._keep(k, self.truth, self.mask)

    def compact(self, keep: np.ndarray) -> None:
        _CoreMeasured.compact(self, keep)
        self._compact_bounds(keep)
        self.mask = self.mask[keep]


@jit
def _valid_loop(bounds, o, mask, ok, odom, att_odom, odom_ns, att_ns, stamp, has_pos, has_att):  # type: ignore[no-untyped-def]
    """For each vehicle that published (``mask``), quad_common.validate.odom_in_bounds (position
    loop) and attitude_in_bounds (attitude loop) of its measured state ``o`` (13, N) into ``ok``
    (2, N); a state that passes both is kept for both loops (with ``stamp``). Whether every
    published state passed (else the exact rules decide the others)."""
    every = True
    for i in range(o.shape[1]):
        if not mask[i]:
            continue
        pos = (o[0, i], o[1, i], o[2, i])
        q = (o[3, i], o[4, i], o[5, i], o[6, i])
        w = (o[10, i], o[11, i], o[12, i])
        a = odom_in_bounds(bounds[2 * i], (stamp, pos, q, (o[7, i], o[8, i], o[9, i]), w))
        b = attitude_in_bounds(bounds[2 * i + 1], (stamp, q, w))
        ok[0, i] = a
        ok[1, i] = b
        if a and b:
            for r in range(13):
                odom[r, i] = o[r, i]
                att_odom[r, i] = o[r, i]
            odom_ns[i] = stamp
            att_ns[i] = stamp
            has_pos[i] = True
            has_att[i] = True
        else:
            every = False
    return every


# --------------------------------------------------------------------------------------------
# The batch
# --------------------------------------------------------------------------------------------


def _all_or_none(flags: np.ndarray) -> bool:
    """Whether every vehicle's flag is set; _Desync when only some are (the schedule splits)."""
    n = int(flags.sum())
    if n and n != flags.size:
        raise _Desync
    return n != 0


_NO_ADAPTATION = adaptive_coefficients(AdaptiveParams(enabled=False), (1.0, 1.0, 1.0), (1.0, 1.0, 1.0))
"""Stands in for the adaptive term of a law that has none (the SE(3) laws; never read)."""


class _Batch:
    """State and stepping of one batch (see the module docstring)."""

    _ARRAYS = (
        "S", "on_ground", "cmd", "limits", "eff_k", "eff", "codes", "pos_est", "pos_int", "att_est",
        "att_int", "fx", "fxd", "started", "sp", "u1", "clamped", "saturated", "acc", "euler", "ids",
        "pfs_b", "pfs_i", "pfs_f", "afs_b", "afs_i", "afs_f", "pos_mode", "att_mode",
    )  # fmt: skip

    def __init__(self, scenarios: list[Scenario]) -> None:
        self.scenarios = scenarios
        stages = [Stages(sc) for sc in scenarios]
        sc0 = scenarios[0]
        n = len(scenarios)
        self.n_total = n
        self.ids = np.arange(n)
        self.dt = sc0.dt
        self.steps = sc0.steps
        rates = sc0.rates()
        self.n_pos, self.n_att = rates.position, rates.attitude
        self.reference = stages[0].reference
        self.step_ns = stages[0].dynamics.step_ns
        plants = [s.dynamics.plant for s in stages]
        pos: list[Any] = [s.position.law for s in stages]
        att: list[Any] = [s.attitude.law for s in stages]
        c0 = sc0.controller
        self.user: Any = None if c0.type in _BATCHED_TYPES else stages[0].position.law
        """A position-level controller of one's own on arrays (one instance for the batch), or None."""
        self.user_spec = c0.type
        self.se3 = (c0.type if self.user is None else c0.base) == "se3"
        """The SE(3) laws (no adaptive term) in place of the paper's."""
        self.pos_fs = self.user is None and c0.position.failsafe.enabled
        """Each position law flies inside its failsafe (quad_position_ctrl.failsafe)."""
        self.att_fs = sc0.controller.attitude.failsafe.enabled
        pos_fs, att_fs = (pos if self.pos_fs else []), (att if self.att_fs else [])
        if self.pos_fs:
            pos = [f.law for f in pos_fs]
        if self.att_fs:
            att = [f.law for f in att_fs]
        # The cores' public coefficients, per vehicle (Python lists, kept for compaction).
        if self.user is not None:  # the position loop's numbers are the user's; the slots unused
            pos = [None] * n
        self._coef: dict[str, list[Any]] = {
            "pcs": [p.coefficients for p in plants],
            "ppc": [_NO_ADAPTATION if c is None else c.coefficients for c in pos],
            "ac": [c.coefficients for c in att],
            "mc": [c.mixer.coefficients for c in att],
            "fc": [c.filter.coefficients if c.filter is not None else NO_FILTER for c in att],
        }
        if not self.se3:
            self._coef["pac"] = [_NO_ADAPTATION if c is None else c.bound.coefficients for c in pos]
            self._coef["aac"] = [c.bound.coefficients for c in att]
        else:  # the failsafe loops take them either way (unused by the SE(3) laws)
            self._coef["pac"] = self._coef["aac"] = [_NO_ADAPTATION] * n
        if self.pos_fs:
            self._coef["pfc"] = [f.coefficients for f in pos_fs]
        if self.att_fs:
            self._coef["afc"] = [f.coefficients for f in att_fs]
        # The failsafes' states: bool, int and float parts (the kernels' state tuples).
        self.pfs_b = np.array([f.state[0] for f in pos_fs] or [False] * n, dtype=np.bool_)
        self.pfs_i = np.array([f.state[1] for f in pos_fs] or [0] * n, dtype=np.int64)
        self.pfs_f = np.array([f.state[2:] for f in pos_fs] or [(0.0,) * 5] * n, dtype=np.float64).T.copy()
        self.afs_b = np.array([f.state[0] for f in att_fs] or [False] * n, dtype=np.bool_)
        self.afs_i = np.array([f.state[1] for f in att_fs] or [0] * n, dtype=np.int64)
        self.afs_f = np.array([f.state[2:] for f in att_fs] or [(0.0,) * 2] * n, dtype=np.float64).T.copy()
        self.pos_mode = np.zeros(n, dtype=np.int64)
        self.att_mode = np.zeros(n, dtype=np.int64)
        self.modes: list[list[tuple[float, str, str]]] = [[] for _ in range(n)]
        """Failsafe mode changes per original vehicle (FlightLog.modes)."""
        self._typed()
        self.S = np.array([p.x for p in plants], dtype=np.float64).T.copy()
        self.on_ground = np.array([p.on_ground for p in plants], dtype=np.bool_)
        self.cmd = np.zeros((4, n))
        self.limits = np.array([s.dynamics.envelope_limits for s in stages], dtype=np.float64).T.copy()
        effs = [sc.plant.rotor_efficiency for sc in scenarios]
        self.eff_k = np.array(
            [(-1 if (k := e.first_step(self.dt)) is None else k) for e in effs], dtype=np.int64
        )
        self.eff = np.array([e.factors for e in effs], dtype=np.float64).T.copy()
        self.codes = np.zeros(n, dtype=np.int64)
        def state(laws: list[Any], name: str) -> np.ndarray:
            """(3, N) of each law's adaptive term's ``name`` (zero for the SE(3) laws, which have none)."""
            rows = [(0.0, 0.0, 0.0) if self.se3 or c is None else getattr(c.bound, name) for c in laws]
            return np.array(rows, dtype=np.float64).T.copy()

        self.pos_est, self.pos_int = state(pos, "estimate"), state(pos, "integral")
        self.att_est, self.att_int = state(att, "estimate"), state(att, "integral")
        self.fx = np.zeros((3, n))
        self.fxd = np.zeros((3, n))
        self.started = np.zeros(n, dtype=np.bool_)
        self.sp = np.zeros((3, n))
        self.u1 = np.zeros(n)
        self.clamped = np.zeros(n, dtype=np.bool_)
        self.saturated = np.zeros(n, dtype=np.bool_)
        self.acc = np.zeros((3, n))
        self.euler = np.zeros((3, n))
        self.user_odom = np.zeros((13, n))
        """Every original vehicle's measured state for the controller of one's own (never compacted)."""
        cores = [s.dynamics for s in stages]
        staged = all(exogenous_unsupported(sc.plant, sc.environment) is None for sc in scenarios)
        self.exogenous: _CoreExogenous | ExogenousBatch = (
            ExogenousBatch(cores) if staged else _CoreExogenous(stages)
        )
        self.measured = self._measured(stages)
        # Logs, by original vehicle index.
        self.n_updates = len(range(0, self.steps, self.n_pos))
        u = self.n_updates
        self.log_pos = np.zeros((n, u, 3))
        self.log_euler = np.zeros((n, u, 3))
        self.log_sp = np.zeros((n, u, 3))
        self.log_thrust = np.zeros((n, u))
        self.log_t: list[float] = []
        self.log_ref: list[tuple] = []
        self.tilt_clamps = np.zeros(n, dtype=np.int64)
        self.mixer_saturations = np.zeros(n, dtype=np.int64)
        self.attitude_updates = np.zeros(n, dtype=np.int64)
        self.log_saturated = np.zeros((n, u), dtype=np.int64)
        self.log_updates = np.zeros((n, u), dtype=np.int64)
        self.highband = HighBandBatch(self.dt, n, u)
        # Outcome per original vehicle.
        self.status = [Status.COMPLETED] * n
        self.end_step = np.full(n, self.steps, dtype=np.int64)
        self.n_logged = np.zeros(n, dtype=np.int64)
        self.final: list[tuple[tuple, tuple, tuple, tuple]] = [((0.0,) * 3,) * 4] * n

    def _measured(self, stages: list[Stages]) -> _CoreMeasured:
        """The batched sensor stage where it reproduces the vehicles' sensors, else each vehicle's own."""
        suites = [s.sensors for s in stages]
        m = [sc.sensors.measured for sc in self.scenarios]
        if all(x.source == "truth" and x.delay == 0.0 for x in m):
            return _TruthMeasured(stages, self.dt)
        if (
            all(sensor_stage_unsupported(s.sensors) is None for s in self.scenarios)
            and len({sensor_structure(s) for s in suites}) == 1
        ):
            return _StageMeasured(stages, self.dt)
        return _CoreMeasured(stages)

    def _typed(self) -> None:
        for name, values in self._coef.items():
            setattr(self, name, vehicles(values))

    # ---------------------------------------------------------------------------- run

    def _sel(self) -> Any:
        """Log rows of the active vehicles."""
        ids = self.ids
        return slice(None) if ids.size == self.n_total else ids

    def _position_update(self, k: int, j: int) -> None:
        """The reference and the position law of every vehicle; log entry j."""
        now = k * self.step_ns
        ref = to_wire(self.reference.sample(k * self.dt), now)
        m = self.measured
        if self.user is not None:
            self._user_update(now, ref)
        elif self.pos_fs:
            before = self.pos_mode.copy()
            if self.se3:
                _se3_position_fs_loop(
                    self.pfc, self.ppc, self.pfs_b, self.pfs_i, self.pfs_f, m.odom, m.odom_ns, ref.position,
                    ref.orientation, ref.velocity, ref.acceleration, now, self.sp, self.u1, self.clamped,
                    self.pos_mode,
                )  # fmt: skip
            else:
                _position_fs_loop(
                    self.pfc, self.ppc, self.pac, self.pfs_b, self.pfs_i, self.pfs_f, self.pos_est,
                    self.pos_int, m.odom, m.odom_ns, ref.position, ref.orientation, ref.velocity,
                    ref.acceleration, now, self.sp, self.u1, self.clamped, self.pos_mode,
                )  # fmt: skip
            self._log_modes(k, "position", before, self.pos_mode)
        elif self.se3:
            _se3_position_loop(
                self.ppc, self.measured.odom, ref.position, ref.orientation, ref.velocity, ref.acceleration,
                self.sp, self.u1, self.clamped,
            )  # fmt: skip
        else:
            _position_loop(
                self.ppc, self.pac, self.pos_est, self.pos_int, self.measured.odom, ref.position,
                ref.orientation, ref.velocity, ref.acceleration, self.sp, self.u1, self.clamped,
            )  # fmt: skip
        _euler_loop(self.S, self.euler)
        sel = self._sel()
        self.log_t.append(k * self.dt)
        self.log_ref.append(ref.position)
        self.log_pos[sel, j, :] = self.S[0:3].T
        self.log_euler[sel, j, :] = self.euler.T
        self.log_sp[sel, j, :] = self.sp.T
        self.log_thrust[sel, j] = self.u1
        self.tilt_clamps[sel] += self.clamped
        self.log_saturated[sel, j] = self.mixer_saturations[sel]
        self.log_updates[sel, j] = self.attitude_updates[sel]
        self.highband.mark(j)

    def _user_update(self, now: int, ref: Any) -> None:
        """The controller of one's own, called once with every vehicle's measured state (each
        field an array over the batch's vehicles, a stopped vehicle's frozen), checked as the
        single loop's harness checks it (quad_position_ctrl.plugin): an exception, a command of
        another form or a value that is not finite is a ControllerFault naming it, step and time."""
        o = self.user_odom
        o[:, self.ids] = self.measured.odom
        state = Odom(
            now, (o[0], o[1], o[2]), (o[3], o[4], o[5], o[6]), (o[7], o[8], o[9]), (o[10], o[11], o[12])
        )
        fault = functools.partial(controllers.ControllerFault, self.user_spec, now, self.step_ns)
        try:
            out = self.user.update(now, state, ref)
        except Exception as exc:
            raise fault(f"update raised {type(exc).__name__}: {exc}") from exc
        if not isinstance(out, controllers.AttitudeThrust):
            raise fault(f"update returned {type(out).__name__}, not AttitudeThrust")
        n = o.shape[1]
        try:
            angles, thrust = out
            a = np.stack([np.broadcast_to(np.asarray(x, dtype=np.float64), (n,)) for x in angles])
            t = np.broadcast_to(np.asarray(thrust, dtype=np.float64), (n,))
        except (TypeError, ValueError) as exc:
            raise fault(f"AttitudeThrust needs 3 angles and a thrust of {n} vehicles each: {exc}") from None
        if a.shape != (3, n):
            raise fault(f"AttitudeThrust needs 3 angles, got {a.shape[0]}")
        a, t = a[:, self.ids], t[self.ids]
        bad = ~np.isfinite(a.sum(axis=0) + t)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            angles_i = tuple(a[:, i].tolist())
            raise fault(f"not finite (vehicle {int(self.ids[i])}): angles {angles_i}, thrust {t[i]}")
        self.sp[:] = a
        self.u1[:] = t
        self.clamped[:] = False

    def _log_modes(self, k: int, loop: str, before: np.ndarray, after: np.ndarray) -> None:
        """Append each vehicle's failsafe mode change (FlightLog.modes)."""
        changed = np.flatnonzero(before != after)
        for row in changed.tolist():
            self.modes[int(self.ids[row])].append((k * self.dt, loop, MODES[int(after[row])].value))

    def _attitude_update(self, k: int) -> None:
        """The attitude law (command filter, law (14), mixer) of every vehicle -> self.cmd."""
        m = self.measured
        if self.att_fs:
            before = self.att_mode.copy()
            if self.se3:
                _se3_attitude_fs_loop(
                    self.afc, self.ac, self.mc, self.fc, self.afs_b, self.afs_i, self.afs_f, self.fx,
                    self.fxd, self.started, m.att_odom, m.att_ns, self.sp, self.u1, self.sp_ns,
                    k * self.step_ns, self.cmd, self.saturated, self.att_mode,
                )  # fmt: skip
            else:
                _attitude_fs_loop(
                    self.afc, self.ac, self.aac, self.mc, self.fc, self.afs_b, self.afs_i, self.afs_f,
                    self.att_est, self.att_int, self.fx, self.fxd, self.started, m.att_odom, m.att_ns,
                    self.sp, self.u1, self.sp_ns, k * self.step_ns, self.cmd, self.saturated, self.att_mode,
                )  # fmt: skip
            self._log_modes(k, "attitude", before, self.att_mode)
        elif self.se3:
            _se3_attitude_loop(
                self.ac, self.mc, self.fc, self.fx, self.fxd, self.started, self.measured.att_odom, self.sp,
                self.u1, self.cmd, self.saturated,
            )  # fmt: skip
        else:
            _attitude_loop(
                self.ac, self.aac, self.mc, self.fc, self.att_est, self.att_int, self.fx, self.fxd,
                self.started, self.measured.att_odom, self.sp, self.u1, self.cmd, self.saturated,
            )  # fmt: skip
        sel = self._sel()
        self.attitude_updates[sel] += 1
        self.mixer_saturations[sel] += self.saturated

    sp_ns = 0
    """Stamp of the setpoints the attitude loop flies on (the last position update), ns."""

    def run(self) -> None:
        steps = self.steps
        n_pos, n_att = self.n_pos, self.n_att
        meas = self.measured
        imu_n = meas.imu_decimation
        hb = self.highband
        have_pos = have_att = have_sp = False
        j = 0
        for k in range(steps):
            exo = self.exogenous.at(k)
            if hb.push(self.S[13:17]):
                hb.flush(self.ids)
            acc = None
            if imu_n and k % imu_n == 0:
                _acceleration_loop(
                    self.pcs, self.S, self.cmd, exo, k, self.eff_k, self.eff, self.on_ground, self.acc
                )
                acc = self.acc
            meas.step(k, self.S, acc)
            if k % n_pos == 0:
                have_pos = have_pos or _all_or_none(meas.has_pos)
                if have_pos:
                    self._position_update(k, j)
                    j += 1
                    have_sp = True
                    self.sp_ns = k * self.step_ns
            if k % n_att == 0:
                have_att = have_att or _all_or_none(meas.has_att)
                if have_sp and have_att:
                    self._attitude_update(k)
                else:  # no measured state or setpoint yet: rotors at rest (the node does the same)
                    self.cmd[:] = 0.0
            stopped = _plant_loop(
                self.pcs, self.S, self.cmd, exo, k, self.eff_k, self.eff, self.on_ground, self.limits,
                self.codes,
            )  # fmt: skip
            if stopped:
                stop = self.codes != 0
                hb.flush(self.ids)
                self._finish(np.flatnonzero(stop), k + 1, j)
                if stopped == stop.size:
                    self.ids = self.ids[:0]
                    return
                self._compact(~stop)
        hb.flush(self.ids)
        self._finish(np.arange(self.ids.size), steps, j, completed=True)

    def _finish(self, rows: np.ndarray, step: int, logged: int, completed: bool = False) -> None:
        """Record the outcome of the active vehicles at positions ``rows``."""
        pe, pi = self.pos_est[:, rows].T.tolist(), self.pos_int[:, rows].T.tolist()
        ae, ai = self.att_est[:, rows].T.tolist(), self.att_int[:, rows].T.tolist()
        for n_row, row in enumerate(rows.tolist()):
            i = int(self.ids[row])
            self.status[i] = Status.COMPLETED if completed else STATUS_CODES[int(self.codes[row])]
            self.end_step[i] = step
            self.n_logged[i] = logged
            self.final[i] = (tuple(pe[n_row]), tuple(ae[n_row]), tuple(pi[n_row]), tuple(ai[n_row]))

    def _compact(self, keep: np.ndarray) -> None:
        for name in self._ARRAYS:
            setattr(self, name, getattr(self, name)[..., keep])
        flags = keep.tolist()
        for name, values in self._coef.items():
            self._coef[name] = [c for c, f in zip(values, flags, strict=True) if f]
        self._typed()
        self.highband.compact(keep)
        self.exogenous.compact(keep)
        self.measured.compact(keep)

    def results(self) -> list[FlightResult]:
        out = []
        dt = self.dt
        for i, sc in enumerate(self.scenarios):
            n = int(self.n_logged[i])
            pe, ae, pi, ai = self.final[i]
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
                pos_integral=pi,
                att_integral=ai,
                modes=self.modes[i],
            )
            if n:
                log.pos_estimate = pe
            if log.attitude_updates:
                log.att_estimate = ae
            steps = int(self.end_step[i])
            out.append(FlightResult(sc, self.status[i], steps, steps * dt, 0.0, log))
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
    try:
        batch = _Batch(scs)
        with np.errstate(all="ignore"):  # diverging vehicles overflow before the check drops them
            batch.run()
        results = batch.results()
    except _Desync:
        from quadsim.sim.flight import fly

        results = [fly(sc) for sc in scs]
    wall = time.perf_counter() - wall0
    for r in results:
        r.wall_time = wall
    return results
