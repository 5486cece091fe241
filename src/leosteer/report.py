"""The HTML report of a plan: one self-contained page that answers, at a glance, which passes
need the flip (or another strategy than normal tracking) and what is lost otherwise.

Pictures are embedded as base64 PNG, so the page opens anywhere with no network and no files
beside it; `plan.json` (the same object as `plan --format json`) is written next to it. The
report directory is built in full beside its destination and then swapped in, so an interrupted
run leaves the previous report as it was.
"""

from __future__ import annotations

import base64
import contextlib
import html
import io
import json
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path

from matplotlib.figure import Figure

from . import plots
from .elements import EPOCH_WARNING_AGE_S
from .errors import LeosteerError
from .simulate import PassPlan, Simulation, WindowPlan
from .timescale import DAY_S, format_utc

GENERATOR = "leosteer report"
INDEX = "index.html"
PLAN_JSON = "plan.json"
REPORT_FILES = frozenset({INDEX, PLAN_JSON})
BASELINE = "normal"  # what today's trackers do: the strategy every other one is measured against


# ----------------------------------------------------------------------------------------------
# Text helpers


def esc(value: object) -> str:
    return html.escape(str(value), quote=True)


def hms(t_s: float) -> str:
    return format_utc(t_s)[11:19]


def seconds(value_s: float) -> str:
    return f"{value_s:.0f} s"


def baseline_name(plan: WindowPlan) -> str:
    return BASELINE if BASELINE in plan.strategies else plan.strategies[0]


def _day_offset(t_s: float, epoch_s: float) -> str:
    days = (t_s - epoch_s) / DAY_S
    return f"{abs(days):.2f} days {'before' if days < 0 else 'after'} the epoch"


def describe_inputs(
    plan: WindowPlan, window_s: tuple[float, float] | None, extra: Mapping[str, str]
) -> dict[str, str]:
    """What the plan was made from; `extra` (from the command line) adds or overrides rows."""
    sat, st, sc = plan.satellite, plan.station, plan.scenario
    caps = sc.caps
    if window_s is None and plan.passes:
        window_s = (plan.passes[0].pass_.aos_s, plan.passes[-1].pass_.los_s)
    rows = {
        "satellite": f"{sat.name} ({sat.norad_id})",
        "elements epoch": format_utc(sat.epoch_s),
    }
    if window_s is not None:
        rows["elements age"] = (
            f"the window starts {_day_offset(window_s[0], sat.epoch_s)} "
            f"and ends {_day_offset(window_s[1], sat.epoch_s)}"
        )
    rows |= {
        "station": (
            f"{st.latitude_deg:.6f}, {st.longitude_deg:.6f}, {st.altitude_m:g} m"
            + (f"{'; horizon mask' if st.horizon else ''}")
        ),
        "rotator": (
            f"{caps.name}: az {caps.az_min_deg:g}..{caps.az_max_deg:g} deg at "
            f"{caps.az_rate_deg_s:.3g} deg/s, el {caps.el_min_deg:g}..{caps.el_max_deg:g}"
            f" deg at {caps.el_rate_deg_s:.3g} deg/s, resolution {caps.resolution_deg:g}"
            f" deg, {caps.motion}, cycle {caps.cycle_s:g} s"
        ),
        "beamwidth": (
            f"{sc.beamwidth_deg:g} deg (HPBW; a sample is lost when the "
            f"off-boresight angle exceeds {sc.half_beam_deg:g} deg, {sc.criterion})"
        ),
        "strategies": ", ".join(plan.strategies),
        "sample rate": f"{sc.sample_rate_hz:g} Hz",
    }
    rows.update({k: str(v) for k, v in extra.items()})
    return rows


def age_warning(plan: WindowPlan, window_s: tuple[float, float] | None) -> str | None:
    if window_s is None:
        return None
    age_s = max(abs(t - plan.satellite.epoch_s) for t in window_s)
    if age_s <= EPOCH_WARNING_AGE_S:
        return None
    return (
        f"The elements are {age_s / DAY_S:.1f} days from the window: SGP4's along-track "
        "error grows by about a few km a day; use fresher elements."
    )


# ----------------------------------------------------------------------------------------------
# Verdicts: what a glance at a row must say


