"""`leosteer sweep`: vary beamwidth, rates, resolution, cycle or tolerance over a set of passes."""

from __future__ import annotations

import csv
import io
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from . import cli_common as cc
from .errors import LeosteerError
from .fileio import atomic_write_text
from .passes import find_passes
from .strategies import DEFAULT_STRATEGIES, parse_strategies
from .sweep import AXES, SweepResult, heatmap_axes, heatmap_grid, parse_values, run_sweep

FORMATS = ("table", "json", "csv")
HEATMAP_SUFFIXES = (".png", ".svg")

Opt = typer.Option


def _table(result: SweepResult) -> str:
    table = Table(
        title=f"lost seconds over {result.passes} passes, per combination and strategy",
        title_justify="left",
    )
    for axis in result.axes:
        table.add_column(f"{AXES[axis][0]} {AXES[axis][1]}", justify="right")
    for col in ("strategy", "total lost s", "worst pass s", "passes whole"):
        table.add_column(col, justify="right")
    for r in result.rows:
        table.add_row(
            *[f"{r.combo[a]:g}" for a in result.axes],
            r.strategy,
            f"{r.total_outage_s:.0f}",
            f"{r.worst_pass_outage_s:.0f}",
            f"{r.passes_whole}/{r.passes} ({100 * r.share_whole:.0f} %)",
        )
    buf = io.StringIO()
    Console(file=buf, width=160, highlight=False).print(table)
    return buf.getvalue()


def _csv(result: SweepResult) -> str:
    buf = io.StringIO()
    rows = [r.to_dict() for r in result.rows]
    fields = [
        *result.axes,
        "strategy",
        "total_outage_s",
        "worst_pass_outage_s",
        "passes_whole",
        "passes",
        "share_whole",
    ]
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def write_heatmap(result: SweepResult, path: str) -> None:
    """Lost seconds over the first two swept axes, one panel per strategy (PNG or SVG)."""
    suffix = Path(path).suffix.lower()
    if suffix not in HEATMAP_SUFFIXES:
        raise LeosteerError(f"heatmap file {path!r} must end in .png or .svg")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x_axis, y_axis = heatmap_axes(result)
    n = len(result.strategies)
    fig, axes = plt.subplots(
        1, n, figsize=(3.6 * n + 1.0, 3.4), squeeze=False, constrained_layout=True
    )
    grids = [heatmap_grid(result, s, x_axis, y_axis) for s in result.strategies]
    top = max(float(np.max(g)) for g in grids) or 1.0
    image = None
    for ax, name, grid in zip(axes[0], result.strategies, grids, strict=True):
        image = ax.imshow(grid, origin="lower", cmap="viridis", vmin=0.0, vmax=top, aspect="auto")
        for (iy, ix), value in np.ndenumerate(grid):
            ax.text(
                ix,
                iy,
                f"{value:.0f}",
                ha="center",
                va="center",
                fontsize=7,
                color="white" if value < 0.6 * top else "black",
            )
        ax.set_title(name)
        ax.set_xticks(range(len(result.axes[x_axis])), [f"{v:g}" for v in result.axes[x_axis]])
        ax.set_xlabel(f"{AXES[x_axis][0]} ({AXES[x_axis][1]})")
        if y_axis:
            ax.set_yticks(range(len(result.axes[y_axis])), [f"{v:g}" for v in result.axes[y_axis]])
            ax.set_ylabel(f"{AXES[y_axis][0]} ({AXES[y_axis][1]})")
        else:
            ax.set_yticks([])
    if image is not None:
        fig.colorbar(image, ax=axes[0].tolist(), label=f"lost s over {result.passes} passes")
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix, dir=target.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, format=suffix[1:], dpi=120)
        os.replace(tmp, target)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)


