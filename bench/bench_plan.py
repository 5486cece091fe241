"""Planning: leosteer's `plan` against a naive per-sample tracker loop, in one process.

IRIDIUM 148 over Prague, 10 days from 2023-03-24T00:00Z, rotator `spid-ras`, beamwidth 10 deg,
1 Hz. leosteer: `find_passes` + `plan_passes` timed whole, for `normal` alone and for
normal,flip,lead (warm: numba compiled and skyfield's tables loaded by a first call that is
timed apart). Naive loop over the same passes and samples, `normal` only: skyfield once per
1-second sample (`(sat - topos).at(ts.utc(...)).altaz()`), a Python rate-limited turn (each axis
moves toward the target by at most rate * dt, azimuth the short way round) and the off-boresight
check, per sample. Kinematics plus metrics: the heuristic plans of every pass are built first,
then only `PassSimulator.run(plan)` is timed over all passes and strategies and divided by
samples x strategies.

Measured here once (`.venv/bin/python bench/bench_plan.py`; times in CPU seconds of the
process; this 2-core VM, otherwise idle; Python 3.11, numpy 2.4.6, numba 0.68.1, skyfield 1.55),
after the pass tracks moved to Hermite interpolation between SGP4 nodes and the metrics to
compiled loops (`run` is timed with reuse=False, so repeated plans are simulated again):

    times: CPU seconds of this process; load average 0.2 at the start, 0.4 at the end, on 2 cores
    IRIDIUM 148 over Prague, 10 days from 2023-03-24T00:00:00Z, spid-ras, beamwidth 10 deg, 1 Hz: 72 passes, 50967 samples
    (best of 3; first call, numba compilation included: 0.30 s for one pass)
    what                                                   total s   us/sample  naive/this
    naive loop, normal                                      10.550      206.99       1.0 x
    leosteer plan (find_passes + plan_passes), normal        0.061        1.19     174.0 x
    leosteer plan, normal+flip+lead (naive x3)               0.369        7.24      85.8 x
      look angles of the samples (PassSimulator)             0.014        0.27
      heuristic plans, normal + flip                         0.007        0.13
      PassSimulator.run, normal                              0.006        0.11
      PassSimulator.run, flip                                0.005        0.10
      PassSimulator.run, lead                                0.005        0.10
    goal plan >= 30 x naive (normal): 174.0 x, met
    goal kinematics + metrics < 1 us/sample/strategy: 0.102 us, met
    samples out of the beam, normal: leosteer 0, naive 0 of 50967 (the naive model has no 1 deg quantisation and no end-stop-aware azimuth branch, so the counts need not match)

Verdict: plan (normal) is 174 x faster than the naive loop (goal 30 x: met); all three
strategies together 86 x faster than three naive loops; kinematics plus metrics 0.10 us a sample
a strategy (goal 1 us: met). The naive loop ran on all 72 passes (no extrapolation).
"""

from __future__ import annotations

import datetime as dt
import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from skyfield.api import EarthSatellite, wgs84

from leosteer.elements import Satellite, read_elements, select_satellite
from leosteer.passes import Pass, find_passes
from leosteer.rotator import RotatorCaps, preset
from leosteer.simulate import PassSimulator, Scenario, plan_passes
from leosteer.station import Station
from leosteer.strategies import CommandPlan
from leosteer.timescale import DAY_S, parse_time_utc, skyfield_timescale

# The machine is shared with other jobs (2 cores), so wall time swings with their load; every
# part measured here is single-threaded, so this process's CPU time is the fairer clock.
clock = time.process_time

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
TLE_PATH = DATA / "tle" / "iridium148_2023-085.tle"
PRAGUE = Station(50.10277778, 14.39222222, 243.0)
START = "2023-03-24T00:00:00Z"
DAYS = 10
ROTATOR = "spid-ras"
BEAMWIDTH_DEG = 10.0
SAMPLE_RATE_HZ = 1.0
STRATEGIES = ("normal", "flip", "lead")
REPEATS = 3
NAIVE_BUDGET_S = 120.0  # past this the naive loop stops and is extrapolated per sample
GOAL_PLAN_SPEEDUP = 30.0
GOAL_RUN_US = 1.0


def best_of(n: int, func: Callable[[], Any]) -> tuple[float, Any]:
    best, out = math.inf, None
    for _ in range(n):
        t0 = clock()
        out = func()
        best = min(best, clock() - t0)
    return best, out


def whole_plan(
    sat: Satellite, scenario: Scenario, start: float, end: float, strategies: Sequence[str]
) -> Any:
    passes = find_passes(sat, PRAGUE, start, end)
    return plan_passes(sat, PRAGUE, scenario, passes, strategies)


