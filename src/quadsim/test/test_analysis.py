"""quadsim.study.loader / metrics / tables / figures / report: metrics against closed forms on
synthetic bags, and one real direct run analysed end to end."""

from __future__ import annotations

import base64
import dataclasses
import io
import json
import math
import re
import shutil
import struct
import sys
import zlib
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from quad_common.frames import euler_from_quat
from quad_common.topics import CONTRACT, by_key, resolve
from quad_common.wire import (
    Adaptation,
    AttitudeSetpoint,
    Odom,
    ReferencePoint,
    RotorSpeeds,
    ThrustSetpoint,
    WrenchCmd,
)
from quad_ros import msgs
from quadsim.bags.writer import BagWriter
from quadsim.sim.record import CONTRACT_QOS_PROFILE, BagSink, open_bag
from quadsim.sim.scenario import load_scenario
from quadsim.study.analyze import analyze
from quadsim.study.loader import Flight, Series, load_flight
from quadsim.study.metrics import (
    ATTITUDE_BAND_RAD,
    AnalysisError,
    AxisMetrics,
    Effort,
    Metrics,
    flight_metrics,
    lost_messages,
    metrics,
)

DT = 0.01
"""Sample interval of the synthetic bags, s."""
STEP_NS = 10_000_000
N = 500
"""Samples: 5 s."""
REQUIRED = (
    "position_rmse_m",
    "attitude_rmse_rad",
    "position_max_error_m",
    "duration_s",
    "scenario",
    "controller",
)


def _quat_yaw(psi: float) -> tuple[float, float, float, float]:
    return (math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2))


