"""Experimental verification: a recorded, tracked pass against the simulation of the same plan.

The record holds what the controller reported at the instants the tracker read it. The
simulation is re-run through the same kinematics at exactly those instants, so each recorded
position has its simulated twin: their difference is what the rotator did that the model did not
say (lag from late commands, a slower motor, slipping gears, a wrong preset).

Lost seconds are counted the way the simulation counts them: on its sample grid. The recorded
positions are interpolated linearly onto the grid samples inside the recorded span (between
reads an axis moves at constant rate or stands still, so linear interpolation is exact except
for the fraction of one read interval in which an axis starts or stops), their off-boresight
angle is taken against the same target direction, and the samples beyond HPBW/2 are counted.
The simulation's lost samples are counted over the same span.

Numeric core only: no files, no plotting. The command line reads the record and draws.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import antenna, kinematics
from .errors import LeosteerError
from .rotator import RotatorCaps
from .simulate import Scenario, Simulation

LOST_TOLERANCE_S = 2.0  # the verdict: recorded lost seconds within this of the simulation's
COMMAND_MATCH_DEG = 1e-6  # a recorded command is the plan's own when it matches to rounding


@dataclass(frozen=True)
class Recording:
    """The tracking reads of a record, in schedule time (POSIX s), sorted."""

    t_s: np.ndarray
    antenna_az_deg: np.ndarray  # reported joint angles
    antenna_el_deg: np.ndarray
    cmd_az_deg: np.ndarray  # the command in force when the read was made
    cmd_el_deg: np.ndarray

    def __post_init__(self) -> None:
        n = self.t_s.size
        sizes = {
            a.size
            for a in (self.antenna_az_deg, self.antenna_el_deg, self.cmd_az_deg, self.cmd_el_deg)
        }
        if n == 0:
            raise LeosteerError(
                "the record has no tracking rows with a reported position; "
                "was the pass tracked (not a --dry-run) and did it start?"
            )
        if sizes != {n}:
            raise LeosteerError(f"the record's columns differ in length ({n} vs {sorted(sizes)})")
        if np.any(np.diff(self.t_s) < 0.0):
            raise LeosteerError("the record's times are not in order; is it one tracked pass?")


def position_tolerance_deg(caps: RotatorCaps) -> tuple[float, float]:
    """Per axis: the resolution plus one controller cycle of motion at the axis rate.

    A reported position is quantised to the resolution, and a command that reaches the
    controller late (by less than a cycle) shifts the motion by at most one cycle's travel.
    """
    return (
        caps.resolution_deg + caps.az_rate_deg_s * caps.cycle_s,
        caps.resolution_deg + caps.el_rate_deg_s * caps.cycle_s,
    )


@dataclass(frozen=True)
class Comparison:
    t_s: np.ndarray  # read instants
    recorded_az_deg: np.ndarray
    recorded_el_deg: np.ndarray
    simulated_az_deg: np.ndarray  # the simulated rotator at the same instants
    simulated_el_deg: np.ndarray
    angle_diff_deg: np.ndarray  # great-circle angle between the recorded and simulated pointing
    grid_t_s: np.ndarray  # simulation samples inside the recorded span
    recorded_error_deg: np.ndarray  # off-boresight there, from the interpolated record
    simulated_error_deg: np.ndarray
    recorded_lost_s: float
    simulated_lost_s: float  # over the same span
    simulated_pass_lost_s: float  # over the whole pass
    command_mismatches: int  # reads whose command is not the plan's (wrong plan rebuilt?)
    tolerance_az_deg: float
    tolerance_el_deg: float
    half_beam_deg: float

    @property
    def diff_az_deg(self) -> np.ndarray:
        return self.recorded_az_deg - self.simulated_az_deg

    @property
    def diff_el_deg(self) -> np.ndarray:
        return self.recorded_el_deg - self.simulated_el_deg

    @property
    def max_diff_az_deg(self) -> float:
        return float(np.max(np.abs(self.diff_az_deg)))

    @property
    def max_diff_el_deg(self) -> float:
        return float(np.max(np.abs(self.diff_el_deg)))

    @property
    def rms_diff_az_deg(self) -> float:
        return float(np.sqrt(np.mean(self.diff_az_deg**2)))

    @property
    def rms_diff_el_deg(self) -> float:
        return float(np.sqrt(np.mean(self.diff_el_deg**2)))

    @property
    def max_angle_diff_deg(self) -> float:
        return float(np.max(self.angle_diff_deg))

    @property
    def rms_angle_diff_deg(self) -> float:
        return float(np.sqrt(np.mean(self.angle_diff_deg**2)))

    @property
    def span_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def positions_agree(self) -> bool:
        return (
            self.max_diff_az_deg <= self.tolerance_az_deg
            and self.max_diff_el_deg <= self.tolerance_el_deg
        )

    @property
    def lost_agrees(self) -> bool:
        return abs(self.recorded_lost_s - self.simulated_lost_s) <= LOST_TOLERANCE_S

    @property
    def agrees(self) -> bool:
        return self.positions_agree and self.lost_agrees and self.command_mismatches == 0

    def to_dict(self) -> dict[str, Any]:
        return {
            "reads": int(self.t_s.size),
            "span_s": round(self.span_s, 3),
            "max_diff_az_deg": round(self.max_diff_az_deg, 3),
            "max_diff_el_deg": round(self.max_diff_el_deg, 3),
            "rms_diff_az_deg": round(self.rms_diff_az_deg, 3),
            "rms_diff_el_deg": round(self.rms_diff_el_deg, 3),
            "max_angle_diff_deg": round(self.max_angle_diff_deg, 3),
            "rms_angle_diff_deg": round(self.rms_angle_diff_deg, 3),
            "tolerance_az_deg": self.tolerance_az_deg,
            "tolerance_el_deg": self.tolerance_el_deg,
            "recorded_lost_s": self.recorded_lost_s,
            "simulated_lost_s": self.simulated_lost_s,
            "simulated_pass_lost_s": self.simulated_pass_lost_s,
            "lost_tolerance_s": LOST_TOLERANCE_S,
            "command_mismatches": self.command_mismatches,
            "positions_agree": self.positions_agree,
            "lost_agrees": self.lost_agrees,
            "agrees": self.agrees,
        }


def simulated_positions(
    sim: Simulation, caps: RotatorCaps, t_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The simulated rotator at arbitrary sorted instants, pre-positioned at the first command
    as the tracker does (and as `PassSimulator.run` assumes without a start position)."""
    plan = sim.plan
    start_az = float(
        kinematics.quantise(
            plan.cmd_az_deg[:1], caps.resolution_deg, caps.az_min_deg, caps.az_max_deg
        )[0]
    )
    start_el = float(
        kinematics.quantise(
            plan.cmd_el_deg[:1], caps.resolution_deg, caps.el_min_deg, caps.el_max_deg
        )[0]
    )
    az, el, _, _, _ = kinematics.follow(
        caps, plan.cmd_t_s, plan.cmd_az_deg, plan.cmd_el_deg, t_s, start_az, start_el
    )
    return az, el


