"""Rot2Prog / MD-01 / Rot1Prog frames and the driver, against golden bytes and an in-memory peer."""

from __future__ import annotations

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from leosteer.drivers.base import LinkError
from leosteer.drivers.emulator import DirectTransport, Faults, SpidController, VirtualRotator
from leosteer.drivers.rot2prog import (
    Rot2ProgDriver,
    decode_command,
    decode_position,
    decode_rot1_position,
    encode_position,
    encode_rot1_set,
    encode_set,
    encode_status,
    encode_stop,
)
from leosteer.errors import ProtocolError, RotatorError
from leosteer.rotator import preset

SPID = preset("spid-ras")
TENTH_DEG = 0.1  # position replies carry tenths of a degree


# --- golden bytes ---------------------------------------------------------------------------


def test_set_frame_matches_protocols_md_example() -> None:
    # PROTOCOLS.md: az 123.5, el 77, PH = PV = 2.
    golden = bytes.fromhex("57 30 39 36 37 02 30 38 37 34 02 2F 20")
    assert encode_set(123.5, 77.0, 2, 2) == golden


def test_status_and_stop_frames() -> None:
    assert encode_status() == bytes.fromhex("57 00 00 00 00 00 00 00 00 00 00 1F 20")
    assert encode_stop() == bytes.fromhex("57 00 00 00 00 00 00 00 00 00 00 0F 20")


def test_set_rounds_to_the_nearest_pulse_and_covers_negative_angles() -> None:
    # PH = 4: -180 deg -> 4 * 180 = 720; 540 deg -> 3600; el 0.13 -> 4 * 360.13 = 1440.52 -> 1441
    assert encode_set(-180.0, 0.13, 4, 4) == bytes.fromhex("57 30 37 32 30 04 31 34 34 31 04 2F 20")
    assert encode_set(540.0, 0.0, 1, 1)[1:5] == b"0900"


def test_rot1prog_set_sends_whole_degrees() -> None:
    assert encode_rot1_set(123.4) == bytes.fromhex("57 34 38 33 30 00 00 00 00 00 00 2F 20")


def test_decode_position_reply() -> None:
    # az 123.5 -> 483.5 -> raw 4 8 3 5; el 77 -> 437.0 -> 4 3 7 0; PH = PV = 2.
    frame = bytes.fromhex("57 04 08 03 05 02 04 03 07 00 02 20")
    pos = decode_position(frame)
    assert (pos.az_deg, pos.el_deg, pos.ph, pos.pv) == (pytest.approx(123.5), 77.0, 2, 2)
    assert encode_position(123.5, 77.0, 2, 2) == frame


def test_decode_rot1_reply() -> None:
    assert decode_rot1_position(bytes.fromhex("57 04 08 03 20")).az_deg == 123.0


def test_decode_command_round_trip() -> None:
    cmd = decode_command(encode_set(123.5, 77.0, 2, 2))
    assert (cmd.k, cmd.h_count, cmd.v_count) == (0x2F, 967, 874)


@pytest.mark.parametrize(
    ("frame_hex", "names"),
    [
        ("57 04 08 03 05 02 04 03 07 00 02 21", "byte 11 is 0x21"),
        ("58 04 08 03 05 02 04 03 07 00 02 20", "byte 0 is 0x58"),
        ("57 04 0A 03 05 02 04 03 07 00 02 20", "byte 2 is 0x0A"),
        ("57 04 08 03 05 03 04 03 07 00 02 20", "PH = 3"),
        ("57 04 08 03 05 02 04 03 07 00 02", "11 bytes"),
    ],
)
def test_bad_replies_name_the_bytes_in_hex(frame_hex: str, names: str) -> None:
    with pytest.raises(ProtocolError) as info:
        decode_position(bytes.fromhex(frame_hex))
    assert frame_hex.upper() in str(info.value)
    assert names in str(info.value)


@given(st.binary(max_size=40))
@example(bytes.fromhex("57 04 08 03 05 02 04 03 07 00 02 20"))
@example(b"")
@example(b"W" * 12)
def test_arbitrary_reply_bytes_raise_only_protocol_error(data: bytes) -> None:
    for decode in (decode_position, decode_rot1_position, decode_command):
        try:
            decode(data)
        except ProtocolError:
            pass


class ScriptedTransport:
    """Answers every write with the next scripted reply."""

    url = "scripted://"

    def __init__(self, replies: list[bytes]) -> None:
        self.replies = list(replies)
        self.pending = bytearray()
        self.writes: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.writes.append(data)
        if self.replies:
            self.pending += self.replies.pop(0)

    def read(self, n: int) -> bytes:
        chunk = bytes(self.pending[:n])
        del self.pending[:n]
        return chunk

    def reset_input(self) -> None:
        self.pending.clear()

    def close(self) -> None:
        pass


