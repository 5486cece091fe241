"""End to end: plan a pass, track it on an emulator process, compare the record with the plan.

Real peers only: the emulator is its own process on a real pseudo-terminal, `leosteer track` its
own process, and one run goes through Hamlib's real `rotctld -m 901`. Every process is ended in a
finally, whatever the test did.

The pass is the minute around culmination of reference pass 2 (IRIDIUM 148 over Prague, 83 deg)
on a SPID whose azimuth turns at 2 deg/s, so the rotator falls behind and link is lost: the lost
seconds compared are not zero.

Time scale and cycle, honestly: each controller cycle costs a fixed wall time on the link, and
the emulated rotator moves `scale` times faster, so a cycle must last more wall time than the
link needs. Through rotctld a cycle is a `P` (Hamlib reads the pulses per degree with a status
first, then sends the set, waiting 300 ms after each write) and a `p` (a status, 300 ms): about
0.9 s. Natively it is a set (our driver waits 300 ms after it, as Hamlib does) and a status (a
few ms on a pty). With a 3 s cycle, rotctld at 2.5x gets 1.2 s per cycle and the native driver
at 6x gets 0.5 s. A command then reaches the controller well within its cycle, which is what
the position tolerance below (resolution plus one cycle of motion) assumes.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import select
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from leosteer.cli import run
from leosteer.cli_hardware import plan_job
from leosteer.drivers.emulator import DirectTransport, SpidController, VirtualRotator
from leosteer.drivers.rot2prog import CMD_K, K_SET, Rot2ProgDriver
from leosteer.drivers.tracker import RECORD_PREFIX, Tracker, TrackerOptions, TrackingError
from leosteer.errors import RotatorError
from leosteer.passes import find_passes
from leosteer.rotator import load_rotator, preset
from leosteer.simulate import Scenario
from leosteer.timescale import format_utc_ms

from .conftest import PRAGUE, REF_END_S, REF_START_S, TLE_DIR
from .test_hamlib_peer import _stop, rotctld

ROTATOR_TOML = 'base = "spid-ras"\nname = "spid-ras-2dps"\naz_rate_deg_s = 2.0\n'
CYCLE_S = 3.0  # controller cycle (simulated s): commands and reads
ROTCTLD_ROUND_TRIP_S = 0.9  # wall s per cycle through rotctld -m 901 (see the docstring)
NATIVE_ROUND_TRIP_S = 0.3  # wall s per cycle with our Rot2Prog driver on a pty
ROTCTLD_SCALE = 2.5  # 1.2 wall s per cycle
NATIVE_SCALE = 6.0  # 0.5 wall s per cycle
HALF_WINDOW_S = 30.0  # the pass: culmination +/- this
BEAMWIDTH_DEG = 10.0
LOST_SECONDS_TOLERANCE_S = 2.0  # recorded lost seconds within this of the simulation's
MIN_SIMULATED_LOST_S = 10.0  # so the lost seconds compared are not 0 against 0
START_OFFSET_DEG = (-10.0, -5.0)  # the emulator starts this far from AOS: a short pre-position
START_TIMEOUT_S = 60.0  # a Python process importing numpy and numba on a busy 2-core machine
TRACK_TIMEOUT_S = 120.0  # one tracked minute at 2.5x is 24 s plus start-up
ROWS_BEFORE_SIGTERM = 3

assert CYCLE_S / ROTCTLD_SCALE > ROTCTLD_ROUND_TRIP_S  # the honesty condition above
assert CYCLE_S / NATIVE_SCALE > NATIVE_ROUND_TRIP_S


def _hamlib_missing() -> str | None:
    missing = [tool for tool in ("rotctld",) if shutil.which(tool) is None]
    return f"{', '.join(missing)} not found: install Debian's libhamlib-utils" if missing else None


def _require_hamlib() -> None:
    why = _hamlib_missing()
    if why is None:
        return
    if os.environ.get("LEOSTEER_ALLOW_NO_HAMLIB") == "1":
        pytest.skip(why)
    pytest.fail(why + " (or set LEOSTEER_ALLOW_NO_HAMLIB=1 to skip these tests)")


class Pass:
    """The tracked window and everything needed to start an emulator near its first command."""

    def __init__(self, sat, rotator_file: Path) -> None:
        reference = find_passes(sat, PRAGUE, REF_START_S, REF_END_S)[1]
        assert reference.max_elevation_deg == pytest.approx(83.3, abs=0.1)
        self.start_s = reference.tca_s - HALF_WINDOW_S
        self.end_s = reference.tca_s + HALF_WINDOW_S
        self.rotator_file = rotator_file
        self.caps = load_rotator(str(rotator_file)).replace(cycle_s=CYCLE_S)
        found = find_passes(sat, PRAGUE, self.start_s, self.end_s)
        job = plan_job(sat, PRAGUE, Scenario(self.caps, BEAMWIDTH_DEG), found, 1, 0.0, "normal")
        _, az, el = job.schedule()
        self.emulator_start = f"{az[0] + START_OFFSET_DEG[0]:g},{el[0] + START_OFFSET_DEG[1]:g}"

    def track_args(self, record: Path, scale: float, *link: str, strategy: str = "normal"):
        station = f"{PRAGUE.latitude_deg},{PRAGUE.longitude_deg},{PRAGUE.altitude_m}"
        return [
            "track", "-s", "IRIDIUM 148", "--tle", str(TLE_DIR / "targets_2023-085.tle"),
            "--station", station, "--start", format_utc_ms(self.start_s),
            "--end", format_utc_ms(self.end_s), "--rotator", str(self.rotator_file),
            "--cycle", str(CYCLE_S), "--beamwidth", str(BEAMWIDTH_DEG), "--strategy", strategy,
            "--start-now", "--time-scale", str(scale), "--record", str(record), *link,
        ]  # fmt: skip


@pytest.fixture(scope="module")
def culmination(iridium148, tmp_path_factory) -> Pass:
    toml = tmp_path_factory.mktemp("rotator") / "spid-2dps.toml"
    toml.write_text(ROTATOR_TOML)
    return Pass(iridium148, toml)


@contextlib.contextmanager
def emulator(
    log: Path, p: Pass, scale: float, *args: str
) -> Iterator[tuple[str, subprocess.Popen]]:
    """An emulator process of the pass's rotator on a pty; its stderr (--verbose) goes to log."""
    cmd = [
        sys.executable, "-m", "leosteer.drivers.emulator", "--pty", "--rotator",
        str(p.rotator_file), "--time-scale", str(scale), "--start-position", p.emulator_start,
        *args,
    ]  # fmt: skip
    with log.open("w") as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], START_TIMEOUT_S)
        line = proc.stdout.readline() if ready else ""  # type: ignore[union-attr]
        assert line.startswith("pty: "), f"emulator said {line!r}: {log.read_text()!r}"
        yield line.split(": ", 1)[1].strip(), proc
    finally:
        _stop(proc)


