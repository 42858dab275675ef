"""The sensors and the measured state of N vehicles, stepped together: the batched loop's sensor stage.

:class:`MeasuredBatch` is built from the :class:`quad_sensors.sensors.SensorSuite` of each
vehicle (the very objects the single loop builds) and, at every base step, turns the plant states
of the active vehicles into their measured odometry, float for float what each suite's
``step(k, truth, acc).measured`` returns. The per-sample numerics are the kernels of
:mod:`quad_sensors` (``imu_sample``, ``baro_pressure``, ``gps_fix``, ``mocap_pose``, the measured
state's ``mocap_velocity``, ``gps_velocity``, ``baro_velocity``, ``baro_height``,
``low_passed_difference``, ``mocap_output``, ``gps_baro_output``), called from one compiled loop
over vehicles (:func:`quad_common.kernels.jit`); what is here is only the plumbing: the held
values, the delay lines and the noise buffers.

Random numbers. Each noise channel of each vehicle has its own generator (the suite's
``Generator.spawn`` tree), and the single loop draws it in blocks (``NormalStream``: 4,095
values; ``RowSource``: 1,024 IMU rows, 512 mocap rows) and reads the values in order, so a
channel's values depend only on how many it has used. This stage draws the same blocks through
the same objects (their public ``block()``, the function a refill calls), copies them into one
array per kind of channel, and the compiled loop reads them in the same order; a block is drawn
when fewer values are left than one sample may use (drawing ahead changes nothing, the channel
being its own generator). The kernels take the samples as arguments; they never draw.

Structure. The vehicles must share what decides which code runs when (:func:`structure`: the
decimations, the sources, the enabled sensors, the mocap latency and the output delay); their
parameters (noise, biases, sites, gravity, time constants, timeouts) may differ, and so may their
sensor faults (``sensors.faults``: any number per sensor, any windows, kinds and biases).

Faults. Each sample goes through the fault kernels of :mod:`quad_sensors.faults`
(``active_fault``, ``fault_memory``, ``biased_vector``, ``biased_pressure``, ``biased_fix``) as the
suite's ``FaultInjector`` applies them: the windows of every vehicle and sensor in one array
(padded with windows that never act), the last clean and the frozen sample's values per vehicle
and sensor held here; a dropped sample is not handed to the measured state (so its position and
rates age into the timeout's NaN exactly as in the single loop).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence

import numpy as np

from quad_common.frames import quat_rotate_inverse
from quad_common.kernels import jit, kernel, vehicles
from quad_common.schedule import dt_ns
from quad_dynamics.core import truth_of
from quad_sensors.baro import BaroCoefficients, baro_pressure
from quad_sensors.faults import (
    BIAS,
    DROPOUT,
    FREEZE,
    NONE,
    active_fault,
    biased_fix,
    biased_pressure,
    biased_vector,
    fault_memory,
)
from quad_sensors.gps import GpsCoefficients, LocalTangentFrame, geodetic_to_enu, gps_fix
from quad_sensors.imu import NOISE_WIDTH as IMU_WIDTH
from quad_sensors.imu import ImuCoefficients, imu_sample
from quad_sensors.measured import (
    MeasuredCoefficients,
    baro_height,
    baro_velocity,
    differentiator_gain,
    gps_baro_output,
    gps_velocity,
    low_passed_difference,
    mocap_output,
    mocap_velocity,
)
from quad_sensors.mocap import NOISE_WIDTH as MOCAP_WIDTH
from quad_sensors.mocap import MocapCoefficients, mocap_pose
from quad_sensors.noise import NormalStream, RowSource
from quad_sensors.sensors import SensorSuite, SensorSuiteParams

__all__ = ["MeasuredBatch", "structure", "unsupported"]

_SOURCES = {"truth": 0, "mocap": 1, "gps_baro": 2}

# Columns of the float state (per vehicle): the measured state's held values.
_GYRO, _QIMU, _POS, _Q, _VB = 0, 3, 7, 10, 14  # gyro 3, AHRS q 4, mocap position 3, q 4, body velocity 3
_XY, _Z, _VXY, _VZ = 17, 19, 20, 22  # GPS east/north 2, baro height, velocity east/north 2, up
_P3, _V3, _H3, _A3 = 23, 26, 29, 30  # mocap differentiator: last position 3, value 3, interval, gain
_PXY, _HXY, _AXY = 31, 33, 34  # GPS differentiator (its value is _VXY)
_PZ, _HZ, _AZ = 35, 36, 37  # baro differentiator (its value is _VZ)
_NF = 38
# Columns of the integer state.
_IMU_NS, _POS_NS, _XY_NS, _Z_NS = 0, 1, 2, 3
_HAS_GYRO, _HAS_POS, _HAS_XY, _HAS_Z = 4, 5, 6, 7
_T3, _HAS_T3, _TXY, _HAS_TXY, _TZ, _HAS_TZ = 8, 9, 10, 11, 12, 13
_RING_N, _DELAY_N = 14, 15  # truths pushed into the mocap delay line, odoms into the output delay line
_NI = 16
# Value channels (NormalStream), rows of the value buffers.
_BARO, _GPS_H, _GPS_V, _VEL, _VEL_UP = 0, 1, 2, 3, 4
_NV = 5
_MAX_DRAW = 3
"""Values one sample may take from one value channel."""

_NAN = math.nan

_FAULTY = ("imu", "baro", "gps", "mocap")
"""The sensors in the order of the fault arrays' second axis."""
_F_IMU, _F_BARO, _F_GPS, _F_MOCAP = 0, 1, 2, 3
_FW = 7
"""Values a fault keeps of a sample: IMU AHRS q 4 and gyro 3; barometer pressure; GPS latitude,
longitude, altitude; mocap position 3 and q 4 (the fields the measured state reads)."""
_NEVER = (math.inf, math.inf, 0.0, 0.0, 0.0, 0.0)
"""A window that never acts (pads the fault arrays)."""


