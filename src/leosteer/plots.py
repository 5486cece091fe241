"""Pictures of a pass: axis angles against time, a polar sky plot, and the sweep's heatmap.

Figures are built on `matplotlib.figure.Figure` with the Agg canvas, never through pyplot, so
nothing depends on a display or on pyplot's global figure list, and a long report does not leak
figures. Colours are the Okabe-Ito palette (distinguishable with the common colour-vision
deficiencies); in beam / out of beam is blue / vermillion everywhere.
"""

from __future__ import annotations

import datetime as dt
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.projections.polar import PolarAxes
from matplotlib.ticker import (
    FixedLocator,
    FormatStrFormatter,
    FuncFormatter,
    MultipleLocator,
    NullLocator,
)

from .antenna import joint_to_sky
from .errors import LeosteerError
from .passes import Pass
from .simulate import Simulation, recommend
from .station import HorizonMask
from .timescale import format_utc

# Okabe & Ito (2008), "Color Universal Design".
OKABE_ITO: dict[str, str] = {
    "black": "#000000",
    "orange": "#E69F00",
    "sky_blue": "#56B4E9",
    "green": "#009E73",
    "yellow": "#F0E442",
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "purple": "#CC79A7",
}
IN_BEAM = OKABE_ITO["blue"]
OUT_OF_BEAM = OKABE_ITO["vermillion"]
TARGET = OKABE_ITO["black"]
STRATEGY_COLOURS: dict[str, str] = {
    "normal": OKABE_ITO["green"],
    "flip": OKABE_ITO["orange"],
    "lead": OKABE_ITO["purple"],
    "optimal": OKABE_ITO["sky_blue"],
}
STRATEGY_DASHES: dict[str, str] = {"normal": "-", "flip": "--", "lead": "-.", "optimal": ":"}
FORMATS: tuple[str, ...] = (".png", ".svg", ".pdf")
DPI = 100
TIME_SERIES_SIZE_IN = (9.0, 6.6)
SKY_PLOT_SIZE_IN = (6.6, 7.2)
_TICK_STEPS_S = (30.0, 60.0, 120.0, 300.0, 600.0, 1200.0)
_MAX_TIME_TICKS = 9


def strategy_colour(name: str) -> str:
    return STRATEGY_COLOURS.get(name, OKABE_ITO["yellow"])


def new_figure(
    size_in: tuple[float, float], layout: Literal["constrained"] | None = None
) -> Figure:
    """A figure on the Agg canvas. The pass pictures use fixed margins: their sizes and label
    lengths are known, and constrained layout would cost 60% of each picture's render time."""
    fig = Figure(figsize=size_in, dpi=DPI, layout=layout)
    FigureCanvasAgg(fig)
    return fig


# ----------------------------------------------------------------------------------------------
# Geometry helpers (pure numpy)


