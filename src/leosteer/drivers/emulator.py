"""A virtual SPID controller (Rot2Prog, MD-01/02 or Rot1Prog) with a rotator behind it.

The rotator moves with the simulator's own kinematics (`leosteer.kinematics.advance_axis`), so a
tracked pass recorded through the emulator can be compared with `leosteer simulate` exactly. Its
clock runs `time_scale` simulated seconds per wall second. The axes are advanced lazily, to the
instant of each question: the profiles are closed-form, so no ticking thread is needed and the
answer is exact at any poll rate.

Served on a pseudo-terminal (Hamlib's `rotctld -m 901 -r /dev/pts/N` drives it) and/or on TCP
(pyserial's `socket://127.0.0.1:PORT`), from one selector thread.

Controller behaviour modelled on PROTOCOLS.md and Hamlib's spid backend:
- positions are reported at the controller's resolution (PH/PV pulses per degree), in tenths;
- a set is decoded as H / PH - 360 (so -360 .. 9999/PH - 360 deg), ignoring the PH/PV bytes;
- `azimuth_mode="shortest"` (default): the controller takes the shortest way to the commanded
  azimuth, so it picks the equivalent joint angle (mod 360) inside the limits that is nearest the
  present one; an absolute position in the overwind region cannot be commanded directly.
  `"absolute"` takes the decoded value as the joint angle (what Hamlib's limits assume);
- a target outside the mechanical limits is clamped to them: the controller stops at its
  configured limit, it does not refuse the command (nothing in the protocol could say so).
"""

from __future__ import annotations

import argparse
import math
import os
import selectors
import signal
import socket
import sys
import threading
import time
import tty
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal, TextIO

from ..errors import LeosteerError, ProtocolError, RotatorError
from ..kinematics import advance_axis
from ..rotator import RotatorCaps, load_rotator
from . import rot2prog as r2p

AzimuthMode = Literal["shortest", "absolute"]
FRAME_GAP_S = 0.5  # a partial command older than this is dropped (a real controller resyncs)
GARBAGE_BYTE = 0xA5  # fault injection: replies made of this byte are not position frames
READ_CHUNK = 4096


# --- the rotator --------------------------------------------------------------------------


@dataclass
class _Axis:
    p_deg: float
    v_deg_s: float
    x_deg: float  # the target
    rate_deg_s: float
    accel_deg_s2: float  # inf: no acceleration limit
    lo_deg: float
    hi_deg: float

    def advance(self, dt_s: float) -> float:
        """Move toward the target for dt_s; the seconds used before arriving."""
        self.p_deg, self.v_deg_s, used_s, _ = advance_axis(
            self.p_deg, self.v_deg_s, self.x_deg, self.rate_deg_s, self.accel_deg_s2, dt_s
        )
        if not self.lo_deg <= self.p_deg <= self.hi_deg:  # an end stop halts the axis
            self.p_deg, self.v_deg_s = min(max(self.p_deg, self.lo_deg), self.hi_deg), 0.0
        return used_s

    def stopping_point_deg(self) -> float:
        if self.v_deg_s == 0.0 or math.isinf(self.accel_deg_s2):
            return self.p_deg
        brake = self.v_deg_s * abs(self.v_deg_s) / (2.0 * self.accel_deg_s2)
        return min(max(self.p_deg + brake, self.lo_deg), self.hi_deg)


def _accel(value: float | None) -> float:
    return math.inf if value is None else float(value)