@given(st.lists(st.binary(max_size=30), max_size=5))
@example([b"0042 dbg\r\n" + bytes.fromhex("57 04 08 03 05 02 04 03 07 00 02 20")])
@example([b"12345" * 60])
def test_driver_on_arbitrary_bytes_raises_only_protocol_error(replies: list[bytes]) -> None:
    for variant in ("rot2prog", "md01", "rot1prog"):
        driver = Rot2ProgDriver(ScriptedTransport(replies), SPID, variant=variant, post_write_s=0.0)
        try:
            driver.get_position()
            driver.set_position(10.0, 10.0)
            driver.stop()
        except ProtocolError:
            pass


# --- the driver against the emulated controller (in memory) ---------------------------------


def _driver(
    variant: str = "rot2prog", faults: Faults | None = None, ppd: int | None = None, caps=SPID
) -> tuple[Rot2ProgDriver, DirectTransport, VirtualRotator]:
    rotator = VirtualRotator(caps, 10.0, 20.0, time_scale=1.0)
    transport = DirectTransport(
        SpidController(rotator, variant=variant, faults=faults, pulses_per_degree=ppd)
    )
    driver = Rot2ProgDriver(transport, caps, variant=variant, post_write_s=0.0)
    return driver, transport, rotator


@pytest.mark.parametrize("variant", ["rot2prog", "md01"])
def test_driver_reads_pulses_from_the_controller_before_the_first_set(variant: str) -> None:
    driver, transport, rotator = _driver(variant, ppd=4)
    driver.set_position(123.25, 45.5)
    assert transport.writes[0] == encode_status()
    assert transport.writes[1] == encode_set(123.25, 45.5, 4, 4)
    assert driver.pulses_per_degree == (4, 4)
    assert rotator.target() == (123.25, 45.5)
    driver.set_position(124.0, 45.0)
    assert len(transport.writes) == 3  # PH/PV read once


def test_configured_pulses_skip_the_status() -> None:
    rotator = VirtualRotator(SPID, 0.0, 0.0)
    transport = DirectTransport(SpidController(rotator, pulses_per_degree=2))
    driver = Rot2ProgDriver(transport, SPID, pulses_per_degree=(2, 2), post_write_s=0.0)
    driver.set_position(123.5, 77.0)
    assert transport.writes == [bytes.fromhex("57 30 39 36 37 02 30 38 37 34 02 2F 20")]


def test_get_position_and_stop() -> None:
    driver, _, _ = _driver()
    assert driver.get_position() == pytest.approx((10.0, 20.0), abs=TENTH_DEG)
    assert driver.stop() == pytest.approx((10.0, 20.0), abs=TENTH_DEG)


def test_md01_debug_lines_are_skipped() -> None:
    driver, _, _ = _driver("md01", faults=Faults(debug_lines=True))
    assert driver.get_position() == pytest.approx((10.0, 20.0), abs=TENTH_DEG)
    driver.set_position(11.0, 21.0)  # the set's own reply carries a debug line too


def test_rot1prog_azimuth_only() -> None:
    driver, transport, rotator = _driver("rot1prog")
    assert driver.get_position() == (10.0, 0.0)
    driver.set_position(100.0, 0.0)
    assert transport.writes[-1] == encode_rot1_set(100.0)
    assert rotator.target()[0] == 100.0


def test_garbage_reply_is_a_protocol_error_with_hex() -> None:
    driver, _, _ = _driver(faults=Faults(garbage=True))
    with pytest.raises(ProtocolError, match="A5 A5 A5"):
        driver.get_position()


def test_silent_controller_is_a_link_error_after_retries() -> None:
    transport = ScriptedTransport([])
    driver = Rot2ProgDriver(transport, SPID, post_write_s=0.0)
    with pytest.raises(LinkError, match="no complete rot2prog reply to status"):
        driver.get_position()
    assert len(transport.writes) == 4  # Hamlib: 1 try + 3 retries


@pytest.mark.parametrize(
    ("az", "el"), [(-181.0, 0.0), (541.0, 0.0), (0.0, -1.0), (0.0, 181.0), (float("nan"), 0.0)]
)
def test_commands_outside_the_limits_never_reach_the_wire(az: float, el: float) -> None:
    driver, transport, _ = _driver()
    with pytest.raises(RotatorError, match="outside the spid-ras limits"):
        driver.set_position(az, el)
    assert transport.writes == []


def test_park_goes_to_the_caps_park_position() -> None:
    driver, _, rotator = _driver()
    driver.park()
    assert rotator.target() == (SPID.park_az_deg, SPID.park_el_deg)


def test_context_manager_closes() -> None:
    closed = []
    transport = ScriptedTransport([])
    transport.close = lambda: closed.append(True)  # type: ignore[method-assign]
    with Rot2ProgDriver(transport, SPID):
        pass
    assert closed == [True]
