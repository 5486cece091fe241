"""Pass prediction: AOS, TCA, LOS and maximum elevation, vectorised over satellites.

1. A coarse scan of every satellite of a batch at once (one `SatrecArray` call) samples the
   elevation and its rate. The scan step follows from the orbit: the elevation has one hump per
   orbit, its rate turning negative at the culmination and positive half an orbit later, so with
   a step of period/12 every culmination shows up as a sign change of the rate between two
   samples, however low the pass and however short. (A search on elevation values alone, as
   skyfield's, must sample more finely to see a maximum between samples.)
2. All culminations of the batch are refined together (Illinois regula falsi on the elevation
   rate); those above the station's threshold are passes.
3. AOS and LOS are bracketed by the scan samples on either side of the threshold crossing and
   refined together by Newton's method on the clearance, its slope being the elevation rate
   (safeguarded by the bracket).
Refinement evaluates each satellite at its own times: one `sgp4_array` call per satellite and
iteration, the topocentric transform vectorised over all of them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from sgp4.api import SatrecArray

from .elements import Satellite
from .lookangles import _earth_rotation, _teme_to_topocentric_rates
from .station import Station
from .timescale import format_utc, jd_utc_split

STEPS_PER_ORBIT = 12.0
MAX_STEP_S = 600.0
MIN_STEP_S = 5.0
AOS_LOS_TOLERANCE_S = 1e-5  # Newton converges quadratically: the last step is nearly free
TCA_TOLERANCE_S = 0.05  # el at TCA is flat: 0.05 s changes the maximum by < 1e-4 deg
_MAX_ITERATIONS = 60


@dataclass(frozen=True)
class Pass:
    norad_id: int
    aos_s: float
    tca_s: float
    los_s: float
    max_elevation_deg: float
    aos_azimuth_deg: float
    tca_azimuth_deg: float
    los_azimuth_deg: float
    partial: bool = False

    @property
    def duration_s(self) -> float:
        return self.los_s - self.aos_s

    def to_dict(self) -> dict[str, Any]:
        return {
            "aos": format_utc(self.aos_s),
            "tca": format_utc(self.tca_s),
            "los": format_utc(self.los_s),
            "duration_s": round(self.duration_s, 1),
            "max_elevation_deg": round(self.max_elevation_deg, 3),
            "aos_azimuth_deg": round(self.aos_azimuth_deg, 2),
            "los_azimuth_deg": round(self.los_azimuth_deg, 2),
            "partial": self.partial,
        }


def scan_step_s(sats: Sequence[Satellite]) -> float:
    periods = [s.period_s for s in sats if s.period_s > 0]
    if not periods:
        return MAX_STEP_S
    return float(np.clip(min(periods) / STEPS_PER_ORBIT, MIN_STEP_S, MAX_STEP_S))


class _Evaluator:
    """Look angles of (satellite index, time) pairs sorted by satellite index."""

    def __init__(self, sats: Sequence[Satellite], station: Station) -> None:
        self.sats = sats
        self.station = station

    def __call__(self, idx: np.ndarray, t_s: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(az, clearance above the threshold, elevation rate deg/s)."""
        n = idx.size
        r = np.empty((n, 3))
        v = np.empty((n, 3))
        err = np.zeros(n, dtype=np.uint8)
        jd, fr = jd_utc_split(t_s)
        cuts = np.concatenate([[0], np.flatnonzero(np.diff(idx)) + 1, [n]]).tolist()
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            # Satrec._sgp4 is what sgp4_array wraps: it fills the given (contiguous) slices in
            # place, which saves four array allocations per satellite and iteration.
            self.sats[int(idx[a])].satrec._sgp4(jd[a:b], fr[a:b], err[a:b], r[a:b], v[a:b])
        theta, theta_dot = _earth_rotation(t_s)
        az, el, _, _, el_rate = _teme_to_topocentric_rates(r, v, theta, theta_dot, self.station)
        bad = err != 0
        el = np.where(bad, -90.0, el)
        return az, el - self.station.threshold_deg(az), np.where(bad, 0.0, el_rate)


def find_passes(sat: Satellite, station: Station, start_s: float, end_s: float) -> list[Pass]:
    """Every pass of one satellite in [start_s, end_s]."""
    return find_passes_many([sat], station, start_s, end_s)[0]


def find_passes_many(
    sats: Sequence[Satellite], station: Station, start_s: float, end_s: float,
    batch_size: int = 512,
) -> list[list[Pass]]:
    """Passes of many satellites; memory is bounded by the batch size and the scan grid."""
    out: list[list[Pass]] = []
    for b0 in range(0, len(sats), batch_size):
        out.extend(_passes_batch(sats[b0:b0 + batch_size], station, start_s, end_s))
    return out


