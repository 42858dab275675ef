"""Wind velocity in the world frame (ENU), m/s: mean + gusts + Dryden turbulence.

    v_wind(t_k) = mean + gusts(t_k) + R [u_k, v_k, w_k]

* ``mean``: constant, world frame, m/s (the paper's "translational air velocities [2, 2, 2]").
* ``gusts``: a :mod:`quad_dynamics.schedules` schedule evaluated at t_k = k dt, m/s, world frame.
* Dryden turbulence (MIL-F-8785C form, as the MATLAB Dryden blocks and RotorPy use), one
  shaping filter per component driven by independent white noise:

      H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u / V) s)
      H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) (L_v / V) s) / (1 + (L_v / V) s)^2
      H_w(s) = same form as H_v with sigma_w, L_w

  with intensities sigma (m/s), scale lengths L (m) and airspeed V (m/s). The white noise has
  unit one-sided power spectral density over angular frequency (the convention in which
  |H(j omega)|^2 is the one-sided Dryden spectrum, whose integral over omega in [0, inf) is
  sigma^2), i.e. E[n(t) n(s)] = pi delta(t - s). The stationary standard deviation of each
  component is then exactly sigma, and the autocorrelations are exp(-tau V / L_u) for u and
  (1 - tau V / (2 L)) exp(-tau V / L) for v and w.

Discretisation (exact). Each filter is written in state space (x' = A x + B n, y = C x; both
transfer functions are strictly proper, so there is no direct feed-through) and discretised
at construction with Van Loan's method: x_{k+1} = Ad x_k + e_k, Ad = expm(A dt), e_k ~ N(0, Qd),
Qd = int_0^dt expm(A s) B pi B^T expm(A s)^T ds. The sampled sequence y_k has exactly the
statistics of the continuous process sampled at t_k (no O(dt) error, unlike a zero-order hold
on a sampled noise of variance pi/dt, which is an approximation of this). The initial state is
drawn from the stationary covariance P (Ad P Ad^T + Qd = P), so the turbulence is stationary
from the first step. The per-step recursion is plain floats; noise is drawn in blocks.

Axes. u lies along the horizontal direction of the mean wind (world x when the mean wind has no
horizontal component), v horizontal and 90 degrees to the left of u (v = e_z x u), w vertical,
positive up (ENU; the aircraft convention of w positive down does not apply here). The
triple (u, v, w) is right-handed.

Airspeed. V in the spectra is a constant: ``turbulence.airspeed`` when given, otherwise
max(|mean|, ``turbulence.airspeed_min``) (the frozen-turbulence convection speed; the floor
keeps the spectra finite for a hovering vehicle in calm air). The vehicle's own motion
relative to the air is not taken into account.

Sampling and determinism. The simulator calls :meth:`Wind.step` once per step; it returns the
wind at t_k = k dt (held over the step) and advances k. :func:`make_wind` takes exactly one
integer from the caller's generator and derives two private streams from it, one for the
turbulence and one for the gust schedule: the result is a pure function of the seed and the
parameters, and the caller's generator advances by one draw whatever the configuration.
With all sigmas zero the result is exactly mean + gusts(t_k) (float for float).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple

import numpy as np

from quad_common.frames import Vec3
from quad_common.kernels import kernel
from quad_common.params import ParameterError, Params, check_nonneg, check_positive, from_mapping
from quad_dynamics.schedules import Schedule, ScheduleParams, make_schedule, schedule_from_mapping

__all__ = [
    "FT",
    "NOISE_BLOCK",
    "DrydenCoefficients",
    "DrydenNoise",
    "DrydenParams",
    "Wind",
    "WindParams",
    "discretize_white_noise",
    "dryden_autocovariance",
    "dryden_low_altitude",
    "dryden_state_space",
    "dryden_step",
    "make_wind",
    "stationary_covariance",
    "turbulent_wind",
    "wind_from_mapping",
]

FT = 0.3048
"""One foot, m."""

_H_MIN_FT = 10.0
_H_MAX_FT = 1000.0
_NOISE_INTENSITY = math.pi
"""E[n(t) n(s)] = pi delta(t - s): unit one-sided PSD over angular frequency."""
NOISE_BLOCK = 4096
"""Steps of turbulence noise drawn at a time (:meth:`DrydenNoise.block`)."""


def _low_altitude_lengths(altitude: float) -> tuple[float, float, float]:
    h_ft = max(altitude / FT, _H_MIN_FT)
    c = 0.177 + 0.000823 * h_ft
    l_uv = h_ft / c**1.2 * FT
    return (l_uv, l_uv, h_ft * FT)


_DEFAULT_L = _low_altitude_lengths(0.0)  # the formula's floor, h = 10 ft = 3.048 m


@dataclass(frozen=True)
class DrydenParams(Params):
    """Dryden turbulence; all intensities zero (the default) switches it off.

    The default scale lengths are the low-altitude values at h = 10 ft (3.048 m), the lowest
    altitude of the MIL-F-8785C formulas: L_u = L_v = 23.06 m, L_w = 3.048 m.
    """

    sigma_u: float = 0.0
    """Longitudinal intensity (standard deviation), m/s."""
    sigma_v: float = 0.0
    """Lateral intensity, m/s."""
    sigma_w: float = 0.0
    """Vertical intensity, m/s."""
    L_u: float = _DEFAULT_L[0]
    """Longitudinal scale length, m."""
    L_v: float = _DEFAULT_L[1]
    """Lateral scale length, m."""
    L_w: float = _DEFAULT_L[2]
    """Vertical scale length, m."""
    airspeed: float | None = None
    """V in the spectra, m/s; None: max(|mean|, airspeed_min)."""
    airspeed_min: float = 1.0
    """Floor on the default V, m/s."""

    def validate(self) -> None:
        check_nonneg(self, "sigma_u", "sigma_v", "sigma_w")
        check_positive(self, "L_u", "L_v", "L_w", "airspeed_min")
        if self.airspeed is not None:
            check_positive(self, "airspeed")

    @property
    def enabled(self) -> bool:
        """True when some intensity is non-zero."""
        return self.sigma_u > 0.0 or self.sigma_v > 0.0 or self.sigma_w > 0.0


@dataclass(frozen=True)
class WindParams(Params):
    """Wind in the world frame: constant mean, gust schedule, Dryden turbulence."""

    mean: Vec3 = (0.0, 0.0, 0.0)
    """Mean wind velocity, world ENU, m/s."""
    gusts: ScheduleParams = field(default_factory=ScheduleParams)
    """Gust velocity schedule, world ENU, m/s (default none)."""
    turbulence: DrydenParams = field(default_factory=DrydenParams)
    """Dryden turbulence (default off)."""

    def validate(self) -> None:
        if len(self.mean) != 3:
            raise ParameterError("mean", f"must have 3 entries, got {len(self.mean)}")


def dryden_low_altitude(
    altitude: float, wind_speed_6m: float, airspeed: float | None = None, airspeed_min: float = 1.0
) -> DrydenParams:
    """MIL-F-8785C low-altitude intensities and scale lengths.

    ``altitude`` h above ground, m; ``wind_speed_6m`` W20, the mean wind speed at 20 ft (6.096 m),
    m/s (light 15 kt = 7.7 m/s, moderate 30 kt, severe 45 kt). With h in feet,
    L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2, sigma_w = 0.1 W20,
    sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4. Below 10 ft (3.048 m) the values at
    10 ft are used (as the MATLAB blocks do); above 1000 ft (304.8 m) the form does not apply
    and ParameterError is raised.
    """
    if not (math.isfinite(altitude) and altitude <= _H_MAX_FT * FT):
        limit = _H_MAX_FT * FT
        raise ParameterError("altitude", f"low-altitude form needs altitude <= {limit} m, got {altitude}")
    if not (math.isfinite(wind_speed_6m) and wind_speed_6m >= 0.0):
        raise ParameterError("wind_speed_6m", f"must be finite and >= 0, got {wind_speed_6m}")
    h_ft = max(altitude / FT, _H_MIN_FT)
    c = 0.177 + 0.000823 * h_ft
    sigma_w = 0.1 * wind_speed_6m
    sigma_uv = sigma_w / c**0.4
    l_u, l_v, l_w = _low_altitude_lengths(altitude)
    return DrydenParams(
        sigma_u=sigma_uv,
        sigma_v=sigma_uv,
        sigma_w=sigma_w,
        L_u=l_u,
        L_v=l_v,
        L_w=l_w,
        airspeed=airspeed,
        airspeed_min=airspeed_min,
    )


def dryden_state_space(
    component: Literal["u", "v", "w"], sigma: float, length: float, airspeed: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of the Dryden shaping filter of ``component`` (y = C x, x' = A x + B n).

    ``sigma`` m/s, ``length`` m, ``airspeed`` m/s; y in m/s for n of unit one-sided PSD.
    """
    t = length / airspeed  # s
    if component == "u":
        k = sigma * math.sqrt(2.0 * length / (math.pi * airspeed))
        return (np.array([[-1.0 / t]]), np.array([[1.0 / t]]), np.array([[k]]))
    if component in ("v", "w"):
        k = sigma * math.sqrt(length / (math.pi * airspeed))
        # K (1 + sqrt(3) T s) / (T s + 1)^2, controllable canonical form
        a = np.array([[0.0, 1.0], [-1.0 / t**2, -2.0 / t]])
        b = np.array([[0.0], [1.0]])
        c = np.array([[k / t**2, k * math.sqrt(3.0) / t]])
        return (a, b, c)
    raise ValueError(f"component must be 'u', 'v' or 'w', got {component!r}")


