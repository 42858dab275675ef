"""The rigid-body and rotor constants that both the plant and a controller's nominal model hold.

The plant (quad_dynamics) has one :class:`VehicleParams` as the truth; each controller owns a
separate one as its nominal model, so model error is explicit: a scenario that gives the
controller ``mass: 1.25`` and the plant ``mass: 5.0`` has a four-fold mass error.
Defaults are the paper's simulation values (section III).
"""

from __future__ import annotations

from dataclasses import dataclass

from quad_common.frames import Vec3
from quad_common.params import ParameterError, Params, check_len, check_nonneg, check_positive

__all__ = ["VehicleParams"]


@dataclass(frozen=True)
class VehicleParams(Params):
    """Mass, inertia and rotor constants of a "+" quadrotor (see :mod:`quad_common.mixer`)."""

    mass: float = 5.0
    """Total mass, kg."""
    inertia: Vec3 = (2.0, 3.0, 5.0)
    """Principal moments of inertia I_x, I_y, I_z about the body FLU axes, kg m^2."""
    arm_length: float = 0.2
    """Distance d from the centre of mass to each rotor axis, m."""
    lift_coefficient: float = 3.5e-5
    """alpha: rotor thrust = alpha w^2, N s^2/rad^2."""
    drag_torque_coefficient: float = 3.2e-3
    """alpha_d: rotor reaction torque = alpha_d w^2, N m s^2/rad^2 (the paper's value; real
    propellers have alpha_d / alpha of 0.01 to 0.02 m, this has 91 m)."""
    gravity: float = 9.81
    """g, m/s^2 (acts along -z of the ENU world)."""
    min_rotor_speed: float = 0.0
    """Lowest rotor speed the motors hold, rad/s (used when limits are enabled)."""
    max_rotor_speed: float = 1500.0
    """Highest rotor speed, rad/s (used when limits are enabled)."""

    def validate(self) -> None:
        check_len(self, "inertia", 3)
        check_positive(self, "mass", "inertia", "arm_length", "lift_coefficient", "gravity")
        check_nonneg(self, "drag_torque_coefficient", "min_rotor_speed")
        if not self.max_rotor_speed > self.min_rotor_speed:
            raise ParameterError(
                "max_rotor_speed",
                f"must exceed min_rotor_speed ({self.min_rotor_speed}), got {self.max_rotor_speed}",
            )
        ix, iy, iz = self.inertia
        if ix + iy < iz or iy + iz < ix or iz + ix < iy:
            raise ParameterError(
                "inertia", f"violates the triangle inequality of a rigid body: {self.inertia}"
            )

    @property
    def hover_speed(self) -> float:
        """Rotor speed at hover, sqrt(m g / (4 alpha)), rad/s."""
        return (self.mass * self.gravity / (4.0 * self.lift_coefficient)) ** 0.5

    @property
    def weight(self) -> float:
        """m g, N."""
        return self.mass * self.gravity
