"""Command-line commands for real rotators: `emulate`, `track` and `compare`.

A thin layer: `emulate` maps onto `leosteer.drivers.emulator.EmulatorConfig`; `track` plans one
pass as `plan` does and hands its commands to `leosteer.drivers.tracker.Tracker`; `compare`
reads a record and hands it to `leosteer.verify`. Bad input is LeosteerError (one line, exit 2);
a track that ends badly (stall, lost link, error) prints one line and exits 1, Ctrl-C/SIGTERM 130.

The option types shared with `plan` come from `leosteer.cli_options`.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Annotated, Any, cast

import numpy as np
import typer

from . import __version__, kinematics
from . import cli_common as cc
from .cli_options import (
    Accel,
    AzRange,
    AzRate,
    Beam,
    CacheDir,
    Celestrak,
    Config,
    CriterionOpt,
    Cycle,
    Duration,
    ElRange,
    ElRate,
    End,
    Grid,
    Horizon,
    MinEl,
    MotionOpt,
    Output,
    Resolution,
    RotatorOpt,
    Sat,
    Start,
    StationOpt,
    Tle,
    Tolerance,
)
from .drivers import emulator as emu
from .drivers.base import RotatorDriver
from .drivers.rot2prog import DEFAULT_BAUD, PULSES_PER_DEGREE, VARIANTS, Variant
from .drivers.tracker import RECORD_PREFIX, Tracker, TrackerOptions, TrackResult
from .elements import Satellite
from .errors import LeosteerError
from .passes import Pass, find_passes
from .rotator import RotatorCaps, caps_from_mapping
from .simulate import PassSimulator, Scenario, Simulation, recommend
from .station import HorizonMask, Station
from .strategies import parse_strategies
from .timescale import format_utc, format_utc_ms, parse_time_utc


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



EXIT_FAILED = 1  # the pass did not complete: stall, lost link, error (a compare that differs)
EXIT_INTERRUPTED = 130  # Ctrl-C or SIGTERM, as a shell reports SIGINT
PREPOSITION_MARGIN_S = 30.0  # a live pass: start this long before the slowest pre-position


@dataclass
class TrackJob:
    """One pass, planned and ready to execute."""

    satellite: Satellite
    station: Station
    scenario: Scenario
    pass_: Pass
    pass_number: int
    sim: Simulation
    requested: str

    @property
    def caps(self) -> RotatorCaps:
        return self.scenario.caps

    def schedule(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The commands the controller can be sent: the simulation's, quantised the same way."""
        plan, caps = self.sim.plan, self.caps
        return (
            np.asarray(plan.cmd_t_s, dtype=np.float64),
            kinematics.quantise(
                plan.cmd_az_deg, caps.resolution_deg, caps.az_min_deg, caps.az_max_deg
            ),
            kinematics.quantise(
                plan.cmd_el_deg, caps.resolution_deg, caps.el_min_deg, caps.el_max_deg
            ),
        )

    def target(self, t_s: float) -> tuple[float, float]:
        from .lookangles import look_angles

        la = look_angles(self.satellite.satrec, self.station, np.array([t_s]))
        return float(la.az_deg[0]), float(la.el_deg[0])


def choose_pass(found: list[Pass], number: int | None, after_s: float) -> tuple[int, Pass]:
    """Pass `number` (1 = first of the window), or the first that has not ended by after_s."""
    if number is not None:
        if not (1 <= number <= len(found)):
            raise LeosteerError(
                f"pass {number} does not exist; this window has {len(found)} "
                f"passes (1..{len(found)}); fix --pass"
            )
        return number, found[number - 1]
    for i, p in enumerate(found, start=1):
        if p.los_s > after_s:
            return i, p
    raise LeosteerError(
        f"no pass in the window ends after {format_utc(after_s)}; widen the "
        "window (--start/--end) or choose one with --pass N"
    )


