"""SPID Rot2Prog, MD-01/02 (ROT2 mode) and Rot1Prog: frames, a serial transport and a driver.

The frames follow /work/shared/PROTOCOLS.md (the binding facts); every byte position is a named
constant. The decoders accept exactly one thing and raise ProtocolError, with the bytes in hex,
for anything else: a reader of a serial line sees noise, wrong baud rates and other devices.

Timing follows Hamlib's spid backend: a 400 ms read timeout and 3 retries. A Rot2Prog answers
nothing to a set command, so the driver waits `post_write_s` after it (300 ms by default) before
the next command, which keeps a 600 baud controller from seeing back-to-back frames.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Literal, Protocol

from ..errors import ProtocolError, RotatorError
from ..rotator import RotatorCaps
from .base import LinkError, RotatorDriver, check_limits

Variant = Literal["rot2prog", "md01", "rot1prog"]
VARIANTS: tuple[str, ...] = ("rot2prog", "md01", "rot1prog")

# --- command frame: 13 bytes  W H1 H2 H3 H4 PH V1 V2 V3 V4 PV K ' ' --------------------------
COMMAND_LEN = 13
FRAME_START = 0x57  # byte 0 of every frame: 'W'
FRAME_END = 0x20  # last byte of every frame: ' '
CMD_H = slice(1, 5)  # bytes 1..4: azimuth pulses as 4 ASCII digits (set only)
CMD_PH = 5  # byte 5: azimuth pulses per degree (the controller ignores it)
CMD_V = slice(6, 10)  # bytes 6..9: elevation pulses as 4 ASCII digits (set only)
CMD_PV = 10  # byte 10: elevation pulses per degree (ignored by the controller)
CMD_K = 11  # byte 11: the command code
K_STOP = 0x0F  # stop both axes; answered with a position frame
K_STATUS = 0x1F  # report the position; answered with a position frame
K_SET = 0x2F  # go to H, V; a Rot2Prog answers nothing, an MD-01/02 a position frame
K_MOVE = 0x14  # MD-01 only: move in the direction bits of H1 (not used by the driver)
ASCII_ZERO = 0x30  # set digits are ASCII '0'..'9'
OFFSET_DEG = 360.0  # angles travel as (360 + angle), so negative angles stay positive
MAX_COUNT = 9999  # four decimal digits

# --- response frame: 12 bytes  W H1 H2 H3 H4 PH V1 V2 V3 V4 PV ' ' ----------------------------
RESPONSE_LEN = 12
RSP_H = slice(1, 5)  # bytes 1..4: azimuth hundreds, tens, ones, tenths as raw values 0..9
RSP_PH = 5  # byte 5: the controller's azimuth pulses per degree
RSP_V = slice(6, 10)  # bytes 6..9: elevation digits, raw values 0..9
RSP_PV = 10  # byte 10: the controller's elevation pulses per degree
RSP_END = 11  # byte 11: ' '
# Rot1Prog answers 5 bytes  W H1 H2 H3 ' '  (whole degrees, azimuth only).
ROT1_RESPONSE_LEN = 5
ROT1_RSP_H = slice(1, 4)
ROT1_RSP_END = 4

# 1, 2, 4 per PROTOCOLS.md; 10 (0.1 deg) is accepted too because MD-02 firmware reports it and
# the independent `rot2prog` package accepts it. Four set digits cover 10 * (360 + 540) = 9000.
PULSES_PER_DEGREE: tuple[int, ...] = (1, 2, 4, 10)

DIGIT_BYTES = frozenset(range(ASCII_ZERO, ASCII_ZERO + 10))  # MD-01 debug lines start with these
MAX_DEBUG_LINE_BYTES = 256  # a debug line longer than this is noise, not firmware chatter
MAX_DEBUG_LINES = 16  # debug lines skipped before one reply before giving up


def hexdump(data: bytes) -> str:
    return data.hex(" ").upper() if data else "(nothing)"


# --- encoding -------------------------------------------------------------------------------


def _command(h_digits: bytes, ph: int, v_digits: bytes, pv: int, k: int) -> bytes:
    frame = bytes([FRAME_START]) + h_digits + bytes([ph]) + v_digits + bytes([pv, k, FRAME_END])
    assert len(frame) == COMMAND_LEN
    return frame


def _ascii_count(angle_deg: float, pulses_per_deg: int, axis: str) -> bytes:
    # Round to the nearest pulse; Hamlib truncates, which biases every command by up to a step.
    count = math.floor(pulses_per_deg * (OFFSET_DEG + angle_deg) + 0.5)
    if not 0 <= count <= MAX_COUNT:
        raise RotatorError(
            f"{axis} {angle_deg:g} deg cannot be sent to a Rot2Prog at {pulses_per_deg} pulses "
            f"per degree (it needs -360..{MAX_COUNT / pulses_per_deg - OFFSET_DEG:g} deg)"
        )
    return f"{count:04d}".encode("ascii")


def encode_set(az_deg: float, el_deg: float, ph: int, pv: int) -> bytes:
    """Rot2Prog set: H = PH * (360 + az), V = PV * (360 + el) as ASCII digits."""
    return _command(
        _ascii_count(az_deg, ph, "azimuth"), ph, _ascii_count(el_deg, pv, "elevation"), pv, K_SET
    )


def encode_rot1_set(az_deg: float) -> bytes:
    """Rot1Prog set: whole degrees (360 + az) in H1..H3, H4 '0', the rest zero (as Hamlib 902)."""
    whole = _ascii_count(az_deg, 1, "azimuth")[1:]  # 3 digits: hundreds, tens, ones
    return _command(whole + b"0", 0, bytes(4), 0, K_SET)


def encode_status() -> bytes:
    return _command(bytes(4), 0, bytes(4), 0, K_STATUS)


def encode_stop() -> bytes:
    return _command(bytes(4), 0, bytes(4), 0, K_STOP)


def encode_position(az_deg: float, el_deg: float, ph: int, pv: int) -> bytes:
    """A controller's position frame (the emulator's reply): tenths of a degree, raw digits."""
    return (
        bytes([FRAME_START])
        + _raw_tenths(az_deg)
        + bytes([ph])
        + _raw_tenths(el_deg)
        + bytes([pv, FRAME_END])
    )


def encode_rot1_position(az_deg: float) -> bytes:
    whole = min(max(math.floor(OFFSET_DEG + az_deg + 0.5), 0), 999)
    return bytes([FRAME_START, whole // 100, whole // 10 % 10, whole % 10, FRAME_END])


def _raw_tenths(angle_deg: float) -> bytes:
    tenths = min(max(math.floor((OFFSET_DEG + angle_deg) * 10.0 + 0.5), 0), MAX_COUNT)
    return bytes([tenths // 1000, tenths // 100 % 10, tenths // 10 % 10, tenths % 10])


# --- decoding -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Position:
    az_deg: float
    el_deg: float
    ph: int  # pulses per degree the controller reports (0 for Rot1Prog)
    pv: int


@dataclass(frozen=True)
class Command:
    """A command frame as a controller sees it; counts are in the controller's pulses."""

    k: int
    h_count: int
    v_count: int