def _scan(sats: Sequence[Satellite], station: Station, grid: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(clearance, elevation rate, azimuth) on the grid, shape (n_sats, n_times)."""
    jd, fr = jd_utc_split(grid)
    err, r, v = SatrecArray([s.satrec for s in sats]).sgp4(jd, fr)
    theta, theta_dot = _earth_rotation(grid)
    az, el, _, _, el_rate = _teme_to_topocentric_rates(r, v, theta[None, :], theta_dot[None, :],
                                                       station)
    bad = err != 0
    clear = np.where(bad, -90.0, el) - station.threshold_deg(az)
    return clear, np.where(bad, 0.0, el_rate), az


def _illinois_max(f: _Evaluator, idx: np.ndarray, a: np.ndarray, b: np.ndarray,
                  ga: np.ndarray, gb: np.ndarray) -> np.ndarray:
    """Zero of the elevation rate in [a, b] (ga > 0 >= gb) for every pair: the culmination."""
    a, b, ga, gb = a.copy(), b.copy(), ga.copy(), gb.copy()
    side = np.zeros(idx.size, dtype=np.int8)
    t_last = 0.5 * (a + b)
    active = np.flatnonzero(b - a > TCA_TOLERANCE_S)
    for _ in range(_MAX_ITERATIONS):
        if active.size == 0:
            break
        aa, bb, fa, fb = a[active], b[active], ga[active], gb[active]
        denom = fa - fb
        t = np.where(denom > 0, aa + fa * (bb - aa) / np.where(denom > 0, denom, 1.0),
                     0.5 * (aa + bb))
        t = np.clip(t, aa + 1e-6 * (bb - aa), bb - 1e-6 * (bb - aa))
        g = f(idx[active], t)[2]
        t_last[active] = t
        right = g > 0.0  # the maximum lies after t
        a[active] = np.where(right, t, aa)
        ga[active] = np.where(right, g, fa)
        b[active] = np.where(right, bb, t)
        gb[active] = np.where(right, fb, g)
        # Illinois: halve the stale end's value when the same end survives twice in a row.
        s = side[active]
        ga[active] = np.where(~right & (s == -1), ga[active] * 0.5, ga[active])
        gb[active] = np.where(right & (s == 1), gb[active] * 0.5, gb[active])
        side[active] = np.where(right, 1, -1)
        active = active[(b[active] - a[active] > TCA_TOLERANCE_S) & (np.abs(g) > 1e-12)]
    return np.where(b - a <= TCA_TOLERANCE_S, 0.5 * (a + b), t_last)


def _newton_crossing(f: _Evaluator, idx: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                     rising: np.ndarray, c_lo: np.ndarray, c_hi: np.ndarray) -> np.ndarray:
    """Threshold crossing in [lo, hi] for every pair; the bracket keeps Newton safe.

    It starts from the linear interpolation of the clearance values at the bracket's ends.
    """
    lo, hi = lo.copy(), hi.copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.clip(c_lo / (c_lo - c_hi), 0.0, 1.0)
    t = np.where(np.isfinite(frac), lo + frac * (hi - lo), 0.5 * (lo + hi))
    active = np.arange(idx.size)
    for _ in range(_MAX_ITERATIONS):
        if active.size == 0:
            break
        tt, ll, hh, up = t[active], lo[active], hi[active], rising[active]
        _, c, dc = f(idx[active], tt)
        above = c > 0.0
        before = above == up  # the crossing lies before tt
        hh = np.where(before, tt, hh)
        ll = np.where(before, ll, tt)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = tt - c / dc
        ok = np.isfinite(step) & (step > ll) & (step < hh)
        new = np.where(ok, step, 0.5 * (ll + hh))
        lo[active], hi[active], t[active] = ll, hh, new
        done = (np.abs(new - tt) < AOS_LOS_TOLERANCE_S) | (hh - ll < AOS_LOS_TOLERANCE_S)
        active = active[~done]
    return t


def _passes_batch(sats: Sequence[Satellite], station: Station, start_s: float,
                  end_s: float) -> list[list[Pass]]:
    n_steps = max(int(math.ceil((end_s - start_s) / scan_step_s(sats))), 1)
    grid = np.linspace(start_s, end_s, n_steps + 1)
    clear, rate, _ = _scan(sats, station, grid)
    f = _Evaluator(sats, station)
    n_t = grid.size

    # Culminations: the elevation rate turns negative between samples k and k+1.
    s_in, k_in = np.nonzero((rate[:, :-1] > 0.0) & (rate[:, 1:] <= 0.0))
    t_in = _illinois_max(f, s_in, grid[k_in], grid[k_in + 1], rate[s_in, k_in],
                         rate[s_in, k_in + 1])
    # A culmination at or before the start, or at or after the end, sits on the window's edge.
    s_lo = np.flatnonzero(rate[:, 0] <= 0.0)
    s_hi = np.flatnonzero(rate[:, -1] > 0.0)
    s_all = np.concatenate([s_in, s_lo, s_hi])
    k_all = np.concatenate([k_in, np.zeros(s_lo.size, int), np.full(s_hi.size, n_t - 1)])
    t_all = np.concatenate([t_in, np.full(s_lo.size, start_s), np.full(s_hi.size, end_s)])
    order = np.lexsort((t_all, s_all))
    s_all, k_all, t_all = s_all[order], k_all[order], t_all[order]
    az_max, c_max, _ = f(s_all, t_all)
    keep = c_max > 0.0
    s_all, k_all, t_all, c_max = s_all[keep], k_all[keep], t_all[keep], c_max[keep]
    if s_all.size == 0:
        return [[] for _ in sats]

    # Last grid sample at or before k below the threshold, first one after k.
    cols = np.arange(n_t)
    below = clear <= 0.0
    last_below = np.maximum.accumulate(np.where(below, cols, -1), axis=1)
    next_below = np.minimum.accumulate(np.where(below, cols, n_t)[:, ::-1], axis=1)[:, ::-1]
    j_aos = last_below[s_all, k_all]
    j_los = np.where(k_all + 1 < n_t, next_below[s_all, np.minimum(k_all + 1, n_t - 1)], n_t)
    # Two culminations with no sample below the threshold between them are one pass.
    first_of_pass = np.ones(s_all.size, bool)
    first_of_pass[1:] = (s_all[1:] != s_all[:-1]) | (j_aos[1:] > k_all[:-1])
    pass_id = np.cumsum(first_of_pass) - 1
    return _assemble(sats, f, grid, clear, s_all, k_all, t_all, c_max, j_aos, j_los, pass_id,
                     start_s, end_s)


def _assemble(sats: Sequence[Satellite], f: _Evaluator, grid: np.ndarray, clear: np.ndarray,
              s_all: np.ndarray,
              k_all: np.ndarray, t_all: np.ndarray, c_max: np.ndarray, j_aos: np.ndarray,
              j_los: np.ndarray, pass_id: np.ndarray, start_s: float, end_s: float
              ) -> list[list[Pass]]:
    n_pass = int(pass_id[-1]) + 1
    first = np.flatnonzero(np.r_[True, pass_id[1:] != pass_id[:-1]])
    last = np.r_[first[1:] - 1, pass_id.size - 1]
    # The highest culmination of each pass is its TCA.
    best = np.full(n_pass, -1)
    for i in np.argsort(c_max, kind="stable"):
        best[pass_id[i]] = i
    sat = s_all[first]
    tca = t_all[best]
    ja, jl = j_aos[first], j_los[last]
    partial_start, partial_end = ja < 0, jl >= grid.size
    ka, kl = k_all[first], k_all[last]
    n_t = grid.size
    ja0, ja1 = np.maximum(ja, 0), np.minimum(ja + 1, n_t - 1)
    jl0, jl1 = np.maximum(jl - 1, 0), np.minimum(jl, n_t - 1)
    inner_aos, inner_los = ja < ka, jl > kl + 1
    aos_lo, c_aos_lo = grid[ja0], clear[sat, ja0]
    aos_hi = np.where(inner_aos, grid[ja1], t_all[first])
    c_aos_hi = np.where(inner_aos, clear[sat, ja1], c_max[first])
    los_lo = np.where(inner_los, grid[jl0], t_all[last])
    c_los_lo = np.where(inner_los, clear[sat, jl0], c_max[last])
    los_hi, c_los_hi = grid[jl1], clear[sat, jl1]
    idx = np.concatenate([sat, sat])
    lo = np.concatenate([aos_lo, np.maximum(los_lo, tca)])
    hi = np.concatenate([np.minimum(aos_hi, tca), los_hi])
    c_lo = np.concatenate([c_aos_lo, c_los_lo])
    c_hi = np.concatenate([c_aos_hi, c_los_hi])
    rising = np.r_[np.ones(n_pass, bool), np.zeros(n_pass, bool)]
    order = np.argsort(idx, kind="stable")
    roots = np.empty(idx.size)
    roots[order] = _newton_crossing(f, idx[order], lo[order], hi[order], rising[order],
                                    c_lo[order], c_hi[order])
    aos = np.where(partial_start, start_s, roots[:n_pass])
    los = np.where(partial_end, end_s, roots[n_pass:])
    everything = np.concatenate([sat, sat, sat])
    times = np.concatenate([aos, tca, los])
    order = np.argsort(everything, kind="stable")
    az = np.empty(times.size)
    el_clear = np.empty(times.size)
    az[order], el_clear[order], _ = f(everything[order], times[order])
    thr_tca = f.station.threshold_deg(az[n_pass:2 * n_pass])
    result: list[list[Pass]] = [[] for _ in sats]
    for p in range(n_pass):
        i = int(sat[p])
        result[i].append(Pass(
            norad_id=sats[i].norad_id, aos_s=float(aos[p]), tca_s=float(tca[p]),
            los_s=float(los[p]),
            max_elevation_deg=float(el_clear[n_pass + p] + thr_tca[p]),
            aos_azimuth_deg=float(az[p]), tca_azimuth_deg=float(az[n_pass + p]),
            los_azimuth_deg=float(az[2 * n_pass + p]),
            partial=bool(partial_start[p] or partial_end[p]),
        ))
    return result