def plan_job(
    sat: Satellite,
    station: Station,
    scenario: Scenario,
    found: list[Pass],
    number: int | None,
    after_s: float,
    strategy: str,
) -> TrackJob:
    index, pass_ = choose_pass(found, number, after_s)
    names = parse_strategies(strategy)
    if strategy.strip() != "auto" and len(names) != 1:
        raise LeosteerError(
            f"--strategy {strategy!r}: give one of normal, flip, lead, optimal "
            "or auto (track runs one strategy)"
        )
    simulator = PassSimulator(sat, station, scenario, pass_)
    sims = {n: simulator.simulate(n) for n in names}
    best = recommend(sims)
    if best is None:
        raise LeosteerError(
            f"no feasible strategy for pass {index} within the rotator's limits "
            f"({'; '.join(s.plan.note for s in sims.values() if s.plan.note)}); "
            "nothing was sent. Choose another pass or rotator"
        )
    return TrackJob(sat, station, scenario, pass_, index, sims[best], strategy)


def record_metadata(job: TrackJob, link: str, time_scale: float, start_now: bool) -> dict[str, Any]:
    """Everything `compare` needs to rebuild the same simulation from the record alone."""
    sat, st, sc = job.satellite, job.station, job.scenario
    line1, line2 = sat.line1, sat.line2
    if line1 is None or line2 is None:  # read from OMM: sgp4 writes the same elements as a TLE
        from sgp4.exporter import export_tle

        line1, line2 = export_tle(sat.satrec)
    horizon = None if st.horizon is None else [list(st.horizon.az_deg), list(st.horizon.min_el_deg)]
    started_s = time.time()
    return {
        "leosteer": __version__,
        "satellite": {"name": sat.name, "norad_id": sat.norad_id, "line1": line1, "line2": line2},
        "station": {**st.to_dict(), "min_elevation_deg": st.min_elevation_deg, "horizon": horizon},
        "rotator": sc.caps.to_dict(),
        "beamwidth_deg": sc.beamwidth_deg,
        "criterion": sc.criterion,
        "optimal_grid_deg": sc.optimal_grid_deg,
        "sample_rate_hz": sc.sample_rate_hz,
        "strategy": job.sim.strategy,
        "strategy_requested": job.requested,
        "pass_number": job.pass_number,
        "pass": asdict(job.pass_),
        "aos_utc": format_utc(job.pass_.aos_s),
        "los_utc": format_utc(job.pass_.los_s),
        "simulated_outage_s": job.sim.metrics.outage_s,
        "link": link,
        "time_scale": time_scale,
        "start_now": start_now,
        "started_utc": format_utc_ms(started_s),
        # Record times are the pass's own; with --start-now it ran this much later (wall s).
        "time_shift_s": round(started_s - job.pass_.aos_s, 3) if start_now else 0.0,
    }


def _parse_host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise LeosteerError(f"--rotctld {text!r} is not HOST:PORT; e.g. --rotctld 127.0.0.1:4533")
    return host, int(port)


def driver_factory(
    caps: RotatorCaps, device: str | None, variant: str, baud: int | None, rotctld: str | None
) -> tuple[Callable[[], RotatorDriver], str]:
    """A function that opens the rotator (called again to reconnect), and its description."""
    if bool(device) == bool(rotctld):
        raise LeosteerError(
            "give either --device PORT (SPID Rot2Prog/MD-01, e.g. /dev/ttyUSB0) "
            "or --rotctld HOST:PORT (any Hamlib rotator), or use --dry-run"
        )
    if rotctld:
        host, port = _parse_host_port(rotctld)
        from .drivers.rotctld import RotctldDriver

        return (lambda: RotctldDriver(caps, host, port)), f"rotctld {host}:{port}"
    if variant not in TRACK_VARIANTS:
        raise LeosteerError(f"--variant {variant!r} is unknown; use {' or '.join(TRACK_VARIANTS)}")
    rate = baud or DEFAULT_BAUD[variant]
    from .drivers.rot2prog import Rot2ProgDriver

    def open_port() -> RotatorDriver:
        return Rot2ProgDriver.open(str(device), caps, variant=cast(Variant, variant), baudrate=rate)

    return open_port, f"{device} {variant} {rate} baud"


