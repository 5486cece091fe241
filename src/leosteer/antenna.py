"""The antenna beam: where the axis points, the off-boresight angle and the pointing loss."""

from __future__ import annotations

import math
from typing import Literal

import numba
import numpy as np
import numpy.typing as npt

from .errors import LeosteerError

Criterion = Literal["angle", "per-axis"]
CRITERIA: tuple[str, ...] = ("angle", "per-axis")


def check_beamwidth(beamwidth_deg: float) -> None:
    if not (np.isfinite(beamwidth_deg) and 0.0 < beamwidth_deg <= 180.0):
        raise LeosteerError(
            f"beamwidth {beamwidth_deg!r} deg is outside (0, 180]; give the antenna's half-power "
            "beamwidth in degrees, e.g. --beamwidth 10"
        )


def joint_to_sky(az_joint_deg: npt.ArrayLike, el_joint_deg: npt.ArrayLike
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Rotator axis angles -> the sky direction the antenna points at.

    Beyond el 90 the antenna looks over the zenith: joint (az, el) points at (az + 180, 180 - el).
    Azimuth overlap (-10, 370) is the same sky azimuth modulo 360.
    """
    az = np.asarray(az_joint_deg, dtype=np.float64)
    el = np.asarray(el_joint_deg, dtype=np.float64)
    over = el > 90.0
    sky_az = np.where(over, az + 180.0, az) % 360.0
    sky_el = np.where(over, 180.0 - el, el)
    return sky_az, sky_el


def _unit(az_deg: np.ndarray, el_deg: np.ndarray) -> np.ndarray:
    az = np.radians(az_deg)
    el = np.radians(el_deg)
    ce = np.cos(el)
    return np.stack([ce * np.sin(az), ce * np.cos(az), np.sin(el)], axis=-1)


def off_boresight_deg(target_az_deg: npt.ArrayLike, target_el_deg: npt.ArrayLike,
                      axis_az_deg: npt.ArrayLike, axis_el_deg: npt.ArrayLike) -> np.ndarray:
    """Great-circle angle between two sky directions.

    atan2(|a x b|, a . b) keeps full precision for tiny angles, where arccos of the dot product
    loses half the digits (arccos(1 - 1e-16) is 1.5e-8 rad however small the angle).
    """
    a = _unit(np.asarray(target_az_deg, float), np.asarray(target_el_deg, float))
    b = _unit(np.asarray(axis_az_deg, float), np.asarray(axis_el_deg, float))
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.sum(a * b, axis=-1)
    return np.degrees(np.arctan2(cross, dot))


def unit_vectors(az_deg: npt.ArrayLike, el_deg: npt.ArrayLike) -> np.ndarray:
    """(n, 3) east/north/up unit vectors of sky directions (C-contiguous, for the kernel)."""
    return np.ascontiguousarray(_unit(np.asarray(az_deg, float), np.asarray(el_deg, float)))


@numba.njit(cache=True)
def _off_axes_kernel(target: np.ndarray, az_deg: np.ndarray, el_deg: np.ndarray) -> np.ndarray:
    out = np.empty(az_deg.shape[0])
    last_az, last_el = np.nan, np.nan
    bx = by = bz = 0.0
    for i in range(az_deg.shape[0]):
        if az_deg[i] != last_az or el_deg[i] != last_el:  # a resting antenna: no new trig
            last_az, last_el = az_deg[i], el_deg[i]
            a = math.radians(last_az)
            e = math.radians(last_el)
            # The same formula holds beyond el 90: cos(el) < 0 turns the axis over the zenith.
            bx, by, bz = math.cos(e) * math.sin(a), math.cos(e) * math.cos(a), math.sin(e)
        tx, ty, tz = target[i, 0], target[i, 1], target[i, 2]
        cx, cy, cz = ty * bz - tz * by, tz * bx - tx * bz, tx * by - ty * bx
        out[i] = math.degrees(math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz),
                                         tx * bx + ty * by + tz * bz))
    return out


def off_boresight_from_axes_deg(target_enu: np.ndarray, axis_az_deg: npt.ArrayLike,
                                axis_el_deg: npt.ArrayLike) -> np.ndarray:
    """off_boresight_deg for a target given as unit vectors and the rotator's own axis angles
    (el may exceed 90), in one compiled loop: the simulation's per-sample hot path."""
    return _off_axes_kernel(target_enu, np.ascontiguousarray(axis_az_deg, dtype=np.float64),
                            np.ascontiguousarray(axis_el_deg, dtype=np.float64))


@numba.njit(cache=True)
def beam_summary(err_deg: np.ndarray, in_beam: np.ndarray) -> tuple[int, float, float, float, float, int]:
    """One pass over a pass's samples: (samples lost, max error, sum of squared errors,
    max error in the beam, sum of squared errors in the beam, samples in the beam)."""
    lost = 0
    n_in = 0
    worst = 0.0
    sumsq = 0.0
    worst_in = 0.0
    sumsq_in = 0.0
    for i in range(err_deg.shape[0]):
        e = err_deg[i]
        worst = max(worst, e)
        sumsq += e * e
        if in_beam[i]:
            n_in += 1
            worst_in = max(worst_in, e)
            sumsq_in += e * e
        else:
            lost += 1
    return lost, worst, sumsq, worst_in, sumsq_in, n_in


def per_axis_error_deg(target_az_joint_deg: npt.ArrayLike, target_el_joint_deg: npt.ArrayLike,
                       axis_az_deg: npt.ArrayLike, axis_el_deg: npt.ArrayLike) -> np.ndarray:
    """What today's trackers check: the larger of |d_az| and |d_el| in the rotator's own angles."""
    d_az = (np.asarray(target_az_joint_deg) - np.asarray(axis_az_deg) + 180.0) % 360.0 - 180.0
    d_el = np.asarray(target_el_joint_deg) - np.asarray(axis_el_deg)
    return np.maximum(np.abs(d_az), np.abs(d_el))


def pointing_loss_db(off_axis_deg: npt.ArrayLike, beamwidth_deg: float) -> np.ndarray:
    """Parabolic main-lobe model L = 12 (theta / HPBW)^2 dB (3 dB at theta = HPBW/2)."""
    theta = np.asarray(off_axis_deg, dtype=np.float64)
    return 12.0 * (theta / beamwidth_deg) ** 2
