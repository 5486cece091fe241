"""Execute a command schedule on a real (or emulated) rotator and record what it did.

The schedule is the planner's output: command instants (POSIX seconds) and joint angles. The
tracker wakes at each command instant (and at least once a cycle), sends the latest command that
is due (only when it changed, as the simulator does), reads the position back and records a CSV
row stamped with the schedule time at which the read began (a SPID samples its encoders when the
status frame arrives, rotctld forwards `p` at once). It stops the rotator when the schedule
ends, on SIGINT/SIGTERM, on a stall and on any error.

Wake-ups are computed from the schedule, not from the previous wake-up, so sleep overshoot does
not accumulate: command k always goes out at its own instant plus that one wake-up's lateness.

Time: with `follow_clock=True` the schedule runs on the real clock (a live pass: commands at
their own instants). Otherwise it starts as soon as the rotator is pre-positioned and runs
`time_scale` schedule seconds per wall second (a replay against the emulator).

Pre-positioning moves in steps shorter than half a turn, because a SPID controller takes the
shortest way to an azimuth: one jump from az 0 to az 300 would end at -60.
"""

from __future__ import annotations

import csv
import json
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Literal

import numpy as np

from ..antenna import joint_to_sky, off_boresight_deg
from ..errors import LeosteerError
from ..rotator import RotatorCaps
from .base import LinkError, RotatorDriver, check_limits

try:
    import termios

    _OS_ERRORS: tuple[type[Exception], ...] = (OSError, termios.error)
except ImportError:  # not POSIX: pyserial raises OSError subclasses only
    _OS_ERRORS = (OSError,)

# What closing or stopping a dead link may raise; neither may hide the error that ended the run.
_CLEANUP_ERRORS: tuple[type[Exception], ...] = (*_OS_ERRORS, LeosteerError)
EndReason = Literal["end", "signal", "stall", "lost", "error"]
PREPOSITION_STEP_DEG = 170.0  # < 180: the controller's shortest way is then our way
RECORD_PREFIX = "# leosteer-track "  # first line of a record: this, then the metadata as JSON
CSV_COLUMNS = [
    "time_utc",
    "wall_s",
    "target_az_deg",
    "target_el_deg",
    "cmd_az_deg",
    "cmd_el_deg",
    "antenna_az_deg",
    "antenna_el_deg",
    "error_deg",
    "sent",
    "event",
]
# Sky direction (az, el) of the target at a schedule instant, for the record's target columns.
TargetFn = Callable[[float], tuple[float, float]]


class TrackingError(LeosteerError):
    """The schedule cannot be executed (raised before anything moves)."""


class _Abort(LeosteerError):
    def __init__(self, reason: EndReason, message: str) -> None:
        super().__init__(message)
        self.reason: EndReason = reason


@dataclass
class TrackerOptions:
    time_scale: float = 1.0  # schedule seconds per wall second (replays only)
    follow_clock: bool = False  # True: commands at their own POSIX instants (live passes)
    cycle_s: float | None = None  # longest gap between reads; default: the controller cycle
    preposition: bool = True
    preposition_timeout_s: float = 300.0  # wall seconds; the slowest rotators need ~3 min
    stall_cycles: int = 5  # commanded but not moving for this many cycles (of cycle_s): a stall
    arrive_tolerance_deg: float | None = None  # default: two controller resolutions
    reconnects: int = 3
    reconnect_delay_s: float = 0.5  # wall; times the attempt number (0.5, 1, 1.5 s)
    dry_run: bool = False  # record what would be sent; never touch the rotator
    csv_path: Path | None = None
    record_metadata: dict[str, object] | None = None  # written as the record's first line


@dataclass
class TrackResult:
    reason: EndReason
    commands_sent: int = 0
    rows: list[dict[str, object]] = field(default_factory=list)
    message: str = ""
    stopped: bool = False  # the controller acknowledged the final stop