def sweep(
    satellite: Annotated[
        str | None, Opt("--satellite", "-s", help="Name or NORAD id; a comma list for several.")
    ] = None,
    tle: Annotated[str | None, Opt(help="TLE/OMM file (default: the bundled sample).")] = None,
    celestrak: Annotated[str | None, Opt(help="Download a CelesTrak GP GROUP or NORAD id.")] = None,
    cache_dir: Annotated[str | None, Opt(help="CelesTrak cache folder.")] = None,
    station: Annotated[str | None, Opt(help="LAT,LON[,ALT_M] (deg, deg, m).")] = None,
    start: Annotated[str | None, Opt(help="ISO 8601; no offset means UTC.")] = None,
    end: Annotated[str | None, Opt(help="ISO 8601; no offset means UTC.")] = None,
    duration: Annotated[float | None, Opt("--duration", help="Window length, hours.")] = None,
    min_elevation: Annotated[float | None, Opt("--min-elevation", help="Degrees.")] = None,
    horizon: Annotated[str | None, Opt(help="CSV of azimuth_deg,min_elevation_deg.")] = None,
    rotator: Annotated[str | None, Opt(help="Preset name or FILE.toml.")] = None,
    az_rate: Annotated[float | None, Opt(help="deg/s.")] = None,
    el_rate: Annotated[float | None, Opt(help="deg/s.")] = None,
    az_range: Annotated[str | None, Opt(help="MIN:MAX deg.")] = None,
    el_range: Annotated[str | None, Opt(help="MIN:MAX deg.")] = None,
    resolution: Annotated[float | None, Opt(help="Command resolution, deg.")] = None,
    cycle: Annotated[float | None, Opt(help="Controller cycle, s.")] = None,
    tolerance: Annotated[float | None, Opt(help="Deg moved before a new command.")] = None,
    motion: Annotated[str | None, Opt("--motion", help="simultaneous or sequential.")] = None,
    accel: Annotated[float | None, Opt(help="deg/s^2 on both axes.")] = None,
    beamwidth: Annotated[
        float | None, Opt("--beamwidth", help="Beamwidth when not swept, deg.")
    ] = None,
    beamwidths: Annotated[
        str | None, Opt(help="Sweep: beamwidths, deg, e.g. 1,2,3,5,10,30.")
    ] = None,
    rates: Annotated[
        str | None, Opt(help="Sweep: rates of both axes, deg/s, e.g. 1,2,4.5,6.")
    ] = None,
    resolutions: Annotated[str | None, Opt(help="Sweep: command resolutions, deg.")] = None,
    cycles: Annotated[str | None, Opt(help="Sweep: controller cycles, s.")] = None,
    tolerances: Annotated[str | None, Opt(help="Sweep: tolerances, deg.")] = None,
    strategies: Annotated[str, Opt(help="Comma list, or auto.")] = ",".join(DEFAULT_STRATEGIES),
    start_position: Annotated[str | None, Opt(help="AZ,EL or park (default: at AOS).")] = None,
    criterion: Annotated[str, Opt("--criterion", help="angle or per-axis.")] = "angle",
    grid: Annotated[float, Opt("--grid", help="optimal: grid resolution, deg.")] = 1.0,
    sample_rate: Annotated[float, Opt("--sample-rate", help="Hz.")] = 1.0,
    fmt: Annotated[str, Opt("--format", help="table, json or csv.")] = "table",
    output: Annotated[str | None, Opt("-o", "--output", help="Write to FILE.")] = None,
    heatmap: Annotated[
        str | None,
        Opt(help="Write lost seconds over the first two swept axes to FILE.png or FILE.svg."),
    ] = None,
    config: Annotated[str | None, Opt(help="Station file (TOML).")] = None,
    quiet: Annotated[bool, Opt("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Vary beamwidth, rates, resolution, cycle or tolerance; report what each loses."""
    if fmt not in FORMATS:
        raise LeosteerError(f"format {fmt!r} is unknown; use one of {', '.join(FORMATS)}")
    if heatmap and Path(heatmap).suffix.lower() not in HEATMAP_SUFFIXES:
        raise LeosteerError(f"heatmap file {heatmap!r} must end in .png or .svg")
    axes = {
        name: parse_values(text, name)
        for name, text in (
            ("beamwidth", beamwidths),
            ("rate", rates),
            ("resolution", resolutions),
            ("cycle", cycles),
            ("tolerance", tolerances),
        )
        if text
    }
    if not axes:
        raise LeosteerError(
            "nothing to sweep; give one or more of --beamwidths, --rates, "
            "--resolutions, --cycles, --tolerances, e.g. --beamwidths 1,2,5,10"
        )
    names = parse_strategies(strategies)
    cfg = cc.read_config(config)
    catalog = cc.load_satellites(tle, celestrak, cache_dir)
    if not satellite:
        cc.select(catalog, satellite)  # raises the standard "no satellite given" message
    sats = [cc.select(catalog, q.strip()) for q in (satellite or "").split(",") if q.strip()]
    st = cc.station_from(station, min_elevation, horizon, cfg)
    opts = cc.RotatorOptions(
        rotator, az_rate, el_rate, az_range, el_range, resolution, cycle, tolerance, motion, accel
    )
    base_beam = (
        beamwidth
        if beamwidth is not None
        else (axes["beamwidth"][0] if "beamwidth" in axes else None)
    )
    base = cc.scenario_from(opts, cfg, base_beam, sample_rate, start_position, criterion, grid)
    start_s, end_s = cc.window_from(start, end, duration, catalog)
    targets = []
    for sat in sats:
        cc.epoch_notice(sat, start_s, end_s)
        targets.append((sat, find_passes(sat, st, start_s, end_s)))
    n_combos = int(np.prod([len(v) for v in axes.values()]))
    total = n_combos * sum(len(ps) for _, ps in targets)
    with cc.progress_bar(total, "sweeping", quiet) as advance:
        result = run_sweep(targets, st, base, axes, names, progress=advance)
    if fmt == "json":
        text = json.dumps(result.to_dict(), indent=2) + "\n"
    elif fmt == "csv":
        text = _csv(result)
    else:
        text = _table(result)
    if output:
        atomic_write_text(output, text)
        cc.err_console.print(f"wrote {output}")
    else:
        sys.stdout.write(text)
    if heatmap:
        write_heatmap(result, heatmap)
        cc.err_console.print(f"heatmap: {heatmap}")
    line = result.answer()
    if fmt == "table" and not output:
        sys.stdout.write(line + "\n")
    else:
        cc.err_console.print(line, soft_wrap=True, markup=False)


def register(app: typer.Typer) -> None:
    app.command("sweep")(sweep)
