"""Every shipped scenario flies, its key claim holds with numbers, and the node graph reproduces it.

The claims are those the scenario headers state (the paper's experiments, figs. 8-14, and the
disturbed hover and payload cases); the closed forms are those of a PD law without integral term
and of the robust adaptive term inside its boundary layer, where it is the gain theta/eps on
S = p12 e1 + p22 e2 (quad_common.adaptive).
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest
from graph_helpers import payloads, run_cli

from quad_common.adaptive import sliding_weights
from quad_dynamics.core import Status
from quadsim.sim.flight import FlightResult, fly
from quadsim.sim.record import BagSink
from quadsim.sim.scenario import ScenarioError, load_scenario, shipped_scenarios
from quadsim.study.summary import summarize

CONTROLLERS = ("adaptive", "adaptive_integral", "pd")
DIVERGES = {"paper-sim"}
"""Shipped scenarios that are expected to leave the envelope (the printed study, paper-notes)."""


class _Recorder:
    """Keeps the ground-truth odometry and rotor speeds of every step."""

    def __init__(self) -> None:
        self.odom: list = []
        self.rotors: list = []

    def write(self, key: str, stamp_ns: int, value: object) -> None:
        if key == "gt_odom":
            self.odom.append(value)
        elif key == "gt_rotors":
            self.rotors.append(value)


@functools.cache
def _flight(name: str, controller: str) -> FlightResult:
    return fly(load_scenario(name, controller=controller))


@functools.cache
def _recorded(name: str, controller: str) -> tuple[FlightResult, _Recorder]:
    rec = _Recorder()
    return fly(load_scenario(name, controller=controller), sink=rec), rec


def _series(result: FlightResult) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t s, reference minus position m, true Euler angles rad, attitude setpoint rad) per position step."""
    log = result.log
    return (
        np.asarray(log.t),
        np.asarray(log.reference) - np.asarray(log.position),
        np.asarray(log.euler),
        np.asarray(log.setpoint),
    )


def _robust_gain(name: str, axis: int) -> float:
    """theta_max p12 / eps of the position loop on ``axis``: the adaptive term's gain on e1 (1/s^2)."""
    sc = load_scenario(name)
    pos = sc.controller.position
    p12, _ = sliding_weights(pos.kp, pos.kd, pos.adaptive.lyapunov_weight)
    return pos.adaptive.maximum[axis] * p12[axis] / pos.adaptive.boundary_layer


# ------------------------------------------------------------------------------ every scenario


@pytest.mark.slow
@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_every_shipped_scenario_flies_its_whole_duration(name: str, controller: str) -> None:
    result = _flight(name, controller)
    assert np.all(np.isfinite(np.asarray(result.log.position)))
    if name in DIVERGES:
        assert result.status in (Status.OVERSPEED, Status.FLYAWAY, Status.OVERSPIN)
        assert 0.0 < result.end_time < result.scenario.duration
        return
    assert result.status is Status.COMPLETED
    assert result.steps == result.scenario.steps
    assert result.end_time == pytest.approx(result.scenario.duration)


@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_single_mode_graph_reproduces_the_direct_loop(tmp_path: Path, name: str) -> None:
    """0.5 s of each scenario: the node graph in one process writes the direct loop's bag, message
    for message (sensor noise, wind, disturbances and controllers included)."""
    duration = 0.5
    sc = load_scenario(name, duration=duration)
    with BagSink(tmp_path / "direct", sc) as sink:
        fly(sc, sink=sink)
    bag = str(tmp_path / "single")
    out = run_cli("run", name, "--duration", str(duration), "--mode", "single", "--quiet", "--bag", bag)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "mode single: completed" in out.stdout
    direct = payloads(tmp_path / "direct")
    assert len(direct["/quad/ground_truth/odom"]) == sc.steps
    assert payloads(tmp_path / "single") == direct


@pytest.mark.parametrize("name", ["paper-sim-feasible", "hover-disturbed"])
def test_single_mode_graph_reproduces_the_direct_loop_with_the_integral_variant(
    tmp_path: Path, name: str
) -> None:
    """adaptive_integral's settings reach the controller nodes through their ROS parameters
    (integral gain and limit, dead zone, layer): 1 s of the graph in one process writes the direct
    loop's bag, message for message, and the integral term has acted (it differs from adaptive)."""
    duration = 1.0
    sc = load_scenario(name, duration=duration, controller="adaptive_integral")
    with BagSink(tmp_path / "direct", sc) as sink:
        result = fly(sc, sink=sink)
    assert max(abs(v) for v in result.log.pos_integral) > 0.0
    bag = str(tmp_path / "single")
    args = ("run", name, "--duration", str(duration), "--controller", "adaptive_integral")
    out = run_cli(*args, "--mode", "single", "--quiet", "--bag", bag)
    assert out.returncode == 0, out.stdout + out.stderr
    direct = payloads(tmp_path / "direct")
    assert payloads(tmp_path / "single") == direct
    with BagSink(tmp_path / "plain", load_scenario(name, duration=duration)) as sink:
        fly(load_scenario(name, duration=duration), sink=sink)
    assert payloads(tmp_path / "plain")["/quad/motor_cmd"] != direct["/quad/motor_cmd"]


