"""The command line: a thin layer over the library. Bad input exits 2 with one clear line."""

from __future__ import annotations

import csv
import io
import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich import box
from rich.console import Console
from rich.table import Table
from rich.text import Text

from . import cli_common as cc
from .cli_options import (
    Accel,
    AzRange,
    AzRate,
    Beam,
    CacheDir,
    Celestrak,
    CelestrakUrl,
    Config,
    CriterionOpt,
    Cycle,
    Duration,
    ElRange,
    ElRate,
    End,
    Fmt,
    Grid,
    Horizon,
    MinEl,
    MotionOpt,
    Output,
    Quiet,
    Resolution,
    RotatorOpt,
    SampleRate,
    Sat,
    Start,
    StartPos,
    StationOpt,
    Tle,
    Tolerance,
)
from .errors import LeosteerError
from .fileio import atomic_open, atomic_write_text
from .passes import Pass, find_passes
from .rotator import PRESETS
from .simulate import PassSimulator, Simulation, WindowPlan, plan_passes, recommend
from .strategies import DEFAULT_STRATEGIES, parse_strategies
from .timescale import format_utc, format_utc_ms

app = typer.Typer(add_completion=False, pretty_exceptions_enable=False, no_args_is_help=True,
                  help="Plan, simulate and drive az-el antenna rotators for LEO satellites.")
out_console = Console(highlight=False, soft_wrap=True)


FORMATS = ("table", "json", "csv")


def _check_format(fmt: str) -> None:
    if fmt not in FORMATS:
        raise LeosteerError(f"format {fmt!r} is unknown; use one of {', '.join(FORMATS)}")


def _emit(text: str, output: str | None) -> None:
    if output:
        atomic_write_text(output, text)
        cc.err_console.print(f"wrote {output}")
    else:
        sys.stdout.write(text)


def _render_table(table: Table) -> str:
    buf = io.StringIO()
    Console(file=buf, width=110, highlight=False).print(table)
    return "".join(line.rstrip() + "\n" for line in buf.getvalue().splitlines())


def _passes_table(passes: list[Pass], title: str) -> Table:
    table = Table(title=title, title_justify="left")
    for col in ("#", "AOS (UTC)", "TCA (UTC)", "LOS (UTC)", "dur s", "max el",
                "AOS az", "LOS az"):
        table.add_column(col, justify="right")
    for i, p in enumerate(passes, start=1):
        table.add_row(str(i), format_utc(p.aos_s) + ("*" if p.partial else ""),
                      format_utc(p.tca_s), format_utc(p.los_s), f"{p.duration_s:.0f}",
                      f"{p.max_elevation_deg:.2f}", f"{p.aos_azimuth_deg:.1f}",
                      f"{p.los_azimuth_deg:.1f}")
    return table


def _passes_csv(passes: list[Pass]) -> str:
    buf = io.StringIO()
    fields = list(Pass(0, 0, 0, 0, 0, 0, 0, 0).to_dict())
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for p in passes:
        writer.writerow(p.to_dict())
    return buf.getvalue()


@app.command()
def passes(satellite: Sat = None, tle: Tle = None, celestrak: Celestrak = None,
           cache_dir: CacheDir = None, celestrak_url: CelestrakUrl = None,
           station: StationOpt = None, start: Start = None, end: End = None,
           duration: Duration = None, min_elevation: MinEl = None, horizon: Horizon = None,
           fmt: Fmt = "table", output: Output = None, config: Config = None) -> None:
    """Predict the passes of a satellite over a station."""
    _check_format(fmt)
    cfg = cc.read_config(config)
    catalog, sat, st, start_s, end_s, found = _passes_of(
        cfg, satellite, tle, celestrak, cache_dir, celestrak_url, station, min_elevation,
        horizon, start, end, duration)
    if fmt == "json":
        doc = {"satellite": _sat_dict(sat), "station": st.to_dict(),
               "passes": [p.to_dict() for p in found]}
        _emit(json.dumps(doc, indent=2) + "\n", output)
    elif fmt == "csv":
        _emit(_passes_csv(found), output)
    else:
        title = (f"{sat.name} ({sat.norad_id}) over {st.latitude_deg:.4f}, "
                 f"{st.longitude_deg:.4f}, {st.altitude_m:.0f} m; "
                 f"{cc.describe_window(start_s, end_s)}; {len(found)} passes; times UTC"
                 + ("; * = cut by the window" if any(p.partial for p in found) else ""))
        _emit(_render_table(_passes_table(found, title)), output)


