"""`leosteer survey`: every pass of a catalog over one station or a network, to Parquet.

A thin layer over `leosteer.survey`; the lead registers it with `register(app)`.
"""

from __future__ import annotations

import sys
import time
from typing import Annotated

import pyarrow as pa
import typer
from rich.console import Console
from rich.table import Table

from . import cli_common as cc
from . import elements, survey
from .errors import LeosteerError
from .strategies import parse_strategies

Opt = typer.Option


def _stations(
    station: str | None,
    stations: str | None,
    min_elevation: float | None,
    scenario: survey.Scenario,
) -> list[survey.SurveyStation]:
    if station and stations:
        raise LeosteerError(
            "give either --station LAT,LON[,ALT_M] or --stations FILE.csv, not both"
        )
    min_el = 0.0 if min_elevation is None else min_elevation
    if stations:
        return survey.load_stations(stations, scenario, min_el)
    site = cc.station_from(station, min_elevation, None, {})
    return [survey.SurveyStation("station", site, scenario)]


def _summary_table(summary: pa.Table, strategies: tuple[str, ...], top: int) -> Table:
    table = Table(title="survey summary (passes kept whole = no second lost)")
    for column in ["station", "satellite", "passes"] + [f"kept whole {n}" for n in strategies]:
        table.add_column(column, justify="left" if column in ("station", "satellite") else "right")
    has_flip = "share_needing_flip" in summary.column_names
    if has_flip:
        table.add_column("needing flip", justify="right")
    rows = summary.to_pylist()
    totals = [r for r in rows if r["satellite"] == "ALL"]
    sats = sorted(
        (r for r in rows if r["satellite"] != "ALL"),
        key=lambda r: (-(r.get("share_needing_flip") or 0.0), -r["passes"]),
    )[:top]
    for r in totals + sats:
        cells = [r["station"], r["satellite"], str(r["passes"])]
        cells += [str(r[f"kept_whole_{n}"]) for n in strategies]
        if has_flip:
            cells.append(f"{100.0 * r['share_needing_flip']:.1f}%")
        table.add_row(*cells)
    return table


def survey_command(
    output: Annotated[str, Opt("-o", "--output", help="Output folder (Parquet by station).")],
    tle: Annotated[str | None, Opt(help="Catalog: TLE/OMM file (default: bundled sample).")] = None,
    station: Annotated[str | None, Opt(help="LAT,LON[,ALT_M] (deg, deg, m).")] = None,
    stations: Annotated[
        str | None, Opt(help="CSV: name,latitude,longitude,altitude[,rotator,beamwidth].")
    ] = None,
    start: Annotated[str | None, Opt(help="ISO 8601; no offset means UTC.")] = None,
    end: Annotated[str | None, Opt(help="ISO 8601; no offset means UTC.")] = None,
    duration: Annotated[float | None, Opt("--duration", help="Window length, hours.")] = None,
    min_elevation: Annotated[float | None, Opt("--min-elevation", help="Degrees.")] = None,
    rotator: Annotated[str | None, Opt(help="Preset name or FILE.toml.")] = None,
    beamwidth: Annotated[
        float | None, Opt("--beamwidth", help="Half-power beamwidth, deg.")
    ] = None,
    strategies: Annotated[
        str, Opt(help="normal, flip, lead, optimal (lead and optimal cost far more).")
    ] = "normal,flip",
    sample_rate: Annotated[float, Opt("--sample-rate", help="Hz.")] = 1.0,
    workers: Annotated[int | None, Opt(help="Local Dask cluster of N worker processes.")] = None,
    scheduler: Annotated[str | None, Opt(help="Dask scheduler, tcp://HOST:PORT.")] = None,
    batch_size: Annotated[int, Opt(help="Satellites per task.")] = survey.DEFAULT_BATCH_SATS,
    strict: Annotated[
        bool, Opt("--strict", help="Malformed or decayed entries are fatal.")
    ] = False,
    overwrite: Annotated[bool, Opt("--overwrite", help="Replace an existing output.")] = False,
    top: Annotated[int, Opt(help="Satellites shown in the summary.")] = 10,
    quiet: Annotated[bool, Opt("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Survey a catalog's passes over one station or a network; Parquet plus a summary."""
    names = parse_strategies(strategies)
    scenario = cc.scenario_from(cc.RotatorOptions(rotator=rotator), {}, beamwidth, sample_rate)
    sites = _stations(station, stations, min_elevation, scenario)
    path = tle or str(elements.bundled_sample_path())
    start_s, end_s = cc.window_from(start, end, duration, cc.Catalog([], path, tle is None))
    catalog = survey.load_catalog(path, start_s, end_s, strict=strict)
    if catalog.skipped:
        cc.warn(
            f"skipped {len(catalog.skipped)} malformed or decayed entries of {path} "
            f"(first: {catalog.skipped[0].splitlines()[0]}); --strict makes them fatal"
        )
    t0 = time.perf_counter()
    total = len(catalog.records) * len(sites)
    with cc.progress_bar(total, "surveying satellites", quiet) as advance:
        result = survey.run_survey(
            catalog.records,
            sites,
            start_s,
            end_s,
            names,
            workers=workers,
            scheduler=scheduler,
            batch_sats=batch_size,
            progress=advance,
        )
    if result.masked_passes:
        cc.warn(
            f"left out {result.masked_passes} passes during which SGP4 fails "
            "(the satellite decays inside the window)"
        )
    summary = survey.summarise(result.table, names)
    survey.write_survey(result.table, summary, output, overwrite)
    elapsed = time.perf_counter() - t0
    if not quiet:
        Console(file=sys.stdout, width=160, highlight=False).print(
            _summary_table(summary, names, top)
        )
    cc.err_console.print(
        f"{result.table.num_rows} passes of {len(catalog.records)} satellites over "
        f"{len(sites)} station(s), {cc.describe_window(start_s, end_s)}, in {elapsed:.1f} s; "
        f"wrote {output}/ (station=NAME/part-0.parquet, {survey.SUMMARY_NAME})"
    )


def register(app: typer.Typer) -> None:
    app.command("survey")(survey_command)