def _in_beam(
    scenario: Scenario, target_az: np.ndarray, target_el: np.ndarray, az: np.ndarray, el: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(off-boresight angle, in-beam flag) by the scenario's criterion, as the simulation does."""
    sky_az, sky_el = antenna.joint_to_sky(az, el)
    err = antenna.off_boresight_deg(target_az, target_el, sky_az, sky_el)
    if scenario.criterion != "per-axis":
        return err, err <= scenario.half_beam_deg
    flip = el > 90.0
    t_az = np.where(flip, target_az + 180.0, target_az)
    t_el = np.where(flip, 180.0 - target_el, target_el)
    return err, antenna.per_axis_error_deg(t_az, t_el, az, el) <= scenario.half_beam_deg


def command_mismatches(sim: Simulation, caps: RotatorCaps, rec: Recording) -> int:
    """Reads whose command in force is neither the plan's at that instant nor the one before
    (a read stamped just after a command instant may still carry the previous command)."""
    plan = sim.plan
    q_az = kinematics.quantise(
        plan.cmd_az_deg, caps.resolution_deg, caps.az_min_deg, caps.az_max_deg
    )
    q_el = kinematics.quantise(
        plan.cmd_el_deg, caps.resolution_deg, caps.el_min_deg, caps.el_max_deg
    )
    k = np.clip(np.searchsorted(plan.cmd_t_s, rec.t_s, side="right") - 1, 0, q_az.size - 1)
    ok = np.zeros(rec.t_s.size, dtype=bool)
    for kk in (k, np.maximum(k - 1, 0)):
        ok |= (np.abs(q_az[kk] - rec.cmd_az_deg) <= COMMAND_MATCH_DEG) & (
            np.abs(q_el[kk] - rec.cmd_el_deg) <= COMMAND_MATCH_DEG
        )
    return int(np.count_nonzero(~ok))


def compare(sim: Simulation, scenario: Scenario, rec: Recording) -> Comparison:
    """The record against the simulation of the same plan (see the module docstring)."""
    caps = scenario.caps
    sim_az, sim_el = simulated_positions(sim, caps, rec.t_s)
    rec_sky = antenna.joint_to_sky(rec.antenna_az_deg, rec.antenna_el_deg)
    sim_sky = antenna.joint_to_sky(sim_az, sim_el)
    angle = antenna.off_boresight_deg(*rec_sky, *sim_sky)

    inside = (sim.t_s >= rec.t_s[0]) & (sim.t_s <= rec.t_s[-1])
    grid = sim.t_s[inside]
    dt_s = 1.0 / scenario.sample_rate_hz
    at_az = np.interp(grid, rec.t_s, rec.antenna_az_deg)
    at_el = np.interp(grid, rec.t_s, rec.antenna_el_deg)
    rec_err, rec_in = _in_beam(
        scenario, sim.target_az_deg[inside], sim.target_el_deg[inside], at_az, at_el
    )
    tol_az, tol_el = position_tolerance_deg(caps)
    return Comparison(
        t_s=rec.t_s,
        recorded_az_deg=rec.antenna_az_deg,
        recorded_el_deg=rec.antenna_el_deg,
        simulated_az_deg=sim_az,
        simulated_el_deg=sim_el,
        angle_diff_deg=angle,
        grid_t_s=grid,
        recorded_error_deg=rec_err,
        simulated_error_deg=sim.error_deg[inside],
        recorded_lost_s=float(np.count_nonzero(~rec_in)) * dt_s,
        simulated_lost_s=float(np.count_nonzero(~sim.in_beam[inside])) * dt_s,
        simulated_pass_lost_s=sim.metrics.outage_s,
        command_mismatches=command_mismatches(sim, caps, rec),
        tolerance_az_deg=tol_az,
        tolerance_el_deg=tol_el,
        half_beam_deg=scenario.half_beam_deg,
    )
