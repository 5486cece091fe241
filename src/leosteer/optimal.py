"""The optimal steering plan: dynamic programming over the rotator's own joint space.

With the whole pass known in advance, the best rate-limited trajectory is a shortest path through
a grid of axis positions (az over the rotator's whole range, overlap included; el over its whole
range, beyond 90 where it reaches), one stage per controller cycle.

Cost. Each stage charges, for every sample of the pass attributed to it, OUTAGE (the true
off-boresight angle of the cell's sky direction exceeds HPBW/2) or else the pointing loss
12 (theta / HPBW)^2 dB; each move charges TRAVEL_DB_PER_DEG per degree of axis travel. An outage
sample weighs more than all the loss and travel the pass can possibly accumulate (the weight is
computed per pass), so the order "outage, then loss" is exactly lexicographic; travel is a small
tie-breaker on loss. The loss term uses the chord 2 sin(theta/2) for theta (the dot product gives
it without an arccos): equal to the parabolic model within 1 % up to theta = 20 deg; the reported
loss always comes from the simulation.

Transition. In one cycle each axis moves at most rate * cycle, so the cells reachable from a cell
form a box and the best predecessor of every cell is a min filter of the previous stage's cost
over that box, plus the travel cone w * (|d_az| + |d_el|). The L1 cone is separable (an azimuth
pass, then an elevation pass) and, split at d = 0, linear on each side: min over d in [0, R] of
f[i + d] + w d = min over k in [i, i + R] of (f[k] + w k) - w i, a plain sliding-window minimum,
done with the van Herk / Gil-Werman algorithm (about three comparisons per cell whatever R).
- Sequential motion (one axis at a time): in one cycle the rotator can reach the diamond
  |d_az| / R_az + |d_el| / R_el <= 1; the planner uses the union of three boxes inside it
  (azimuth only, elevation only, half a cycle of each), each a separable filter, and takes the
  smaller cost. That is a coarser, safe inner model of the diamond.
- Acceleration limits: the per-cycle reach is the rest-to-rest distance of the trapezoid profile
  in one cycle (every planned command is then reached within its cycle); because a rotator that
  keeps moving does better than that, the plan is also made with the full-rate reach and the
  better of the two in simulation is kept.
- Pre-positioned start: any cell, cost-free (the antenna waits at its first command, so stage 0
  and stage 1 share a cell). A given start position: only its nearest cell.
- A grid too coarse for one cycle's motion (rate * cycle < grid) makes one stage span several
  cycles.

Memory. The best-predecessor index is not stored per cell (900 stages x 130,000 cells at 1 deg
would be 470 MB as int32). The forward pass keeps the cost array only every K = sqrt(N) stages
(checkpoints); backtracking recomputes one segment at a time from its checkpoint and finds each
predecessor by a direct search of the reachable box around one cell. Memory is 2 sqrt(N) cost
arrays (about 60 MB at 1 deg for a 15-minute pass at 1 s), time about two forward passes.

The planned cells become commands (the command at a stage is the next stage's cell, where the
antenna must be one cycle later), and the plan runs through the same rotator simulation as every
strategy (quantisation, tolerance, acceleration). Grid discretisation, quantisation, tolerance or
the coarse acceleration model can make the simulated plan lose more than a heuristic; then the
strategy returns the better heuristic plan and says so in the plan's note.

This module imports no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property
from typing import TYPE_CHECKING

import numba
import numpy as np

from .errors import LeosteerError
from .rotator import RotatorCaps
from .strategies import CommandPlan

if TYPE_CHECKING:
    from .simulate import PassSimulator, Simulation

TRAVEL_DB_PER_DEG = 1e-3  # tie-breaker: 1000 deg of travel weigh as much as 1 dB of loss
BEAM_EDGE_LOSS_DB = 3.0  # the parabolic model's loss at HPBW/2 (the most an in-beam sample costs)
MAX_SUBSAMPLES = 4  # target directions evaluated per stage when a cycle spans several samples
MEMORY_BUDGET_BYTES = 768 * 2**20  # a grid that needs more is refused
CHECKPOINT_BUDGET_BYTES = 128 * 2**20  # checkpoints every so many stages that they fit this
CHECKPOINT_MIN_STAGES = 8
_CHORD2_TO_DEG2 = (180.0 / math.pi) ** 2


@dataclass(frozen=True)
class JointGrid:
    """Cell centres: multiples of step_deg inside the rotator's axis ranges."""

    az_deg: np.ndarray
    el_deg: np.ndarray
    step_deg: float

    @classmethod
    def for_caps(cls, caps: RotatorCaps, step_deg: float) -> JointGrid:
        if not (math.isfinite(step_deg) and step_deg > 0.0):
            raise LeosteerError(
                f"optimal grid {step_deg!r} deg must be a positive number of "
                "degrees; fix --grid (1 is the default)"
            )
        return cls(
            _axis_cells(caps.az_min_deg, caps.az_max_deg, step_deg),
            _axis_cells(caps.el_min_deg, caps.el_max_deg, step_deg),
            float(step_deg),
        )

    @property
    def shape(self) -> tuple[int, int]:
        return self.el_deg.size, self.az_deg.size

    def nearest(self, az_deg: float, el_deg: float) -> tuple[int, int]:
        """(el index, az index) of the cell nearest a joint position."""
        return (
            int(np.argmin(np.abs(self.el_deg - el_deg))),
            int(np.argmin(np.abs(self.az_deg - az_deg))),
        )


