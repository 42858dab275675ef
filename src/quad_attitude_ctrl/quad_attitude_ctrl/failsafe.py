"""The inner loop's failsafe (quad_common.failsafe): any attitude law wrapped with lost-input modes.

:class:`AttitudeFailsafe` has the law's ``update(stamp_ns, odom, attitude, thrust)``; the inputs
are the newest *valid* ones (their stamps say how old they are). Its output is the law's, with
``mode`` set:

- setpoints lost, state valid: the law levels the vehicle at the last yaw with the last thrust
  (``hold``), then that thrust less ``open_loop_drop`` of it (``land``);
- state (attitude, body rates) lost: no torque, every rotor at the speed of the last thrust
  (``hold``; without an attitude measurement nothing can level the vehicle), then that thrust
  less ``open_loop_drop`` (``land``).

Kernels. The failsafe's state is a tuple (:data:`State`)::

    (active: bool,     an input was lost at the previous update
     since_ns: int,    when the loss began (0 when not active)
     hold_psi: float,  the yaw held, rad (of the attitude setpoint at the loss)
     hold_u1: float)   the thrust held, N (of the thrust setpoint at the loss)

(:data:`INITIAL_STATE`). :func:`attitude_failsafe_inputs` runs the mode machine and gives the
setpoint the law flies; :class:`AttitudeFailsafe` calls it around any law's ``update``;
:func:`attitude_failsafe_update` (around :func:`quad_attitude_ctrl.controller.attitude_law`) and
:func:`se3_attitude_failsafe_update` (the command filter and
:func:`quad_attitude_ctrl.se3.se3_attitude_law`) are whole updates for the batched loop. Their
inputs: the newest *valid* measured state and its stamp, the newest valid attitude and thrust
setpoints and their stamps, the update's time.
"""

from __future__ import annotations

from typing import Any

from quad_attitude_ctrl.controller import (
    AttitudeCoefficients,
    AttitudeOutput,
    FilterCoefficients,
    attitude_law,
)
from quad_attitude_ctrl.controller import command_filter as _command_filter
from quad_attitude_ctrl.se3 import Se3AttitudeCoefficients, se3_attitude_law
from quad_common.adaptive import AdaptiveCoefficients
from quad_common.failsafe import (
    LAND,
    MODES,
    NOMINAL,
    FailsafeCoefficients,
    FailsafeParams,
    Mode,
    failsafe_coefficients,
    failsafe_mode,
)
from quad_common.frames import Quat, Vec3
from quad_common.kernels import kernel
from quad_common.mixer import MixerCoefficients, mix
from quad_common.wire import Adaptation, AttitudeSetpoint, Odom, RotorSpeeds, ThrustSetpoint, WrenchCmd

__all__ = [
    "INITIAL_STATE",
    "AttitudeFailsafe",
    "State",
    "attitude_failsafe_inputs",
    "attitude_failsafe_update",
    "se3_attitude_failsafe_update",
]

_ZERO3 = (0.0, 0.0, 0.0)

State = tuple[bool, int, float, float]
"""(active, since_ns, hold_psi, hold_u1): see the module docstring."""

INITIAL_STATE: State = (False, 0, 0.0, 0.0)
"""The failsafe's state before its first update."""

Mix = tuple[tuple[float, float, float, float], bool, bool, bool]


@kernel
def attitude_failsafe_inputs(
    fc: FailsafeCoefficients,
    state: State,
    odom_ns: int,
    angles: Vec3,
    att_ns: int,
    u1: float,
    thrust_ns: int,
    now_ns: int,
) -> tuple[int, State, bool, Vec3, float]:
    """The mode machine at ``now_ns`` from the stamps of the newest valid measured state
    (``odom_ns``), attitude setpoint ``angles`` (rad, ``att_ns``) and thrust setpoint ``u1`` (N,
    ``thrust_ns``): (mode code, the new state, closed: the law flies (the state is valid), the
    setpoint: the given one when ``NOMINAL``, else level at the held yaw with the held thrust,
    less ``open_loop_drop`` of it in ``LAND``)."""
    active, since, psi, held = state
    state_ok = now_ns - odom_ns <= fc.state_timeout_ns
    sp_ok = now_ns - att_ns <= fc.setpoint_timeout_ns and now_ns - thrust_ns <= fc.setpoint_timeout_ns
    mode, active, since, entered, _ = failsafe_mode(fc, active, since, state_ok, sp_ok, now_ns)
    if mode == NOMINAL:
        return mode, (False, 0, 0.0, 0.0), True, angles, u1
    if entered:
        psi = angles[2]
        held = u1
    t = held
    if mode == LAND:
        t = t * (1.0 - fc.open_loop_drop)
    return mode, (active, since, psi, held), state_ok, (0.0, 0.0, psi), t


