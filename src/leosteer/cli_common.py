"""Shared command-line plumbing: options -> library objects, progress, output files."""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.text import Text

from . import elements
from .elements import Satellite
from .errors import LeosteerError, RotatorError, StationError
from .rotator import MOTIONS, RotatorCaps, caps_from_mapping, load_rotator, load_toml, parse_range
from .simulate import Scenario
from .station import Station, load_horizon, parse_station
from .timescale import DAY_S, check_window, format_utc, parse_time_utc

err_console = Console(stderr=True, highlight=False)


def warn(message: str) -> None:
    err_console.print(Text.assemble(("warning: ", "yellow"), message), soft_wrap=True)


@dataclass
class Catalog:
    satellites: list[Satellite]
    source: str
    bundled: bool


def load_satellites(tle: str | None, celestrak: str | None = None,
                    cache_dir: str | None = None, celestrak_url: str | None = None,
                    strict: bool = True) -> Catalog:
    """--tle FILE, --celestrak GROUP|NORAD, or the bundled offline sample."""
    if tle and celestrak:
        raise LeosteerError("give either --tle FILE or --celestrak GROUP|NORAD_ID, not both")
    if celestrak:
        kwargs: dict[str, Any] = {"cache_dir": Path(cache_dir) if cache_dir else None}
        if celestrak_url:
            kwargs["base_url"] = celestrak_url
        if celestrak.isdigit():
            path, age_s = elements.fetch_celestrak(norad_id=int(celestrak), **kwargs)
        else:
            path, age_s = elements.fetch_celestrak(group=celestrak, **kwargs)
        err_console.print(f"elements: {path} (downloaded {elements.format_age(age_s)} ago)")
        return Catalog(elements.read_elements(path, strict=strict), path.name, False)
    if tle:
        return Catalog(elements.read_elements(tle, strict=strict), Path(tle).name, False)
    return Catalog(elements.load_bundled(), "bundled sample", True)


def select(catalog: Catalog, query: str | None) -> Satellite:
    if not query:
        raise LeosteerError("no satellite given; add --satellite NAME or NORAD id, "
                            "e.g. --satellite \"IRIDIUM 148\"")
    return elements.select_satellite(catalog.satellites, query, source=catalog.source)


def read_config(path: str | None) -> dict[str, Any]:
    """A station file (TOML) with [station], [rotator] and [antenna] tables."""
    if not path:
        return {}
    data = load_toml(path)
    unknown = sorted(set(data) - {"station", "rotator", "antenna", "window"})
    if unknown:
        raise LeosteerError(
            f"{path}: unknown table(s) {', '.join(unknown)}; a station file has [station], "
            "[rotator] and [antenna]"
        )
    return data


def station_from(text: str | None, min_elevation_deg: float | None, horizon: str | None,
                 config: dict[str, Any]) -> Station:
    table = dict(config.get("station", {}))
    min_el = min_elevation_deg if min_elevation_deg is not None else float(
        table.get("min_elevation_deg", 0.0))
    horizon_path = horizon or table.get("horizon")
    mask = load_horizon(horizon_path) if horizon_path else None
    if text:
        return parse_station(text, min_el, mask)
    if {"latitude_deg", "longitude_deg"} <= set(table):
        try:
            return Station(float(table["latitude_deg"]), float(table["longitude_deg"]),
                           float(table.get("altitude_m", 0.0)), min_el, mask,
                           str(table.get("name", "")))
        except (TypeError, ValueError):
            raise StationError("the [station] table needs numbers for latitude_deg, "
                               "longitude_deg and altitude_m") from None
    raise StationError("no station given; add --station LAT,LON[,ALT_M], "
                       "e.g. --station 50.1028,14.3922,243, or a --config station.toml")


def window_from(start: str | None, end: str | None, duration_h: float | None,
                catalog: Catalog) -> tuple[float, float]:
    """Start defaults to the bundled sample's epoch day (bundled data) or now; 24 h long."""
    if start:
        start_s = parse_time_utc(start, "--start")
    elif catalog.bundled:
        start_s = elements.bundled_epoch_day_s()
    else:
        import time

        start_s = math.floor(time.time())
    if end and duration_h is not None:
        raise LeosteerError("give either --end or --duration, not both")
    if end:
        end_s = parse_time_utc(end, "--end")
    else:
        hours = 24.0 if duration_h is None else duration_h
        if not (math.isfinite(hours) and hours > 0):
            raise LeosteerError(f"duration {hours!r} h must be a positive number of hours")
        end_s = start_s + hours * 3600.0
    check_window(start_s, end_s)
    return start_s, end_s


