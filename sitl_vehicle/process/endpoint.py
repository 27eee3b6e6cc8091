"""The SITL vehicle's MAVLink endpoint: the socket and clock shell around one protocol node
(:class:`sitl_vehicle.autopilot.mavlink_node.MavlinkNode`).

``Endpoint`` (the shell), every socket on 127.0.0.1:

* TCP ports, each one MAVLink channel of the node as a serial port is on ArduCopter SITL: the main port
  (5760 + 10 I, the agent's: SERIAL0) and the ground-station ports (``gcs_ports``, 5762 and 5763 + 10 I:
  SERIAL1 and SERIAL2).  The first client of a port takes the port's channel, whose stream rates outlive
  its clients (a client that reconnects finds the rates it set); a client that comes while the channel
  is taken gets a channel of its own for as long as it stays (ArduPilot would not accept it), so it can
  never change the first one's streams.  At most ``max_clients`` clients in all; one more is closed at
  once and counted (``tcp_refused_full``).  The main port's channel is fed even without a client (its
  output goes to the tlog), another port's only while a client holds it.
* Output to a client is queued up to ``client_buffer`` bytes (default ``OUTBUF_LIMIT``) and written as
  the socket takes it (its kernel send buffer set to the same size, rather than Linux's autotuned up to
  4 MB); what does not fit is dropped and counted (``tx_dropped_slow_client``), so a client that stops
  reading costs the loop nothing and holds a bounded amount of memory; a client whose socket fails is
  dropped.
* The UDP ground-station link (``udp_port``): bound to ``udp_bind``, it sends its channel to
  127.0.0.1:``udp_port`` (PX4 SITL: from 18570 + I to 14550, QGroundControl's port) and takes what
  comes back on its socket.
* The fixed-step simulation loop paced by the mission clock: frame ``k`` (the autopilot, the vehicle
  advanced by ``1 / frame_hz``, the node's due output) runs once its end ``k / frame_hz`` is due on the
  wall clock.  Input is handled between the frames, in the order it was read, after the frames that
  were due when it came (with their simulated time and state) and before the next one.  The loop
  sleeps in ``select`` until the next frame that has output due (a stream, the heartbeat) is due, but
  at most ``MAX_OUTPUT_DELAY_S`` wall seconds, then reads what came, runs every frame due (at most
  ``MAX_FRAMES_PER_WAKE`` before it reads again) with the input between them, and sends.  When it came
  is the kernel's receive time of the bytes (``SO_TIMESTAMPNS``, Linux; for TCP the time of the last
  segment a read returns), so input need not wake the process: a vehicle streaming at 50 Hz to an
  agent sending setpoints at 50 Hz wakes 50 times a second, not 100 (a wake costs this process 0.1-0.5
  ms of CPU).  A socket whose reads carry no receive time (another system) wakes the loop when input
  comes instead, and its input counts as come when it is read.  Either way what the input or a frame
  produces (a reply, a STATUSTEXT) waits no longer than ``MAX_OUTPUT_DELAY_S``, and what every link
  got in one wake leaves in one write.
* The tlog (every message received on any link, and what the main port's channel sent), periodic JSON
  status, real-time-factor reports.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import select
import socket
import struct
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from sitl_vehicle.autopilot.mavlink_node import OUTBUF_LIMIT, MavlinkNode

log = logging.getLogger(__name__)
LOOPBACK = "127.0.0.1"
#: The longest (wall seconds) the loop sleeps past a frame's due time (module docstring).
MAX_OUTPUT_DELAY_S = 0.02
#: Frames run in a row before input is read again, when the loop runs late.
MAX_FRAMES_PER_WAKE = 8
#: Reads in a row without a receive time after which a client's input wakes the loop.
UNSTAMPED_READS = 3
#: UDP datagrams read in one wake, at most.
MAX_DATAGRAMS_PER_WAKE = 64


@dataclass
class EndpointConfig:
    """Shell settings: sockets, pacing, files."""

    port: int = 5760
    gcs_ports: tuple[int, ...] = ()  # further TCP ports (0: any free one)
    udp_port: int | None = None  # the UDP ground-station link's destination port
    udp_bind: int = 0  # its local port (0: any free one)
    max_clients: int = 8
    client_buffer: int = OUTBUF_LIMIT  # bytes queued per TCP client before further output is dropped
    speedup: float = 1.0
    epoch: float | None = None  # wall seconds of mission time 0 (network.clock.MissionClock)
    epoch_file: str | None = None  # a file the launcher writes the epoch into once it announces the start
    frame_hz: float = 100.0  # simulation frames (I/O between them) per simulated second
    tlog: str | None = None
    status: str | None = None
    status_period_s: float = 1.0  # wall seconds
    rtf_log_period_s: float = 30.0  # wall seconds


@dataclass
class _RateMeter:
    wall0: float
    sim0: float

    def rtf(self, wall: float, sim: float) -> float:
        dw = wall - self.wall0
        return (sim - self.sim0) / dw if dw > 0 else 0.0


@dataclass(eq=False)
class _Listener:
    """A TCP port and its channel (the node's link)."""

    sock: socket.socket
    port: int
    channel: int
    main: bool
    holder: _Client | None = None  # the client on the port's channel


@dataclass(eq=False)
class _Input:
    """Bytes read on a link, handled once the vehicle's time reaches ``t``: the end of the last frame
    that was due when they came (module docstring)."""

    t: float
    link: int
    data: bytes


@dataclass(eq=False)
class _Client:
    sock: socket.socket
    link: int
    listener: _Listener
    pending: bytearray = field(default_factory=bytearray)
    open: bool = True
    stamped: bool = False  # its reads carry the kernel's receive time: no need to wake for its input
    unstamped_reads: int = 0  # reads in a row without a receive time


#: Room for one receive-time control message (two 64-bit fields).
_STAMP_SPACE = socket.CMSG_SPACE(16)
#: Linux's SO_TIMESTAMPNS (asm-generic: 35; Python does not name it), whose control message carries a
#: 64-bit struct timespec on 64-bit systems; elsewhere none (a read then has no receive time).
_SO_TIMESTAMPNS = 35 if sys.platform.startswith("linux") else None


def _stamp_receipts(sock: socket.socket) -> bool:
    """Ask the kernel to stamp what ``sock`` receives (False where it cannot)."""
    if _SO_TIMESTAMPNS is None:
        return False
    try:
        sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
    except OSError:
        return False
    return True


def _receipt(ancillary: list[tuple[int, int, bytes]]) -> float | None:
    """The receive time (wall seconds) in a read's control messages, or None."""
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(data) >= 16:
            sec, nsec = struct.unpack("qq", data[:16])
            return sec + nsec * 1e-9
    return None


def _tcp_listener(port: int) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((LOOPBACK, port))
        sock.listen(4)
        sock.setblocking(False)
    except OSError:
        sock.close()
        raise
    return sock


class Endpoint:
    """Sockets, pacing and files around one ``MavlinkNode`` (module docstring)."""

    def __init__(self, node: MavlinkNode, cfg: EndpointConfig) -> None:
        if not (cfg.speedup > 0 and math.isfinite(cfg.speedup)):
            raise ValueError(f"speedup must be > 0, got {cfg.speedup!r}")
        if not (cfg.frame_hz > 0 and math.isfinite(cfg.frame_hz)):
            raise ValueError(f"frame rate must be > 0, got {cfg.frame_hz!r}")
        if cfg.client_buffer < 1 or cfg.max_clients < 1:
            got = f"{cfg.client_buffer}, {cfg.max_clients}"
            raise ValueError(f"client buffer and max clients must be >= 1, got {got}")
        self.node = node
        self.cfg = cfg
        self.stop = False
        self.listeners: list[_Listener] = []
        self.clients: list[_Client] = []
        self._readers: list[socket.socket] | None = None  # what poll waits on (None: to be listed again)
        self._by_link: dict[int, _Client] = {}
        self._inbox: list[_Input] = []  # input read, not handled yet (module docstring)
        self.udp: socket.socket | None = None
        self.udp_link: int | None = None
        self.udp_stamped = False
        self.tlog = None
        try:
            for i, port in enumerate((cfg.port, *cfg.gcs_ports)):
                sock = _tcp_listener(port)
                channel = node.open_link(ground_station=i > 0)
                node.set_producing(channel, i == 0)
                self.listeners.append(_Listener(sock, sock.getsockname()[1], channel, i == 0))
            if cfg.udp_port is not None:
                self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self.udp.bind((LOOPBACK, cfg.udp_bind))
                self.udp.setblocking(False)
                self.udp_stamped = _stamp_receipts(self.udp)
                self.udp_link = node.open_link(ground_station=True)
            self.tlog = open(cfg.tlog, "wb") if cfg.tlog else None  # noqa: SIM115 - closed in close()
            node.record_input = self.tlog is not None
        except OSError:
            self.close_sockets()
            raise
        self.port = self.listeners[0].port
        self.wall_start = time.time()
        self.epoch_known = cfg.epoch is not None
        self.adopt_epoch(cfg.epoch if cfg.epoch is not None else self.wall_start)
        self.meter = _RateMeter(self.wall_start, 0.0)
        self.dt = 1.0 / cfg.frame_hz
        self._max_idle_frames = max(1, int(MAX_OUTPUT_DELAY_S * cfg.speedup * cfg.frame_hz + 1e-9))

    def gcs_urls(self) -> list[str]:
        """The ground-station links as a GCS names them (pymavlink / MAVProxy URLs)."""
        urls = [f"tcp:{LOOPBACK}:{lst.port}" for lst in self.listeners[1:]]
        if self.udp is not None:
            urls.append(f"udpin:{LOOPBACK}:{self.cfg.udp_port}")
        return urls

    # ------------------------------------------------------------------------------------ helpers
    def adopt_epoch(self, epoch: float) -> None:
        """Mission time 0 is at wall time ``epoch``: the boot's mission time ``t_boot = K (wall_start -
        epoch)`` moves, the pacing (``wall_of_sim``) does not, and the wind model (scenario gusts are in
        mission time) follows."""
        self.epoch = epoch
        self.t_boot = self.cfg.speedup * (self.wall_start - epoch)
        self.node.stack.vehicle.wind_time_offset = self.t_boot

    def check_epoch_file(self) -> None:
        """Adopt the epoch from ``cfg.epoch_file`` once it holds one (a number of wall seconds in [1e9,
        1e10]); anything else there is counted (``bad_epoch_file``) and ignored."""
        try:
            text = Path(self.cfg.epoch_file).read_text()
        except OSError:
            return  # not written yet
        try:
            epoch = float(text)
        except ValueError:
            epoch = math.nan
        if not (math.isfinite(epoch) and 1e9 <= epoch <= 1e10):
            self.node.count("bad_epoch_file")
            return
        self.adopt_epoch(epoch)
        self.epoch_known = True

    def mission_time(self) -> float:
        return self.t_boot + self.node.stack.t

    def wall_of_sim(self, t_sim: float) -> float:
        return self.epoch + (self.t_boot + t_sim) / self.cfg.speedup

    def _log(self, chunks: list[bytes]) -> None:
        if self.tlog is not None and chunks:
            stamp = struct.pack(">Q", int(time.time() * 1e6))
            self.tlog.write(b"".join(stamp + c for c in chunks))

    def _write_out(self) -> None:
        node = self.node
        if node.received:
            self._log(node.received)
            node.received = []
        out = node.take_output()
        if not out:
            return
        if self.tlog is not None:
            self._log(out.get(self.listeners[0].channel, []))
        for lid, chunks in out.items():
            data = b"".join(chunks)
            if lid == self.udp_link:
                try:
                    self.udp.sendto(data, (LOOPBACK, self.cfg.udp_port))
                except OSError:  # nobody listening (ICMP port unreachable), or a full socket buffer
                    node.count("udp_send_errors")
                continue
            c = self._by_link.get(lid)
            if c is None:
                continue  # the main channel without a client: for the tlog only
            if len(c.pending) + len(data) > self.cfg.client_buffer:
                node.count("tx_dropped_slow_client")
            else:
                c.pending += data
            self._flush(c)

    def _flush(self, c: _Client) -> None:
        if not (c.open and c.pending):
            return
        try:
            n = c.sock.send(c.pending)
            del c.pending[:n]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self._drop(c)

    def _accept(self, lst: _Listener) -> None:
        try:
            conn, _ = lst.sock.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # out of file descriptors, ...
            self.node.count("tcp_accept_errors")
            return
        node = self.node
        if len(self.clients) >= self.cfg.max_clients:
            conn.close()
            node.count("tcp_refused_full")
            return
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self.cfg.client_buffer)  # no 4 MB autotuning
        if lst.holder is None:
            link = lst.channel
            node.reset_input(link)
            node.set_producing(link, True)
        else:
            link = node.open_link(ground_station=not lst.main)
        c = _Client(conn, link, lst, stamped=_stamp_receipts(conn))
        if lst.holder is None:
            lst.holder = c
        self.clients.append(c)
        self._readers = None
        self._by_link[link] = c
        node.count("tcp_connects")

    def _drop(self, c: _Client) -> None:
        if not c.open:
            return
        self._handle_input(c.link)  # its last words are handled before its link goes
        c.open = False
        with contextlib.suppress(OSError):
            c.sock.close()
        self.clients.remove(c)
        self._readers = None
        del self._by_link[c.link]
        lst = c.listener
        if lst.holder is c:
            lst.holder = None
            self.node.set_producing(c.link, lst.main)
        else:
            self.node.close_link(c.link)
        self.node.count("tcp_disconnects")

    def _read(self, c: _Client, now: float) -> None:
        if not c.open:
            return
        try:
            data, ancillary, _, _ = c.sock.recvmsg(65536, _STAMP_SPACE)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data, ancillary = b"", []
        if not data:
            self._drop(c)
            return
        came = _receipt(ancillary) if c.stamped else None
        if c.stamped:
            # bytes that came before the socket was told to stamp them have no receive time; reads that
            # never do: wake for its input from now on
            c.unstamped_reads = 0 if came is not None else c.unstamped_reads + 1
            if c.unstamped_reads >= UNSTAMPED_READS:
                c.stamped = False
                self._readers = None
        self.node.count("rx_bytes", len(data))
        self._inbox.append(_Input(self._due_end(now if came is None else came), c.link, data))

    def _read_udp(self, now: float) -> None:
        """The datagrams waiting, each with its own receive time where the kernel stamps them (at most
        ``MAX_DATAGRAMS_PER_WAKE``: a flood cannot hold the loop)."""
        for _ in range(MAX_DATAGRAMS_PER_WAKE):
            try:
                data, ancillary, _, _ = self.udp.recvmsg(65536, _STAMP_SPACE)
            except OSError:  # nothing there, or the error of an earlier send to a closed port
                return
            came = _receipt(ancillary)
            self.node.count("rx_bytes", len(data))
            self._inbox.append(_Input(self._due_end(now if came is None else came), self.udp_link, data))

    def _handle_input(self, link: int | None = None) -> None:
        """Feed the node the input whose time has come (``link`` given: all of that link's, now)."""
        if not self._inbox:
            return
        t, keep = self.node.stack.t + 1e-9, []
        for item in self._inbox:
            if item.t <= t if link is None else item.link == link:
                self.node.feed(item.link, item.data)
            else:
                keep.append(item)
        self._inbox = keep

    def _due_end(self, now: float) -> float:
        """The simulated time at the end of the last frame due at wall time ``now`` (the vehicle's time if
        none is), summed frame by frame as the vehicle sums its time."""
        t, dt = self.node.stack.t, self.dt
        while self.wall_of_sim(t + dt) <= now:
            t += dt
        return t

    def poll(self, wake: float, duration: float | None = None) -> None:
        """Sleep until wall time ``wake`` (woken early by a connection, or by input from a socket without
        receive times), read what came, then, once ``wake`` is past, run the frames due (:meth:`frames`,
        which handles the input between them); then send what the node produced."""
        if self._readers is None:
            self._readers = [lst.sock for lst in self.listeners] + [
                c.sock for c in self.clients if not c.stamped
            ]
            if self.udp is not None and not self.udp_stamped:
                self._readers.append(self.udp)
        writers = [c.sock for c in self.clients if c.pending]
        try:
            r, w, _ = select.select(self._readers, writers, [], max(wake - time.time(), 0.0))
        except InterruptedError:
            return
        now = time.time()
        ready = set(r)
        for lst in self.listeners:
            if lst.sock in ready:
                self._accept(lst)
        for c in list(self.clients):
            if c.stamped or c.sock in ready:
                self._read(c, now)
        if self.udp is not None and (self.udp_stamped or self.udp in ready):
            self._read_udp(now)
        if w:
            for c in list(self.clients):
                if c.sock in w:
                    self._flush(c)
        if now >= wake:
            self.frames(now, duration)
        self._write_out()

    def frames(self, now: float, duration: float | None = None) -> None:
        """Run every frame whose end is due at wall time ``now`` (at most ``MAX_FRAMES_PER_WAKE``; none past
        ``duration`` simulated seconds), each after the input whose time has come."""
        stack, node, dt = self.node.stack, self.node, self.dt
        for _ in range(MAX_FRAMES_PER_WAKE):
            self._handle_input()
            if self.stop or self._done(duration) or self.wall_of_sim(stack.t + dt) > now:
                return
            stack.step(dt)
            node.frame()

    def _done(self, duration: float | None) -> bool:
        return duration is not None and self.node.stack.t >= duration

    def next_wake(self) -> float:
        """Wall time of the next frame that has output due, or of the frame ``MAX_OUTPUT_DELAY_S`` allows to
        wait for, whichever comes first (at least the next frame)."""
        t, dt = self.node.stack.t, self.dt
        # frames until t + n dt reaches the next due time, rounded down so as never to wake late
        n = max(1, math.ceil((self.node.next_due() - 1e-9 - t) / dt - 1e-6))
        return self.wall_of_sim(t + min(n, self._max_idle_frames) * dt)

    # ---------------------------------------------------------------------------------------- loop
    def run(self, duration: float | None = None) -> None:
        """Run until ``stop`` is set (by a signal handler) or ``duration`` simulated seconds passed."""
        next_status = next_epoch_check = time.time()
        next_rtf = next_status + self.cfg.rtf_log_period_s
        while not self.stop and not self._done(duration):
            self.poll(self.next_wake(), duration)
            now = time.time()
            if self.cfg.epoch_file and not self.epoch_known and now >= next_epoch_check:
                next_epoch_check = now + 0.1
                self.check_epoch_file()
            if now >= next_status:
                next_status = now + self.cfg.status_period_s
                self.write_status()
            if now >= next_rtf:
                next_rtf = now + self.cfg.rtf_log_period_s
                if now > self.wall_start:
                    self.log_rtf()

    def rtf(self) -> float:
        return self.meter.rtf(time.time(), self.node.stack.t)

    def log_rtf(self) -> None:
        log.info("t=%.1f s sim, RTF %.3f (speedup %g)", self.node.stack.t, self.rtf(), self.cfg.speedup)

    def status(self) -> dict:
        ap, v = self.node.autopilot, self.node.stack.vehicle
        return {
            "sysid": self.node.sysid,
            "port": self.port,
            "personality": ap.personality.name,
            "wall": time.time(),
            "sim_time": self.node.stack.t,
            "mission_time": self.mission_time(),
            "rtf": self.rtf(),
            "speedup": self.cfg.speedup,
            "armed": ap.armed,
            "mode": ap.mode.value,
            "custom_mode": ap.custom_mode,
            "estimator_ready": ap.estimator_ready,
            "position_ned": [float(x) for x in v.position_ned],
            "landed": bool(v.landed),
            "gcs": self.gcs_urls(),
            "clients": [
                {"port": c.listener.port, "own_channel": c.listener.holder is not c, "queued": len(c.pending)}
                for c in self.clients
            ],
            "counters": {**self.node.counters, **ap.counters},
            "config": asdict(self.cfg),
        }

    def write_status(self) -> None:
        if not self.cfg.status:
            return
        tmp = self.cfg.status + ".tmp"
        try:
            with open(tmp, "w") as f:
                json.dump(self.status(), f, indent=1)
            os.replace(tmp, self.cfg.status)
        except OSError as exc:
            log.warning("cannot write status %s: %s", self.cfg.status, exc)

    def close_sockets(self) -> None:
        for c in list(self.clients):
            self._drop(c)
        for lst in self.listeners:
            lst.sock.close()
        if self.udp is not None:
            self.udp.close()

    def close(self) -> None:
        self.write_status()
        self.close_sockets()
        if self.tlog is not None:
            self.tlog.flush()
            self.tlog.close()
            self.tlog = None
