"""``--view`` as a person uses it: the paper mission flown in process with ``etc-fleet run --view``, its
view opened in headless Chromium at two mission times, the run's recording read back, every listener
on loopback; then the finished run replayed with ``etc-fleet report DIR --view``."""

from __future__ import annotations

import json
import signal
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from etc_agent.fleet.child import Child, start_child, stop_children
from tests.browser import Browser, chromium_or_skip, png_pixels, rerun_set_time
from tests.integration.fleet_checks import listeners, recording_problems
from tests.paths import PAPER

pytestmark = pytest.mark.integration
SERVED = "(served"
#: A small browser window: Chromium renders the 3-D view in software here, and a screenshot's cost grows
#: with its pixels (1600 x 1000 took 3-4 s a shot; on a quiet machine this test took 20.6 s at 1280 x 800,
#: 14.3 s at this size, which still renders every vehicle, trail and edge the checks look for).
WINDOW = (800, 500)


def etc_fleet(name: str, args: list[str], log: Path) -> Child:
    return start_child(name, [sys.executable, "-m", "etc_agent.fleet.cli", *args], log)


def wait_output(child: Child, text: str, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while text not in child.output():
        assert child.proc.poll() is None, f"{child.name} exited: {child.tail(8)}"
        assert time.monotonic() < deadline, f"{child.name} never printed {text!r}: {child.tail(8)}"
        time.sleep(0.2)


def settled_screenshot(b: Browser, path: Path, timeout: float = 150.0) -> np.ndarray:
    """A screenshot once the page stopped changing (below its top bar, whose latency figure ticks)."""
    deadline, prev = time.monotonic() + timeout, None
    while True:
        px = png_pixels(b.screenshot(path))[40:]
        if prev is not None and np.array_equal(px, prev):
            return px
        assert time.monotonic() < deadline, "the view never settled"
        prev = px
        time.sleep(1.0)


def looks_rendered(px: np.ndarray) -> None:
    colours = len(np.unique(px.reshape(-1, 3)[::7], axis=0))
    assert px.std() > 10 and colours > 200, (px.std(), colours)


@pytest.fixture(scope="module")
def viewed(tmp_path_factory):
    """The in-process mission flown with --view, still serving its view: (run folder, view, child)."""
    out = tmp_path_factory.mktemp("view") / "run"
    log = out.parent / "etc-fleet.log"
    child = etc_fleet(
        "etc-fleet run",
        ["run", str(PAPER), "--inprocess", "--view", "--view-linger", "600", "--out", str(out)],
        log,
    )
    try:
        wait_output(child, SERVED, 240)
        yield out, json.loads((out / "run.json").read_text())["view"], child
    finally:
        stop_children([child])


@pytest.mark.timeout(300)
def test_the_view_shows_the_mission_at_two_times(viewed):
    out, view, _ = viewed
    assert json.loads((out / "summary.json").read_text())["failures"] == []
    with Browser(chromium_or_skip(), *WINDOW) as b:
        b.open(view["url"])
        b.wait_for("typeof window._handle === 'object'")
        shots = []
        for t in (5.0, 15.0):
            rerun_set_time(b, "mission", t)
            shots.append(settled_screenshot(b, out.parent / f"view_{t:g}s.png"))
            looks_rendered(shots[-1])
            overlay = b.eval("document.getElementById('center_text').innerText")
            assert not any(w in overlay.lower() for w in ("error", "crash")), overlay
        changed = np.any(shots[0] != shots[1], axis=2).mean()
        assert changed > 0.01, changed  # the vehicles, trails, edges and cursors moved


@pytest.mark.timeout(300)
def test_every_listener_of_the_view_is_on_loopback(viewed):
    out, view, child = viewed
    served = listeners(view["pid"])
    assert {p for _, p in served} >= {view["web_port"], view["grpc_port"]}
    everything = served + listeners(child.pid)
    assert everything and all(ip == "127.0.0.1" for ip, _ in everything), everything


@pytest.mark.timeout(300)
def test_the_recording_holds_positions_events_and_edges(viewed):
    out, _, _ = viewed
    assert recording_problems(out, (1, 2, 3, 4, 5)) == []


@pytest.mark.timeout(300)
def test_report_view_replays_the_run_and_ends_on_sigterm(viewed, tmp_path):
    out, _, live = viewed
    live.proc.send_signal(signal.SIGINT)  # the live view: Ctrl-C ends it
    assert live.proc.wait(30) == 0
    replay = etc_fleet("etc-fleet report", ["report", str(out), "--view"], tmp_path / "report.log")
    try:
        wait_output(replay, SERVED, 60)
        url = replay.output().split("view: ")[-1].split()[0]
        port = int(url.split(":")[2].split("/")[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as r:
            assert b"re_viewer" in r.read()
        ips = [ip for ip, _ in listeners(replay.pid)]
        assert ips and set(ips) == {"127.0.0.1"}, ips
        replay.proc.send_signal(signal.SIGTERM)
        assert replay.proc.wait(30) == 0
    finally:
        stop_children([replay])