# ------------------------------------------------------------------------------ figs. 8-10


# (axis, push time, next push on that axis or the end of the run), s
INDOOR_PUSHES = (
    (0, 9.0, 13.0),
    (0, 13.0, 20.0),
    (1, 9.0, 13.0),
    (1, 13.0, 20.0),
    (2, 13.0, 17.0),
    (2, 17.0, 20.0),
)


@pytest.mark.slow
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_indoor_attitude_returns_within_005_rad_after_each_push(controller: str) -> None:
    """Each torque pulse moves the angle (roll and pitch peak above 0.08 rad, yaw above 0.06 rad at
    13 s); from 1 s (roll, pitch) or 1.5 s (yaw: 5 rad/s^2 of authority) after the pulse to the
    next one the angle stays within 0.05 rad. Before the first push, within 0.03 rad."""
    t, _, euler, _ = _series(_flight("indoor-attitude", controller))
    quiet = (t >= 5.0) & (t < 9.0)
    assert np.abs(euler[quiet]).max() < 0.03
    for axis, t0, t_next in INDOOR_PUSHES:
        push = (t >= t0) & (t < t0 + 0.5)
        peak = np.abs(euler[push, axis]).max()
        if axis < 2:
            assert peak > 0.08, (axis, t0, peak)
        elif t0 == 13.0:
            assert peak > 0.06, (axis, t0, peak)
        after = (t >= t0 + (1.0 if axis < 2 else 1.5)) & (t < t_next)
        assert np.abs(euler[after, axis]).max() < 0.05, (axis, t0)


# ------------------------------------------------------------------------------ figs. 11-13


@pytest.mark.slow
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_outdoor_attitude_stays_near_its_lean_in_wind(controller: str) -> None:
    """After take-off (t >= 5 s): attitude tracking RMS below 0.06 rad (roll, pitch) and 0.01 rad
    (yaw), roll and pitch within 0.08 rad (std) of their mean lean and never beyond 0.35 rad; the
    5 m/s x wind is there (mean pitch below -0.08 rad: the vehicle leans into it)."""
    t, _, euler, setpoint = _series(_flight("outdoor-wind", controller))
    m = t >= 5.0
    err = setpoint[m] - euler[m]
    err[:, 2] = np.remainder(err[:, 2] + math.pi, 2.0 * math.pi) - math.pi
    rms = np.sqrt(np.mean(err**2, axis=0))
    assert rms[0] < 0.06 and rms[1] < 0.06 and rms[2] < 0.01, rms
    assert np.all(euler[m, :2].std(axis=0) < 0.08)
    assert np.abs(euler[m, :2]).max() < 0.35
    assert np.abs(euler[m, 2]).max() < 0.02
    assert euler[m, 1].mean() < -0.08


# ------------------------------------------------------------------------------ fig. 14


@pytest.mark.slow
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_takeoff_land_tracks_and_ends_on_the_ground(controller: str) -> None:
    """Flight (1-12 s) within 1 cm (x, y) and 2.5 cm (z) of the reference, hover at 1.5 m within
    1 cm; the last 3 s on the ground at rest (the rotors idle, so it does not hop: z and speed
    exactly 0 measured; without ground_idle it hopped by 4 mm at up to 0.05 m/s)."""
    result, rec = _recorded("takeoff-land", controller)
    t, e, _, _ = _series(result)
    flight = (t > 1.0) & (t < 12.0)
    assert np.abs(e[flight, :2]).max() < 0.01
    assert np.abs(e[flight, 2]).max() < 0.025
    hover = (t >= 5.0) & (t < 9.0)
    z = np.asarray(result.log.position)[hover, 2]
    assert np.abs(z - 1.5).max() < 0.01
    last = rec.odom[-3000:]
    assert max(o.position[2] for o in last) < 1e-3
    assert max(math.hypot(*o.linear_velocity) for o in last) < 1e-3
    assert rec.odom[-1].position[2] < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_takeoff_land_idles_the_rotors_once_landed(controller: str) -> None:
    """The last second on the ground: every rotor within 10 % of the 100 rad/s idle speed."""
    result, rec = _recorded("takeoff-land", controller)
    idle = result.scenario.plant.vehicle.min_rotor_speed
    assert max(max(r.speeds) for r in rec.rotors[-1000:]) < 1.1 * idle


# ------------------------------------------------------------------------------ disturbed hover