# ----------------------------------------------------------------------------------------------
# The naive tracker, written as a skyfield user would write it.


def _unit(az_deg: float, el_deg: float) -> tuple[float, float, float]:
    az, el = math.radians(az_deg), math.radians(el_deg)
    return math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el)


def _angle_deg(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    return math.degrees(math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), dot))


def _step(current: float, target: float, max_step: float) -> float:
    return current + max(-max_step, min(max_step, target - current))


def naive_pass(
    es: EarthSatellite,
    topos: Any,
    ts: Any,
    p: Pass,
    caps: RotatorCaps,
    half_beam_deg: float,
    dt_s: float,
) -> tuple[int, int]:
    """(samples, samples out of the beam) of one pass, one skyfield call per sample."""
    n = int(math.floor(p.duration_s / dt_s + 1e-9)) + 1
    ant_az = ant_el = None
    lost = 0
    for k in range(n):
        stamp = dt.datetime.fromtimestamp(p.aos_s + k * dt_s, tz=dt.UTC)
        t = ts.utc(
            stamp.year,
            stamp.month,
            stamp.day,
            stamp.hour,
            stamp.minute,
            stamp.second + stamp.microsecond * 1e-6,
        )
        alt, az, _ = (es - topos).at(t).altaz()
        t_az, t_el = az.degrees, min(max(alt.degrees, 0.0), 90.0)
        if ant_az is None:  # pre-positioned at AOS, as leosteer's simulation starts
            ant_az, ant_el = t_az, t_el
        if _angle_deg(_unit(t_az, t_el), _unit(ant_az, ant_el)) > half_beam_deg:
            lost += 1
        short_way = ant_az + (t_az - ant_az + 180.0) % 360.0 - 180.0
        ant_az = _step(ant_az, short_way, caps.az_rate_deg_s * dt_s) % 360.0
        ant_el = _step(ant_el, t_el, caps.el_rate_deg_s * dt_s)
    return n, lost


def naive_loop(
    sat: Satellite, passes: Sequence[Pass], scenario: Scenario
) -> tuple[float, int, int, int]:
    """(seconds, samples, lost samples, passes done) until the passes or the budget run out."""
    ts = skyfield_timescale()
    es = EarthSatellite(sat.line1, sat.line2, sat.name, ts)
    topos = wgs84.latlon(PRAGUE.latitude_deg, PRAGUE.longitude_deg, elevation_m=PRAGUE.altitude_m)
    samples = lost = done = 0
    t0 = clock()
    for p in passes:
        n, k = naive_pass(
            es, topos, ts, p, scenario.caps, scenario.half_beam_deg, 1.0 / scenario.sample_rate_hz
        )
        samples, lost, done = samples + n, lost + k, done + 1
        if clock() - t0 > NAIVE_BUDGET_S:
            break
    return clock() - t0, samples, lost, done


# ----------------------------------------------------------------------------------------------
# Kinematics and metrics alone.


def build_plans(
    sat: Satellite, scenario: Scenario, passes: Sequence[Pass]
) -> tuple[float, float, list[tuple[PassSimulator, dict[str, CommandPlan]]]]:
    """Every pass's simulator and heuristic plans; times the look angles (the simulators'
    target tracks) and the normal and flip plans apart, as `run` does neither."""
    t0 = clock()
    sims = [PassSimulator(sat, PRAGUE, scenario, p) for p in passes]
    t1 = clock()
    plans = [
        {"normal": s.heuristic("normal", "normal"), "flip": s.heuristic("flip", "flip")}
        for s in sims
    ]
    t2 = clock()
    for sim, pl in zip(sims, plans, strict=True):  # lead's plan: the best of its search
        pl["lead"] = sim.simulate("lead").plan
    return t1 - t0, t2 - t1, list(zip(sims, plans, strict=True))


def time_runs(built: Sequence[tuple[PassSimulator, dict[str, CommandPlan]]]) -> dict[str, float]:
    per: dict[str, float] = {}
    for name in STRATEGIES:
        per[name], _ = best_of(REPEATS, lambda n=name: [s.run(pl[n], reuse=False) for s, pl in built])
    return per


# ----------------------------------------------------------------------------------------------


