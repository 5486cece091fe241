"""Azimuth, elevation, range and range rate of satellites from a station, over arrays of times.

SGP4 runs vectorised (`Satrec.sgp4_array`, `SatrecArray.sgp4`); the TEME -> Earth-fixed rotation
and the topocentric transform are numpy over whole arrays. The rotation is written out here
rather than taken from skyfield's `TEME_to_ITRF` because that function is deprecated and builds
3x3xN matrices; the angle itself (GMST 1982, the one SGP4's TEME is defined against) comes from
skyfield's `theta_GMST1982`, and UT1 from skyfield's timescale. Polar motion is left out, as
skyfield does by default (its effect on look angles is below 1e-5 deg).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from sgp4.api import SGP4_ERRORS, Satrec, SatrecArray
from skyfield.sgp4lib import theta_GMST1982

from .station import Station
from .timescale import DAY_S, dut1_s, jd_utc_split

SECONDS_PER_DAY = DAY_S


@dataclass(frozen=True)
class LookAngles:
    """Arrays of the same shape: (n_times,) for one satellite, (n_sats, n_times) for many."""

    t_s: np.ndarray
    az_deg: np.ndarray  # 0 <= az < 360, from north through east
    el_deg: np.ndarray
    range_km: np.ndarray
    range_rate_km_s: np.ndarray
    error: np.ndarray  # SGP4 error code per sample, 0 where valid

    @property
    def valid(self) -> np.ndarray:
        return self.error == 0


def error_reason(code: int) -> str:
    """The SGP4 library's own words for an error code."""
    return SGP4_ERRORS.get(int(code), f"unknown SGP4 error {code}")


def _earth_rotation(t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """GMST 1982 angle (rad) and rate (rad/s) at UT1."""
    jd, fr = jd_utc_split(t_s)
    fr_ut1 = fr + dut1_s(t_s) / DAY_S
    theta, theta_dot_per_day = theta_GMST1982(jd, fr_ut1)
    return theta, theta_dot_per_day / DAY_S


def _teme_to_topocentric(
    r_teme: np.ndarray, v_teme: np.ndarray, theta: np.ndarray, theta_dot: np.ndarray,
    station: Station,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(..., 3) TEME km and km/s -> az, el (deg), range (km), range rate (km/s)."""
    az, el, rng, rate, _ = _teme_to_topocentric_rates(r_teme, v_teme, theta, theta_dot, station)
    return az, el, rng, rate


def _teme_to_topocentric_rates(
    r_teme: np.ndarray, v_teme: np.ndarray, theta: np.ndarray, theta_dot: np.ndarray,
    station: Station,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """As _teme_to_topocentric, plus the elevation rate (deg/s) that the pass search needs."""
    c, s = np.cos(theta), np.sin(theta)
    x, y, z = r_teme[..., 0], r_teme[..., 1], r_teme[..., 2]
    xe = c * x + s * y
    ye = -s * x + c * y
    vx, vy, vz = v_teme[..., 0], v_teme[..., 1], v_teme[..., 2]
    # Earth-fixed velocity: rotated velocity plus the frame's rotation (d/dt of Rz(theta)).
    vxe = c * vx + s * vy + theta_dot * ye
    vye = -s * vx + c * vy - theta_dot * xe
    st = station.ecef_km()
    m = station.enu_matrix()
    dx, dy, dz = xe - st[0], ye - st[1], z - st[2]
    east = m[0, 0] * dx + m[0, 1] * dy
    north = m[1, 0] * dx + m[1, 1] * dy + m[1, 2] * dz
    up = m[2, 0] * dx + m[2, 1] * dy + m[2, 2] * dz
    horiz = np.hypot(east, north)
    rng = np.sqrt(horiz * horiz + up * up)
    az = np.degrees(np.arctan2(east, north)) % 360.0
    el = np.degrees(np.arctan2(up, horiz))
    rate = (dx * vxe + dy * vye + dz * vz) / rng
    # d(el)/dt = (u' h - u h') / (h^2 + u^2), h the horizontal distance, h' = (e e' + n n') / h.
    east_dot = m[0, 0] * vxe + m[0, 1] * vye
    north_dot = m[1, 0] * vxe + m[1, 1] * vye + m[1, 2] * vz
    up_dot = m[2, 0] * vxe + m[2, 1] * vye + m[2, 2] * vz
    horiz_safe = np.maximum(horiz, 1e-9)
    horiz_dot = (east * east_dot + north * north_dot) / horiz_safe
    el_rate = np.degrees((up_dot * horiz - up * horiz_dot) / (rng * rng))
    return az, el, rng, rate, el_rate


def look_angles(satrec: Satrec, station: Station, t_s: npt.ArrayLike) -> LookAngles:
    """Look angles of one satellite at arbitrary times (POSIX seconds)."""
    t = np.ascontiguousarray(t_s, dtype=np.float64)
    jd, fr = jd_utc_split(t)
    err, r, v = satrec.sgp4_array(jd, fr)
    theta, theta_dot = _earth_rotation(t)
    az, el, rng, rate = _teme_to_topocentric(r, v, theta, theta_dot, station)
    return LookAngles(t, az, el, rng, rate, err.astype(np.int8))


def look_angles_many(
    satrecs: Sequence[Satrec] | SatrecArray, station: Station, t_s: npt.ArrayLike
) -> LookAngles:
    """Look angles of many satellites at the same times: arrays of shape (n_sats, n_times)."""
    t = np.ascontiguousarray(t_s, dtype=np.float64)
    array = satrecs if isinstance(satrecs, SatrecArray) else SatrecArray(list(satrecs))
    jd, fr = jd_utc_split(t)
    err, r, v = array.sgp4(jd, fr)
    theta, theta_dot = _earth_rotation(t)
    az, el, rng, rate = _teme_to_topocentric(r, v, theta[None, :], theta_dot[None, :], station)
    t_full = np.broadcast_to(t, az.shape)
    return LookAngles(t_full, az, el, rng, rate, err.astype(np.int8))
