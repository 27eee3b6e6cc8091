"""``--view``: the fleet in a browser, live while it flies (``etc-fleet run ... --view``) or replayed after
(``etc-fleet report DIR --view``), in Rerun's web viewer, which the Rerun SDK ships.

* The server: one ``rerun --serve-web`` child of the launcher (:class:`ViewServer`), its web viewer and its
  gRPC proxy both bound to 127.0.0.1 on ports of their own, usage reports off (its config says so: it
  sends nothing and looks up no host).  Ended by pid with the launcher.
* The live feed (:class:`LiveView`): a thread of the launcher that polls the run folder every
  ``POLL_S`` wall s, the agents' logs and the gate's event log as they are written (what the launcher's
  progress line already reads; the agents log their vehicles' telemetry), and sends the new rows of
  :class:`etc_agent.fleet.recording.FolderFeed` to the proxy: the view is drawn from the mission's own
  records, never from a second copy of its state.  The agents and the gate do not know it exists.
* The replay (:func:`replay`): the run's ``recording.rrd`` sent to a new server.
* Where to look: the URL is printed when the server is up and again after the run, and written to the
  run folder's ``run.json`` under ``view`` (``url``, ``web_port``, ``grpc_port``, ``pid``).  After the run
  (and during a replay) the view is served until Ctrl-C, or ``linger`` wall s.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import sys
import tempfile
import threading
import time
import urllib.parse
from dataclasses import asdict, dataclass
from pathlib import Path

import rerun_cli

from etc_agent.fleet.child import Child, ChildError, start_child, stop_children
from etc_agent.fleet.recording import (
    RECORDING_FILE,
    FolderFeed,
    analytics_off_config,
    blueprint,
    log_frame,
    log_rows,
    new_stream,
)
from etc_agent.fleet.view_flags import VIEW_LOG
from network.scenario import ScenarioError, load_scenario
from network.zenoh_config import LOOPBACK_HOST, free_tcp_port

POLL_S = 0.2  # wall s between two polls of the run folder
START_TIMEOUT_S = 30.0
_HOSTING = re.compile(r"Hosting a web-viewer at (http://\S+)")


def rerun_binary() -> Path:
    """The ``rerun`` executable the Rerun SDK ships (package rerun_cli)."""
    return Path(rerun_cli.__file__).parent / "rerun"


@dataclass(frozen=True)
class ViewInfo:
    url: str  # what a browser opens
    web_port: int
    grpc_port: int
    pid: int

    @property
    def grpc_url(self) -> str:
        return f"rerun+http://{LOOPBACK_HOST}:{self.grpc_port}/proxy"


class ViewServer:
    """``rerun --serve-web`` on 127.0.0.1 (module docstring); ``with ViewServer(log) as info:``."""

    def __init__(self, log: Path, sources: tuple[Path, ...] = ()) -> None:
        self.log = Path(log)
        self.sources = sources  # files the server loads itself (a replay's recording)
        self.child: Child | None = None
        self._config = tempfile.mkdtemp(prefix="etc-view-")
        self.info: ViewInfo | None = None

    def __enter__(self) -> ViewInfo:
        try:
            return self.start()
        except BaseException:
            self.stop()
            raise

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> ViewInfo:
        grpc, web = free_tcp_port(), free_tcp_port()
        cmd = [
            str(rerun_binary()),
            "--serve-web",
            "--bind",
            LOOPBACK_HOST,
            "--port",
            str(grpc),
            "--web-viewer-port",
            str(web),
            *map(str, self.sources),
        ]
        env = {**os.environ, **analytics_off_config(Path(self._config))}
        self.child = start_child("view", cmd, self.log, env=env)
        deadline = time.monotonic() + START_TIMEOUT_S
        while _HOSTING.search(self.child.output()) is None:
            if self.child.proc.poll() is not None or time.monotonic() > deadline:
                raise ChildError(f"the view server did not start: {self.child.tail()}")
            time.sleep(0.05)
        url = f"http://{LOOPBACK_HOST}:{web}/?url=" + urllib.parse.quote(
            f"rerun+http://{LOOPBACK_HOST}:{grpc}/proxy", safe=""
        )
        self.info = ViewInfo(url, web, grpc, self.child.pid)
        return self.info

    def stop(self) -> None:
        if self.child is not None:
            stop_children([self.child], grace_wall=3.0)
        shutil.rmtree(self._config, ignore_errors=True)


class LiveView:
    """The server and the live feed of one run folder (module docstring)."""

    def __init__(self, run: Path, linger: float | None = None) -> None:
        self.run = Path(run)
        self.linger = linger
        self.run.mkdir(parents=True, exist_ok=True)
        self.server = ViewServer(self.run / VIEW_LOG)
        self.info = self.server.start()
        self._stop = threading.Event()
        self._done = threading.Event()
        self.errors: list[str] = []
        self._thread = threading.Thread(target=self._follow, name="view-feed", daemon=True)
        self._thread.start()
        note_in_run_json(self.run, self.info)
        print(f"view: {self.info.url}", file=sys.stderr, flush=True)

    @property
    def run_info(self) -> dict:
        """run.json's ``view`` key."""
        return {"view": asdict(self.info)}

    def _follow(self) -> None:
        rec = new_stream(self.run)
        try:
            rec.connect_grpc(self.info.grpc_url, default_blueprint=blueprint(live=True))
            log_frame(rec)
            feed = None
            while True:
                stopping = self._stop.wait(POLL_S)
                if feed is None and (self.run / "scenario.toml").exists():
                    feed = FolderFeed(self.run, load_scenario(self.run / "scenario.toml"))
                if feed is not None:
                    log_rows(rec, feed.rows(final=stopping))
                if stopping:
                    break
            rec.flush()
        except (OSError, ValueError, ScenarioError) as exc:  # the view is a courtesy: the mission goes on
            self.errors.append(f"view feed stopped: {exc}")
        finally:
            self._done.set()

    def finish(self, timeout: float = 30.0) -> None:
        """The run is over: send what is left of its logs."""
        self._stop.set()
        self._thread.join(timeout)

    def hold(self) -> None:
        """Keep serving after the run (module docstring)."""
        self.finish()
        for e in self.errors:
            print(f"etc-fleet: {e}", file=sys.stderr)
        wait_for_close(self.info, self.linger)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.server.stop()


