"""Azimuth, elevation, range and range rate of satellites from a station, over arrays of times.

SGP4 runs vectorised (`Satrec.sgp4_array`, `SatrecArray.sgp4`); the TEME -> Earth-fixed rotation
and the topocentric transform are numpy over whole arrays. The rotation is written out here
rather than taken from skyfield's `TEME_to_ITRF` because that function is deprecated and builds
3x3xN matrices; the angle itself (GMST 1982, the one SGP4's TEME is defined against) comes from
skyfield's `theta_GMST1982`, and UT1 from skyfield's timescale. Polar motion is left out, as
skyfield does by default (its effect on look angles is below 1e-5 deg).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt
from sgp4.api import SGP4_ERRORS, Satrec, SatrecArray
from skyfield.sgp4lib import theta_GMST1982

from .station import Station
from .timescale import DAY_S, dut1_s, jd_utc_split


@dataclass(frozen=True)
class LookAngles:
    """Arrays of the same shape: (n_times,) for one satellite, (n_sats, n_times) for many."""

    t_s: np.ndarray
    az_deg: np.ndarray  # 0 <= az < 360, from north through east
    el_deg: np.ndarray
    range_km: np.ndarray
    range_rate_km_s: np.ndarray
    error: np.ndarray  # SGP4 error code per sample, 0 where valid
    enu_unit: np.ndarray | None = None  # (n, 3) unit vectors east/north/up, when at hand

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


# A pass track is smooth on the scale of seconds: a cubic Hermite through the topocentric
# position and velocity at nodes h seconds apart errs by about h^4/384 * |d4(rho)/dt4|. Measured
# against per-sample SGP4 over a day at 1 Hz (tests/test_lookangles.py), h = 10 s agrees within
# 2e-5 deg and 3 cm; the range rate within 3 cm/s, SGP4's own velocity not being exactly the
# derivative of its position. Dense tracks (1 Hz and up) therefore run SGP4 and the frame rotation at the nodes
# only, and a compiled loop interpolates and takes the angles of every sample.
HERMITE_NODE_STEP_S = 10.0


def _teme_to_enu(r_teme: np.ndarray, v_teme: np.ndarray, theta: np.ndarray,
                 theta_dot: np.ndarray, station: Station) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) TEME -> topocentric east/north/up position (km) and its rate (km/s)."""
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    x, y, z = r_teme[:, 0:1], r_teme[:, 1:2], r_teme[:, 2:3]
    vx, vy, vz = v_teme[:, 0:1], v_teme[:, 1:2], v_teme[:, 2:3]
    xe, ye = c * x + s * y, -s * x + c * y
    td = theta_dot[:, None]
    ecef = np.hstack([xe, ye, z]) - station.ecef_km()[None, :]
    vel = np.hstack([c * vx + s * vy + td * ye, -s * vx + c * vy - td * xe, vz])
    m = station.enu_matrix()
    return ecef @ m.T, vel @ m.T


@numba.njit(cache=True)
def _hermite_angles(t: np.ndarray, t0: float, h: float, pos: np.ndarray, vel: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    n = t.shape[0]
    last = pos.shape[0] - 2
    unit = np.empty((n, 3))
    az = np.empty(n)
    el = np.empty(n)
    rng = np.empty(n)
    rate = np.empty(n)
    for i in range(n):
        k = int((t[i] - t0) / h)
        k = min(max(k, 0), last)
        s = (t[i] - (t0 + k * h)) / h
        s2 = s * s
        s3 = s2 * s
        h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
        d00, d10, d11 = (6 * s2 - 6 * s) / h, 3 * s2 - 4 * s + 1, 3 * s2 - 2 * s
        px = h00 * pos[k, 0] + h10 * h * vel[k, 0] + h01 * pos[k + 1, 0] + h11 * h * vel[k + 1, 0]
        py = h00 * pos[k, 1] + h10 * h * vel[k, 1] + h01 * pos[k + 1, 1] + h11 * h * vel[k + 1, 1]
        pz = h00 * pos[k, 2] + h10 * h * vel[k, 2] + h01 * pos[k + 1, 2] + h11 * h * vel[k + 1, 2]
        qx = d00 * (pos[k, 0] - pos[k + 1, 0]) + d10 * vel[k, 0] + d11 * vel[k + 1, 0]
        qy = d00 * (pos[k, 1] - pos[k + 1, 1]) + d10 * vel[k, 1] + d11 * vel[k + 1, 1]
        qz = d00 * (pos[k, 2] - pos[k + 1, 2]) + d10 * vel[k, 2] + d11 * vel[k + 1, 2]
        horiz = math.hypot(px, py)
        r = math.sqrt(horiz * horiz + pz * pz)
        a = math.degrees(math.atan2(px, py))
        az[i] = a + 360.0 if a < 0.0 else a
        el[i] = math.degrees(math.atan2(pz, horiz))
        rng[i] = r
        rate[i] = (px * qx + py * qy + pz * qz) / r
        unit[i, 0], unit[i, 1], unit[i, 2] = px / r, py / r, pz / r
    return az, el, rng, rate, unit


def look_angles_dense(satrec: Satrec, station: Station, t_s: npt.ArrayLike,
                      node_step_s: float = HERMITE_NODE_STEP_S) -> LookAngles:
    """look_angles for dense time arrays (pass tracks): SGP4 and the frames at nodes only.

    Falls back to one SGP4 call per instant when the samples are sparser than the nodes or
    SGP4 fails inside the span (so failures still come back per sample).
    """
    t = np.ascontiguousarray(t_s, dtype=np.float64)
    if t.size < 8 or (t.max() - t.min()) / node_step_s > t.size / 4:
        return look_angles(satrec, station, t)
    t0 = float(t.min())
    n_nodes = int(np.ceil((t.max() - t0) / node_step_s)) + 2
    nodes = t0 + np.arange(n_nodes) * node_step_s
    jd, fr = jd_utc_split(nodes)
    err, r, v = satrec.sgp4_array(jd, fr)
    if np.any(err != 0):
        return look_angles(satrec, station, t)
    theta, theta_dot = _earth_rotation(nodes)
    pos, vel = _teme_to_enu(r, v, theta, theta_dot, station)
    az, el, rng, rate, unit = _hermite_angles(t, t0, node_step_s, np.ascontiguousarray(pos),
                                              np.ascontiguousarray(vel))
    return LookAngles(t, az, el, rng, rate, np.zeros(t.size, dtype=np.int8), unit)