def _leosteer(args: list[str], log: Path) -> subprocess.Popen:
    with log.open("w") as err:
        return subprocess.Popen(
            [sys.executable, "-m", "leosteer", *args], stdout=subprocess.DEVNULL, stderr=err
        )


def _wait(proc: subprocess.Popen, timeout_s: float = TRACK_TIMEOUT_S) -> int:
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise


def _compare(record: Path) -> tuple[int, dict]:
    out = record.with_suffix(".json")
    code = run(["compare", str(record), "--format", "json", "-o", str(out)])
    return code, json.loads(out.read_text())["comparison"]


def _rows(record: Path) -> tuple[dict, list[dict[str, str]]]:
    first, _, body = record.read_text().partition("\n")
    assert first.startswith(RECORD_PREFIX)
    return json.loads(first[len(RECORD_PREFIX) :]), list(csv.DictReader(body.splitlines()))


@pytest.fixture(scope="module")
def tracked(culmination: Pass, tmp_path_factory) -> dict[str, tuple[int, Path, str]]:
    """Both tracks at once (each mostly waits on its link): natively and through rotctld."""
    tmp = tmp_path_factory.mktemp("tracked")
    links = ["native"] + ([] if _hamlib_missing() else ["rotctld"])
    runs: dict[str, tuple[subprocess.Popen, Path, Path]] = {}
    with contextlib.ExitStack() as stack:
        native_pty, _ = stack.enter_context(
            emulator(tmp / "emu-native.log", culmination, NATIVE_SCALE, "--verbose")
        )
        if "rotctld" in links:
            ham_pty, _ = stack.enter_context(
                emulator(tmp / "emu-rotctld.log", culmination, ROTCTLD_SCALE)
            )
            port = stack.enter_context(rotctld("-m", "901", "-r", ham_pty, "-s", "600"))
        try:
            for link in links:
                record = tmp / f"{link}.csv"
                if link == "native":  # and parks afterwards: free while rotctld's run goes on
                    args = culmination.track_args(
                        record, NATIVE_SCALE, "--device", native_pty, "--park"
                    )
                else:  # the default strategy (auto: the recommended one) this time
                    args = culmination.track_args(
                        record, ROTCTLD_SCALE, "--rotctld", f"127.0.0.1:{port}", strategy="auto"
                    )
                runs[link] = (_leosteer(args, tmp / f"{link}.err"), record, tmp / f"{link}.err")
            return {k: (_wait(proc), rec, err.read_text()) for k, (proc, rec, err) in runs.items()}
        finally:
            for proc, _, _ in runs.values():
                _stop(proc)