def pass_verdict(pp: PassPlan, baseline: str) -> tuple[str, bool]:
    """(text, needs another strategy than the baseline)."""
    rec = pp.recommended
    if rec is None:
        return "no strategy is feasible on this rotator", True
    rec_sim = pp.simulations[rec]
    rec_m = rec_sim.metrics
    gain_s = pp.simulations[baseline].metrics.outage_s - rec_m.outage_s
    # From what the antenna did, not the plan's label: did it really work over the zenith?
    over = rec != "flip" and float(rec_sim.antenna_el_deg.max(initial=0.0)) > 90.0
    flip = " (over the zenith)" if over else ""
    if rec != baseline and gain_s > 0:
        text = f"use {rec}{flip}: {baseline} loses {seconds(gain_s)} more"
        if rec_m.outage_s > 0:
            text += f"; {seconds(rec_m.outage_s)} still lost"
        return text, True
    if rec_m.outage_s == 0:
        return f"{baseline} keeps the whole pass", False
    return f"every strategy loses at least {seconds(rec_m.outage_s)}", False


def headline(plan: WindowPlan) -> str:
    base = baseline_name(plan)
    needing = [i for i, pp in enumerate(plan.passes, 1) if pass_verdict(pp, base)[1]]
    n = len(plan.passes)
    if n == 0:
        return "No passes in the window."
    lost_base = sum(pp.simulations[base].metrics.outage_s for pp in plan.passes)
    lost_rec = sum(_recommended_outage_s(pp) for pp in plan.passes)
    if not needing:
        return (
            f"{n} passes. None needs the flip or another strategy: {base} tracking loses "
            f"{seconds(lost_base)} in total."
        )
    listed = ", ".join(f"#{i}" for i in needing)
    verb = "needs" if len(needing) == 1 else "need"
    return (
        f"{n} passes. {len(needing)} {verb} another strategy than {base} ({listed}): "
        f"{base} tracking loses {seconds(lost_base)} in total, the recommended strategies "
        f"{seconds(lost_rec)}."
    )


def _recommended_outage_s(pp: PassPlan) -> float:
    if pp.recommended is None:
        return pp.pass_.duration_s
    return pp.simulations[pp.recommended].metrics.outage_s


# ----------------------------------------------------------------------------------------------
# HTML pieces

CSS = """
body { font-family: system-ui, sans-serif; margin: 1.5rem auto; max-width: 1400px;
       padding: 0 1rem; color: #111; line-height: 1.4; }
h1 { font-size: 1.5rem; margin-bottom: .3rem; }
h2 { font-size: 1.2rem; margin-top: 2rem; border-bottom: 1px solid #ccc; }
.headline { font-size: 1.1rem; background: #f3f3f3; padding: .6rem .8rem;
            border-left: 6px solid #0072B2; }
.warning { background: #fdf0e6; border-left: 6px solid #D55E00; padding: .5rem .8rem; }
table { border-collapse: collapse; margin: .5rem 0 1rem; font-variant-numeric: tabular-nums; }
th, td { border: 1px solid #bbb; padding: .25rem .5rem; text-align: right; }
th { background: #eee; }
td.text, th.text { text-align: left; }
td.time { white-space: nowrap; }
td.kept { background: #d8efe6; }
td.lost { background: #f6d2bc; }
td.lost.heavy { background: #e8a27a; }
td.na { background: #e5e5e5; color: #555; }
td.best { font-weight: bold; outline: 3px solid #0072B2; outline-offset: -3px; }
tr.needs td.verdict { background: #fbe3a6; font-weight: bold; }
tr.needs td.num a { font-weight: bold; }
dl.inputs { display: grid; grid-template-columns: max-content auto; gap: .15rem 1rem; }
dl.inputs dt { font-weight: bold; }
dl.inputs dd { margin: 0; }
/* Sky plot and time series side by side, scaled to the page; a second time series (the
   baseline strategy) goes under the first. Column widths follow the pictures' pixel widths. */
.figures { display: grid; grid-template-columns: minmax(0, 66fr) minmax(0, 90fr);
           gap: .8rem; align-items: start; }
.figures img { width: 100%; height: auto; border: 1px solid #ddd; }
.figures img.extra { grid-column: 2; }
.legend span { display: inline-block; padding: 0 .4rem; margin-right: .4rem; }
"""


def inputs_html(rows: Mapping[str, str]) -> str:
    items = "".join(f"<dt>{esc(k)}</dt><dd>{esc(v)}</dd>" for k, v in rows.items())
    return f'<dl class="inputs">{items}</dl>'