def _bad(what: str, frame: bytes, why: str) -> ProtocolError:
    return ProtocolError(
        f"{what} {hexdump(frame)} is not valid: {why}; check the baud rate, the cable and "
        "that the controller variant (rot2prog, md01, rot1prog) is right"
    )


def _raw_digits(frame: bytes, where: slice, what: str) -> int:
    value = 0
    for i, b in zip(range(where.start, where.stop), frame[where], strict=True):
        if b > 9:
            raise _bad(what, frame, f"byte {i} is 0x{b:02X}, expected a digit value 0..9")
        value = value * 10 + b
    return value


def _framed(frame: bytes, length: int, end_at: int, what: str) -> None:
    if len(frame) != length:
        raise _bad(what, frame, f"it has {len(frame)} bytes, expected {length}")
    if frame[0] != FRAME_START:
        raise _bad(what, frame, f"byte 0 is 0x{frame[0]:02X}, expected 0x57 ('W')")
    if frame[end_at] != FRAME_END:
        raise _bad(what, frame, f"byte {end_at} is 0x{frame[end_at]:02X}, expected 0x20 (space)")


def decode_position(frame: bytes) -> Position:
    """A 12-byte Rot2Prog/MD-01 position frame; az = 100 H1 + 10 H2 + H3 + H4/10 - 360."""
    what = "Rot2Prog reply"
    _framed(frame, RESPONSE_LEN, RSP_END, what)
    az_tenths = _raw_digits(frame, RSP_H, what)
    el_tenths = _raw_digits(frame, RSP_V, what)
    ph, pv = frame[RSP_PH], frame[RSP_PV]
    for name, value in (("PH", ph), ("PV", pv)):
        if value not in PULSES_PER_DEGREE:
            raise _bad(
                what,
                frame,
                f"{name} = {value} pulses per degree, expected one of "
                f"{', '.join(map(str, PULSES_PER_DEGREE))}",
            )
    return Position(az_tenths / 10.0 - OFFSET_DEG, el_tenths / 10.0 - OFFSET_DEG, ph, pv)


