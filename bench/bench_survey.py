"""Benchmark: the whole catalog over Prague for 24 h, normal and flip at 1 Hz.

Run:  .venv/bin/python bench/bench_survey.py [--sizes 1000,2000,4000,all] [--workers 2]

What it measures, all in one run on the same machine:
- the whole catalog (the shared 2023-03-26 snapshot) on a local Dask cluster of --workers
  processes: wall time, passes, pass samples, cost per sample, peak memory (the largest resident
  set of this process and of any worker, from getrusage);
- time against catalog size (a fixed random mix of satellites of each size, so that each holds
  the same share of LEO and GEO) on that cluster, and against worker count (1 and 2) for the
  first size;
- the naive tracker's cost: skyfield called once per 1 s sample (satellite minus station, .at(t),
  .altaz()) over every pass of a few satellites of the same window, extrapolated to the
  catalog's pass samples. The naive loop only finds the target; it simulates no rotator.

Goal (issue 7): under 30 s and under 2 GB on this 2-core machine.

Found (2026-12-14, this 2-core machine, nothing else running;
`.venv/bin/python bench/bench_survey.py`; times include starting the local cluster):

    catalog: 7417 satellites (1 skipped), window 24 h, strategies normal,flip, 1 Hz, rotator spid-ras, beamwidth 10 deg
       1000 satellites, 2 workers:    10.8 s
       2000 satellites, 2 workers:    16.6 s
       4000 satellites, 2 workers:    23.6 s
       7417 satellites, 2 workers:    47.4 s
       1000 satellites, 1 workers:    18.5 s

    satellites workers   time s  passes     samples us/sample us/strategy-sample  x naive
          1000       1     18.5    6118     8679769     2.127              1.063       95
          1000       2     10.8    6118     8679769     1.240              0.620      163
          2000       2     16.6   12282    16706508     0.993              0.497      203
          4000       2     23.6   24664    32421287     0.727              0.364      278
          7417       2     47.4   45767    59388927     0.798              0.399      253

    naive skyfield loop: 202 us per sample, measured on 19112 samples of 5 satellites; extrapolated to the 7417 satellites' 59388927 samples: 3.3 h (target only, no rotator)
    whole catalog: 47.4 s on 2 workers (goal 30 s: NOT met); peak memory 265 MB (goal 2048 MB: met)

The same whole catalog in one process (`run_survey(..., workers=None)`) took 50.2 s. An earlier
run of this script gave 44.9 s on 2 workers. The first version (chunked precomputation, exact
SGP4 per sample, a 380-plane flip search) took 307 s.

What brought it down: SGP4 at 10 s nodes with a compiled Hermite interpolation of the
topocentric track, compiled off-boresight and metric loops, a least-squares flip plane,
identical plans simulated once, 64-satellite tasks, and glibc malloc settings for the workers
(Dask's MALLOC_TRIM_THRESHOLD_ had tripled a task's page faults).

What is left, and why the 30 s goal is not met:
- about 0.65 ms of numpy and Python per pass (45,767 passes);
- 24 M samples of geostationary satellites that stay up all day;
- two workers gain little over one process at this scale (47 s against 50 s), although two
  copies of the same work in two plain processes run nearly in parallel here. Not explained.
Reaching the goal would need the per-pass heuristics batched across passes.
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

import numpy as np

from leosteer import survey
from leosteer.passes import find_passes_many
from leosteer.rotator import preset
from leosteer.simulate import Scenario
from leosteer.station import Station
from leosteer.timescale import parse_time_utc, skyfield_times

CATALOG = (
    Path(__file__).resolve().parents[1].parent
    / "shared/data/catalog/celestrak_active_2023-03-26.txt"
)
PRAGUE = Station(50.10277778, 14.39222222, 243.0, name="prague")
START_S = parse_time_utc("2023-03-26T00:00:00Z")
END_S = START_S + 86400.0
STRATEGIES = ("normal", "flip")
NAIVE_SATELLITES = 5
GOAL_S = 30.0
GOAL_MEMORY_MB = 2048.0


def peak_memory_mb() -> float:
    """Largest resident set of this process or of any finished child (the Dask workers)."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, children) / 1024.0  # Linux reports KiB


def timed_survey(
    records: list[survey.TleRecord], workers: int | None
) -> tuple[float, survey.SurveyResult]:
    site = survey.SurveyStation("prague", PRAGUE, Scenario(preset("spid-ras"), 10.0))
    t0 = time.perf_counter()
    result = survey.run_survey(records, [site], START_S, END_S, STRATEGIES, workers=workers)
    return time.perf_counter() - t0, result


