"""Pass prediction: AOS, TCA, LOS and maximum elevation, vectorised over satellites.

A coarse scan of every satellite of a batch at once (one `SatrecArray` call) finds where the
clearance (elevation above the station's threshold) changes sign, and local maxima of the
clearance that stay below zero on the grid (short, low passes that fit between two samples).
All crossings and maxima of the batch are then refined together: bisection for AOS/LOS,
golden-section search for TCA. The scan step follows from the orbit: a LEO pass's elevation
curve is a smooth hump a good fraction of the period wide, so a step of period/80 (at most 60 s)
never jumps over one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from sgp4.api import SatrecArray

from .elements import Satellite
from .lookangles import _earth_rotation, _teme_to_topocentric, look_angles_many
from .station import Station
from .timescale import format_utc, jd_utc_split

MAX_STEP_S = 60.0
MIN_STEP_S = 5.0
STEPS_PER_ORBIT = 80.0
AOS_LOS_TOLERANCE_S = 1e-3  # bisection stops below this bracket width
TCA_TOLERANCE_S = 0.05
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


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


class _PointEvaluator:
    """Look angles of (satellite index, time) pairs: each satellite propagated once per call."""

    def __init__(self, sats: Sequence[Satellite], station: Station) -> None:
        self.sats = sats
        self.station = station

    def __call__(self, idx: np.ndarray, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = np.empty((idx.size, 3))
        v = np.empty((idx.size, 3))
        err = np.zeros(idx.size, dtype=np.int8)
        order = np.argsort(idx, kind="stable")
        bounds = np.flatnonzero(np.diff(idx[order])) + 1
        for group in np.split(order, bounds):
            if group.size == 0:
                continue
            jd, fr = jd_utc_split(t_s[group])
            e, rr, vv = self.sats[int(idx[group[0]])].satrec.sgp4_array(jd, fr)
            r[group], v[group], err[group] = rr, vv, e
        theta, theta_dot = _earth_rotation(t_s)
        az, el, _, _ = _teme_to_topocentric(r, v, theta, theta_dot, self.station)
        el = np.where(err == 0, el, -90.0)
        return az, el

    def clearance(self, idx: np.ndarray, t_s: np.ndarray) -> np.ndarray:
        az, el = self(idx, t_s)
        return el - self.station.threshold_deg(az)


def _bisect(f: _PointEvaluator, idx: np.ndarray, lo: np.ndarray, hi: np.ndarray,
            rising: np.ndarray) -> np.ndarray:
    """Root of the clearance in [lo, hi] for every pair at once; `rising` tells the sign."""
    lo, hi = lo.copy(), hi.copy()
    while idx.size and np.max(hi - lo) > AOS_LOS_TOLERANCE_S:
        mid = 0.5 * (lo + hi)
        above = f.clearance(idx, mid) > 0.0
        go_left = above == rising  # the crossing lies before mid
        hi = np.where(go_left, mid, hi)
        lo = np.where(go_left, lo, mid)
    return 0.5 * (lo + hi)


def _golden_max(g: Any, idx: np.ndarray, lo: np.ndarray, hi: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Maximise g(idx, t) on [lo, hi] for every pair at once; returns (t, g)."""
    a, b = lo.copy(), hi.copy()
    c = b - _GOLDEN * (b - a)
    d = a + _GOLDEN * (b - a)
    fc, fd = g(idx, c), g(idx, d)
    while idx.size and np.max(b - a) > TCA_TOLERANCE_S:
        left = fc > fd  # the maximum lies in [a, d]
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        # One interior point survives; only the new one is evaluated.
        probe = np.where(left, b - _GOLDEN * (b - a), a + _GOLDEN * (b - a))
        fp = g(idx, probe)
        c, fc, d, fd = (np.where(left, probe, d), np.where(left, fp, fd),
                        np.where(left, c, probe), np.where(left, fc, fp))
    t = 0.5 * (a + b)
    return t, g(idx, t)


def find_passes(sat: Satellite, station: Station, start_s: float, end_s: float) -> list[Pass]:
    """Every pass of one satellite in [start_s, end_s]."""
    return find_passes_many([sat], station, start_s, end_s)[0]


def find_passes_many(
    sats: Sequence[Satellite], station: Station, start_s: float, end_s: float,
    batch_size: int = 256,
) -> list[list[Pass]]:
    """Passes of many satellites; memory is bounded by the batch size and the scan grid."""
    out: list[list[Pass]] = []
    for b0 in range(0, len(sats), batch_size):
        out.extend(_passes_batch(sats[b0:b0 + batch_size], station, start_s, end_s))
    return out


def _scan_grid(start_s: float, end_s: float, step_s: float) -> np.ndarray:
    n = max(int(math.ceil((end_s - start_s) / step_s)), 1)
    return np.linspace(start_s, end_s, n + 1)


