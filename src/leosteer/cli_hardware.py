"""Command-line commands for real rotators; the lead registers them with `register(app)`.

A thin layer: every option maps onto `leosteer.drivers.emulator.EmulatorConfig`; errors are
LeosteerError, printed as one line by the main command line.
"""

from __future__ import annotations

from typing import Annotated, cast

import typer

from .drivers import emulator as emu
from .drivers.rot2prog import PULSES_PER_DEGREE, VARIANTS, Variant
from .errors import LeosteerError


def emulate(
    pty: Annotated[
        bool,
        typer.Option(
            "--pty",
            help="Serve on a new pseudo-terminal; its path is printed first as `pty: /dev/pts/N`.",
        ),
    ] = False,
    tcp: Annotated[
        int | None, typer.Option("--tcp", metavar="PORT", help="Serve on TCP (0: any free port).")
    ] = None,
    bind: Annotated[str, typer.Option(help="TCP address to listen on.")] = "127.0.0.1",
    rotator: Annotated[str, typer.Option(help="Preset name or TOML file.")] = "spid-ras",
    time_scale: Annotated[float, typer.Option(help="Simulated seconds per wall second.")] = 1.0,
    variant: Annotated[str, typer.Option(help="rot2prog, md01 or rot1prog.")] = "rot2prog",
    start_position: Annotated[
        str | None,
        typer.Option(metavar="AZ,EL", help="Start joint angles (default: the park position)."),
    ] = None,
    pulses_per_degree: Annotated[
        int | None, typer.Option(help="Controller PH/PV (default: from the rotator's resolution).")
    ] = None,
    azimuth_mode: Annotated[
        str, typer.Option(help="shortest (a real SPID) or absolute.")
    ] = "shortest",
    stall_after: Annotated[
        float | None,
        typer.Option(metavar="S", help="Fault: the axes stop after S simulated seconds."),
    ] = None,
    garbage: Annotated[bool, typer.Option(help="Fault: answer junk bytes.")] = False,
    debug_lines: Annotated[bool, typer.Option(help="MD-01 firmware debug lines.")] = False,
    verbose: Annotated[bool, typer.Option(help="Log each command to stderr.")] = False,
) -> None:
    """Emulate a SPID Rot2Prog/MD-01 controller and its rotator until SIGTERM or Ctrl-C."""
    if variant not in VARIANTS:
        raise LeosteerError(f"--variant {variant!r} is unknown; use one of {', '.join(VARIANTS)}")
    if pulses_per_degree is not None and pulses_per_degree not in PULSES_PER_DEGREE:
        raise LeosteerError(
            f"--pulses-per-degree {pulses_per_degree} is not one of "
            f"{', '.join(map(str, PULSES_PER_DEGREE))}"
        )
    if azimuth_mode not in ("shortest", "absolute"):
        raise LeosteerError(f"--azimuth-mode {azimuth_mode!r} is unknown; use shortest or absolute")
    start = emu.parse_position(start_position) if start_position else (None, None)
    emu.run_emulator(
        emu.EmulatorConfig(
            rotator=rotator,
            variant=cast(Variant, variant),
            pty=pty,
            tcp_port=tcp,
            bind=bind,
            time_scale=time_scale,
            start_az_deg=start[0],
            start_el_deg=start[1],
            pulses_per_degree=pulses_per_degree,
            azimuth_mode=cast(emu.AzimuthMode, azimuth_mode),
            stall_after_s=stall_after,
            faults=emu.Faults(garbage=garbage, debug_lines=debug_lines),
            verbose=verbose,
        )
    )


def register(app: typer.Typer) -> None:
    app.command("emulate")(emulate)
