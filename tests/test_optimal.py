"""The optimal strategy: the DP kernels against brute force, and the plan against heuristics."""

from __future__ import annotations

import itertools
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from leosteer import optimal
from leosteer.elements import read_elements, select_satellite
from leosteer.passes import Pass, find_passes, find_passes_many
from leosteer.rotator import RotatorCaps, preset
from leosteer.simulate import PassSimulator, Scenario
from leosteer.station import Station
from leosteer.timescale import parse_time_utc

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
PRAGUE = Station(50.10277778, 14.39222222, 243.0)
HEURISTICS = ("normal", "flip", "lead")
FLOAT_SLACK = 1e-9  # cost sums of a few hundred terms agree to far better than this
ONE_SAMPLE_S = 1.0
FULL_RATE_SHARE = 0.9  # an axis 'at full rate' moves at least this share of its rate


def direct_cone_min(f: np.ndarray, radius: int, w: float) -> np.ndarray:
    """min over |d| <= radius of f[j + d] + w |d| along axis 0, by looking at every neighbour."""
    out = np.full_like(f, np.inf)
    n = f.shape[0]
    for d in range(-radius, radius + 1):
        lo, hi = max(0, -d), min(n, n - d)
        if lo < hi:
            out[lo:hi] = np.minimum(out[lo:hi], f[lo + d : hi + d] + w * abs(d))
    return out


@pytest.mark.parametrize("n_rows", [1, 2, 5, 9, 23])
@pytest.mark.parametrize("radius", [0, 1, 2, 4, 7, 30])
def test_cone_filter_equals_neighbour_search(n_rows: int, radius: int) -> None:
    rng = np.random.default_rng(n_rows * 100 + radius)
    f = rng.random((n_rows, 13)) * 10.0
    f[rng.random(f.shape) < 0.1] = np.inf  # unreachable cells stay unreachable
    out, su, sd = (np.empty_like(f) for _ in range(3))
    optimal.cone_min_axis0(f, radius, 0.37, out, su, sd)
    np.testing.assert_allclose(out, direct_cone_min(f, radius, 0.37), rtol=0, atol=1e-12)


def tiny_caps(**kw: object) -> RotatorCaps:
    base = dict(
        name="tiny",
        az_min_deg=0.0,
        az_max_deg=40.0,
        el_min_deg=0.0,
        el_max_deg=30.0,
        az_rate_deg_s=20.0,
        el_rate_deg_s=10.0,
        cycle_s=1.0,
    )
    base.update(kw)
    return RotatorCaps(**base)  # type: ignore[arg-type]


def tiny_problem(
    caps: RotatorCaps, n_stages: int, start: tuple[int, int] | None, seed: int
) -> optimal.Problem:
    """A target that wanders over a 10 deg grid; a beam narrow enough that cells matter."""
    grid = optimal.JointGrid.for_caps(caps, 10.0)
    rng = np.random.default_rng(seed)
    t_az = np.cumsum(rng.uniform(-12, 12, n_stages)) % 40.0
    t_el = np.clip(15.0 + np.cumsum(rng.uniform(-8, 8, n_stages)), 0.0, 30.0)
    boxes = [np.zeros((1, 2), dtype=np.int64)] + [
        np.array(optimal.reach_boxes(caps, 1.0, 10.0, True), dtype=np.int64)
        for _ in range(n_stages - 1)
    ]
    return optimal.Problem(
        grid,
        np.arange(n_stages),
        t_az[:, None],
        t_el[:, None],
        np.ones((n_stages, 1)),
        boxes,
        7.0,
        14.0,
        start,
    )


def reachable(problem: optimal.Problem, k: int, a: tuple[int, int], b: tuple[int, int]) -> bool:
    d_el, d_az = abs(a[0] - b[0]), abs(a[1] - b[1])
    return any(d_az <= ra and d_el <= re for ra, re in problem.boxes[k])


def stage_costs(problem: optimal.Problem) -> list[np.ndarray]:
    solver = optimal.Solver(problem)
    return [
        optimal.Solver.view(k, solver.cost(k, np.empty(solver.shape(k)))).copy()
        for k in range(problem.n_stages)
    ]


