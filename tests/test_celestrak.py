"""CelesTrak GP fetching against a real HTTP server on loopback, with the on-disk cache."""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import urllib.parse
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from leosteer.elements import fetch_celestrak, parse_tle, read_elements
from leosteer.errors import ElementsError

IRIDIUM_148 = (
    "IRIDIUM 148             \r\n"
    "1 43255U 18030G   23085.19337185  .00000743  00000+0  25824-3 0  9993\r\n"
    "2 43255  86.3946  63.1832 0002481  85.8568 274.2912 14.34220175261190\r\n"
)
LUCKY_7 = (
    "LUCKY-7                 \r\n"
    "1 44406U 19038W   23085.19471330  .00019247  00000+0  85508-3 0  9996\r\n"
    "2 44406  97.6759  62.2750 0017809 231.2985 128.6658 15.21438257205696\r\n"
)
# CelesTrak answers an unknown group or catalog number with this text and HTTP 200.
NO_GP_DATA = "No GP data found"
TWO_HOURS_S = 2 * 3600.0


@dataclass
class FakeCelesTrak:
    """What the loopback server serves, and the queries it has seen."""

    groups: dict[str, str] = field(default_factory=dict)
    catalog: dict[str, str] = field(default_factory=dict)
    queries: list[dict[str, str]] = field(default_factory=list)
    status: int = 200

    def answer(self, path: str) -> tuple[int, str]:
        query = dict(urllib.parse.parse_qsl(urllib.parse.urlsplit(path).query))
        self.queries.append(query)
        if self.status != 200:
            return self.status, "Internal Server Error"
        if "GROUP" in query:
            return 200, self.groups.get(query["GROUP"], NO_GP_DATA)
        return 200, self.catalog.get(query.get("CATNR", ""), NO_GP_DATA)


@dataclass
class Server:
    fake: FakeCelesTrak
    url: str
    httpd: ThreadingHTTPServer


def _handler(fake: FakeCelesTrak) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # noqa: N802 - http.server's name
            status, body = fake.answer(self.path)
            data = body.encode()
            self.send_response(status)
            self.send_header("Content-Type", "text/plain; charset=utf-8")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def log_message(self, format: str, *args: object) -> None:  # noqa: A002
            pass  # keep pytest's output clean

    return Handler


@pytest.fixture
def server() -> Iterator[Server]:
    fake = FakeCelesTrak(groups={"cubesats": IRIDIUM_148 + LUCKY_7}, catalog={"43255": IRIDIUM_148})
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), _handler(fake))
    # A short poll interval keeps shutdown() (and each test's teardown) fast.
    thread = threading.Thread(target=httpd.serve_forever, args=(0.02,), daemon=True)
    thread.start()
    port = httpd.server_address[1]
    try:
        yield Server(fake, f"http://127.0.0.1:{port}/NORAD/elements/gp.php", httpd)
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join(timeout=5)


@pytest.fixture
def dead_url() -> str:
    # A loopback port that was free a moment ago: connections to it are refused.
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    return f"http://127.0.0.1:{port}/NORAD/elements/gp.php"


def _age(path: Path, age_s: float) -> None:
    stamp = time.time() - age_s
    os.utime(path, (stamp, stamp))


def test_group_download(server: Server, tmp_path: Path) -> None:
    path, age_s = fetch_celestrak(group="cubesats", cache_dir=tmp_path, base_url=server.url)
    assert age_s == 0.0
    assert path.parent == tmp_path
    assert server.fake.queries == [{"GROUP": "cubesats", "FORMAT": "tle"}]
    assert [s.name for s in read_elements(path)] == ["IRIDIUM 148", "LUCKY-7"]
    # Written atomically: the cache file alone, no temporary file left beside it.
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def test_catalog_number_download(server: Server, tmp_path: Path) -> None:
    path, _ = fetch_celestrak(norad_id=43255, cache_dir=tmp_path, base_url=server.url)
    assert server.fake.queries == [{"CATNR": "43255", "FORMAT": "tle"}]
    assert [s.norad_id for s in read_elements(path)] == [43255]


def test_cache_hit_does_not_contact_the_server(server: Server, tmp_path: Path) -> None:
    first, _ = fetch_celestrak(group="cubesats", cache_dir=tmp_path, base_url=server.url)
    _age(first, 600.0)
    second, age_s = fetch_celestrak(group="cubesats", cache_dir=tmp_path, base_url=server.url)
    assert second == first
    assert age_s == pytest.approx(600.0, abs=5.0)
    assert len(server.fake.queries) == 1


