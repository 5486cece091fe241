"""Time handling: UTC instants as float seconds since 1970-01-01T00:00:00Z (POSIX seconds).

POSIX seconds are the core's one time representation because they broadcast over numpy arrays
and convert exactly to the UTC Julian dates that SGP4 expects. UT1 (for Earth rotation) comes
from skyfield's timescale, which ships its own IERS table and needs no network.
"""

from __future__ import annotations

import datetime as dt
from functools import lru_cache

import numpy as np
import numpy.typing as npt

from .errors import TimeWindowError

FloatArray = npt.NDArray[np.float64]

DAY_S = 86400.0
JD_UNIX_EPOCH = 2440587.5  # Julian date of 1970-01-01T00:00:00 UTC
MAX_WINDOW_S = 366 * DAY_S
# UT1-UTC is sampled this often and interpolated: it changes by ~1 ms/day, so a 1-hour node
# spacing keeps the interpolation error far below a microsecond of Earth rotation.
_DUT1_NODE_S = 3600.0


@lru_cache(maxsize=1)
def skyfield_timescale():  # noqa: ANN201 - skyfield has no type stubs
    from skyfield.api import load

    return load.timescale(builtin=True)


def parse_time_utc(text: str, what: str = "time") -> float:
    """Parse ISO 8601 (a time without offset is UTC) into POSIX seconds."""
    raw = text.strip()
    value = raw[:-1] + "+00:00" if raw.endswith(("Z", "z")) else raw
    try:
        stamp = dt.datetime.fromisoformat(value)
    except ValueError:
        raise TimeWindowError(
            f"{what} {text!r} is not an ISO 8601 time; write it like 2023-03-24T12:00:00Z "
            "(a time without offset is UTC)"
        ) from None
    if stamp.tzinfo is None:
        stamp = stamp.replace(tzinfo=dt.UTC)
    return stamp.timestamp()


def format_utc(t_s: float) -> str:
    """ISO 8601 UTC, to the second, ending in Z."""
    stamp = dt.datetime.fromtimestamp(round(float(t_s)), tz=dt.UTC)
    return stamp.strftime("%Y-%m-%dT%H:%M:%SZ")


def format_utc_ms(t_s: float) -> str:
    """ISO 8601 UTC to the millisecond, ending in Z (for time series)."""
    stamp = dt.datetime.fromtimestamp(float(t_s), tz=dt.UTC)
    return stamp.strftime("%Y-%m-%dT%H:%M:%S.") + f"{stamp.microsecond // 1000:03d}Z"


def from_datetime(stamp: dt.datetime) -> float:
    if stamp.tzinfo is None:
        stamp = stamp.replace(tzinfo=dt.UTC)
    return stamp.timestamp()


def check_window(start_s: float, end_s: float) -> None:
    if end_s <= start_s:
        raise TimeWindowError(
            f"the end {format_utc(end_s)} is not after the start {format_utc(start_s)}; "
            "give an --end later than --start (or a positive --duration)"
        )
    if end_s - start_s > MAX_WINDOW_S:
        days = (end_s - start_s) / DAY_S
        raise TimeWindowError(
            f"the window is {days:.1f} days long; the longest is 366 days; "
            "split it into windows of a year or less"
        )


def jd_utc_split(t_s: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """UTC Julian date as (whole, fraction) for sgp4, keeping full precision."""
    t = np.asarray(t_s, dtype=np.float64)
    days = np.floor(t / DAY_S)
    return days + JD_UNIX_EPOCH, (t - days * DAY_S) / DAY_S


_DUT1_BY_HOUR: dict[int, float] = {}  # UT1-UTC at whole UTC hours, filled on demand


def dut1_s(t_s: npt.ArrayLike) -> FloatArray:
    """UT1-UTC in seconds at the given instants (interpolated from hourly skyfield values).

    The hourly values are kept for the life of the process: building skyfield Time objects
    costs about 100 us a call, more than the rest of a short pass's look angles.
    """
    t = np.asarray(t_s, dtype=np.float64)
    if t.size == 0:
        return np.zeros_like(t)
    lo = int(np.floor(t.min() / _DUT1_NODE_S))
    hi = int(np.ceil(t.max() / _DUT1_NODE_S)) + 1
    hours = range(lo, hi + 1)
    missing = [h for h in hours if h not in _DUT1_BY_HOUR]
    if missing:
        values = np.atleast_1d(skyfield_times(np.asarray(missing, float) * _DUT1_NODE_S).dut1)
        _DUT1_BY_HOUR.update(zip(missing, values.tolist(), strict=True))
    nodes = np.arange(lo, hi + 1) * _DUT1_NODE_S
    return np.interp(t, nodes, np.fromiter((_DUT1_BY_HOUR[h] for h in hours), float))


def skyfield_times(t_s: npt.ArrayLike):  # noqa: ANN201
    """A skyfield Time array for the instants.

    POSIX seconds skip leap seconds, so they are split into whole UTC days and seconds of the
    day: `ts.utc(1970, 1, 1, 0, 0, t_s)` would count the 27 leap seconds since 1972 as well.
    """
    t = np.asarray(t_s, dtype=np.float64)
    days = np.floor(t / DAY_S)
    return skyfield_timescale().utc(1970, 1, 1 + days, 0, 0, t - days * DAY_S)
