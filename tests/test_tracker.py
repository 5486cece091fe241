"""The tracker against the in-memory emulator: tracking, pre-positioning, stall, lost link, stop."""

from __future__ import annotations

import csv
import threading
from pathlib import Path

import numpy as np
import pytest

from leosteer.drivers.base import LinkError
from leosteer.drivers.emulator import DirectTransport, SpidController, VirtualRotator
from leosteer.drivers.rot2prog import Rot2ProgDriver, encode_stop
from leosteer.drivers.tracker import (
    CSV_COLUMNS,
    Tracker,
    TrackerOptions,
    TrackingError,
    preposition_waypoints,
)
from leosteer.rotator import preset

SPID = preset("spid-ras")
SCALE = 30.0  # schedule and emulator seconds per wall second
T0_S = 1_700_000_000.0  # a POSIX instant for the schedule
LAG_DEG = 3.0  # a 1 deg/s target, 1 s cycles, 1 deg resolution: a few degrees behind at most


def _setup(az=0.0, el=0.0, **kw):
    rotator = VirtualRotator(SPID, az, el, time_scale=SCALE, **kw)
    transport = DirectTransport(SpidController(rotator))
    driver = Rot2ProgDriver(transport, SPID, post_write_s=0.0)
    return driver, transport, rotator


def _ramp(n: int = 61):
    t = T0_S + np.arange(n, dtype=float)
    return t, np.linspace(10.0, 10.0 + n - 1, n), np.linspace(10.0, 40.0, n)


def test_tracks_a_schedule_and_records_csv(tmp_path: Path) -> None:
    driver, transport, rotator = _setup()
    t, az, el = _ramp()
    csv_path = tmp_path / "track.csv"
    result = Tracker(driver, t, az, el, TrackerOptions(time_scale=SCALE, csv_path=csv_path)).run()
    assert result.reason == "end", result.message
    track = [r for r in result.rows if r["event"] == "track"]
    assert len(track) > 10 and result.commands_sent > 10
    for prev, r in zip(track[1:], track[2:], strict=False):
        # Behind by at most the command's last jump (a late cycle on a busy machine skips ahead
        # in the schedule) plus the steady lag.
        for axis in ("az", "el"):
            jump = abs(r[f"cmd_{axis}_deg"] - prev[f"cmd_{axis}_deg"])  # type: ignore[operator]
            assert abs(r[f"antenna_{axis}_deg"] - r[f"cmd_{axis}_deg"]) <= jump + LAG_DEG  # type: ignore[operator]
    assert transport.writes[-1] == encode_stop()  # stopped at the end
    with csv_path.open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == CSV_COLUMNS and len(rows) == len(result.rows) + 1
    assert rows[1][0].endswith("Z")


def test_prepositions_the_long_way_round_in_short_steps() -> None:
    driver, _, rotator = _setup()  # a shortest-way controller at az 0
    t = np.array([T0_S])
    result = Tracker(
        driver, t, np.array([300.0]), np.array([10.0]), TrackerOptions(time_scale=SCALE)
    ).run()
    assert result.reason == "end", result.message
    # Not -60. The run ends (and stops the rotator) once the target is within the tracker's
    # arrival tolerance, two controller resolutions.
    assert rotator.position()[0] == pytest.approx(300.0, abs=2 * SPID.resolution_deg)
    assert preposition_waypoints(0.0, 300.0) == [150.0, 300.0]


def test_a_stalled_rotator_is_detected_and_stopped() -> None:
    driver, transport, _ = _setup(az=10.0, el=10.0, stall_after_s=3.0)
    t, az, el = _ramp()
    result = Tracker(driver, t, az, el, TrackerOptions(time_scale=SCALE, stall_cycles=4)).run()
    assert result.reason == "stall"
    assert "stalled" in result.message
    assert transport.writes[-1] == encode_stop()


def test_a_schedule_outside_the_limits_is_refused_before_anything_moves() -> None:
    driver, transport, _ = _setup()
    t, az, el = _ramp()
    el[5] = 181.0
    with pytest.raises(TrackingError, match="command 5 .* elevation 181"):
        Tracker(driver, t, az, el)
    assert transport.writes == []


def test_dry_run_touches_nothing() -> None:
    t, az, el = _ramp(5)
    result = Tracker(
        None, t, az, el, TrackerOptions(time_scale=SCALE * 10, dry_run=True), caps=SPID
    ).run()
    assert result.reason == "end" and result.rows
    assert all(r["antenna_az_deg"] == "" for r in result.rows)


class FlakyDriver(Rot2ProgDriver):
    """Loses the link on its `fail_at`-th position read."""

    def __init__(self, *args, fail_at: int, **kw) -> None:
        super().__init__(*args, **kw)
        self.reads = 0
        self.fail_at = fail_at

    def get_position(self) -> tuple[float, float]:
        self.reads += 1
        if self.reads >= self.fail_at:
            raise LinkError("the cable was pulled")
        return super().get_position()


def test_reconnects_after_a_lost_link() -> None:
    _, transport, _ = _setup()
    flaky = FlakyDriver(transport, SPID, post_write_s=0.0, fail_at=3)
    spare = Rot2ProgDriver(transport, SPID, post_write_s=0.0)
    t, az, el = _ramp(11)
    result = Tracker(
        flaky, t, az, el, TrackerOptions(time_scale=SCALE), reconnect=lambda: spare
    ).run()
    assert result.reason == "end", result.message


def test_gives_up_when_the_link_stays_lost() -> None:
    _, transport, _ = _setup()
    t, az, el = _ramp(11)

    def reconnect() -> Rot2ProgDriver:
        return FlakyDriver(transport, SPID, post_write_s=0.0, fail_at=1)

    result = Tracker(
        FlakyDriver(transport, SPID, post_write_s=0.0, fail_at=1),
        t,
        az,
        el,
        TrackerOptions(time_scale=SCALE, reconnects=2),
        reconnect=reconnect,
    ).run()
    assert result.reason == "lost" and "cable was pulled" in result.message


def test_a_stop_request_ends_the_run_and_stops_the_rotator() -> None:
    driver, transport, _ = _setup(az=10.0, el=10.0)
    t, _, el = _ramp(601)  # 20 wall seconds if nobody stops it
    az = np.linspace(10.0, 70.0, t.size)
    tracker = Tracker(driver, t, az, el, TrackerOptions(time_scale=SCALE))
    threading.Timer(0.5, tracker.request_stop).start()
    result = tracker.run()
    assert result.reason == "signal"
    assert transport.writes[-1] == encode_stop()
