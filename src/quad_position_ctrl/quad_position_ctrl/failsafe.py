"""The outer loop's failsafe (quad_common.failsafe): any position law wrapped with lost-input modes.

:class:`PositionFailsafe` has the law's ``update(stamp_ns, odom, ref)``; ``odom`` and ``ref`` are
the newest *valid* ones (their stamps say how old they are). Its output is the law's, with
``mode`` (:class:`quad_common.failsafe.Mode`) set:

- reference lost, state valid: the law flies a synthetic reference, the position where the
  reference was lost at rest with its yaw (``hold``); after ``land_after`` s the hold point sinks
  at ``descent_rate`` to z = 0 (``land``; with ``ground_idle`` the rotors then idle);
- state lost: a level attitude at the last yaw and the hover thrust (the vertical thrust of
  nominal flight through a first-order filter, ``hover_tau``), open loop (``hold``); after
  ``land_after`` s that thrust less the larger of ``m_nom k1_z descent_rate`` (the drag force of
  the descent rate in the law's drag model) and ``open_loop_drop`` of it (``land``): open loop,
  the vehicle sinks at the speed where drag balances the missing thrust plus the estimate's
  error, as PX4 descends without a vertical estimate.

Kernels. The failsafe's state is a tuple (:data:`State`)::

    (active: bool,      an input was lost at the previous update
     since_ns: int,     when the loss began (0 when not active)
     hold_x, hold_y, hold_z: float,   the hold point, m (the measured position at the loss)
     hold_psi: float,   the yaw held, rad (of the reference at the loss)
     hover_thrust: float)   the hover-thrust estimate, N

(:func:`initial_state`: not active, hover thrust m_nom g). :func:`position_failsafe_inputs` runs
the mode machine and gives the reference the law flies (the hold point's in ``hold``/``land``
with the state valid), :func:`position_open_loop` the command without a state,
:func:`hover_update` the estimate after a nominal update. :class:`PositionFailsafe` calls them
around any law's ``update``; :func:`position_failsafe_update` (around
:func:`quad_position_ctrl.controller.position_law`) and :func:`se3_position_failsafe_update`
(around :func:`quad_position_ctrl.se3.se3_position_law`) are whole updates for the batched loop.
Their inputs are what the loop hands the wrapper: the newest *valid* measured state and its stamp,
the newest valid reference and its stamp, and the update's time.
"""

from __future__ import annotations

import math
from typing import Any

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
    hover_thrust_step,
)
from quad_common.frames import Quat, Vec3
from quad_common.kernels import kernel
from quad_common.vehicle import VehicleParams
from quad_common.wire import Adaptation, AttitudeSetpoint, Odom, ReferencePoint, ThrustSetpoint
from quad_position_ctrl.controller import (
    PositionCoefficients,
    PositionCtrlParams,
    PositionOutput,
    position_law,
)
from quad_position_ctrl.se3 import Se3PositionCoefficients, se3_position_law

__all__ = [
    "PositionFailsafe",
    "State",
    "hover_update",
    "initial_state",
    "position_failsafe_coefficients",
    "position_failsafe_inputs",
    "position_failsafe_update",
    "position_open_loop",
    "se3_position_failsafe_update",
]

_ZERO3 = (0.0, 0.0, 0.0)

State = tuple[bool, int, float, float, float, float, float]
"""(active, since_ns, hold_x, hold_y, hold_z, hold_psi, hover_thrust): see the module docstring."""


def initial_state(nominal: VehicleParams) -> State:
    """The failsafe's state before its first update: nominal, hover thrust m_nom g."""
    return (False, 0, 0.0, 0.0, 0.0, 0.0, nominal.mass * nominal.gravity)


def position_failsafe_coefficients(
    params: FailsafeParams, loop: PositionCtrlParams, nominal: VehicleParams
) -> FailsafeCoefficients:
    """The failsafe coefficients of the outer loop ``loop`` around ``nominal``."""
    return failsafe_coefficients(params, 1.0 / loop.rate, nominal.mass * loop.k1[2] * params.descent_rate)