@kernel
def attitude_failsafe_update(
    fc: FailsafeCoefficients,
    c: AttitudeCoefficients,
    ac: AdaptiveCoefficients,
    mc: MixerCoefficients,
    filt: FilterCoefficients,
    state: State,
    estimate: Vec3,
    integral: Vec3,
    fx: Vec3,
    fxd: Vec3,
    started: bool,
    q: Quat,
    rates: Vec3,
    altitude: float,
    odom_ns: int,
    angles: Vec3,
    att_ns: int,
    u1: float,
    thrust_ns: int,
    now_ns: int,
) -> tuple[Mix, Vec3, Vec3, Vec3, Vec3, Vec3, Vec3, bool, float, State, int]:
    """One update of :class:`AttitudeFailsafe` around the paper law at ``now_ns``, from the newest
    valid measured state (attitude, body rates, altitude m; stamped ``odom_ns``) and setpoints
    (stamped ``att_ns``, ``thrust_ns``), with the command filter at (``fx``, ``fxd``, ``started``;
    ``filt`` as :func:`attitude_law` takes it): (the mixer's result, the torques N m, e3 rad, the
    new estimate, the new integral term, the filter's new x, x', started, the wrench's U1 N, the
    new state, the mode code). Open loop (state lost): every rotor at the speed of the thrust, no
    torque, e3 zero, the estimates and the filter kept."""
    mode, state, closed, angles, u1 = attitude_failsafe_inputs(
        fc, state, odom_ns, angles, att_ns, u1, thrust_ns, now_ns
    )
    if not closed:
        return (
            mix(mc, u1, 0.0, 0.0, 0.0),
            _ZERO3,
            _ZERO3,
            estimate,
            integral,
            fx,
            fxd,
            started,
            u1,
            state,
            mode,
        )
    m, torque, e3, estimate, integral, fx, fxd = attitude_law(
        c, ac, mc, filt, estimate, integral, fx, fxd, started, q, rates, altitude, angles, u1
    )
    wrench_u1 = 0.0 if (u1 <= 0.0 and c.idle_at_zero_thrust) else u1
    return m, torque, e3, estimate, integral, fx, fxd, True, wrench_u1, state, mode


@kernel
def se3_attitude_failsafe_update(
    fc: FailsafeCoefficients,
    c: Se3AttitudeCoefficients,
    mc: MixerCoefficients,
    filt: FilterCoefficients,
    state: State,
    fx: Vec3,
    fxd: Vec3,
    started: bool,
    q: Quat,
    rates: Vec3,
    odom_ns: int,
    angles: Vec3,
    att_ns: int,
    u1: float,
    thrust_ns: int,
    now_ns: int,
) -> tuple[Mix, Vec3, Vec3, Vec3, Vec3, Vec3, Vec3, bool, float, State, int]:
    """:func:`attitude_failsafe_update` around the SE(3) inner loop (the command filter when
    ``c.filter_on``, then :func:`se3_attitude_law`): (the mixer's result, the moment N m, e3 rad,
    e_R, e_Om rad/s, the filter's new x, x', started, the wrench's U1 N, the new state, the mode
    code); open loop: e_R and e_Om zero."""
    mode, state, closed, angles, u1 = attitude_failsafe_inputs(
        fc, state, odom_ns, angles, att_ns, u1, thrust_ns, now_ns
    )
    if not closed:
        return mix(mc, u1, 0.0, 0.0, 0.0), _ZERO3, _ZERO3, _ZERO3, _ZERO3, fx, fxd, started, u1, state, mode
    if c.filter_on:
        xd, dxd, ddxd = _command_filter(filt, fx, fxd, started, angles)
        fx, fxd, started = xd, dxd, True
    else:
        xd, dxd, ddxd = angles, _ZERO3, _ZERO3
    m, torque, e3, er, eo = se3_attitude_law(c, mc, xd, dxd, ddxd, q, rates, u1)
    return m, torque, e3, er, eo, fx, fxd, started, u1, state, mode


class AttitudeFailsafe:
    """``law`` (an AttitudeController or Se3AttitudeController) with the failsafe modes."""

    def __init__(self, law: Any, params: FailsafeParams) -> None:
        self.law = law
        self.set_params(params)
        self.state: State = INITIAL_STATE
        """The failsafe's state (the module docstring)."""
        self.mode = Mode.NOMINAL

    def set_params(self, params: FailsafeParams) -> None:
        """Take new failsafe settings (in flight: the mode and what it holds are kept)."""
        self.params = params
        self.coefficients = failsafe_coefficients(params)
        """The frozen numbers the failsafe kernels run with."""

    def update(
        self, stamp_ns: int, odom: Odom, attitude: AttitudeSetpoint, thrust: ThrustSetpoint
    ) -> AttitudeOutput:
        code, self.state, closed, angles, u1 = attitude_failsafe_inputs(
            self.coefficients, self.state, odom.stamp_ns, attitude.angles, attitude.stamp_ns,
            thrust.thrust, thrust.stamp_ns, stamp_ns,
        )  # fmt: skip
        self.mode = mode = MODES[code]
        if code == NOMINAL:
            return self.law.update(stamp_ns, odom, attitude, thrust)
        if closed:
            out = self.law.update(
                stamp_ns, odom, AttitudeSetpoint(stamp_ns, angles), ThrustSetpoint(stamp_ns, u1)
            )
            return out._replace(mode=mode.value)
        mixed = self.law.mixer.mix(u1, 0.0, 0.0, 0.0)
        estimate = self.law.bound.estimate if hasattr(self.law, "bound") else _ZERO3
        return AttitudeOutput(
            RotorSpeeds(stamp_ns, mixed.speeds),
            WrenchCmd(stamp_ns, u1, _ZERO3),
            Adaptation(stamp_ns, estimate),
            mixed,
            _ZERO3,
            mode.value,
        )
