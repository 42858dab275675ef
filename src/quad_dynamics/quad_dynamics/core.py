"""The dynamics stage: plant plus environment, stepped on the shared schedule.

This is what the dynamics node runs and what the direct loop calls: per step k it reports the
ground truth (the contract's ``ground_truth/*`` topics) and then integrates from k to k+1 with
the motor command of step k. It also judges whether the run has left the physical envelope
(:class:`Status`), the way RotorPy's exit statuses do.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import NamedTuple

import numpy as np

from quad_common.frames import Quat, Vec3
from quad_common.kernels import kernel
from quad_common.params import Params, check_positive
from quad_common.wire import Disturbance, Odom, RotorSpeeds
from quad_dynamics.plant import Exogenous, Plant, PlantParams
from quad_dynamics.schedules import ScheduleParams, make_schedule, schedule_from_mapping
from quad_dynamics.wind import WindParams, make_wind, wind_from_mapping

__all__ = [
    "STATUS_CODES",
    "DynamicsCore",
    "EnvelopeParams",
    "EnvironmentParams",
    "InertiaModel",
    "MassModel",
    "Status",
    "envelope_code",
    "inertia_at",
    "inertia_model",
    "mass_at",
    "mass_model",
    "truth_of",
]

_new_tuple = tuple.__new__
"""Builds a NamedTuple from a tuple of its fields without the Python-level ``__new__``."""


@dataclass(frozen=True)
class EnvironmentParams(Params):
    """What acts on the vehicle from outside."""

    wind: WindParams = field(default_factory=WindParams, metadata={"loader": wind_from_mapping})
    force: ScheduleParams = field(default_factory=ScheduleParams, metadata={"loader": schedule_from_mapping})
    """External force F_a(t), world frame, N."""
    torque: ScheduleParams = field(default_factory=ScheduleParams, metadata={"loader": schedule_from_mapping})
    """External torque F_b(t), body frame, N m."""


@dataclass(frozen=True)
class EnvelopeParams(Params):
    """Where a run stops because the vehicle has left the physical envelope."""

    max_distance: float = 100.0
    """Largest distance from the origin, m (fly-away)."""
    max_speed: float = 50.0
    """Largest speed, m/s."""
    max_body_rate: float = 50.0
    """Largest body angular rate, rad/s (over-spin)."""

    def validate(self) -> None:
        check_positive(self, "max_distance", "max_speed", "max_body_rate")


class Status(enum.Enum):
    """How a run ended (or that it is still inside the envelope)."""

    RUNNING = "running"
    COMPLETED = "completed"
    NONFINITE = "non-finite state"
    FLYAWAY = "fly-away"
    OVERSPEED = "over-speed"
    OVERSPIN = "over-spin"


class DynamicsCore:
    """Plant + wind + disturbance schedules + envelope check for one vehicle."""

    def __init__(
        self,
        plant: PlantParams,
        environment: EnvironmentParams,
        envelope: EnvelopeParams,
        rng: np.random.Generator,
        dt: float,
        duration: float,
    ) -> None:
        self.params = plant
        self.plant = Plant(plant, dt)
        self.dt = dt
        self.step_ns = round(dt * 1e9)
        # Fixed draw order: wind, then force, then torque.
        self.wind = make_wind(environment.wind, rng, dt, duration)
        self.force = make_schedule(environment.force, rng, duration)
        self.torque = make_schedule(environment.torque, rng, duration)
        self.envelope = envelope
        # The per-step sampling of the exogenous inputs, with what does not change hoisted.
        self._wind_step = self.wind.step
        self._force_const = self.force.constant
        self._force_at = self.force.evaluator
        self._torque_const = self.torque.constant
        self._torque_at = self.torque.evaluator
        self._mass_const, self._mass_at = _mass_model(plant)
        self._inertia_const, self._inertia_at = _inertia_model(plant)
        self.envelope_limits = (envelope.max_distance**2, envelope.max_speed**2, envelope.max_body_rate**2)
        """The squared distance (m^2), speed (m^2/s^2) and body rate (rad^2/s^2) of
        :func:`envelope_code` (public, frozen)."""
        self._exo = Exogenous(
            (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), plant.vehicle.mass, plant.vehicle.inertia
        )
        self._static = False
        self._cmd: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self._efficiency_k = plant.rotor_efficiency.first_step(dt)
        """First step with the rotor efficiency loss acting, or None."""
        self.k = 0
        self._prepare(0)
        # Nothing exogenous depends on time: step k's inputs are those of step 0 (the wind is still
        # stepped, so that its step counter follows).
        self._static = self.wind.constant is not None and None not in (
            self._force_const,
            self._torque_const,
            self._mass_const,
            self._inertia_const,
        )

    def _prepare(self, k: int) -> None:
        """Sample the exogenous inputs of step k (held over the step)."""
        if self._efficiency_k is not None and k >= self._efficiency_k:
            self.plant.efficiency = self.params.rotor_efficiency.factors
        if self._static:
            self._wind_step()
            return
        t = k * self.dt
        wind = self._wind_step()
        force = self._force_const
        if force is None:
            force = self._force_at(t)
        torque = self._torque_const
        if torque is None:
            torque = self._torque_at(t)
        mass = self._mass_const
        if mass is None:
            mass = self._mass_at(t)
        inertia = self._inertia_const
        if inertia is None:
            inertia = self._inertia_at(t)
        self._exo = _new_tuple(Exogenous, (wind, force, torque, mass, inertia))

    @property
    def exogenous(self) -> Exogenous:
        """Inputs acting during the current step."""
        return self._exo

    def truth(self) -> Odom:
        """Ground truth at the current step: twist in base_link (REP 105; :func:`truth_of`)."""
        return _new_tuple(Odom, (self.k * self.step_ns, *truth_of(self.plant.x)))

    def rotor_speeds(self) -> RotorSpeeds:
        """Actual rotor speeds at the current step, rad/s."""
        x = self.plant.x
        return RotorSpeeds(self.k * self.step_ns, (x[13], x[14], x[15], x[16]))

    def disturbance(self) -> Disturbance:
        """F_a (world, N) and F_b (body, N m) acting during the current step."""
        return Disturbance(self.k * self.step_ns, self._exo.force, self._exo.torque)

    def acceleration(self) -> Vec3:
        """World kinematic acceleration at the current step under the last command, m/s^2."""
        return self.plant.acceleration(self._cmd, self._exo)

    def step(self, cmd: tuple[float, float, float, float]) -> Status:
        """Integrate from step k to k+1 with rotor command ``cmd`` (rad/s); the new status."""
        self._cmd = cmd
        plant = self.plant
        plant.step(cmd, self._exo)
        self.k += 1
        self._prepare(self.k)
        return self.check()

    def check(self) -> Status:
        """Whether the current state is inside the envelope (:func:`envelope_code`)."""
        return STATUS_CODES[envelope_code(self.plant.x, *self.envelope_limits)]


STATUS_CODES = (Status.RUNNING, Status.NONFINITE, Status.FLYAWAY, Status.OVERSPEED, Status.OVERSPIN)
"""The Status of each :func:`envelope_code`."""


@kernel
def truth_of(x: Sequence[float]) -> tuple[Vec3, Quat, Vec3, Vec3]:
    """(position m world, quaternion body to world, velocity m/s in base_link, body rates rad/s)
    of plant state ``x``: the fields of the ground-truth :class:`Odom`."""
    px, py, pz, vx, vy, vz, qw, qx, qy, qz, wp, wq, wr = (
        x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], x[12]
    )  # fmt: skip
    # v_body = R^T v_world; (2 a) v is written a (2 v) (scaling by 2 is exact: same floats).
    vx2, vy2, vz2 = 2.0 * vx, 2.0 * vy, 2.0 * vz
    bvx = (1.0 - 2.0 * (qy * qy + qz * qz)) * vx + (qx * qy + qw * qz) * vy2 + (qx * qz - qw * qy) * vz2
    bvy = (qx * qy - qw * qz) * vx2 + (1.0 - 2.0 * (qx * qx + qz * qz)) * vy + (qy * qz + qw * qx) * vz2
    bvz = (qx * qz + qw * qy) * vx2 + (qy * qz - qw * qx) * vy2 + (1.0 - 2.0 * (qx * qx + qy * qy)) * vz
    return (px, py, pz), (qw, qx, qy, qz), (bvx, bvy, bvz), (wp, wq, wr)


@kernel
def envelope_code(x: Sequence[float], max_distance2: float, max_speed2: float, max_rate2: float) -> int:
    """0 while plant state ``x`` is inside the envelope, else the index in :data:`STATUS_CODES` of
    why not (non-finite, fly-away, over-speed, over-spin; the first that holds)."""
    px, py, pz, vx, vy, vz, qw, wp, wq, wr = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[10], x[11], x[12]
    total = px + py + pz + vx + vy + vz + wp + wq + wr + qw + x[13] + x[14] + x[15] + x[16]
    if not math.isfinite(total):
        return 1
    if px * px + py * py + pz * pz > max_distance2:
        return 2
    if vx * vx + vy * vy + vz * vz > max_speed2:
        return 3
    if wp * wp + wq * wq + wr * wr > max_rate2:
        return 4
    return 0


class MassModel(NamedTuple):
    """The mass over time (public, frozen): ``m0`` (kg), ``m1`` = m0 + the payload's mass from
    ``time`` (s) on when ``payload``."""

    payload: bool
    time: float
    m0: float
    m1: float


class InertiaModel(NamedTuple):
    """The principal inertia over time (public, frozen), kg m^2: the drift from ``base`` to
    ``base + delta`` over [t_start, t_end] (``final`` = base + 1.0 delta from t_end on) when
    ``drift``, then ``added`` from ``time`` (s) on when ``payload``."""

    drift: bool
    t_start: float
    t_end: float
    span: float
    """t_end - t_start, s."""
    base: Vec3
    delta: Vec3
    final: Vec3
    payload: bool
    time: float
    added: Vec3


def mass_model(p: PlantParams) -> MassModel:
    """The coefficients of :func:`mass_at` (:meth:`PlantParams.mass_at`'s floats)."""
    m0, pay = p.vehicle.mass, p.payload
    return MassModel(pay.enabled, pay.time, m0, m0 + pay.mass)


def inertia_model(p: PlantParams) -> InertiaModel:
    """The coefficients of :func:`inertia_at` (:meth:`PlantParams.inertia_at`'s floats)."""
    bx, by, bz = p.vehicle.inertia
    d, pay = p.inertia_drift, p.payload
    ex, ey, ez = d.inertia_end
    dx, dy, dz = ex - bx, ey - by, ez - bz
    ax, ay, az = pay.inertia
    return InertiaModel(
        d.enabled,
        d.t_start,
        d.t_end,
        d.t_end - d.t_start,
        (bx, by, bz),
        (dx, dy, dz),
        (bx + 1.0 * dx, by + 1.0 * dy, bz + 1.0 * dz),
        pay.enabled,
        pay.time,
        (ax, ay, az),
    )


@kernel
def mass_at(c: MassModel, t: float) -> float:
    """The mass at t (s), kg."""
    payload, time, m0, m1 = c
    return m1 if payload and t >= time else m0


@kernel
def inertia_at(c: InertiaModel, t: float) -> Vec3:
    """The principal inertia at t (s), kg m^2: the drift ``I0 + s (I_end - I0)`` with
    ``s = min((t - t_start) / (t_end - t_start), 1)`` (s = 1 exactly from t_end on), then the
    payload added from its time on (the floats of :meth:`PlantParams.inertia_at`)."""
    drift, t_start, t_end, span, base, delta, final, payload, time, added = c
    bx, by, bz = base
    if drift and t > t_start:
        if t >= t_end:
            ix, iy, iz = final
        else:
            s = (t - t_start) / span
            if s > 1.0:
                s = 1.0
            dx, dy, dz = delta
            ix, iy, iz = bx + s * dx, by + s * dy, bz + s * dz
    else:
        ix, iy, iz = bx, by, bz
    if payload and t >= time:
        ax, ay, az = added
        ix += ax
        iy += ay
        iz += az
    return (ix, iy, iz)


def _mass_model(p: PlantParams) -> tuple[float | None, Callable[[float], float]]:
    """(the mass if constant else None, t (s) -> :func:`mass_at`), kg."""
    if not p.payload.enabled:
        return p.vehicle.mass, p.mass_at
    return None, partial(mass_at, mass_model(p))


def _inertia_model(p: PlantParams) -> tuple[Vec3 | None, Callable[[float], Vec3]]:
    """(the inertia if constant else None, t (s) -> :func:`inertia_at`), kg m^2."""
    if not p.inertia_drift.enabled and not p.payload.enabled:
        bx, by, bz = p.vehicle.inertia
        return (bx, by, bz), p.inertia_at
    return None, partial(inertia_at, inertia_model(p))
