"""Ground station: geodetic position, minimum elevation and optional horizon mask."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from .errors import StationError

# WGS84 ellipsoid (NIMA TR8350.2), the datum of GPS coordinates and of skyfield's wgs84.
WGS84_A_KM = 6378.137
WGS84_F = 1.0 / 298.257223563


@dataclass(frozen=True)
class HorizonMask:
    """Minimum elevation by azimuth, linearly interpolated and wrapping at 360 deg."""

    az_deg: tuple[float, ...]
    min_el_deg: tuple[float, ...]

    def min_elevation_deg(self, az_deg: npt.ArrayLike) -> np.ndarray:
        az = np.mod(np.asarray(az_deg, dtype=np.float64), 360.0)
        xp = np.asarray(self.az_deg)
        fp = np.asarray(self.min_el_deg)
        # Close the circle so that interpolation wraps from the last point to the first.
        xp = np.concatenate([xp[-1:] - 360.0, xp, xp[:1] + 360.0])
        fp = np.concatenate([fp[-1:], fp, fp[:1]])
        return np.interp(az, xp, fp)


@dataclass(frozen=True)
class Station:
    latitude_deg: float
    longitude_deg: float
    altitude_m: float = 0.0
    min_elevation_deg: float = 0.0
    horizon: HorizonMask | None = field(default=None)
    name: str = ""

    def __post_init__(self) -> None:
        check_station(self.latitude_deg, self.longitude_deg, self.altitude_m)
        if not (-90.0 <= self.min_elevation_deg < 90.0):
            raise StationError(
                f"minimum elevation {self.min_elevation_deg:g} deg is outside -90..90; "
                "fix --min-elevation"
            )

    def threshold_deg(self, az_deg: npt.ArrayLike) -> np.ndarray:
        """The elevation the satellite must exceed at these azimuths to count as visible."""
        base = np.full(np.shape(az_deg), self.min_elevation_deg, dtype=np.float64)
        if self.horizon is None:
            return base
        return np.maximum(base, self.horizon.min_elevation_deg(az_deg))

    def ecef_km(self) -> np.ndarray:
        """Earth-fixed position on the WGS84 ellipsoid."""
        lat = math.radians(self.latitude_deg)
        lon = math.radians(self.longitude_deg)
        e2 = WGS84_F * (2.0 - WGS84_F)
        n = WGS84_A_KM / math.sqrt(1.0 - e2 * math.sin(lat) ** 2)
        h = self.altitude_m / 1000.0
        return np.array(
            [
                (n + h) * math.cos(lat) * math.cos(lon),
                (n + h) * math.cos(lat) * math.sin(lon),
                (n * (1.0 - e2) + h) * math.sin(lat),
            ]
        )

    def enu_matrix(self) -> np.ndarray:
        """Rows: east, north, up unit vectors in Earth-fixed axes (geodetic vertical)."""
        lat = math.radians(self.latitude_deg)
        lon = math.radians(self.longitude_deg)
        sl, cl = math.sin(lat), math.cos(lat)
        so, co = math.sin(lon), math.cos(lon)
        return np.array(
            [
                [-so, co, 0.0],
                [-sl * co, -sl * so, cl],
                [cl * co, cl * so, sl],
            ]
        )

    def to_dict(self) -> dict[str, float]:
        return {
            "latitude_deg": self.latitude_deg,
            "longitude_deg": self.longitude_deg,
            "altitude_m": self.altitude_m,
        }


def check_station(latitude_deg: float, longitude_deg: float, altitude_m: float) -> None:
    if not (math.isfinite(latitude_deg) and -90.0 <= latitude_deg <= 90.0):
        raise StationError(
            f"latitude {latitude_deg:g} deg is outside -90..90; give --station LAT,LON[,ALT_M] "
            "with the latitude first (north positive)"
        )
    if not (math.isfinite(longitude_deg) and -180.0 <= longitude_deg <= 360.0):
        raise StationError(
            f"longitude {longitude_deg:g} deg is outside -180..360; give it east positive"
        )
    if not (math.isfinite(altitude_m) and -500.0 <= altitude_m <= 9000.0):
        raise StationError(
            f"altitude {altitude_m:g} m is outside -500..9000 m; the third number of --station "
            "is the altitude in metres"
        )


def parse_station(text: str, min_elevation_deg: float = 0.0,
                  horizon: HorizonMask | None = None) -> Station:
    """`LAT,LON[,ALT_M]` in degrees and metres."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in (2, 3):
        raise StationError(
            f"station {text!r} is not LAT,LON[,ALT_M]; write e.g. --station 50.1028,14.3922,243"
        )
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise StationError(
            f"station {text!r} is not numbers; write LAT,LON[,ALT_M] in degrees and metres, "
            "e.g. --station 50.1028,14.3922,243"
        ) from None
    alt = values[2] if len(values) == 3 else 0.0
    return Station(values[0], values[1], alt, min_elevation_deg, horizon)


def load_horizon(path: str | Path) -> HorizonMask:
    """A CSV of `azimuth_deg,min_elevation_deg` rows (a header line is allowed)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise StationError(f"horizon mask {str(p)!r} does not exist; check --horizon") from None
    except UnicodeDecodeError:
        raise StationError(f"horizon mask {str(p)!r} is not a text CSV file") from None
    az: list[float] = []
    el: list[float] = []
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
            continue
        try:
            a, e = float(row[0]), float(row[1])
        except (ValueError, IndexError):
            if lineno == 1 and not az:
                continue  # header line
            raise StationError(
                f"{p.name} line {lineno}: {','.join(row)!r} is not 'azimuth_deg,min_elevation_deg'"
            ) from None
        if not (0.0 <= a <= 360.0) or not (-5.0 <= e < 90.0):
            raise StationError(
                f"{p.name} line {lineno}: azimuth {a:g} must be in 0..360 and minimum elevation "
                f"{e:g} in -5..90 deg"
            )
        az.append(a)
        el.append(e)
    if len(az) < 2:
        raise StationError(
            f"horizon mask {p.name} has {len(az)} point(s); give at least 2 rows of "
            "azimuth_deg,min_elevation_deg"
        )
    order = np.argsort(az)
    az_sorted = np.asarray(az)[order]
    if np.any(np.diff(az_sorted) == 0.0):
        raise StationError(f"horizon mask {p.name} repeats an azimuth; give each azimuth once")
    return HorizonMask(tuple(az_sorted.tolist()), tuple(np.asarray(el)[order].tolist()))