def _check_agreement(code: int, record: Path, stderr: str, caps) -> dict:
    assert code == 0, stderr
    meta, rows = _rows(record)
    assert meta["rotator"]["az_rate_deg_s"] == caps.az_rate_deg_s
    assert rows[-1]["event"] == "end"  # stopped at the end, and the stop was acknowledged
    code, c = _compare(record)
    assert c["simulated_lost_s"] >= MIN_SIMULATED_LOST_S, c
    assert abs(c["recorded_lost_s"] - c["simulated_lost_s"]) <= LOST_SECONDS_TOLERANCE_S, c
    assert c["max_diff_az_deg"] <= caps.resolution_deg + caps.az_rate_deg_s * CYCLE_S, c
    assert c["max_diff_el_deg"] <= caps.resolution_deg + caps.el_rate_deg_s * CYCLE_S, c
    assert c["command_mismatches"] == 0 and c["reads"] >= 2 * HALF_WINDOW_S / CYCLE_S - 1, c
    assert code == 0
    return c


@pytest.mark.hamlib
def test_track_through_rotctld_agrees_with_the_simulation(tracked, culmination) -> None:
    _require_hamlib()
    code, record, stderr = tracked["rotctld"]
    c = _check_agreement(code, record, stderr, culmination.caps)
    assert _rows(record)[0]["link"].startswith("rotctld 127.0.0.1:")
    print("rotctld:", c)  # shown with -s: the measured differences


def test_track_natively_over_the_pty_agrees_with_the_simulation(tracked, culmination) -> None:
    code, record, stderr = tracked["native"]
    c = _check_agreement(code, record, stderr, culmination.caps)
    print("native:", c)
    # --park: the controller's own log ends with the park position (reached in steps under half
    # a turn, or this shortest-way controller would have gone to 360) and a stop.
    log = (record.parent / "emu-native.log").read_text().splitlines()
    caps = culmination.caps
    assert log[-2].endswith(f"-> target ({caps.park_az_deg}, {caps.park_el_deg})"), log[-3:]
    assert log[-1].endswith("stop")


# --- faults ---------------------------------------------------------------------------------


def test_killed_emulator_stops_the_track_and_keeps_the_record(
    culmination: Pass, tmp_path: Path, capsys
) -> None:
    record = tmp_path / "killed.csv"
    with emulator(tmp_path / "emu.log", culmination, NATIVE_SCALE) as (pty, proc):
        args = culmination.track_args(record, NATIVE_SCALE, "--device", pty)
        killer = threading.Thread(target=_kill_when_tracking, args=(proc, record), daemon=True)
        killer.start()
        code = run(args)
        killer.join(timeout=1.0)
    err = capsys.readouterr().err
    assert code == 1
    assert "error: lost the rotator" in err and "gave up after 3 reconnects" in err
    assert f"the record so far is in {record}" in " ".join(err.split())
    meta, rows = _rows(record)
    assert meta["strategy"] == "normal"
    assert sum(r["event"] == "track" for r in rows) >= ROWS_BEFORE_SIGTERM
    assert rows[-1]["event"] == "track"  # no acknowledged stop: the link was gone