TRACK_VARIANTS = ("rot2prog", "md01")  # Rot1Prog has no elevation axis to track with


def print_schedule(job: TrackJob, out: Any = None) -> int:
    """--dry-run: the commands a tracker would send, one line each; returns how many."""
    out = out or sys.stdout
    t_s, az, el = job.schedule()
    out.write(
        f"# pass {job.pass_number} of {job.satellite.name}: {format_utc(job.pass_.aos_s)}"
        f"..{format_utc(job.pass_.los_s)}, strategy {job.sim.strategy}; joint angles, deg\n"
    )
    out.write(f"pre-position {az[0]:g} {el[0]:g} (in steps under 180 deg of azimuth)\n")
    sent = 0
    for k in range(t_s.size):
        if k == 0 or (az[k], el[k]) != (az[k - 1], el[k - 1]):
            out.write(f"{format_utc_ms(t_s[k])} P {az[k]:g} {el[k]:g}\n")
            sent += 1
    out.write("stop\n")
    return sent


def _wait_for_pass(t_start_s: float, quiet: bool) -> None:
    """A live pass far ahead: idle (the rotator untouched) until shortly before it."""
    delay_s = t_start_s - time.time()
    if delay_s <= 0.0:
        return
    if not quiet:
        cc.err_console.print(
            f"waiting until {format_utc(t_start_s)} to pre-position "
            f"({delay_s / 60.0:.0f} min; Ctrl-C to give up)"
        )
    while (left := t_start_s - time.time()) > 0.0:
        time.sleep(min(left, 1.0))