def _passes_of(cfg: dict[str, Any], satellite: str | None, tle: str | None,
               celestrak: str | None, cache_dir: str | None, celestrak_url: str | None,
               station: str | None, min_elevation: float | None, horizon: str | None,
               start: str | None, end: str | None, duration: float | None
               ) -> tuple[cc.Catalog, Any, Any, float, float, list[Pass]]:
    """The satellite, station, window and passes that passes/plan/simulate share."""
    catalog = cc.load_satellites(tle, celestrak, cache_dir, celestrak_url)
    sat = cc.select(catalog, satellite)
    st = cc.station_from(station, min_elevation, horizon, cfg)
    start_s, end_s = cc.window_from(start, end, duration, catalog)
    cc.epoch_notice(sat, start_s, end_s)
    return catalog, sat, st, start_s, end_s, find_passes(sat, st, start_s, end_s)


def _sat_dict(sat: Any) -> dict[str, Any]:
    return {"name": sat.name, "norad_id": sat.norad_id, "tle_epoch": format_utc(sat.epoch_s)}


def _plan_table(plan: WindowPlan) -> Table:
    sc = plan.scenario
    title = (f"{plan.satellite.name} ({plan.satellite.norad_id}); rotator {sc.caps.name} "
             f"{sc.caps.az_rate_deg_s:.3g}/{sc.caps.el_rate_deg_s:.3g} deg/s; beamwidth "
             f"{sc.beamwidth_deg:g} deg; seconds of link lost (off-boresight > HPBW/2"
             f"{', per-axis test' if sc.criterion == 'per-axis' else ''}); times UTC")
    table = Table(title=title, title_justify="left", box=box.SIMPLE_HEAD)
    for col in ("#", "AOS (UTC)", "dur s", "max el", "az rate"):
        table.add_column(col, justify="right")
    for name in plan.strategies:
        table.add_column(name, justify="right")
    table.add_column("recommended")
    for i, pp in enumerate(plan.passes, start=1):
        cells = []
        for name in plan.strategies:
            m = pp.simulations[name].metrics
            cells.append(f"{m.outage_s:.0f}" if m.feasible else "n/a")
        table.add_row(str(i), format_utc(pp.pass_.aos_s), f"{pp.pass_.duration_s:.0f}",
                      f"{pp.pass_.max_elevation_deg:.1f}", f"{pp.peak_az_rate_deg_s:.2f}",
                      *cells, pp.recommended or "-")
    totals = plan.totals()
    n = len(plan.passes)
    table.add_section()
    table.add_row("total", "", "", "", "", *[f"{totals[s]['outage_s']:.0f}" for s in plan.strategies],
                  "")
    table.add_row("whole", "", "", "", "",
                  *[f"{totals[s]['passes_kept_whole']:.0f}/{n}" for s in plan.strategies], "")
    return table


def _plan_csv(plan: WindowPlan) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["pass", "aos", "los", "max_elevation_deg", "strategy", "outage_s",
                     "longest_outage_s", "max_error_deg", "rms_error_deg", "feasible",
                     "az_travel_deg", "el_travel_deg", "commands", "recommended"])
    for i, pp in enumerate(plan.passes, start=1):
        for name, sim in pp.simulations.items():
            m = sim.metrics
            writer.writerow([i, format_utc(pp.pass_.aos_s), format_utc(pp.pass_.los_s),
                             f"{pp.pass_.max_elevation_deg:.3f}", name, m.outage_s,
                             m.longest_outage_s, f"{m.max_error_deg:.4f}",
                             f"{m.rms_error_deg:.4f}", m.feasible, f"{m.az_travel_deg:.2f}",
                             f"{m.el_travel_deg:.2f}", m.commands, pp.recommended == name])
    return buf.getvalue()