def decode_rot1_position(frame: bytes) -> Position:
    what = "Rot1Prog reply"
    _framed(frame, ROT1_RESPONSE_LEN, ROT1_RSP_END, what)
    return Position(float(_raw_digits(frame, ROT1_RSP_H, what)) - OFFSET_DEG, 0.0, 0, 0)


def decode_command(frame: bytes, *, azimuth_only: bool = False) -> Command:
    """A 13-byte command as a controller decodes it (the emulator's side of the line).

    azimuth_only: a Rot1Prog, whose set leaves the elevation bytes zero.
    """
    what = "Rot2Prog command"
    _framed(frame, COMMAND_LEN, COMMAND_LEN - 1, what)
    k = frame[CMD_K]
    if k not in (K_STOP, K_STATUS, K_SET, K_MOVE):
        raise _bad(what, frame, f"command code K = 0x{k:02X} is unknown")
    if k != K_SET:
        return Command(k, 0, 0)
    v_count = 0 if azimuth_only else _ascii_count_value(frame, CMD_V, what)
    return Command(k, _ascii_count_value(frame, CMD_H, what), v_count)


def _ascii_count_value(frame: bytes, where: slice, what: str) -> int:
    digits = frame[where]
    if not all(b in DIGIT_BYTES for b in digits):
        raise _bad(what, frame, f"bytes {where.start}..{where.stop - 1} are not ASCII digits")
    return int(digits.decode("ascii"))


# --- transport ------------------------------------------------------------------------------


class Transport(Protocol):
    """A byte pipe to a controller: a serial port, a TCP socket or an in-memory double."""

    def write(self, data: bytes) -> None: ...

    def read(self, n: int) -> bytes:
        """Up to n bytes; fewer (maybe none) when the read timeout passes first."""
        ...

    def reset_input(self) -> None:
        """Drop bytes that arrived but were not read (a late reply to an earlier try)."""
        ...

    def close(self) -> None: ...


