"""Exact rotator kinematics: each axis moves toward its command at its rate and stops on it.

Between events (a command, an output sample) every axis follows a closed-form profile: constant
rate (no acceleration limit) or the time-optimal trapezoid (acceleration limit), so the state at
any instant is exact, not the product of a time step. The profiles compose (moving for t1 then t2
toward the same command equals moving for t1 + t2), which lets one loop walk the merged list of
command and sample instants.

This is the one time loop of the numeric core; it is compiled with numba because every later
step (a command depends on the last one sent, sequential motion on which axis is busy) depends on
the step before, so it cannot be vectorised over time. It imports no I/O.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .rotator import RotatorCaps

_EPS_DEG = 1e-9  # positions closer than this are the same position
_MAX_PHASES = 12  # a profile has at most brake, accelerate, cruise, decelerate; margin for rounding


@numba.njit(cache=True)
def _travel_const_acc(v: float, acc: float, h: float) -> float:
    """Path length (not displacement) of constant-acceleration motion over h seconds."""
    if acc != 0.0 and v * (v + acc * h) < 0.0:  # velocity passes through zero inside the step
        t0 = -v / acc
        d1 = v * t0 + 0.5 * acc * t0 * t0
        d2 = 0.5 * acc * (h - t0) * (h - t0)
        return abs(d1) + abs(d2)
    return abs(v * h + 0.5 * acc * h * h)


@numba.njit(cache=True)
def advance_axis(
    p: float, v: float, x: float, vmax: float, amax: float, dt: float
) -> tuple[float, float, float, float]:
    """Move one axis from (p, v) toward command x for dt seconds.

    amax <= 0 or inf means no acceleration limit (the rate is reached at once).
    Returns (position, velocity, seconds used before arriving (dt if not arrived), travel).
    """
    if dt <= 0.0:
        return p, v, 0.0, 0.0
    if not (amax > 0.0) or math.isinf(amax):
        dist = abs(x - p)
        t_need = dist / vmax
        if t_need <= dt:
            return x, 0.0, t_need, dist
        s = 1.0 if x > p else -1.0
        return p + s * vmax * dt, s * vmax, dt, vmax * dt
    t_rem = dt
    used = 0.0
    travel = 0.0
    for _ in range(_MAX_PHASES):
        d = x - p
        if abs(d) < _EPS_DEG and abs(v) < amax * 1e-9:
            return x, 0.0, used, travel
        if t_rem <= 0.0:
            break
        s = 1.0 if d > 0.0 else (-1.0 if d < 0.0 else (-1.0 if v > 0.0 else 1.0))
        dd = d * s  # distance to go, >= 0, in the frame where the target is ahead
        vv = v * s  # velocity toward the target
        final = False
        if vv > 0.0 and vv * vv / (2.0 * amax) > dd + _EPS_DEG:
            acc, phase = -amax, vv / amax  # too fast to stop in time: brake, overshoot, return
        else:
            vp = min(math.sqrt(amax * dd + 0.5 * vv * vv), vmax)
            if vv < vp - 1e-12:
                acc, phase = amax, (vp - vv) / amax
            else:
                cruise = dd - vv * vv / (2.0 * amax)
                if cruise > _EPS_DEG and vv >= vmax - 1e-9:
                    acc, phase = 0.0, cruise / vv
                else:
                    acc, phase, final = -amax, vv / amax, True
        h = min(phase, t_rem)
        travel += _travel_const_acc(vv, acc, h)
        p += s * (vv * h + 0.5 * acc * h * h)
        v = s * (vv + acc * h)
        t_rem -= h
        used += h
        if final and h >= phase:
            return x, 0.0, used, travel
    return p, v, dt, travel


@numba.njit(cache=True)
def _clamp(value: float, lo: float, hi: float) -> float:
    return lo if value < lo else (hi if value > hi else value)


@numba.njit(cache=True)
def follow_commands(
    cmd_t: np.ndarray,
    cmd_az: np.ndarray,
    cmd_el: np.ndarray,
    sample_t: np.ndarray,
    az0: float,
    el0: float,
    az_rate: float,
    el_rate: float,
    az_acc: float,
    el_acc: float,
    sequential: bool,
    tolerance: float,
    az_min: float,
    az_max: float,
    el_min: float,
    el_max: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """Run the controller and the axes through commands; sample the position at sample_t.

    cmd_* must be quantised and inside the limits already; a command is sent only when it moved
    more than `tolerance` (on either axis) from the last one sent. Both time arrays are sorted.
    Returns (az at samples, el at samples, sent flag per command, az travel, el travel).
    """
    n_s = sample_t.shape[0]
    n_c = cmd_t.shape[0]
    az_out = np.empty(n_s)
    el_out = np.empty(n_s)
    sent = np.zeros(n_c, dtype=np.bool_)
    if n_s == 0:
        return az_out, el_out, sent, 0.0, 0.0
    t = sample_t[0]
    if n_c > 0 and cmd_t[0] < t:
        t = cmd_t[0]
    p_az, v_az, x_az = az0, 0.0, az0
    p_el, v_el, x_el = el0, 0.0, el0
    last_az, last_el = np.nan, np.nan
    active = 0  # sequential motion: 0 azimuth moves first, 1 elevation
    trav_az = 0.0
    trav_el = 0.0
    i = 0
    j = 0
    while j < n_s:
        is_cmd = i < n_c and cmd_t[i] <= sample_t[j]
        t_next = cmd_t[i] if is_cmd else sample_t[j]
        dt = t_next - t
        if dt > 0.0:
            if sequential:
                if active == 0:
                    p_az, v_az, used, tr = advance_axis(p_az, v_az, x_az, az_rate, az_acc, dt)
                    trav_az += tr
                    if used < dt:
                        active = 1
                        p_el, v_el, _, tr = advance_axis(p_el, v_el, x_el, el_rate, el_acc, dt - used)
                        trav_el += tr
                else:
                    p_el, v_el, used, tr = advance_axis(p_el, v_el, x_el, el_rate, el_acc, dt)
                    trav_el += tr
                    if used < dt:
                        active = 0
                        p_az, v_az, _, tr = advance_axis(p_az, v_az, x_az, az_rate, az_acc, dt - used)
                        trav_az += tr
            else:
                p_az, v_az, _, tr = advance_axis(p_az, v_az, x_az, az_rate, az_acc, dt)
                trav_az += tr
                p_el, v_el, _, tr = advance_axis(p_el, v_el, x_el, el_rate, el_acc, dt)
                trav_el += tr
            # An end stop halts the axis (only reachable when an acceleration-limited axis must
            # overshoot a reversed command next to a limit).
            if p_az < az_min or p_az > az_max:
                p_az, v_az = _clamp(p_az, az_min, az_max), 0.0
            if p_el < el_min or p_el > el_max:
                p_el, v_el = _clamp(p_el, el_min, el_max), 0.0
            t = t_next
        if is_cmd:
            new_az = cmd_az[i]
            new_el = cmd_el[i]
            moved = max(abs(new_az - last_az), abs(new_el - last_el))
            if np.isnan(last_az) or moved > tolerance:
                sent[i] = True
                last_az, last_el = new_az, new_el
                x_az, x_el = new_az, new_el
                if sequential:
                    busy = v_az != 0.0 if active == 0 else v_el != 0.0
                    if not (busy and (math.isfinite(az_acc) or math.isfinite(el_acc))):
                        active = 0 if abs(x_az - p_az) >= abs(x_el - p_el) else 1
            i += 1
        else:
            az_out[j] = p_az
            el_out[j] = p_el
            j += 1
    return az_out, el_out, sent, trav_az, trav_el


def quantise(values_deg: np.ndarray, resolution_deg: float, lo: float, hi: float) -> np.ndarray:
    """What the controller can be sent: rounded to its resolution and kept inside the limits."""
    return _quantise(np.ascontiguousarray(values_deg, dtype=np.float64), resolution_deg, lo, hi)


@numba.njit(cache=True)
def _quantise(values: np.ndarray, resolution: float, lo: float, hi: float) -> np.ndarray:
    out = np.empty_like(values)
    for i in range(values.shape[0]):
        out[i] = min(max(np.round(values[i] / resolution) * resolution, lo), hi)
    return out


def _accel_or_inf(value: float | None) -> float:
    return math.inf if value is None else float(value)


def follow(
    caps: RotatorCaps,
    cmd_t_s: np.ndarray,
    cmd_az_deg: np.ndarray,
    cmd_el_deg: np.ndarray,
    sample_t_s: np.ndarray,
    start_az_deg: float,
    start_el_deg: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """Quantise and limit the desired commands, then run them through the kinematics.

    Times may be absolute POSIX seconds; they are made relative to the first instant so the
    arithmetic keeps sub-microsecond precision.
    """
    cmd_t = np.asarray(cmd_t_s, dtype=np.float64)
    sample_t = np.asarray(sample_t_s, dtype=np.float64)
    t0 = float(min(cmd_t[0] if cmd_t.size else np.inf, sample_t[0] if sample_t.size else np.inf))
    if not math.isfinite(t0):
        t0 = 0.0
    q_az = quantise(cmd_az_deg, caps.resolution_deg, caps.az_min_deg, caps.az_max_deg)
    q_el = quantise(cmd_el_deg, caps.resolution_deg, caps.el_min_deg, caps.el_max_deg)
    return follow_commands(
        cmd_t - t0, q_az, q_el, sample_t - t0,
        float(np.clip(start_az_deg, caps.az_min_deg, caps.az_max_deg)),
        float(np.clip(start_el_deg, caps.el_min_deg, caps.el_max_deg)),
        caps.az_rate_deg_s, caps.el_rate_deg_s,
        _accel_or_inf(caps.az_accel_deg_s2), _accel_or_inf(caps.el_accel_deg_s2),
        caps.motion == "sequential", caps.tolerance_deg,
        caps.az_min_deg, caps.az_max_deg, caps.el_min_deg, caps.el_max_deg,
    )