def _axis_cells(lo_deg: float, hi_deg: float, step_deg: float) -> np.ndarray:
    first = math.ceil(lo_deg / step_deg - 1e-9)
    last = math.floor(hi_deg / step_deg + 1e-9)
    if last < first:  # a range narrower than one step: its middle
        return np.array([0.5 * (lo_deg + hi_deg)])
    return np.arange(first, last + 1) * step_deg


def reach_deg(
    rate_deg_s: float, accel_deg_s2: float | None, duration_s: float, rest_to_rest: bool
) -> float:
    """How far an axis can go in duration_s: at full rate, or starting and ending at rest."""
    if accel_deg_s2 is None or not rest_to_rest:
        return rate_deg_s * duration_s
    ramp_s = rate_deg_s / accel_deg_s2
    if duration_s >= 2.0 * ramp_s:  # accelerate, cruise, decelerate
        return rate_deg_s * (duration_s - ramp_s)
    return 0.25 * accel_deg_s2 * duration_s * duration_s  # triangle: never reaches the rate


def reach_boxes(
    caps: RotatorCaps, duration_s: float, step_deg: float, rest_to_rest: bool
) -> list[tuple[int, int]]:
    """The reachable set of one stage as (az cells, el cells) half-widths of boxes (a union)."""

    def cells(rate: float, accel: float | None, t_s: float) -> int:
        return int(math.floor(reach_deg(rate, accel, t_s, rest_to_rest) / step_deg + 1e-9))

    az = cells(caps.az_rate_deg_s, caps.az_accel_deg_s2, duration_s)
    el = cells(caps.el_rate_deg_s, caps.el_accel_deg_s2, duration_s)
    if caps.motion != "sequential":
        return [(az, el)]
    half_s = 0.5 * duration_s
    half = (
        cells(caps.az_rate_deg_s, caps.az_accel_deg_s2, half_s),
        cells(caps.el_rate_deg_s, caps.el_accel_deg_s2, half_s),
    )
    return list(dict.fromkeys([(az, 0), (0, el), half]))


# ---------------------------------------------------------------- numeric kernels (numba)