def unsupported(sensors_params: SensorSuiteParams) -> str | None:
    """The key of what :class:`MeasuredBatch` cannot reproduce, with the reason; None when it can
    (today: every suite)."""
    return None


@kernel
def _faulted(
    k: int,
    win: np.ndarray,
    mem: np.ndarray,
    has: np.ndarray,
    clean: tuple[float, float, float, float, float, float, float],
) -> tuple[int, int, tuple[float, float, float, float, float, float, float]]:  # pragma: no cover - compiled
    """One sample of one sensor through its faults (windows ``win`` (F, 6), kept values ``mem``
    (2, 7): last clean, frozen; ``has`` (2,)): (kind, window row, the values before any bias)."""
    i = active_fault(k, win)
    kind = NONE if i < 0 else int(win[i, 2])
    last = (mem[0, 0], mem[0, 1], mem[0, 2], mem[0, 3], mem[0, 4], mem[0, 5], mem[0, 6])
    frozen = (mem[1, 0], mem[1, 1], mem[1, 2], mem[1, 3], mem[1, 4], mem[1, 5], mem[1, 6])
    values, last, has_last, frozen, has_frozen = fault_memory(
        kind, clean, last, has[0] != 0, frozen, has[1] != 0
    )
    for j in range(_FW):
        mem[0, j] = last[j]
        mem[1, j] = frozen[j]
    has[0] = 1 if has_last else 0
    has[1] = 1 if has_frozen else 0
    return kind, i, values


def structure(suite: SensorSuite) -> Hashable:
    """What the vehicles of one :class:`MeasuredBatch` must share: which code runs at which step."""
    p = suite.params
    m = suite.measured
    return (
        tuple(sorted(suite.decimations.items())),
        p.measured.enabled,
        p.measured.source if m is not None else None,
        p.measured.velocity_source if m is not None else None,
        suite.mocap.latency_steps if suite.mocap is not None else 0,
        suite.delay_outputs,
    )