def main() -> None:
    load_start = os.getloadavg()[0]
    sat = select_satellite(read_elements(TLE_PATH), "IRIDIUM 148")
    scenario = Scenario(preset(ROTATOR), BEAMWIDTH_DEG, SAMPLE_RATE_HZ)
    start = parse_time_utc(START)
    end = start + DAYS * DAY_S
    passes = find_passes(sat, PRAGUE, start, end)

    t0 = clock()
    plan_passes(sat, PRAGUE, scenario, passes[:1], STRATEGIES)  # compiles numba, loads tables
    cold_s = clock() - t0
    t_normal, plan = best_of(REPEATS, lambda: whole_plan(sat, scenario, start, end, ["normal"]))
    t_all, _ = best_of(REPEATS, lambda: whole_plan(sat, scenario, start, end, STRATEGIES))
    samples = sum(p.simulations["normal"].t_s.size for p in plan.passes)
    lost_ours = sum(int((~p.simulations["normal"].in_beam).sum()) for p in plan.passes)

    t_naive, n_naive, lost_naive, done = naive_loop(sat, passes, scenario)
    naive_us = t_naive / n_naive * 1e6
    t_naive_all = naive_us * 1e-6 * samples

    t_look, t_heur, built = build_plans(sat, scenario, passes)
    runs = time_runs(built)
    print(
        f"times: CPU seconds of this process; load average {load_start:.1f} at the start, "
        f"{os.getloadavg()[0]:.1f} at the end, on {os.cpu_count()} cores"
    )
    report(
        {
            "passes": passes,
            "samples": samples,
            "cold_s": cold_s,
            "t_normal": t_normal,
            "t_all": t_all,
            "lost_ours": lost_ours,
            "t_naive": t_naive,
            "n_naive": n_naive,
            "lost_naive": lost_naive,
            "done": done,
            "naive_us": naive_us,
            "t_naive_all": t_naive_all,
            "t_look": t_look,
            "t_heur": t_heur,
            "runs": runs,
        }
    )


def report(r: dict[str, Any]) -> None:
    n, passes = r["samples"], r["passes"]
    us = 1e6 / n
    extrapolated = r["done"] < len(passes)
    ratio_normal = r["t_naive_all"] / r["t_normal"]
    ratio_all = 3.0 * r["t_naive_all"] / r["t_all"]
    run_total = sum(r["runs"].values())
    run_us = run_total / (n * len(STRATEGIES)) * 1e6
    print(
        f"IRIDIUM 148 over Prague, {DAYS} days from {START}, {ROTATOR}, beamwidth "
        f"{BEAMWIDTH_DEG:g} deg, {SAMPLE_RATE_HZ:g} Hz: {len(passes)} passes, {n} samples"
    )
    print(
        f"(best of {REPEATS}; first call, numba compilation included: {r['cold_s']:.2f} s "
        "for one pass)"
    )
    print(f"{'what':<52}{'total s':>10}{'us/sample':>12}{'naive/this':>12}")
    rows = [
        (
            "naive loop, normal" + (" (extrapolated)" if extrapolated else ""),
            r["t_naive_all"],
            r["naive_us"],
            1.0,
        ),
        (
            "leosteer plan (find_passes + plan_passes), normal",
            r["t_normal"],
            r["t_normal"] * us,
            ratio_normal,
        ),
        ("leosteer plan, normal+flip+lead (naive x3)", r["t_all"], r["t_all"] * us, ratio_all),
        ("  look angles of the samples (PassSimulator)", r["t_look"], r["t_look"] * us, None),
        ("  heuristic plans, normal + flip", r["t_heur"], r["t_heur"] * us, None),
    ]
    rows += [(f"  PassSimulator.run, {k}", v, v * us, None) for k, v in r["runs"].items()]
    for name, total, per, ratio in rows:
        print(
            f"{name:<52}{total:>10.3f}{per:>12.2f}{'' if ratio is None else f'{ratio:.1f} x':>12}"
        )
    if extrapolated:
        print(
            f"naive loop measured on the first {r['done']} of {len(passes)} passes "
            f"({r['n_naive']} samples, {r['t_naive']:.1f} s) and extrapolated per sample"
        )
    print(
        f"goal plan >= {GOAL_PLAN_SPEEDUP:g} x naive (normal): {ratio_normal:.1f} x, "
        f"{'met' if ratio_normal >= GOAL_PLAN_SPEEDUP else 'NOT met'}"
    )
    print(
        f"goal kinematics + metrics < {GOAL_RUN_US:g} us/sample/strategy: {run_us:.3f} us, "
        f"{'met' if run_us < GOAL_RUN_US else 'NOT met'}"
    )
    print(
        f"samples out of the beam, normal: leosteer {r['lost_ours']}, naive "
        f"{r['lost_naive']} of {r['n_naive']} (the naive model has no 1 deg quantisation and "
        "no end-stop-aware azimuth branch, so the counts need not match)"
    )


if __name__ == "__main__":
    main()