def summary_html(plan: WindowPlan) -> str:
    total_s = sum(pp.pass_.duration_s for pp in plan.passes)
    head = (
        "<tr><th class='text'>strategy</th><th>passes kept whole</th><th>lost</th>"
        "<th>kept</th><th>kept share</th></tr>"
    )
    rows = []
    totals = plan.totals()
    for name in plan.strategies:
        lost = totals[name]["outage_s"]
        rows.append(
            _summary_row(
                name, int(totals[name]["passes_kept_whole"]), lost, total_s, len(plan.passes)
            )
        )
    rec_lost = sum(_recommended_outage_s(pp) for pp in plan.passes)
    rec_whole = sum(_recommended_outage_s(pp) == 0 for pp in plan.passes)
    rows.append(
        _summary_row("recommended per pass", rec_whole, rec_lost, total_s, len(plan.passes))
    )
    return f'<table id="summary"><thead>{head}</thead><tbody>{"".join(rows)}</tbody></table>'


def _summary_row(name: str, whole: int, lost_s: float, total_s: float, n: int) -> str:
    share = 100.0 * (total_s - lost_s) / total_s if total_s > 0 else 100.0
    cls = "kept" if lost_s == 0 else "lost"
    return (
        f"<tr><td class='text'>{esc(name)}</td><td>{whole} of {n}</td>"
        f"<td class='{cls}'>{seconds(lost_s)}</td><td>{seconds(total_s - lost_s)}</td>"
        f"<td>{share:.1f} %</td></tr>"
    )


def _outage_cell(pp: PassPlan, name: str) -> str:
    m = pp.simulations[name].metrics
    best = " best" if name == pp.recommended else ""
    if not m.feasible:
        return f"<td class='na{best}' title='not feasible on this rotator'>n/a</td>"
    if m.outage_s == 0:
        return f"<td class='kept{best}'>&#10003; 0 s</td>"
    heavy = " heavy" if m.outage_s >= 0.1 * pp.pass_.duration_s else ""
    return (
        f"<td class='lost{heavy}{best}' title='longest outage "
        f"{m.longest_outage_s:.0f} s'>{seconds(m.outage_s)}</td>"
    )


def pass_table_html(plan: WindowPlan) -> str:
    base = baseline_name(plan)
    strategy_heads = "".join(f"<th>{esc(n)} lost</th>" for n in plan.strategies)
    head = (
        "<tr><th>#</th><th class='text'>AOS (UTC)</th><th>TCA</th><th>LOS</th>"
        "<th>duration</th><th>max el</th><th>peak az rate</th>"
        f"{strategy_heads}<th class='text'>recommended</th>"
        "<th class='text'>verdict</th></tr>"
    )
    rows = []
    for i, pp in enumerate(plan.passes, 1):
        p = pp.pass_
        verdict, needs = pass_verdict(pp, base)
        cells = "".join(_outage_cell(pp, n) for n in plan.strategies)
        rows.append(
            f"<tr class='{'needs' if needs else 'ok'}'>"
            f"<td class='num'><a href='#pass-{i}'>{i}</a></td>"
            f"<td class='text time'>{esc(format_utc(p.aos_s))}</td>"
            f"<td class='time'>{hms(p.tca_s)}</td><td class='time'>{hms(p.los_s)}</td><td>{p.duration_s / 60.0:.1f} min</td>"
            f"<td>{p.max_elevation_deg:.1f}&deg;</td><td>{pp.peak_az_rate_deg_s:.1f}&deg;/s</td>"
            f"{cells}<td class='text'>{esc(pp.recommended or 'none')}</td>"
            f"<td class='text verdict'>{esc(verdict)}</td></tr>"
        )
    return (
        f'<table id="passes"><thead>{head}</thead><tbody>{"".join(rows)}</tbody></table>'
        "<p class='legend'><span style='background:#d8efe6'>&#10003; whole pass kept</span>"
        "<span style='background:#f6d2bc'>seconds lost</span>"
        "<span style='background:#e8a27a'>10 % or more of the pass lost</span>"
        "<span style='outline:3px solid #0072B2'>recommended</span>"
        "<span style='background:#fbe3a6'>needs another strategy</span></p>"
    )


def figure_png_base64(fig: Figure) -> str:
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=plots.DPI, metadata={"Software": None})
    finally:
        fig.clear()
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _img(fig: Figure, alt: str, css_class: str = "") -> str:
    w, h = (round(v * plots.DPI) for v in fig.get_size_inches())
    cls = f' class="{css_class}"' if css_class else ""
    return (
        f'<img src="data:image/png;base64,{figure_png_base64(fig)}" width="{w}" '
        f'height="{h}" alt="{esc(alt)}"{cls}>'
    )


def shown_strategies(pp: PassPlan, baseline: str) -> list[str]:
    """The recommended strategy's time series, and the baseline's when it differs."""
    first = pp.recommended or baseline
    return [first] + ([baseline] if baseline != first else [])


