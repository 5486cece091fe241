"""The catalog survey: the same figures as plan_pass, the same table on Dask, safe output."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from leosteer import survey
from leosteer.elements import Satellite
from leosteer.errors import ElementsError, LeosteerError, StationError
from leosteer.passes import find_passes_many
from leosteer.rotator import preset
from leosteer.simulate import Scenario, plan_pass
from leosteer.timescale import parse_time_utc

from .conftest import PRAGUE, REF_START_S

WINDOW_S = 6 * 3600.0
END_S = REF_START_S + WINDOW_S
SAMPLE_STRIDE = 185  # every 185th catalog entry: 40 satellites of every kind (LEO, MEO, GEO)
SPID_10DEG = Scenario(preset("spid-ras"), 10.0)
PRAGUE_SITE = survey.SurveyStation("prague", PRAGUE, SPID_10DEG)


@pytest.fixture(scope="module")
def sample_sats(catalog: list[Satellite]) -> list[Satellite]:
    return catalog[::SAMPLE_STRIDE][:40]


@pytest.fixture(scope="module")
def sample_records(sample_sats: list[Satellite]) -> list[survey.TleRecord]:
    return [survey.record_of(s) for s in sample_sats]


@pytest.fixture(scope="module")
def local_result(sample_records: list[survey.TleRecord]) -> survey.SurveyResult:
    return survey.run_survey(
        sample_records, [PRAGUE_SITE], REF_START_S, END_S, ("normal", "flip"), batch_sats=16
    )


# ----------------------------------------------------------------------------------------------
# Exact building blocks


# ----------------------------------------------------------------------------------------------
# One code path: survey rows against plan_pass


def _compare_with_plan_pass(
    sats: list[Satellite], scenario: Scenario, names: tuple[str, ...], max_passes: int
) -> int:
    passes = find_passes_many(sats, PRAGUE, REF_START_S, END_S)
    outcomes, masked = survey.simulate_passes(sats, passes, PRAGUE, scenario, names)
    assert masked == 0
    assert len(outcomes) == sum(map(len, passes))
    picked = outcomes[:: max(len(outcomes) // max_passes, 1)][:max_passes]
    for o in picked:
        ref = plan_pass(sats[o.sat_index], PRAGUE, scenario, o.pass_, names)
        assert o.outage_s == {n: s.metrics.outage_s for n, s in ref.simulations.items()}
        assert o.recommended == ref.recommended
    return len(picked)


def test_survey_outages_are_plan_pass_outages(sample_sats: list[Satellite]) -> None:
    compared = _compare_with_plan_pass(sample_sats, SPID_10DEG, ("normal", "flip"), 40)
    assert compared >= 30


def test_outages_match_with_other_scenarios(sample_sats: list[Satellite]) -> None:
    """A 2 s controller cycle (commands apart from samples), a start position, per-axis, lead."""
    caps = preset("yaesu-g5500").replace(cycle_s=2.0, resolution_deg=0.5)
    scenarios = [
        Scenario(caps, 6.0, 1.0, start_position=(0.0, 90.0)),
        Scenario(preset("spid-ras"), 20.0, 2.0, criterion="per-axis"),
    ]
    for scenario in scenarios:
        assert _compare_with_plan_pass(sample_sats[:12], scenario, ("normal", "flip"), 8) >= 4
    assert _compare_with_plan_pass(sample_sats[:6], SPID_10DEG, ("normal", "lead"), 2) >= 1


def test_survey_finds_every_pass(
    local_result: survey.SurveyResult, sample_sats: list[Satellite]
) -> None:
    passes = find_passes_many(sample_sats, PRAGUE, REF_START_S, END_S)
    table = local_result.table
    assert table.num_rows == sum(map(len, passes))
    assert table["norad_id"].to_pylist() == [p.norad_id for ps in passes for p in ps]
    assert np.all(np.asarray(table["outage_s_normal"]) >= 0.0)


# ----------------------------------------------------------------------------------------------
# Dask


@pytest.mark.filterwarnings("ignore:.*Port .* is already in use:UserWarning")
def test_local_cluster_gives_the_same_table(
    sample_records: list[survey.TleRecord], local_result: survey.SurveyResult
) -> None:
    for name in ("distributed", "distributed.scheduler", "distributed.worker"):
        logging.getLogger(name).setLevel(logging.ERROR)
    on_dask = survey.run_survey(
        sample_records,
        [PRAGUE_SITE],
        REF_START_S,
        END_S,
        ("normal", "flip"),
        workers=2,
        batch_sats=16,
    )
    assert on_dask.table.num_rows > 0
    assert on_dask.table.equals(local_result.table)
    assert on_dask.masked_passes == local_result.masked_passes


# ----------------------------------------------------------------------------------------------
# Inputs


def _tle_text(sats: list[Satellite]) -> str:
    return "".join(f"{n}\n{a}\n{b}\n" for n, a, b in (survey.record_of(s) for s in sats))


def test_malformed_and_decayed_entries_are_skipped_and_counted(
    tmp_path: Path, sample_sats: list[Satellite], catalog: list[Satellite]
) -> None:
    decayed = next(s for s in catalog if s.norad_id == 46305)  # SPACEBEE-10 decays on 26 March
    day_s = parse_time_utc("2023-03-26T00:00:00Z")
    good = sample_sats[:3]
    name, line1, line2 = survey.record_of(good[0])
    bad_checksum = line1[:-1] + str((int(line1[-1]) + 1) % 10)
    path = tmp_path / "cat.tle"
    path.write_text(_tle_text(good) + f"BROKEN\n{bad_checksum}\n{line2}\n" + _tle_text([decayed]))
    cat = survey.load_catalog(path, day_s, day_s + 86400.0)
    assert [r[0] for r in cat.records] == [s.name for s in good]
    assert len(cat.skipped) == 2
    with pytest.raises(ElementsError):
        survey.load_catalog(path, day_s, day_s + 86400.0, strict=True)
    path.write_text(_tle_text(good + [decayed]))
    with pytest.raises(ElementsError, match="SPACEBEE-10"):
        survey.load_catalog(path, day_s, day_s + 86400.0, strict=True)


def test_station_csv_with_its_own_rotator_and_beamwidth(tmp_path: Path) -> None:
    path = tmp_path / "net.csv"
    path.write_text(
        "name,latitude,longitude,altitude,rotator,beamwidth\n"
        "prague,50.10277778,14.39222222,243,,\n"
        "tromso,69.66,18.94,100,yaesu-g5500,30\n"
    )
    sites = survey.load_stations(path, SPID_10DEG)
    assert [s.name for s in sites] == ["prague", "tromso"]
    assert sites[0].scenario == SPID_10DEG
    assert sites[1].scenario.caps.name == "yaesu-g5500"
    assert sites[1].scenario.beamwidth_deg == 30.0
    path.write_text("name,latitude,longitude\nx,north,14\n")
    with pytest.raises(StationError, match="line 2"):
        survey.load_stations(path, SPID_10DEG)
    path.write_text("name,lat\nx,50\n")
    with pytest.raises(StationError, match="longitude"):
        survey.load_stations(path, SPID_10DEG)


# ----------------------------------------------------------------------------------------------
# Output


def test_summary_counts_agree_with_the_rows(local_result: survey.SurveyResult) -> None:
    rows = local_result.table.to_pylist()
    summary = {
        (r["station"], r["satellite"]): r
        for r in survey.summarise(local_result.table, ("normal", "flip")).to_pylist()
    }
    total = summary[("prague", "ALL")]
    assert total["passes"] == len(rows)
    assert total["kept_whole_flip"] == sum(r["outage_s_flip"] == 0.0 for r in rows)
    needing = sum(r["outage_s_flip"] < r["outage_s_normal"] for r in rows)
    assert total["share_needing_flip"] == pytest.approx(needing / len(rows))
    per_sat = [r for k, r in summary.items() if k[1] != "ALL"]
    assert sum(r["passes"] for r in per_sat) == len(rows)


def test_output_is_written_whole_or_not_at_all(
    tmp_path: Path, local_result: survey.SurveyResult, monkeypatch: pytest.MonkeyPatch
) -> None:
    table = local_result.table
    second = table.set_column(0, "station", pa.array(["a b/c"] * table.num_rows))
    both = pa.concat_tables([table, second])
    summary = survey.summarise(both, ("normal", "flip"))
    out = tmp_path / "out"
    survey.write_survey(both, summary, out)
    assert (out / "station=prague" / "part-0.parquet").exists()
    assert (out / survey.SUMMARY_NAME).exists()
    assert survey.read_survey(out).sort_by([("station", "descending")]).equals(both)
    with pytest.raises(LeosteerError, match="already exists"):
        survey.write_survey(both, summary, out)

    calls = []

    def failing_write(*args: object, **kwargs: object) -> None:
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        real_write(*args, **kwargs)

    real_write = pq.write_table
    monkeypatch.setattr(pq, "write_table", failing_write)
    fresh = tmp_path / "fresh"
    with pytest.raises(KeyboardInterrupt):
        survey.write_survey(both, summary, fresh)
    assert not fresh.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temp folder left behind


def test_survey_command_for_one_station_and_a_network(
    tmp_path: Path, sample_sats: list[Satellite]
) -> None:
    from leosteer.cli import app

    tle = tmp_path / "cat.tle"
    tle.write_text(_tle_text(sample_sats[:8]) + "BROKEN\n1 garbage\n2 garbage\n")
    net = tmp_path / "net.csv"
    net.write_text(
        "name,latitude,longitude,altitude\nprague,50.10277778,14.39222222,243\n"
        "quito,-0.18,-78.47,2850\n"
    )
    common = [
        "survey",
        "--tle",
        str(tle),
        "--start",
        "2023-03-24T00:00:00Z",
        "--duration",
        "3",
        "--beamwidth",
        "10",
        "--rotator",
        "spid-ras",
    ]
    runner = CliRunner()
    one = runner.invoke(
        app, common + ["--station", "50.10277778,14.39222222,243", "-o", str(tmp_path / "one")]
    )
    assert one.exit_code == 0, one.output
    assert "skipped 1 malformed or decayed" in one.output
    network = runner.invoke(app, common + ["--stations", str(net), "-o", str(tmp_path / "net")])
    assert network.exit_code == 0, network.output
    table = survey.read_survey(tmp_path / "net")
    assert set(table["station"].to_pylist()) == {"prague", "quito"}
    assert {"outage_s_normal", "outage_s_flip", "recommended"} <= set(table.column_names)