@numba.njit(cache=True)
def stage_cost(
    out: np.ndarray,
    transposed: bool,
    az_deg: np.ndarray,
    el_deg: np.ndarray,
    t_az_deg: np.ndarray,
    t_el_deg: np.ndarray,
    t_weight: np.ndarray,
    half_beam_deg: float,
    beamwidth_deg: float,
    outage_cost: float,
    per_axis: bool,
) -> None:
    """Sum over the stage's target directions of weight * (outage_cost, or the loss in dB).

    out is (n_el, n_az), or (n_az, n_el) when transposed. A cell's sky direction is
    (cos el sin az, cos el cos az, sin el) of its joint angles, over the zenith (el > 90) too.
    """
    sa = np.sin(np.radians(az_deg))
    ca = np.cos(np.radians(az_deg))
    ce = np.cos(np.radians(el_deg))
    se = np.sin(np.radians(el_deg))
    cos_hb = math.cos(math.radians(half_beam_deg))
    loss_per_chord2 = 12.0 * _CHORD2_TO_DEG2 / (beamwidth_deg * beamwidth_deg)
    out[:, :] = 0.0
    for m in range(t_weight.shape[0]):
        w = t_weight[m]
        if w == 0.0:
            continue
        taz = math.radians(t_az_deg[m])
        tel = math.radians(t_el_deg[m])
        tz = math.sin(tel)
        horiz = sa * (math.cos(tel) * math.sin(taz)) + ca * (math.cos(tel) * math.cos(taz))
        loss_w = w * loss_per_chord2
        out_w = w * outage_cost
        if not per_axis:
            _add_angle_cost(out, transposed, ce, se, horiz, tz, cos_hb, loss_w, out_w)
            continue
        # today's trackers' per-axis test, in the joint angles of the cell's side of the zenith
        d_az_near = np.abs((t_az_deg[m] - az_deg + 180.0) % 360.0 - 180.0)
        d_az_over = np.abs((t_az_deg[m] - az_deg) % 360.0 - 180.0)
        over = el_deg > 90.0
        d_el = np.where(over, np.abs(180.0 - t_el_deg[m] - el_deg), np.abs(t_el_deg[m] - el_deg))
        for a in range(out.shape[0]):
            for b in range(out.shape[1]):
                j, i = (b, a) if transposed else (a, b)
                dot = ce[j] * horiz[i] + se[j] * tz
                d_az = d_az_over[i] if over[j] else d_az_near[i]
                inside = max(d_az, d_el[j]) <= half_beam_deg
                out[a, b] += loss_w * (2.0 - 2.0 * dot) if inside else out_w


@numba.njit(cache=True)
def _add_angle_cost(out: np.ndarray, transposed: bool, ce: np.ndarray, se: np.ndarray,
                    horiz: np.ndarray, tz: float, cos_hb: float, loss_w: float,
                    out_w: float) -> None:
    """The true-angle criterion's stage cost, with the loop order fixed so that the inner loop
    runs along contiguous memory and compiles to vector instructions."""
    if transposed:  # out is (n_az, n_el)
        for i in range(out.shape[0]):
            h = horiz[i]
            for j in range(out.shape[1]):
                dot = ce[j] * h + se[j] * tz
                out[i, j] += loss_w * (2.0 - 2.0 * dot) if dot >= cos_hb else out_w
    else:  # out is (n_el, n_az)
        for j in range(out.shape[0]):
            c, st = ce[j], se[j] * tz
            for i in range(out.shape[1]):
                dot = c * horiz[i] + st
                out[j, i] += loss_w * (2.0 - 2.0 * dot) if dot >= cos_hb else out_w