def _live_schedule(job: TrackJob) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A pass already under way starts at the command in force now, not back at AOS."""
    t_s, az, el = job.schedule()
    now = time.time()
    if now >= t_s[-1]:
        raise LeosteerError(
            f"pass {job.pass_number} ended at {format_utc(job.pass_.los_s)}; "
            "choose a later one with --pass N, or replay it with --start-now"
        )
    k = max(int(np.searchsorted(t_s, now, side="right")) - 1, 0)
    if k > 0:
        cc.warn(
            f"pass {job.pass_number} is under way; tracking from {format_utc(t_s[k])} (its "
            "record cannot be compared from AOS)"
        )
    return t_s[k:], az[k:], el[k:]


def _preposition_lead_s(job: TrackJob) -> float:
    caps = job.caps
    return (
        max(
            (caps.az_max_deg - caps.az_min_deg) / caps.az_rate_deg_s,
            (caps.el_max_deg - caps.el_min_deg) / caps.el_rate_deg_s,
        )
        + PREPOSITION_MARGIN_S
    )


def _park(
    open_driver: Callable[[], RotatorDriver], driver: RotatorDriver, time_scale: float
) -> TrackResult:
    """Park through the tracker: the same limit checks and steps under half a turn."""
    caps = driver.caps
    parker = Tracker(
        driver,
        np.array([0.0]),
        np.array([caps.park_az_deg]),
        np.array([caps.park_el_deg]),
        TrackerOptions(time_scale=time_scale),
        reconnect=open_driver,
    )
    return parker.run()


def _report_end(result: TrackResult, record: str | None) -> int:
    kept = f"; the record so far is in {record}" if record else ""
    if result.reason == "end":
        return 0
    if result.reason == "signal":
        cc.err_console.print(f"interrupted: the rotator was stopped{kept}")
        return EXIT_INTERRUPTED
    stopped = (
        "the rotator was stopped"
        if result.stopped
        else "the stop was not acknowledged; the controller halts at its last command"
    )
    cc.err_console.print(
        f"error: {result.message}; {stopped}{kept}",
        soft_wrap=True,
        highlight=False,
        markup=False,
    )
    return EXIT_FAILED


def track(
    satellite: Sat = None,
    tle: Tle = None,
    celestrak: Celestrak = None,
    cache_dir: CacheDir = None,
    station: StationOpt = None,
    start: Start = None,
    end: End = None,
    duration: Duration = None,
    min_elevation: MinEl = None,
    horizon: Horizon = None,
    rotator: RotatorOpt = None,
    az_rate: AzRate = None,
    el_rate: ElRate = None,
    az_range: AzRange = None,
    el_range: ElRange = None,
    resolution: Resolution = None,
    cycle: Cycle = None,
    tolerance: Tolerance = None,
    motion: MotionOpt = None,
    accel: Accel = None,
    beamwidth: Beam = None,
    criterion: CriterionOpt = "angle",
    grid: Grid = 1.0,
    strategy: Annotated[
        str, typer.Option(help="normal, flip, lead, optimal, or auto (the recommended one).")
    ] = "auto",
    pass_number: Annotated[
        int | None,
        typer.Option(
            "--pass", help="Pass number in the window (default: the next that has not ended)."
        ),
    ] = None,
    device: Annotated[
        str | None,
        typer.Option(help="SPID controller port, e.g. /dev/ttyUSB0 (Rot2Prog/MD-01 protocol)."),
    ] = None,
    variant: Annotated[str, typer.Option(help="rot2prog or md01.")] = "rot2prog",
    baud: Annotated[int | None, typer.Option(help="Serial speed (Rot2Prog: 600).")] = None,
    rotctld: Annotated[
        str | None, typer.Option(metavar="HOST:PORT", help="Hamlib rotctld, e.g. 127.0.0.1:4533.")
    ] = None,
    record: Annotated[
        str | None,
        typer.Option(metavar="FILE.csv", help="Record what the rotator did (kept if interrupted)."),
    ] = None,
    time_scale: Annotated[
        float,
        typer.Option(help="With --start-now: run N times faster (an emulator at the same scale)."),
    ] = 1.0,
    start_now: Annotated[
        bool, typer.Option(help="Replay the pass now instead of at its own time (tests, demos).")
    ] = False,
    dry_run: Annotated[bool, typer.Option(help="Print the commands; touch no port.")] = False,
    park: Annotated[bool, typer.Option(help="Park the rotator after the pass.")] = False,
    config: Config = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Fewer messages.")] = False,
) -> None:
    """Track one pass on a real (or emulated) rotator, recording what it did."""
    if not (math.isfinite(time_scale) and time_scale > 0.0):
        raise LeosteerError(f"--time-scale {time_scale!r} must be a positive number")
    if time_scale != 1.0 and not start_now:
        raise LeosteerError("--time-scale needs --start-now: a live pass runs on the real clock")
    cfg = cc.read_config(config)
    catalog = cc.load_satellites(tle, celestrak, cache_dir)
    sat = cc.select(catalog, satellite)
    st = cc.station_from(station, min_elevation, horizon, cfg)
    opts = cc.RotatorOptions(
        rotator, az_rate, el_rate, az_range, el_range, resolution, cycle, tolerance, motion, accel
    )
    scenario = cc.scenario_from(opts, cfg, beamwidth, 1.0, None, criterion, grid)
    start_s, end_s = cc.window_from(start, end, duration, catalog)
    cc.epoch_notice(sat, start_s, end_s)
    found = find_passes(sat, st, start_s, end_s)
    job = plan_job(
        sat, st, scenario, found, pass_number, start_s if start_now else time.time(), strategy
    )
    if dry_run:
        n = print_schedule(job)
        cc.err_console.print(f"dry run: {n} commands, nothing sent")
        return
    open_driver, link = driver_factory(scenario.caps, device, variant, baud, rotctld)
    if start_now:
        t_s, az, el = job.schedule()
    else:
        t_s, az, el = _live_schedule(job)
        _wait_for_pass(t_s[0] - _preposition_lead_s(job), quiet)
    options = TrackerOptions(
        time_scale=time_scale,
        follow_clock=not start_now,
        csv_path=Path(record) if record else None,
        record_metadata=record_metadata(job, link, time_scale, start_now),
    )
    if not quiet:
        cc.err_console.print(
            f"tracking pass {job.pass_number} of {sat.name} "
            f"({format_utc(job.pass_.aos_s)}..{format_utc(job.pass_.los_s)}), "
            f"strategy {job.sim.strategy}, on {link}"
        )
    driver = open_driver()
    tracker = None
    try:
        tracker = Tracker(driver, t_s, az, el, options, reconnect=open_driver, target=job.target)
        result = tracker.run()
        if result.reason == "end" and park:
            parked = _park(open_driver, tracker.driver or driver, time_scale)
            if parked.reason != "end":
                result = parked
    finally:
        with contextlib.suppress(OSError, LeosteerError):
            (tracker.driver if tracker and tracker.driver else driver).close()
    code = _report_end(result, record)
    if code == 0 and not quiet:
        follow = f"; check it with: leosteer compare {record}" if record else ""
        cc.err_console.print(
            f"pass {job.pass_number} tracked: {result.commands_sent} commands{follow}",
            soft_wrap=True,
            highlight=False,
            markup=False,
        )
    if code:
        raise typer.Exit(code)


# --- compare --------------------------------------------------------------------------------


def read_record(path: str) -> tuple[dict[str, Any], Any]:
    """The record's metadata line and its tracking reads as a `verify.Recording`."""
    from .verify import Recording

    try:
        text = Path(path).read_text(encoding="utf-8")
    except (FileNotFoundError, IsADirectoryError):
        raise LeosteerError(
            f"record {path!r} does not exist; give the file that "
            "`leosteer track --record FILE.csv` wrote"
        ) from None
    first, _, body = text.partition("\n")
    if not first.startswith(RECORD_PREFIX):
        raise LeosteerError(
            f"{path} does not start with {RECORD_PREFIX.strip()!r}; it is not a "
            "record written by `leosteer track --record`"
        )
    try:
        meta = json.loads(first[len(RECORD_PREFIX) :])
    except json.JSONDecodeError as exc:
        raise LeosteerError(f"{path}: its metadata line is not valid JSON ({exc})") from None
    cols: dict[str, list[float]] = {k: [] for k in ("t", "az", "el", "caz", "cel")}
    for lineno, row in enumerate(csv.DictReader(io.StringIO(body)), start=3):
        if row.get("event") != "track" or not row.get("antenna_az_deg"):
            continue
        try:
            cols["t"].append(parse_time_utc(row["time_utc"], f"{path} line {lineno} time"))
            for key, name in (
                ("az", "antenna_az_deg"),
                ("el", "antenna_el_deg"),
                ("caz", "cmd_az_deg"),
                ("cel", "cmd_el_deg"),
            ):
                cols[key].append(float(row[name]))
        except (KeyError, TypeError, ValueError):
            raise LeosteerError(f"{path} line {lineno}: {row!r} is not a record row") from None
    arr = {k: np.asarray(v, dtype=np.float64) for k, v in cols.items()}
    return meta, Recording(arr["t"], arr["az"], arr["el"], arr["caz"], arr["cel"])