def _quat_zyx(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


KEYS = (
    "gt_odom",
    "reference",
    "attitude_sp",
    "thrust_sp",
    "wrench_cmd",
    "motor_cmd",
    "pos_adapt",
    "att_adapt",
)
"""The contract topics of the synthetic flights."""


def _samples(
    *,
    pos_err=lambda t: (0.0, 0.0, 0.0),
    att_err=lambda t: (0.0, 0.0, 0.0),
    ref_yaw=lambda t: 0.0,
    thrust=lambda t: 10.0,
    torque=lambda t: (0.0, 0.0, 0.0),
    rotors=lambda t: (500.0, 500.0, 500.0, 500.0),
    setpoint=lambda t: (0.1, -0.1, 0.0),
    pos_est=lambda t: (0.0, 0.0, 0.0),
    att_est=lambda t: (0.0, 0.0, 0.0),
    n: int = N,
):
    """(stamp ns, contract key -> wire tuple) at 100 Hz, the tracking errors given functions of t
    (s): reference position (sin t, cos t, 1) and true position = reference - pos_err(t); true
    attitude = setpoint(t) - att_err(t), the setpoint's yaw being ref_yaw(t)."""
    for i in range(n):
        t = i * DT
        ns = i * STEP_NS
        ref = (math.sin(t), math.cos(t), 1.0)
        e = pos_err(t)
        sp = (*setpoint(t)[:2], ref_yaw(t))
        ea = att_err(t)
        att = tuple(s - d for s, d in zip(sp, ea, strict=True))
        values = {
            "gt_odom": Odom(
                ns, tuple(r - d for r, d in zip(ref, e, strict=True)), _quat_zyx(*att), (0.0,) * 3, (0.0,) * 3
            ),
            "reference": ReferencePoint(ns, ref, _quat_yaw(ref_yaw(t)), (0.0,) * 3, (0.0,) * 3, 0.0, 0.0),
            "attitude_sp": AttitudeSetpoint(ns, sp),
            "thrust_sp": ThrustSetpoint(ns, thrust(t)),
            "wrench_cmd": WrenchCmd(ns, thrust(t), torque(t)),
            "motor_cmd": RotorSpeeds(ns, rotors(t)),
            "pos_adapt": Adaptation(ns, pos_est(t)),
            "att_adapt": Adaptation(ns, att_est(t)),
        }
        yield ns, values


def write_bag(
    path: Path,
    *,
    skip: dict[str, set[int]] | None = None,
    keys: tuple[str, ...] = KEYS,
    namespace: str = "/quad",
    scenario=None,
    **signals,
) -> Path:
    """A bag of contract topics at 100 Hz holding :func:`_samples` (``signals``: its arguments);
    ``skip``: key -> sample indices not written."""
    skip = skip or {}
    writer = open_bag(path, scenario, mode="direct") if scenario is not None else BagWriter(path)
    names = {k: resolve(by_key(k).name, namespace) for k in keys}
    for k in keys:
        writer.add_topic(names[k], by_key(k).type_name, CONTRACT_QOS_PROFILE)
    for i, (ns, values) in enumerate(_samples(**signals)):
        for k in keys:
            if i in skip.get(k, ()):
                continue
            writer.write(names[k], ns, msgs.FILL[k](msgs.new_message(k), values[k]))
    writer.close()
    return path


# What each contract message is to the analysis (the columns of Flight's series, see Flight).
_COLUMNS = {
    "gt_odom": (("position", lambda w: w.position), ("attitude", lambda w: euler_from_quat(w.orientation))),
    "reference": (
        ("ref_position", lambda w: w.position),
        ("ref_yaw", lambda w: euler_from_quat(w.orientation)[2:]),
    ),
    "attitude_sp": (("setpoint", lambda w: w.angles),),
    "thrust_sp": (("thrust", lambda w: (w.thrust,)),),
    "wrench_cmd": (("wrench", lambda w: (w.thrust, *w.torque)),),
    "motor_cmd": (("motor_cmd", lambda w: w.speeds),),
    "pos_adapt": (("pos_estimate", lambda w: w.estimate),),
    "att_adapt": (("att_estimate", lambda w: w.estimate),),
}


def synthetic_flight(
    path: Path = Path("synthetic"),
    *,
    skip: dict[str, set[int]] | None = None,
    keys: tuple[str, ...] = KEYS,
    namespace: str = "/quad",
    scenario=None,
    **signals,
) -> Flight:
    """The :class:`Flight` that :func:`load_flight` reads from ``write_bag(path, ...)`` with the
    same arguments, made on arrays without a bag (test_the_bag_path_gives_the_flight_of_the_arrays
    checks that they are the same)."""
    skip = skip or {}
    names = {k: resolve(by_key(k).name, namespace) for k in keys}
    stamps: dict[str, list[int]] = {names[k]: [] for k in keys}
    columns: dict[str, list] = {field: [] for k in keys for field, _ in _COLUMNS[k]}
    for i, (ns, values) in enumerate(_samples(**signals)):
        for k in keys:
            if i in skip.get(k, ()):
                continue
            stamps[names[k]].append(ns)
            for field, of in _COLUMNS[k]:
                columns[field].append(of(values[k]))
    series = {}
    for k in keys:
        t = np.array(stamps[names[k]], dtype=np.int64) * 1e-9
        for field, _ in _COLUMNS[k]:
            if t.size:
                series[field] = Series(t, np.array(columns[field], dtype=float), names[k])
    return Flight(
        path=path,
        namespace=namespace,
        recovered=False,
        scenario=scenario,
        scenario_yaml=None,
        scenario_name=scenario.name if scenario is not None else None,
        controller=scenario.controller.type if scenario is not None else None,
        mode="direct" if scenario is not None else None,
        stamps={name: np.array(st, dtype=np.int64) for name, st in stamps.items()},
        topic_types={names[k]: by_key(k).type_name for k in keys},
        lost=0,
        **series,
    )


# --------------------------------------------------------------------------------------------
# Closed forms
# --------------------------------------------------------------------------------------------


def test_the_bag_path_gives_the_flight_of_the_arrays(tmp_path: Path) -> None:
    """The closed forms below run on synthetic_flight's arrays; this is the one trip of those
    signals through a bag: written, read by load_flight, the same Flight bit for bit and the
    same metrics, for every signal they use, gaps and the scenario included."""
    sc = load_scenario("paper-sim-feasible", ["controller.position.adaptive.maximum=[3.0, 3.0, 35.0]"])
    signals = dict(
        pos_err=lambda t: (0.3 * math.sin(2 * math.pi * t), 0.2 if t < 1.2 else 0.01, -0.05),
        att_err=lambda t: (0.01 * t, -0.02, 2 * math.pi - 0.02),
        ref_yaw=lambda t: math.pi - 0.01,
        thrust=lambda t: 49.05 + t,
        torque=lambda t: (0.3, -0.4 * t, 0.01),
        rotors=lambda t: (950.0 if t < 1.0 else 500.0, 100.0, 950.0 - 1e-6, 500.0 + t),
        setpoint=lambda t: (0.6 if t < 0.3 else 0.1, -0.1, 0.0),
        pos_est=lambda t: (min(t, 2.0), t, 0.0),
        att_est=lambda t: (1.0, 2.0, 1.0 + 0.005 * t),
        skip={"reference": set(range(200, 205)) | {300, 301}, "motor_cmd": {499}},
    )
    for bag, kwargs in (
        (tmp_path / "with-scenario", dict(signals, scenario=sc)),
        (tmp_path / "plain", dict(signals, namespace="/uav2", keys=("gt_odom", "reference", "thrust_sp"))),
    ):
        loaded = load_flight(write_bag(bag, **kwargs))
        arrays = synthetic_flight(bag, **kwargs)
        if kwargs.get("scenario") is not None:
            assert loaded.scenario == sc and "name: paper-sim-feasible" in loaded.scenario_yaml
        else:
            assert loaded.scenario is None and loaded.scenario_yaml is None
        _assert_same_flight(loaded, dataclasses.replace(arrays, scenario_yaml=loaded.scenario_yaml))
        assert metrics(loaded) == metrics(arrays)


def test_constant_offset_gives_rmse_max_final_equal_to_it() -> None:
    off = (0.04, -0.2, 0.3)
    aoff = (0.01, -0.02, 0.03)
    m = metrics(synthetic_flight(pos_err=lambda t: off, att_err=lambda t: aoff))
    for i, a in enumerate("xyz"):
        assert m["position_rmse_m"][a] == pytest.approx(abs(off[i]), abs=1e-12)
        assert m["position_max_error_m"][a] == pytest.approx(abs(off[i]), abs=1e-12)
        assert m["position_final_error_m"][a] == pytest.approx(off[i], abs=1e-12)
        assert m["position_rmse_after_transient_m"][a] == pytest.approx(abs(off[i]), abs=1e-12)
    for i, a in enumerate(("roll", "pitch", "yaw")):
        assert m["attitude_rmse_rad"][a] == pytest.approx(abs(aoff[i]), abs=1e-9)
        assert m["attitude_final_error_rad"][a] == pytest.approx(aoff[i], abs=1e-9)
    # 4 cm is inside the 5 cm band from the first sample; 20 and 30 cm never are.
    assert m["axes"]["x"]["whole"]["settling_time_s"] == 0.0
    assert m["axes"]["y"]["whole"]["settling_time_s"] is None
    assert m["axes"]["z"]["whole"]["settling_time_s"] is None
    assert m["axes"]["roll"]["whole"]["settling_time_s"] == 0.0  # 0.01 rad < 2 deg
    assert m["axes"]["yaw"]["whole"]["settling_time_s"] == 0.0  # 0.03 rad < 2 deg (0.0349 rad)


def test_settling_band_is_two_degrees_and_yaw_error_is_wrapped() -> None:
    # setpoint yaw pi - 0.01, true yaw -pi + 0.01: the wrapped error is -0.02 rad, not 2 pi - 0.02.
    band = ATTITUDE_BAND_RAD
    m = metrics(
        synthetic_flight(
            ref_yaw=lambda t: math.pi - 0.01,
            att_err=lambda t: (band * 1.01, band * 0.99, 2 * math.pi - 0.02),
        )
    )
    assert band == pytest.approx(math.radians(2.0))
    assert m["attitude_final_error_rad"]["yaw"] == pytest.approx(-0.02, abs=1e-9)
    assert m["attitude_max_error_rad"]["yaw"] == pytest.approx(0.02, abs=1e-9)
    assert m["axes"]["roll"]["whole"]["settling_time_s"] is None
    assert m["axes"]["pitch"]["whole"]["settling_time_s"] == 0.0
    assert m["axes"]["yaw"]["whole"]["settling_time_s"] == 0.0


def test_sine_error_rmse_is_amplitude_over_root_two() -> None:
    a = 0.3  # 1 Hz: 5 whole periods in 5 s, the peaks at t = 0.25 + k are samples
    m = metrics(synthetic_flight(pos_err=lambda t: (a * math.sin(2 * math.pi * t), 0.0, 0.0)), transient=1.0)
    assert m["position_rmse_m"]["x"] == pytest.approx(a / math.sqrt(2), rel=1e-9)
    assert m["position_rmse_after_transient_m"]["x"] == pytest.approx(a / math.sqrt(2), rel=1e-9)
    assert m["position_max_error_m"]["x"] == pytest.approx(a, rel=1e-9)
    assert m["position_rmse_m"]["y"] == pytest.approx(0.0, abs=1e-12)
    assert m["transient_s"] == 1.0
    assert m["axes"]["x"]["after_transient"]["samples"] == N - 100


def test_settling_time_and_default_transient() -> None:
    # 20 cm until t = 1.2 s, then 1 cm: settled at the first sample at or after 1.2 s.
    flight = synthetic_flight(pos_err=lambda t: (0.2 if t < 1.2 - 1e-9 else 0.01, 0, 0))
    m = metrics(flight)
    assert m["duration_s"] == pytest.approx(N * DT)
    assert m["transient_s"] == pytest.approx(min(5.0, 0.25 * N * DT))  # 1.25 s
    x = m["axes"]["x"]
    assert x["whole"]["settling_time_s"] == pytest.approx(1.2)
    assert x["whole"]["max_abs"] == pytest.approx(0.2)
    # After the transient (t >= 1.25 s) the error is 1 cm throughout.
    assert x["after_transient"]["max_abs"] == pytest.approx(0.01)
    assert x["after_transient"]["rmse"] == pytest.approx(0.01)
    assert x["after_transient"]["settling_time_s"] == pytest.approx(1.25)
    # RMSE over the whole run: 120 samples at 0.2, 380 at 0.01.
    assert x["whole"]["rmse"] == pytest.approx(math.sqrt((120 * 0.04 + 380 * 1e-4) / 500))
    with pytest.raises(AnalysisError):
        metrics(flight, transient=-1.0)


def test_gaps_count_lost_messages() -> None:
    gap = set(range(200, 205)) | {300, 301}
    m = metrics(synthetic_flight(skip={"reference": gap, "motor_cmd": {499}}))
    per = m["messages"]["per_topic"]
    assert per["/quad/reference"]["lost"] == 7
    assert per["/quad/reference"]["count"] == N - 7
    assert per["/quad/reference"]["period_s"] == pytest.approx(DT)
    assert per["/quad/ground_truth/odom"]["lost"] == 0
    assert per["/quad/motor_cmd"]["lost"] == 0  # a message missing at the end is not a gap
    assert m["messages"]["lost_total"] == 7
    # Irregular gaps: 0, 10, 20, 50, 60 -> period 10, intervals of 1, 1, 3, 1 periods -> 2 lost.
    assert lost_messages(np.array([0, 10, 20, 50, 60]))["lost"] == 2
    assert lost_messages(np.array([0, 10, 10, 20]))["duplicates"] == 1
    assert lost_messages(np.array([5]))["period_s"] is None


def test_effort_of_constant_thrust_and_torque() -> None:
    u1 = 49.05
    m = metrics(synthetic_flight(thrust=lambda t: u1, torque=lambda t: (0.3, -0.4, 0.0)))
    t_run = N * DT
    e = m["effort"]
    assert e["thrust_integral_Ns"] == pytest.approx(u1 * t_run, rel=1e-12)
    assert e["torque_norm_integral_Nms"] == pytest.approx(0.5 * t_run, rel=1e-12)
    assert e["torque_abs_integral_Nms"]["roll"] == pytest.approx(0.3 * t_run, rel=1e-12)
    assert e["torque_abs_integral_Nms"]["pitch"] == pytest.approx(0.4 * t_run, rel=1e-12)
    assert e["torque_abs_integral_Nms"]["yaw"] == 0.0
    assert m["peak_thrust_N"] == pytest.approx(u1)


def test_the_typed_metrics_and_their_json_form() -> None:
    """flight_metrics is frozen dataclasses; to_dict is the metrics dict, keys in field order, the
    optional keys left out as metrics.json has always had them."""
    flight = synthetic_flight(thrust=lambda t: 49.05, torque=lambda t: (0.3, -0.4, 0.0))
    m = flight_metrics(flight)
    d = m.to_dict()
    assert d == metrics(flight) and list(d) == [f.name for f in dataclasses.fields(Metrics)]
    assert isinstance(m.axes["x"], AxisMetrics) and d["axes"]["x"]["whole"]["rmse"] == m.axes["x"].whole.rmse
    assert isinstance(m.effort, Effort)
    assert m.effort.torque_abs_integral_Nms == d["effort"]["torque_abs_integral_Nms"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.bag = "other"  # type: ignore[misc]
    no_wrench = flight_metrics(dataclasses.replace(flight, wrench=None))
    assert no_wrench.effort is not None and no_wrench.effort.torque_abs_integral_Nms is None
    effort = no_wrench.to_dict()["effort"]
    assert list(effort) == ["thrust_integral_Ns", "thrust_topic", "torque_norm_integral_Nms"]
    assert d["adaptation"]["position"] is None or "bounds" not in d["adaptation"]["position"]  # no scenario


def test_saturation_tilt_clamp_and_adaptation_with_the_scenario() -> None:
    # nominal rotor limits [100, 950] rad/s, max_tilt 0.6; position bounds set to [0, 3] (x, y) here
    sc = load_scenario("paper-sim-feasible", ["controller.position.adaptive.maximum=[3.0, 3.0, 35.0]"])
    assert sc.controller.nominal.max_rotor_speed == 950.0 and sc.controller.nominal.min_rotor_speed == 100.0
    assert sc.controller.position.max_tilt == 0.6

    def rotors(t: float) -> tuple[float, float, float, float]:
        w1 = 950.0 if t < 1.0 - 1e-9 else 500.0  # 1 s at the max
        w2 = 100.0 + 1e-10 if 1.0 - 1e-9 < t < 1.5 - 1e-9 else 500.0  # 0.5 s at the min (within 1e-9)
        return (w1, w2, 950.0 - 1e-6, 500.0)  # rotor 3 just inside: never counted

    def setpoint(t: float) -> tuple[float, float, float]:
        if t < 0.3 - 1e-9:
            return (0.6, 0.0, 0.0)  # at max_tilt: 30 setpoints
        if t < 0.6 - 1e-9:
            return (0.0, 0.6 - 1e-6, 0.0)  # just below: not counted
        return (0.1, 0.1, 0.0)

    m = metrics(
        synthetic_flight(
            scenario=sc,
            rotors=rotors,
            setpoint=setpoint,
            pos_est=lambda t: (min(t, 2.0), t, 0.0),
            att_est=lambda t: (1.0, 2.0, 1.0 + 0.005 * t),
        )
    )
    assert m["scenario"] == "paper-sim-feasible" and m["controller"] == "adaptive" and m["mode"] == "direct"
    c = m["rotor_saturation"]["commanded"]
    assert c["limits_rad_s"] == [100.0, 950.0]
    assert c["time_s"] == pytest.approx(1.5)
    assert c["time_at_max_s"] == pytest.approx(1.0)
    assert c["time_at_min_s"] == pytest.approx(0.5)
    assert c["per_rotor_s"] == pytest.approx([1.0, 0.5, 0.0, 0.0])
    assert c["fraction"] == pytest.approx(1.5 / 5.0)
    tc = m["tilt_clamps"]
    assert tc["count"] == 30 and tc["of"] == N and tc["time_s"] == pytest.approx(0.3)
    pos, att = m["adaptation"]["position"], m["adaptation"]["attitude"]
    assert pos["final"] == pytest.approx({"x": 2.0, "y": 4.99, "z": 0.0})
    # Last 10 % of 5 s = the samples at t >= 4.49 s: x constant, y grows 0.5 of 4.99 (> 1 %).
    assert pos["converged"] == {"x": True, "y": False, "z": True}
    # yaw: grows 0.005 * 0.5 = 0.0025 of 1.025 (0.24 % < 1 %).
    assert att["converged"] == {"roll": True, "pitch": True, "yaw": True}
    assert pos["at_bound"] == {"x": False, "y": True, "z": True}  # bounds [0, 3] / [0, 35]; y beyond
    assert att["at_bound"] == {"roll": False, "pitch": True, "yaw": False}  # bounds [0, 2]
    assert m["complete"] is False  # 5 s of the scenario's 20 s
    assert m["warnings"] == [
        "the run ended early, at 5.000 s of the scenario's 20 s: the metrics cover that part only"
    ]


# --------------------------------------------------------------------------------------------
# Bags of other origins
# --------------------------------------------------------------------------------------------


def test_other_namespace_and_missing_topics(tmp_path: Path) -> None:
    off = (0.1, 0.2, -0.3)
    f = load_flight(
        write_bag(tmp_path / "uav", namespace="/uav2", pos_err=lambda t: off, keys=("gt_odom", "reference"))
    )
    assert f.namespace == "/uav2" and f.scenario is None
    m = metrics(f)
    assert m["namespace"] == "/uav2"
    assert m["position_rmse_m"] == pytest.approx({"x": 0.1, "y": 0.2, "z": 0.3})
    # No attitude setpoint, wrench, motor command or estimates: reported, not invented.
    assert m["attitude_rmse_rad"] is None and "attitude_errors" in m["not_available"]
    assert m["effort"] is None and "effort" in m["not_available"]
    assert m["rotor_saturation"] is None and "rotor_saturation" in m["not_available"]
    assert m["adaptation"] == {"position": None, "attitude": None}
    # /quad/ground_truth/odom alone is ground_truth/odom under /quad, not odom under /quad/ground_truth.
    f = load_flight(write_bag(tmp_path / "odom", keys=("gt_odom",), n=20))
    assert f.namespace == "/quad" and f.notes == () and f.position is not None and len(f.position) == 20


@pytest.mark.slow
def test_bag_without_scenario_is_analysed_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bag = write_bag(tmp_path / "plain", pos_err=lambda t: (0.1, 0.0, 0.0), n=200)
    assert analyze([bag], None, False) == 0
    out_dir = tmp_path / "plain-analysis"  # the default: <bag>/../<bagname>-analysis
    m = json.loads((out_dir / "metrics.json").read_text())
    assert m["scenario"] is None and m["controller"] is None
    assert m["position_rmse_m"]["x"] == pytest.approx(0.1)
    assert m["rotor_saturation"] is None and "no scenario" in m["not_available"]["rotor_saturation"]
    assert "tilt_clamps" in m["not_available"]
    text = capsys.readouterr().out
    assert "RMSE" in text and "rotor saturation: n/a" in text
    _check_report(out_dir / "report.html", m)


def test_recovered_bag_is_analysed_up_to_its_end(tmp_path: Path) -> None:
    full = tmp_path / "full"
    writer = BagWriter(full, chunk_size=4096)
    names = {k: resolve(by_key(k).name) for k in ("gt_odom", "reference")}
    for k, name in names.items():
        writer.add_topic(name, by_key(k).type_name, CONTRACT_QOS_PROFILE)
    for i in range(N):
        ns = i * STEP_NS
        writer.write(
            names["gt_odom"],
            ns,
            msgs.fill_odom(
                msgs.new_message("gt_odom"),
                Odom(ns, (0.0, 0.0, 0.9), (1.0, 0.0, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3),
            ),
        )
        writer.write(
            names["reference"],
            ns,
            msgs.fill_reference(
                msgs.new_message("reference"),
                ReferencePoint(ns, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3, 0.0, 0.0),
            ),
        )
    writer.close()
    # A crash: the MCAP file cut in the middle, no summary, no metadata.yaml.
    cut = tmp_path / "cut"
    cut.mkdir()
    data = writer.mcap_path.read_bytes()
    (cut / "cut_0.mcap").write_bytes(data[: len(data) // 2])
    f = load_flight(cut)
    assert f.recovered
    assert 0.0 < f.end_s < (N - 1) * DT
    m = metrics(f)
    assert m["recovered"] is True
    assert m["position_rmse_m"]["z"] == pytest.approx(0.1)
    assert m["warnings"][0].startswith("the bag is truncated (recovered)")
    assert m["warnings"][0].endswith(
        f"the metrics cover only the recovered {f.duration_s:.3f} s"
    )  # no scenario
    assert m["duration_s"] == pytest.approx(f.end_s + DT)


def test_missing_and_unreadable_bags_return_2_naming_the_path(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    missing = tmp_path / "no-such-bag"
    assert analyze([missing], None, False) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(missing) in err
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    good = write_bag(tmp_path / "good", n=50)
    assert analyze([good, junk], tmp_path / "out", False) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(junk) in err
    assert not (tmp_path / "out").exists()  # every bag is read before anything is written


@pytest.mark.slow
def test_several_bags_get_one_directory_each_and_a_comparison(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    keys = ("gt_odom", "reference")
    a = write_bag(tmp_path / "a" / "run", pos_err=lambda t: (0.1, 0.0, 0.0), n=100, keys=keys)
    b = write_bag(tmp_path / "b" / "run", pos_err=lambda t: (0.3, 0.0, 0.0), n=100, keys=keys)
    out = tmp_path / "cmp"
    assert analyze([a, b], out, True) == 0
    printed = json.loads(capsys.readouterr().out)
    assert [p["position_rmse_m"]["x"] for p in printed] == pytest.approx([0.1, 0.3])
    assert (out / "run" / "metrics.json").is_file() and (out / "run-2" / "metrics.json").is_file()
    html = (out / "report.html").read_text()
    assert 'href="run/report.html"' in html and 'href="run-2/report.html"' in html
    assert "0.1000" in html and "0.3000" in html
    parser = _Parser()
    parser.feed(html)
    parser.close()
    assert not parser.errors, parser.errors


# --------------------------------------------------------------------------------------------
# A real run, end to end
# --------------------------------------------------------------------------------------------


class _Parser(HTMLParser):
    """Checks well-formedness (every non-void element closed, in order) and collects what the
    report must and must not contain."""

    VOID = frozenset(
        ("area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "wbr")
    )

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.tags: list[str] = []
        self.images: list[str] = []
        self.urls: list[str] = []
        self.doctype = ""
        self.text: list[str] = []

    def handle_decl(self, decl: str) -> None:
        self.doctype = decl

    def handle_starttag(self, tag: str, attrs: list) -> None:
        self.tags.append(tag)
        for k, v in attrs:
            if k in ("src", "href"):
                self.urls.append(v or "")
            if tag == "img" and k == "src":
                self.images.append(v or "")
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag: str) -> None:
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1:] or 'nothing'}")
        else:
            self.stack.pop()

    def handle_data(self, data: str) -> None:
        self.text.append(data)

    def close(self) -> None:
        super().close()
        if self.stack:
            self.errors.append(f"unclosed {self.stack}")


def _png_size(data: bytes) -> tuple[int, int]:
    """(width, height) of a PNG, checking the signature and the IHDR chunk's CRC."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    crc = struct.unpack(">I", data[16 + length : 20 + length])[0]
    assert crc == zlib.crc32(data[12 : 16 + length])
    assert data[-12:] == b"\x00\x00\x00\x00IEND\xaeB`\x82"
    return struct.unpack(">II", data[16:24])


def _check_report(path: Path, m: dict) -> _Parser:
    parser = _Parser()
    parser.feed(path.read_text(encoding="utf-8"))
    parser.close()
    assert parser.doctype.lower() == "doctype html"
    assert not parser.errors, parser.errors
    assert "script" not in parser.tags
    assert all(not re.match(r"^[a-z]+://", u) and not u.startswith("//") for u in parser.urls)
    embedded = [base64.b64decode(src.split(",", 1)[1]) for src in parser.images]
    assert all(src.startswith("data:image/png;base64,") for src in parser.images)
    files = m["outputs"]["figures"]
    assert len(embedded) == len(files) > 0
    for name, f in files.items():
        data = Path(f).read_bytes()
        w, h = _png_size(data)
        assert w > 100 and h > 100, name
        assert data in embedded, f"{name} not embedded"
    return parser


@pytest.fixture(scope="module")
def hover_run(tmp_path_factory: pytest.TempPathFactory):
    from quadsim.sim.flight import fly
    from quadsim.study.summary import summarize

    base = tmp_path_factory.mktemp("hover")
    sc = dataclasses.replace(load_scenario("hover"), duration=2.0)
    bag = base / "hover"
    with BagSink(bag, sc) as sink:
        result = fly(sc, sink)
    return bag, summarize(result), sc


@pytest.mark.slow
def test_real_direct_run_end_to_end(hover_run, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bag, summary, sc = hover_run
    out = tmp_path / "an"
    assert analyze([bag], out, False) == 0
    printed = capsys.readouterr().out
    m = json.loads((out / "metrics.json").read_text())
    for key in REQUIRED:
        assert key in m, key
    assert set(m["position_rmse_m"]) == {"x", "y", "z"}
    assert set(m["attitude_rmse_rad"]) == {"roll", "pitch", "yaw"}
    assert m["scenario"] == "hover" and m["controller"] == sc.controller.type and m["mode"] == "direct"
    assert m["duration_s"] == pytest.approx(2.0) and m["complete"] is True
    # The same numbers as the direct loop's own summary (computed in flight, not from the bag).
    assert [m["position_rmse_m"][a] for a in "xyz"] == pytest.approx(summary.position_rmse, abs=1e-12)
    assert [m["position_max_error_m"][a] for a in "xyz"] == pytest.approx(summary.position_max, abs=1e-12)
    assert [m["position_final_error_m"][a] for a in "xyz"] == pytest.approx(summary.position_final, abs=1e-12)
    rmse_att = [m["attitude_rmse_rad"][a] for a in ("roll", "pitch", "yaw")]
    assert rmse_att == pytest.approx(summary.attitude_rmse, abs=1e-12)
    assert m["tilt_clamps"]["count"] == summary.tilt_clamps
    assert m["peak_thrust_N"] == pytest.approx(summary.peak_thrust, abs=1e-12)
    assert m["adaptation"]["position"]["final"] == pytest.approx(
        dict(zip("xyz", summary.position_estimate, strict=True))
    )
    # Every contract topic is there and nothing was lost.
    assert m["messages"]["topics"] == len(CONTRACT) and m["messages"]["lost_total"] == 0
    assert m["messages"]["per_topic"]["/quad/ground_truth/odom"]["count"] == 2000
    figs = m["outputs"]["figures"]
    for name in (
        "track_x",
        "track_y",
        "track_z",
        "track_phi",
        "track_theta",
        "track_psi",
        "overview",
        "path_top",
        "path_3d",
        "error",
        "rotors",
        "adaptation",
        "disturbance",
    ):
        assert name in figs, name
        assert Path(figs[name]).parent == out
    parser = _check_report(out / "report.html", m)
    text = "".join(parser.text)
    assert "name: hover" in text  # the stored YAML, in the <details>
    assert "details" in parser.tags
    assert "RMSE" in printed and "report " in printed and str(bag) in printed


@pytest.mark.slow
def test_json_output_of_a_bare_mcap_file(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    sc = load_scenario("paper-sim-feasible")
    bag = write_bag(
        tmp_path / "b", scenario=sc, pos_err=lambda t: (0.0, 0.25, 0.0), keys=("gt_odom", "reference")
    )
    copy = tmp_path / "alone.mcap"
    shutil.copy(next(bag.glob("*.mcap")), copy)  # a bare .mcap file: the scenario is in its metadata
    assert analyze([copy], None, True, transient=0.5) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["scenario"] == "paper-sim-feasible" and m["mode"] == "direct"
    assert m["transient_s"] == 0.5 and m["transient_rule"] == "given"
    assert m["position_rmse_m"] == pytest.approx({"x": 0.0, "y": 0.25, "z": 0.0}, abs=1e-12)
    assert m["outputs"]["report"] == str(tmp_path / "alone-analysis" / "report.html")
    assert set(m["outputs"]["figures"]) >= {"track_x", "overview", "path_top", "error"}
    assert not {"rotors", "adaptation", "wrench"} & set(m["outputs"]["figures"])  # topics not recorded


# --------------------------------------------------------------------------------------------
# Several bags overlaid
# --------------------------------------------------------------------------------------------


def _overlay_bags(tmp_path: Path) -> tuple[list, list[str]]:
    """Two bags of the same reference with constant errors: position (0.1, 0.2, 0.2) m (norm
    0.3) and (0.3, 0.4, 0) m (norm 0.5); attitude (0.02, 0, 0) and (0, 0.03, 0.04) rad (0.02, 0.05)."""
    sc = load_scenario("paper-sim-feasible")
    keys = ("gt_odom", "reference", "attitude_sp")
    a = synthetic_flight(
        tmp_path / "ad",
        scenario=sc,
        keys=keys,
        n=300,
        pos_err=lambda t: (0.1, 0.2, 0.2),
        att_err=lambda t: (0.02, 0.0, 0.0),
    )
    b = synthetic_flight(
        tmp_path / "pd",
        scenario=load_scenario("paper-sim-feasible", controller="pd"),
        keys=keys,
        n=300,
        pos_err=lambda t: (0.3, 0.4, 0.0),
        att_err=lambda t: (0.0, 0.03, 0.04),
    )
    return [a, b], ["ad", "pd"]


@pytest.mark.slow
def test_overlay_figures_draw_every_bag_on_shared_axes(tmp_path: Path) -> None:
    from matplotlib.colors import to_rgba

    from quadsim.study import figures

    flights, names = _overlay_bags(tmp_path)
    # x: the first bag's desired (red, solid), then each bag's actual in its own style.
    fig = figures.overlay_figure(flights, names, "overlay_x")
    (ax,) = fig.axes
    desired, act_a, act_b = ax.lines
    assert desired.get_label() == "desired x_d (ad)"
    assert to_rgba(desired.get_color()) == to_rgba("red") and desired.get_linestyle() == "-"
    assert act_a.get_label() == "x: ad (adaptive)" and act_b.get_label() == "x: pd (pd)"
    assert to_rgba(act_a.get_color()) != to_rgba(act_b.get_color())
    assert act_a.get_linestyle() != act_b.get_linestyle() and "-" not in (act_a.get_linestyle(),)
    t = np.arange(300) * DT
    np.testing.assert_allclose(desired.get_xydata(), np.column_stack((t, np.sin(t))), atol=1e-12)
    np.testing.assert_allclose(act_a.get_ydata(), np.sin(t) - 0.1, atol=1e-12)
    np.testing.assert_allclose(act_b.get_ydata(), np.sin(t) - 0.3, atol=1e-12)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        "desired x_d (ad)",
        "x: ad (adaptive)",
        "x: pd (pd)",
    ]
    # psi: desired from the first bag's attitude setpoint (yaw 0), actual yaw = 0 - 0 / - 0.04.
    (ax,) = figures.overlay_figure(flights, names, "overlay_psi").axes
    np.testing.assert_allclose(ax.lines[2].get_ydata(), -0.04, atol=1e-12)
    # The error norms: one axis per loop, one line per bag, the closed forms.
    top, bottom = figures.overlay_figure(flights, names, "overlay_error_norm").axes
    assert [ln.get_label() for ln in top.lines] == ["ad (adaptive)", "pd (pd)"]
    np.testing.assert_allclose(top.lines[0].get_ydata(), 0.3, rtol=1e-12)
    np.testing.assert_allclose(top.lines[1].get_ydata(), 0.5, rtol=1e-12)
    np.testing.assert_allclose(bottom.lines[0].get_ydata(), 0.02, rtol=1e-9)
    np.testing.assert_allclose(bottom.lines[1].get_ydata(), 0.05, rtol=1e-9)
    # The top view: desired (sin t, cos t), each bag's path (and its start marker).
    (ax,) = figures.overlay_figure(flights, names, "overlay_path_top").axes
    lines = [ln for ln in ax.lines if ln.get_label()[0] != "_"]
    assert [ln.get_label() for ln in lines] == ["desired (ad)", "ad (adaptive)", "pd (pd)"]
    np.testing.assert_allclose(lines[2].get_xydata(), np.column_stack((np.sin(t) - 0.3, np.cos(t) - 0.4)))
    (ax,) = figures.overlay_figure(flights, names, "overlay_path_3d").axes
    x, y, z = ax.lines[1].get_data_3d()
    np.testing.assert_allclose(
        np.column_stack((x, y, z)),
        np.column_stack((np.sin(t) - 0.1, np.cos(t) - 0.2, t * 0 + 0.8)),
        atol=1e-12,
    )
    # Saved: every overlay, in report order.
    files = figures.overlay_figures(flights, names, tmp_path)
    assert list(files) == list(figures.OVERLAYS)
    assert all(_png_size(p.read_bytes())[0] > 100 for p in files.values())
    # A bag without any of the topics an overlay needs draws nothing.
    with pytest.raises(KeyError):
        figures.overlay_figure(flights, names, "overlay_w")


@pytest.fixture(scope="module")
def feasible_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """paper-sim-feasible for 4 s with the adaptive and the PD controller, in the direct loop."""
    from quadsim.sim.flight import fly

    base = tmp_path_factory.mktemp("feasible")
    bags = []
    for controller in ("adaptive", "pd"):
        sc = load_scenario("paper-sim-feasible", duration=4.0, controller=controller)
        with BagSink(base / controller, sc) as sink:
            fly(sc, sink)
        bags.append(base / controller)
    return bags[0], bags[1]


@pytest.mark.slow
def test_pd_against_adaptive_report_embeds_the_overlays(
    feasible_runs, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from quadsim.study import figures

    adaptive, pd = feasible_runs
    out = tmp_path / "cmp"
    assert analyze([adaptive, pd], out, False) == 0
    printed = capsys.readouterr().out
    comp = json.loads((out / "comparison.json").read_text())
    assert comp["bags"] == ["adaptive", "pd"]
    assert [m["controller"] for m in comp["metrics"]] == ["adaptive", "pd"]
    overlays = {k: Path(v) for k, v in comp["figures"].items() if k != "comparison"}
    assert list(overlays) == list(figures.OVERLAYS)  # every overlay: both bags have every topic
    html = (out / "report.html").read_text(encoding="utf-8")
    parser = _Parser()
    parser.feed(html)
    parser.close()
    assert not parser.errors, parser.errors
    embedded = [base64.b64decode(src.split(",", 1)[1]) for src in parser.images]
    for name, path in overlays.items():
        assert path.parent == out and path.name == f"{name}.png"
        data = path.read_bytes()
        w, h = _png_size(data)
        assert w > 100 and h > 100
        assert data in embedded, f"{name} not embedded"
    # Next to the comparison table: the overlays right after it, before the per-axis errors.
    table_end = html.index("</table>")
    first = min(html.index(f'id="fig-{n}"') for n in overlays)
    assert table_end < first < html.index('id="fig-comparison"')
    assert "different scenarios" not in html  # both fly paper-sim-feasible
    # The per-bag outputs are still there.
    for bag in ("adaptive", "pd"):
        m = json.loads((out / bag / "metrics.json").read_text())
        assert {"track_x", "overview", "path_3d", "error"} <= set(m["outputs"]["figures"])
    assert "comparison report" in printed


# --------------------------------------------------------------------------------------------
# Loading: the fast decoders, the progress bar, a cut bag
# --------------------------------------------------------------------------------------------


def _assert_same_flight(a, b) -> None:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "stamps":
            assert x.keys() == y.keys()
            for k in x:
                assert x[k].dtype == y[k].dtype and np.array_equal(x[k], y[k]), k
        elif isinstance(x, Series) or isinstance(y, Series):
            assert (x is None) == (y is None), f.name
            if x is not None:
                assert x.topic == y.topic, f.name
                assert np.array_equal(x.t, y.t), f.name
                assert x.values.shape == y.values.shape, f.name
                # bit for bit (NaN where both have NaN)
                assert np.array_equal(x.values.view(np.int64), y.values.view(np.int64)), f.name
        elif f.name not in ("scenario",):
            assert x == y, f.name


@pytest.mark.slow
def test_fast_and_rclpy_decoding_give_identical_flights(hover_run, monkeypatch: pytest.MonkeyPatch) -> None:
    from quadsim.bags import rosmsg

    bag, _, _ = hover_run
    calls: dict[str, int] = {}
    rclpy_decode = rosmsg.contract_values

    def counting(key, type_name, data):
        calls[key] = calls.get(key, 0) + 1
        return rclpy_decode(key, type_name, data)

    monkeypatch.setattr(rosmsg, "contract_values", counting)
    fast = load_flight(bag)
    # No topic went through rclpy: quad_common.cdr decodes every contract type.
    assert calls == {}
    calls.clear()
    slow = load_flight(bag, reference=counting)
    per_s = {
        "gt_odom": 1000,
        "gt_rotors": 1000,
        "gt_disturbance": 1000,
        "motor_cmd": 1000,
        "wrench_cmd": 1000,
    }
    per_s |= {"att_adapt": 1000, "reference": 100, "attitude_sp": 100, "thrust_sp": 100, "pos_adapt": 100}
    assert calls == {k: 2 * r for k, r in per_s.items()}  # every message of the analysed topics
    _assert_same_flight(fast, slow)
    assert fast.motor_cmd is not None and len(fast.motor_cmd) == 2000


def test_bytes_the_cdr_decoders_do_not_take_fall_back_to_rclpy(tmp_path: Path) -> None:
    """Other frames, other joint names, 3 rotor speeds, two trajectory points: the general reader
    of quad_common.cdr or, where it refuses (fewer than 4 speeds), rclpy; both paths agree."""
    path = tmp_path / "odd"
    names = {k: resolve(by_key(k).name) for k in ("gt_odom", "reference", "motor_cmd", "att_adapt")}
    with BagWriter(path) as w:
        for k, name in names.items():
            w.add_topic(name, by_key(k).type_name, CONTRACT_QOS_PROFILE)
        for i in range(20):
            ns = i * STEP_NS
            odom = msgs.fill_odom(
                msgs.new_message("gt_odom"),
                Odom(ns, (1.0, 2.0, 3.0), _quat_zyx(0.1, 0.2, 0.3), (0.0,) * 3, (0.0,) * 3),
            )
            odom.header.frame_id = "map"
            w.write(names["gt_odom"], ns, odom)
            ref = msgs.fill_reference(
                msgs.new_message("reference"),
                ReferencePoint(ns, (1.5, 2.5, 3.5), _quat_yaw(0.7), (0.0,) * 3, (0.0,) * 3, 0.0, 0.0),
            )
            ref.points = [ref.points[0], ref.points[0]]
            w.write(names["reference"], ns, ref)
            cmd = msgs.new_message("motor_cmd")
            msgs.set_stamp(cmd.header.stamp, ns)
            cmd.name = ["a", "b", "c"]
            cmd.velocity = [100.0 + i, 200.0, 300.0]
            w.write(names["motor_cmd"], ns, cmd)
            est = msgs.fill_adaptation(msgs.new_message("att_adapt"), Adaptation(ns, (0.5, i * 0.25, -1.0)))
            est.header.frame_id = "somewhere_else"
            w.write(names["att_adapt"], ns, est)
    from quadsim.bags import rosmsg

    fast, slow = load_flight(path), load_flight(path, reference=rosmsg.contract_values)
    _assert_same_flight(fast, slow)
    assert fast.position.values[0] == pytest.approx([1.0, 2.0, 3.0])
    assert fast.attitude.values[7] == pytest.approx([0.1, 0.2, 0.3], abs=1e-12)
    assert fast.ref_position.values[3] == pytest.approx([1.5, 2.5, 3.5])
    assert fast.ref_yaw.values[3, 0] == pytest.approx(0.7, abs=1e-12)
    assert fast.motor_cmd.values[5, :3] == pytest.approx([105.0, 200.0, 300.0]) and np.isnan(
        fast.motor_cmd.values[5, 3]
    )
    assert fast.att_estimate.values[4] == pytest.approx([0.5, 1.0, -1.0])


class _Terminal(io.StringIO):
    """A stderr that says it is a terminal."""

    def isatty(self) -> bool:
        return True


_BAR = re.compile(r"loading (\S+) \[([#.]+)\]\s+(\d+)%\s+(\d+)/(\d+) messages\s+[\d.]+ s")


def check_progress(text: str, label: str, total: int) -> None:
    """The bar's output: \\r-rewritten lines, counts rising by total // 200 to the total, the
    percent and the bar's fill matching each count, a newline at the end."""
    assert text.startswith("\r") and text.endswith("\n") and text.count("\n") == 1
    lines = text[1:-1].split("\r")
    every = max(1, total // 200)
    assert len(lines) == total // every + 1
    done = []
    for line in lines:
        m = _BAR.fullmatch(line)
        assert m is not None, line
        assert m[1] == label and int(m[5]) == total
        n = int(m[4])
        assert int(m[3]) == 100 * n // total
        bar = m[2]
        assert bar.count("#") == len(bar) * n // total
        done.append(n)
    assert done[:-1] == [every * (k + 1) for k in range(len(lines) - 1)]
    assert done[-1] == total


@pytest.mark.slow
def test_progress_bar_only_when_stderr_is_a_terminal(
    hover_run, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    import quadsim.bags.info

    bag, _, _ = hover_run
    from quadsim.bags.reader import BagReader

    with BagReader(bag) as r:
        total = r.message_count
    assert total < quadsim.bags.info.PROGRESS_MIN_MESSAGES  # too short for a bar by default ...
    load_flight(bag)
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(quadsim.bags.info, "PROGRESS_MIN_MESSAGES", 1000)  # ... drawn when long enough
    load_flight(bag)
    assert capsys.readouterr().err == ""  # captured stderr is not a terminal: nothing
    monkeypatch.setenv("COLUMNS", "100")
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    quiet = load_flight(bag)
    check_progress(term.getvalue(), "hover", total)
    assert max(len(line) for line in term.getvalue().split("\r")) <= 100
    assert sum(len(s) for s in quiet.stamps.values()) == total


@pytest.mark.slow
def test_a_bag_cut_at_60_percent_is_analysed_with_a_warning(
    feasible_runs, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from quadsim.bags.info import bag_info
    from quadsim.cli import main

    full_bag = feasible_runs[0]
    cut = tmp_path / "cut"
    shutil.copytree(full_bag, cut)
    (cut / "metadata.yaml").unlink()
    mcap = next(cut.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * 0.6)])

    full, part = load_flight(full_bag), load_flight(cut)
    info = bag_info(cut)
    n_full = sum(len(s) for s in full.stamps.values())
    n_cut = sum(len(s) for s in part.stamps.values())
    assert info.recovered and part.recovered and info.messages == n_cut
    assert 0.5 < n_cut / n_full < 0.7  # about 60 % of the bytes hold about 60 % of the messages
    # What was recovered is the start of every topic, exactly.
    for topic, st in part.stamps.items():
        assert np.array_equal(st, full.stamps[topic][: len(st)]), topic
    assert main(["info", str(cut)]) == 0
    out = capsys.readouterr().out
    assert f"{n_cut} messages, {info.duration_s:.3f} s. The end is missing." in out
    assert info.duration_s == pytest.approx(part.end_s - part.start_s, abs=1e-9)
    assert "the scenario asked for 4 s" in out

    assert analyze([cut], tmp_path / "an", False) == 0
    printed = capsys.readouterr().out
    m = json.loads((tmp_path / "an" / "metrics.json").read_text())
    assert m["recovered"] is True and m["complete"] is False
    assert m["duration_s"] == pytest.approx(part.end_s + DT / 10)  # 1 kHz: one step after the last stamp
    (warning,) = m["warnings"]
    assert warning.startswith("the bag is truncated (recovered)")
    covered = f"the metrics cover only the recovered {m['duration_s']:.3f} s of the scenario's 4 s"
    assert warning.endswith(f"The bag ends early: {covered}")
    assert f"WARNING: {warning}" in printed and "ENDED EARLY" in printed
    parser = _check_report(tmp_path / "an" / "report.html", m)
    assert f"Warning: {warning}" in "".join(parser.text)
    # The metrics are those of the recovered part: of the full run's first messages, not the run's.
    prefix = dataclasses.replace(
        full,
        stamps={k: v[: len(part.stamps[k])] for k, v in full.stamps.items()},
        **{
            f.name: dataclasses.replace(
                getattr(full, f.name),
                t=getattr(full, f.name).t[: len(getattr(part, f.name))],
                values=getattr(full, f.name).values[: len(getattr(part, f.name))],
            )
            for f in dataclasses.fields(full)
            if isinstance(getattr(full, f.name), Series)
        },
    )
    expected = json.loads(json.dumps(metrics(prefix), allow_nan=False))
    assert expected["recovered"] is False and expected["warnings"][0].startswith("the run ended early")
    differ = {k for k in m if m[k] != expected.get(k)}
    # lost: the cut bag has no summary, so how much it lost is not known (None); the whole one lost 0
    assert differ == {"bag", "recovered", "warnings", "outputs", "lost"}
    assert m["lost"] is None and expected["lost"] == 0 and m["damage"] == []
    whole = metrics(full)
    for a in "xyz":
        assert m["position_rmse_m"][a] != pytest.approx(whole["position_rmse_m"][a], rel=1e-3)
    assert m["messages"]["total"] == n_cut
    assert m["axes"]["x"]["whole"]["samples"] == len(part.ref_position)