class SerialTransport:
    """pyserial's serial_for_url: a device (/dev/ttyUSB0, /dev/pts/3) or socket://host:port."""

    def __init__(self, url: str, baudrate: int = 600, timeout_s: float = 0.4) -> None:
        import serial  # imported here so the frame code above needs no serial library

        self.url = url
        try:
            self._port = serial.serial_for_url(
                url, baudrate=baudrate, timeout=timeout_s, write_timeout=timeout_s * 5
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkError(
                f"cannot open rotator port {url!r}: {exc}; check the device name "
                "(e.g. /dev/ttyUSB0) or use socket://HOST:PORT for a TCP controller"
            ) from None
        self._serial_error = serial.SerialException

    def write(self, data: bytes) -> None:
        try:
            self._port.write(data)
            self._port.flush()
        except (self._serial_error, OSError) as exc:
            raise LinkError(f"writing to rotator port {self.url!r} failed: {exc}") from None

    def read(self, n: int) -> bytes:
        try:
            return bytes(self._port.read(n))
        except (self._serial_error, OSError) as exc:
            raise LinkError(f"reading from rotator port {self.url!r} failed: {exc}") from None

    def reset_input(self) -> None:
        import termios  # tcflush on a pty whose other end died raises termios.error, no OSError

        try:
            self._port.reset_input_buffer()
        except (self._serial_error, OSError, termios.error) as exc:
            raise LinkError(f"rotator port {self.url!r} failed: {exc}") from None

    def close(self) -> None:
        self._port.close()


# --- driver ---------------------------------------------------------------------------------

DEFAULT_BAUD: dict[str, int] = {"rot2prog": 600, "md01": 600, "rot1prog": 1200}


class Rot2ProgDriver(RotatorDriver):
    """Drives a SPID controller through a Transport.

    pulses_per_degree: (PH, PV) as configured on the controller, or None to read them from the
    first status reply (as Hamlib does when az_resolution/el_resolution are 0).
    """

    def __init__(
        self,
        transport: Transport,
        caps: RotatorCaps,
        *,
        variant: Variant = "rot2prog",
        pulses_per_degree: tuple[int, int] | None = None,
        retries: int = 3,
        post_write_s: float = 0.3,
        where: str = "",
    ) -> None:
        if variant not in VARIANTS:
            raise RotatorError(
                f"controller variant {variant!r} is unknown; use one of {', '.join(VARIANTS)}"
            )
        if pulses_per_degree is not None:
            for p in pulses_per_degree:
                if p not in PULSES_PER_DEGREE:
                    raise RotatorError(
                        f"pulses per degree {p!r} is not one of "
                        f"{', '.join(map(str, PULSES_PER_DEGREE))}"
                    )
        self.transport = transport
        self.caps = caps
        self.variant: Variant = variant
        self.pulses_per_degree = pulses_per_degree
        self.retries = retries
        self.post_write_s = post_write_s
        self.where = where or getattr(transport, "url", "the rotator port")
        self._closed = False

    @classmethod
    def open(
        cls,
        url: str,
        caps: RotatorCaps,
        *,
        variant: Variant = "rot2prog",
        baudrate: int | None = None,
        timeout_s: float = 0.4,
        **options: object,
    ) -> Rot2ProgDriver:
        transport = SerialTransport(url, baudrate or DEFAULT_BAUD.get(variant, 600), timeout_s)
        return cls(transport, caps, variant=variant, where=url, **options)  # type: ignore[arg-type]

    # -- the interface --

    def set_position(self, az_deg: float, el_deg: float) -> None:
        if self.variant == "rot1prog":
            check_limits(self.caps, az_deg, el_deg, azimuth_only=True)
            self._send(encode_rot1_set(az_deg))
            return
        check_limits(self.caps, az_deg, el_deg)
        ph, pv = self._resolution()
        frame = encode_set(az_deg, el_deg, ph, pv)
        if self.variant == "md01":
            self.transport.reset_input()
            self.transport.write(frame)
            self._read_reply("set")  # MD-01/02 answer a set with a position frame
        else:
            self._send(frame)

    def get_position(self) -> tuple[float, float]:
        pos = self._query(encode_status(), "status")
        return pos.az_deg, pos.el_deg

    def status(self) -> Position:
        """The full status reply, including the controller's PH/PV."""
        return self._query(encode_status(), "status")

    def stop(self) -> tuple[float, float] | None:
        pos = self._query(encode_stop(), "stop")
        return pos.az_deg, pos.el_deg

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.transport.close()

    # -- exchanges --

    def _resolution(self) -> tuple[int, int]:
        if self.pulses_per_degree is None:
            pos = self.status()
            self.pulses_per_degree = (pos.ph, pos.pv)
        return self.pulses_per_degree

    def _send(self, frame: bytes) -> None:
        self.transport.write(frame)
        if self.post_write_s > 0.0:
            time.sleep(self.post_write_s)

    def _query(self, frame: bytes, what: str) -> Position:
        """Write a command and read its position reply, retrying like Hamlib (fresh input)."""
        error: ProtocolError | None = None
        for _ in range(1 + self.retries):
            self.transport.reset_input()
            self.transport.write(frame)
            try:
                return self._read_reply(what)
            except ProtocolError as exc:  # LinkError (no reply) included
                error = exc
        assert error is not None
        if isinstance(error, LinkError):
            raise LinkError(f"{error} ({1 + self.retries} tries)") from None
        raise error

    def _read_reply(self, what: str) -> Position:
        length = ROT1_RESPONSE_LEN if self.variant == "rot1prog" else RESPONSE_LEN
        for _ in range(MAX_DEBUG_LINES + 1):
            first = self.transport.read(1)
            if not first:
                raise self._no_reply(what, b"")
            if first[0] == FRAME_START:
                frame = first + self.transport.read(length - 1)
                if len(frame) < length:
                    raise self._no_reply(what, frame)
                if self.variant == "rot1prog":
                    return decode_rot1_position(frame)
                return decode_position(frame)
            if self.variant == "md01" and first[0] in DIGIT_BYTES:
                self._skip_debug_line(first)
                continue
            junk = first + self.transport.read(length - 1)
            raise _bad(f"{self.variant} reply to {what}", junk, "byte 0 is not 0x57 ('W')")
        raise ProtocolError(
            f"{self.where}: more than {MAX_DEBUG_LINES} MD-01 debug lines before a reply to "
            f"{what}; turn the controller's debug output off"
        )

    def _skip_debug_line(self, first: bytes) -> None:
        line = bytearray(first)
        while not line.endswith(b"\n"):
            b = self.transport.read(1)
            if not b:
                raise self._no_reply("debug line", bytes(line))
            line += b
            if len(line) > MAX_DEBUG_LINE_BYTES:
                raise _bad(
                    "MD-01 debug line",
                    bytes(line[:32]),
                    f"no line end within {MAX_DEBUG_LINE_BYTES} bytes",
                )

    def _no_reply(self, what: str, got: bytes) -> LinkError:
        return LinkError(
            f"{self.where}: no complete {self.variant} reply to {what} (got {hexdump(got)}); "
            "check the cable, the port, the baud rate and that the controller is on"
        )


def quantise_to_pulses(angle_deg: float, pulses_per_deg: int) -> float:
    """The angle a controller with this resolution actually goes to."""
    return math.floor(angle_deg * pulses_per_deg + 0.5) / pulses_per_deg