def pass_section_html(plan: WindowPlan, pp: PassPlan, index: int) -> str:
    base = baseline_name(plan)
    title = plots.pass_title(pp.pass_, index)
    bw = plan.scenario.beamwidth_deg
    sims: dict[str, Simulation] = pp.simulations
    figs = [
        _img(
            plots.sky_plot_figure(
                sims, pp.pass_, bw, title, plan.station.horizon, highlight=pp.recommended
            ),
            f"sky plot of pass {index}",
        )
    ]
    for k, name in enumerate(shown_strategies(pp, base)):
        fig = plots.time_series_figure(sims[name], pp.pass_, bw, title)
        figs.append(_img(fig, f"{name} time series of pass {index}", "extra" if k else ""))
    verdict, _ = pass_verdict(pp, base)
    return (
        f"<section id='pass-{index}'><h2>{esc(title)}</h2>"
        f"<p>Recommended: <b>{esc(pp.recommended or 'none')}</b>. {esc(verdict)}.</p>"
        f"<div class='figures'>{''.join(figs)}</div></section>"
    )


def render_html(
    plan: WindowPlan, inputs: Mapping[str, str], window_s: tuple[float, float] | None = None
) -> str:
    sat = plan.satellite
    warning = age_warning(plan, window_s)
    warn_html = f"<p class='warning'>{esc(warning)}</p>" if warning else ""
    sections = "".join(pass_section_html(plan, pp, i) for i, pp in enumerate(plan.passes, 1))
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<meta name='generator' content='{GENERATOR}'>"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        f"<title>leosteer plan: {esc(sat.name)}</title><style>{CSS}</style></head><body>"
        f"<h1>leosteer plan: {esc(sat.name)} ({sat.norad_id})</h1>"
        f"<p class='headline'>{esc(headline(plan))}</p>{warn_html}"
        f"<h2>Inputs</h2>{inputs_html(describe_inputs(plan, window_s, inputs))}"
        f"<h2>Summary</h2>{summary_html(plan)}"
        f"<h2>Passes</h2>{pass_table_html(plan)}"
        f"<p>All times UTC. The data: <a href='{PLAN_JSON}'>{PLAN_JSON}</a>.</p>"
        f"{sections}</body></html>\n"
    )


# ----------------------------------------------------------------------------------------------
# Atomic directory swap


def _check_replaceable(out_dir: Path) -> None:
    """Only an empty directory or an earlier report may be replaced: `--report .` must never
    swap away someone's working directory."""
    if not out_dir.exists():
        return
    if not out_dir.is_dir():
        raise LeosteerError(f"report directory {str(out_dir)!r} is a file; give a directory")
    names = {p.name for p in out_dir.iterdir()}
    index = out_dir / INDEX
    ours = index.is_file() and GENERATOR in index.read_text(encoding="utf-8", errors="replace")
    if names and not (ours and names <= REPORT_FILES):
        raise LeosteerError(
            f"report directory {str(out_dir)!r} holds other files than an earlier leosteer "
            "report; give a new or empty directory, e.g. --report report"
        )


@contextlib.contextmanager
def _staging_dir(out_dir: Path) -> Iterator[Path]:
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", suffix=".new", dir=out_dir.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _swap_in(new: Path, out_dir: Path) -> None:
    """Rename the old report away, the new one in, then delete the old one."""
    old = None
    if out_dir.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", suffix=".old", dir=out_dir.parent))
        old.rmdir()
        os.rename(out_dir, old)
    try:
        os.rename(new, out_dir)
    except BaseException:
        if old is not None:
            os.rename(old, out_dir)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def write_report(
    plan: WindowPlan,
    out_dir: Path,
    *,
    inputs: Mapping[str, str],
    window_s: tuple[float, float] | None = None,
) -> Path:
    """Write `out_dir/index.html` and `out_dir/plan.json`; returns the index path.

    `window_s` (start, end) gives the elements' age relative to the planning window; without
    it the age is given at the first AOS and the last LOS.
    """
    out_dir = Path(out_dir)
    _check_replaceable(out_dir)
    with _staging_dir(out_dir) as tmp:
        (tmp / PLAN_JSON).write_text(json.dumps(plan.to_dict(), indent=2) + "\n", encoding="utf-8")
        (tmp / INDEX).write_text(render_html(plan, inputs, window_s), encoding="utf-8")
        os.chmod(tmp, 0o755)  # mkdtemp makes it 0700; a report is meant to be shared
        _swap_in(tmp, out_dir)
    return out_dir / INDEX
