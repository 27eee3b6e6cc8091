"""Headless Chromium for the tests that look at a page as a person would: Debian's ``chromium``, driven
over the DevTools protocol (its debugging port is bound to 127.0.0.1 by Chromium itself), a fresh
profile per browser, ended by pid.

* :func:`chromium_or_skip` finds the browser, installing Debian's package when it is missing and the
  tests run as root (CI's fresh machine); else the test is skipped and says why.
* :class:`Browser` opens a page, evaluates JavaScript, takes PNG screenshots.
* :func:`rerun_set_time` moves the time cursor of a Rerun web viewer: the viewer's own control API
  (``WebHandle.viewer_control``, a ``ViewerControlRequest`` with a ``SetTimeCursorRequest``, encoded here
  as the protobuf fields it takes: timeline name, time in ns, paused).
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import websocket
from PIL import Image

FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    # no name is looked up: the browser's own services and the page's outside links (the web viewer's
    # usage reports, its examples list, update check and web font) fail at once, with no DNS query
    "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1",
)


def chromium_or_skip() -> str:
    exe = shutil.which("chromium")
    if exe is None and os.geteuid() == 0 and shutil.which("apt-get"):
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        subprocess.run(["apt-get", "update", "-qq"], env=env, capture_output=True, timeout=300)
        subprocess.run(
            ["apt-get", "install", "-y", "-qq", "chromium"], env=env, capture_output=True, timeout=600
        )
        exe = shutil.which("chromium")
    if exe is None:
        pytest.skip(
            "Debian's chromium is not installed and could not be installed (apt-get install chromium)"
        )
    return exe


class Browser:
    """One headless Chromium with one page; ``with Browser(exe) as b:``."""

    def __init__(self, exe: str, width: int = 1600, height: int = 1000, flags: tuple[str, ...] = ()) -> None:
        self.profile = tempfile.mkdtemp(prefix="etc-chromium-")
        self.proc = subprocess.Popen(
            [
                exe,
                *FLAGS,
                *flags,
                f"--user-data-dir={self.profile}",
                "--remote-debugging-port=0",
                f"--window-size={width},{height}",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        self._n = 0
        try:
            self.ws = websocket.create_connection(self._page_socket(), timeout=60)
        except BaseException:
            self.close()
            raise

    def _page_socket(self) -> str:
        port_file = Path(self.profile) / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not (port_file.exists() and len(port_file.read_text().split()) >= 2):
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError("chromium did not open its debugging port")
            time.sleep(0.05)
        port = port_file.read_text().split()[0]
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=10) as r:
            pages = json.load(r)
        return next(p["webSocketDebuggerUrl"] for p in pages if p["type"] == "page")

    def call(self, method: str, **params) -> dict:
        self._n += 1
        self.ws.send(json.dumps({"id": self._n, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self._n:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def eval(self, js: str, wait: bool = False):
        r = self.call("Runtime.evaluate", expression=js, returnByValue=True, awaitPromise=wait)
        return r["result"].get("value")

    def open(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def wait_for(self, js: str, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while not self.eval(js):
            if time.monotonic() > deadline:
                raise TimeoutError(f"page never had {js}")
            time.sleep(0.25)

    def screenshot(self, path: Path) -> Path:
        data = self.call("Page.captureScreenshot", format="png")["data"]
        Path(path).write_bytes(base64.b64decode(data))
        return Path(path)

    def close(self) -> None:
        ws = getattr(self, "ws", None)
        if ws is not None:
            ws.close()
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, 15)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, 9)
                self.proc.wait()
        shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _varint(n: int) -> bytes:
    out = bytearray()
    n &= (1 << 64) - 1
    while True:
        b, n = n & 0x7F, n >> 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


def _field(num: int, payload: bytes) -> bytes:
    return _varint(num << 3 | 2) + _varint(len(payload)) + payload


def set_time_request(timeline: str, seconds: float) -> bytes:
    """ViewerControlRequest{set_time_cursor(6): {timeline(2): {name(1)}, time(3): {time(1): ns},
    play_state(5): PAUSED(1)}} (rerun 0.41's viewer_control.proto)."""
    time_ns = _varint(1 << 3) + _varint(round(seconds * 1e9))
    paused = _varint(5 << 3) + _varint(1)
    return _field(6, _field(2, _field(1, timeline.encode())) + _field(3, time_ns) + paused)


def rerun_set_time(b: Browser, timeline: str, seconds: float, timeout: float = 60.0) -> None:
    """Move the cursor, waiting (up to ``timeout`` s) for the recording to arrive."""
    msg = json.dumps(list(set_time_request(timeline, seconds)))
    js = f"window._handle.viewer_control(new Uint8Array({msg})).then(() => 'ok').catch(e => 'error ' + e)"
    deadline = time.monotonic() + timeout
    while (r := b.eval(js, wait=True)) != "ok":
        if time.monotonic() > deadline:
            raise RuntimeError(f"the viewer did not move its time cursor: {r}")
        time.sleep(0.5)


def png_pixels(path: Path) -> np.ndarray:
    """The RGB pixels of a PNG screenshot, (height, width, 3) uint8."""
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))
