"""`leosteer compare`: a tracked record against the simulation of the same plan.

The records here are made by the real tracker driving the in-process emulator on a simulated
clock (each frame on the wire costs LINK_LAG_S of it, as 13 bytes at 600 baud do), so a whole
pass takes milliseconds and the timing is the same on every machine. The end-to-end tests with
real processes, a real pseudo-terminal and Hamlib's rotctld are in test_track_e2e.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from leosteer.cli import run
from leosteer.cli_hardware import plan_job, read_record, rebuild_simulation, record_metadata
from leosteer.drivers.emulator import DirectTransport, SpidController, VirtualRotator
from leosteer.drivers.rot2prog import Rot2ProgDriver
from leosteer.drivers.tracker import Tracker, TrackerOptions
from leosteer.passes import find_passes
from leosteer.rotator import RotatorCaps, preset
from leosteer.simulate import Scenario
from leosteer.verify import LOST_TOLERANCE_S, compare

from .conftest import PRAGUE, REF_END_S, REF_START_S

BEAMWIDTH_DEG = 10.0
# A SPID whose azimuth runs at 2 deg/s (a heavy antenna, a low supply voltage): the minute around
# the culmination of the 83 deg reference pass then loses link, so lost seconds are worth comparing.
SLOW_SPID = preset("spid-ras").replace(name="spid-ras-2dps", az_rate_deg_s=2.0, cycle_s=3.0)
HALF_WINDOW_S = 30.0  # the pass is cut to culmination +/- this
LINK_LAG_S = 13 * 10 / 600  # one command frame at 600 baud 8N1: 0.22 s before the controller acts
MIN_SIMULATED_LOST_S = 10.0  # the comparison of lost seconds must compare something
ARRIVAL_TOLERANCE_DEG = 2 * SLOW_SPID.resolution_deg  # the tracker's default pre-position check


class SimClock:
    """Wall time for the tracker and the emulator alike; sleeping advances it."""

    def __init__(self, t0_s: float) -> None:
        self.now_s = t0_s

    def __call__(self) -> float:
        return self.now_s

    def sleep(self, dt_s: float) -> None:
        self.now_s += max(dt_s, 0.0)


class SlowWire(DirectTransport):
    """The in-memory controller, with each written frame taking LINK_LAG_S to arrive."""

    def __init__(self, controller: SpidController, clock: SimClock) -> None:
        super().__init__(controller)
        self.clock = clock

    def write(self, data: bytes) -> None:
        self.clock.sleep(LINK_LAG_S)
        super().write(data)


@pytest.fixture(scope="module")
def culmination(iridium148):
    """The planning inputs of the central minute of reference pass 2 (max elevation 83 deg)."""
    reference = find_passes(iridium148, PRAGUE, REF_START_S, REF_END_S)[1]
    assert reference.max_elevation_deg == pytest.approx(83.3, abs=0.1)
    tca = reference.tca_s
    return iridium148, find_passes(iridium148, PRAGUE, tca - HALF_WINDOW_S, tca + HALF_WINDOW_S)


def _record(tmp_path: Path, culmination, real_caps: RotatorCaps, name: str = "rec.csv") -> Path:
    """Plan with SLOW_SPID, track a rotator that really has `real_caps`, return the record."""
    sat, found = culmination
    job = plan_job(sat, PRAGUE, Scenario(SLOW_SPID, BEAMWIDTH_DEG), found, 1, 0.0, "normal")
    t_s, az, el = job.schedule()
    clock = SimClock(1000.0)
    start = (float(az[0]) - 10.0, float(el[0]) - 5.0)  # a short pre-positioning first
    rotator = VirtualRotator(real_caps, *start, clock=clock)
    driver = Rot2ProgDriver(SlowWire(SpidController(rotator), clock), SLOW_SPID, post_write_s=0.0)
    path = tmp_path / name
    options = TrackerOptions(
        csv_path=path, record_metadata=record_metadata(job, "in-memory emulator", 1.0, True)
    )
    tracker = Tracker(
        driver, t_s, az, el, options, target=job.target, clock=clock, sleep=clock.sleep
    )
    result = tracker.run()
    assert result.reason == "end", result.message
    return path


def _compare(record: Path, tmp_path: Path, *args: str) -> tuple[int, dict]:
    out = tmp_path / "comparison.json"
    code = run(["compare", str(record), "--format", "json", "-o", str(out), *args])
    return code, json.loads(out.read_text())["comparison"]


def test_a_rotator_that_matches_its_preset_agrees(tmp_path: Path, culmination) -> None:
    record = _record(tmp_path, culmination, SLOW_SPID)
    picture = tmp_path / "compare.png"
    code, c = _compare(record, tmp_path, "--plot", str(picture))
    assert code == 0 and c["agrees"], c
    assert c["simulated_lost_s"] >= MIN_SIMULATED_LOST_S
    assert abs(c["recorded_lost_s"] - c["simulated_lost_s"]) <= LOST_TOLERANCE_S
    assert c["command_mismatches"] == 0
    assert picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Far inside one cycle of motion: after the first read (the tracker starts once the rotator
    # is within its arrival tolerance, two resolutions), the reported whole degrees lag by what
    # the axis turns while a set and then a status frame are on the wire.
    meta, rec = read_record(str(record))
    sim, scenario, _ = rebuild_simulation(meta)
    diff_az = np.abs(compare(sim, scenario, rec).diff_az_deg)
    lag_deg = SLOW_SPID.az_rate_deg_s * 2 * LINK_LAG_S
    assert diff_az[0] <= ARRIVAL_TOLERANCE_DEG
    assert np.all(diff_az[1:] <= SLOW_SPID.resolution_deg / 2 + lag_deg)


def test_a_rotator_slower_than_its_preset_is_caught(tmp_path: Path, culmination) -> None:
    worn = SLOW_SPID.replace(az_rate_deg_s=1.5)  # planned at 2 deg/s, turns at 1.5
    code, c = _compare(_record(tmp_path, culmination, worn), tmp_path)
    assert code == 1 and not c["agrees"] and not c["positions_agree"]
    assert c["max_diff_az_deg"] > c["tolerance_az_deg"]
    assert c["recorded_lost_s"] > c["simulated_lost_s"]


def test_comparing_with_another_strategy_flags_its_commands(tmp_path: Path, culmination) -> None:
    record = _record(tmp_path, culmination, SLOW_SPID)
    code, c = _compare(record, tmp_path, "--strategy", "lead")
    assert code == 1 and c["command_mismatches"] > 0


def test_the_record_rebuilds_from_its_own_metadata(tmp_path: Path, culmination) -> None:
    meta, rec = read_record(str(_record(tmp_path, culmination, SLOW_SPID)))
    assert meta["strategy"] == "normal" and meta["rotator"]["az_rate_deg_s"] == 2.0
    assert meta["satellite"]["line1"].startswith("1 43255U")
    span_s = meta["pass"]["los_s"] - meta["pass"]["aos_s"]
    # Reads follow commands, the last of which goes out at LOS.
    assert meta["pass"]["aos_s"] <= rec.t_s[0] and rec.t_s[-1] <= meta["pass"]["los_s"] + 1.0
    assert rec.t_s.size == pytest.approx(span_s / SLOW_SPID.cycle_s, abs=2)  # one read a cycle
    assert np.all(np.isfinite(rec.antenna_az_deg))


def test_a_file_that_is_not_a_record_is_refused(tmp_path: Path, capsys) -> None:
    plain = tmp_path / "plain.csv"
    plain.write_text("time_utc,antenna_az_deg\n")
    assert run(["compare", str(plain)]) == 2
    assert "not a record written by `leosteer track --record`" in capsys.readouterr().err
    assert run(["compare", str(tmp_path / "missing.csv")]) == 2
