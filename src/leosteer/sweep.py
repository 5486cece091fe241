"""Design sweeps: which beamwidth, rotator rate, resolution, cycle or tolerance loses nothing?

Every combination of the swept values is a scenario; every pass is simulated with every strategy
in it, exactly as `plan` does, and the figures are added up per combination and strategy.

What does not depend on the combination is computed once: a pass's target track (look angles at
the output samples, for each controller cycle the command instants) and the target directions
each heuristic asks for (at the command instants plus each lead time). The heuristic plans themselves
(which depend on the track and the axis limits, not on the rates or the beam) are kept too. A
sweep over beamwidths and rates then costs only the rotator simulations and their measurement.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .elements import Satellite
from .errors import LeosteerError
from .passes import Pass
from .simulate import PassSimulator, Scenario
from .station import Station
from .strategies import CommandPlan

# Axis name -> (label, unit, "harder" direction: -1 when a smaller value is more demanding).
AXES: dict[str, tuple[str, str, int]] = {
    "beamwidth": ("beamwidth", "deg", -1),
    "rate": ("rate", "deg/s", -1),
    "resolution": ("resolution", "deg", +1),
    "cycle": ("cycle", "s", +1),
    "tolerance": ("tolerance", "deg", +1),
}


def parse_values(text: str | None, axis: str) -> tuple[float, ...]:
    """'1,2,4.5' -> (1.0, 2.0, 4.5); each value must be a positive (tolerance: >= 0) number."""
    if text is None or not text.strip():
        return ()
    flag = f"--{axis}s" if axis != "beamwidth" else "--beamwidths"
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise LeosteerError(
            f"{flag} {text!r} is not a comma list of numbers, e.g. {flag} 1,2,4.5"
        ) from None
    low = 0.0 if axis == "tolerance" else math.nextafter(0.0, 1.0)
    bad = [v for v in values if not (math.isfinite(v) and v >= low)]
    if bad or not values:
        raise LeosteerError(
            f"{flag} {text!r} needs {'non-negative' if low == 0 else 'positive'} "
            f"numbers, e.g. {flag} 1,2,4.5"
        )
    return tuple(dict.fromkeys(values))


def scenario_for(base: Scenario, combo: Mapping[str, float]) -> Scenario:
    """The base scenario with a combination of swept values applied."""
    caps_changes: dict[str, float] = {}
    if "rate" in combo:
        caps_changes["az_rate_deg_s"] = caps_changes["el_rate_deg_s"] = combo["rate"]
    if "resolution" in combo:
        caps_changes["resolution_deg"] = combo["resolution"]
    if "cycle" in combo:
        caps_changes["cycle_s"] = combo["cycle"]
    if "tolerance" in combo:
        caps_changes["tolerance_deg"] = combo["tolerance"]
    caps = base.caps.replace(**caps_changes) if caps_changes else base.caps
    return replace(base, caps=caps, beamwidth_deg=combo.get("beamwidth", base.beamwidth_deg))


class _SharedTrack(PassSimulator):
    """A PassSimulator whose target directions are computed once and shared between scenarios."""

    def __init__(self, sat: Satellite, station: Station, scenario: Scenario, pass_: Pass):
        super().__init__(sat, station, scenario, pass_)
        self._sky: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._plans: dict[tuple[Any, ...], CommandPlan] = {}

    def target_sky(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = np.asarray(t_s, np.float64).tobytes()
        if key not in self._sky:
            self._sky[key] = super().target_sky(t_s)
        return self._sky[key]

    def heuristic(
        self, strategy: str, geometry: str, lead_s: float = 0.0, overflow: str = "wrap"
    ) -> CommandPlan:
        """A heuristic plan depends on the track and the axis limits, not on rates or beam."""
        caps = self.scenario.caps
        key = (
            strategy,
            geometry,
            lead_s,
            overflow,
            caps.az_min_deg,
            caps.az_max_deg,
            caps.el_min_deg,
            caps.el_max_deg,
            caps.cycle_s,
            self.scenario.start_position,
        )
        if key not in self._plans:
            self._plans[key] = super().heuristic(strategy, geometry, lead_s, overflow)
        return self._plans[key]

    def with_scenario(self, scenario: Scenario) -> _SharedTrack:
        twin = copy.copy(self)  # shares the arrays and the direction cache
        twin.scenario = scenario
        return twin


@dataclass(frozen=True)
class SweepRow:
    combo: dict[str, float]
    strategy: str
    total_outage_s: float
    worst_pass_outage_s: float
    passes_whole: int
    passes: int

    @property
    def share_whole(self) -> float:
        return self.passes_whole / self.passes if self.passes else 1.0

    @property
    def all_whole(self) -> bool:
        return self.passes_whole == self.passes

    def to_dict(self) -> dict[str, Any]:
        return {
            **{f"{k}": v for k, v in self.combo.items()},
            "strategy": self.strategy,
            "total_outage_s": round(self.total_outage_s, 3),
            "worst_pass_outage_s": round(self.worst_pass_outage_s, 3),
            "passes_whole": self.passes_whole,
            "passes": self.passes,
            "share_whole": round(self.share_whole, 4),
        }


@dataclass
class SweepResult:
    axes: dict[str, tuple[float, ...]]
    strategies: tuple[str, ...]
    passes: int
    rows: list[SweepRow] = field(default_factory=list)

    def row(self, combo: Mapping[str, float], strategy: str) -> SweepRow:
        for r in self.rows:
            if r.strategy == strategy and r.combo == dict(combo):
                return r
        raise KeyError((dict(combo), strategy))

    def primary_axis(self) -> str | None:
        """The axis the one-line answer is about: beamwidth, else rate, else the first swept."""
        for name in ("beamwidth", "rate", *self.axes):
            if name in self.axes:
                return name
        return None

    def easiest_whole(self, strategy: str) -> SweepRow | None:
        """Of the combinations that keep every pass whole, the one with the most demanding
        value of the primary axis (then of the other axes, in their order)."""
        whole = [r for r in self.rows if r.strategy == strategy and r.all_whole]
        if not whole:
            return None
        order = [self.primary_axis()] + [a for a in self.axes if a != self.primary_axis()]
        return min(whole, key=lambda r: tuple(-AXES[a][2] * r.combo[a] for a in order if a))

    def answer(self) -> str:
        """One line: per strategy, the most demanding primary value with every pass whole."""
        axis = self.primary_axis()
        if axis is None:
            return "nothing was swept"
        label, unit, direction = AXES[axis]
        word = "smallest" if direction < 0 else "largest"
        if axis == "rate":
            word = "lowest"
        parts = []
        for name in self.strategies:
            best = self.easiest_whole(name)
            if best is None:
                parts.append(f"{name}: none of the values tried")
                continue
            others = ", ".join(
                f"{AXES[a][0]} {best.combo[a]:g} {AXES[a][1]}" for a in self.axes if a != axis
            )
            parts.append(
                f"{name}: {best.combo[axis]:g} {unit}" + (f" (at {others})" if others else "")
            )
        return (
            f"{word} {label} at which every one of the {self.passes} passes is kept whole: "
            + "; ".join(parts)
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "axes": {k: list(v) for k, v in self.axes.items()},
            "strategies": list(self.strategies),
            "passes": self.passes,
            "rows": [r.to_dict() for r in self.rows],
            "answer": self.answer(),
        }


def combinations(axes: Mapping[str, Sequence[float]]) -> list[dict[str, float]]:
    names = list(axes)
    grids = np.meshgrid(*[np.asarray(axes[n], float) for n in names], indexing="ij")
    flat = [g.ravel() for g in grids]
    return [
        {n: float(f[i]) for n, f in zip(names, flat, strict=True)}
        for i in range(flat[0].size if flat else 0)
    ]


def run_sweep(
    targets: Sequence[tuple[Satellite, Sequence[Pass]]],
    station: Station,
    base: Scenario,
    axes: Mapping[str, Sequence[float]],
    strategies: Sequence[str],
    progress: Callable[[int], None] | None = None,
) -> SweepResult:
    """Simulate every pass of every target with every strategy in every combination.

    progress(1) is called once per simulated pass and combination.
    """
    unknown = sorted(set(axes) - set(AXES))
    if unknown:
        raise LeosteerError(
            f"sweep axis {', '.join(unknown)} is unknown; sweep any of {', '.join(AXES)}"
        )
    swept = {a: tuple(v) for a, v in axes.items() if v}
    combos = combinations(swept) or [{}]
    passes = [(sat, p) for sat, ps in targets for p in ps]
    result = SweepResult(swept, tuple(strategies), len(passes))
    tracks: dict[tuple[int, float], _SharedTrack] = {}
    for combo in combos:
        scenario = scenario_for(base, combo)
        outages: dict[str, list[float]] = {s: [] for s in strategies}
        for n, (sat, p) in enumerate(passes):
            key = (n, scenario.caps.cycle_s)
            if key not in tracks:
                tracks[key] = _SharedTrack(sat, station, scenario, p)
            sim = tracks[key].with_scenario(scenario)
            for name in strategies:
                outages[name].append(sim.simulate(name).metrics.outage_s)
            if progress is not None:
                progress(1)
        for name in strategies:
            lost = outages[name]
            result.rows.append(
                SweepRow(
                    dict(combo),
                    name,
                    float(sum(lost)),
                    max(lost, default=0.0),
                    sum(v == 0.0 for v in lost),
                    len(lost),
                )
            )
    return result


def heatmap_axes(result: SweepResult) -> tuple[str, str | None]:
    """The two axes a heatmap shows: the first two swept with more than one value."""
    varied = [a for a, v in result.axes.items() if len(v) > 1] or list(result.axes)
    if not varied:
        raise LeosteerError("a heatmap needs at least one swept axis, e.g. --beamwidths 1,2,5")
    return varied[0], (varied[1] if len(varied) > 1 else None)


def heatmap_grid(result: SweepResult, strategy: str, x_axis: str, y_axis: str | None) -> np.ndarray:
    """Lost seconds (y values, x values); other axes held at their first value."""
    xs = result.axes[x_axis]
    ys = result.axes[y_axis] if y_axis else (0.0,)
    fixed = {a: v[0] for a, v in result.axes.items() if a not in (x_axis, y_axis)}
    grid = np.empty((len(ys), len(xs)))
    for iy, y in enumerate(ys):
        for ix, x in enumerate(xs):
            combo = {**fixed, x_axis: x, **({y_axis: y} if y_axis else {})}
            combo = {a: combo[a] for a in result.axes}
            grid[iy, ix] = result.row(combo, strategy).total_outage_s
    return grid
