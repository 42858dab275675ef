"""The analysis report of a short flight in a real browser: headless Chromium, driven over the
DevTools protocol (the ``websockets`` client), loads ``report.html`` and must show every figure
the analysis wrote (each image decoded at the size of its PNG) and every table, with no console
error, no exception and no error in the browser's log.

Chromium comes from the system's package manager (``.ci/run`` installs it when missing:
``apt-get install -y chromium``). Without it the test fails under CI and is skipped elsewhere,
saying how to install it.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
from pathlib import Path

import pytest
from websockets.sync.client import connect

from quadsim.cli import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
# What works on a closed network: no GPU, no QUIC, nothing fetched in the background.
FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--remote-debugging-port=0", "--window-size=1280,2000",
]  # fmt: skip

if CHROMIUM is None and os.environ.get("CI"):
    pytest.fail("chromium is not installed (.ci/run installs it: apt-get install -y chromium)", pytrace=False)
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium is not installed: apt-get install -y chromium"
)

_PAGE_FACTS = """(() => ({
  figures: [...document.querySelectorAll('figure')].map(f => {
    const img = f.querySelector('img');
    return {id: f.id, complete: img.complete, width: img.naturalWidth, height: img.naturalHeight,
            shown: img.getBoundingClientRect().height > 0};
  }),
  tables: [...document.querySelectorAll('table')].map(t => ({
    after: (() => {
      let e = t.previousElementSibling;
      while (e && e.tagName !== 'H2') e = e.previousElementSibling;
      return e ? e.textContent : null;
    })(),
    rows: t.rows.length, cells: t.querySelectorAll('td').length, shown: t.getBoundingClientRect().height > 0,
  })),
}))()"""


class DevTools:
    """A DevTools-protocol session on one page of a browser."""

    def __init__(self, url: str) -> None:
        # Entered as websockets wants; left open: Browser.close ends the connection from its side.
        self.ws = connect(url, max_size=None, open_timeout=60).__enter__()
        self._id = 0
        self.events: list[dict] = []
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]

    def call(self, method: str, session: str | None = None, **params) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params}
        if session:
            msg["sessionId"] = session
        self.ws.send(json.dumps(msg))
        while True:
            reply = json.loads(self.ws.recv(timeout=60))
            if reply.get("id") == self._id:
                assert "error" not in reply, reply
                return reply["result"]
            self.events.append(reply)

    def page(self, method: str, **params) -> dict:
        return self.call(method, self.session, **params)

    def wait_for(self, method: str) -> None:
        if any(e.get("method") == method for e in self.events):
            return
        while True:
            event = json.loads(self.ws.recv(timeout=60))
            self.events.append(event)
            if event.get("method") == method:
                return


def _png_size(path: Path) -> tuple[int, int]:
    return struct.unpack(">II", path.read_bytes()[16:24])


def test_the_report_of_a_short_flight_renders_every_figure_and_table_without_errors(tmp_path: Path) -> None:
    bag, out = tmp_path / "bag", tmp_path / "analysis"
    assert main(["run", "hover", "--mode", "direct", "--duration", "3", "--quiet", "--bag", str(bag)]) == 0
    assert main(["analyze", str(bag), "--out", str(out)]) == 0
    report = next(out.rglob("report.html"))
    pngs = {p.stem: _png_size(p) for p in report.parent.glob("*.png")}
    assert len(pngs) >= 10
    browser = subprocess.Popen(
        [CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}", "about:blank"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        url = None
        for line in browser.stderr:  # blocking reads until the browser says where it listens
            if line.startswith("DevTools listening on "):
                url = line.split()[-1]
                break
        assert url, "chromium did not start its DevTools server"
        dt = DevTools(url)
        for domain in ("Runtime", "Log", "Page"):
            dt.page(f"{domain}.enable")
        dt.page("Page.navigate", url=report.as_uri())
        dt.wait_for("Page.loadEventFired")
        facts = dt.page("Runtime.evaluate", expression=_PAGE_FACTS, returnByValue=True)["result"]["value"]
        errors = [
            e for e in dt.events
            if e.get("method") == "Runtime.exceptionThrown"
            or (e.get("method") == "Runtime.consoleAPICalled" and e["params"]["type"] in ("error", "assert"))
            or (e.get("method") == "Log.entryAdded" and e["params"]["entry"]["level"] == "error")
        ]  # fmt: skip
        dt.call("Browser.close")
    finally:
        try:
            browser.wait(timeout=30)
        except subprocess.TimeoutExpired:
            browser.kill()
            browser.wait()
    assert errors == []
    shown = {f["id"].removeprefix("fig-"): (f["width"], f["height"]) for f in facts["figures"]}
    assert shown == pngs  # every figure written, decoded at its own size
    assert all(f["complete"] and f["shown"] for f in facts["figures"])
    tables = {t["after"]: t for t in facts["tables"]}
    assert set(tables) == {"Tracking", "Effort, limits, adaptation", "Messages"}
    assert all(t["shown"] and t["rows"] >= 2 and t["cells"] >= 2 for t in tables.values())
