"""Interoperability with peers no one here wrote: Hamlib's rotctld/rotctl and the rot2prog package.

Each test starts its own emulator process (`python -m leosteer.drivers.emulator --pty`) and, where
needed, a real `rotctld`; fixtures kill them whatever happens. The emulator runs its clock fast
(time_scale) so each move takes a second or two of wall time. Expected positions are bounded by
wall-clock windows measured around each exchange (when the command can have reached the
controller, when the reply can have been made), so a slow, noisy machine widens nothing but the
windows themselves.
"""

from __future__ import annotations

import contextlib
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator

import pytest

from leosteer.drivers.rot2prog import Rot2ProgDriver
from leosteer.drivers.rotctld import HamlibError, RotctldDriver
from leosteer.errors import RotatorError
from leosteer.rotator import preset

pytestmark = pytest.mark.hamlib

SPID = preset("spid-ras")
DUMMY = preset("hamlib-dummy")
TIME_SCALE = 10.0  # simulated seconds per wall second: 4.5 deg/s becomes 45 deg/s
RESOLUTION_DEG = SPID.resolution_deg  # PH = PV = 1: the controller reports whole degrees
REPORT_DEG = 0.05  # rotctld prints two decimals; the reply carries tenths
START_TIMEOUT_S = 60.0  # process start (numpy + numba import) on a busy 2-core machine
MOVE_TIMEOUT_S = 30.0  # wall time allowed for a move of a couple of wall seconds
ROTCTL_TIMEOUT_S = 30.0  # one rotctl one-shot: open, a few 300 ms writes, close
NOISY_READ_TIMEOUT_S = 2.0  # our driver's and the peer's read timeout (Hamlib's is 400 ms)


@pytest.fixture(autouse=True, scope="module")
def _need_hamlib() -> None:
    missing = [tool for tool in ("rotctld", "rotctl") if shutil.which(tool) is None]
    if missing:
        why = f"{', '.join(missing)} not found: install Debian's libhamlib-utils"
        if os.environ.get("LEOSTEER_ALLOW_NO_HAMLIB") == "1":
            pytest.skip(why)
        pytest.fail(why + " (or set LEOSTEER_ALLOW_NO_HAMLIB=1 to skip these tests)")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()


