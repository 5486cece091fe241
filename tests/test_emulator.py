"""The SPID emulator: same motion as the simulator's kinematics, controller behaviour, serving."""

from __future__ import annotations

import math
import os
import select
import signal
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from leosteer.drivers.emulator import (
    DirectTransport,
    EmulatorConfig,
    Faults,
    FrameReader,
    SpidController,
    VirtualRotator,
    build_server,
)
from leosteer.drivers.rot2prog import Rot2ProgDriver, encode_set, encode_status
from leosteer.errors import LeosteerError, RotatorError
from leosteer.kinematics import follow_commands
from leosteer.rotator import preset

SPID = preset("spid-ras")
EXACT_DEG = 1e-9  # the same closed-form kinematics: agreement to rounding
TENTH_DEG = 0.1
START_TIMEOUT_S = 60.0  # a subprocess imports numpy and numba; generous on a busy 2-core box


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 0.0  # offsets would round each interval differently from the reference

    def __call__(self) -> float:
        return self.now_s


def _rotator(caps=SPID, az=0.0, el=0.0, **kw) -> tuple[VirtualRotator, FakeClock]:
    clock = FakeClock()
    return VirtualRotator(caps, az, el, clock=clock, **kw), clock


def test_moves_at_the_preset_rate() -> None:
    rot, clock = _rotator()
    rot.command(90.0, 45.0)
    clock.now_s += 5.0
    assert rot.position() == pytest.approx((22.5, 22.5), abs=EXACT_DEG)  # 4.5 deg/s
    clock.now_s += 5.0
    assert rot.position() == pytest.approx((45.0, 45.0), abs=EXACT_DEG)  # el has arrived
    clock.now_s += 100.0
    assert rot.position() == (90.0, 45.0)


def test_time_scale_runs_the_clock_faster() -> None:
    rot, clock = _rotator(time_scale=10.0)
    rot.command(90.0, 0.0)
    clock.now_s += 1.0  # one wall second = ten simulated seconds
    assert rot.position()[0] == pytest.approx(45.0, abs=EXACT_DEG)


CAPS_VARIANTS = [
    SPID,
    SPID.replace(az_accel_deg_s2=2.0, el_accel_deg_s2=3.0),
    SPID.replace(motion="sequential"),
    SPID.replace(motion="sequential", az_accel_deg_s2=2.0, el_accel_deg_s2=3.0),
]


@pytest.mark.parametrize("caps", CAPS_VARIANTS, ids=["plain", "accel", "sequential", "seq-accel"])
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_matches_the_simulator_kinematics(caps, data) -> None:
    """Emulated positions equal kinematics.follow_commands for the same command schedule."""
    n = data.draw(st.integers(1, 6))
    gaps = data.draw(st.lists(st.floats(0.1, 30.0), min_size=n, max_size=n))
    az = data.draw(st.lists(st.integers(-180, 540), min_size=n, max_size=n))
    el = data.draw(st.lists(st.integers(0, 180), min_size=n, max_size=n))
    cmd_t = np.cumsum(gaps)
    sample_t = np.sort(np.concatenate([cmd_t + 0.05, np.linspace(0.0, cmd_t[-1] + 60.0, 17)]))
    ref_az, ref_el, *_ = follow_commands(
        cmd_t,
        np.array(az, float),
        np.array(el, float),
        sample_t,
        0.0,
        0.0,
        caps.az_rate_deg_s,
        caps.el_rate_deg_s,
        math.inf if caps.az_accel_deg_s2 is None else caps.az_accel_deg_s2,
        math.inf if caps.el_accel_deg_s2 is None else caps.el_accel_deg_s2,
        caps.motion == "sequential",
        0.0,
        caps.az_min_deg,
        caps.az_max_deg,
        caps.el_min_deg,
        caps.el_max_deg,
    )
    rot, clock = _rotator(caps)
    t0 = clock.now_s
    events = sorted(
        [(t, 0, i) for i, t in enumerate(cmd_t)] + [(t, 1, j) for j, t in enumerate(sample_t)]
    )
    got = np.empty((len(sample_t), 2))
    last = None
    for t, kind, k in events:
        clock.now_s = t0 + t
        if kind == 0:
            if (az[k], el[k]) != last:  # follow_commands sends only a changed command
                rot.command(float(az[k]), float(el[k]))
            last = (az[k], el[k])
        else:
            got[k] = rot.position()
    assert got[:, 0] == pytest.approx(ref_az, abs=1e-6)
    assert got[:, 1] == pytest.approx(ref_el, abs=1e-6)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-400, 700), st.floats(-50, 250), st.floats(0.01, 20.0)),
        min_size=1,
        max_size=8,
    )
)
def test_never_faster_than_the_rate_nor_outside_the_limits(steps) -> None:
    rot, clock = _rotator()
    prev = rot.position()
    for az, el, dt in steps:
        rot.command(az, el)
        clock.now_s += dt
        now = rot.position()
        assert SPID.az_min_deg <= now[0] <= SPID.az_max_deg
        assert SPID.el_min_deg <= now[1] <= SPID.el_max_deg
        assert abs(now[0] - prev[0]) <= SPID.az_rate_deg_s * dt + EXACT_DEG
        assert abs(now[1] - prev[1]) <= SPID.el_rate_deg_s * dt + EXACT_DEG
        prev = now


