"""Steering strategies: where to command the rotator, in its own axis angles, for a whole pass.

- normal: el 0..90; one azimuth branch (e.g. 350 or -10 on a -180..540 rotator) for the whole
  pass, so the pass never crosses an end stop when the range allows it.
- flip: elevation beyond 90 (needs the elevation axis to reach 180), in the better of two
  geometries for the pass, both simulated:
  "flip"   az + 180, el = 180 - el for the whole pass (keeps a pass off an azimuth end stop);
  "zenith" the elevation axis sweeps 0..180 over the zenith near one vertical plane, so the
           azimuth does not swing round at culmination (what saves a pass straight overhead).
- lead: normal or flip geometry, commanding where the satellite will be `lead_s` later.
- optimal: a planned trajectory (see `optimal.py`).
A strategy only says where to point; the rotator model decides where the antenna really goes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import LeosteerError
from .rotator import RotatorCaps

STRATEGIES: tuple[str, ...] = ("normal", "flip", "lead", "optimal")
DEFAULT_STRATEGIES: tuple[str, ...] = ("normal", "flip", "lead")
GEOMETRIES: tuple[str, ...] = ("normal", "flip", "zenith")
FLIP_GEOMETRIES: tuple[str, ...] = ("flip", "zenith")
PLANE_SAMPLES = 1000


@dataclass(frozen=True)
class CommandPlan:
    """Desired axis angles at the controller's command instants (before quantisation)."""

    strategy: str
    cmd_t_s: np.ndarray
    cmd_az_deg: np.ndarray
    cmd_el_deg: np.ndarray
    feasible: bool = True
    lead_s: float = 0.0
    geometry: str = "normal"  # one of GEOMETRIES, or "optimal"
    note: str = ""


def parse_strategies(text: str) -> tuple[str, ...]:
    names = tuple(s.strip() for s in text.split(",") if s.strip())
    if "auto" in names:  # auto = every applicable strategy, then the recommendation
        names = tuple(dict.fromkeys([n for n in names if n != "auto"] + list(DEFAULT_STRATEGIES)))
    bad = [n for n in names if n not in STRATEGIES]
    if bad or not names:
        raise LeosteerError(
            f"strategy {', '.join(bad) or text!r} is unknown; choose from "
            f"{', '.join(STRATEGIES)} or auto, e.g. --strategies normal,flip,lead"
        )
    return names