@numba.njit(cache=True)
def cone_min_axis0(
    f: np.ndarray, radius: int, w: float, out: np.ndarray, su: np.ndarray, sd: np.ndarray
) -> None:
    """out[j, :] = min over |d| <= radius of f[j + d, :] + w |d| (van Herk / Gil-Werman).

    Split at d = 0 the travel cone is linear: the half d >= 0 is a sliding minimum of
    g+ = f + w k over [j, j + R], minus w j; the half d <= 0 one of g- = f - w k over
    [j - R, j], plus w j. Each sliding minimum takes blocks of R + 1 rows, a suffix minimum
    (su, sd, backward) and a running prefix minimum (forward) per block: a window of R + 1 rows
    is one suffix and one prefix. About six comparisons per cell whatever R; each row is a
    contiguous vector operation over the other axis.
    """
    n, m = f.shape
    if radius <= 0:
        out[:, :] = f
        return
    blk = radius + 1
    for j in range(n - 1, -1, -1):
        wj = w * j
        fresh = j == n - 1 or (j + 1) % blk == 0
        for i in range(m):
            gu = f[j, i] + wj
            gd = f[j, i] - wj
            if not fresh:
                u = su[j + 1, i]
                d = sd[j + 1, i]
                gu = gu if gu < u else u
                gd = gd if gd < d else d
            su[j, i] = gu
            sd[j, i] = gd
    pu = np.empty(m)
    pd = np.empty(m)
    for j in range(n):
        wj = w * j
        fresh = j % blk == 0
        for i in range(m):
            gu = f[j, i] + wj
            gd = f[j, i] - wj
            if not fresh:
                gu = gu if gu < pu[i] else pu[i]
                gd = gd if gd < pd[i] else pd[i]
            pu[i] = gu
            pd[i] = gd
        if j < radius:  # window [0, j] lies in the first block
            for i in range(m):
                out[j, i] = pd[i] + wj
            continue
        a = j - radius  # window [a, j] for the left half of row j, [a, a + R] for row a's right
        wa = w * a
        for i in range(m):
            s = sd[a, i]
            left = s if s < pd[i] else pd[i]
            out[j, i] = left + wj
            s = su[a, i]
            right = (s if s < pu[i] else pu[i]) - wa
            o = out[a, i]
            out[a, i] = right if right < o else o
    last_blk = (n - 1) // blk
    for a in range(max(n - radius, 0), n):  # right windows cut by the last row
        wa = w * a
        same = a // blk == last_blk
        for i in range(m):
            s = su[a, i]
            right = (s if (same or s < pu[i]) else pu[i]) - wa
            o = out[a, i]
            out[a, i] = right if right < o else o


@numba.njit(cache=True)
def best_predecessor(
    prev: np.ndarray, j: int, i: int, boxes: np.ndarray, w: float
) -> tuple[int, int]:
    """The cell of `prev` (el, az) that reaches (j, i) at least cost + travel; staying wins ties."""
    n_el, n_az = prev.shape
    best = prev[j, i]
    bj, bi = j, i
    for b in range(boxes.shape[0]):
        ra = boxes[b, 0]
        re = boxes[b, 1]
        for dj in range(-re, re + 1):
            jj = j + dj
            if jj < 0 or jj >= n_el:
                continue
            for di in range(-ra, ra + 1):
                ii = i + di
                if ii < 0 or ii >= n_az:
                    continue
                value = prev[jj, ii] + w * (abs(di) + abs(dj))
                if value < best:
                    best = value
                    bj, bi = jj, ii
    return bj, bi


# ---------------------------------------------------------------- the dynamic programme


@dataclass(frozen=True)
class Problem:
    """One pass as a shortest-path problem over a joint grid.

    Stage k sits at cmd_t_s[stage_cmd[k]]; its target directions are t_az/t_el[k, :] with
    weights t_weight[k, :] (seconds of the pass they stand for; zero pads). boxes[k] is the
    reachable set of the move into stage k as rows of (az cells, el cells) (boxes[0] unused).
    """

    grid: JointGrid
    stage_cmd: np.ndarray
    t_az_deg: np.ndarray
    t_el_deg: np.ndarray
    t_weight: np.ndarray
    boxes: list[np.ndarray]
    half_beam_deg: float
    beamwidth_deg: float
    start_cell: tuple[int, int] | None
    per_axis: bool = False

    @property
    def n_stages(self) -> int:
        return int(self.stage_cmd.size)

    @property
    def travel_weight(self) -> float:
        """Cost of one cell of travel."""
        return TRAVEL_DB_PER_DEG * self.grid.step_deg

    @cached_property
    def outage_cost(self) -> float:
        """Per outage-second: more than every in-beam loss plus every move the pass can hold."""
        max_loss = BEAM_EDGE_LOSS_DB * float(self.t_weight.sum())
        max_cells = sum(int(b[:, 0].max() + b[:, 1].max()) for b in self.boxes[1:])
        return max_loss + self.travel_weight * max_cells + 1.0


