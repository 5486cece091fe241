"""A client for Hamlib's rotctld (TCP, default port 4533): any Hamlib rotator, one interface.

Plain protocol, one command a line: `P az el` -> `RPRT n`, `p` -> two lines (az, el) or
`RPRT -n`, `S`, `K` -> `RPRT n`, `_` -> one info line. Negative RPRT codes are Hamlib's
rig_errcode_e (include/hamlib/rig.h), named below so a user sees RIG_EINVAL, not -1.
Hamlib 4.5 answers a position outside its limits with RIG_EINVAL (-1); later versions with
RIG_ELIMIT (-21). Either way the driver refuses such positions first, from the caps.

A broken connection (rotctld restarted, network hiccup) is retried with a bounded number of
reconnects, resending the command: every command here is idempotent (go to, report, stop, park).
"""

from __future__ import annotations

import math
import socket
import time

from ..errors import LeosteerError, ProtocolError
from ..rotator import RotatorCaps
from .base import LinkError, RotatorDriver, check_limits

DEFAULT_PORT = 4533
MAX_LINE_BYTES = 1024  # rotctld's answers are short; a longer line is not rotctld

# Hamlib rig_errcode_e: code -> (name, meaning). The codes are negated on the wire.
HAMLIB_ERRORS: dict[int, tuple[str, str]] = {
    1: ("RIG_EINVAL", "invalid parameter (Hamlib 4.5: also a position outside its limits)"),
    2: ("RIG_ECONF", "invalid configuration (serial port settings)"),
    3: ("RIG_ENOMEM", "out of memory"),
    4: ("RIG_ENIMPL", "function not implemented for this rotator"),
    5: ("RIG_ETIMEOUT", "the rotator controller did not answer rotctld in time"),
    6: ("RIG_EIO", "input/output error between rotctld and the controller"),
    7: ("RIG_EINTERNAL", "internal Hamlib error"),
    8: ("RIG_EPROTO", "protocol error between rotctld and the controller"),
    9: ("RIG_ERJCTED", "command rejected by the rotator"),
    10: ("RIG_ETRUNC", "argument truncated"),
    11: ("RIG_ENAVAIL", "function not available on this rotator"),
    12: ("RIG_ENTARGET", "target not available"),
    13: ("RIG_BUSERROR", "bus error"),
    14: ("RIG_BUSBUSY", "bus collision"),
    15: ("RIG_EARG", "invalid argument"),
    16: ("RIG_EVFO", "invalid VFO"),
    17: ("RIG_EDOM", "argument out of domain"),
    18: ("RIG_EDEPRECATED", "function deprecated"),
    19: ("RIG_ESECURITY", "security error"),
    20: ("RIG_EPOWER", "rotator not powered on"),
    21: ("RIG_ELIMIT", "limit exceeded"),
    22: ("RIG_EACCESS", "access denied"),
}
# Codes meaning "this rotator has no such function": park then falls back to the caps' position.
_NOT_AVAILABLE = {4, 11}


