"""Pass finding: leosteer's vectorised search against skyfield's `find_events`, one process.

(a) IRIDIUM 148 over Prague, 30 days from 2023-03-24T00:00Z: `find_passes` vs
    `EarthSatellite.find_events(topos, t0, t1, altitude_degrees=0.0)`, same passes, AOS/TCA/LOS
    compared.
(b) The whole CelesTrak active snapshot of 2023-03-26 over Prague for the 24 h from
    2023-03-26T00:00Z (the snapshot's own day, so no satellite is propagated back before its
    launch): `find_passes_many` on every satellite vs `find_events` on a random sample of 200
    (seed 20230326), extrapolated linearly to the catalog; pass counts compared on the sample.

Memory: the leosteer part runs first, right after the catalog is read, so the growth of
ru_maxrss (the process's peak resident set) across it bounds what it needed; a second run under
tracemalloc gives the peak of the Python and numpy heap during the search itself.

Measured here once (`.venv/bin/python bench/bench_passes.py`; times in CPU seconds of the
process; 2-core VM, otherwise idle in the last run; Python 3.11, numpy 2.4.6, sgp4 2.27, skyfield 1.55),
after the pass search moved to an elevation-rate scan at period/12 with Illinois/Newton
refinement (the first version, a period/80 value scan with bisection, took 15.1 s for (b): 1.9x):

    times: CPU seconds of this process; load average 0.2 at the start, 0.4 at the end, on 2 cores
    (a) IRIDIUM 148 over Prague, 30 days from 2023-03-24T00:00:00Z (best of 3)
        leosteer find_passes           22.2 ms  218 passes
        skyfield find_events           51.1 ms  218 passes
        ratio skyfield/leosteer         2.3 x
        largest gap to skyfield: AOS 0.123 s, TCA 0.121 s, LOS 0.123 s
    (b) 7418 satellites over Prague, 24 h from 2023-03-26T00:00:00Z
        leosteer find_passes_many      2.68 s   45768 passes, whole catalog
          of which the coarse scan     0.74 s   (look_angles_many on the scan_step_s grid, timed alone)
        skyfield find_events           0.82 s   on 200 random satellites (seed 20230326)
        skyfield, extrapolated        30.31 s   linearly to 7418 satellites (not measured)
        ratio skyfield/leosteer        11.3 x   (goal >= 10 x: met)
        agreement on the sample: 200/200 satellites with the same pass count (1217 leosteer vs 1217 skyfield passes; 0 skyfield failures)
        memory: ru_maxrss 100 MB after imports, 114 MB with the catalog read, +38 MB during find_passes_many; tracemalloc peak of the search 34 MB; process peak 207 MB (goal < 2048 MB: met)

Over the session's runs the catalog ratio was 11-14x (skyfield's own time varies with the load).
"""

from __future__ import annotations

import os
import random
import resource
import sys
import time
import tracemalloc
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from sgp4.api import SatrecArray
from skyfield.api import EarthSatellite, wgs84

from leosteer.elements import Satellite, read_elements, select_satellite
from leosteer.lookangles import look_angles_many
from leosteer.passes import Pass, find_passes, find_passes_many, scan_step_s
from leosteer.station import Station
from leosteer.timescale import DAY_S, parse_time_utc, skyfield_times, skyfield_timescale

# The machine is shared with other jobs (2 cores), so wall time swings with their load; every
# part measured here is single-threaded, so this process's CPU time is the fairer clock.
clock = time.process_time

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
TLE_PATH = DATA / "tle" / "iridium148_2023-085.tle"
CATALOG_PATH = DATA / "catalog" / "celestrak_active_2023-03-26.txt"
PRAGUE = Station(50.10277778, 14.39222222, 243.0)
SINGLE_START = "2023-03-24T00:00:00Z"
SINGLE_DAYS = 30
CATALOG_START = "2023-03-26T00:00:00Z"
CATALOG_HOURS = 24
SAMPLE_SIZE = 200
SAMPLE_SEED = 20230326
GOAL_SPEEDUP = 10.0
GOAL_PEAK_MB = 2048.0
RISE, CULMINATE, SET = 0, 1, 2


def rss_mb() -> float:
    """Peak resident set of this process so far (ru_maxrss is in KiB on Linux)."""
    scale = 1.0 if sys.platform == "darwin" else 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale / 2**20


def timed(func: Callable[[], Any]) -> tuple[float, Any]:
    t0 = clock()
    out = func()
    return clock() - t0, out


def best_of(n: int, func: Callable[[], Any]) -> tuple[float, Any]:
    runs = [timed(func) for _ in range(n)]
    return min(r[0] for r in runs), runs[-1][1]