def pass_samples(table: object) -> float:
    """1 Hz samples simulated per strategy: floor(duration) + 1 per pass."""
    durations = np.asarray(table["duration_s"])  # type: ignore[index]
    return float(np.sum(np.floor(durations + 1e-9) + 1))


def naive_us_per_sample(records: list[survey.TleRecord]) -> tuple[float, int]:
    """skyfield once per 1 s sample over every pass of the given satellites."""
    from skyfield.api import EarthSatellite, wgs84

    sats = survey.satellites_of(records)
    passes = find_passes_many(sats, PRAGUE, START_S, END_S)
    topos = wgs84.latlon(PRAGUE.latitude_deg, PRAGUE.longitude_deg, elevation_m=PRAGUE.altitude_m)
    n = 0
    t0 = time.perf_counter()
    for (name, l1, l2), ps in zip(records, passes, strict=True):
        sat = EarthSatellite(l1, l2, name)
        diff = sat - topos
        for p in ps:
            for t_s in np.arange(p.aos_s, p.los_s + 1e-9, 1.0):
                diff.at(skyfield_times(float(t_s))).altaz()
                n += 1
    return (time.perf_counter() - t0) / max(n, 1) * 1e6, n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,2000,4000,all")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()

    catalog = survey.load_catalog(CATALOG, START_S, END_S)
    records = list(catalog.records)
    mix = np.random.default_rng(2023).permutation(len(records))
    sizes = [
        len(records) if s == "all" else min(int(s), len(records)) for s in args.sizes.split(",")
    ]
    print(
        f"catalog: {len(records)} satellites ({len(catalog.skipped)} skipped), window 24 h, "
        f"strategies {','.join(STRATEGIES)}, 1 Hz, rotator spid-ras, beamwidth 10 deg"
    )

    rows = []
    for size in sizes:
        subset = [records[i] for i in sorted(mix[:size])]
        wall_s, result = timed_survey(subset, args.workers)
        rows.append((size, args.workers, wall_s, result.table.num_rows, pass_samples(result.table)))
        print(f"  {size:5d} satellites, {args.workers} workers: {wall_s:7.1f} s", flush=True)
    first = [records[i] for i in sorted(mix[: sizes[0]])]
    for workers in (1, 2):
        if workers != args.workers:
            wall_s, result = timed_survey(first, workers)
            rows.append(
                (sizes[0], workers, wall_s, result.table.num_rows, pass_samples(result.table))
            )
            print(f"  {sizes[0]:5d} satellites, {workers} workers: {wall_s:7.1f} s", flush=True)

    naive_us, naive_n = naive_us_per_sample([records[i] for i in mix[:NAIVE_SATELLITES]])
    print()
    print(
        f"{'satellites':>10} {'workers':>7} {'time s':>8} {'passes':>7} {'samples':>11} "
        f"{'us/sample':>9} {'us/strategy-sample':>18} {'x naive':>8}"
    )
    for size, workers, wall_s, n_pass, samples in sorted(rows, key=lambda r: (r[1], r[0])):
        us = wall_s / samples * 1e6
        print(
            f"{size:10d} {workers:7d} {wall_s:8.1f} {n_pass:7d} {samples:11.0f} {us:9.3f} "
            f"{us / len(STRATEGIES):18.3f} {naive_us / us:8.0f}"
        )
    full = max((r for r in rows if r[1] == args.workers), key=lambda r: r[0])
    memory_mb = peak_memory_mb()
    naive_total_h = naive_us * full[4] / 1e6 / 3600.0
    print()
    print(
        f"naive skyfield loop: {naive_us:.0f} us per sample, measured on {naive_n} samples of "
        f"{NAIVE_SATELLITES} satellites; extrapolated to the {full[0]} satellites' "
        f"{full[4]:.0f} samples: {naive_total_h:.1f} h (target only, no rotator)"
    )
    print(
        f"whole catalog: {full[2]:.1f} s on {full[1]} workers (goal {GOAL_S:.0f} s: "
        f"{'met' if full[2] < GOAL_S else 'NOT met'}); peak memory {memory_mb:.0f} MB "
        f"(goal {GOAL_MEMORY_MB:.0f} MB: {'met' if memory_mb < GOAL_MEMORY_MB else 'NOT met'})"
    )


if __name__ == "__main__":
    main()