def _kill_when_tracking(proc: subprocess.Popen, record: Path) -> None:
    _wait_for_rows(record, ROWS_BEFORE_SIGTERM)
    proc.kill()


def _wait_for_rows(record: Path, n: int) -> None:
    end = time.monotonic() + TRACK_TIMEOUT_S
    while time.monotonic() < end:
        if record.exists() and record.read_text().count(",track") >= n:
            return
        time.sleep(0.05)
    raise AssertionError(f"{record} never had {n} tracking rows")


def test_garbage_on_the_line_is_a_clear_error(culmination: Pass, tmp_path: Path, capsys) -> None:
    record = tmp_path / "garbage.csv"
    with emulator(tmp_path / "emu.log", culmination, NATIVE_SCALE, "--garbage") as (pty, _):
        code = run(culmination.track_args(record, NATIVE_SCALE, "--device", pty))
    err = " ".join(capsys.readouterr().err.split())
    assert code == 1
    assert "byte 0 is not 0x57" in err and "A5 A5 A5" in err  # what came, and why it is wrong
    assert "the stop was not acknowledged" in err
    meta, rows = _rows(record)  # the record exists, with what little happened
    assert meta["pass_number"] == 1 and not [r for r in rows if r["event"] == "track"]


def test_a_rotator_that_stops_moving_is_stopped(culmination: Pass, tmp_path: Path, capsys) -> None:
    record = tmp_path / "stall.csv"
    # The axes freeze 24 simulated s (4 wall s) after the emulator starts: during the pass on
    # most machines, in the pre-positioning on a very slow one; either way a stall.
    with emulator(tmp_path / "emu.log", culmination, NATIVE_SCALE, "--stall-after", "24") as (
        pty,
        _,
    ):
        code = run(culmination.track_args(record, NATIVE_SCALE, "--device", pty))
    err = " ".join(capsys.readouterr().err.split())
    assert code == 1 and "error: the rotator stalled" in err and "the rotator was stopped" in err
    _, rows = _rows(record)
    assert rows[-1]["event"] == "stall"  # the stop row, acknowledged by the controller


def test_a_command_past_a_limit_never_reaches_the_wire(culmination: Pass, tmp_path: Path) -> None:
    log = tmp_path / "emu.log"
    caps = culmination.caps
    with (
        emulator(log, culmination, NATIVE_SCALE, "--verbose") as (pty, _),
        Rot2ProgDriver.open(pty, caps, post_write_s=0.0) as driver,
    ):
        here = driver.get_position()
        t_s = np.array([0.0, 1.0, 2.0])
        with pytest.raises(TrackingError, match="command 2 .* azimuth 541"):
            Tracker(driver, t_s, np.array([10.0, 20.0, caps.az_max_deg + 1]), np.full(3, 10.0))
        with pytest.raises(RotatorError, match="elevation 181"):
            driver.set_position(10.0, caps.el_max_deg + 1)
        assert driver.get_position() == here
    assert "set" not in log.read_text()  # the controller's own log: no set ever arrived


def test_sigterm_stops_the_rotator_and_keeps_the_record(culmination: Pass, tmp_path: Path) -> None:
    record = tmp_path / "sigterm.csv"
    log = tmp_path / "emu.log"
    with emulator(log, culmination, NATIVE_SCALE, "--verbose") as (pty, _):
        proc = _leosteer(
            culmination.track_args(record, NATIVE_SCALE, "--device", pty), tmp_path / "err"
        )
        try:
            _wait_for_rows(record, ROWS_BEFORE_SIGTERM)
            proc.send_signal(signal.SIGTERM)
            code = _wait(proc)
        finally:
            _stop(proc)
    assert code == 130, (tmp_path / "err").read_text()
    assert "interrupted: the rotator was stopped" in (tmp_path / "err").read_text()
    _, rows = _rows(record)
    assert rows[-1]["event"] == "signal"
    assert "stop" in log.read_text().splitlines()[-1]  # the controller's last command


