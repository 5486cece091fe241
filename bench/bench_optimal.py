"""Benchmark: the optimal strategy's dynamic programme, and a design sweep.

1. `optimal` on IRIDIUM 148's 15-minute (908 s), 83 deg pass over Prague on a SPID RAS
   (az -180..540, el 0..180, 4.5 deg/s), 1 s cycle, on a 1 deg grid (721 x 181 cells, 910
   stages) and a 0.5 deg grid (1441 x 361). The baseline is the same dynamic programme with a
   brute-force best-predecessor search (every cell tries all (2R+1)^2 neighbours of its box,
   numba-compiled, forward pass only, no backtracking); the van Herk filter does O(1) work per
   cell whatever the reach.
2. A sweep of 6 beamwidths x 4 rates over 3 days of IRIDIUM 148 (22 passes), heuristics only
   (normal, flip, lead). The baseline is the naive loop: `plan_passes` afresh per combination.

Found on the 2-core development machine, otherwise idle (2026-12-14),
`python bench/bench_optimal.py`:

    pass: 908 s, max el 83.3 deg
    optimal 1 deg grid (721 x 181 cells, 910 stages): 1.17 s per pass; brute-force neighbour DP, forward pass alone: 12.98 s (ratio 11.0x)
    optimal 0.5 deg grid (1441 x 361 cells, 910 stages): 9.26 s per pass
    sweep 6 x 4 over 22 passes (3 days), heuristics: 1.13 s; naive plan_passes per combination 2.43 s (ratio 2.1x, 2.1 ms per pass and combination)

The 1 s goal for the 1 deg grid is not met (1.2-1.4 s over several runs, 1.1 s at best). Of a
run, the van Herk filter is about 60 %, the transposing copy between the two axis passes 20 %,
the stage cost 10 %; the backtracking recomputes most stages once from the checkpoints. Not
tried yet: a filter along the contiguous axis (no transpose), and pruning cells whose cost
already exceeds the best heuristic's (a small box around the satellite on easy passes).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numba
import numpy as np

from leosteer import optimal
from leosteer.elements import read_elements, select_satellite
from leosteer.passes import find_passes
from leosteer.rotator import preset
from leosteer.simulate import PassSimulator, Scenario, plan_passes
from leosteer.station import Station
from leosteer.sweep import run_sweep, scenario_for
from leosteer.timescale import parse_time_utc

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
PRAGUE = Station(50.10277778, 14.39222222, 243.0)
BEAMWIDTHS = (1.0, 2.0, 3.0, 5.0, 10.0, 30.0)
RATES = (1.0, 2.0, 4.5, 6.0)


@numba.njit(cache=True)
def _brute_step(prev: np.ndarray, ra: int, re: int, w: float, out: np.ndarray) -> None:
    n_el, n_az = prev.shape
    for j in range(n_el):
        for i in range(n_az):
            best = np.inf
            for dj in range(max(-re, -j), min(re, n_el - 1 - j) + 1):
                for di in range(max(-ra, -i), min(ra, n_az - 1 - i) + 1):
                    v = prev[j + dj, i + di] + w * (abs(di) + abs(dj))
                    if v < best:
                        best = v
            out[j, i] = best


def brute_forward_s(problem: optimal.Problem) -> float:
    cost = np.empty(problem.grid.shape)
    v = optimal.Solver(problem).initial()
    out = np.empty_like(v)
    _brute_step(v, 1, 1, 1.0, out)  # compile outside the timing
    t0 = time.perf_counter()
    for k in range(1, problem.n_stages):
        ra, re = (int(x) for x in problem.boxes[k].max(axis=0))
        _brute_step(v, ra, re, problem.travel_weight, out)
        optimal.stage_cost(
            cost,
            False,
            problem.grid.az_deg,
            problem.grid.el_deg,
            problem.t_az_deg[k],
            problem.t_el_deg[k],
            problem.t_weight[k],
            problem.half_beam_deg,
            problem.beamwidth_deg,
            problem.outage_cost,
            problem.per_axis,
        )  # the (el, az) layout throughout
        v = out + cost
    return time.perf_counter() - t0


def best_of(fn, repeats: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    sat = select_satellite(read_elements(DATA / "tle" / "iridium148_2023-085.tle"), "IRIDIUM 148")
    found = find_passes(
        sat, PRAGUE, parse_time_utc("2023-03-24T00:00:00Z"), parse_time_utc("2023-03-27T00:00:00Z")
    )
    high = max(found, key=lambda p: p.max_elevation_deg)
    print(f"pass: {high.duration_s:.0f} s, max el {high.max_elevation_deg:.1f} deg")
    for grid_deg, repeats in ((1.0, 3), (0.5, 1)):
        sim = PassSimulator(
            sat, PRAGUE, Scenario(preset("spid-ras"), 10.0, optimal_grid_deg=grid_deg), high
        )
        optimal.dp_plan(sim)  # compile / load the kernels
        dp_s = best_of(lambda sim=sim: optimal.dp_plan(sim), repeats)
        shape = optimal.JointGrid.for_caps(sim.scenario.caps, grid_deg).shape
        line = (
            f"optimal {grid_deg:g} deg grid ({shape[1]} x {shape[0]} cells, "
            f"{sim.cmd_t_s.size} stages): {dp_s:.2f} s per pass"
        )
        if grid_deg == 1.0:
            brute_s = brute_forward_s(optimal.build_problem(sim))
            line += (
                f"; brute-force neighbour DP, forward pass alone: {brute_s:.2f} s "
                f"(ratio {brute_s / dp_s:.1f}x)"
            )
        print(line, flush=True)

    base = Scenario(preset("spid-ras"), 10.0)
    axes = {"beamwidth": BEAMWIDTHS, "rate": RATES}
    strategies = ("normal", "flip", "lead")
    t0 = time.perf_counter()
    run_sweep([(sat, found)], PRAGUE, base, axes, strategies)
    sweep_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for bw in BEAMWIDTHS:
        for rate in RATES:
            plan_passes(
                sat, PRAGUE, scenario_for(base, {"beamwidth": bw, "rate": rate}), found, strategies
            )
    naive_s = time.perf_counter() - t0
    n = len(BEAMWIDTHS) * len(RATES)
    print(
        f"sweep {len(BEAMWIDTHS)} x {len(RATES)} over {len(found)} passes (3 days), "
        f"heuristics: {sweep_s:.2f} s; naive plan_passes per combination {naive_s:.2f} s "
        f"(ratio {naive_s / sweep_s:.1f}x, {1e3 * sweep_s / (n * len(found)):.1f} ms per "
        "pass and combination)"
    )
    assert math.isfinite(sweep_s)


if __name__ == "__main__":
    main()