class VirtualRotator:
    """Two axes on a simulated clock; thread-safe. Angles are joint angles inside the caps."""

    def __init__(
        self,
        caps: RotatorCaps,
        az_deg: float = 0.0,
        el_deg: float = 0.0,
        *,
        time_scale: float = 1.0,
        stall_after_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not (math.isfinite(time_scale) and time_scale > 0.0):
            raise RotatorError(
                f"time scale {time_scale!r} must be a positive number of "
                "simulated seconds per wall second; fix --time-scale"
            )
        for label, value, lo, hi in (
            ("azimuth", az_deg, caps.az_min_deg, caps.az_max_deg),
            ("elevation", el_deg, caps.el_min_deg, caps.el_max_deg),
        ):
            if not (math.isfinite(value) and lo <= value <= hi):
                raise RotatorError(
                    f"start {label} {value!r} deg is outside {caps.name}'s "
                    f"{lo:g}..{hi:g} deg; fix --start-position"
                )
        self.caps = caps
        self.time_scale = time_scale
        self.stall_after_s = stall_after_s
        self._clock = clock
        self._wall0 = clock()
        self._t_s = 0.0
        self._lock = threading.Lock()
        self.az = _Axis(
            az_deg,
            0.0,
            az_deg,
            caps.az_rate_deg_s,
            _accel(caps.az_accel_deg_s2),
            caps.az_min_deg,
            caps.az_max_deg,
        )
        self.el = _Axis(
            el_deg,
            0.0,
            el_deg,
            caps.el_rate_deg_s,
            _accel(caps.el_accel_deg_s2),
            caps.el_min_deg,
            caps.el_max_deg,
        )
        self._sequential = caps.motion == "sequential"
        self._active = 0  # sequential motion: 0 azimuth moves, 1 elevation (as follow_commands)
        # Load the compiled kinematics now: the first call costs up to seconds on a busy machine,
        # longer than a client's 400 ms read timeout if it fell on the first status.
        advance_axis(0.0, 0.0, 1.0, 1.0, math.inf, 0.5)
        advance_axis(0.0, 0.0, 1.0, 1.0, 1.0, 0.5)

    def sim_time_s(self) -> float:
        return (self._clock() - self._wall0) * self.time_scale

    def _advance_to_now(self) -> None:
        now_s = self.sim_time_s()
        if self.stall_after_s is not None:
            # A stalled motor: the axes freeze where they are, the controller keeps talking.
            now_s = min(now_s, self.stall_after_s)
        dt_s = now_s - self._t_s
        if dt_s <= 0.0:
            return
        self._t_s = now_s
        if not self._sequential:
            self.az.advance(dt_s)
            self.el.advance(dt_s)
            return
        # Sequential: the active axis moves; when it arrives the other one gets the rest.
        first, second = (self.az, self.el) if self._active == 0 else (self.el, self.az)
        used_s = first.advance(dt_s)
        if used_s < dt_s:
            self._active = 1 - self._active
            second.advance(dt_s - used_s)

    def position(self) -> tuple[float, float]:
        with self._lock:
            self._advance_to_now()
            return self.az.p_deg, self.el.p_deg

    def command(self, az_deg: float, el_deg: float) -> None:
        """New targets (joint angles); clamped to the limits like a controller's limit setting."""
        with self._lock:
            self._advance_to_now()
            self.az.x_deg = min(max(az_deg, self.az.lo_deg), self.az.hi_deg)
            self.el.x_deg = min(max(el_deg, self.el.lo_deg), self.el.hi_deg)
            if self._sequential:
                busy = (self.az if self._active == 0 else self.el).v_deg_s != 0.0
                accel_limited = math.isfinite(self.az.accel_deg_s2 + self.el.accel_deg_s2)
                if not (busy and accel_limited):  # the same rule as kinematics.follow_commands
                    far_az = abs(self.az.x_deg - self.az.p_deg)
                    self._active = 0 if far_az >= abs(self.el.x_deg - self.el.p_deg) else 1

    def stop(self) -> tuple[float, float]:
        """Brake both axes to a halt (at once without an acceleration limit)."""
        with self._lock:
            self._advance_to_now()
            self.az.x_deg = self.az.stopping_point_deg()
            self.el.x_deg = self.el.stopping_point_deg()
            return self.az.p_deg, self.el.p_deg

    def target(self) -> tuple[float, float]:
        with self._lock:
            return self.az.x_deg, self.el.x_deg


# --- the controller -----------------------------------------------------------------------


@dataclass
class Faults:
    """Fault injection for tests; a killed controller is just a terminated process."""

    garbage: bool = False  # answer junk bytes instead of position frames
    debug_lines: bool = False  # MD-01: send a firmware debug line before every reply


def pulses_for(caps: RotatorCaps) -> int:
    """The controller's pulses per degree for the caps' resolution (1 deg -> 1, 0.25 -> 4)."""
    ppd = round(1.0 / caps.resolution_deg)
    if ppd not in r2p.PULSES_PER_DEGREE or abs(ppd * caps.resolution_deg - 1.0) > 1e-9:
        raise RotatorError(
            f"resolution {caps.resolution_deg:g} deg is not a SPID resolution; use 1, 0.5, 0.25 "
            "or 0.1 deg (--resolution), or give the pulses per degree (--pulses-per-degree)"
        )
    return ppd


class SpidController:
    """Answers command frames the way a SPID controller does."""

    def __init__(
        self,
        rotator: VirtualRotator,
        *,
        variant: r2p.Variant = "rot2prog",
        pulses_per_degree: int | None = None,
        azimuth_mode: AzimuthMode = "shortest",
        faults: Faults | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        if variant not in r2p.VARIANTS:
            raise RotatorError(
                f"variant {variant!r} is unknown; use one of {', '.join(r2p.VARIANTS)} (--variant)"
            )
        if azimuth_mode not in ("shortest", "absolute"):
            raise RotatorError(
                f"azimuth mode {azimuth_mode!r} is unknown; use shortest or "
                "absolute (--azimuth-mode)"
            )
        self.rotator = rotator
        self.variant = variant
        self.ph = self.pv = pulses_per_degree or pulses_for(rotator.caps)
        if variant == "rot1prog":
            self.ph = self.pv = 1
        self.azimuth_mode = azimuth_mode
        self.faults = faults or Faults()
        self._log = log
        self._debug_count = 0

    def handle(self, frame: bytes) -> bytes:
        """The reply to one 13-byte command frame (b"" when the controller answers nothing)."""
        try:
            cmd = r2p.decode_command(frame, azimuth_only=self.variant == "rot1prog")
        except ProtocolError:
            return b""  # a real controller ignores a frame it cannot parse
        if cmd.k == r2p.K_SET:
            self._set(cmd)
            return self._reply() if self.variant == "md01" else b""
        if cmd.k == r2p.K_STOP:
            self.rotator.stop()
            self._note("stop")
            return self._reply()
        if cmd.k == r2p.K_STATUS:
            return self._reply()
        return b""  # K_MOVE (MD-01 jog) is not modelled

    def _set(self, cmd: r2p.Command) -> None:
        if self.variant == "rot1prog":  # H1..H3 whole degrees and H4 '0', i.e. tenths
            az_deg, el_deg = cmd.h_count / 10.0 - r2p.OFFSET_DEG, 0.0
        else:
            az_deg = cmd.h_count / self.ph - r2p.OFFSET_DEG
            el_deg = cmd.v_count / self.pv - r2p.OFFSET_DEG
        if self.azimuth_mode == "shortest":
            az_deg = self._shortest_way(az_deg)
        self.rotator.command(az_deg, el_deg)
        self._note(f"set az {az_deg:g} el {el_deg:g} -> target {self.rotator.target()}")

    def _shortest_way(self, az_deg: float) -> float:
        caps = self.rotator.caps
        here_deg, _ = self.rotator.position()
        base = az_deg % 360.0
        candidates = [
            base + 360.0 * k
            for k in range(-2, 3)
            if caps.az_min_deg <= base + 360.0 * k <= caps.az_max_deg
        ]
        if not candidates:  # less than a turn of travel and the azimuth is in the gap
            return az_deg
        return min(candidates, key=lambda a: abs(a - here_deg))

    def _reply(self) -> bytes:
        az_deg, el_deg = self.rotator.position()
        if self.variant == "rot1prog":
            frame = r2p.encode_rot1_position(az_deg)
        else:
            # The encoder counts whole pulses, so the reported angle is a multiple of 1/PH.
            frame = r2p.encode_position(
                r2p.quantise_to_pulses(az_deg, self.ph),
                r2p.quantise_to_pulses(el_deg, self.pv),
                self.ph,
                self.pv,
            )
        if self.faults.garbage:
            frame = bytes([GARBAGE_BYTE]) * len(frame)
        if self.faults.debug_lines and self.variant == "md01":
            self._debug_count += 1
            frame = f"{self._debug_count:05d} dbg pos\r\n".encode("ascii") + frame
        return frame

    def _note(self, text: str) -> None:
        if self._log is not None:
            self._log(f"t={self.rotator.sim_time_s():.2f}s {text}")


class FrameReader:
    """Cuts a byte stream into 13-byte command frames, resyncing on 'W' after noise."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._buf = bytearray()
        self._clock = clock
        self._last_s = clock()

    def feed(self, data: bytes) -> list[bytes]:
        now_s = self._clock()
        if self._buf and now_s - self._last_s > FRAME_GAP_S:
            self._buf.clear()  # the rest of that frame never came
        self._last_s = now_s
        self._buf += data
        frames: list[bytes] = []
        while self._buf:
            if self._buf[0] != r2p.FRAME_START:
                del self._buf[0]
                continue
            if len(self._buf) < r2p.COMMAND_LEN:
                break
            candidate = bytes(self._buf[: r2p.COMMAND_LEN])
            if candidate[-1] != r2p.FRAME_END:
                del self._buf[0]  # a 'W' inside noise; look for the next one
                continue
            frames.append(candidate)
            del self._buf[: r2p.COMMAND_LEN]
        return frames


class DirectTransport:
    """An in-memory Transport straight into a controller (tests, no pty or socket)."""

    def __init__(self, controller: SpidController) -> None:
        self.url = "direct://emulator"
        self.controller = controller
        self._reader = FrameReader()
        self._out = bytearray()
        self.writes: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.writes.append(bytes(data))
        for frame in self._reader.feed(data):
            self._out += self.controller.handle(frame)

    def read(self, n: int) -> bytes:
        chunk = bytes(self._out[:n])
        del self._out[:n]
        return chunk

    def reset_input(self) -> None:
        self._out.clear()

    def close(self) -> None:
        pass


# --- serving on a pty and on TCP ----------------------------------------------------------


class EmulatorServer:
    """One selector thread serving a controller on a pseudo-terminal and/or TCP."""

    def __init__(self, controller: SpidController) -> None:
        self.controller = controller
        self._sel = selectors.DefaultSelector()
        self._wake_r, self._wake_w = os.pipe()
        self._sel.register(self._wake_r, selectors.EVENT_READ, ("wake", None))
        self._thread: threading.Thread | None = None
        self._running = False
        self._fds_to_close: list[int] = []
        self._sockets: list[socket.socket] = []
        self.pty_path: str | None = None
        self.tcp_address: tuple[str, int] | None = None

    def open_pty(self) -> str:
        """A raw pseudo-terminal; returns the slave path for the client (rotctld -r PATH)."""
        master_fd, slave_fd = os.openpty()
        tty.setraw(slave_fd)  # no echo, no line discipline: bytes pass unchanged
        # Keeping the slave open means a client closing it (rotctl one-shots) does not hang up
        # the master, so the next client finds the controller still there.
        self._fds_to_close += [master_fd, slave_fd]
        os.set_blocking(master_fd, False)
        self._sel.register(master_fd, selectors.EVENT_READ, ("pty", FrameReader()))
        self.pty_path = os.ttyname(slave_fd)
        return self.pty_path

    def open_tcp(self, port: int = 0, bind: str = "127.0.0.1") -> tuple[str, int]:
        try:
            srv = socket.create_server((bind, port), reuse_port=False)
        except OSError as exc:
            raise LeosteerError(
                f"cannot listen on {bind}:{port}: {exc.strerror}; choose another "
                "--tcp port or --bind address"
            ) from None
        srv.setblocking(False)
        self._sockets.append(srv)
        self._sel.register(srv, selectors.EVENT_READ, ("listen", None))
        self.tcp_address = srv.getsockname()[:2]
        return self.tcp_address

    def start(self) -> EmulatorServer:
        self._running = True
        self._thread = threading.Thread(target=self._serve, name="spid-emulator", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._running = False
        os.write(self._wake_w, b"x")
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        for s in self._sockets:
            s.close()
        for fd in (*self._fds_to_close, self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        self._sel.close()

    def __enter__(self) -> EmulatorServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _serve(self) -> None:
        while self._running:
            for key, _ in self._sel.select(timeout=1.0):
                kind, reader = key.data
                if kind == "wake":
                    return
                if kind == "listen":
                    self._accept(key.fileobj)  # type: ignore[arg-type]
                else:
                    self._pump(key.fileobj, kind, reader)  # type: ignore[arg-type]

    def _accept(self, srv: socket.socket) -> None:
        try:
            conn, _ = srv.accept()
        except BlockingIOError:
            return
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sel.register(conn, selectors.EVENT_READ, ("tcp", FrameReader()))

    def _pump(self, obj: int | socket.socket, kind: str, reader: FrameReader) -> None:
        try:
            data = os.read(obj, READ_CHUNK) if kind == "pty" else obj.recv(READ_CHUNK)  # type: ignore[union-attr,arg-type]
        except BlockingIOError:
            return
        except OSError:
            data = b""
        if not data:
            if kind == "tcp":  # the client went away; the pty stays (we hold its slave)
                self._sel.unregister(obj)
                obj.close()  # type: ignore[union-attr]
            return
        for frame in reader.feed(data):
            reply = self.controller.handle(frame)
            if reply:
                self._send(obj, kind, reply)

    @staticmethod
    def _send(obj: int | socket.socket, kind: str, reply: bytes) -> None:
        try:
            if kind == "pty":
                os.write(obj, reply)  # type: ignore[arg-type]
            else:
                obj.sendall(reply)  # type: ignore[union-attr]
        except OSError:
            pass  # the client vanished mid-reply; it will retry or reconnect


# --- configuration and entry point --------------------------------------------------------


@dataclass
class EmulatorConfig:
    rotator: str = "spid-ras"
    variant: r2p.Variant = "rot2prog"
    pty: bool = False
    tcp_port: int | None = None
    bind: str = "127.0.0.1"
    time_scale: float = 1.0
    start_az_deg: float | None = None
    start_el_deg: float | None = None
    pulses_per_degree: int | None = None
    azimuth_mode: AzimuthMode = "shortest"
    stall_after_s: float | None = None
    faults: Faults = field(default_factory=Faults)
    verbose: bool = False


def parse_position(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return float(parts[0]), float(parts[1])
    except ValueError:
        raise LeosteerError(
            f"--start-position {text!r} is not AZ,EL in degrees, e.g. --start-position 0,90"
        ) from None


def build_server(
    config: EmulatorConfig, log: Callable[[str], None] | None = None
) -> EmulatorServer:
    """A started server with the configured endpoints open (the caller closes it)."""
    if not config.pty and config.tcp_port is None:
        raise LeosteerError("the emulator needs somewhere to listen; give --pty and/or --tcp PORT")
    caps = load_rotator(config.rotator)
    rotator = VirtualRotator(
        caps,
        caps.park_az_deg if config.start_az_deg is None else config.start_az_deg,
        caps.park_el_deg if config.start_el_deg is None else config.start_el_deg,
        time_scale=config.time_scale,
        stall_after_s=config.stall_after_s,
    )
    controller = SpidController(
        rotator,
        variant=config.variant,
        pulses_per_degree=config.pulses_per_degree,
        azimuth_mode=config.azimuth_mode,
        faults=config.faults,
        log=log if config.verbose else None,
    )
    server = EmulatorServer(controller)
    try:
        if config.pty:
            server.open_pty()
        if config.tcp_port is not None:
            server.open_tcp(config.tcp_port, config.bind)
    except BaseException:
        server.close()
        raise
    return server.start()


def run_emulator(config: EmulatorConfig, out: TextIO = sys.stdout) -> None:
    """Serve until SIGTERM or SIGINT; prints `pty: PATH` first (flushed), then `tcp: HOST:PORT`."""

    def log(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    server = build_server(config, log)
    done = threading.Event()
    previous = {
        sig: signal.signal(sig, lambda *_: done.set()) for sig in (signal.SIGTERM, signal.SIGINT)
    }
    try:
        if server.pty_path is not None:
            print(f"pty: {server.pty_path}", file=out, flush=True)
        if server.tcp_address is not None:
            host, port = server.tcp_address
            print(f"tcp: {host}:{port}", file=out, flush=True)
        caps = server.controller.rotator.caps
        print(
            f"rotator: {caps.name} ({server.controller.variant}, "
            f"PH=PV={server.controller.ph}, time scale {config.time_scale:g})",
            file=out,
            flush=True,
        )
        while not done.wait(0.5):
            pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        server.close()


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m leosteer.drivers.emulator",
        description="Emulate a SPID Rot2Prog/MD-01 controller and rotator.",
    )
    p.add_argument("--pty", action="store_true", help="serve on a new pseudo-terminal")
    p.add_argument("--tcp", type=int, metavar="PORT", help="serve on TCP (0: any free port)")
    p.add_argument("--bind", default="127.0.0.1")
    p.add_argument("--rotator", default="spid-ras", help="preset name or TOML file")
    p.add_argument("--time-scale", type=float, default=1.0)
    p.add_argument("--variant", choices=r2p.VARIANTS, default="rot2prog")
    p.add_argument("--start-position", metavar="AZ,EL")
    p.add_argument("--pulses-per-degree", type=int, choices=r2p.PULSES_PER_DEGREE)
    p.add_argument("--azimuth-mode", choices=("shortest", "absolute"), default="shortest")
    p.add_argument("--stall-after", type=float, metavar="S", help="axes stop after S sim seconds")
    p.add_argument("--garbage", action="store_true", help="answer junk bytes")
    p.add_argument("--debug-lines", action="store_true", help="MD-01 firmware debug lines")
    p.add_argument("--verbose", action="store_true", help="log commands to stderr")
    return p


def config_from_args(args: argparse.Namespace) -> EmulatorConfig:
    start = parse_position(args.start_position) if args.start_position else (None, None)
    return EmulatorConfig(
        rotator=args.rotator,
        variant=args.variant,
        pty=args.pty,
        tcp_port=args.tcp,
        bind=args.bind,
        time_scale=args.time_scale,
        start_az_deg=start[0],
        start_el_deg=start[1],
        pulses_per_degree=args.pulses_per_degree,
        azimuth_mode=args.azimuth_mode,
        stall_after_s=args.stall_after,
        faults=Faults(garbage=args.garbage, debug_lines=args.debug_lines),
        verbose=args.verbose,
    )


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        run_emulator(config_from_args(args))
    except LeosteerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
