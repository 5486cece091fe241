"""Execute a command schedule on a real (or emulated) rotator and record what it did.

The schedule is the planner's output: command instants (POSIX seconds) and joint angles. Each
controller cycle the tracker sends the latest command that is due (only when it changed, as the
simulator does), reads the position back and records a CSV row. It stops the rotator when the
schedule ends, on SIGINT/SIGTERM, on a stall and on any error.

Time: with `follow_clock=True` the schedule runs on the real clock (a live pass: commands at
their own instants). Otherwise it starts as soon as the rotator is pre-positioned and runs
`time_scale` schedule seconds per wall second (a replay against the emulator).

Pre-positioning moves in steps shorter than half a turn, because a SPID controller takes the
shortest way to an azimuth: one jump from az 0 to az 300 would end at -60.
"""

from __future__ import annotations

import csv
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

from ..errors import LeosteerError
from ..rotator import RotatorCaps
from .base import LinkError, RotatorDriver, check_limits

EndReason = Literal["end", "signal", "stall", "lost", "error"]
PREPOSITION_STEP_DEG = 170.0  # < 180: the controller's shortest way is then our way
CSV_COLUMNS = [
    "time_utc",
    "wall_s",
    "cmd_az_deg",
    "cmd_el_deg",
    "antenna_az_deg",
    "antenna_el_deg",
    "sent",
    "event",
]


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
    cycle_s: float | None = None  # default: the caps' controller cycle
    preposition: bool = True
    preposition_timeout_s: float = 300.0  # wall seconds; the slowest rotators need ~3 min
    stall_cycles: int = 5  # commanded but not moving for this many cycles: a stall
    arrive_tolerance_deg: float | None = None  # default: two controller resolutions
    reconnects: int = 3
    dry_run: bool = False  # record what would be sent; never touch the rotator
    csv_path: Path | None = None


@dataclass
class TrackResult:
    reason: EndReason
    commands_sent: int = 0
    rows: list[dict[str, object]] = field(default_factory=list)
    message: str = ""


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
        writer = _CsvLog(self.opt.csv_path)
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
        wall0 = self.clock()
        sched0 = self.t_s[0]
        last_i = -1
        still = 0
        prev_pos: tuple[float, float] | None = None
        while not self._stop_requested.is_set():
            wall = self.clock()
            sched = wall if self.opt.follow_clock else sched0 + (wall - wall0) * self.opt.time_scale
            if sched > self.t_s[-1]:
                break
            i = int(np.searchsorted(self.t_s, sched, side="right")) - 1
            sent = False
            if i >= 0 and i != last_i:
                cmd = (float(self.az_deg[i]), float(self.el_deg[i]))
                if last_i < 0 or cmd != (self.az_deg[last_i], self.el_deg[last_i]):
                    self._set(*cmd)
                    result.commands_sent += 1
                    sent = True
                last_i = i
            pos = self._read()
            cmd_now = (self.az_deg[max(i, 0)], self.el_deg[max(i, 0)])
            still = self._stall_count(still, prev_pos, pos, cmd_now)
            prev_pos = pos
            writer.row(result, sched, wall - wall0, cmd_now, pos, sent, "track")
            if still >= self.opt.stall_cycles and pos is not None:
                raise _Abort(
                    "stall",
                    f"the rotator stalled: commanded {cmd_now[0]:g}, {cmd_now[1]:g} deg but it "
                    f"stayed at {pos[0]:g}, {pos[1]:g} deg for {still} cycles; check the motors, "
                    "the end stops and the controller's limits",
                )
            scale = 1.0 if self.opt.follow_clock else self.opt.time_scale
            self._sleep_until(wall + self.cycle_s / scale)
        if self._stop_requested.is_set():
            result.reason = "signal"

    def _stall_count(self, still: int, prev, pos, cmd) -> int:
        if self.opt.dry_run or prev is None or pos is None:
            return 0
        off = max(abs(pos[0] - cmd[0]), abs(pos[1] - cmd[1]))
        moved = max(abs(pos[0] - prev[0]), abs(pos[1] - prev[1]))
        if off > self.tolerance_deg and moved < 0.5 * self.caps.resolution_deg:
            return still + 1
        return 0

    def _preposition(self, az: float, el: float, result: TrackResult, writer: _CsvLog) -> None:
        if self.opt.dry_run:
            writer.row(result, self.t_s[0], 0.0, (az, el), None, True, "preposition")
            return
        here = self._read()
        assert here is not None
        deadline = self.clock() + self.opt.preposition_timeout_s
        for waypoint in preposition_waypoints(here[0], az):
            self._set(waypoint, el)
            result.commands_sent += 1
            while True:
                pos = self._read()
                writer.row(result, self.t_s[0], 0.0, (waypoint, el), pos, False, "preposition")
                assert pos is not None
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
        """Run a driver call; on a lost link reconnect (bounded) and try it again."""
        if self.opt.dry_run:
            return None
        for attempt in range(self.opt.reconnects + 1):
            try:
                return action(self.driver)  # type: ignore[arg-type]
            except LinkError:
                if self.reconnect is None or attempt == self.opt.reconnects:
                    raise
                self._replace_driver()
        return None

    def _replace_driver(self) -> None:
        assert self.reconnect is not None
        if self.driver is not None:
            try:
                self.driver.close()
            except (OSError, LeosteerError):
                pass
        self.driver = self.reconnect()

    def _halt(self, result: TrackResult, writer: _CsvLog) -> None:
        """Stop the rotator whatever happened; a failing stop must not hide the first error."""
        if self.opt.dry_run or self.driver is None:
            return
        try:
            pos = self.driver.stop()
        except (OSError, LeosteerError):
            return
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


class _CsvLog:
    def __init__(self, path: Path | None) -> None:
        self._file = open(path, "w", newline="", encoding="utf-8") if path else None
        self._csv = csv.writer(self._file) if self._file else None
        if self._csv:
            self._csv.writerow(CSV_COLUMNS)

    def row(
        self, result: TrackResult, sched_s: float, wall_s: float, cmd, pos, sent: bool, event: str
    ) -> None:
        rec: dict[str, object] = {
            "time_utc": _iso(sched_s),
            "wall_s": round(wall_s, 3),
            "cmd_az_deg": cmd[0],
            "cmd_el_deg": cmd[1],
            "antenna_az_deg": "" if pos is None else pos[0],
            "antenna_el_deg": "" if pos is None else pos[1],
            "sent": int(sent),
            "event": event,
        }
        result.rows.append(rec)
        if self._csv:
            self._csv.writerow(rec.values())
            self._file.flush()  # type: ignore[union-attr]  # a killed run keeps what it did

    def close(self) -> None:
        if self._file:
            self._file.close()