@dataclass
class RotatorOptions:
    rotator: str | None = None
    az_rate: float | None = None
    el_rate: float | None = None
    az_range: str | None = None
    el_range: str | None = None
    resolution: float | None = None
    cycle: float | None = None
    tolerance: float | None = None
    motion: str | None = None
    accel: float | None = None


def caps_from(opts: RotatorOptions, config: dict[str, Any]) -> RotatorCaps:
    if opts.rotator:
        caps = load_rotator(opts.rotator)
    elif "rotator" in config:
        caps = caps_from_mapping(config["rotator"], "[rotator]")
    else:
        caps = load_rotator("spid-ras")
    changes: dict[str, Any] = {}
    if opts.az_rate is not None:
        changes["az_rate_deg_s"] = opts.az_rate
    if opts.el_rate is not None:
        changes["el_rate_deg_s"] = opts.el_rate
    if opts.az_range:
        changes["az_min_deg"], changes["az_max_deg"] = parse_range(opts.az_range, "--az-range")
    if opts.el_range:
        changes["el_min_deg"], changes["el_max_deg"] = parse_range(opts.el_range, "--el-range")
    if opts.resolution is not None:
        changes["resolution_deg"] = opts.resolution
    if opts.cycle is not None:
        changes["cycle_s"] = opts.cycle
    if opts.tolerance is not None:
        changes["tolerance_deg"] = opts.tolerance
    if opts.motion is not None:
        if opts.motion not in MOTIONS:
            raise RotatorError(f"motion {opts.motion!r} is unknown; use one of: "
                               f"{', '.join(MOTIONS)} (--motion)")
        changes["motion"] = opts.motion
    if opts.accel is not None:
        changes["az_accel_deg_s2"] = changes["el_accel_deg_s2"] = opts.accel
    return caps.replace(**changes) if changes else caps


def parse_start_position(text: str | None, caps: RotatorCaps) -> tuple[float, float] | None:
    if not text:
        return None
    if text.strip().lower() == "park":
        return (caps.park_az_deg, caps.park_el_deg)
    try:
        az, el = (float(v) for v in text.split(","))
    except ValueError:
        raise LeosteerError(f"start position {text!r} is not AZ,EL in degrees or 'park'; "
                            "e.g. --start-position 0,90") from None
    if not (caps.az_min_deg <= az <= caps.az_max_deg and caps.el_min_deg <= el <= caps.el_max_deg):
        raise LeosteerError(
            f"start position {az:g},{el:g} is outside the rotator's range az "
            f"{caps.az_min_deg:g}..{caps.az_max_deg:g}, el {caps.el_min_deg:g}..{caps.el_max_deg:g}"
        )
    return (az, el)


def scenario_from(opts: RotatorOptions, config: dict[str, Any], beamwidth: float | None,
                  sample_rate: float = 1.0, start_position: str | None = None,
                  criterion: str = "angle", grid_deg: float = 1.0) -> Scenario:
    caps = caps_from(opts, config)
    if beamwidth is None:
        beamwidth = config.get("antenna", {}).get("beamwidth_deg")
    if beamwidth is None:
        raise LeosteerError("no beamwidth given; add --beamwidth DEG (the antenna's half-power "
                            "beamwidth, e.g. 10 for a small Yagi)")
    if not (math.isfinite(grid_deg) and 0.05 <= grid_deg <= 10.0):
        raise LeosteerError(f"optimal grid {grid_deg!r} deg is outside 0.05..10; fix --grid")
    return Scenario(caps, float(beamwidth), sample_rate,
                    parse_start_position(start_position, caps), criterion,  # type: ignore[arg-type]
                    grid_deg)


def epoch_notice(sat: Satellite, start_s: float, end_s: float) -> None:
    message = elements.epoch_warning(sat, start_s, end_s)
    if message:
        warn(message)


def describe_window(start_s: float, end_s: float) -> str:
    return f"{format_utc(start_s)} .. {format_utc(end_s)} ({(end_s - start_s) / DAY_S:.2f} days)"


@contextlib.contextmanager
def progress_bar(total: int, description: str, quiet: bool = False
                 ) -> Iterator[Callable[[int], None]]:
    """A progress bar on a terminal; silent when stderr is not a terminal or --quiet."""
    if quiet or not sys.stderr.isatty() or total <= 1:
        yield _no_progress
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    with Progress("[progress.description]{task.description}", BarColumn(),
                  MofNCompleteColumn(), TimeRemainingColumn(), console=err_console,
                  transient=True) as progress:
        task = progress.add_task(description, total=total)

        def advance(n: int = 1) -> None:
            progress.advance(task, n)

        yield advance


def _no_progress(n: int = 1) -> None:
    return None