class Tracker:
    def __init__(
        self,
        driver: RotatorDriver | None,
        cmd_t_s: np.ndarray,
        cmd_az_deg: np.ndarray,
        cmd_el_deg: np.ndarray,
        options: TrackerOptions | None = None,
        *,
        reconnect: Callable[[], RotatorDriver] | None = None,
        caps: RotatorCaps | None = None,  # needed when driver is None (a dry run)
        target: TargetFn | None = None,  # fills the record's target and error columns
        clock: Callable[[], float] = time.time,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.driver = driver
        if caps is None and driver is None:
            raise TrackingError("a dry run without a driver needs the rotator caps")
        self.caps: RotatorCaps = caps if caps is not None else driver.caps  # type: ignore[union-attr]
        self.t_s = np.asarray(cmd_t_s, dtype=np.float64)
        self.az_deg = np.asarray(cmd_az_deg, dtype=np.float64)
        self.el_deg = np.asarray(cmd_el_deg, dtype=np.float64)
        self.opt = options or TrackerOptions()
        self.reconnect = reconnect
        self.target = target
        self._wall0 = 0.0  # wall clock at the first command of a replay
        self.clock = clock
        self.sleep = sleep
        self._stop_requested = threading.Event()
        self._validate()

    # -- checks before anything moves --

    def _validate(self) -> None:
        n = self.t_s.size
        if n == 0 or self.az_deg.size != n or self.el_deg.size != n:
            raise TrackingError(
                f"the schedule needs equal, non-empty arrays of times and angles "
                f"(got {n}, {self.az_deg.size}, {self.el_deg.size})"
            )
        if np.any(np.diff(self.t_s) < 0.0):
            raise TrackingError("the schedule's command times are not sorted; re-plan the pass")
        for i in range(n):
            try:
                check_limits(self.caps, float(self.az_deg[i]), float(self.el_deg[i]))
            except LeosteerError as exc:
                raise TrackingError(f"schedule command {i} at {_iso(self.t_s[i])}: {exc}") from None
        if self.driver is None and not self.opt.dry_run:
            raise TrackingError("no rotator driver given; connect one or use --dry-run")
        if not (self.opt.time_scale > 0.0 and math.isfinite(self.opt.time_scale)):
            raise TrackingError(f"time scale {self.opt.time_scale!r} must be positive")

    @property
    def cycle_s(self) -> float:
        return self.opt.cycle_s or self.caps.cycle_s

    @property
    def tolerance_deg(self) -> float:
        return self.opt.arrive_tolerance_deg or 2.0 * self.caps.resolution_deg

    def request_stop(self) -> None:
        self._stop_requested.set()

    # -- running --

    def run(self) -> TrackResult:
        """Track to the end, a signal, a stall or an error; the rotator is stopped in every case.

        Returns why it ended (`reason`, with a user-fit `message` unless it ended normally).
        """
        result = TrackResult("end")
        writer = _CsvLog(self.opt.csv_path, self.opt.record_metadata, self.target)
        try:
            with self._signals():
                self._run(result, writer)
        except _Abort as exc:
            result.reason, result.message = exc.reason, str(exc)
        except LinkError as exc:
            result.reason, result.message = "lost", f"lost the rotator: {exc}"
        except LeosteerError as exc:
            result.reason, result.message = "error", str(exc)
        finally:
            self._halt(result, writer)
            writer.close()
        return result

    def _run(self, result: TrackResult, writer: _CsvLog) -> None:
        if self.opt.preposition:
            self._preposition(float(self.az_deg[0]), float(self.el_deg[0]), result, writer)
        self._wall0 = self.clock()
        last_i = -1
        stall = _StallWatch()
        while not self._stop_requested.is_set():
            sched = self._sched_now()
            i = int(np.searchsorted(self.t_s, sched, side="right")) - 1
            sent = False
            if i >= 0 and i != last_i:
                cmd = (float(self.az_deg[i]), float(self.el_deg[i]))
                if last_i < 0 or cmd != (self.az_deg[last_i], self.el_deg[last_i]):
                    self._set(*cmd)
                    result.commands_sent += 1
                    sent = True
                last_i = i
            cmd_now = (float(self.az_deg[max(i, 0)]), float(self.el_deg[max(i, 0)]))
            read_at = self._sched_now()
            pos = self._read()
            event = "track" if i >= 0 else "wait"
            writer.row(result, read_at, self.clock() - self._wall0, cmd_now, pos, sent, event)
            self._check_stall(stall, read_at, pos, cmd_now)
            if i == self.t_s.size - 1:
                break  # the last command went out (however late the wake-up) and was read
            self._sleep_until(self._wall_at(self._next_wake(i, sched)))
        if self._stop_requested.is_set():
            result.reason = "signal"

    def _sched_now(self) -> float:
        """The schedule instant now: the clock itself, or a scaled replay from the first command."""
        wall = self.clock()
        if self.opt.follow_clock:
            return wall
        return float(self.t_s[0]) + (wall - self._wall0) * self.opt.time_scale

    def _wall_at(self, sched_s: float) -> float:
        if self.opt.follow_clock:
            return sched_s
        return self._wall0 + (sched_s - float(self.t_s[0])) / self.opt.time_scale

    def _next_wake(self, i: int, sched_s: float) -> float:
        """The next command instant, or one cycle on when commands are further apart."""
        upcoming = float(self.t_s[i + 1]) if i + 1 < self.t_s.size else math.inf
        return min(upcoming, sched_s + self.cycle_s)

    def _check_stall(
        self, watch: _StallWatch, sched_s: float, pos: tuple[float, float] | None, cmd
    ) -> None:
        still_s = watch.still_s(sched_s, pos, cmd, self.tolerance_deg, self.caps.resolution_deg)
        if pos is not None and still_s >= self.opt.stall_cycles * self.cycle_s:
            raise _Abort(
                "stall",
                f"the rotator stalled: commanded {cmd[0]:g}, {cmd[1]:g} deg but it stayed at "
                f"{pos[0]:g}, {pos[1]:g} deg for {still_s:.1f} s; check the motors, the end "
                "stops and the controller's limits",
            )

    def _preposition(self, az: float, el: float, result: TrackResult, writer: _CsvLog) -> None:
        if self.opt.dry_run:
            writer.row(result, self.t_s[0], 0.0, (az, el), None, True, "preposition")
            return
        here = self._read()
        assert here is not None
        wall0 = self.clock()
        deadline = wall0 + self.opt.preposition_timeout_s
        stall = _StallWatch()
        for waypoint in preposition_waypoints(here[0], az):
            self._set(waypoint, el)
            result.commands_sent += 1
            while True:
                pos = self._read()
                wall_s = self.clock() - wall0
                # A live pass pre-positions before AOS, on the clock; a replay at its first instant.
                stamp = self.clock() if self.opt.follow_clock else self.t_s[0]
                writer.row(result, stamp, wall_s, (waypoint, el), pos, False, "preposition")
                assert pos is not None
                # Stall time on the schedule's scale, as in tracking (a replay runs faster).
                self._check_stall(stall, wall_s * self.opt.time_scale, pos, (waypoint, el))
                if max(abs(pos[0] - waypoint), abs(pos[1] - el)) <= self.tolerance_deg:
                    break
                if self._stop_requested.is_set():
                    return
                if self.clock() > deadline:
                    raise _Abort(
                        "error",
                        f"pre-positioning to {waypoint:g}, {el:g} deg did not finish in "
                        f"{self.opt.preposition_timeout_s:g} s (at {pos[0]:g}, {pos[1]:g}); "
                        "check the rotator, or raise the pre-position timeout",
                    )
                self.sleep(min(self.cycle_s / self.opt.time_scale, 0.5))

    def _set(self, az_deg: float, el_deg: float) -> None:
        check_limits(self.caps, az_deg, el_deg)  # never outside the limits, whatever the driver
        self._call(lambda d: d.set_position(az_deg, el_deg))

    def _read(self) -> tuple[float, float] | None:
        if self.opt.dry_run:
            return None
        return self._call(lambda d: d.get_position())

    def _call(self, action: Callable[[RotatorDriver], object]):
        """Run a driver call; on a lost link reconnect (bounded, with a pause) and try again.

        A raw OS error from a driver (a pseudo-terminal whose other end died raises termios.error
        from tcflush) means the same thing as a LinkError: the port is gone.
        """
        if self.opt.dry_run:
            return None
        error: LinkError | None = None
        for attempt in range(self.opt.reconnects + 1):
            if attempt:
                if self.reconnect is None:
                    break
                self.sleep(self.opt.reconnect_delay_s * attempt)  # a USB adapter re-enumerating
                try:
                    self._replace_driver()
                except LinkError as exc:
                    error = exc
                    continue
            try:
                return action(self.driver)  # type: ignore[arg-type]
            except LinkError as exc:
                error = exc
            except _OS_ERRORS as exc:
                error = LinkError(f"the rotator port failed: {exc}")
        assert error is not None
        if self.reconnect is None:
            raise error
        raise LinkError(f"{error}; gave up after {self.opt.reconnects} reconnects")

    def _replace_driver(self) -> None:
        assert self.reconnect is not None
        old, self.driver = self.driver, None  # a failed reconnect leaves no stale driver
        if old is not None:
            try:
                old.close()
            except _CLEANUP_ERRORS:
                pass
        self.driver = self.reconnect()

    def _halt(self, result: TrackResult, writer: _CsvLog) -> None:
        """Stop the rotator whatever happened; a failing stop must not hide the first error."""
        if self.opt.dry_run or self.driver is None:
            return
        try:
            pos = self.driver.stop()
        except _CLEANUP_ERRORS:
            return
        result.stopped = True
        writer.row(result, math.nan, math.nan, (math.nan, math.nan), pos, False, result.reason)

    def _sleep_until(self, wall: float) -> None:
        delay = wall - self.clock()
        if delay <= 0.0:
            return
        if self.sleep is time.sleep:
            self._stop_requested.wait(delay)  # a stop request cuts the wait short
        else:
            self.sleep(delay)

    @contextmanager
    def _signals(self) -> Iterator[None]:
        if threading.current_thread() is not threading.main_thread():
            yield  # signals only reach the main thread; callers use request_stop()
            return
        handlers = {
            s: signal.signal(s, lambda *_: self.request_stop())
            for s in (signal.SIGINT, signal.SIGTERM)
        }
        try:
            yield
        finally:
            for s, h in handlers.items():
                signal.signal(s, h)


def preposition_waypoints(here_az_deg: float, target_az_deg: float) -> list[float]:
    """Azimuths to visit so each move is shorter than half a turn (the shortest way is ours)."""
    span = target_az_deg - here_az_deg
    steps = max(1, math.ceil(abs(span) / PREPOSITION_STEP_DEG))
    return [here_az_deg + span * k / steps for k in range(1, steps + 1)]


def _iso(t_s: float) -> str:
    if not math.isfinite(t_s):
        return ""
    return (
        datetime.fromtimestamp(t_s, UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")
    )


class _StallWatch:
    """How long the rotator has been off its command without moving (schedule seconds)."""

    def __init__(self) -> None:
        self.anchor: tuple[float, float] | None = None
        self.since_s = 0.0

    def still_s(
        self, sched_s: float, pos, cmd, tolerance_deg: float, resolution_deg: float
    ) -> float:
        if pos is None:
            self.anchor = None
            return 0.0
        off = max(abs(pos[0] - cmd[0]), abs(pos[1] - cmd[1]))
        moved = (
            math.inf
            if self.anchor is None
            else max(abs(pos[0] - self.anchor[0]), abs(pos[1] - self.anchor[1]))
        )
        if off <= tolerance_deg or moved >= 0.5 * resolution_deg:
            self.anchor, self.since_s = pos, sched_s  # arrived, or still on its way
            return 0.0
        return sched_s - self.since_s


class _CsvLog:
    def __init__(
        self,
        path: Path | None,
        metadata: dict[str, object] | None = None,
        target: TargetFn | None = None,
    ) -> None:
        self._file = open(path, "w", newline="", encoding="utf-8") if path else None
        self._csv = csv.writer(self._file) if self._file else None
        self._target = target
        if self._file and metadata is not None:
            self._file.write(RECORD_PREFIX + json.dumps(metadata, separators=(",", ":")) + "\n")
        if self._csv:
            self._csv.writerow(CSV_COLUMNS)

    def row(
        self, result: TrackResult, sched_s: float, wall_s: float, cmd, pos, sent: bool, event: str
    ) -> None:
        t_az, t_el = self._sky(sched_s)
        error = math.nan
        if pos is not None and math.isfinite(t_az):
            a_az, a_el = joint_to_sky(pos[0], pos[1])
            error = float(off_boresight_deg(t_az, t_el, a_az, a_el))
        rec: dict[str, object] = {
            "time_utc": _iso(sched_s),
            "wall_s": round(wall_s, 3),
            "target_az_deg": _num(t_az),
            "target_el_deg": _num(t_el),
            "cmd_az_deg": cmd[0],
            "cmd_el_deg": cmd[1],
            "antenna_az_deg": "" if pos is None else pos[0],
            "antenna_el_deg": "" if pos is None else pos[1],
            "error_deg": _num(error),
            "sent": int(sent),
            "event": event,
        }
        result.rows.append(rec)
        if self._csv:
            self._csv.writerow(rec.values())
            self._file.flush()  # type: ignore[union-attr]  # a killed run keeps what it did

    def _sky(self, sched_s: float) -> tuple[float, float]:
        if self._target is None or not math.isfinite(sched_s):
            return math.nan, math.nan
        return self._target(sched_s)

    def close(self) -> None:
        if self._file:
            self._file.close()


def _num(value: float) -> object:
    return round(float(value), 4) if math.isfinite(value) else ""