class HamlibError(LeosteerError):
    """rotctld answered a command with a negative RPRT code."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code  # positive: 1 is RIG_EINVAL

    @property
    def name(self) -> str:
        return HAMLIB_ERRORS.get(self.code, (f"RIG_E{self.code}", ""))[0]


class RotctldDriver(RotatorDriver):
    """Talks to `rotctld -m MODEL ... -T HOST -t PORT`; limits come from the caps."""

    def __init__(
        self,
        caps: RotatorCaps,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        *,
        timeout_s: float = 3.0,
        reconnects: int = 3,
        reconnect_delay_s: float = 0.5,
    ) -> None:
        self.caps = caps
        self.host = host
        self.port = port
        self.timeout_s = timeout_s  # rotctld itself waits up to ~1.6 s on a SPID that is silent
        self.reconnects = reconnects
        self.reconnect_delay_s = reconnect_delay_s
        self._sock: socket.socket | None = None
        self._buf = bytearray()
        self._connect()

    @property
    def where(self) -> str:
        return f"rotctld at {self.host}:{self.port}"

    # -- the interface --

    def set_position(self, az_deg: float, el_deg: float) -> None:
        check_limits(self.caps, az_deg, el_deg)
        self._expect_ok(f"P {az_deg:.2f} {el_deg:.2f}")

    def get_position(self) -> tuple[float, float]:
        lines = self._exchange("p", 2)
        return self._angle(lines[0], "azimuth"), self._angle(lines[1], "elevation")

    def stop(self) -> tuple[float, float] | None:
        self._expect_ok("S")
        return None  # rotctld's stop answers only RPRT

    def park(self) -> None:
        """Hamlib's park where the backend has one, else the caps' park position."""
        try:
            self._expect_ok("K")
        except HamlibError as exc:
            if exc.code not in _NOT_AVAILABLE:
                raise
            super().park()

    def info(self) -> str:
        return self._exchange("_", 1)[0]

    def close(self) -> None:
        if self._sock is not None:
            try:
                self._sock.sendall(b"q\n")
            except OSError:
                pass
            self._sock.close()
            self._sock = None

    # -- the exchange --

    def _connect(self) -> None:
        try:
            self._sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
        except OSError as exc:
            raise LinkError(
                f"cannot connect to {self.where}: {exc.strerror or exc}; start it with "
                f"`rotctld -m MODEL -r PORT -T {self.host} -t {self.port}` or fix --rotctld"
            ) from None
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._buf.clear()

    def _expect_ok(self, command: str) -> None:
        self._exchange(command, 0)

    def _exchange(self, command: str, n_lines: int) -> list[str]:
        """Send a command; its n_lines of answer, or its RPRT (0 when n_lines is 0)."""
        last: Exception | None = None
        for attempt in range(self.reconnects + 1):
            try:
                return self._once(command, n_lines)
            except (OSError, LinkError) as exc:  # socket.timeout is an OSError
                last = exc
                self.close()
                if attempt == self.reconnects:
                    break
                time.sleep(self.reconnect_delay_s * (attempt + 1))
                try:
                    self._connect()
                except LinkError as again:
                    last = again
        raise LinkError(
            f"lost the connection to {self.where} ({last}); gave up after {self.reconnects} "
            "reconnects. Check that rotctld is still running and its controller is connected"
        ) from None

    def _once(self, command: str, n_lines: int) -> list[str]:
        if self._sock is None:
            self._connect()
        assert self._sock is not None
        self._sock.sendall(command.encode("ascii") + b"\n")
        first = self._line()
        if first.startswith("RPRT"):
            self._check_rprt(first, command)
            if n_lines == 0:
                return []
            raise ProtocolError(
                f"{self.where} answered {first!r} to {command!r}, expected {n_lines} value line(s)"
            )
        if n_lines == 0:
            raise ProtocolError(
                f"{self.where} answered {first!r} to {command!r}, expected "
                "'RPRT 0'; is that port really rotctld?"
            )
        return [first] + [self._line() for _ in range(n_lines - 1)]

    def _line(self) -> str:
        assert self._sock is not None
        while b"\n" not in self._buf:
            if len(self._buf) > MAX_LINE_BYTES:
                raise ProtocolError(
                    f"{self.where} sent {bytes(self._buf[:60])!r}... with no "
                    "line end; is that port really rotctld?"
                )
            chunk = self._sock.recv(4096)
            if not chunk:
                raise LinkError(f"{self.where} closed the connection")
            self._buf += chunk
        raw, _, rest = bytes(self._buf).partition(b"\n")
        self._buf = bytearray(rest)
        return raw.decode("ascii", errors="replace").strip()

    def _check_rprt(self, line: str, command: str) -> None:
        try:
            code = -int(line.split()[1])
        except (IndexError, ValueError):
            raise ProtocolError(
                f"{self.where} answered {line!r} to {command!r}; expected 'RPRT <number>'"
            ) from None
        if code == 0:
            return
        name, meaning = HAMLIB_ERRORS.get(code, (f"RIG_E{code}", "unknown Hamlib error"))
        raise HamlibError(
            f"{self.where} refused {command!r}: RPRT {-code} ({name}: {meaning})", code
        )

    def _angle(self, text: str, axis: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise ProtocolError(
                f"{self.where} reported {axis} {text!r}, expected a number of "
                "degrees; is that port really rotctld?"
            )
        return value