def rebuild_simulation(
    meta: dict[str, Any], strategy: str | None = None
) -> tuple[Simulation, Scenario, Satellite]:
    """The simulation of the recorded pass and strategy, from the record's metadata alone."""
    from .elements import parse_tle

    try:
        s = meta["satellite"]
        sat = parse_tle(f"{s['name']}\n{s['line1']}\n{s['line2']}\n", "the record")[0]
        stn = meta["station"]
        mask = stn.get("horizon")
        st = Station(
            float(stn["latitude_deg"]),
            float(stn["longitude_deg"]),
            float(stn["altitude_m"]),
            float(stn.get("min_elevation_deg", 0.0)),
            HorizonMask(tuple(mask[0]), tuple(mask[1])) if mask else None,
        )
        caps = caps_from_mapping(meta["rotator"], "the record's rotator")
        scenario = Scenario(
            caps,
            float(meta["beamwidth_deg"]),
            float(meta.get("sample_rate_hz", 1.0)),
            None,
            meta.get("criterion", "angle"),
            float(meta.get("optimal_grid_deg", 1.0)),
        )
        pass_ = Pass(**meta["pass"])
        name = strategy or str(meta["strategy"])
    except (KeyError, TypeError, IndexError, ValueError) as exc:
        raise LeosteerError(
            f"the record's metadata is incomplete ({exc!r}); re-record the pass "
            "with this version of leosteer"
        ) from None
    parse_strategies(name)
    return PassSimulator(sat, st, scenario, pass_).simulate(name), scenario, sat


