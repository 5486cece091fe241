"""Command-line options shared by several commands (typer reads them from the annotations).

One module so that `plan`, `simulate`, `track` and the rest spell, type and explain an option
the same way; it imports no command module, so any of them can import it.
"""

from __future__ import annotations

from typing import Annotated

import typer

Sat = Annotated[str | None, typer.Option("--satellite", "-s", help="Name or NORAD id.")]
Tle = Annotated[str | None, typer.Option(help="TLE/OMM file (default: the bundled sample).")]
Celestrak = Annotated[str | None, typer.Option(help="Download a CelesTrak GP GROUP or NORAD id.")]
CacheDir = Annotated[str | None, typer.Option(help="CelesTrak cache folder.")]
CelestrakUrl = Annotated[str | None, typer.Option(hidden=True)]
StationOpt = Annotated[str | None, typer.Option(help="LAT,LON[,ALT_M] (deg, deg, m).")]
Start = Annotated[str | None, typer.Option(help="ISO 8601; no offset means UTC.")]
End = Annotated[str | None, typer.Option(help="ISO 8601; no offset means UTC.")]
Duration = Annotated[float | None, typer.Option("--duration", help="Window length, hours.")]
MinEl = Annotated[float | None, typer.Option("--min-elevation", help="Degrees.")]
Horizon = Annotated[str | None, typer.Option(help="CSV of azimuth_deg,min_elevation_deg.")]
Fmt = Annotated[str, typer.Option("--format", help="table, json or csv.")]
Output = Annotated[str | None, typer.Option("-o", "--output", help="Write to FILE.")]
Config = Annotated[str | None, typer.Option(help="Station file (TOML).")]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")]
RotatorOpt = Annotated[str | None, typer.Option(help="Preset name or FILE.toml.")]
AzRate = Annotated[float | None, typer.Option(help="deg/s.")]
ElRate = Annotated[float | None, typer.Option(help="deg/s.")]
AzRange = Annotated[str | None, typer.Option(help="MIN:MAX deg.")]
ElRange = Annotated[str | None, typer.Option(help="MIN:MAX deg.")]
Resolution = Annotated[float | None, typer.Option(help="Command resolution, deg.")]
Cycle = Annotated[float | None, typer.Option(help="Controller cycle, s.")]
Tolerance = Annotated[float | None, typer.Option(help="Deg moved before a new command.")]
MotionOpt = Annotated[str | None, typer.Option("--motion", help="simultaneous or sequential.")]
Accel = Annotated[float | None, typer.Option(help="deg/s^2 on both axes.")]
Beam = Annotated[float | None, typer.Option("--beamwidth", help="Half-power beamwidth, deg.")]
StartPos = Annotated[str | None, typer.Option(help="AZ,EL or park (default: at AOS).")]
CriterionOpt = Annotated[str, typer.Option("--criterion", help="angle or per-axis.")]
Grid = Annotated[float, typer.Option("--grid", help="optimal: grid resolution, deg.")]
SampleRate = Annotated[float, typer.Option("--sample-rate", help="Hz.")]