def _step(
    k,
    step_ns,
    S,
    acc,
    dec,
    src,
    diff,
    latency,
    delay,
    ci,
    cb,
    cg,
    cm,
    cmeas,
    fs,
    ist,
    ring,
    dline,
    imu_rows,
    imu_i,
    mocap_rows,
    mocap_i,
    vals,
    val_i,
    val_end,
    odom,
    mask,
    fwin,
    fmem,
    fhas,
):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """One base step of every vehicle (compiled). Returns (published any, a buffer needs a refill)."""
    n_imu, n_baro, n_gps, n_mocap, n_meas = dec[0], dec[1], dec[2], dec[3], dec[4]
    stamp = k * step_ns
    refill = False
    due_meas = n_meas != 0 and k % n_meas == 0
    nv = S.shape[1]
    nf = fwin.shape[2]
    for v in range(nv):
        pos, q, vb, w = truth_of(
            (S[0, v], S[1, v], S[2, v], S[3, v], S[4, v], S[5, v], S[6, v], S[7, v], S[8, v], S[9, v],
             S[10, v], S[11, v], S[12, v])
        )  # fmt: skip
        mc = cmeas[v]
        if n_imu != 0 and k % n_imu == 0:
            c = ci[v]
            j = imu_i[v]
            e = imu_rows[v, j]
            if c.noisy:
                imu_i[v] = j + 1
                if j + 1 >= imu_rows.shape[1]:
                    refill = True
            qm, om, _ = imu_sample(c, q, w, (acc[0, v], acc[1, v], acc[2, v]), e)
            usable = True
            if nf != 0:
                kind, fi, fv = _faulted(
                    k, fwin[v, _F_IMU], fmem[v, _F_IMU], fhas[v, _F_IMU],
                    (qm[0], qm[1], qm[2], qm[3], om[0], om[1], om[2]),
                )  # fmt: skip
                if kind == DROPOUT:
                    usable = False
                elif kind == FREEZE:
                    qm = (fv[0], fv[1], fv[2], fv[3])
                    om = (fv[4], fv[5], fv[6])
                elif kind == BIAS:
                    om = biased_vector(om, fwin[v, _F_IMU, fi])
            if usable:
                for i in range(3):
                    fs[v, _GYRO + i] = om[i]
                for i in range(4):
                    fs[v, _QIMU + i] = qm[i]
                ist[v, _IMU_NS] = stamp
                ist[v, _HAS_GYRO] = 1
        if n_baro != 0 and k % n_baro == 0:
            c = cb[v]
            noise = 0.0
            if c.noisy:
                j = val_i[_BARO, v]
                noise = vals[_BARO, v, j]
                val_i[_BARO, v] = j + 1
            p = baro_pressure(c, pos[2], noise)
            usable = True
            if nf != 0:
                kind, fi, fv = _faulted(
                    k, fwin[v, _F_BARO], fmem[v, _F_BARO], fhas[v, _F_BARO], (p, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                )
                if kind == DROPOUT:
                    usable = False
                elif kind == FREEZE:
                    p = fv[0]
                elif kind == BIAS:
                    p = biased_pressure(p, fwin[v, _F_BARO, fi])
            if src == 2 and usable:
                z = baro_height(mc, p)
                fs[v, _Z] = z
                ist[v, _Z_NS] = stamp
                ist[v, _HAS_Z] = 1
                if diff:
                    if ist[v, _HAS_TZ] != 0 and stamp > ist[v, _TZ]:
                        h = (stamp - ist[v, _TZ]) * 1e-9
                        if h != fs[v, _HZ]:
                            fs[v, _HZ] = h
                            fs[v, _AZ] = differentiator_gain(mc.tau, h)
                        fs[v, _VZ] = low_passed_difference(fs[v, _VZ], fs[v, _AZ], 1.0 / h, z, fs[v, _PZ])
                    ist[v, _TZ] = stamp
                    ist[v, _HAS_TZ] = 1
                    fs[v, _PZ] = z
                else:
                    n_u = 0.0
                    if mc.noisy:
                        j = val_i[_VEL_UP, v]
                        n_u = vals[_VEL_UP, v, j]
                        val_i[_VEL_UP, v] = j + 1
                    fs[v, _VZ] = baro_velocity(mc.noisy, q, vb, n_u)
        if n_gps != 0 and k % n_gps == 0:
            c = cg[v]
            ne = 0.0
            nn = 0.0
            nu = 0.0
            if c.h_noisy:
                j = val_i[_GPS_H, v]
                ne = vals[_GPS_H, v, j]
                nn = vals[_GPS_H, v, j + 1]
                val_i[_GPS_H, v] = j + 2
            if c.v_noisy:
                j = val_i[_GPS_V, v]
                nu = vals[_GPS_V, v, j]
                val_i[_GPS_V, v] = j + 1
            lat, lon, alt = gps_fix(c, pos[0], pos[1], pos[2], ne, nn, nu)
            usable = True
            if nf != 0:
                kind, fi, fv = _faulted(
                    k, fwin[v, _F_GPS], fmem[v, _F_GPS], fhas[v, _F_GPS], (lat, lon, alt, 0.0, 0.0, 0.0, 0.0)
                )
                if kind == DROPOUT:
                    usable = False
                elif kind == FREEZE:
                    lat, lon, alt = fv[0], fv[1], fv[2]
                elif kind == BIAS:
                    lat, lon, alt = biased_fix(c.frame, lat, lon, alt, fwin[v, _F_GPS, fi])
            if src == 2 and usable:
                x, y, _ = geodetic_to_enu(mc.frame, lat, lon, alt)
                fs[v, _XY] = x
                fs[v, _XY + 1] = y
                ist[v, _XY_NS] = stamp
                ist[v, _HAS_XY] = 1
                if diff:
                    if ist[v, _HAS_TXY] != 0 and stamp > ist[v, _TXY]:
                        h = (stamp - ist[v, _TXY]) * 1e-9
                        if h != fs[v, _HXY]:
                            fs[v, _HXY] = h
                            fs[v, _AXY] = differentiator_gain(mc.tau, h)
                        a = fs[v, _AXY]
                        inv_h = 1.0 / h
                        fs[v, _VXY] = low_passed_difference(fs[v, _VXY], a, inv_h, x, fs[v, _PXY])
                        fs[v, _VXY + 1] = low_passed_difference(fs[v, _VXY + 1], a, inv_h, y, fs[v, _PXY + 1])
                    ist[v, _TXY] = stamp
                    ist[v, _HAS_TXY] = 1
                    fs[v, _PXY] = x
                    fs[v, _PXY + 1] = y
                else:
                    n_e = 0.0
                    n_n = 0.0
                    if mc.noisy:
                        j = val_i[_VEL, v]
                        n_e = vals[_VEL, v, j]
                        n_n = vals[_VEL, v, j + 1]
                        val_i[_VEL, v] = j + 2
                    vxy = gps_velocity(mc.noisy, q, vb, n_e, n_n)
                    fs[v, _VXY] = vxy[0]
                    fs[v, _VXY + 1] = vxy[1]
        if latency != 0:
            slot = ist[v, _RING_N] % (latency + 1)
            for i in range(3):
                ring[slot, v, i] = pos[i]
                ring[slot, v, 7 + i] = vb[i]
            for i in range(4):
                ring[slot, v, 3 + i] = q[i]
            ist[v, _RING_N] += 1
        if n_mocap != 0 and k % n_mocap == 0:
            cpos = pos
            cq = q
            cvb = vb
            if latency != 0:
                cnt = ist[v, _RING_N]
                old = cnt - (latency + 1) if cnt > latency + 1 else 0
                o = old % (latency + 1)
                cpos = (ring[o, v, 0], ring[o, v, 1], ring[o, v, 2])
                cq = (ring[o, v, 3], ring[o, v, 4], ring[o, v, 5], ring[o, v, 6])
                cvb = (ring[o, v, 7], ring[o, v, 8], ring[o, v, 9])
            c = cm[v]
            j = mocap_i[v]
            e = mocap_rows[v, j]
            if c.noisy:
                mocap_i[v] = j + 1
                if j + 1 >= mocap_rows.shape[1]:
                    refill = True
            mpos, mq = mocap_pose(c, cpos, cq, e)
            usable = True
            if nf != 0:
                kind, fi, fv = _faulted(
                    k, fwin[v, _F_MOCAP], fmem[v, _F_MOCAP], fhas[v, _F_MOCAP],
                    (mpos[0], mpos[1], mpos[2], mq[0], mq[1], mq[2], mq[3]),
                )  # fmt: skip
                if kind == DROPOUT:
                    usable = False
                elif kind == FREEZE:
                    mpos = (fv[0], fv[1], fv[2])
                    mq = (fv[3], fv[4], fv[5], fv[6])
                elif kind == BIAS:
                    mpos = biased_vector(mpos, fwin[v, _F_MOCAP, fi])
            if src == 1 and usable:
                for i in range(3):
                    fs[v, _POS + i] = mpos[i]
                for i in range(4):
                    fs[v, _Q + i] = mq[i]
                ist[v, _POS_NS] = stamp
                ist[v, _HAS_POS] = 1
                if diff:
                    if ist[v, _HAS_T3] != 0 and stamp > ist[v, _T3]:
                        h = (stamp - ist[v, _T3]) * 1e-9
                        if h != fs[v, _H3]:
                            fs[v, _H3] = h
                            fs[v, _A3] = differentiator_gain(mc.tau, h)
                        a = fs[v, _A3]
                        inv_h = 1.0 / h
                        for i in range(3):
                            fs[v, _V3 + i] = low_passed_difference(
                                fs[v, _V3 + i], a, inv_h, mpos[i], fs[v, _P3 + i]
                            )
                    ist[v, _T3] = stamp
                    ist[v, _HAS_T3] = 1
                    for i in range(3):
                        fs[v, _P3 + i] = mpos[i]
                    mvb = quat_rotate_inverse(mq, (fs[v, _V3], fs[v, _V3 + 1], fs[v, _V3 + 2]))
                else:
                    d = (0.0, 0.0, 0.0)
                    if mc.noisy:
                        j = val_i[_VEL, v]
                        d = (vals[_VEL, v, j], vals[_VEL, v, j + 1], vals[_VEL, v, j + 2])
                        val_i[_VEL, v] = j + 3
                    mvb = mocap_velocity(mc.noisy, mq, cq, cvb, d)
                for i in range(3):
                    fs[v, _VB + i] = mvb[i]
        for ch in range(vals.shape[0]):
            if val_end[ch, v] - val_i[ch, v] < _MAX_DRAW:
                refill = True
        if due_meas:
            ok = True
            if src == 0:
                opos, oq, ovb, ow = pos, q, vb, w
            elif src == 1:
                ok = ist[v, _HAS_POS] != 0 and ist[v, _HAS_GYRO] != 0
                opos, oq, ovb, ow = mocap_output(
                    mc,
                    stamp,
                    ist[v, _POS_NS],
                    ist[v, _IMU_NS],
                    (fs[v, _POS], fs[v, _POS + 1], fs[v, _POS + 2]),
                    (fs[v, _Q], fs[v, _Q + 1], fs[v, _Q + 2], fs[v, _Q + 3]),
                    (fs[v, _VB], fs[v, _VB + 1], fs[v, _VB + 2]),
                    (fs[v, _GYRO], fs[v, _GYRO + 1], fs[v, _GYRO + 2]),
                    (fs[v, _QIMU], fs[v, _QIMU + 1], fs[v, _QIMU + 2], fs[v, _QIMU + 3]),
                )
            else:
                ok = ist[v, _HAS_XY] != 0 and ist[v, _HAS_Z] != 0 and ist[v, _HAS_GYRO] != 0
                opos, oq, ovb, ow = gps_baro_output(
                    mc,
                    stamp,
                    ist[v, _IMU_NS],
                    ist[v, _XY_NS],
                    ist[v, _Z_NS],
                    fs[v, _XY],
                    fs[v, _XY + 1],
                    fs[v, _Z],
                    fs[v, _VXY],
                    fs[v, _VXY + 1],
                    fs[v, _VZ],
                    (fs[v, _GYRO], fs[v, _GYRO + 1], fs[v, _GYRO + 2]),
                    (fs[v, _QIMU], fs[v, _QIMU + 1], fs[v, _QIMU + 2], fs[v, _QIMU + 3]),
                )
            mask[v] = ok
            if ok:
                for i in range(3):
                    odom[i, v] = opos[i]
                    odom[7 + i, v] = ovb[i]
                    odom[10 + i, v] = ow[i]
                for i in range(4):
                    odom[3 + i, v] = oq[i]
                if delay != 0:
                    cnt = ist[v, _DELAY_N]
                    slot = cnt % (delay + 1)
                    for i in range(13):
                        dline[slot, v, i] = odom[i, v]
                    cnt += 1
                    ist[v, _DELAY_N] = cnt
                    o = (cnt - (delay + 1) if cnt > delay + 1 else 0) % (delay + 1)
                    for i in range(13):
                        odom[i, v] = dline[o, v, i]
    return due_meas, refill


_compiled: list = []


def _kernel_step():  # type: ignore[no-untyped-def]
    if not _compiled:
        _compiled.append(jit(_step))
    return _compiled[0]


def _typed(items: list) -> object:
    return vehicles(items)


_NO_IMU = ImuCoefficients(9.81, False, False, False, False)
_NO_BARO = BaroCoefficients(0.0, 101325.0, False)
_NO_MOCAP = MocapCoefficients(False, False, False)


class MeasuredBatch:
    """The measured state of N vehicles (see the module docstring).

    ``suites``: each vehicle's :class:`SensorSuite`, built as the single loop builds it, fresh
    (never stepped; this stage draws their noise from then on), sharing a :func:`structure`;
    ``dt``: the base step, s. ValueError when a suite is not supported (:func:`unsupported`) or
    the structures differ.
    """

    def __init__(self, suites: Sequence[SensorSuite], dt: float) -> None:
        suites = list(suites)
        if not suites:
            raise ValueError("no vehicles")
        for s in suites:
            why = unsupported(s.params)
            if why is not None:
                raise ValueError(why)
        key = structure(suites[0])
        if any(structure(s) != key for s in suites[1:]):
            raise ValueError("the sensor suites differ in structure (decimations, sources, latency, delay)")
        s0 = suites[0]
        self.suites = suites
        """The vehicles' suites (for their noise), in the order of the columns."""
        self.dt = dt
        self.step_ns = dt_ns(dt)
        d = s0.decimations
        self.decimations = np.array(
            [d.get("imu", 0), d.get("baro", 0), d.get("gps", 0), d.get("mocap", 0), d.get("measured", 0)],
            dtype=np.int64,
        )
        self.imu_decimation = int(self.decimations[0])
        """Decimation of the IMU (0: none): ``step`` needs ``acc`` at the steps it divides."""
        self.source = _SOURCES[s0.params.measured.source] if s0.measured is not None else 0
        self.differentiated = (
            s0.measured is not None and s0.params.measured.velocity_source == "differentiated"
        )
        self.latency = s0.mocap.latency_steps if s0.mocap is not None else 0
        self.delay = s0.delay_outputs
        n = len(suites)
        self.odom = np.zeros((13, n))
        """The measured state of the last step that published one: position 3, quaternion (w, x, y, z)
        4, body linear velocity 3, body rates 3; a column is valid where ``step`` returned True."""
        self._mask = np.zeros(n, dtype=np.bool_)
        self._fs = np.zeros((n, _NF))
        for col in (_H3, _HXY, _HZ):
            self._fs[:, col] = -1.0
        for col in (_A3, _AXY, _AZ):
            self._fs[:, col] = 1.0
        self._is = np.zeros((n, _NI), dtype=np.int64)
        self._ring = np.zeros((self.latency + 1, n, 10))
        self._dline = np.zeros((self.delay + 1, n, 13))
        self._acc0 = np.zeros((3, n))
        self._coefficients()
        self._fault_arrays()
        self._noise_sources()
        self._imu_rows = np.zeros((n, self._imu_block, IMU_WIDTH))
        self._imu_i = np.zeros(n, dtype=np.int64)
        self._mocap_rows = np.zeros((n, self._mocap_block, MOCAP_WIDTH))
        self._mocap_i = np.zeros(n, dtype=np.int64)
        width = 2 * max([1, *(s.block_size for row in self._streams for s in row if s is not None)])
        self._vals = np.zeros((_NV, n, width))
        self._val_i = np.zeros((_NV, n), dtype=np.int64)
        self._val_end = np.full((_NV, n), width, dtype=np.int64)  # a channel that never draws is never short
        for v in range(n):
            self._refill_rows(v, force=True)
            for ch in range(_NV):
                if self._streams[ch][v] is not None:
                    self._val_end[ch, v] = 0
        self._refill_values()

    # ------------------------------------------------------------------ set-up

    def _coefficients(self) -> None:
        s = self.suites
        frame = LocalTangentFrame(47.397742, 8.545594, 488.0).coefficients
        self._ci = _typed([x.imu.coefficients if x.imu is not None else _NO_IMU for x in s])
        self._cb = _typed([x.baro.coefficients if x.baro is not None else _NO_BARO for x in s])
        self._cg = _typed(
            [x.gps.coefficients if x.gps is not None else GpsCoefficients(frame, False, False) for x in s]
        )
        self._cm = _typed([x.mocap.coefficients if x.mocap is not None else _NO_MOCAP for x in s])
        self._cmeas = _typed(
            [
                x.measured.coefficients
                if x.measured is not None
                else MeasuredCoefficients(math.inf, False, False, 0.0, 101325.0, 0.0, frame)
                for x in s
            ]
        )

    def _fault_arrays(self) -> None:
        """Every vehicle's fault windows per sensor (padded with windows that never act) and what
        its faults keep (the last clean and the frozen sample)."""
        n = len(self.suites)
        injectors = [s.fault_injectors for s in self.suites]
        width = max([0, *(len(f.windows) for d in injectors for f in d.values())])
        self._fwin = np.empty((n, len(_FAULTY), width, 6))
        self._fwin[...] = _NEVER
        for v, d in enumerate(injectors):
            for si, name in enumerate(_FAULTY):
                rows = d[name].windows if name in d else ()
                if rows:
                    self._fwin[v, si, : len(rows)] = rows
        self._fmem = np.zeros((n, len(_FAULTY), 2, _FW))
        self._fhas = np.zeros((n, len(_FAULTY), 2), dtype=np.int64)

    def _noise_sources(self) -> None:
        s = self.suites
        self._imu_src: list[RowSource | None] = [x.imu.noise if x.imu is not None else None for x in s]
        self._mocap_src: list[RowSource | None] = [x.mocap.noise if x.mocap is not None else None for x in s]
        self._imu_block = max([1, *(r.block_rows for r in self._imu_src if r is not None)])
        self._mocap_block = max([1, *(r.block_rows for r in self._mocap_src if r is not None)])

        def used(stream: NormalStream | None) -> NormalStream | None:
            return stream if stream is not None and stream.std > 0.0 else None

        src = self.source
        self._streams: list[list[NormalStream | None]] = [
            [used(x.baro.noise) if x.baro is not None else None for x in s],
            [used(x.gps.h_noise) if x.gps is not None else None for x in s],
            [used(x.gps.v_noise) if x.gps is not None else None for x in s],
            [
                used(x.measured.noise)
                if x.measured is not None and src != 0 and not self.differentiated
                else None
                for x in s
            ],
            [
                used(x.measured.noise_up)
                if x.measured is not None and src == 2 and not self.differentiated
                else None
                for x in s
            ],
        ]

    def _refill_rows(self, v: int, force: bool = False) -> None:
        for src, rows, idx in (
            (self._imu_src[v], self._imu_rows, self._imu_i),
            (self._mocap_src[v], self._mocap_rows, self._mocap_i),
        ):
            if src is not None and (force or idx[v] >= rows.shape[1]):
                block = src.block()
                rows[v, : len(block)] = block
                idx[v] = 0

    def _refill_values(self) -> None:
        vals, idx, end = self._vals, self._val_i, self._val_end
        for ch in range(_NV):
            for v, stream in enumerate(self._streams[ch]):
                if stream is None:
                    continue
                i, e = int(idx[ch, v]), int(end[ch, v])
                if e - i >= _MAX_DRAW:
                    continue
                rest = e - i
                vals[ch, v, :rest] = vals[ch, v, i:e].copy()
                block = stream.block()
                vals[ch, v, rest : rest + len(block)] = block
                idx[ch, v] = 0
                end[ch, v] = rest + len(block)

    # ------------------------------------------------------------------ stepping

    def step(self, k: int, S: np.ndarray, acc: np.ndarray | None) -> np.ndarray | None:
        """Step ``k`` of the N active vehicles: ``S`` their plant states (17, N), ``acc`` their
        world kinematic accelerations (3, N) at the steps the IMU is due (else None). None when
        no measured state is due at ``k``; else the mask (N,) of the vehicles whose measured
        state was published, written to :attr:`odom`."""
        imu_n = self.imu_decimation
        if acc is None:
            if imu_n and k % imu_n == 0:
                raise ValueError(f"step {k}: the IMU is due, acc is needed")
            acc = self._acc0
        published, refill = _kernel_step()(
            k,
            self.step_ns,
            S,
            acc,
            self.decimations,
            self.source,
            self.differentiated,
            self.latency,
            self.delay,
            self._ci,
            self._cb,
            self._cg,
            self._cm,
            self._cmeas,
            self._fs,
            self._is,
            self._ring,
            self._dline,
            self._imu_rows,
            self._imu_i,
            self._mocap_rows,
            self._mocap_i,
            self._vals,
            self._val_i,
            self._val_end,
            self.odom,
            self._mask,
            self._fwin,
            self._fmem,
            self._fhas,
        )
        if refill:
            for v in range(len(self.suites)):
                self._refill_rows(v)
            self._refill_values()
        return self._mask.copy() if published else None

    def compact(self, keep: np.ndarray) -> None:
        """Keep only the vehicles where ``keep`` (bool, over the current N) is True."""
        keep = np.asarray(keep, dtype=np.bool_)
        idx = np.flatnonzero(keep)
        self.suites = [self.suites[i] for i in idx]
        self.odom = np.ascontiguousarray(self.odom[:, keep])
        self._mask = self._mask[keep]
        self._fs = self._fs[keep]
        self._is = self._is[keep]
        self._ring = np.ascontiguousarray(self._ring[:, keep])
        self._dline = np.ascontiguousarray(self._dline[:, keep])
        self._acc0 = np.zeros((3, len(idx)))
        self._imu_rows = self._imu_rows[keep]
        self._imu_i = self._imu_i[keep]
        self._mocap_rows = self._mocap_rows[keep]
        self._mocap_i = self._mocap_i[keep]
        self._vals = np.ascontiguousarray(self._vals[:, keep])
        self._val_i = np.ascontiguousarray(self._val_i[:, keep])
        self._val_end = np.ascontiguousarray(self._val_end[:, keep])
        self._imu_src = [self._imu_src[i] for i in idx]
        self._mocap_src = [self._mocap_src[i] for i in idx]
        self._streams = [[row[i] for i in idx] for row in self._streams]
        self._fwin = np.ascontiguousarray(self._fwin[keep])
        self._fmem = np.ascontiguousarray(self._fmem[keep])
        self._fhas = np.ascontiguousarray(self._fhas[keep])
        self._coefficients()
