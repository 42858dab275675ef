"""The dynamics stage: plant plus environment, stepped on the shared schedule.

This is what the dynamics node runs and what the direct loop calls: per step k it reports the
ground truth (the contract's ``ground_truth/*`` topics) and then integrates from k to k+1 with
the motor command of step k. It also judges whether the run has left the physical envelope
(:class:`Status`), the way RotorPy's exit statuses do.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from quad_common.frames import Vec3
from quad_common.params import Params, check_positive
from quad_common.wire import Disturbance, Odom, RotorSpeeds
from quad_dynamics.plant import Exogenous, Plant, PlantParams
from quad_dynamics.schedules import ScheduleParams, make_schedule, schedule_from_mapping
from quad_dynamics.wind import WindParams, make_wind, wind_from_mapping

__all__ = ["DynamicsCore", "EnvelopeParams", "EnvironmentParams", "Status"]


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
        self._exo = Exogenous(
            (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), plant.vehicle.mass, plant.vehicle.inertia
        )
        self._cmd: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self.k = 0
        self._prepare(0)

    def _prepare(self, k: int) -> None:
        """Sample the exogenous inputs of step k (held over the step)."""
        t = k * self.dt
        p = self.params
        self._exo = Exogenous(
            self.wind.step(), self.force.value(t), self.torque.value(t), p.mass_at(t), p.inertia_at(t)
        )

    @property
    def exogenous(self) -> Exogenous:
        """Inputs acting during the current step."""
        return self._exo

    def truth(self) -> Odom:
        """Ground truth at the current step: twist in base_link (REP 105)."""
        x = self.plant.x
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        vx, vy, vz = x[3], x[4], x[5]
        # v_body = R^T v_world.
        bvx = (
            (1.0 - 2.0 * (qy * qy + qz * qz)) * vx
            + 2.0 * (qx * qy + qw * qz) * vy
            + 2.0 * (qx * qz - qw * qy) * vz
        )
        bvy = (
            2.0 * (qx * qy - qw * qz) * vx
            + (1.0 - 2.0 * (qx * qx + qz * qz)) * vy
            + 2.0 * (qy * qz + qw * qx) * vz
        )
        bvz = (
            2.0 * (qx * qz + qw * qy) * vx
            + 2.0 * (qy * qz - qw * qx) * vy
            + (1.0 - 2.0 * (qx * qx + qy * qy)) * vz
        )
        return Odom(
            self.k * self.step_ns,
            (x[0], x[1], x[2]),
            (qw, qx, qy, qz),
            (bvx, bvy, bvz),
            (x[10], x[11], x[12]),
        )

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
        self.plant.step(cmd, self._exo)
        self.k += 1
        self._prepare(self.k)
        return self.check()

    def check(self) -> Status:
        """Whether the current state is inside the envelope."""
        x = self.plant.x
        px, py, pz, vx, vy, vz = x[0], x[1], x[2], x[3], x[4], x[5]
        wp, wq, wr = x[10], x[11], x[12]
        total = px + py + pz + vx + vy + vz + wp + wq + wr + x[6] + x[13] + x[14] + x[15] + x[16]
        if not math.isfinite(total):
            return Status.NONFINITE
        env = self.envelope
        if px * px + py * py + pz * pz > env.max_distance**2:
            return Status.FLYAWAY
        if vx * vx + vy * vy + vz * vz > env.max_speed**2:
            return Status.OVERSPEED
        if wp * wp + wq * wq + wr * wr > env.max_body_rate**2:
            return Status.OVERSPIN
        return Status.RUNNING
