"""The command line: contracts, output files, and every bad input of the issues."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from leosteer.cli import run

from .conftest import TLE_DIR

REF = ["--satellite", "IRIDIUM 148", "--station", "50.10277778,14.39222222,243",
       "--start", "2023-03-24T00:00:00Z", "--end", "2023-03-27T00:00:00Z"]
PLAN = ["plan", *REF, "--rotator", "spid-ras", "--beamwidth", "10"]


def cli(capsys, *args: str) -> tuple[int, str, str]:
    code = run(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def assert_clear_error(capsys, args, *fragments, output=None):
    code, out, err = cli(capsys, *args)
    assert code == 2, (code, out, err)
    assert "Traceback" not in err + out
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert lines and lines[0].startswith("error:"), err
    for fragment in fragments:
        assert fragment in err, (fragment, err)
    if output is not None:
        assert not output.exists()


def test_passes_json_contract(capsys):
    code, out, _ = cli(capsys, "passes", *REF, "--format", "json")
    assert code == 0
    doc = json.loads(out)
    assert set(doc) == {"satellite", "station", "passes"}
    assert len(doc["passes"]) == 22
    assert doc["passes"][0]["aos"] == "2023-03-24T01:12:42Z"


def test_passes_csv_and_output_file(capsys, tmp_path):
    target = tmp_path / "p.csv"
    code, _, _ = cli(capsys, "passes", *REF, "--format", "csv", "-o", str(target))
    assert code == 0
    rows = target.read_text().splitlines()
    assert rows[0].startswith("aos,tca,los") and len(rows) == 23
    assert not list(tmp_path.glob(".*tmp"))


def test_plan_json_per_pass_recommendation(capsys):
    code, out, _ = cli(capsys, *PLAN, "--format", "json")
    assert code == 0
    doc = json.loads(out)
    assert len(doc["passes"]) == 22
    assert all(p["recommended"] in ("normal", "flip", "lead") for p in doc["passes"])


def test_simulate_writes_the_timeseries_columns(capsys, tmp_path):
    ts = tmp_path / "ts.csv"
    code, _, _ = cli(capsys, "simulate", *REF, "--rotator", "spid-ras", "--beamwidth", "10",
                     "--strategy", "normal", "--pass", "2", "--timeseries", str(ts))
    assert code == 0
    lines = ts.read_text().splitlines()
    assert lines[0] == ("time_utc,target_az_deg,target_el_deg,range_km,antenna_az_deg,"
                        "antenna_el_deg,error_deg,in_beam,pointing_loss_db")
    assert len(lines) == 1 + 909  # 908 s pass at 1 Hz, both ends included


def test_station_config_file(capsys, tmp_path):
    cfg = tmp_path / "station.toml"
    cfg.write_text('[station]\nlatitude_deg = 50.10277778\nlongitude_deg = 14.39222222\n'
                   'altitude_m = 243\n[rotator]\nbase = "spid-ras"\n[antenna]\n'
                   'beamwidth_deg = 10\n')
    code, out, _ = cli(capsys, "plan", "--satellite", "IRIDIUM 148", "--config", str(cfg),
                       "--start", "2023-03-24T00:00:00Z", "--duration", "24", "--format", "json")
    assert code == 0
    assert json.loads(out)["rotator"]["name"] == "spid-ras"


def test_rotators_lists_presets(capsys):
    code, out, _ = cli(capsys, "rotators")
    assert code == 0 and "spid-ras" in out and "yaesu-g5500" in out


def write(tmp_path, name, content, mode="w"):
    p = tmp_path / name
    if mode == "wb":
        p.write_bytes(content)
    else:
        p.write_text(content)
    return str(p)


GOOD = (TLE_DIR / "iridium148_2023-085.tle").read_text().splitlines()


@pytest.mark.parametrize("case, tle_text, fragments", [
    ("bad checksum", "\n".join([GOOD[0], GOOD[1][:-1] + "0", GOOD[2]]), ["checksum", "line 2"]),
    ("truncated line", "\n".join([GOOD[0], GOOD[1], GOOD[2][:40]]), ["line 3"]),
    ("empty file", "", ["empty"]),
])
def test_bad_elements(capsys, tmp_path, case, tle_text, fragments):
    path = write(tmp_path, "bad.tle", tle_text)
    out = tmp_path / "out.json"
    assert_clear_error(capsys, ["passes", "--tle", path, *REF[:2], *REF[2:], "-o", str(out)],
                       *fragments, output=out)


def test_binary_and_missing_files(capsys, tmp_path):
    path = write(tmp_path, "bin.tle", b"\x00\x01\x02\xff" * 50, mode="wb")
    assert_clear_error(capsys, ["passes", "--tle", path, *REF], "bin.tle")
    assert_clear_error(capsys, ["passes", "--tle", str(tmp_path / "nope.tle"), *REF],
                       "nope.tle")


@pytest.mark.parametrize("args, fragments", [
    (["--satellite", "IRIDUM 148"], ["IRIDIUM 148"]),  # unknown: suggests the closest
    (["--satellite", "IRIDIUM"], ["IRIDIUM 148"]),  # ambiguous: lists candidates
    (["--station", "95,14"], ["latitude 95", "-90..90"]),
    (["--station", "north,east"], ["not numbers"]),
    (["--start", "2023-03-25T00:00:00Z", "--end", "2023-03-24T00:00:00Z"], ["not after"]),
    (["--start", "yesterday"], ["ISO 8601"]),
    (["--start", "2023-01-01T00:00:00Z", "--end", "2024-06-01T00:00:00Z"], ["366 days"]),
])
def test_bad_window_station_satellite(capsys, tmp_path, args, fragments):
    base = dict(zip(REF[::2], REF[1::2], strict=True))
    for flag, value in zip(args[::2], args[1::2], strict=True):
        base[flag] = value
    argv = ["passes"] + [x for kv in base.items() for x in kv]
    out = tmp_path / "o.txt"
    assert_clear_error(capsys, [*argv, "-o", str(out)], *fragments, output=out)


def test_malformed_horizon_mask(capsys, tmp_path):
    mask = write(tmp_path, "mask.csv", "azimuth_deg,min_elevation_deg\n0,5\n90,abc\n")
    assert_clear_error(capsys, ["passes", *REF, "--horizon", mask], "mask.csv line 3")


@pytest.mark.parametrize("args, fragments", [
    (["--rotator", "spid-rsa"], ["spid-ras", "hamlib-dummy"]),
    (["--az-rate", "0"], ["azimuth rate", "positive"]),
    (["--el-rate", "-2"], ["elevation rate", "positive"]),
    (["--resolution", "0"], ["resolution", "positive"]),
    (["--az-range", "540:-180"], ["inverted", "MIN < MAX"]),
    (["--beamwidth", "0"], ["(0, 180]"]),
    (["--beamwidth", "200"], ["(0, 180]"]),
    (["--sample-rate", "500"], ["(0, 100]"]),
    (["--strategies", "normal,zigzag"], ["zigzag", "normal, flip"]),
])
def test_bad_rotator_and_plan_options(capsys, args, fragments):
    argv = list(PLAN)
    for flag, value in zip(args[::2], args[1::2], strict=True):
        if flag in argv:
            argv[argv.index(flag) + 1] = value
        else:
            argv += [flag, value]
    assert_clear_error(capsys, argv, *fragments)


def test_malformed_toml_names_file_and_line(capsys, tmp_path):
    bad = write(tmp_path, "rot.toml", "[rotator]\nbase = \"spid-ras\"\naz_rate_deg_s = = 1\n")
    assert_clear_error(capsys, [*PLAN[:-4], "--rotator", bad, "--beamwidth", "10"],
                       "rot.toml", "line 3")


def test_console_script_runs_and_exits_2_without_traceback():
    proc = subprocess.run([sys.executable, "-m", "leosteer", "passes", *REF[:2],
                           "--station", "50,14,99999"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "altitude" in proc.stderr


def test_far_window_warns_about_the_elements_age(capsys):
    code, _, err = cli(capsys, "passes", "--satellite", "IRIDIUM 148", "--station", "50,14",
                       "--start", "2023-04-20T00:00:00Z", "--duration", "6")
    assert code == 0
    assert "warning:" in err and "km" in err


def run_on_terminal(args: list[str]) -> str:
    """Run the console script with a real pseudo-terminal as its stderr and stdout."""
    import os
    import pty

    pid, fd = pty.fork()
    if pid == 0:  # child: the command, on the terminal
        os.execv(sys.executable, [sys.executable, "-m", "leosteer", *args])
    chunks = []
    while True:
        try:
            data = os.read(fd, 65536)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    os.waitpid(pid, 0)
    return b"".join(chunks).decode("utf-8", "replace")


@pytest.mark.timeout(240)
def test_progress_bar_on_a_terminal_only():
    args = ["plan", *REF, "--rotator", "spid-ras", "--beamwidth", "10",
            "--strategies", "normal,flip,lead"]
    assert "simulating passes" in run_on_terminal(args)
    assert "simulating passes" not in run_on_terminal([*args, "--quiet"])
    piped = subprocess.run([sys.executable, "-m", "leosteer", *args], capture_output=True,
                           text=True, timeout=120)
    assert piped.returncode == 0 and "simulating passes" not in piped.stderr


def test_celestrak_download_through_the_command_line(capsys, tmp_path):
    """A real HTTP server on loopback stands in for CelesTrak's GP service."""
    import http.server
    import threading

    body = (TLE_DIR / "iridium148_2023-085.tle").read_bytes()
    seen = []

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 - the http.server API
            seen.append(self.path)
            self.send_response(200)
            self.send_header("Content-Type", "text/plain")
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        url = f"http://127.0.0.1:{server.server_address[1]}/NORAD/elements/gp.php"
        args = ["passes", "--celestrak", "43255", "--celestrak-url", url, "--cache-dir",
                str(tmp_path), *REF, "--format", "json"]
        code, out, err = cli(capsys, *args)
        assert code == 0 and len(json.loads(out)["passes"]) == 22
        assert "CATNR=43255" in seen[0] and "downloaded" in err
        code, _, _ = cli(capsys, *args)  # the second run is served from the cache
        assert code == 0 and len(seen) == 1
    finally:
        server.shutdown()
        server.server_close()