def test_stall_freezes_the_axes_but_the_controller_answers() -> None:
    rot, clock = _rotator(stall_after_s=2.0)
    ctl = SpidController(rot)
    rot.command(90.0, 0.0)
    clock.now_s += 10.0
    assert rot.position()[0] == pytest.approx(9.0)  # 2 s at 4.5 deg/s, then stuck
    assert len(ctl.handle(encode_status())) == 12


def test_stop_brakes_to_a_halt() -> None:
    rot, clock = _rotator(SPID.replace(az_accel_deg_s2=1.5))
    rot.command(200.0, 0.0)
    clock.now_s += 10.0  # cruising at 4.5 deg/s after 3 s of acceleration
    here = rot.position()[0]
    rot.stop()
    clock.now_s += 100.0
    assert rot.position()[0] == pytest.approx(here + 4.5**2 / (2 * 1.5))


def _controller(**kw) -> tuple[SpidController, VirtualRotator, FakeClock]:
    rot, clock = _rotator(az=kw.pop("az", 0.0), caps=kw.pop("caps", SPID))
    return SpidController(rot, **kw), rot, clock


def test_reports_at_the_controller_resolution() -> None:
    ctl, rot, clock = _controller(caps=SPID.replace(resolution_deg=0.5))
    assert ctl.ph == 2
    rot.command(100.0, 0.0)
    clock.now_s += 1.0  # az 4.5 -> exactly a pulse; then 4.5 + 0.3 -> rounds to 5.0
    clock.now_s += 0.3 / 4.5
    reply = ctl.handle(encode_status())
    assert reply == bytes.fromhex("57 03 06 05 00 02 03 06 00 00 02 20")  # 365.0 -> az 5.0


def test_shortest_way_picks_the_nearest_equivalent_azimuth() -> None:
    ctl, rot, _ = _controller(az=350.0, pulses_per_degree=1)
    ctl.handle(encode_set(40.0, 10.0, 1, 1))
    assert rot.target() == (400.0, 10.0)  # through north into the overlap, not back 310 deg
    ctl, rot, _ = _controller(az=0.0, pulses_per_degree=1)
    ctl.handle(encode_set(300.0, 10.0, 1, 1))
    assert rot.target() == (-60.0, 10.0)
    ctl, rot, _ = _controller(az=0.0, pulses_per_degree=1, azimuth_mode="absolute")
    ctl.handle(encode_set(300.0, 10.0, 1, 1))
    assert rot.target() == (300.0, 10.0)


def test_elevation_outside_the_limits_is_clamped() -> None:
    ctl, rot, _ = _controller(pulses_per_degree=1)
    ctl.handle(encode_set(0.0, -20.0, 1, 1))
    assert rot.target() == (0.0, 0.0)