class Solver:
    """The recursion on a window of the grid (the whole grid, or one around a known cell).

    Stage arrays alternate their memory layout: stage k is (el, az) when k is even and (az, el)
    when k is odd, so that both filters run along axis 0 (vectorised) and each step needs a
    single transpose. `view(k, array)` gives the (el, az) view of either.
    """

    def __init__(
        self, problem: Problem, el_slice: slice = slice(None), az_slice: slice = slice(None)
    ):
        self.p = problem
        self.az = problem.grid.az_deg[az_slice]
        self.el = problem.grid.el_deg[el_slice]
        self.outage_cost = problem.outage_cost
        shape = (self.el.size, self.az.size)
        self._scratch = {
            t: tuple(np.empty(shape[::-1] if t else shape) for _ in range(5)) for t in (False, True)
        }

    def shape(self, k: int) -> tuple[int, int]:
        n = (self.el.size, self.az.size)
        return n[::-1] if k % 2 else n

    @staticmethod
    def view(k: int, array: np.ndarray) -> np.ndarray:
        return array.T if k % 2 else array

    def cost(self, k: int, out: np.ndarray) -> np.ndarray:
        p = self.p
        stage_cost(
            out,
            bool(k % 2),
            self.az,
            self.el,
            p.t_az_deg[k],
            p.t_el_deg[k],
            p.t_weight[k],
            p.half_beam_deg,
            p.beamwidth_deg,
            self.outage_cost,
            p.per_axis,
        )
        return out

    def initial(self) -> np.ndarray:
        v = self.cost(0, np.empty(self.shape(0)))
        if self.p.start_cell is not None:
            keep = v[self.p.start_cell]
            v[:, :] = np.inf
            v[self.p.start_cell] = keep
        return v

    def step(self, prev: np.ndarray, k: int, out: np.ndarray) -> np.ndarray:
        """Cost-to-arrive at stage k (into `out`) from that of stage k - 1."""
        w = self.p.travel_weight
        odd_prev = bool((k - 1) % 2)
        su0, sd0, tmp0, _, _ = self._scratch[odd_prev]
        su1, sd1, tmp1, cost, acc = self._scratch[not odd_prev]
        for b, (ra, re) in enumerate(self.p.boxes[k]):
            # along the previous layout's axis 0 first, then the other axis
            first, second = (int(ra), int(re)) if odd_prev else (int(re), int(ra))
            cone_min_axis0(prev, first, w, tmp0, su0, sd0)
            np.copyto(tmp1, tmp0.T)
            cone_min_axis0(tmp1, second, w, out if b == 0 else acc, su1, sd1)
            if b > 0:
                np.minimum(out, acc, out=out)
        out += self.cost(k, cost)
        return out

    def forward(
        self, start: np.ndarray, k0: int, k1: int, keep_every: int
    ) -> dict[int, np.ndarray]:
        """Stages k0..k1 from stage k0's array; keeps every keep_every-th and the last."""
        kept = {k0: start}
        buffers = [np.empty(self.shape(t)) for t in (0, 1)]  # stage k - 1 is in the other one
        v = start
        for k in range(k0 + 1, k1 + 1):
            v = self.step(v, k, buffers[k % 2])
            if (k - k0) % keep_every == 0 or k == k1:
                kept[k] = v.copy()
        return kept