def _compare_table(doc: dict[str, Any], title: str) -> str:
    from rich import box
    from rich.console import Console
    from rich.table import Table

    c = doc["comparison"]
    table = Table(title=title, title_justify="left", box=box.SIMPLE_HEAD)
    for col, justify in (
        ("", "left"),
        ("recorded", "right"),
        ("simulated", "right"),
        ("max diff", "right"),
        ("rms diff", "right"),
        ("tolerance", "right"),
    ):
        table.add_column(col, justify=justify)  # type: ignore[arg-type]
    table.add_row(
        "lost s (recorded span)",
        f"{c['recorded_lost_s']:.0f}",
        f"{c['simulated_lost_s']:.0f}",
        f"{abs(c['recorded_lost_s'] - c['simulated_lost_s']):.0f}",
        "",
        f"{c['lost_tolerance_s']:g}",
    )
    table.add_row(
        "azimuth deg",
        "",
        "",
        f"{c['max_diff_az_deg']:.2f}",
        f"{c['rms_diff_az_deg']:.2f}",
        f"{c['tolerance_az_deg']:.2f}",
    )
    table.add_row(
        "elevation deg",
        "",
        "",
        f"{c['max_diff_el_deg']:.2f}",
        f"{c['rms_diff_el_deg']:.2f}",
        f"{c['tolerance_el_deg']:.2f}",
    )
    table.add_row(
        "pointing deg",
        "",
        "",
        f"{c['max_angle_diff_deg']:.2f}",
        f"{c['rms_angle_diff_deg']:.2f}",
        "",
    )
    buf = io.StringIO()
    console = Console(file=buf, width=100, highlight=False)
    console.print(table)
    verdict = "agrees with the simulation" if c["agrees"] else "DIFFERS from the simulation"
    why = [
        w
        for w, ok in (
            ("positions", c["positions_agree"]),
            ("lost seconds", c["lost_agrees"]),
            ("commands", c["command_mismatches"] == 0),
        )
        if not ok
    ]
    lines = [line.rstrip() for line in buf.getvalue().splitlines()]
    lines.append(
        f"  {c['reads']} reads over {c['span_s']:.0f} s; whole pass simulated lost "
        f"{c['simulated_pass_lost_s']:.0f} s; commands not in the plan: "
        f"{c['command_mismatches']}"
    )
    lines.append(f"  verdict: the rotator {verdict}" + (f" ({', '.join(why)})" if why else ""))
    return "\n".join(lines) + "\n"


