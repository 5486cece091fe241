"""The rotctld client against a scripted stand-in server (the real rotctld: test_hamlib_peer.py)."""

from __future__ import annotations

import socket
import threading
from collections.abc import Callable, Iterator

import pytest

from leosteer.drivers.base import LinkError
from leosteer.drivers.rotctld import HamlibError, RotctldDriver
from leosteer.errors import ProtocolError, RotatorError
from leosteer.rotator import preset

DUMMY = preset("hamlib-dummy")
SHORT_TIMEOUT_S = 0.5  # the stand-in answers at once; only the silent case waits this long


class FakeRotctld:
    """Answers each line with answer(line); `drop_after` closes connections after N lines."""

    def __init__(self, answer: Callable[[str], bytes | None]) -> None:
        self.answer = answer
        self.lines: list[str] = []
        self.connections = 0
        self.drop_after: int | None = None
        self.srv = socket.create_server(("127.0.0.1", 0))
        self.port = self.srv.getsockname()[1]
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.srv.accept()
            except OSError:
                return
            self.connections += 1
            threading.Thread(target=self._client, args=(conn,), daemon=True).start()

    def _client(self, conn: socket.socket) -> None:
        try:
            self._converse(conn)
        except OSError:
            pass  # the client hung up first (the tests drop links on purpose)

    def _converse(self, conn: socket.socket) -> None:
        served = 0
        with conn, conn.makefile("rb") as f:
            for raw in f:
                line = raw.decode().strip()
                self.lines.append(line)
                if self.drop_after is not None and served >= self.drop_after:
                    self.drop_after = None  # drop once, then behave
                    return
                served += 1
                reply = self.answer(line)
                if reply:
                    conn.sendall(reply)

    def close(self) -> None:
        self.srv.close()


def standard(line: str) -> bytes | None:
    if line == "p":
        return b"12.50\n34.00\n"
    if line.startswith("P "):
        az, el = map(float, line.split()[1:])
        return b"RPRT -9\n" if az == 99.0 else b"RPRT 0\n"
    if line in ("S", "K"):
        return b"RPRT 0\n"
    if line == "_":
        return b"Dummy rotator\n"
    return None


@pytest.fixture
def fake() -> Iterator[FakeRotctld]:
    server = FakeRotctld(standard)
    yield server
    server.close()


def _client(server: FakeRotctld, **kw) -> RotctldDriver:
    kw.setdefault("timeout_s", SHORT_TIMEOUT_S)
    kw.setdefault("reconnect_delay_s", 0.01)
    return RotctldDriver(DUMMY, "127.0.0.1", server.port, **kw)


def test_plain_protocol(fake: FakeRotctld) -> None:
    with _client(fake) as drv:
        drv.set_position(10.0, 20.0)
        assert drv.get_position() == (12.5, 34.0)
        assert drv.stop() is None
        drv.park()
        assert drv.info() == "Dummy rotator"
    assert fake.lines[:5] == ["P 10.00 20.00", "p", "S", "K", "_"]


def test_rprt_codes_are_named(fake: FakeRotctld) -> None:
    with _client(fake) as drv, pytest.raises(HamlibError, match=r"RPRT -9 \(RIG_ERJCTED") as info:
        drv.set_position(99.0, 0.0)
    assert info.value.code == 9 and info.value.name == "RIG_ERJCTED"


def test_limits_are_refused_before_the_wire(fake: FakeRotctld) -> None:
    with _client(fake) as drv:
        with pytest.raises(RotatorError, match="outside the hamlib-dummy limits"):
            drv.set_position(0.0, 91.0)
        with pytest.raises(RotatorError):
            drv.set_position(451.0, 0.0)
    assert not any(line.startswith("P") for line in fake.lines)


def test_park_falls_back_to_the_caps_position_when_rotctld_has_none() -> None:
    server = FakeRotctld(lambda line: b"RPRT -11\n" if line == "K" else b"RPRT 0\n")
    try:
        with _client(server) as drv:
            drv.park()
        assert server.lines[:2] == ["K", f"P {DUMMY.park_az_deg:.2f} {DUMMY.park_el_deg:.2f}"]
    finally:
        server.close()


def test_reconnects_after_a_dropped_connection(fake: FakeRotctld) -> None:
    fake.drop_after = 1
    with _client(fake) as drv:
        assert drv.get_position() == (12.5, 34.0)
        assert drv.get_position() == (12.5, 34.0)  # dropped, reconnected, resent
    assert fake.connections == 2


def test_gives_up_after_bounded_reconnects() -> None:
    server = FakeRotctld(standard)
    drv = _client(server, reconnects=2)
    server.close()
    drv._sock.close()  # type: ignore[union-attr]  # the server is gone and so is the link
    with pytest.raises(LinkError, match="gave up after 2 reconnects"):
        drv.get_position()


def test_silent_server_is_a_link_error() -> None:
    server = FakeRotctld(lambda line: None)
    try:
        with pytest.raises(LinkError, match="lost the connection"):
            _client(server, reconnects=1).get_position()
    finally:
        server.close()


def test_connection_refused_says_how_to_start_rotctld() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # nothing listens here once the socket closes
    with pytest.raises(LinkError, match="start it with `rotctld"):
        RotctldDriver(DUMMY, "127.0.0.1", port, timeout_s=SHORT_TIMEOUT_S)


@pytest.mark.parametrize("reply", [b"hello\nworld\n", b"RPRT 0\n", b"RPRT x\n", b"nan\n1\n"])
def test_garbage_answers_are_protocol_errors(reply: bytes) -> None:
    server = FakeRotctld(lambda line: reply)
    try:
        with _client(server) as drv, pytest.raises(ProtocolError):
            drv.get_position()
    finally:
        server.close()