def test_ignores_the_commands_pulse_bytes() -> None:
    ctl, rot, _ = _controller(pulses_per_degree=2)  # the controller is at PH = 2 ...
    ctl.handle(encode_set(50.0, 10.0, 1, 1))  # ... the client wrongly believes PH = 1
    assert rot.target() == (-155.0, 0.0)  # 410 / 2 - 360; el 370 / 2 - 360 clamped to 0


def test_rot2prog_answers_nothing_to_set_md01_a_position() -> None:
    for variant, length in (("rot2prog", 0), ("md01", 12)):
        ctl, _, _ = _controller(variant=variant, pulses_per_degree=1)
        assert len(ctl.handle(encode_set(1.0, 1.0, 1, 1))) == length


def test_frame_reader_resyncs_after_noise() -> None:
    reader = FrameReader()
    good = encode_status()
    assert reader.feed(b"\x00\x57\x99" + good[:5]) == []
    assert reader.feed(good[5:] + good) == [good, good]


def test_bad_caps_resolution_is_refused() -> None:
    with pytest.raises(RotatorError, match="not a SPID resolution"):
        _controller(caps=SPID.replace(resolution_deg=0.3))


def test_needs_an_endpoint() -> None:
    with pytest.raises(LeosteerError, match="--pty and/or --tcp"):
        build_server(EmulatorConfig())


# --- serving ------------------------------------------------------------------------------


def test_driver_over_pty_and_tcp() -> None:
    server = build_server(
        EmulatorConfig(pty=True, tcp_port=0, time_scale=20.0, start_az_deg=0.0, start_el_deg=0.0)
    )
    try:
        assert server.pty_path is not None and server.tcp_address is not None
        host, port = server.tcp_address
        with (
            Rot2ProgDriver.open(server.pty_path, SPID, post_write_s=0.0) as pty_drv,
            Rot2ProgDriver.open(f"socket://{host}:{port}", SPID, post_write_s=0.0) as tcp_drv,
        ):
            pty_drv.set_position(45.0, 45.0)  # one rotator behind both endpoints
            deadline_wall_s = 10.0  # 45 deg at 90 deg/s takes 0.5 s of wall time
            _wait_for(lambda: tcp_drv.get_position() == (45.0, 45.0), deadline_wall_s)
            assert pty_drv.get_position() == (45.0, 45.0)
    finally:
        server.close()


def test_garbage_over_tcp_is_a_protocol_error() -> None:
    server = build_server(EmulatorConfig(tcp_port=0, faults=Faults(garbage=True)))
    try:
        host, port = server.tcp_address  # type: ignore[misc]
        with Rot2ProgDriver.open(f"socket://{host}:{port}", SPID, post_write_s=0.0) as drv:
            with pytest.raises(LeosteerError, match="A5 A5"):
                drv.get_position()
    finally:
        server.close()


def _wait_for(condition, timeout_s: float) -> None:
    import time

    end = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < end, f"condition not met within {timeout_s} s"
        time.sleep(0.05)


def test_main_prints_the_pty_first_and_stops_on_sigterm() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "leosteer.drivers.emulator", "--pty", "--time-scale", "5"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ready, _, _ = select.select([proc.stdout], [], [], START_TIMEOUT_S)
        assert ready, "the emulator printed nothing"
        line = proc.stdout.readline()  # type: ignore[union-attr]
        assert line.startswith("pty: /dev/")
        path = line.split(": ", 1)[1].strip()
        assert os.path.exists(path)
        with Rot2ProgDriver.open(path, SPID, post_write_s=0.0) as drv:
            assert drv.get_position() == (SPID.park_az_deg, SPID.park_el_deg)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=START_TIMEOUT_S) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()  # type: ignore[union-attr]
        proc.stderr.close()  # type: ignore[union-attr]


def test_main_reports_bad_options_in_one_line() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "leosteer.drivers.emulator", "--pty", "--rotator", "nope"],
        capture_output=True,
        text=True,
        timeout=START_TIMEOUT_S,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "preset 'nope' is unknown" in proc.stderr


def test_direct_transport_is_a_transport() -> None:
    ctl, _, _ = _controller()
    t = DirectTransport(ctl)
    t.write(encode_status())
    assert len(t.read(100)) == 12