def command_in_force(sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
    """The plan's command (axis az, el) that the controller holds at each output sample."""
    cmd_t = np.asarray(sim.plan.cmd_t_s, float)
    k = np.clip(np.searchsorted(cmd_t, sim.t_s, side="right") - 1, 0, max(cmd_t.size - 1, 0))
    return np.asarray(sim.plan.cmd_az_deg, float)[k], np.asarray(sim.plan.cmd_el_deg, float)[k]


def target_in_axis_angles(sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
    """The satellite in the rotator's own angles, on the strategy's geometry and branch.

    Where the command in force is over the zenith (el > 90) the satellite is shown as
    (az + 180, 180 - el); its azimuth is then put within 180 deg of the command's, so an overlap
    branch (-10 or 370) stays visible instead of being folded back into 0..360.
    """
    cmd_az, cmd_el = command_in_force(sim)
    over = cmd_el > 90.0
    az = np.where(over, sim.target_az_deg + 180.0, sim.target_az_deg)
    el = np.where(over, 180.0 - sim.target_el_deg, sim.target_el_deg)
    az_axis = cmd_az + (az - cmd_az + 180.0) % 360.0 - 180.0
    return az_axis, el


def polar_track(az_deg: npt.ArrayLike, el_deg: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """(theta rad, r = 90 - el) with theta unwrapped, so a track crossing north is drawn short."""
    theta = np.unwrap(np.radians(np.asarray(az_deg, float)))
    return theta, 90.0 - np.asarray(el_deg, float)


def masked_runs(values: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """`values` where `keep`, NaN elsewhere; each run grows by one sample so that two
    complementary curves meet instead of leaving a gap at every change."""
    grown = keep.copy()
    grown[:-1] |= keep[1:]
    return np.where(grown, values, np.nan)


def error_ticks_deg(half_beam_deg: float, top_deg: float) -> list[float]:
    """0, HPBW/2 and its half (linear part); a 1-2-5 series from 1.5 HPBW/2 up to `top_deg`."""
    series = [m * 10.0**e for e in range(-2, 3) for m in (1.0, 2.0, 5.0)]
    above = [v for v in series if 1.5 * half_beam_deg <= v <= top_deg]
    return [0.0, 0.5 * half_beam_deg, half_beam_deg, *above]


def time_tick_step_s(duration_s: float) -> float:
    for step in _TICK_STEPS_S:
        if duration_s / step <= _MAX_TIME_TICKS:
            return step
    return _TICK_STEPS_S[-1]


def hms_utc(t_s: float) -> str:
    return dt.datetime.fromtimestamp(round(t_s), tz=dt.UTC).strftime("%H:%M:%S")


# ----------------------------------------------------------------------------------------------
# Time series


def _utc_time_axis(ax: Axes, aos_s: float, duration_s: float) -> None:
    """x is seconds since AOS; ticks fall on whole UTC minutes (or half minutes)."""
    step = time_tick_step_s(duration_s)
    ax.xaxis.set_major_locator(MultipleLocator(step, offset=-(aos_s % step)))
    ax.xaxis.set_major_formatter(
        FuncFormatter(lambda x, _pos: hms_utc(aos_s + x)[:5] if step >= 60 else hms_utc(aos_s + x))
    )
    ax.set_xlim(0.0, max(duration_s, 1.0))


def _shade_outages(axes: Sequence[Axes], sim: Simulation, aos_s: float) -> None:
    for start_s, end_s in sim.metrics.outage_intervals_s:
        for ax in axes:
            ax.axvspan(start_s - aos_s, end_s - aos_s, color=OUT_OF_BEAM, alpha=0.12, lw=0)


def _plot_angle_panel(
    ax: Axes,
    x_s: np.ndarray,
    target: np.ndarray,
    antenna: np.ndarray,
    colour: str,
    label: str,
    strategy: str,
) -> None:
    ax.plot(x_s, target, color=TARGET, lw=1.2, label="satellite (target)")
    ax.plot(
        x_s,
        antenna,
        color=colour,
        lw=2.2,
        alpha=0.85,
        ls=STRATEGY_DASHES.get(strategy, "-"),
        label=f"antenna ({strategy})",
    )
    ax.set_ylabel(label)
    ax.grid(True, alpha=0.3)


def _plot_error_panel(ax: Axes, x_s: np.ndarray, sim: Simulation, half_beam_deg: float) -> None:
    err = sim.error_deg
    ax.plot(x_s, masked_runs(err, sim.in_beam), color=IN_BEAM, lw=1.8, label="in beam")
    ax.plot(x_s, masked_runs(err, ~sim.in_beam), color=OUT_OF_BEAM, lw=1.8, label="out of beam")
    ax.axhline(
        half_beam_deg, color=TARGET, ls="--", lw=1.0, label=f"HPBW/2 = {half_beam_deg:g} deg"
    )
    # Linear up to HPBW/2, logarithmic above: a 150 deg slew and a 0.5 deg error both show.
    top_deg = max(2.0 * half_beam_deg, float(err.max(initial=0.0)) * 1.3)
    ax.set_yscale("symlog", linthresh=half_beam_deg, linscale=1.5)
    ax.set_ylim(0.0, top_deg)
    ax.yaxis.set_major_locator(FixedLocator(error_ticks_deg(half_beam_deg, top_deg)))
    ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.set_ylabel("off-boresight (deg)")
    ax.grid(True, alpha=0.3)


def _lost_line(sim: Simulation, duration_s: float) -> str:
    m = sim.metrics
    text = f"{sim.strategy}: {m.outage_s:.0f} s lost of {duration_s:.0f} s"
    if m.outage_s > 0:
        text += f" (longest {m.longest_outage_s:.0f} s)"
    if not m.feasible:
        text += " - not feasible on this rotator"
    return text


def time_series_figure(sim: Simulation, pass_: Pass, beamwidth_deg: float, title: str) -> Figure:
    """Azimuth and elevation against time (satellite vs antenna, rotator axis angles) and the
    off-boresight angle below, coloured in beam / out of beam."""
    fig = new_figure(TIME_SERIES_SIZE_IN)
    fig.subplots_adjust(left=0.09, right=0.98, top=0.9, bottom=0.08, hspace=0.1)
    ax_az, ax_el, ax_err = fig.subplots(3, 1, sharex=True, height_ratios=[1.0, 1.0, 0.9])
    x_s = sim.t_s - pass_.aos_s
    colour = strategy_colour(sim.strategy)
    t_az, t_el = target_in_axis_angles(sim)
    _plot_angle_panel(
        ax_az, x_s, t_az, sim.antenna_az_deg, colour, "azimuth axis (deg)", sim.strategy
    )
    _plot_angle_panel(
        ax_el, x_s, t_el, sim.antenna_el_deg, colour, "elevation axis (deg)", sim.strategy
    )
    if max(float(np.nanmax(t_el, initial=0.0)), float(sim.antenna_el_deg.max(initial=0.0))) > 90:
        ax_el.axhline(90.0, color=TARGET, ls=":", lw=1.0)
        ax_el.annotate(
            "zenith",
            (0.005, 90.0),
            xycoords=("axes fraction", "data"),
            va="bottom",
            fontsize="small",
        )
    _plot_error_panel(ax_err, x_s, sim, 0.5 * beamwidth_deg)
    _shade_outages((ax_az, ax_el, ax_err), sim, pass_.aos_s)
    _utc_time_axis(ax_err, pass_.aos_s, pass_.duration_s)
    ax_err.set_xlabel(f"UTC on {format_utc(pass_.aos_s)[:10]}")
    ax_az.legend(loc="best", fontsize="small")
    ax_err.legend(loc="best", fontsize="small", ncols=3)
    fig.suptitle(f"{title}\n{_lost_line(sim, pass_.duration_s)}")
    return fig


# ----------------------------------------------------------------------------------------------
# Sky plot


def _setup_sky_axes(ax: PolarAxes) -> None:
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)  # azimuth grows clockwise seen from below: east on the right
    ax.set_rlim(0.0, 90.0)
    ax.set_rticks([0.0, 30.0, 60.0, 90.0])
    ax.set_yticklabels(["90°", "60°", "30°", "0°"])
    ax.set_rlabel_position(112.5)
    ax.set_xticks(np.radians(np.arange(0.0, 360.0, 45.0)))
    ax.set_xticklabels(["N", "NE", "E", "SE", "S", "SW", "W", "NW"])
    ax.grid(True, alpha=0.4)


def _draw_horizon(ax: PolarAxes, horizon: HorizonMask) -> None:
    az = np.linspace(0.0, 360.0, 721)
    r_mask = 90.0 - np.clip(horizon.min_elevation_deg(az), 0.0, 90.0)
    ax.fill_between(
        np.radians(az), r_mask, 90.0, color="0.6", alpha=0.45, lw=0, label="horizon mask"
    )


def _draw_satellite(ax: PolarAxes, sim: Simulation) -> None:
    theta, r = polar_track(sim.target_az_deg, sim.target_el_deg)
    ax.plot(
        theta,
        masked_runs(r, sim.in_beam),
        color=IN_BEAM,
        lw=3.0,
        label=f"satellite, in beam ({sim.strategy})",
    )
    ax.plot(
        theta,
        masked_runs(r, ~sim.in_beam),
        color=OUT_OF_BEAM,
        lw=3.0,
        label=f"satellite, out of beam ({sim.strategy})",
    )


def _draw_antennas(ax: PolarAxes, sims: Mapping[str, Simulation]) -> None:
    for name, sim in sims.items():
        sky_az, sky_el = joint_to_sky(sim.antenna_az_deg, sim.antenna_el_deg)
        theta, r = polar_track(sky_az, sky_el)
        ax.plot(
            theta,
            r,
            color=strategy_colour(name),
            lw=1.5,
            ls=STRATEGY_DASHES.get(name, "-"),
            label=f"antenna {name}: {sim.metrics.outage_s:.0f} s lost",
        )


def _mark_events(ax: PolarAxes, sim: Simulation, pass_: Pass) -> None:
    events = (("AOS", pass_.aos_s), ("TCA", pass_.tca_s), ("LOS", pass_.los_s))
    for label, t_s in events:
        k = int(np.clip(np.searchsorted(sim.t_s, t_s), 0, sim.t_s.size - 1))
        theta = math.radians(float(sim.target_az_deg[k]))
        r = 90.0 - float(sim.target_el_deg[k])
        ax.plot([theta], [r], "o", color=TARGET, ms=5, zorder=5)
        # Push the label toward the centre, away from the N/E/S/W labels outside the rim.
        dx, dy = (-math.sin(theta), -math.cos(theta)) if r > 15.0 else (0.6, 0.6)
        ax.annotate(
            f"{label} {hms_utc(t_s)}",
            (theta, r),
            xytext=(10 * dx, 10 * dy),
            textcoords="offset points",
            fontsize="small",
            zorder=6,
            ha="left" if dx >= 0 else "right",
            va="bottom" if dy >= 0 else "top",
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8},
        )


def sky_plot_figure(
    sims: Mapping[str, Simulation],
    pass_: Pass,
    beamwidth_deg: float,
    title: str,
    horizon: HorizonMask | None = None,
    highlight: str | None = None,
) -> Figure:
    """Polar sky plot (north up, east right, rings at el 0/30/60/90): the satellite's track
    coloured in/out of beam for `highlight` (default: the recommended strategy) and where each
    strategy's antenna really pointed."""
    if not sims:
        raise LeosteerError("a sky plot needs at least one simulated strategy")
    name = highlight or recommend(dict(sims)) or next(iter(sims))
    fig = new_figure(SKY_PLOT_SIZE_IN)
    ax = fig.add_axes((0.1, 0.17, 0.8, 0.69), projection="polar")
    assert isinstance(ax, PolarAxes)
    _setup_sky_axes(ax)
    if horizon is not None:
        _draw_horizon(ax, horizon)
    _draw_satellite(ax, sims[name])
    _draw_antennas(ax, sims)
    _mark_events(ax, sims[name], pass_)
    fig.legend(loc="lower center", ncols=2, fontsize="small", bbox_to_anchor=(0.5, 0.005))
    fig.suptitle(f"{title}\nbeamwidth {beamwidth_deg:g} deg; track coloured for {name}")
    return fig


# ----------------------------------------------------------------------------------------------
# Heatmap (the sweep)


def heatmap_figure(
    values_2d: npt.ArrayLike,
    x_values: Sequence[float],
    y_values: Sequence[float],
    x_label: str,
    y_label: str,
    title: str,
    colorbar_label: str,
) -> Figure:
    """values_2d[i, j] belongs to (x_values[j], y_values[i]); small grids show each value."""
    values = np.asarray(values_2d, float)
    if values.shape != (len(y_values), len(x_values)):
        raise LeosteerError(
            f"heatmap values have shape {values.shape}; expected (len(y), len(x)) = "
            f"({len(y_values)}, {len(x_values)})"
        )
    fig = new_figure((7.5, 5.5), layout="constrained")
    ax = fig.add_subplot()
    mesh = ax.pcolormesh(
        _cell_edges(x_values), _cell_edges(y_values), values, cmap="cividis", shading="flat"
    )
    fig.colorbar(mesh, ax=ax, label=colorbar_label)
    if values.size <= 150:
        _annotate_cells(ax, values, x_values, y_values, mesh)
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.set_title(title)
    return fig


def _cell_edges(centres: Sequence[float]) -> np.ndarray:
    c = np.asarray(centres, float)
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def _annotate_cells(
    ax: Axes, values: np.ndarray, xs: Sequence[float], ys: Sequence[float], mesh: object
) -> None:
    norm = mesh.norm  # type: ignore[attr-defined]
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            v = values[i, j]
            if not np.isfinite(v):
                continue
            dark = float(norm(v)) < 0.5  # cividis is dark at the low end
            ax.text(
                x,
                y,
                f"{v:.3g}",
                ha="center",
                va="center",
                fontsize="small",
                color="white" if dark else "black",
            )


# ----------------------------------------------------------------------------------------------
# Files


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write PNG, SVG or PDF (by suffix) through a temporary file renamed into place."""
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in FORMATS:
        raise LeosteerError(
            f"picture {str(target)!r} has suffix {suffix or '(none)'!r}; use .png, .svg or .pdf"
        )
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=suffix, dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            fig.savefig(handle, format=suffix[1:], dpi=DPI, metadata=_metadata(suffix))
        os.chmod(tmp, 0o644)  # mkstemp's 0600 would hide the picture from everyone else
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        fig.clear()
    return target


def _metadata(suffix: str) -> dict[str, str | None]:
    # No creation date: the same input gives byte-identical SVG/PDF files.
    if suffix == ".png":
        return {"Software": None}
    return {"Date": None} if suffix in (".svg", ".pdf") else {}


def pass_title(pass_: Pass, index: int) -> str:
    return (
        f"Pass {index}: AOS {format_utc(pass_.aos_s)}, max el "
        f"{pass_.max_elevation_deg:.1f} deg, {pass_.duration_s / 60.0:.1f} min"
    )


def write_pass_plots(
    sims: Mapping[str, Simulation],
    pass_: Pass,
    index: int,
    beamwidth_deg: float,
    out_dir: str | Path,
    horizon: HorizonMask | None = None,
    fmt: str = "png",
) -> list[Path]:
    """One sky plot and one time series per strategy: pass{NN}_sky.{fmt},
    pass{NN}_{strategy}.{fmt}."""
    suffix = "." + fmt.lower().lstrip(".")
    if suffix not in FORMATS:
        raise LeosteerError(f"picture format {fmt!r} is unknown; use png, svg or pdf")
    out = Path(out_dir)
    title = pass_title(pass_, index)
    written = [
        save_figure(
            sky_plot_figure(sims, pass_, beamwidth_deg, title, horizon),
            out / f"pass{index:02d}_sky{suffix}",
        )
    ]
    for name, sim in sims.items():
        fig = time_series_figure(sim, pass_, beamwidth_deg, title)
        written.append(save_figure(fig, out / f"pass{index:02d}_{name}{suffix}"))
    return written