@pytest.mark.slow
def test_hover_disturbed_holds_with_the_closed_form_offsets():
    """20-25 s, every disturbance acting: PD's altitude error is F / (m kp) (3 N step), adaptive's
    F / (m (kp + theta_max p12 / eps)) with its z estimate at the bound; adaptive holds every axis
    within 0.06 m (PD 0.1 m) and its y and z offsets are below 0.75 and 0.65 of PD's."""
    name = "hover-disturbed"
    sc = load_scenario(name)
    kp, m, force = sc.controller.position.kp[2], sc.controller.nominal.mass, 3.0
    mean = {}
    for c, band in (("pd", 0.1), ("adaptive", 0.06)):
        result = _flight(name, c)
        t, e, _, _ = _series(result)
        w = t >= 20.0
        assert np.abs(e[w]).max() < band, c
        mean[c] = e[w].mean(axis=0)
    assert mean["pd"][2] == pytest.approx(force / (m * kp), rel=0.05)
    assert mean["adaptive"][2] == pytest.approx(force / (m * (kp + _robust_gain(name, 2))), rel=0.1)
    assert _flight(name, "adaptive").log.pos_estimate[2] == sc.controller.position.adaptive.maximum[2]
    assert abs(mean["adaptive"][1]) < 0.75 * abs(mean["pd"][1])
    assert abs(mean["adaptive"][2]) < 0.65 * abs(mean["pd"][2])


@pytest.mark.slow
def test_payload_step_sags_by_the_closed_forms():
    """Before the 0.5 kg payload (6-8 s) both hold within 1 cm; over 15-20 s PD settles
    dm g / (m_nom kp) low and adaptive dm g / (m_nom (kp + theta_max p12 / eps)), x and y within
    1 cm."""
    name = "payload-step"
    sc = load_scenario(name)
    dm, m, g = sc.plant.payload.mass, sc.controller.nominal.mass, sc.plant.vehicle.gravity
    kp = sc.controller.position.kp[2]
    expected = {"pd": dm * g / (m * kp), "adaptive": dm * g / (m * (kp + _robust_gain(name, 2)))}
    for c, sag in expected.items():
        t, e, _, _ = _series(_flight(name, c))
        before = (t >= 6.0) & (t < 8.0)
        assert np.abs(e[before]).max() < 0.01, c
        w = t >= 15.0
        assert e[w, 2].mean() == pytest.approx(sag, rel=0.05), c
        assert np.abs(e[w, :2]).max() < 0.01, c
    assert expected["adaptive"] < 0.6 * expected["pd"]


# ------------------------------------------------------------------------------ figs. 2-7, feasible


@pytest.mark.slow
def test_paper_sim_feasible_adaptive_tracks_better_than_pd_on_every_axis():
    """Position RMSE: adaptive below PD on each axis over the whole run, and below 0.7 of PD's after
    the lift-off transient (t > 5 s)."""
    ad, pd = _flight("paper-sim-feasible", "adaptive"), _flight("paper-sim-feasible", "pd")
    whole_ad, whole_pd = summarize(ad).position_rmse, summarize(pd).position_rmse
    assert all(a < p for a, p in zip(whole_ad, whole_pd, strict=True)), (whole_ad, whole_pd)
    late = []
    for result in (ad, pd):
        t, e, _, _ = _series(result)
        late.append(np.sqrt(np.mean(e[t > 5.0] ** 2, axis=0)))
    assert np.all(late[0] < 0.7 * late[1]), late


# ------------------------------------------------------------------ the integral variant (not in the paper)


def _metrics(name: str, controller: str) -> dict:
    from quadsim.study.sweep import run_metrics

    return run_metrics(_flight(name, controller))


@pytest.mark.slow
def test_paper_sim_feasible_integral_variant_meets_the_goals():
    """adaptive_integral after the transient (5 s): steady altitude error (mean e_z) within 2 cm, RMSE
    within 5 cm on each axis, the mixer saturated in under 5 % of the updates and the rotor speeds'
    power above 20 Hz no more than PD's; the paper's law as tuned sags 0.32 m and PD 0.78 m."""
    m = _metrics("paper-sim-feasible", "adaptive_integral")
    pd, ad = _metrics("paper-sim-feasible", "pd"), _metrics("paper-sim-feasible", "adaptive")
    assert abs(m["steady_error_z"]) <= 0.02, m["steady_error_z"]
    assert ad["steady_error_z"] > 0.25 and pd["steady_error_z"] > 0.7
    assert max(m["rmse_after_x"], m["rmse_after_y"], m["rmse_after_z"]) <= 0.05
    assert m["saturation_after"] < 0.05
    assert m["rotor_hf_power"] <= pd["rotor_hf_power"], (m["rotor_hf_power"], pd["rotor_hf_power"])