def solve(problem: Problem) -> tuple[np.ndarray, float]:
    """Cells (n_stages, 2) as (el index, az index) of a least-cost path, and its cost."""
    n = problem.n_stages
    solver = Solver(problem)
    cell_bytes = 8 * problem.grid.shape[0] * problem.grid.shape[1]
    every = max(CHECKPOINT_MIN_STAGES, math.ceil(n * cell_bytes / CHECKPOINT_BUDGET_BYTES))
    if (n // every + 12) * cell_bytes > MEMORY_BUDGET_BYTES:
        raise LeosteerError(
            f"optimal grid {problem.grid.step_deg:g} deg needs more than "
            f"{MEMORY_BUDGET_BYTES // 2**20} MB for this pass; use a coarser --grid"
        )
    checkpoints = solver.forward(solver.initial(), 0, n - 1, every)
    last_v = Solver.view(n - 1, checkpoints[n - 1])
    flat = int(np.argmin(last_v))
    path = np.empty((n, 2), dtype=np.int64)
    path[n - 1] = divmod(flat, last_v.shape[1])
    total = float(last_v.flat[flat])
    marks = sorted(checkpoints)
    for a, b in zip(marks[-2::-1], marks[:0:-1], strict=True):
        _backtrack(problem, Solver.view(a, checkpoints[a]), a, b, path)
    return path, total


def _backtrack(problem: Problem, start_view: np.ndarray, a: int, b: int, path: np.ndarray) -> None:
    """Fill path[a:b] from path[b]: recompute stages a..b-1 on a window around path[b].

    Every cell a path can have visited since stage a lies within (b - a) moves of path[b], and
    a cell's cost only depends on cells one move away at the stage before, so the window's
    values are exact where the path can be, although its edges lack their outer neighbours.
    """
    reach = np.max(np.concatenate(problem.boxes[a + 1 : b + 1]), axis=0) * (b - a)
    n_el, n_az = problem.grid.shape
    j_b, i_b = path[b]
    el_s = slice(max(0, j_b - reach[1]), min(n_el, j_b + reach[1] + 1))
    az_s = slice(max(0, i_b - reach[0]), min(n_az, i_b + reach[0] + 1))
    sub = Solver(problem, el_s, az_s)
    start = np.ascontiguousarray(start_view[el_s, az_s])
    kept = sub.forward(start.T.copy() if a % 2 else start, a, b - 1, 1)
    origin = np.array([el_s.start, az_s.start])
    w = problem.travel_weight
    for k in range(b, a, -1):
        j, i = path[k] - origin
        prev = Solver.view(k - 1, kept[k - 1])
        pj, pi = best_predecessor(prev, int(j), int(i), problem.boxes[k], w)
        path[k - 1] = (pj + origin[0], pi + origin[1])


def path_cost(problem: Problem, path: np.ndarray) -> float:
    """The cost of a given path (stage costs plus travel), for checks and tests."""
    solver = Solver(problem)
    total = 0.0
    for k in range(problem.n_stages):
        cost = Solver.view(k, solver.cost(k, np.empty(solver.shape(k))))
        total += float(cost[path[k, 0], path[k, 1]])
        if k > 0:
            total += problem.travel_weight * float(np.abs(path[k] - path[k - 1]).sum())
    return total


# ---------------------------------------------------------------- from a pass to a plan


def build_problem(sim: PassSimulator, rest_to_rest: bool = True) -> Problem:
    """The pass of `sim` as a DP problem on the scenario's grid."""
    sc = sim.scenario
    caps = sc.caps
    grid = JointGrid.for_caps(caps, sc.optimal_grid_deg)
    n_cmd = sim.cmd_t_s.size
    slowest = min(
        reach_deg(caps.az_rate_deg_s, caps.az_accel_deg_s2, caps.cycle_s, rest_to_rest),
        reach_deg(caps.el_rate_deg_s, caps.el_accel_deg_s2, caps.cycle_s, rest_to_rest),
    )
    per_stage = max(1, math.ceil(grid.step_deg / slowest - 1e-9))  # cycles per stage
    stage_cmd = np.arange(0, n_cmd, per_stage)
    if stage_cmd[-1] != n_cmd - 1:
        stage_cmd = np.append(stage_cmd, n_cmd - 1)
    stage_t = sim.cmd_t_s[stage_cmd]
    t_az, t_el, t_w = _attribute_samples(sim, stage_t)
    boxes: list[np.ndarray] = [np.zeros((1, 2), dtype=np.int64)]
    for k in range(1, stage_cmd.size):
        span_s = float(stage_t[k] - stage_t[k - 1])
        boxes.append(
            np.array(
                reach_boxes(caps, span_s, grid.step_deg, rest_to_rest), dtype=np.int64
            ).reshape(-1, 2)
        )
    start = None
    if sc.start_position is not None:
        start = grid.nearest(*sc.start_position)
    elif stage_cmd.size > 1:
        boxes[1] = np.zeros((1, 2), dtype=np.int64)  # waits at its first command until AOS
    return Problem(
        grid,
        stage_cmd,
        t_az,
        t_el,
        t_w,
        boxes,
        sc.half_beam_deg,
        sc.beamwidth_deg,
        start,
        sc.criterion == "per-axis",
    )


def _attribute_samples(
    sim: PassSimulator, stage_t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each output sample goes to the nearest stage; a stage keeps up to MAX_SUBSAMPLES of them.

    The weights are seconds, so a stage's weights add up to the time its samples stand for.
    """
    n_stage = stage_t.size
    mids = 0.5 * (stage_t[1:] + stage_t[:-1])
    owner = np.searchsorted(mids, sim.t_s, side="right")
    counts = np.bincount(owner, minlength=n_stage)
    width = int(min(MAX_SUBSAMPLES, max(counts.max(initial=1), 1)))
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    n_pick = np.minimum(width, counts)
    r = np.arange(width)[None, :]
    spread = (counts - 1)[:, None] / np.maximum(n_pick - 1, 1)[:, None]
    pick = first[:, None] + np.round(r * spread).astype(np.int64)
    valid = r < n_pick[:, None]
    pick = np.where(valid, np.minimum(pick, sim.t_s.size - 1), 0)
    t_az = np.where(valid, sim.target_az_deg[pick], 0.0)
    t_el = np.where(valid, sim.target_el_deg[pick], 0.0)
    t_w = np.where(valid, (counts * sim.dt_s / np.maximum(n_pick, 1))[:, None], 0.0)
    return t_az, t_el, t_w


def plan_from_path(sim: PassSimulator, problem: Problem, path: np.ndarray) -> CommandPlan:
    """Commands: from each stage's instant on, the cell where the next stage must be."""
    grid = problem.grid
    az = grid.az_deg[path[:, 1]]
    el = grid.el_deg[path[:, 0]]
    n_cmd = sim.cmd_t_s.size
    # commands between stage k and stage k + 1 aim at stage k + 1's cell
    owner = np.searchsorted(problem.stage_cmd, np.arange(n_cmd), side="right")
    target = np.minimum(owner, problem.n_stages - 1)
    cmd_az, cmd_el = az[target], el[target]
    geometry = "flip" if bool(np.any(cmd_el > 90.0)) else "normal"
    note = (
        f"dynamic programme on a {grid.step_deg:g} deg grid "
        f"({grid.shape[1]} x {grid.shape[0]} cells, {problem.n_stages} stages)"
    )
    return CommandPlan(
        "optimal", np.asarray(sim.cmd_t_s, float), cmd_az, cmd_el, True, 0.0, geometry, note
    )


def dp_plan(sim: PassSimulator, rest_to_rest: bool = True) -> CommandPlan:
    """The dynamic programme's plan alone, with no comparison against the heuristics."""
    problem = build_problem(sim, rest_to_rest)
    path, _ = solve(problem)
    return plan_from_path(sim, problem, path)


def _rank(sim: Simulation) -> tuple[float, float, float]:
    m = sim.metrics
    return (m.outage_s, round(m.mean_loss_db, 4), round(m.az_travel_deg + m.el_travel_deg, 3))


def optimal_plan(sim: PassSimulator) -> CommandPlan:
    """The DP plan, unless a heuristic plan loses less in simulation (then that one, noted)."""
    caps = sim.scenario.caps
    accel = caps.az_accel_deg_s2 is not None or caps.el_accel_deg_s2 is not None
    candidates = [dp_plan(sim, True)] + ([dp_plan(sim, False)] if accel else [])
    runs = [sim.run(plan) for plan in candidates]
    best = min(runs, key=_rank)
    heuristics = ["normal", "lead"] + (["flip"] if caps.can_flip else [])
    rivals = [sim.simulate(name) for name in heuristics]
    rival = min(rivals, key=_rank)
    if _rank(rival) < _rank(best):
        note = (
            f"the dynamic programme's plan lost {best.metrics.outage_s:g} s in simulation; "
            f"the {rival.strategy} plan loses {rival.metrics.outage_s:g} s and is used"
        )
        return replace(rival.plan, strategy="optimal", note=note)
    return best.plan