@app.command()
def plan(satellite: Sat = None, tle: Tle = None, celestrak: Celestrak = None,
         cache_dir: CacheDir = None, celestrak_url: CelestrakUrl = None,
         station: StationOpt = None, start: Start = None, end: End = None,
         duration: Duration = None, min_elevation: MinEl = None, horizon: Horizon = None,
         rotator: RotatorOpt = None, az_rate: AzRate = None, el_rate: ElRate = None,
         az_range: AzRange = None, el_range: ElRange = None, resolution: Resolution = None,
         cycle: Cycle = None, tolerance: Tolerance = None, motion: MotionOpt = None,
         accel: Accel = None, beamwidth: Beam = None,
         strategies: Annotated[str, typer.Option(help="Comma list, or auto.")] = ",".join(
             DEFAULT_STRATEGIES),
         start_position: StartPos = None, criterion: CriterionOpt = "angle", grid: Grid = 1.0,
         sample_rate: SampleRate = 1.0, fmt: Fmt = "table", output: Output = None,
         report: Annotated[str | None, typer.Option(help="Write an HTML report to DIR.")] = None,
         config: Config = None, quiet: Quiet = False) -> None:
    """Simulate every strategy on every pass and recommend one per pass."""
    _check_format(fmt)
    names = parse_strategies(strategies)
    cfg = cc.read_config(config)
    opts = cc.RotatorOptions(rotator, az_rate, el_rate, az_range, el_range, resolution, cycle,
                             tolerance, motion, accel)
    scenario = cc.scenario_from(opts, cfg, beamwidth, sample_rate, start_position, criterion,
                                grid)
    catalog, sat, st, start_s, end_s, found = _passes_of(
        cfg, satellite, tle, celestrak, cache_dir, celestrak_url, station, min_elevation,
        horizon, start, end, duration)
    with cc.progress_bar(len(found), "simulating passes", quiet) as advance:
        result = plan_passes(sat, st, scenario, found, names, progress=advance)
    if fmt == "json":
        _emit(json.dumps(result.to_dict(), indent=2) + "\n", output)
    elif fmt == "csv":
        _emit(_plan_csv(result), output)
    else:
        _emit(_render_table(_plan_table(result)), output)
    if report:
        from .report import write_report

        inputs = {"satellite": f"{sat.name} ({sat.norad_id})", "elements": catalog.source,
                  "window": cc.describe_window(start_s, end_s)}
        index = write_report(result, Path(report), inputs=inputs, window_s=(start_s, end_s))
        cc.err_console.print(f"report: {index}")


TIMESERIES_COLUMNS = ("time_utc", "target_az_deg", "target_el_deg", "range_km",
                      "antenna_az_deg", "antenna_el_deg", "error_deg", "in_beam",
                      "pointing_loss_db")