# --- timing, on a simulated clock ----------------------------------------------------------

OVERSHOOT_S = 0.013  # every sleep wakes this late, as on a busy machine
LIVE_COMMANDS = 40


class LateClock:
    def __init__(self, t0_s: float) -> None:
        self.now_s = t0_s

    def __call__(self) -> float:
        return self.now_s

    def sleep(self, dt_s: float) -> None:
        self.now_s += max(dt_s, 0.0) + OVERSHOOT_S


class TimedWire(DirectTransport):
    def __init__(self, controller: SpidController, clock: LateClock) -> None:
        super().__init__(controller)
        self.clock = clock
        self.sets_s: list[float] = []

    def write(self, data: bytes) -> None:
        if data[CMD_K] == K_SET:
            self.sets_s.append(self.clock())
        super().write(data)


def test_a_live_pass_waits_for_aos_and_each_command_leaves_on_time() -> None:
    spid = preset("spid-ras")
    clock = LateClock(1000.0)
    wire = TimedWire(SpidController(VirtualRotator(spid, 0.0, 45.0, clock=clock)), clock)
    driver = Rot2ProgDriver(wire, spid, post_write_s=0.0)
    t_s = 1020.0 + np.arange(LIVE_COMMANDS) * spid.cycle_s  # AOS 20 s ahead
    az = 10.0 + np.arange(LIVE_COMMANDS, dtype=float)
    options = TrackerOptions(follow_clock=True)
    tracker = Tracker(driver, t_s, az, np.full(LIVE_COMMANDS, 45.0), options, clock=clock,
                      sleep=clock.sleep)  # fmt: skip
    result = tracker.run()
    assert result.reason == "end", result.message
    events = [r["event"] for r in result.rows]
    assert events.index("wait") > events.index("preposition")  # pre-positioned, then waited
    lateness_s = np.array(wire.sets_s[-LIVE_COMMANDS:]) - t_s
    # Late by one wake-up's overshoot at most: the delays do not add up over the pass.
    assert np.all((lateness_s >= 0.0) & (lateness_s <= OVERSHOOT_S + 1e-9)), lateness_s


# --- the command line, without a rotator -------------------------------------------------------


def test_dry_run_prints_the_commands_and_needs_no_port(culmination: Pass, tmp_path: Path, capsys):
    args = culmination.track_args(tmp_path / "never.csv", 1.0)
    assert run([*args, "--dry-run"]) == 0
    out = capsys.readouterr().out.splitlines()
    sets = [line for line in out if " P " in line]
    assert out[1].startswith("pre-position ") and out[-1] == "stop"
    assert len(sets) >= 2 * HALF_WINDOW_S / CYCLE_S - 1  # one a cycle while the target moves
    assert not (tmp_path / "never.csv").exists()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--device", "/dev/null", "--pass", "2"], "pass 2 does not exist"),
        ([], "give either --device PORT"),
        (["--rotctld", "localhost"], "is not HOST:PORT"),
    ],
)
def test_bad_track_options_are_one_clear_line(
    culmination: Pass, tmp_path: Path, capsys, extra: list[str], message: str
) -> None:
    assert run([*culmination.track_args(tmp_path / "r.csv", 1.0), *extra]) == 2
    assert message in " ".join(capsys.readouterr().err.split())


def test_a_live_track_of_a_past_pass_is_refused(culmination: Pass, tmp_path: Path, capsys):
    args = [a for a in culmination.track_args(tmp_path / "r.csv", 1.0) if a != "--start-now"]
    assert run([*args, "--device", "/dev/null", "--pass", "1"]) == 2
    assert "replay it with --start-now" in " ".join(capsys.readouterr().err.split())
    assert not (tmp_path / "r.csv").exists()


def test_a_time_scale_needs_start_now(culmination: Pass, tmp_path: Path, capsys) -> None:
    args = [a for a in culmination.track_args(tmp_path / "r.csv", 4.0) if a != "--start-now"]
    assert run([*args, "--device", "/dev/null"]) == 2
    assert "--time-scale needs --start-now" in capsys.readouterr().err