@kernel
def _yaw(q: Quat) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@kernel
def position_failsafe_inputs(
    fc: FailsafeCoefficients,
    state: State,
    p: Vec3,
    odom_ns: int,
    pd: Vec3,
    ref_q: Quat,
    vd: Vec3,
    ad: Vec3,
    ref_ns: int,
    now_ns: int,
) -> tuple[int, State, bool, Vec3, Quat, Vec3, Vec3]:
    """The mode machine at ``now_ns`` from the newest valid measured position ``p`` (stamped
    ``odom_ns``) and reference (position, yaw-only quaternion, velocity, acceleration; stamped
    ``ref_ns``): (mode code, the new state, closed: the law flies (the state is valid), and the
    reference it flies: the given one when ``NOMINAL``, else the hold point at rest with the held
    yaw, sinking at ``descent_rate`` to z = 0 in ``LAND``)."""
    active, since, hx, hy, hz, psi, hover = state
    state_ok = now_ns - odom_ns <= fc.state_timeout_ns
    ref_ok = now_ns - ref_ns <= fc.setpoint_timeout_ns
    mode, active, since, entered, lost_for = failsafe_mode(fc, active, since, state_ok, ref_ok, now_ns)
    if mode == NOMINAL:
        return mode, (False, 0, 0.0, 0.0, 0.0, 0.0, hover), True, pd, ref_q, vd, ad
    if entered:
        hx, hy, hz = p
        psi = _yaw(ref_q)
    held = (active, since, hx, hy, hz, psi, hover)
    if not state_ok:
        return mode, held, False, pd, ref_q, vd, ad
    z = hz
    vz = 0.0
    if mode == LAND:
        z = hz - fc.descent_rate * (lost_for - fc.land_after_ns) * 1e-9
        vz = -fc.descent_rate
        if z <= 0.0:
            z = 0.0
            vz = 0.0
    half = 0.5 * psi
    return mode, held, True, (hx, hy, z), (math.cos(half), 0.0, 0.0, math.sin(half)), (0.0, 0.0, vz), _ZERO3


@kernel
def position_open_loop(fc: FailsafeCoefficients, state: State, mode: int) -> tuple[Vec3, float]:
    """The open-loop command of a lost state: ((0, 0, held yaw) rad, U1 N): the hover thrust,
    in ``LAND`` less the larger of ``drag_drop`` and ``open_loop_drop`` of it (not below 0)."""
    thrust = state[6]
    if mode == LAND:
        a = fc.drag_drop
        b = fc.open_loop_drop * thrust
        drop = b if b > a else a  # max(a, b) as Python takes it
        t = thrust - drop
        thrust = 0.0 if t < 0.0 else t
    return (0.0, 0.0, state[5]), thrust


@kernel
def hover_update(fc: FailsafeCoefficients, state: State, q: Quat, u1: float) -> State:
    """The state after a ``NOMINAL`` update that commanded ``u1`` (N) at the measured attitude ``q``:
    the hover-thrust estimate stepped towards the vertical thrust."""
    _w, x, y, _z = q
    r22 = 1.0 - 2.0 * (x * x + y * y)
    hover = hover_thrust_step(state[6], u1 * r22, fc.dt, fc.hover_tau)
    return (state[0], state[1], state[2], state[3], state[4], state[5], hover)


@kernel
def position_failsafe_update(
    fc: FailsafeCoefficients,
    pc: PositionCoefficients,
    ac: AdaptiveCoefficients,
    state: State,
    estimate: Vec3,
    integral: Vec3,
    p: Vec3,
    q: Quat,
    vb: Vec3,
    odom_ns: int,
    pd: Vec3,
    ref_q: Quat,
    vd: Vec3,
    ad: Vec3,
    ref_ns: int,
    now_ns: int,
) -> tuple[Vec3, float, bool, Vec3, Vec3, Vec3, State, int]:
    """One update of :class:`PositionFailsafe` around the paper law at ``now_ns``, from the newest
    valid measured state (position, attitude, body velocity; stamped ``odom_ns``) and reference
    (stamped ``ref_ns``): ((phi_d, theta_d, psi_d) rad, U1 N, tilt clamped, e1 m, the new
    estimate, the new integral term, the new state, the mode code). Open loop (state lost): the
    estimates are kept, e1 is zero, not clamped."""
    mode, state, closed, pd, ref_q, vd, ad = position_failsafe_inputs(
        fc, state, p, odom_ns, pd, ref_q, vd, ad, ref_ns, now_ns
    )
    if not closed:
        angles, u1 = position_open_loop(fc, state, mode)
        return angles, u1, False, _ZERO3, estimate, integral, state, mode
    angles, u1, clamped, e1, estimate, integral, _ = position_law(
        pc, ac, estimate, integral, p, q, vb, pd, ref_q, vd, ad
    )
    if mode == NOMINAL:
        state = hover_update(fc, state, q, u1)
    return angles, u1, clamped, e1, estimate, integral, state, mode