def wait_for_close(info: ViewInfo, linger: float | None) -> None:
    """Print where the view is and serve it until Ctrl-C / SIGTERM (or ``linger`` wall s)."""
    how = "until Ctrl-C" if linger is None else f"for {linger:g} s (Ctrl-C ends it sooner)"
    print(f"view: {info.url} (served {how})", file=sys.stderr, flush=True)
    stop = threading.Event()
    main = threading.current_thread() is threading.main_thread()  # only there can SIGTERM be taken
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set()) if main else None
    try:
        stop.wait(linger)
    except KeyboardInterrupt:
        pass
    finally:
        if main:
            signal.signal(signal.SIGTERM, previous)


def note_in_run_json(run: Path, info: ViewInfo) -> None:
    """Add the ``view`` key to the run folder's run.json (created if the mode writes none)."""
    path = Path(run) / "run.json"
    doc = {}
    with contextlib.suppress(OSError, ValueError):
        doc = json.loads(path.read_text())
    doc["view"] = asdict(info)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=2))
    os.replace(tmp, path)


def replay(run: Path, linger: float | None = None) -> int:
    """``etc-fleet report DIR --view``: serve the run's recording (written first if it is missing)."""
    from etc_agent.fleet.recording import write_recording

    run = Path(run)
    rrd = run / RECORDING_FILE
    try:
        if not rrd.is_file():
            write_recording(run)
    except (OSError, ValueError, ScenarioError) as exc:
        print(f"etc-fleet report: {run}: {exc}", file=sys.stderr)
        return 2
    with ViewServer(run / "logs" / "view_replay.log", (rrd.resolve(),)) as info:
        wait_for_close(info, linger)
    return 0
