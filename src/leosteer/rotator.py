"""Rotator capabilities: one frozen object shared by the simulator, planner, drivers and emulator.

Angles are the rotator's own axis angles: azimuth may run past 360 (overlap) or below 0, and
elevation past 90 (a "flip" over the zenith) where the mechanics allow it.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from .errors import RotatorError

Motion = Literal["simultaneous", "sequential"]
MOTIONS: tuple[str, ...] = ("simultaneous", "sequential")


@dataclass(frozen=True)
class RotatorCaps:
    name: str
    az_min_deg: float
    az_max_deg: float
    el_min_deg: float
    el_max_deg: float
    az_rate_deg_s: float
    el_rate_deg_s: float
    az_accel_deg_s2: float | None = None  # None: the rate is reached at once
    el_accel_deg_s2: float | None = None
    resolution_deg: float = 1.0
    motion: Motion = "simultaneous"
    cycle_s: float = 1.0  # how often the controller is sent a new command
    tolerance_deg: float = 0.0  # a new command only when the target moved more than this
    park_az_deg: float = 0.0
    park_el_deg: float = 0.0
    source: str = ""  # where the figures come from

    def __post_init__(self) -> None:
        _check_range("azimuth", "--az-range", self.az_min_deg, self.az_max_deg, -360.0, 720.0)
        _check_range("elevation", "--el-range", self.el_min_deg, self.el_max_deg, -90.0, 270.0)
        for label, flag, value in (
            ("azimuth rate", "--az-rate", self.az_rate_deg_s),
            ("elevation rate", "--el-rate", self.el_rate_deg_s),
            ("resolution", "--resolution", self.resolution_deg),
            ("controller cycle", "--cycle", self.cycle_s),
        ):
            _check_positive(label, flag, value)
        for axis, accel in (("azimuth", self.az_accel_deg_s2), ("elevation", self.el_accel_deg_s2)):
            if accel is not None:
                _check_positive(f"{axis} acceleration", "--accel", accel)
        if not (math.isfinite(self.tolerance_deg) and self.tolerance_deg >= 0.0):
            raise RotatorError(
                f"tolerance {self.tolerance_deg} deg is not allowed; it must be 0 or more degrees; "
                "fix --tolerance"
            )
        if self.motion not in MOTIONS:
            raise RotatorError(
                f"motion {self.motion!r} is unknown; use one of: {', '.join(MOTIONS)} (--motion)"
            )

    @property
    def az_span_deg(self) -> float:
        return self.az_max_deg - self.az_min_deg

    @property
    def can_flip(self) -> bool:
        """A flip needs the elevation axis to reach over the zenith down to the far horizon."""
        return self.el_max_deg >= 180.0 and self.el_min_deg <= 0.0

    def replace(self, **changes: Any) -> RotatorCaps:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _check_range(label: str, flag: str, lo: float, hi: float, lim_lo: float, lim_hi: float) -> None:
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
        raise RotatorError(
            f"{label} range {lo:g}:{hi:g} is inverted or empty; give MIN:MAX with MIN < MAX, "
            f"e.g. {flag} -180:540"
        )
    if lo < lim_lo or hi > lim_hi:
        raise RotatorError(
            f"{label} range {lo:g}:{hi:g} is outside {lim_lo:g}..{lim_hi:g} deg; fix {flag}"
        )


def _check_positive(label: str, flag: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise RotatorError(f"{label} {value!r} must be a positive number; fix {flag}")


# Presets. Rates are angular speeds derived from the manufacturers' rotation times.
PRESETS: dict[str, RotatorCaps] = {
    "spid-ras": RotatorCaps(
        name="spid-ras",
        # SPID RAS datasheet: azimuth 360 deg in about 80 s and elevation 180 deg in about 40 s
        # (about 4.5 deg/s each); azimuth 360 +/- 180 (Hamlib model 901 limits az -180..540);
        # Rot2Prog resolution 1, 0.5 or 0.25 deg (1 deg is the factory setting).
        az_min_deg=-180.0, az_max_deg=540.0, el_min_deg=0.0, el_max_deg=180.0,
        az_rate_deg_s=4.5, el_rate_deg_s=4.5, resolution_deg=1.0,
        park_az_deg=0.0, park_el_deg=90.0,
        source="SPID RAS datasheet (360 deg/80 s az, 180 deg/40 s el); Hamlib model 901 limits",
    ),
    "hamlib-dummy": RotatorCaps(
        name="hamlib-dummy",
        # Hamlib's dummy rotator (rotctld -m 1) simulates 6 deg/s on each axis; its limits are
        # az -180..450 and el 0..90 (rotators/dummy/dummy.c).
        az_min_deg=-180.0, az_max_deg=450.0, el_min_deg=0.0, el_max_deg=90.0,
        az_rate_deg_s=6.0, el_rate_deg_s=6.0, resolution_deg=0.1,
        source="Hamlib dummy rotator (model 1): fixed 6 deg/s, az -180..450, el 0..90",
    ),
    "yaesu-g5500": RotatorCaps(
        name="yaesu-g5500",
        # Yaesu G-5500 specification, 50 Hz mains: azimuth 360 deg in about 70 s, elevation
        # 180 deg in about 81 s; azimuth 0..450 deg, elevation 0..180 deg.
        az_min_deg=0.0, az_max_deg=450.0, el_min_deg=0.0, el_max_deg=180.0,
        az_rate_deg_s=360.0 / 70.0, el_rate_deg_s=180.0 / 81.0, resolution_deg=1.0,
        source="Yaesu G-5500 specification (50 Hz): 360 deg/70 s az, 180 deg/81 s el",
    ),
    "yaesu-g5500-60hz": RotatorCaps(
        name="yaesu-g5500-60hz",
        # Yaesu G-5500 specification, 60 Hz mains: azimuth 360 deg in about 58 s, elevation
        # 180 deg in about 67 s.
        az_min_deg=0.0, az_max_deg=450.0, el_min_deg=0.0, el_max_deg=180.0,
        az_rate_deg_s=360.0 / 58.0, el_rate_deg_s=180.0 / 67.0, resolution_deg=1.0,
        source="Yaesu G-5500 specification (60 Hz): 360 deg/58 s az, 180 deg/67 s el",
    ),
    "yaesu-g5500dc": RotatorCaps(
        name="yaesu-g5500dc",
        # Yaesu G-5500DC specification: azimuth 360 deg in about 58 s, elevation 180 deg in
        # about 67 s (DC motors, independent of mains frequency); 0..450 / 0..180 deg.
        az_min_deg=0.0, az_max_deg=450.0, el_min_deg=0.0, el_max_deg=180.0,
        az_rate_deg_s=360.0 / 58.0, el_rate_deg_s=180.0 / 67.0, resolution_deg=1.0,
        source="Yaesu G-5500DC specification: 360 deg/58 s az, 180 deg/67 s el",
    ),
    "yaesu-g5400b": RotatorCaps(
        name="yaesu-g5400b",
        # Yaesu G-5400B (the G-5500's predecessor): azimuth 360 deg in about 58 s (60 Hz),
        # elevation 180 deg in about 67 s; azimuth 0..450, elevation 0..180.
        az_min_deg=0.0, az_max_deg=450.0, el_min_deg=0.0, el_max_deg=180.0,
        az_rate_deg_s=360.0 / 58.0, el_rate_deg_s=180.0 / 67.0, resolution_deg=1.0,
        source="Yaesu G-5400B specification (60 Hz): 360 deg/58 s az, 180 deg/67 s el",
    ),
}


def preset(name: str) -> RotatorCaps:
    try:
        return PRESETS[name]
    except KeyError:
        raise RotatorError(
            f"rotator preset {name!r} is unknown; presets: {', '.join(PRESETS)} "
            "(or give a TOML file, see `leosteer rotators`)"
        ) from None


_TOML_KEYS = {f.name for f in dataclasses.fields(RotatorCaps)}


def caps_from_mapping(data: dict[str, Any], origin: str) -> RotatorCaps:
    """A rotator from a TOML table; `base = "spid-ras"` starts from a preset."""
    data = dict(data)
    base_name = data.pop("base", None)
    unknown = sorted(set(data) - _TOML_KEYS)
    if unknown:
        raise RotatorError(
            f"{origin}: unknown rotator key(s) {', '.join(unknown)}; "
            f"known keys: base, {', '.join(sorted(_TOML_KEYS))}"
        )
    if base_name is not None:
        return preset(str(base_name)).replace(**data)
    missing = {"az_min_deg", "az_max_deg", "el_min_deg", "el_max_deg", "az_rate_deg_s",
               "el_rate_deg_s"} - set(data)
    if missing:
        raise RotatorError(
            f"{origin}: missing rotator key(s) {', '.join(sorted(missing))}; "
            "give them or start from a preset with base = \"spid-ras\""
        )
    data.setdefault("name", origin)
    try:
        return RotatorCaps(**data)
    except TypeError as exc:
        raise RotatorError(f"{origin}: {exc}") from None


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a malformed one raises RotatorError naming the file, line and problem."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RotatorError(f"file {str(p)!r} does not exist; check the path") from None
    except (UnicodeDecodeError, IsADirectoryError):
        raise RotatorError(f"file {str(p)!r} is not a UTF-8 TOML text file") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RotatorError(f"{p}: malformed TOML: {exc}; fix that line") from None


def load_rotator(spec: str) -> RotatorCaps:
    """A preset name or a TOML file (with the keys at the top level or under [rotator])."""
    if spec.endswith(".toml") or Path(spec).is_file():
        data = load_toml(spec)
        table = data.get("rotator", data)
        return caps_from_mapping(table, Path(spec).name)
    return preset(spec)


def parse_range(text: str, flag: str) -> tuple[float, float]:
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        return float(parts[0]), float(parts[1])
    except ValueError:
        raise RotatorError(f"{flag} {text!r} is not MIN:MAX in degrees, e.g. {flag} 0:450") from None