def dryden_autocovariance(
    component: Literal["u", "v", "w"], sigma: float, length: float, airspeed: float, lag: float
) -> float:
    """Closed-form autocovariance of the Dryden component at time lag ``lag`` (s), (m/s)^2."""
    r = abs(lag) * airspeed / length
    if component == "u":
        return sigma**2 * math.exp(-r)
    if component in ("v", "w"):
        return sigma**2 * (1.0 - 0.5 * r) * math.exp(-r)
    raise ValueError(f"component must be 'u', 'v' or 'w', got {component!r}")


def discretize_white_noise(
    a: np.ndarray, b: np.ndarray, dt: float, intensity: float = _NOISE_INTENSITY
) -> tuple[np.ndarray, np.ndarray]:
    """Exact sampling (Van Loan) of x' = A x + B n, E[n(t) n(s)] = intensity delta(t - s).

    Returns (Ad, Qd): x_{k+1} = Ad x_k + e_k, e_k ~ N(0, Qd), for step ``dt`` (s).
    """
    import scipy.linalg  # here, not at import (only turbulence needs it): start-up (issue 15)

    n = a.shape[0]
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -a
    m[:n, n:] = intensity * (b @ b.T)
    m[n:, n:] = a.T
    f = scipy.linalg.expm(m * dt)
    ad = f[n:, n:].T
    qd = ad @ f[:n, n:]
    return ad, 0.5 * (qd + qd.T)


