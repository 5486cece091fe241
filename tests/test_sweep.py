"""Design sweeps: figures equal independent per-scenario plans; the answer line; the CLI."""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import pytest

from leosteer import cli
from leosteer.elements import Satellite, read_elements, select_satellite
from leosteer.errors import LeosteerError
from leosteer.passes import Pass, find_passes
from leosteer.rotator import preset
from leosteer.simulate import Scenario, plan_passes
from leosteer.station import Station
from leosteer.sweep import SweepResult, SweepRow, parse_values, run_sweep, scenario_for
from leosteer.timescale import parse_time_utc

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
TLE = DATA / "tle" / "iridium148_2023-085.tle"
PRAGUE = Station(50.10277778, 14.39222222, 243.0)
WINDOW = ("2023-03-24T00:00:00Z", "2023-03-24T12:00:00Z")


@cache
def iridium() -> tuple[Satellite, list[Pass]]:
    sat = select_satellite(read_elements(TLE), "IRIDIUM 148")
    return sat, find_passes(sat, PRAGUE, *(parse_time_utc(t) for t in WINDOW))


def test_sweep_equals_independent_plans() -> None:
    """Shared tracks and cached plans must not change a single figure."""
    sat, found = iridium()
    base = Scenario(preset("spid-ras"), 10.0)
    axes = {"beamwidth": (3.0, 10.0), "rate": (2.0, 4.5)}
    strategies = ("normal", "flip", "lead")
    result = run_sweep([(sat, found)], PRAGUE, base, axes, strategies)
    assert len(result.rows) == 4 * len(strategies)
    for row in result.rows:
        plan = plan_passes(sat, PRAGUE, scenario_for(base, row.combo), found, strategies)
        lost = [p.simulations[row.strategy].metrics.outage_s for p in plan.passes]
        assert row.total_outage_s == sum(lost)
        assert row.worst_pass_outage_s == max(lost)
        assert row.passes_whole == sum(v == 0.0 for v in lost)


def test_slower_rotators_never_lose_less_for_normal() -> None:
    sat, found = iridium()
    result = run_sweep(
        [(sat, found)],
        PRAGUE,
        Scenario(preset("spid-ras"), 5.0),
        {"rate": (1.0, 2.0, 6.0)},
        ("normal",),
    )
    lost = [result.row({"rate": r}, "normal").total_outage_s for r in (1.0, 2.0, 6.0)]
    assert lost == sorted(lost, reverse=True)
    assert lost[0] > lost[-1]


def synthetic(rows: list[tuple[float, float, int]]) -> SweepResult:
    result = SweepResult({"beamwidth": (2.0, 5.0, 10.0), "rate": (2.0, 6.0)}, ("normal",), 4)
    for bw, rate, whole in rows:
        result.rows.append(
            SweepRow({"beamwidth": bw, "rate": rate}, "normal", float(4 - whole), 1.0, whole, 4)
        )
    return result


def test_answer_names_the_smallest_whole_beamwidth_and_its_lowest_rate() -> None:
    result = synthetic(
        [(2.0, 2.0, 3), (2.0, 6.0, 3), (5.0, 2.0, 3), (5.0, 6.0, 4), (10.0, 2.0, 4), (10.0, 6.0, 4)]
    )
    assert result.answer() == (
        "smallest beamwidth at which every one of the 4 passes is kept "
        "whole: normal: 5 deg (at rate 6 deg/s)"
    )
    assert "none of the values tried" in synthetic([(2.0, 2.0, 0)]).answer()


def test_parse_values_rejects_bad_lists() -> None:
    assert parse_values("1,2,4.5", "rate") == (1.0, 2.0, 4.5)
    assert parse_values("0,1", "tolerance") == (0.0, 1.0)
    for text in ("1,x", "0,1", "-2"):
        with pytest.raises(LeosteerError, match="--rates"):
            parse_values(text, "rate")


def test_cli_sweep_json_csv_heatmap(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = [
        "sweep",
        "--satellite",
        "IRIDIUM 148",
        "--tle",
        str(TLE),
        "--station",
        "50.10277778,14.39222222,243",
        "--start",
        WINDOW[0],
        "--end",
        WINDOW[1],
        "--rotator",
        "spid-ras",
        "--beamwidths",
        "3,10",
        "--rates",
        "2,4.5",
        "--strategies",
        "normal,lead",
        "--quiet",
    ]
    out_json = tmp_path / "sweep.json"
    heat = tmp_path / "heat.svg"
    assert cli.run([*args, "--format", "json", "-o", str(out_json), "--heatmap", str(heat)]) == 0
    doc = json.loads(out_json.read_text())
    assert len(doc["rows"]) == 2 * 2 * 2
    assert doc["answer"].startswith("smallest beamwidth")
    assert heat.read_text().lstrip().startswith("<?xml")
    assert cli.run([*args, "--format", "csv"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("beamwidth,rate,strategy,total_outage_s")
    assert len(lines) == 1 + 8
    assert cli.run([*args]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1].startswith("smallest beamwidth")


def test_cli_sweep_bad_input_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        cli.run(
            [
                "sweep",
                "--satellite",
                "IRIDIUM 148",
                "--tle",
                str(TLE),
                "--station",
                "50.1,14.4",
                "--rates",
                "fast",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "--rates" in err and "Traceback" not in err