def _write_timeseries(path: str, sims: list[Simulation]) -> None:
    with atomic_open(path, newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(TIMESERIES_COLUMNS)
        for sim in sims:
            for k in range(sim.t_s.size):
                writer.writerow([
                    format_utc_ms(sim.t_s[k]), f"{sim.target_az_deg[k]:.4f}",
                    f"{sim.target_el_deg[k]:.4f}", f"{sim.range_km[k]:.3f}",
                    f"{sim.antenna_az_deg[k]:.4f}", f"{sim.antenna_el_deg[k]:.4f}",
                    f"{sim.error_deg[k]:.4f}", int(sim.in_beam[k]), f"{sim.loss_db[k]:.4f}",
                ])


@app.command()
def simulate(satellite: Sat = None, tle: Tle = None, celestrak: Celestrak = None,
             cache_dir: CacheDir = None, celestrak_url: CelestrakUrl = None,
             station: StationOpt = None, start: Start = None, end: End = None,
             duration: Duration = None, min_elevation: MinEl = None, horizon: Horizon = None,
             rotator: RotatorOpt = None, az_rate: AzRate = None, el_rate: ElRate = None,
             az_range: AzRange = None, el_range: ElRange = None, resolution: Resolution = None,
             cycle: Cycle = None, tolerance: Tolerance = None, motion: MotionOpt = None,
             accel: Accel = None, beamwidth: Beam = None,
             strategy: Annotated[str, typer.Option(help="normal, flip, lead, optimal or auto.")
                                 ] = "auto",
             pass_number: Annotated[int | None, typer.Option("--pass", help="Pass number "
                                                              "(1 = first); default all.")] = None,
             start_position: StartPos = None, criterion: CriterionOpt = "angle", grid: Grid = 1.0,
             sample_rate: SampleRate = 1.0, fmt: Fmt = "table", output: Output = None,
             timeseries: Annotated[str | None, typer.Option(help="Write samples to FILE.csv.")
                                   ] = None,
             plot: Annotated[str | None, typer.Option(help="Write pictures to DIR.")] = None,
             config: Config = None, quiet: Quiet = False) -> None:
    """Simulate one strategy (or auto: the recommended one) on one pass or all."""
    _check_format(fmt)
    names = parse_strategies(strategy)
    cfg = cc.read_config(config)
    opts = cc.RotatorOptions(rotator, az_rate, el_rate, az_range, el_range, resolution, cycle,
                             tolerance, motion, accel)
    scenario = cc.scenario_from(opts, cfg, beamwidth, sample_rate, start_position, criterion,
                                grid)
    catalog, sat, st, start_s, end_s, found = _passes_of(
        cfg, satellite, tle, celestrak, cache_dir, celestrak_url, station, min_elevation,
        horizon, start, end, duration)
    chosen = list(enumerate(found, start=1))
    if pass_number is not None:
        if not (1 <= pass_number <= len(found)):
            raise LeosteerError(f"pass {pass_number} does not exist; this window has "
                                f"{len(found)} passes (1..{len(found)}); fix --pass")
        chosen = [(pass_number, found[pass_number - 1])]
    runs: list[tuple[int, Pass, Simulation, dict[str, Simulation]]] = []
    with cc.progress_bar(len(chosen), "simulating passes", quiet) as advance:
        for i, p in chosen:
            sim = PassSimulator(sat, st, scenario, p)
            sims = {n: sim.simulate(n) for n in names}
            best = recommend(sims) or names[0]
            runs.append((i, p, sims[best], sims))
            advance(1)
    if timeseries:
        _write_timeseries(timeseries, [r[2] for r in runs])
    if plot:
        from .plots import write_pass_plots

        for i, p, _, sims in runs:
            write_pass_plots(sims, p, i, scenario.beamwidth_deg, Path(plot), horizon=st.horizon)
        cc.err_console.print(f"pictures: {plot}")
    _emit_simulations(runs, sat, st, scenario, fmt, output)


def _emit_simulations(runs: list[tuple[int, Pass, Simulation, dict[str, Simulation]]],
                      sat: Any, st: Any, scenario: Any, fmt: str, output: str | None) -> None:
    if fmt == "json":
        doc = {"satellite": _sat_dict(sat), "station": st.to_dict(),
               "rotator": scenario.caps.to_dict(), "beamwidth_deg": scenario.beamwidth_deg,
               "passes": [{**p.to_dict(), "strategy": s.strategy, **s.metrics.to_dict()}
                          for _, p, s, _ in runs]}
        _emit(json.dumps(doc, indent=2) + "\n", output)
        return
    table = Table(title=f"{sat.name}: simulated strategy per pass; times UTC",
                  title_justify="left", box=box.SIMPLE_HEAD)
    for col in ("#", "AOS (UTC)", "max el", "strategy", "lost s", "longest", "max err",
                "rms err", "az trav", "cmds"):
        table.add_column(col, justify="right", no_wrap=True)
    for i, p, s, _ in runs:
        m = s.metrics
        table.add_row(str(i), format_utc(p.aos_s), f"{p.max_elevation_deg:.1f}", s.strategy,
                      f"{m.outage_s:.0f}", f"{m.longest_outage_s:.0f}", f"{m.max_error_deg:.2f}",
                      f"{m.rms_error_deg:.2f}", f"{m.az_travel_deg:.0f}", str(m.commands))
    _emit(_render_table(table), output)


@app.command()
def rotators() -> None:
    """List the rotator presets and where their figures come from."""
    table = Table(title="Rotator presets (override with --az-rate etc., or a TOML file)",
                  title_justify="left")
    for col in ("name", "az range", "el range", "az deg/s", "el deg/s", "resolution", "source"):
        table.add_column(col)
    for caps in PRESETS.values():
        table.add_row(caps.name, f"{caps.az_min_deg:g}..{caps.az_max_deg:g}",
                      f"{caps.el_min_deg:g}..{caps.el_max_deg:g}", f"{caps.az_rate_deg_s:.2f}",
                      f"{caps.el_rate_deg_s:.2f}", f"{caps.resolution_deg:g}", caps.source)
    sys.stdout.write(_render_table(table))


def _register_optional_commands() -> None:
    """Commands that live in their own modules (drivers, sweep, survey)."""
    import importlib

    for module in ("cli_hardware", "cli_sweep", "cli_survey"):
        try:
            mod = importlib.import_module(f"leosteer.{module}")
        except ModuleNotFoundError as exc:
            if exc.name != f"leosteer.{module}":
                raise
            continue
        mod.register(app)


_register_optional_commands()


def run(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (2 for bad input, with one clear line)."""
    try:
        app(args=argv, prog_name="leosteer")  # click handles its own usage errors (exit 2)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except LeosteerError as exc:
        cc.err_console.print(Text.assemble(("error: ", "bold red"), str(exc)), soft_wrap=True)
        return 2
    except KeyboardInterrupt:
        cc.err_console.print("interrupted")
        return 130
    return 0


def main() -> None:
    sys.exit(run())