@contextlib.contextmanager
def emulator(*args: str, time_scale: float = TIME_SCALE) -> Iterator[str]:
    """An emulator process on a pty, starting at az 0, el 0; yields the pty path."""
    cmd = [
        sys.executable,
        "-m",
        "leosteer.drivers.emulator",
        "--pty",
        "--start-position",
        "0,0",
        "--time-scale",
        str(time_scale),
        *args,
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], START_TIMEOUT_S)
        line = proc.stdout.readline() if ready else ""  # type: ignore[union-attr]
        if not line.startswith("pty: "):
            raise AssertionError(
                f"emulator did not start: {line!r} {proc.stderr.read()!r}"  # type: ignore[union-attr]
                if proc.poll() is not None
                else f"emulator said {line!r}"
            )
        yield line.split(": ", 1)[1].strip()
    finally:
        _stop(proc)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def rotctld(*args: str) -> Iterator[int]:
    """A real rotctld on 127.0.0.1; yields its port once it accepts connections."""
    port = _free_port()
    proc = subprocess.Popen(
        ["rotctld", *args, "-T", "127.0.0.1", "-t", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        end = time.monotonic() + START_TIMEOUT_S
        while True:
            assert proc.poll() is None, f"rotctld exited: {proc.stderr.read()!r}"  # type: ignore[union-attr]
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 1.0):
                break
            assert time.monotonic() < end, "rotctld did not listen in time"
            time.sleep(0.1)
        yield port
    finally:
        _stop(proc)


def _windows(
    read: Callable[[], tuple[float, float]],
    until: Callable[[tuple[float, float]], bool],
    poll_interval_s: float = 0.0,
) -> list[tuple[float, float, tuple[float, float]]]:
    """Poll `read` until `until(position)`; (sent, answered, position) per poll, monotonic s."""
    samples = []
    end = time.monotonic() + MOVE_TIMEOUT_S
    while True:
        time.sleep(poll_interval_s)
        t_sent = time.monotonic()
        pos = read()
        samples.append((t_sent, time.monotonic(), pos))
        if until(pos):
            return samples
        assert time.monotonic() < end, f"no arrival in {MOVE_TIMEOUT_S} s; last {pos}"


def _check_motion(
    samples, t_cmd_sent: float, target: tuple[float, float], rate_deg_s: float, tol_deg: float
) -> None:
    """Each reading lies between the positions at the earliest and latest instants it can show.

    The set left us at t_cmd_sent; the controller handles frames in order, so it had the set
    before it answered the first poll (t_set_latest, that poll's answer). A reading was made
    before its own answer and after the previous poll was sent (a late reply to a retry can be
    read by the next poll: one poll interval of motion). From az 0 el 0 an axis at `rate` covered
    between rate * scale * (previous t_sent - t_set_latest) and
    rate * scale * (t_answered - t_cmd_sent).
    """
    speed = rate_deg_s * TIME_SCALE
    t_set_latest = samples[0][1]
    previous_sent = t_cmd_sent
    for t_sent, t_answered, pos in samples:
        for axis in (0, 1):
            lo = min(target[axis], max(0.0, speed * (previous_sent - t_set_latest)))
            hi = min(target[axis], speed * (t_answered - t_cmd_sent))
            assert lo - tol_deg <= pos[axis] <= hi + tol_deg, (axis, lo, pos[axis], hi)
        previous_sent = t_sent


@pytest.mark.parametrize(("model", "variant"), [("901", "rot2prog"), ("903", "md01")])
def test_rotctld_drives_the_emulator_at_the_preset_rate(model: str, variant: str) -> None:
    target = (90.0, 45.0)  # az 2 wall s, el 1 wall s at TIME_SCALE
    with (
        emulator("--variant", variant) as pty,
        rotctld("-m", model, "-r", pty, "-s", "600") as port,
        RotctldDriver(SPID, "127.0.0.1", port) as drv,
    ):
        assert drv.get_position() == (0.0, 0.0)
        t_cmd_sent = time.monotonic()
        drv.set_position(*target)
        samples = _windows(drv.get_position, lambda p: True)  # pins when the set arrived
        # Halfway after half the time: read at the azimuth's half-time, then to the end.
        half_s = 0.5 * target[0] / (SPID.az_rate_deg_s * TIME_SCALE)
        time.sleep(max(0.0, samples[0][1] + half_s - time.monotonic()))
        samples += _windows(drv.get_position, lambda p: p == target)
        _check_motion(samples, t_cmd_sent, target, SPID.az_rate_deg_s, RESOLUTION_DEG + REPORT_DEG)
        assert any(0.0 < s[2][0] < target[0] for s in samples), "never seen moving"
        drv.stop()


def test_rotctld_refuses_limits_with_a_named_code() -> None:
    with emulator() as pty, rotctld("-m", "901", "-r", pty, "-s", "600") as port:
        wide = SPID.replace(el_max_deg=250.0)  # let the bad value through our own check
        with (
            RotctldDriver(wide, "127.0.0.1", port) as drv,
            pytest.raises(HamlibError, match=r"RPRT -1 \(RIG_EINVAL") as info,
        ):
            drv.set_position(0.0, 230.0)  # Hamlib 901's limit is el 210
        assert info.value.code in (1, 21)  # RIG_EINVAL in Hamlib 4.5, RIG_ELIMIT later


DUMMY_POLL_INTERVAL_S = 0.25


def test_our_client_with_the_dummy_rotator() -> None:
    target = (6.0, 3.0)  # the dummy moves 6 deg/s: a second
    with rotctld("-m", "1") as port, RotctldDriver(DUMMY, "127.0.0.1", port) as drv:
        assert drv.info()  # "Dummy rotator" (the wording differs between versions)
        drv.set_position(*target)
        # Hamlib 4.5's dummy advances by whole elapsed milliseconds per poll and restarts its
        # clock each time, so back-to-back polls on an idle machine can freeze it: poll as a
        # tracker does, a few times a second.
        samples = _windows(
            drv.get_position,
            lambda p: abs(p[0] - target[0]) < 0.01 and abs(p[1] - target[1]) < 0.01,
            poll_interval_s=DUMMY_POLL_INTERVAL_S,
        )
        assert samples[-1][2] == pytest.approx(target, abs=0.01)
        with pytest.raises(RotatorError):
            drv.set_position(0.0, 91.0)  # outside the dummy's caps: refused before the wire
        drv.stop()
        drv.park()


def _rotctl(pty: str, *command: str) -> str:
    proc = subprocess.run(
        ["rotctl", "-m", "901", "-r", pty, "-s", "600", *command],
        capture_output=True,
        text=True,
        timeout=ROTCTL_TIMEOUT_S,
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_rotctl_one_shots() -> None:
    scale = 50.0  # 225 deg/s: a one-shot's own 300 ms waits cover any move here
    with emulator(time_scale=scale) as pty:
        assert [float(v) for v in _rotctl(pty, "p").split()] == [0.0, 0.0]
        _rotctl(pty, "P", "30", "20")
        end = time.monotonic() + MOVE_TIMEOUT_S
        while [float(v) for v in _rotctl(pty, "p").split()] != [30.0, 20.0]:
            assert time.monotonic() < end


def test_the_rot2prog_package_drives_the_emulator() -> None:
    rot2prog = pytest.importorskip("rot2prog")
    target = (30.5, 15.0)
    with emulator("--pulses-per-degree", "2") as pty:
        peer = rot2prog.ROT2Prog(pty, timeout=NOISY_READ_TIMEOUT_S)
        try:
            assert peer.get_pulses_per_degree() == 2
            assert peer.status() == (0.0, 0.0)
            t_cmd_sent = time.monotonic()
            peer.set(*target)
            samples = _windows(peer.status, lambda p: p == target)
            _check_motion(samples, t_cmd_sent, target, SPID.az_rate_deg_s, 0.5 + REPORT_DEG)
        finally:
            peer._ser.close()


@pytest.mark.parametrize("variant", ["rot2prog", "md01"])
def test_our_driver_drives_an_emulator_process(variant: str) -> None:
    target = (-45.0, 30.0)
    with (
        emulator("--variant", variant, "--debug-lines") as pty,
        Rot2ProgDriver.open(
            pty, SPID, variant=variant, post_write_s=0.05, timeout_s=NOISY_READ_TIMEOUT_S
        ) as drv,
    ):
        t_cmd_sent = time.monotonic()
        drv.set_position(*target)
        samples = _windows(drv.get_position, lambda p: p == target)
        mirrored = [(a, b, (-az, el)) for a, b, (az, el) in samples]  # azimuth runs negative
        _check_motion(mirrored, t_cmd_sent, (45.0, 30.0), SPID.az_rate_deg_s, RESOLUTION_DEG)
        assert drv.stop() == target