def _passes_batch(sats: Sequence[Satellite], station: Station, start_s: float,
                  end_s: float) -> list[list[Pass]]:
    grid = _scan_grid(start_s, end_s, scan_step_s(sats))
    la = look_angles_many(SatrecArray([s.satrec for s in sats]), station, grid)
    el = np.where(la.valid, la.el_deg, -90.0)
    clear = el - station.threshold_deg(la.az_deg)
    above = clear > 0.0
    f = _PointEvaluator(sats, station)

    # Sign changes of the clearance between grid samples k and k+1.
    rise_s, rise_k = np.nonzero(~above[:, :-1] & above[:, 1:])
    set_s, set_k = np.nonzero(above[:, :-1] & ~above[:, 1:])
    # Humps that peak between grid samples without any sample above the threshold.
    hump = np.zeros_like(above)
    hump[:, 1:-1] = (~above[:, 1:-1] & (clear[:, 1:-1] >= clear[:, :-2])
                     & (clear[:, 1:-1] > clear[:, 2:]) & (clear[:, 1:-1] > -10.0))
    hump_s, hump_k = np.nonzero(hump)
    t_peak, c_peak = _golden_max(f.clearance, hump_s, grid[hump_k - 1], grid[hump_k + 1])
    keep = c_peak > 0.0
    hump_s, hump_k, t_peak = hump_s[keep], hump_k[keep], t_peak[keep]

    # One bisection run for every crossing of the batch.
    idx = np.concatenate([rise_s, set_s, hump_s, hump_s])
    lo = np.concatenate([grid[rise_k], grid[set_k], grid[hump_k - 1], t_peak])
    hi = np.concatenate([grid[rise_k + 1], grid[set_k + 1], t_peak, grid[hump_k + 1]])
    rising = np.concatenate([np.ones(rise_s.size, bool), np.zeros(set_s.size, bool),
                             np.ones(hump_s.size, bool), np.zeros(hump_s.size, bool)])
    roots = _bisect(f, idx, lo, hi, rising)

    events: list[list[tuple[float, bool]]] = [[] for _ in sats]
    for s, t, r in zip(idx.tolist(), roots.tolist(), rising.tolist(), strict=True):
        events[s].append((t, r))
    windows = [_pair_events(sorted(ev), bool(above[i, 0]), start_s, end_s)
               for i, ev in enumerate(events)]
    return _refine_tca(sats, f, windows, grid, el)


def _pair_events(events: list[tuple[float, bool]], starts_above: bool, start_s: float,
                 end_s: float) -> list[tuple[float, float, bool]]:
    """(aos, los, partial) from sorted crossings; a window edge stands in for a missing one."""
    out: list[tuple[float, float, bool]] = []
    aos: float | None = start_s if starts_above else None
    partial = starts_above
    for t, rising in events:
        if rising:
            aos, partial = t, False
        elif aos is not None:
            out.append((aos, t, partial))
            aos, partial = None, False
    if aos is not None:
        out.append((aos, end_s, True))
    return out


def _refine_tca(sats: Sequence[Satellite], f: _PointEvaluator,
                windows: list[list[tuple[float, float, bool]]], grid: np.ndarray,
                el_grid: np.ndarray) -> list[list[Pass]]:
    flat = [(i, w) for i, ws in enumerate(windows) for w in ws]
    if not flat:
        return [[] for _ in sats]
    idx = np.array([i for i, _ in flat])
    aos = np.array([w[0] for _, w in flat])
    los = np.array([w[1] for _, w in flat])
    # Bracket each maximum by the grid sample of highest elevation inside the pass.
    lo, hi = aos.copy(), los.copy()
    for n, (i, (a, b, _)) in enumerate(flat):
        k0, k1 = np.searchsorted(grid, [a, b])
        if k1 > k0:
            m = k0 + int(np.argmax(el_grid[i, k0:k1]))
            lo[n] = max(a, grid[max(m - 1, 0)])
            hi[n] = min(b, grid[min(m + 1, grid.size - 1)])

    def elevation(ix: np.ndarray, t: np.ndarray) -> np.ndarray:
        return f(ix, t)[1]

    tca, el_max = _golden_max(elevation, idx, lo, hi)
    # A pass cut by the window may peak at its edge.
    el_edges = np.stack([elevation(idx, aos), elevation(idx, los)])
    edge_best = np.argmax(el_edges, axis=0)
    use_edge = el_edges.max(axis=0) > el_max
    tca = np.where(use_edge, np.where(edge_best == 0, aos, los), tca)
    el_max = np.maximum(el_max, el_edges.max(axis=0))
    az_all = f(np.concatenate([idx, idx, idx]), np.concatenate([aos, tca, los]))[0]
    n = idx.size
    result: list[list[Pass]] = [[] for _ in sats]
    for k, (i, (a, b, partial)) in enumerate(flat):
        result[i].append(Pass(
            norad_id=sats[i].norad_id, aos_s=a, tca_s=float(tca[k]), los_s=b,
            max_elevation_deg=float(el_max[k]), aos_azimuth_deg=float(az_all[k]),
            tca_azimuth_deg=float(az_all[n + k]), los_azimuth_deg=float(az_all[2 * n + k]),
            partial=partial,
        ))
    return result