def stationary_covariance(ad: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """P with Ad P Ad^T + Qd = P (the stationary state covariance)."""
    import scipy.linalg

    p = scipy.linalg.solve_discrete_lyapunov(ad, qd)
    return 0.5 * (p + p.T)


def _sqrt_psd(q: np.ndarray) -> np.ndarray:
    """A factor S with S S^T = q for a symmetric positive semi-definite q."""
    try:
        return np.linalg.cholesky(q)
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(q)
        return v * np.sqrt(np.clip(w, 0.0, None))


class _Filter:
    """One discretised Dryden filter: coefficients as plain floats, numpy factors for noise."""

    def __init__(self, component: Literal["u", "v", "w"], sigma: float, length: float, v: float, dt: float):
        a, b, c = dryden_state_space(component, sigma, length, v)
        self.ad, self.qd = discretize_white_noise(a, b, dt)
        self.c = c
        self.p = stationary_covariance(self.ad, self.qd)
        self.noise_factor = _sqrt_psd(self.qd)
        self.init_factor = _sqrt_psd(self.p)


State5 = tuple[float, float, float, float, float]
"""A Dryden filter state (x_u, x_v1, x_v2, x_w1, x_w2), or the noise of one step, m/s."""


class DrydenCoefficients(NamedTuple):
    """The discretised Dryden filters of one :class:`Wind` (public, frozen): state
    x = (x_u, x_v1, x_v2, x_w1, x_w2), output (u, v, w) = C x, x_{k+1} = Ad x_k + e_k (zeros for a
    component whose intensity is zero), and the world direction of the u axis."""

    au: float
    """Ad of u (1 x 1)."""
    cu: float
    """C of u, m/s."""
    av11: float
    av12: float
    av21: float
    av22: float
    """Ad of v (2 x 2, row-major)."""
    cv1: float
    cv2: float
    """C of v, m/s."""
    aw11: float
    aw12: float
    aw21: float
    aw22: float
    """Ad of w (2 x 2, row-major)."""
    cw1: float
    cw2: float
    """C of w, m/s."""
    axis_cos: float
    axis_sin: float
    """cos, sin of the u axis's heading in the world x-y plane: u = (cos, sin, 0), v = (-sin, cos, 0)."""


@kernel
def dryden_step(c: DrydenCoefficients, x: State5, e: State5) -> tuple[Vec3, State5]:
    """The turbulence (u, v, w) = C x_k of step k (m/s, along the turbulence axes) and the next
    state x_{k+1} = Ad x_k + e_k, for the filter state ``x`` and the step's noise ``e`` (a row of
    :meth:`DrydenNoise.block`)."""
    au, cu, av11, av12, av21, av22, cv1, cv2, aw11, aw12, aw21, aw22, cw1, cw2, _, _ = c
    xu, v1, v2, w1, w2 = x
    eu, ev1, ev2, ew1, ew2 = e
    u = cu * xu
    v = cv1 * v1 + cv2 * v2
    w = cw1 * w1 + cw2 * w2
    nxt = (
        au * xu + eu,
        av11 * v1 + av12 * v2 + ev1,
        av21 * v1 + av22 * v2 + ev2,
        aw11 * w1 + aw12 * w2 + ew1,
        aw21 * w1 + aw22 * w2 + ew2,
    )
    return (u, v, w), nxt


@kernel
def turbulent_wind(c: DrydenCoefficients, steady: Vec3, turbulence: Vec3) -> Vec3:
    """The wind (world, m/s): ``steady`` (mean plus gusts) plus the ``turbulence`` (u, v, w) turned
    to the world."""
    mx, my, mz = steady
    u, v, w = turbulence
    cs, sn = c.axis_cos, c.axis_sin
    return (mx + (cs * u - sn * v), my + (sn * u + cs * v), mz + w)


class DrydenNoise:
    """The white noise of a :class:`Wind`'s turbulence, from its private stream: the stationary
    initial state first, then the noise e_k of the steps, :data:`NOISE_BLOCK` steps at a time.

    :meth:`Wind.turbulence_noise` gives a fresh one at the start of the stream, so that another
    loop (the batched one) draws each vehicle's noise exactly as its :class:`Wind` does."""

    def __init__(self, filters: Mapping[str, _Filter], rng: np.random.Generator) -> None:
        self._fu, self._fv, self._fw = filters.get("u"), filters.get("v"), filters.get("w")
        self._rng = rng

    def initial_state(self) -> State5:
        """x_0, drawn from the stationary covariance (the stream's first five normals)."""
        fu, fv, fw = self._fu, self._fv, self._fw
        z = self._rng.standard_normal(5)
        xu = (fu.init_factor @ z[0:1]) if fu else np.zeros(1)
        xv = (fv.init_factor @ z[1:3]) if fv else np.zeros(2)
        xw = (fw.init_factor @ z[3:5]) if fw else np.zeros(2)
        return (float(xu[0]), float(xv[0]), float(xv[1]), float(xw[0]), float(xw[1]))

    def block(self) -> np.ndarray:
        """The noise of the next :data:`NOISE_BLOCK` steps, (NOISE_BLOCK, 5): rows e_k."""
        z = self._rng.standard_normal((NOISE_BLOCK, 5))
        out = np.zeros((NOISE_BLOCK, 5))
        fu, fv, fw = self._fu, self._fv, self._fw
        if fu:
            out[:, 0:1] = z[:, 0:1] @ fu.noise_factor.T
        if fv:
            out[:, 1:3] = z[:, 1:3] @ fv.noise_factor.T
        if fw:
            out[:, 3:5] = z[:, 3:5] @ fw.noise_factor.T
        return out


class Wind:
    """Wind generator: :meth:`step` returns the wind (world, m/s) at t_k = k dt and advances k.

    Build it with :func:`make_wind`.
    """

    def __init__(
        self,
        params: WindParams,
        rng: np.random.Generator,
        dt: float,
        duration: float | None = None,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ParameterError("dt", f"must be > 0, got {dt!r}")
        self.params = params
        self.dt = float(dt)
        self.k = 0
        """Index of the step the next :meth:`step` call returns."""
        seed = int(rng.integers(0, 2**62))
        self._seed = seed
        gust_rng = np.random.default_rng([seed, 1])
        if params.gusts.has_random and duration is None:
            raise ParameterError("duration", "random gust terms need the run duration (s)")
        self.gusts: Schedule = make_schedule(params.gusts, gust_rng, 0.0 if duration is None else duration)
        self._gust_value = self.gusts.evaluator
        self.has_gusts = bool(params.gusts.terms)
        """True when the wind has gust terms: it is then ``mean + gusts(t_k)``, else ``mean`` (as is)."""
        self.mean: Vec3 = tuple(float(m) for m in params.mean)  # type: ignore[assignment]
        """Mean wind, world ENU, m/s."""

        mx, my, mz = self.mean
        horizontal = math.hypot(mx, my)
        if horizontal > 0.0:
            self._cu, self._su = mx / horizontal, my / horizontal
        else:
            self._cu, self._su = 1.0, 0.0
        turb = params.turbulence
        speed = math.sqrt(mx * mx + my * my + mz * mz)
        self.airspeed = float(turb.airspeed) if turb.airspeed is not None else max(speed, turb.airspeed_min)
        """V used in the spectra, m/s."""
        self._turbulent = turb.enabled
        # Mean plus gusts when that does not depend on time (the same sums as in step), else None.
        self._steady: Vec3 | None = None
        if not self.has_gusts:
            self._steady = (mx, my, mz)
        elif self.gusts.constant is not None:
            gx, gy, gz = self.gusts.constant
            self._steady = (mx + gx, my + gy, mz + gz)
        self.constant: Vec3 | None = None if self._turbulent else self._steady
        """What :meth:`step` returns at every step when that does not depend on time (no turbulence,
        no gusts or constant ones), else None; m/s."""
        self.turbulence: Vec3 = (0.0, 0.0, 0.0)
        """(u, v, w) of the last :meth:`step`, m/s, along :attr:`axes` (zero while off)."""
        self.filters: dict[str, _Filter] = {}
        self.dryden: DrydenCoefficients | None = None
        """The turbulence filters (:func:`dryden_step`), None when the turbulence is off."""
        if self._turbulent:
            for comp, sigma, length in (
                ("u", turb.sigma_u, turb.L_u),
                ("v", turb.sigma_v, turb.L_v),
                ("w", turb.sigma_w, turb.L_w),
            ):
                if sigma > 0.0:
                    self.filters[comp] = _Filter(comp, sigma, length, self.airspeed, self.dt)
            self._setup_recursion()

    # ------------------------------------------------------------------ turbulence recursion
    def _setup_recursion(self) -> None:
        fu, fv, fw = self.filters.get("u"), self.filters.get("v"), self.filters.get("w")
        zero2 = (0.0, 0.0, 0.0, 0.0)
        av = tuple(float(x) for x in fv.ad.ravel()) if fv else zero2
        aw = tuple(float(x) for x in fw.ad.ravel()) if fw else zero2
        cv = tuple(float(x) for x in fv.c.ravel()) if fv else (0.0, 0.0)
        cw = tuple(float(x) for x in fw.c.ravel()) if fw else (0.0, 0.0)
        self.dryden = DrydenCoefficients(
            float(fu.ad[0, 0]) if fu else 0.0,
            float(fu.c[0, 0]) if fu else 0.0,
            *av,
            *cv,
            *aw,
            *cw,
            self._cu,
            self._su,
        )
        # Stationary initial state, then the noise in blocks, all from the private stream.
        self._source = self.turbulence_noise()
        self._x = self._source.initial_state()
        self._noise: list[list[float]] = []
        self._noise_i = 0

    def turbulence_noise(self) -> DrydenNoise:
        """A fresh source of this wind's turbulence noise, at the start of its private stream:
        it draws what this Wind draws, in the same order (the initial state, then the blocks)."""
        return DrydenNoise(self.filters, np.random.default_rng([self._seed, 0]))

    # ------------------------------------------------------------------ public
    @property
    def time(self) -> float:
        """t_k = k dt of the step the next :meth:`step` call returns, s."""
        return self.k * self.dt

    @property
    def axes(self) -> tuple[Vec3, Vec3, Vec3]:
        """World-frame unit vectors of the turbulence axes u, v, w."""
        return ((self._cu, self._su, 0.0), (-self._su, self._cu, 0.0), (0.0, 0.0, 1.0))

    def step(self) -> Vec3:
        """Wind velocity at t_k (world ENU, m/s), held over step k; then k advances by one."""
        steady = self._steady
        if steady is None:
            mx, my, mz = self.mean
            gx, gy, gz = self._gust_value(self.k * self.dt)
            steady = (mx + gx, my + gy, mz + gz)
        self.k += 1
        if not self._turbulent:
            return steady
        # Turbulence output y_k = C x_k, then x_{k+1} = Ad x_k + e_k.
        if self._noise_i >= len(self._noise):
            self._noise = self._source.block().tolist()
            self._noise_i = 0
        e = self._noise[self._noise_i]
        self._noise_i += 1
        c = self.dryden
        turbulence, self._x = dryden_step(c, self._x, e)  # type: ignore[arg-type]
        self.turbulence = turbulence
        return turbulent_wind(c, steady, turbulence)  # type: ignore[arg-type]


def make_wind(params: WindParams, rng: np.random.Generator, dt: float, duration: float | None = None) -> Wind:
    """A :class:`Wind` for steps of ``dt`` s; ``duration`` (s) is needed for random gust terms."""
    return Wind(params, rng, dt, duration)


def wind_from_mapping(data: Mapping[str, Any] | None) -> WindParams:
    """Load WindParams from ``{mean: [..], gusts: {terms: [..]}, turbulence: {..}}``.

    Like :func:`quad_common.params.from_mapping`, but the gust terms are loaded with
    :func:`quad_dynamics.schedules.schedule_from_mapping` so that errors name the exact key
    (``gusts.terms[1].width``).
    """
    if data is None:
        return WindParams()
    if not isinstance(data, Mapping):
        raise ParameterError("", f"must be a mapping, got {type(data).__name__}")
    rest = {k: v for k, v in data.items() if k != "gusts"}
    try:
        gusts = schedule_from_mapping(data.get("gusts"))
    except ParameterError as exc:
        raise exc.prefixed("gusts") from None
    return from_mapping(WindParams, {**rest, "gusts": gusts})