def test_expired_cache_is_downloaded_again(server: Server, tmp_path: Path) -> None:
    path, _ = fetch_celestrak(group="cubesats", cache_dir=tmp_path, base_url=server.url)
    _age(path, TWO_HOURS_S + 60.0)
    server.fake.groups["cubesats"] = LUCKY_7  # the group changed upstream
    again, age_s = fetch_celestrak(group="cubesats", cache_dir=tmp_path, base_url=server.url)
    assert (again, age_s) == (path, 0.0)
    assert len(server.fake.queries) == 2
    assert [s.name for s in read_elements(again)] == ["LUCKY-7"]
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def test_max_age_is_honoured(server: Server, tmp_path: Path) -> None:
    path, _ = fetch_celestrak(group="cubesats", cache_dir=tmp_path, base_url=server.url)
    _age(path, 120.0)
    fetch_celestrak(group="cubesats", cache_dir=tmp_path, base_url=server.url, max_age_s=60.0)
    assert len(server.fake.queries) == 2


def test_no_gp_data_is_an_error_and_keeps_the_cache(server: Server, tmp_path: Path) -> None:
    with pytest.raises(ElementsError, match=r"'No GP data found' for group 'cubesat'.*--tle"):
        fetch_celestrak(group="cubesat", cache_dir=tmp_path, base_url=server.url)
    assert list(tmp_path.iterdir()) == []
    path, _ = fetch_celestrak(group="cubesats", cache_dir=tmp_path, base_url=server.url)
    _age(path, TWO_HOURS_S + 60.0)
    server.fake.groups["cubesats"] = NO_GP_DATA
    with pytest.raises(ElementsError, match="No GP data found"):
        fetch_celestrak(group="cubesats", cache_dir=tmp_path, base_url=server.url)
    assert len(parse_tle(path.read_text())) == 2  # the old cache was not replaced


def test_unknown_catalog_number(server: Server, tmp_path: Path) -> None:
    with pytest.raises(ElementsError, match=r"'No GP data found' for NORAD id 99999"):
        fetch_celestrak(norad_id=99999, cache_dir=tmp_path, base_url=server.url)


def test_invalid_body_is_not_cached(server: Server, tmp_path: Path) -> None:
    server.fake.groups["broken"] = IRIDIUM_148[:80]
    with pytest.raises(ElementsError, match="is not valid TLE text"):
        fetch_celestrak(group="broken", cache_dir=tmp_path, base_url=server.url)
    assert list(tmp_path.iterdir()) == []


def test_server_down_with_cache_uses_it(
    server: Server, tmp_path: Path, dead_url: str, caplog: pytest.LogCaptureFixture
) -> None:
    path, _ = fetch_celestrak(group="cubesats", cache_dir=tmp_path, base_url=server.url)
    _age(path, 3 * 3600.0)
    with caplog.at_level(logging.WARNING, logger="leosteer"):
        cached, age_s = fetch_celestrak(
            group="cubesats", cache_dir=tmp_path, base_url=dead_url, timeout_s=5.0
        )
    assert cached == path
    assert age_s == pytest.approx(3 * 3600.0, abs=5.0)
    assert "using the cached copy" in caplog.text and "3.0 h old" in caplog.text


def test_server_error_with_cache_uses_it(server: Server, tmp_path: Path) -> None:
    path, _ = fetch_celestrak(group="cubesats", cache_dir=tmp_path, base_url=server.url)
    _age(path, 3 * 3600.0)
    server.fake.status = 503
    cached, age_s = fetch_celestrak(group="cubesats", cache_dir=tmp_path, base_url=server.url)
    assert cached == path and age_s > TWO_HOURS_S
    assert len(parse_tle(path.read_text())) == 2


def test_server_down_without_cache(tmp_path: Path, dead_url: str) -> None:
    with pytest.raises(ElementsError, match=r"could not download .*no cached copy.*--tle"):
        fetch_celestrak(group="cubesats", cache_dir=tmp_path, base_url=dead_url, timeout_s=5.0)


def test_default_cache_dir_follows_xdg(
    server: Server, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    path, _ = fetch_celestrak(group="cubesats", base_url=server.url)
    assert path.parent == tmp_path / "xdg" / "leosteer"


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({}, "exactly one of"),
        ({"group": "active", "norad_id": 25544}, "exactly one of"),
        ({"group": "act ive&x=1"}, "group 'act ive&x=1' has characters"),
        ({"norad_id": 0}, "NORAD id 0 is outside 1..339999"),
    ],
)
def test_bad_queries(tmp_path: Path, kwargs: dict[str, object], pattern: str) -> None:
    with pytest.raises(ElementsError, match=pattern):
        fetch_celestrak(cache_dir=tmp_path, base_url="http://127.0.0.1:9/", **kwargs)  # type: ignore[arg-type]
