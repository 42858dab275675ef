"""quadsim.analysis / figures / report: metrics against closed forms on synthetic bags, and one
real direct run analysed end to end."""

from __future__ import annotations

import base64
import dataclasses
import json
import math
import re
import shutil
import struct
import zlib
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from quad_common import msgs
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
from quadsim.analysis import (
    ATTITUDE_BAND_RAD,
    AnalysisError,
    analyze,
    load_flight,
    lost_messages,
    metrics,
)
from quadsim.bag import BagWriter
from quadsim.record import CONTRACT_QOS_PROFILE, BagSink, open_bag
from quadsim.scenario import load_scenario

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


def write_bag(
    path: Path,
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
    skip: dict[str, set[int]] | None = None,
    keys: tuple[str, ...] = (
        "gt_odom",
        "reference",
        "attitude_sp",
        "thrust_sp",
        "wrench_cmd",
        "motor_cmd",
        "pos_adapt",
        "att_adapt",
    ),
    namespace: str = "/quad",
    scenario=None,
    n: int = N,
) -> Path:
    """A bag of contract topics at 100 Hz whose tracking errors are given functions of t (s):
    reference position (sin t, cos t, 1) and true position = reference - pos_err(t); true
    attitude = setpoint(t) - att_err(t), the setpoint's yaw being ref_yaw(t)."""
    skip = skip or {}
    writer = open_bag(path, scenario, mode="direct") if scenario is not None else BagWriter(path)
    names = {k: resolve(by_key(k).name, namespace) for k in keys}
    for k in keys:
        writer.add_topic(names[k], by_key(k).type_name, CONTRACT_QOS_PROFILE)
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
        for k in keys:
            if i in skip.get(k, ()):
                continue
            writer.write(names[k], ns, msgs.FILL[k](msgs.new_message(k), values[k]))
    writer.close()
    return path


# --------------------------------------------------------------------------------------------
# Closed forms
# --------------------------------------------------------------------------------------------


def test_constant_offset_gives_rmse_max_final_equal_to_it(tmp_path: Path) -> None:
    off = (0.04, -0.2, 0.3)
    aoff = (0.01, -0.02, 0.03)
    m = metrics(load_flight(write_bag(tmp_path / "b", pos_err=lambda t: off, att_err=lambda t: aoff)))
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


def test_settling_band_is_two_degrees_and_yaw_error_is_wrapped(tmp_path: Path) -> None:
    # setpoint yaw pi - 0.01, true yaw -pi + 0.01: the wrapped error is -0.02 rad, not 2 pi - 0.02.
    band = ATTITUDE_BAND_RAD
    m = metrics(
        load_flight(
            write_bag(
                tmp_path / "b",
                ref_yaw=lambda t: math.pi - 0.01,
                att_err=lambda t: (band * 1.01, band * 0.99, 2 * math.pi - 0.02),
            )
        )
    )
    assert band == pytest.approx(math.radians(2.0))
    assert m["attitude_final_error_rad"]["yaw"] == pytest.approx(-0.02, abs=1e-9)
    assert m["attitude_max_error_rad"]["yaw"] == pytest.approx(0.02, abs=1e-9)
    assert m["axes"]["roll"]["whole"]["settling_time_s"] is None
    assert m["axes"]["pitch"]["whole"]["settling_time_s"] == 0.0
    assert m["axes"]["yaw"]["whole"]["settling_time_s"] == 0.0


def test_sine_error_rmse_is_amplitude_over_root_two(tmp_path: Path) -> None:
    a = 0.3  # 1 Hz: 5 whole periods in 5 s, the peaks at t = 0.25 + k are samples
    m = metrics(
        load_flight(write_bag(tmp_path / "b", pos_err=lambda t: (a * math.sin(2 * math.pi * t), 0.0, 0.0))),
        transient=1.0,
    )
    assert m["position_rmse_m"]["x"] == pytest.approx(a / math.sqrt(2), rel=1e-9)
    assert m["position_rmse_after_transient_m"]["x"] == pytest.approx(a / math.sqrt(2), rel=1e-9)
    assert m["position_max_error_m"]["x"] == pytest.approx(a, rel=1e-9)
    assert m["position_rmse_m"]["y"] == pytest.approx(0.0, abs=1e-12)
    assert m["transient_s"] == 1.0
    assert m["axes"]["x"]["after_transient"]["samples"] == N - 100


def test_settling_time_and_default_transient(tmp_path: Path) -> None:
    # 20 cm until t = 1.2 s, then 1 cm: settled at the first sample at or after 1.2 s.
    m = metrics(
        load_flight(write_bag(tmp_path / "b", pos_err=lambda t: (0.2 if t < 1.2 - 1e-9 else 0.01, 0, 0)))
    )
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
        metrics(load_flight(tmp_path / "b"), transient=-1.0)


def test_gaps_count_lost_messages(tmp_path: Path) -> None:
    gap = set(range(200, 205)) | {300, 301}
    m = metrics(load_flight(write_bag(tmp_path / "b", skip={"reference": gap, "motor_cmd": {499}})))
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


def test_effort_of_constant_thrust_and_torque(tmp_path: Path) -> None:
    u1 = 49.05
    m = metrics(
        load_flight(write_bag(tmp_path / "b", thrust=lambda t: u1, torque=lambda t: (0.3, -0.4, 0.0)))
    )
    t_run = N * DT
    e = m["effort"]
    assert e["thrust_integral_Ns"] == pytest.approx(u1 * t_run, rel=1e-12)
    assert e["torque_norm_integral_Nms"] == pytest.approx(0.5 * t_run, rel=1e-12)
    assert e["torque_abs_integral_Nms"]["roll"] == pytest.approx(0.3 * t_run, rel=1e-12)
    assert e["torque_abs_integral_Nms"]["pitch"] == pytest.approx(0.4 * t_run, rel=1e-12)
    assert e["torque_abs_integral_Nms"]["yaw"] == 0.0
    assert m["peak_thrust_N"] == pytest.approx(u1)


def test_saturation_tilt_clamp_and_adaptation_with_the_scenario(tmp_path: Path) -> None:
    sc = load_scenario("paper-sim-feasible")  # nominal rotor limits [100, 950] rad/s, max_tilt 0.6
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
        load_flight(
            write_bag(
                tmp_path / "b",
                scenario=sc,
                rotors=rotors,
                setpoint=setpoint,
                pos_est=lambda t: (min(t, 2.0), t, 0.0),
                att_est=lambda t: (1.0, 2.0, 1.0 + 0.005 * t),
            )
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
    assert any("5.000 s of the scenario's 20 s" in n for n in m["notes"])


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
    assert m["notes"][0].startswith("the bag is truncated (recovered)")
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
    from quadsim.flight import fly
    from quadsim.summary import summarize

    base = tmp_path_factory.mktemp("hover")
    sc = dataclasses.replace(load_scenario("hover"), duration=2.0)
    bag = base / "hover"
    with BagSink(bag, sc) as sink:
        result = fly(sc, sink)
    return bag, summarize(result), sc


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