def brute_force_dp(problem: optimal.Problem) -> float:
    """Least path cost by a plain DP that tries every predecessor of every cell."""
    costs = stage_costs(problem)
    cells = list(np.ndindex(problem.grid.shape))
    v = costs[0].copy()
    if problem.start_cell is not None:
        keep = v[problem.start_cell]
        v[:] = np.inf
        v[problem.start_cell] = keep
    for k in range(1, problem.n_stages):
        new = np.full_like(v, np.inf)
        for c in cells:
            for p in cells:
                if reachable(problem, k, p, c):
                    step = problem.travel_weight * (abs(c[0] - p[0]) + abs(c[1] - p[1]))
                    new[c] = min(new[c], v[p] + step)
        v = new + costs[k]
    return float(v.min())


def exhaustive(problem: optimal.Problem) -> float:
    """Least cost over every feasible sequence of cells, each tried one by one."""
    costs = stage_costs(problem)
    cells = list(np.ndindex(problem.grid.shape))
    best = np.inf
    for path in itertools.product(cells, repeat=problem.n_stages):
        if problem.start_cell is not None and path[0] != problem.start_cell:
            continue
        if all(reachable(problem, k, path[k - 1], path[k]) for k in range(1, len(path))):
            steps = sum(
                abs(a[0] - b[0]) + abs(a[1] - b[1]) for a, b in zip(path, path[1:], strict=False)
            )
            total = sum(c[cell] for c, cell in zip(costs, path, strict=True))
            best = min(best, total + problem.travel_weight * steps)
    return best


@pytest.mark.parametrize("motion", ["simultaneous", "sequential"])
@pytest.mark.parametrize("start", [None, (1, 2)])
def test_dp_agrees_with_brute_force(motion: str, start: tuple[int, int] | None) -> None:
    problem = tiny_problem(tiny_caps(motion=motion), 30, start, seed=3)
    path, total = optimal.solve(problem)  # 30 stages: several checkpoint segments
    assert abs(optimal.path_cost(problem, path) - total) < FLOAT_SLACK
    for k in range(1, problem.n_stages):
        assert reachable(problem, k, tuple(path[k - 1]), tuple(path[k]))
    if start is not None:
        assert tuple(path[0]) == start
    assert abs(brute_force_dp(problem) - total) < FLOAT_SLACK


def test_brute_force_agrees_with_every_path_on_a_tiny_grid() -> None:
    caps = tiny_caps(az_max_deg=20.0, el_max_deg=10.0, el_rate_deg_s=5.0)  # 3 x 2 cells
    problem = tiny_problem(caps, 5, None, seed=11)
    _, total = optimal.solve(problem)
    assert abs(exhaustive(problem) - total) < FLOAT_SLACK
    assert abs(brute_force_dp(problem) - total) < FLOAT_SLACK


def test_outage_outweighs_any_loss_and_travel() -> None:
    problem = tiny_problem(tiny_caps(), 12, None, seed=5)
    worst_in_beam = optimal.BEAM_EDGE_LOSS_DB * problem.t_weight.sum()
    max_cells = sum(int(b[:, 0].max() + b[:, 1].max()) for b in problem.boxes[1:])
    assert problem.outage_cost > worst_in_beam + problem.travel_weight * max_cells


@cache
def iridium() -> tuple[object, list[Pass]]:
    sat = select_satellite(read_elements(DATA / "tle" / "iridium148_2023-085.tle"), "IRIDIUM 148")
    found = find_passes(
        sat, PRAGUE, parse_time_utc("2023-03-24T00:00:00Z"), parse_time_utc("2023-03-27T00:00:00Z")
    )
    return sat, found


def test_smart_manoeuvre_beats_every_heuristic() -> None:
    """IRIDIUM 148's 83 deg pass on a SPID slowed to 2 deg/s with a 10 deg beam.

    Every heuristic chases the azimuth swing at culmination and loses seconds; the planned
    trajectory starts the swing before culmination (while the satellite is still in the beam)
    and keeps the whole pass.
    """
    sat, found = iridium()
    high = max(found, key=lambda p: p.max_elevation_deg)
    caps = preset("spid-ras").replace(az_rate_deg_s=2.0, el_rate_deg_s=2.0)
    sim = PassSimulator(sat, PRAGUE, Scenario(caps, 10.0, optimal_grid_deg=2.0), high)
    best_heuristic = min(sim.simulate(n).metrics.outage_s for n in HEURISTICS)
    result = sim.simulate("optimal")
    assert result.metrics.outage_s < best_heuristic
    assert result.plan.note.startswith("dynamic programme")
    # the swing starts early: 30 s before culmination the azimuth axis already turns at its
    # full rate, with the satellite still in the beam
    early = (sim.t_s >= high.tca_s - 30.0) & (sim.t_s <= high.tca_s - 10.0)
    az_rate_deg_s = np.abs(np.diff(result.antenna_az_deg[early])) / sim.dt_s
    assert az_rate_deg_s.mean() >= FULL_RATE_SHARE * caps.az_rate_deg_s
    assert result.in_beam.all()