def flip_plane_az_deg(az_sky_deg: np.ndarray, el_sky_deg: np.ndarray) -> float:
    """Azimuth of the vertical plane that stays closest to the whole track.

    A pass over the zenith lies close to a vertical plane; the flip holds the azimuth axis near
    that plane and lets the elevation axis carry the satellite across the sky. The plane is the
    least-squares one through the horizontal projections (cos el sin az, cos el cos az) of the
    track: the low parts of the pass, where an azimuth error costs most, weigh most. With u the
    plane's horizontal direction, sum (u . h)^2 is largest at 2A = atan2(2 sum EN, sum N^2 - E^2).
    """
    az_all = np.asarray(az_sky_deg, float)
    # A thousand samples spread over the pass fix the plane as well as every sample would.
    pick = slice(None, None, max(1, az_all.size // PLANE_SAMPLES))
    az = np.radians(az_all[pick])
    ce = np.cos(np.radians(np.asarray(el_sky_deg, float)[pick]))
    east, north = ce * np.sin(az), ce * np.cos(az)
    plane = 0.5 * math.degrees(math.atan2(2.0 * float(np.sum(east * north)),
                                          float(np.sum(north * north - east * east))))
    # Of the plane's two directions, face the AOS side so that el starts near 0 and ends near 180.
    if np.cos(az[0] - math.radians(plane)) < 0.0:
        plane += 180.0
    return plane % 360.0


def sky_to_geometry(az_sky_deg: np.ndarray, el_sky_deg: np.ndarray, geometry: str,
                    plane_az_deg: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Sky direction -> (azimuth modulo 360, axis elevation) for one of GEOMETRIES.

    flip: the whole pass mirrored over the zenith, (az + 180, 180 - el).
    zenith: of the two axis settings that point at the satellite, (az, el) and
    (az + 180, 180 - el), the one whose azimuth is nearer the pass's plane. The azimuth then
    stays within 90 deg of the plane and reverses once, at culmination, where a high pass makes
    an azimuth error cost little (the off-boresight angle scales with cos(el)).
    """
    az = np.asarray(az_sky_deg, float)
    el = np.asarray(el_sky_deg, float)
    if geometry == "flip":
        return (az + 180.0) % 360.0, 180.0 - el
    if geometry == "zenith":
        plane = flip_plane_az_deg(az, el) if plane_az_deg is None else plane_az_deg
        dev = (az - plane + 180.0) % 360.0 - 180.0
        far = np.abs(dev) > 90.0
        az_axis = np.where(far, az + 180.0, az) % 360.0
        return az_axis, np.where(far, 180.0 - el, el)
    return az % 360.0, el


def unwrap_deg(az_deg: np.ndarray) -> np.ndarray:
    """A continuous azimuth track (no 360-degree jumps), starting where the first sample is."""
    az = np.asarray(az_deg, dtype=np.float64)
    if az.size < 2:
        return az.copy()
    step = np.diff(az)
    step -= 360.0 * np.round(step / 360.0)
    out = np.empty_like(az)
    out[0] = az[0]
    np.cumsum(step, out=out[1:])
    out[1:] += az[0]
    return out


def place_on_branch(az_deg: np.ndarray, caps: RotatorCaps,
                    prefer_start_deg: float | None = None, overflow: str = "wrap"
                    ) -> tuple[np.ndarray, bool]:
    """Unwrap an azimuth track and place it on one branch of the rotator's range.

    A branch that holds the whole track is taken when there is one (nearest to the antenna's
    start position when known, else the one farthest from both end stops). Otherwise the track
    cannot stay on one branch: the branch that keeps most samples in range is taken and the rest
    are either wrapped by 360 deg (`overflow="wrap"`: the rotator unwinds through its range) or
    held at the end stop (`overflow="clip"`: cheaper when the track only grazes past the stop).
    Returns the track in axis angles and whether it fitted one branch.
    """
    if az_deg.size == 0:
        return az_deg, True
    track = unwrap_deg(az_deg)
    track = track - 360.0 * np.floor(track[0] / 360.0)
    lo_t, hi_t = float(track.min()), float(track.max())
    offsets = 360.0 * np.arange(-3, 4)
    fits = [o for o in offsets if lo_t + o >= caps.az_min_deg - 1e-9
            and hi_t + o <= caps.az_max_deg + 1e-9]
    if fits:
        if prefer_start_deg is not None:
            best = min(fits, key=lambda o: abs(track[0] + o - prefer_start_deg))
        else:
            best = max(fits, key=lambda o: min(lo_t + o - caps.az_min_deg,
                                               caps.az_max_deg - hi_t - o))
        return track + best, True
    inside = [np.count_nonzero((track + o >= caps.az_min_deg) & (track + o <= caps.az_max_deg))
              for o in offsets]
    shifted = track + offsets[int(np.argmax(inside))]
    if overflow == "clip":
        return np.clip(shifted, caps.az_min_deg, caps.az_max_deg), False
    out = (shifted < caps.az_min_deg) | (shifted > caps.az_max_deg)
    wrapped = caps.az_min_deg + np.mod(shifted - caps.az_min_deg, 360.0)
    return np.clip(np.where(out, wrapped, shifted), caps.az_min_deg, caps.az_max_deg), False


def choose_az_branch(az_deg: np.ndarray, caps: RotatorCaps,
                     prefer_start_deg: float | None = None, overflow: str = "wrap"
                     ) -> np.ndarray:
    """The track of place_on_branch alone."""
    return place_on_branch(az_deg, caps, prefer_start_deg, overflow)[0]


def geometry_feasible(geometry: str, caps: RotatorCaps) -> bool:
    return geometry == "normal" or caps.can_flip


def heuristic_plan(strategy: str, geometry: str, cmd_t_s: np.ndarray, az_sky_deg: np.ndarray,
                   el_sky_deg: np.ndarray, caps: RotatorCaps, lead_s: float = 0.0,
                   prefer_start_deg: float | None = None, overflow: str = "wrap") -> CommandPlan:
    """normal/flip/lead: the target's direction (at t + lead) mapped into the rotator's angles.

    `az_sky_deg`/`el_sky_deg` are the target's sky direction at `cmd_t_s + lead_s`.
    """
    az_mod, el_axis = sky_to_geometry(az_sky_deg, el_sky_deg, geometry)
    if geometry == "normal":
        el_axis = np.clip(el_axis, max(caps.el_min_deg, 0.0), min(caps.el_max_deg, 90.0))
    else:
        el_axis = np.clip(el_axis, caps.el_min_deg, caps.el_max_deg)
    az_axis, fits = place_on_branch(az_mod, caps, prefer_start_deg, overflow)
    feasible = geometry_feasible(geometry, caps)
    note = "" if feasible else (
        f"flip needs an elevation range up to 180 deg; this rotator stops at "
        f"{caps.el_max_deg:g} deg"
    )
    if feasible and not fits:
        note = ("the pass does not fit the azimuth range on one branch: "
                + ("unwinds through the range" if overflow == "wrap" else "waits at the end stop"))
    return CommandPlan(strategy, np.asarray(cmd_t_s, float), az_axis, el_axis, feasible, lead_s,
                       geometry, note)


def lead_candidates_s(peak_az_rate_deg_s: float, caps: RotatorCaps) -> np.ndarray:
    """Lead times worth trying for a pass.

    A rotator that chases a target turning faster than it can lags by about
    excess_rate * duration_of_excess; commanding ahead by a few cycles up to the time the
    azimuth needs to cover half a swing lets it wait ahead instead. The search scales with the
    ratio of the pass's peak azimuth rate to the rotator's rate.
    """
    ratio = max(peak_az_rate_deg_s / caps.az_rate_deg_s, 0.0)
    top = float(np.clip(20.0 * ratio, 2.0 * caps.cycle_s, 60.0))
    grid = np.unique(np.round(np.geomspace(caps.cycle_s, top, 7) / caps.cycle_s) * caps.cycle_s)
    return grid[grid > 0]