def comparison_figure(comp: Any, sim: Simulation, title: str) -> Any:
    """Recorded and simulated axis angles against time, and the off-boresight angle of both."""
    from .plots import new_figure, target_in_axis_angles

    fig = new_figure((9.0, 7.2))
    ax_az, ax_el, ax_err = fig.subplots(3, 1, sharex=True)
    t0 = sim.t_s[0]
    tgt_az, tgt_el = target_in_axis_angles(sim)
    for ax, tgt, simulated, rec, label in (
        (ax_az, tgt_az, sim.antenna_az_deg, comp.recorded_az_deg, "azimuth axis, deg"),
        (ax_el, tgt_el, sim.antenna_el_deg, comp.recorded_el_deg, "elevation axis, deg"),
    ):
        ax.plot(sim.t_s - t0, tgt, color="0.6", lw=1.0, label="satellite")
        ax.plot(sim.t_s - t0, simulated, color="#0072B2", lw=1.5, label="simulated")
        ax.plot(comp.t_s - t0, rec, "o", color="#D55E00", ms=3, label="recorded")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    ax_az.legend(loc="best", fontsize="small")
    ax_err.plot(
        comp.grid_t_s - t0, comp.simulated_error_deg, color="#0072B2", lw=1.5, label="simulated"
    )
    ax_err.plot(
        comp.grid_t_s - t0,
        comp.recorded_error_deg,
        color="#D55E00",
        lw=1.0,
        label="recorded (interpolated)",
    )
    ax_err.axhline(comp.half_beam_deg, color="k", ls="--", lw=0.8, label="HPBW/2")
    ax_err.set_ylabel("off-boresight, deg")
    ax_err.set_xlabel(f"seconds since {format_utc(t0)}")
    ax_err.grid(alpha=0.3)
    ax_err.legend(loc="best", fontsize="small")
    fig.suptitle(title, fontsize="medium")
    fig.subplots_adjust(left=0.09, right=0.98, top=0.93, bottom=0.08, hspace=0.12)
    return fig


def compare(
    record_file: Annotated[
        str, typer.Argument(metavar="RECORD.csv", help="Written by `leosteer track --record`.")
    ],
    strategy: Annotated[
        str | None,
        typer.Option(help="Compare with another strategy's simulation (default: the one tracked)."),
    ] = None,
    fmt: Annotated[str, typer.Option("--format", help="table or json.")] = "table",
    output: Output = None,
    plot: Annotated[
        str | None,
        typer.Option(
            metavar="FILE.png", help="Draw recorded and simulated tracks (.png, .svg, .pdf)."
        ),
    ] = None,
) -> None:
    """Compare a tracked pass with its simulation; exits 1 when they differ."""
    from .fileio import atomic_write_text
    from .verify import compare as compare_record

    if fmt not in ("table", "json"):
        raise LeosteerError(f"format {fmt!r} is unknown; use table or json")
    meta, rec = read_record(record_file)
    sim, scenario, sat = rebuild_simulation(meta, strategy)
    comp = compare_record(sim, scenario, rec)
    doc = {
        "record": record_file,
        "satellite": sat.name,
        "strategy": sim.strategy,
        "aos": format_utc(sim.t_s[0]),
        "los": format_utc(sim.t_s[-1]),
        "link": meta.get("link"),
        "time_scale": meta.get("time_scale"),
        "comparison": comp.to_dict(),
    }
    title = (
        f"{sat.name}: pass {doc['aos']}..{doc['los']}, strategy {sim.strategy}, rotator "
        f"{scenario.caps.name}, beamwidth {scenario.beamwidth_deg:g} deg;\nrecorded on "
        f"{doc['link']} vs simulated"
    )
    text = json.dumps(doc, indent=2) + "\n" if fmt == "json" else _compare_table(doc, title)
    if output:
        atomic_write_text(output, text)
    else:
        sys.stdout.write(text)
    if plot:
        from .plots import save_figure

        save_figure(comparison_figure(comp, sim, title), plot)
        cc.err_console.print(f"picture: {plot}")
    if not comp.agrees:
        raise typer.Exit(EXIT_FAILED)


def register(app: typer.Typer) -> None:
    app.command("emulate")(emulate)
    app.command("track")(track)
    app.command("compare")(compare)
