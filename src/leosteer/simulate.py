"""Run steering strategies through the rotator model over a pass and measure what is lost.

Every reported figure comes from the simulated antenna position against the true direction of
the satellite at each output sample: outage is the time the great-circle off-boresight angle
exceeds HPBW/2 (or, for comparison, the per-axis test of today's trackers).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import antenna, kinematics
from .antenna import Criterion
from .elements import Satellite
from .errors import LeosteerError
from .lookangles import look_angles_dense
from .passes import Pass
from .rotator import RotatorCaps
from .station import Station
from .strategies import FLIP_GEOMETRIES, CommandPlan, heuristic_plan, lead_candidates_s
from .timescale import format_utc

MAX_SAMPLE_RATE_HZ = 100.0


@dataclass(frozen=True)
class Scenario:
    """Everything about the station's hardware that a simulation needs, besides the pass."""

    caps: RotatorCaps
    beamwidth_deg: float
    sample_rate_hz: float = 1.0
    start_position: tuple[float, float] | None = None  # None: pre-positioned at AOS
    criterion: Criterion = "angle"
    optimal_grid_deg: float = 1.0

    def __post_init__(self) -> None:
        antenna.check_beamwidth(self.beamwidth_deg)
        if not (math.isfinite(self.sample_rate_hz) and 0.0 < self.sample_rate_hz <= 100.0):
            raise LeosteerError(
                f"sample rate {self.sample_rate_hz!r} Hz is outside (0, 100]; "
                "fix --sample-rate (1 Hz is the default)"
            )
        if self.criterion not in antenna.CRITERIA:
            raise LeosteerError(
                f"criterion {self.criterion!r} is unknown; use {' or '.join(antenna.CRITERIA)}"
            )

    @property
    def half_beam_deg(self) -> float:
        return 0.5 * self.beamwidth_deg


@dataclass(frozen=True)
class Metrics:
    outage_s: float
    longest_outage_s: float
    outage_intervals_s: tuple[tuple[float, float], ...]
    max_error_deg: float
    rms_error_deg: float
    mean_loss_db: float  # over the samples in the beam (outside it the link counts as lost)
    max_loss_db: float
    az_travel_deg: float
    el_travel_deg: float
    commands: int
    feasible: bool
    lead_s: float
    geometry: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "outage_s": round(self.outage_s, 3),
            "longest_outage_s": round(self.longest_outage_s, 3),
            "max_error_deg": round(self.max_error_deg, 4),
            "rms_error_deg": round(self.rms_error_deg, 4),
            "feasible": self.feasible,
            "az_travel_deg": round(self.az_travel_deg, 3),
            "el_travel_deg": round(self.el_travel_deg, 3),
            "commands": self.commands,
            "mean_loss_db": round(self.mean_loss_db, 4),
            "max_loss_db": round(self.max_loss_db, 4),
            "lead_s": self.lead_s,
            "geometry": self.geometry,
            "outage_intervals": [[format_utc(a), format_utc(b)] for a, b in self.outage_intervals_s],
        }


@dataclass(frozen=True)
class Simulation:
    strategy: str
    plan: CommandPlan
    t_s: np.ndarray
    target_az_deg: np.ndarray
    target_el_deg: np.ndarray
    range_km: np.ndarray
    antenna_az_deg: np.ndarray  # the rotator's own axis angles
    antenna_el_deg: np.ndarray
    error_deg: np.ndarray  # great-circle off-boresight angle
    in_beam: np.ndarray
    loss_db: np.ndarray
    metrics: Metrics