@kernel
def se3_position_failsafe_update(
    fc: FailsafeCoefficients,
    sc: Se3PositionCoefficients,
    state: State,
    p: Vec3,
    q: Quat,
    vb: Vec3,
    odom_ns: int,
    pd: Vec3,
    ref_q: Quat,
    vd: Vec3,
    ad: Vec3,
    ref_ns: int,
    now_ns: int,
) -> tuple[Vec3, float, bool, Vec3, State, int]:
    """:func:`position_failsafe_update` around the SE(3) law: (angles rad, U1 N, tilt clamped,
    x_d - x m, the new state, the mode code)."""
    mode, state, closed, pd, ref_q, vd, ad = position_failsafe_inputs(
        fc, state, p, odom_ns, pd, ref_q, vd, ad, ref_ns, now_ns
    )
    if not closed:
        angles, u1 = position_open_loop(fc, state, mode)
        return angles, u1, False, _ZERO3, state, mode
    angles, u1, clamped, e1, _ = se3_position_law(sc, p, q, vb, pd, ref_q, vd, ad)
    if mode == NOMINAL:
        state = hover_update(fc, state, q, u1)
    return angles, u1, clamped, e1, state, mode


class PositionFailsafe:
    """``law`` (a PositionController or Se3PositionController) with the failsafe modes."""

    def __init__(self, law: Any, params: FailsafeParams, loop: PositionCtrlParams, nominal: VehicleParams):
        self.law = law
        self.dt = 1.0 / loop.rate
        self.state: State = initial_state(nominal)
        """The failsafe's state (the module docstring)."""
        self.set_params(params, loop, nominal)
        self.mode = Mode.NOMINAL

    @property
    def hover_thrust(self) -> float:
        """The estimate of the thrust that holds the vehicle, N."""
        return self.state[6]

    def set_params(self, params: FailsafeParams, loop: PositionCtrlParams, nominal: VehicleParams) -> None:
        """Take new failsafe settings, loop limits and nominal model (in flight: the mode, the hold
        point and the hover-thrust estimate are kept)."""
        self.params = params
        self.coefficients = position_failsafe_coefficients(params, loop, nominal)
        """The frozen numbers the failsafe kernels run with."""

    def update(self, stamp_ns: int, odom: Odom, ref: ReferencePoint) -> PositionOutput:
        fc = self.coefficients
        code, self.state, closed, pd, rq, vd, ad = position_failsafe_inputs(
            fc, self.state, odom.position, odom.stamp_ns, ref.position, ref.orientation, ref.velocity,
            ref.acceleration, ref.stamp_ns, stamp_ns,
        )  # fmt: skip
        self.mode = mode = MODES[code]
        if code == NOMINAL:
            out = self.law.update(stamp_ns, odom, ref)
            self.state = hover_update(fc, self.state, odom.orientation, out.thrust.thrust)
            return out
        if closed:  # the reference is lost: fly to the hold point, then let it sink
            held = ReferencePoint(stamp_ns, pd, rq, vd, ad, 0.0, 0.0)
            return self.law.update(stamp_ns, odom, held)._replace(mode=mode.value)
        angles, thrust = position_open_loop(fc, self.state, code)
        estimate = getattr(getattr(self.law, "bound", None), "estimate", _ZERO3)
        return PositionOutput(
            AttitudeSetpoint(stamp_ns, angles),
            ThrustSetpoint(stamp_ns, thrust),
            Adaptation(stamp_ns, estimate),
            False,
            _ZERO3,
            mode.value,
        )