def skyfield_topos() -> Any:
    return wgs84.latlon(PRAGUE.latitude_deg, PRAGUE.longitude_deg, elevation_m=PRAGUE.altitude_m)


def skyfield_events(
    sat: EarthSatellite, topos: Any, start_s: float, end_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """(POSIX seconds, event codes) of rises, culminations and sets."""
    t0, t1 = skyfield_times(start_s), skyfield_times(end_s)
    t, events = sat.find_events(topos, t0, t1, altitude_degrees=0.0)
    posix = t.utc_datetime() if len(events) else []
    return np.array([d.timestamp() for d in posix]), np.asarray(events)


def skyfield_pass_count(events: np.ndarray) -> int:
    """Passes as leosteer counts them: each rise opens one; a set before any rise closes a
    pass already in progress at the start; culminations alone mean a pass spanning the window."""
    edges = events[events != CULMINATE]
    if edges.size == 0:
        return int(events.size > 0)
    return int(np.count_nonzero(edges == RISE)) + int(edges[0] == SET)


def nearest_gap_s(ours: Sequence[float], theirs: np.ndarray) -> float:
    if not len(ours) or not theirs.size:
        return float("nan")
    return max(float(np.min(np.abs(theirs - t))) for t in ours)


def single_satellite(sat: Satellite) -> dict[str, float]:
    start = parse_time_utc(SINGLE_START)
    end = start + SINGLE_DAYS * DAY_S
    ts = skyfield_timescale()
    es = EarthSatellite.from_satrec(sat.satrec, ts)
    topos = skyfield_topos()
    find_passes(sat, PRAGUE, start, start + 3600.0)  # warm caches (IERS table, imports)
    skyfield_events(es, topos, start, start + 3600.0)
    t_ours, passes = best_of(3, lambda: find_passes(sat, PRAGUE, start, end))
    t_sky, (ev_t, ev) = best_of(3, lambda: skyfield_events(es, topos, start, end))
    whole = [p for p in passes if not p.partial]
    return {
        "t_ours": t_ours,
        "t_sky": t_sky,
        "n_ours": len(passes),
        "n_sky": skyfield_pass_count(ev),
        "d_aos": nearest_gap_s([p.aos_s for p in whole], ev_t[ev == RISE]),
        "d_tca": nearest_gap_s([p.tca_s for p in whole], ev_t[ev == CULMINATE]),
        "d_los": nearest_gap_s([p.los_s for p in whole], ev_t[ev == SET]),
    }


def leosteer_catalog(
    sats: Sequence[Satellite], start: float, end: float
) -> tuple[float, list[list[Pass]], float, float]:
    """Time the catalog search; then the RSS growth and the tracemalloc peak it caused."""
    rss_before = rss_mb()
    elapsed, passes = timed(lambda: find_passes_many(sats, PRAGUE, start, end))
    rss_growth = rss_mb() - rss_before
    tracemalloc.start()
    find_passes_many(sats, PRAGUE, start, end)
    heap_peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return elapsed, passes, rss_growth, heap_peak


def coarse_scan_s(
    sats: Sequence[Satellite], start: float, end: float, batch_size: int = 256
) -> float:
    """The search's first stage alone: look angles of every satellite on its scan grid."""
    t0 = clock()
    for b0 in range(0, len(sats), batch_size):
        batch = sats[b0 : b0 + batch_size]
        grid = np.arange(start, end + 1e-6, scan_step_s(batch))
        look_angles_many(SatrecArray([s.satrec for s in batch]), PRAGUE, grid)
    return clock() - t0


def skyfield_sample(
    sats: Sequence[Satellite], sample: Sequence[int], start: float, end: float
) -> tuple[float, dict[int, int], int]:
    """Time find_events over the sample; pass counts by index; satellites skyfield failed on."""
    ts = skyfield_timescale()
    topos = skyfield_topos()
    objs = {i: EarthSatellite.from_satrec(sats[i].satrec, ts) for i in sample}
    counts: dict[int, int] = {}
    failed = 0
    t0 = clock()
    for i in sample:
        try:
            counts[i] = skyfield_pass_count(skyfield_events(objs[i], topos, start, end)[1])
        except (ValueError, ZeroDivisionError):  # a decayed orbit can make the search fail
            failed += 1
    return clock() - t0, counts, failed


def catalog() -> dict[str, float]:
    start = parse_time_utc(CATALOG_START)
    end = start + CATALOG_HOURS * 3600.0
    rss_start = rss_mb()
    sats = read_elements(CATALOG_PATH, strict=False)
    rss_loaded = rss_mb()
    find_passes_many(sats[:8], PRAGUE, start, start + 3600.0)  # warm caches first
    t_ours, passes, rss_growth, heap_peak = leosteer_catalog(sats, start, end)
    t_scan = coarse_scan_s(sats, start, end)
    sample = random.Random(SAMPLE_SEED).sample(range(len(sats)), SAMPLE_SIZE)
    t_sky, counts, failed = skyfield_sample(sats, sample, start, end)
    agree = sum(counts[i] == len(passes[i]) for i in counts)
    return {
        "n_sats": len(sats),
        "n_passes": sum(len(p) for p in passes),
        "t_ours": t_ours,
        "t_scan": t_scan,
        "t_sky_sample": t_sky,
        "t_sky_catalog": t_sky * len(sats) / SAMPLE_SIZE,
        "agree": agree,
        "compared": len(counts),
        "failed": failed,
        "sky_sample_passes": sum(counts.values()),
        "our_sample_passes": sum(len(passes[i]) for i in counts),
        "rss_start": rss_start,
        "rss_loaded": rss_loaded,
        "rss_growth": rss_growth,
        "rss_peak": rss_mb(),
        "heap_peak": heap_peak,
    }


def report(a: dict[str, float], b: dict[str, float]) -> None:
    speed_a = a["t_sky"] / a["t_ours"]
    speed_b = b["t_sky_catalog"] / b["t_ours"]
    print(f"(a) IRIDIUM 148 over Prague, {SINGLE_DAYS} days from {SINGLE_START} (best of 3)")
    print(f"    leosteer find_passes      {a['t_ours'] * 1e3:9.1f} ms  {a['n_ours']} passes")
    print(f"    skyfield find_events      {a['t_sky'] * 1e3:9.1f} ms  {a['n_sky']} passes")
    print(f"    ratio skyfield/leosteer   {speed_a:9.1f} x")
    print(
        f"    largest gap to skyfield: AOS {a['d_aos']:.3f} s, TCA {a['d_tca']:.3f} s, "
        f"LOS {a['d_los']:.3f} s"
    )
    print(f"(b) {b['n_sats']:.0f} satellites over Prague, {CATALOG_HOURS} h from {CATALOG_START}")
    print(
        f"    leosteer find_passes_many {b['t_ours']:9.2f} s   {b['n_passes']:.0f} passes, "
        "whole catalog"
    )
    print(
        f"      of which the coarse scan {b['t_scan']:8.2f} s   (look_angles_many on the "
        "scan_step_s grid, timed alone)"
    )
    print(
        f"    skyfield find_events      {b['t_sky_sample']:9.2f} s   on {SAMPLE_SIZE} random "
        f"satellites (seed {SAMPLE_SEED})"
    )
    print(
        f"    skyfield, extrapolated    {b['t_sky_catalog']:9.2f} s   linearly to "
        f"{b['n_sats']:.0f} satellites (not measured)"
    )
    print(
        f"    ratio skyfield/leosteer   {speed_b:9.1f} x   (goal >= {GOAL_SPEEDUP:g} x: "
        f"{'met' if speed_b >= GOAL_SPEEDUP else 'NOT met'})"
    )
    print(
        f"    agreement on the sample: {b['agree']:.0f}/{b['compared']:.0f} satellites with "
        f"the same pass count ({b['our_sample_passes']:.0f} leosteer vs "
        f"{b['sky_sample_passes']:.0f} skyfield passes; {b['failed']:.0f} skyfield failures)"
    )
    print(
        f"    memory: ru_maxrss {b['rss_start']:.0f} MB after imports, {b['rss_loaded']:.0f} MB "
        f"with the catalog read, +{b['rss_growth']:.0f} MB during find_passes_many; "
        f"tracemalloc peak of the search {b['heap_peak']:.0f} MB; process peak "
        f"{b['rss_peak']:.0f} MB (goal < {GOAL_PEAK_MB:.0f} MB: "
        f"{'met' if b['rss_peak'] < GOAL_PEAK_MB else 'NOT met'})"
    )


def main() -> None:
    load_start = os.getloadavg()[0]
    b = catalog()  # first, so that the RSS figures are the leosteer part's own
    sat = select_satellite(read_elements(TLE_PATH), "IRIDIUM 148")
    a = single_satellite(sat)
    print(
        f"times: CPU seconds of this process; load average {load_start:.1f} at the start, "
        f"{os.getloadavg()[0]:.1f} at the end, on {os.cpu_count()} cores"
    )
    report(a, b)


if __name__ == "__main__":
    main()