@cache
def high_catalog_passes() -> list[tuple[object, Pass]]:
    """High passes (>= 60 deg) of one catalog satellite in seven, over half a day."""
    cat = read_elements(DATA / "catalog" / "celestrak_active_2023-03-26.txt")
    leo = [s for s in cat if s.period_s < 110 * 60][::7]
    start = parse_time_utc("2023-03-26T00:00:00Z")
    found = find_passes_many(leo, PRAGUE, start, start + 12 * 3600.0)
    return [
        (s, p)
        for s, ps in zip(leo, found, strict=True)
        for p in ps
        if p.max_elevation_deg >= 60.0 and not p.partial
    ][:24]


CONFIGS = [
    (preset("spid-ras"), 10.0),
    (preset("spid-ras").replace(az_rate_deg_s=2.0, el_rate_deg_s=2.0), 5.0),
    (preset("yaesu-g5500"), 20.0),
    (preset("hamlib-dummy"), 8.0),
    (preset("spid-ras").replace(motion="sequential", az_rate_deg_s=3.0, el_rate_deg_s=3.0), 10.0),
    (
        preset("spid-ras").replace(
            az_accel_deg_s2=5.0, el_accel_deg_s2=5.0, az_rate_deg_s=2.5, el_rate_deg_s=2.5
        ),
        6.0,
    ),
]


def test_optimal_never_loses_more_than_the_best_heuristic() -> None:
    cases = high_catalog_passes()
    assert len(cases) >= 20
    strictly_better = 0
    for n, (sat, p) in enumerate(cases):
        caps, beam = CONFIGS[n % len(CONFIGS)]
        sim = PassSimulator(sat, PRAGUE, Scenario(caps, beam, optimal_grid_deg=2.0), p)
        best = min(sim.simulate(name).metrics.outage_s for name in HEURISTICS)
        result = sim.simulate("optimal")
        assert result.metrics.outage_s <= best, (sat.name, caps, beam)
        strictly_better += result.metrics.outage_s < best
    assert strictly_better >= 3  # the DP is doing real work, not just picking a heuristic


def test_start_position_is_the_first_cell_and_its_slew_counts() -> None:
    sat, found = iridium()
    high = max(found, key=lambda p: p.max_elevation_deg)
    park = (0.0, 90.0)
    sim = PassSimulator(
        sat,
        PRAGUE,
        Scenario(preset("spid-ras"), 10.0, start_position=park, optimal_grid_deg=2.0),
        high,
    )
    problem = optimal.build_problem(sim)
    path, _ = optimal.solve(problem)
    assert problem.grid.az_deg[path[0, 1]] == park[0]
    assert problem.grid.el_deg[path[0, 0]] == park[1]
    result = sim.simulate("optimal")
    assert result.metrics.outage_s >= ONE_SAMPLE_S  # park is far from the AOS direction
    assert result.metrics.outage_s <= min(sim.simulate(n).metrics.outage_s for n in HEURISTICS)


def test_plan_is_in_the_rotator_range_and_one_command_per_cycle() -> None:
    sat, found = iridium()
    caps = preset("yaesu-g5500")
    sim = PassSimulator(sat, PRAGUE, Scenario(caps, 10.0, optimal_grid_deg=2.0), found[1])
    plan = optimal.dp_plan(sim)
    np.testing.assert_array_equal(plan.cmd_t_s, sim.cmd_t_s)
    assert caps.az_min_deg <= plan.cmd_az_deg.min() and plan.cmd_az_deg.max() <= caps.az_max_deg
    assert caps.el_min_deg <= plan.cmd_el_deg.min() and plan.cmd_el_deg.max() <= caps.el_max_deg
    assert plan.geometry == ("flip" if (plan.cmd_el_deg > 90.0).any() else "normal")
    assert plan.strategy == "optimal" and plan.feasible


def test_too_fine_a_grid_is_refused() -> None:
    from leosteer.errors import LeosteerError

    sat, found = iridium()
    sim = PassSimulator(
        sat, PRAGUE, Scenario(preset("spid-ras"), 10.0, optimal_grid_deg=0.05), found[1]
    )
    with pytest.raises(LeosteerError, match="coarser --grid"):
        optimal.dp_plan(sim)