@pytest.mark.slow
def test_paper_sim_feasible_integral_term_carries_the_mass_error():
    """The z integral term ends at the vertical balance's closed form (m g - L_z w_z - mean F_z) / m_nom
    - g = 19.4 m/s^2 (4x mass error less the updraft's drag) to 3 % (1.4 % measured: the rest of the
    balance is not in this closed form), and the z bound estimate stays below its bound (35), where the
    paper's law pins it (the dead zone: it adapts only outside the layer)."""
    sc = load_scenario("paper-sim-feasible")
    v, c = sc.plant.vehicle, sc.controller
    needed = (
        v.mass * v.gravity - sc.plant.linear_drag[2] * sc.environment.wind.mean[2] - 0.5
    ) / c.nominal.mass
    needed -= c.nominal.gravity
    log = _flight("paper-sim-feasible", "adaptive_integral").log
    assert log.pos_integral[2] == pytest.approx(needed, rel=0.03)
    assert log.pos_estimate[2] < 0.5 * c.position.adaptive.maximum[2]
    assert _flight("paper-sim-feasible", "adaptive").log.pos_estimate == c.position.adaptive.maximum


@pytest.mark.slow
def test_hover_disturbed_and_payload_step_offsets_close_with_the_integral_variant():
    """In the windows of the closed-form tests above (every disturbance acting; after the payload),
    adaptive_integral holds every axis within 1 cm (mean and max, against PD's 4.9 / 7.7 cm and
    adaptive's 3.2 / 4.7 cm offsets), and its z integral term is the force it carries: the 3 N step
    over m_nom, the payload's dm g over m_nom (to 5 % and 2 %)."""
    for name, t0, force in (("hover-disturbed", 20.0, 3.0), ("payload-step", 15.0, None)):
        sc = load_scenario(name)
        m_nom = sc.controller.nominal.mass
        if force is None:
            force = sc.plant.payload.mass * sc.plant.vehicle.gravity
        result = _flight(name, "adaptive_integral")
        t, e, _, _ = _series(result)
        w = t >= t0
        assert np.abs(e[w].mean(axis=0)).max() < 0.01 and np.abs(e[w]).max() < 0.01, name
        pd_t, pd_e, _, _ = _series(_flight(name, "pd"))
        assert abs(pd_e[pd_t >= t0, 2].mean()) > 0.04, name
        rel = 0.05 if name == "hover-disturbed" else 0.02
        assert result.log.pos_integral[2] == pytest.approx(force / m_nom, rel=rel), name


@pytest.mark.slow
def test_outdoor_wind_drift_closes_with_the_integral_variant():
    """Under the 5.4 m/s mean wind PD drifts 0.24 m in x and 7 cm in y (the mean error after the
    transient; adaptive 0.21 m and 6 cm); adaptive_integral's mean offsets are within 2 cm on every
    axis (GPS and barometer noise and the gusts are in the samples, not in the mean)."""
    m, pd = _metrics("outdoor-wind", "adaptive_integral"), _metrics("outdoor-wind", "pd")
    assert abs(pd["steady_error_x"]) > 0.2 and abs(pd["steady_error_y"]) > 0.05
    assert max(abs(m["steady_error_x"]), abs(m["steady_error_y"]), abs(m["steady_error_z"])) < 0.02


def test_ground_idle_without_the_attitude_idle_is_refused_naming_the_key():
    with pytest.raises(ScenarioError, match=r"controller\.attitude\.idle_at_zero_thrust: must be true"):
        load_scenario("hover", ["controller.position.ground_idle=true"])


def test_a_ground_hold_without_a_ground_is_refused_naming_the_key():
    key = r"controller\.integral\.position\.ground_hold_height"
    with pytest.raises(ScenarioError, match=key + ": must be 0 without"):
        load_scenario("paper-sim-feasible", ["plant.ground=false"], controller="adaptive_integral")
    with pytest.raises(ScenarioError, match=r"controller\.attitude\.adaptive\.ground_hold_height: must be 0"):
        load_scenario("paper-sim", ["controller.attitude.adaptive.ground_hold_height=0.02"])
    load_scenario("paper-sim", controller="adaptive_integral")  # its file turns the variant's hold off


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(set(shipped_scenarios()) - set(DIVERGES)))
def test_se3_flies_every_flyable_scenario_with_its_gains(name: str) -> None:
    """The SE(3) baseline with each file's se3 gains (the paper loop's poles per axis) flies the
    whole run with every attitude RMSE below 0.15 rad (0.012-0.10 measured)."""
    from quadsim.study.sweep import run_metrics

    result = _flight(name, "se3")
    assert result.status is Status.COMPLETED
    m = run_metrics(result)
    assert max(m["attitude_rmse_roll"], m["attitude_rmse_pitch"], m["attitude_rmse_yaw"]) < 0.15