def outage_intervals(t_s: np.ndarray, lost: np.ndarray, dt_s: float
                     ) -> list[tuple[float, float]]:
    """Runs of lost samples as [start, end) intervals, each sample standing for dt_s."""
    if not lost.any():
        return []
    edges = np.diff(np.concatenate([[0], lost.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return [(float(t_s[a]), float(t_s[b - 1] + dt_s)) for a, b in zip(starts, ends, strict=True)]


class PassSimulator:
    """One pass of one satellite: its target track and the simulation of any command plan."""

    def __init__(self, sat: Satellite, station: Station, scenario: Scenario, pass_: Pass):
        self.sat = sat
        self.station = station
        self.scenario = scenario
        self.pass_ = pass_
        self.dt_s = 1.0 / scenario.sample_rate_hz
        n = int(math.floor(pass_.duration_s * scenario.sample_rate_hz + 1e-9)) + 1
        cycle = scenario.caps.cycle_s
        n_cmd = int(math.ceil(pass_.duration_s / cycle - 1e-9)) + 1
        self.cmd_t_s = pass_.aos_s + np.arange(n_cmd) * cycle
        same_grid = cycle == self.dt_s  # commands on the sample instants: one track for both
        grid = pass_.aos_s + np.arange(max(n, n_cmd) if same_grid else n) * self.dt_s
        la = look_angles_dense(sat.satrec, station, grid)
        self.t_s = grid[:n]
        self.valid = bool(la.valid.all())  # False: SGP4 fails during the pass (decay)
        self.target_az_deg, self.target_el_deg = la.az_deg[:n], la.el_deg[:n]
        self.range_km = la.range_km[:n]
        if same_grid:
            self._cmd_sky = (la.az_deg[:n_cmd], la.el_deg[:n_cmd])
        else:
            cmd = look_angles_dense(sat.satrec, station, self.cmd_t_s)
            self._cmd_sky = (cmd.az_deg, cmd.el_deg)
        self._target_enu = (la.enu_unit[:n] if la.enu_unit is not None else
                            antenna.unit_vectors(self.target_az_deg, self.target_el_deg))
        self._runs: dict[tuple[Scenario, int, float, float], Simulation] = {}

    @property
    def peak_az_rate_deg_s(self) -> float:
        if self.t_s.size < 2:
            return 0.0
        d_az = (np.diff(self.target_az_deg) + 180.0) % 360.0 - 180.0
        return float(np.max(np.abs(d_az)) / self.dt_s)

    def target_sky(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if t_s.shape == self.cmd_t_s.shape and np.array_equal(t_s, self.cmd_t_s):
            return self._cmd_sky
        la = look_angles_dense(self.sat.satrec, self.station, t_s)
        return la.az_deg, la.el_deg

    def heuristic(self, strategy: str, geometry: str, lead_s: float = 0.0,
                  overflow: str = "wrap") -> CommandPlan:
        az, el = self.target_sky(self.cmd_t_s + lead_s)
        prefer = None if self.scenario.start_position is None else self.scenario.start_position[0]
        return heuristic_plan(strategy, geometry, self.cmd_t_s, az, el, self.scenario.caps,
                              lead_s, prefer, overflow)

    def run_heuristic(self, strategy: str, geometry: str, lead_s: float = 0.0) -> Simulation:
        """Simulate a heuristic; a pass too wide for the azimuth range tries both ways out."""
        sim = self.run(self.heuristic(strategy, geometry, lead_s))
        if sim.plan.note.startswith("the pass does not fit"):
            held = self.run(self.heuristic(strategy, geometry, lead_s, overflow="clip"))
            sim = min(sim, held, key=_rank)
        return sim

    def run(self, plan: CommandPlan, *, reuse: bool = True) -> Simulation:
        """Simulate a plan; plans with the same commands (a zenith flip of a pass that never
        nears the zenith is the normal plan) are simulated once unless reuse=False."""
        if not reuse:
            return self._run(plan)
        key = (self.scenario, plan.cmd_t_s.size, float(plan.cmd_az_deg.sum()),
               float(plan.cmd_el_deg.sum()))
        done = self._runs.get(key)
        if done is None or not _same_commands(done.plan, plan):
            done = self._runs[key] = self._run(plan)
        if done.plan is plan:
            return done
        metrics = dataclasses.replace(done.metrics, feasible=plan.feasible, lead_s=plan.lead_s,
                                      geometry=plan.geometry)
        return dataclasses.replace(done, strategy=plan.strategy, plan=plan, metrics=metrics)

    def _run(self, plan: CommandPlan) -> Simulation:
        caps = self.scenario.caps
        if self.scenario.start_position is not None:
            start_az, start_el = self.scenario.start_position
        else:  # pre-positioned where the first command points
            start_az = float(kinematics.quantise(plan.cmd_az_deg[:1], caps.resolution_deg,
                                                 caps.az_min_deg, caps.az_max_deg)[0])
            start_el = float(kinematics.quantise(plan.cmd_el_deg[:1], caps.resolution_deg,
                                                 caps.el_min_deg, caps.el_max_deg)[0])
        az, el, sent, trav_az, trav_el = kinematics.follow(
            caps, plan.cmd_t_s, plan.cmd_az_deg, plan.cmd_el_deg, self.t_s, start_az, start_el)
        return self._measure(plan, az, el, int(sent.sum()), trav_az, trav_el)

    def _measure(self, plan: CommandPlan, az: np.ndarray, el: np.ndarray, commands: int,
                 trav_az: float, trav_el: float) -> Simulation:
        sc = self.scenario
        err = antenna.off_boresight_from_axes_deg(self._target_enu, az, el)
        if sc.criterion == "per-axis":
            flip = el > 90.0
            t_az = np.where(flip, self.target_az_deg + 180.0, self.target_az_deg)
            t_el = np.where(flip, 180.0 - self.target_el_deg, self.target_el_deg)
            in_beam = antenna.per_axis_error_deg(t_az, t_el, az, el) <= sc.half_beam_deg
        else:
            in_beam = err <= sc.half_beam_deg
        loss = antenna.pointing_loss_db(err, sc.beamwidth_deg)
        n_lost, worst, sumsq, worst_in, sumsq_in, n_in = antenna.beam_summary(err, in_beam)
        intervals = outage_intervals(self.t_s, ~in_beam, self.dt_s) if n_lost else []
        loss_per_deg2 = 12.0 / sc.beamwidth_deg ** 2  # the parabolic model, on error statistics
        metrics = Metrics(
            outage_s=float(n_lost) * self.dt_s,
            longest_outage_s=max((b - a for a, b in intervals), default=0.0),
            outage_intervals_s=tuple(intervals),
            max_error_deg=worst,
            rms_error_deg=math.sqrt(sumsq / err.size) if err.size else 0.0,
            mean_loss_db=loss_per_deg2 * sumsq_in / n_in if n_in else 0.0,
            max_loss_db=loss_per_deg2 * worst_in * worst_in if n_in else 0.0,
            az_travel_deg=trav_az, el_travel_deg=trav_el, commands=commands,
            feasible=plan.feasible, lead_s=plan.lead_s, geometry=plan.geometry,
        )
        return Simulation(plan.strategy, plan, self.t_s, self.target_az_deg, self.target_el_deg,
                          self.range_km, az, el, err, in_beam, loss, metrics)

    def simulate(self, strategy: str) -> Simulation:
        if strategy == "normal":
            return self.run_heuristic("normal", "normal")
        if strategy == "flip":
            return min((self.run_heuristic("flip", g) for g in FLIP_GEOMETRIES), key=_rank)
        if strategy == "lead":
            return self._best_lead()
        if strategy == "optimal":
            from .optimal import optimal_plan

            return self.run(optimal_plan(self))
        raise LeosteerError(f"strategy {strategy!r} is unknown")

    def _best_lead(self) -> Simulation:
        """Try lead times on each feasible geometry; keep the one that loses least."""
        geometries = ["normal"] + (list(FLIP_GEOMETRIES) if self.scenario.caps.can_flip else [])
        best: Simulation | None = None
        for lead in lead_candidates_s(self.peak_az_rate_deg_s, self.scenario.caps):
            for geometry in geometries:
                sim = self.run_heuristic("lead", geometry, float(lead))
                if best is None or _rank(sim) < _rank(best):
                    best = sim
        assert best is not None
        return best


def _same_commands(a: CommandPlan, b: CommandPlan) -> bool:
    return (np.array_equal(a.cmd_t_s, b.cmd_t_s) and np.array_equal(a.cmd_az_deg, b.cmd_az_deg)
            and np.array_equal(a.cmd_el_deg, b.cmd_el_deg))


def _rank(sim: Simulation) -> tuple[float, float, float, int]:
    m = sim.metrics
    return (m.outage_s, round(m.rms_error_deg, 6), m.az_travel_deg + m.el_travel_deg, m.commands)


TRAVEL_TIE_DEG = 2.0  # travel differences below this are noise, not a reason to switch
COMMANDS_TIE = 2  # nor is a command or two


def recommend(sims: dict[str, Simulation]) -> str | None:
    """The feasible strategy with least outage; ties go to less travel, then fewer commands.

    Travel within TRAVEL_TIE_DEG of the least (and commands within COMMANDS_TIE) count as ties,
    so that a degree saved by a one-second lead does not displace the plain strategy; remaining
    ties keep the order given.
    """
    feasible = {k: s.metrics for k, s in sims.items() if s.metrics.feasible}
    if not feasible:
        return None
    least = min(round(m.outage_s, 6) for m in feasible.values())
    tied = {k: m for k, m in feasible.items() if round(m.outage_s, 6) == least}
    travel = {k: m.az_travel_deg + m.el_travel_deg for k, m in tied.items()}
    short = min(travel.values())
    close = [k for k in tied if travel[k] <= short + TRAVEL_TIE_DEG]
    fewest = min(tied[k].commands for k in close)
    return next(k for k in close if tied[k].commands <= fewest + COMMANDS_TIE)


@dataclass
class PassPlan:
    pass_: Pass
    simulations: dict[str, Simulation]
    recommended: str | None
    peak_az_rate_deg_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        d = self.pass_.to_dict()
        d["peak_az_rate_deg_s"] = round(self.peak_az_rate_deg_s, 3)
        d["strategies"] = {k: s.metrics.to_dict() for k, s in self.simulations.items()}
        d["recommended"] = self.recommended
        return d


@dataclass
class WindowPlan:
    satellite: Satellite
    station: Station
    scenario: Scenario
    strategies: tuple[str, ...]
    passes: list[PassPlan] = field(default_factory=list)

    def totals(self) -> dict[str, dict[str, float]]:
        out: dict[str, dict[str, float]] = {}
        for name in self.strategies:
            outage = sum(p.simulations[name].metrics.outage_s for p in self.passes)
            kept = sum(p.simulations[name].metrics.outage_s == 0.0 for p in self.passes)
            out[name] = {"outage_s": outage, "passes_kept_whole": kept}
        return out

    def to_dict(self) -> dict[str, Any]:
        sc = self.scenario
        return {
            "satellite": {"name": self.satellite.name, "norad_id": self.satellite.norad_id,
                          "tle_epoch": format_utc(self.satellite.epoch_s)},
            "station": self.station.to_dict(),
            "rotator": sc.caps.to_dict(),
            "beamwidth_deg": sc.beamwidth_deg,
            "criterion": sc.criterion,
            "sample_rate_hz": sc.sample_rate_hz,
            "passes": [p.to_dict() for p in self.passes],
            "totals": self.totals(),
        }


def plan_pass(sat: Satellite, station: Station, scenario: Scenario, pass_: Pass,
              strategies: Sequence[str]) -> PassPlan:
    sim = PassSimulator(sat, station, scenario, pass_)
    sims = {name: sim.simulate(name) for name in strategies}
    return PassPlan(pass_, sims, recommend(sims), sim.peak_az_rate_deg_s)


def plan_passes(sat: Satellite, station: Station, scenario: Scenario, passes: Sequence[Pass],
                strategies: Sequence[str],
                progress: Callable[[int], None] | None = None) -> WindowPlan:
    plan = WindowPlan(sat, station, scenario, tuple(strategies))
    for p in passes:
        plan.passes.append(plan_pass(sat, station, scenario, p, strategies))
        if progress is not None:
            progress(1)
    return plan
