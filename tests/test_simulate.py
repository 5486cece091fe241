"""The physics the simulation must show (issue: the main job)."""

from __future__ import annotations

import numpy as np
import pytest
from skyfield.api import EarthSatellite, wgs84

from leosteer.passes import find_passes
from leosteer.rotator import preset
from leosteer.simulate import PassSimulator, Scenario, plan_pass, plan_passes
from leosteer.station import Station
from leosteer.strategies import choose_az_branch
from leosteer.timescale import parse_time_utc, skyfield_times, skyfield_timescale

from .conftest import PRAGUE, REF_END_S, REF_START_S

SPID = preset("spid-ras")
STRATEGIES = ("normal", "flip", "lead")


@pytest.fixture(scope="module")
def ref_passes(iridium148):
    return find_passes(iridium148, PRAGUE, REF_START_S, REF_END_S)


def overhead_station(sat, t_s: float, offset_deg: float = 0.0) -> Station:
    """A station right under the satellite's ground track at t_s."""
    es = EarthSatellite(sat.line1, sat.line2, ts=skyfield_timescale())
    sub = wgs84.subpoint_of(es.at(skyfield_times(t_s)))
    return Station(sub.latitude.degrees + offset_deg, sub.longitude.degrees, 0.0)


def test_overhead_pass_needs_the_flip(iridium148):
    t_c = parse_time_utc("2023-03-24T02:58:00Z")
    station = overhead_station(iridium148, t_c)
    (p,) = find_passes(iridium148, station, t_c - 900.0, t_c + 900.0)
    assert p.max_elevation_deg > 89.5
    plan = plan_pass(iridium148, station, Scenario(SPID, 10.0), p, STRATEGIES)
    assert plan.simulations["normal"].metrics.outage_s > 10.0
    assert plan.simulations["flip"].metrics.outage_s == 0.0
    assert plan.recommended == "flip"


def test_fast_rotator_loses_nothing_slow_rotator_loses_on_most(iridium148, ref_passes):
    fast = SPID.replace(az_rate_deg_s=500.0, el_rate_deg_s=500.0, resolution_deg=0.1)
    result = plan_passes(iridium148, PRAGUE, Scenario(fast, 2.0), ref_passes, ("normal",))
    assert all(p.simulations["normal"].metrics.outage_s == 0.0 for p in result.passes)
    slow = SPID.replace(az_rate_deg_s=0.05, el_rate_deg_s=0.05)
    result = plan_passes(iridium148, PRAGUE, Scenario(slow, 10.0, start_position=(0.0, 0.0)),
                         ref_passes, ("normal",))
    losing = sum(p.simulations["normal"].metrics.outage_s > 0 for p in result.passes)
    assert losing > len(result.passes) / 2


def test_peak_azimuth_rate_is_sky_rate_over_cos_max_elevation(iridium148, ref_passes):
    """w / cos(El_max), w the satellite's angular rate across the sky at culmination."""
    high = [p for p in ref_passes if 40.0 < p.max_elevation_deg < 86.0]
    assert high
    for p in high:
        sim = PassSimulator(iridium148, PRAGUE, Scenario(SPID, 10.0, sample_rate_hz=2.0), p)
        k = int(np.argmax(sim.target_el_deg))
        from leosteer.antenna import off_boresight_deg

        w = off_boresight_deg(sim.target_az_deg[k - 1], sim.target_el_deg[k - 1],
                              sim.target_az_deg[k + 1], sim.target_el_deg[k + 1]) / (2 * sim.dt_s)
        predicted = w / np.cos(np.radians(p.max_elevation_deg))
        assert sim.peak_az_rate_deg_s == pytest.approx(predicted, rel=0.05)


def test_normal_loses_only_where_the_azimuth_outruns_the_rotator(catalog):
    """Over many passes: normal loses link only on passes whose peak azimuth rate exceeds what
    the rotator does; a pass whose peak rate is below it is kept whole."""
    slow = SPID.replace(az_rate_deg_s=1.0, el_rate_deg_s=1.0)
    scenario = Scenario(slow, 6.0)
    checked = 0
    for sat in catalog[:400:20]:
        for p in find_passes(sat, PRAGUE, sat.epoch_s, sat.epoch_s + 86400.0)[:4]:
            if p.partial:
                continue
            sim = PassSimulator(sat, PRAGUE, scenario, p)
            lost = sim.simulate("normal").metrics.outage_s
            if sim.peak_az_rate_deg_s < 0.9 * slow.az_rate_deg_s:
                assert lost == 0.0
            if lost > 0.0:
                assert sim.peak_az_rate_deg_s > slow.az_rate_deg_s
            checked += 1
    assert checked > 20


def test_per_axis_criterion_overstates_the_loss(iridium148, ref_passes):
    true = plan_passes(iridium148, PRAGUE, Scenario(SPID, 10.0), ref_passes, ("normal",))
    axis = plan_passes(iridium148, PRAGUE, Scenario(SPID, 10.0, criterion="per-axis"),
                       ref_passes, ("normal",))
    assert len(ref_passes) == 22
    lost_true = true.totals()["normal"]["outage_s"]
    lost_axis = axis.totals()["normal"]["outage_s"]
    assert lost_axis > lost_true
    for t, a in zip(true.passes, axis.passes, strict=True):  # never less, pass by pass
        assert a.simulations["normal"].metrics.outage_s >= t.simulations["normal"].metrics.outage_s


def test_normal_keeps_one_azimuth_branch_across_north(iridium148, ref_passes):
    """A pass across north on a -180..540 rotator must not unwind mid-pass."""
    crossing = [p for p in ref_passes
                if abs(((p.los_azimuth_deg - p.aos_azimuth_deg + 180) % 360) - 180)
                > 0 and _crosses_north(iridium148, p)]
    assert crossing
    for p in crossing:
        sim = PassSimulator(iridium148, PRAGUE, Scenario(SPID, 10.0), p).simulate("normal")
        step = np.abs(np.diff(sim.antenna_az_deg))
        assert step.max() <= SPID.az_rate_deg_s * 1.0 + 1e-9
        assert sim.metrics.az_travel_deg < 200.0
        assert sim.antenna_az_deg.min() < 0 or sim.antenna_az_deg.max() > 360


def _crosses_north(sat, p):
    sim = PassSimulator(sat, PRAGUE, Scenario(SPID, 10.0), p)
    return np.any(np.abs(np.diff(sim.target_az_deg)) > 180.0)


def test_branch_choice_on_a_0_360_rotator_must_unwind():
    caps = SPID.replace(az_min_deg=0.0, az_max_deg=360.0)
    track = np.array([340.0, 350.0, 359.0, 5.0, 15.0])
    joint = choose_az_branch(track, caps)
    assert joint.min() >= 0.0 and joint.max() <= 360.0
    wide = choose_az_branch(track, SPID)
    assert np.all(np.diff(wide) > 0)  # the overlap rotator follows it without unwinding


def test_flip_is_infeasible_without_180_elevation(iridium148, ref_passes):
    caps = preset("hamlib-dummy")
    plan = plan_pass(iridium148, PRAGUE, Scenario(caps, 10.0), ref_passes[1], STRATEGIES)
    assert plan.simulations["flip"].metrics.feasible is False
    assert plan.recommended != "flip"


def test_lead_reports_its_lead_time(iridium148, ref_passes):
    sim = PassSimulator(iridium148, PRAGUE, Scenario(SPID, 10.0), ref_passes[1])
    lead = sim.simulate("lead")
    assert lead.metrics.lead_s > 0.0
    assert lead.metrics.outage_s <= sim.simulate("normal").metrics.outage_s


def test_start_from_park_counts_the_slew(iridium148, ref_passes):
    p = ref_passes[0]
    pre = PassSimulator(iridium148, PRAGUE, Scenario(SPID, 10.0), p).simulate("normal")
    parked = PassSimulator(iridium148, PRAGUE,
                           Scenario(SPID, 10.0, start_position=(180.0, 90.0)), p
                           ).simulate("normal")
    assert pre.metrics.outage_s == 0.0
    assert parked.metrics.outage_s > 5.0  # the slew from park is lost link
    assert parked.metrics.outage_intervals_s[0][0] == pytest.approx(p.aos_s)


def test_json_follows_the_design_contract(iridium148, ref_passes):
    doc = plan_passes(iridium148, PRAGUE, Scenario(SPID, 10.0), ref_passes[:3],
                      STRATEGIES).to_dict()
    assert set(doc["satellite"]) == {"name", "norad_id", "tle_epoch"}
    assert set(doc["station"]) == {"latitude_deg", "longitude_deg", "altitude_m"}
    assert doc["beamwidth_deg"] == 10.0
    pass_keys = {"aos", "tca", "los", "duration_s", "max_elevation_deg", "aos_azimuth_deg",
                 "los_azimuth_deg", "strategies", "recommended"}
    metric_keys = {"outage_s", "longest_outage_s", "max_error_deg", "rms_error_deg",
                   "feasible", "az_travel_deg", "el_travel_deg", "commands"}
    for p in doc["passes"]:
        assert pass_keys <= set(p)
        assert p["aos"].endswith("Z") and p["recommended"] in STRATEGIES
        for name in STRATEGIES:
            assert metric_keys <= set(p["strategies"][name])


def test_recommendation_breaks_ties_by_travel_then_commands(iridium148, ref_passes):
    import dataclasses

    sim = PassSimulator(iridium148, PRAGUE, Scenario(SPID, 10.0), ref_passes[0])
    base = sim.simulate("normal")

    def variant(**changes):
        return dataclasses.replace(base, metrics=dataclasses.replace(base.metrics, **changes))

    from leosteer.simulate import recommend

    m = base.metrics
    assert recommend({"normal": variant(outage_s=3.0), "flip": variant()}) == "flip"
    assert recommend({"normal": variant(), "lead": variant(az_travel_deg=m.az_travel_deg - 1.0,
                                                           commands=m.commands - 1)}) == "normal"
    assert recommend({"normal": variant(), "lead": variant(az_travel_deg=m.az_travel_deg - 30.0)}
                     ) == "lead"
    assert recommend({"normal": variant(), "flip": variant(commands=m.commands - 10)}) == "flip"
    assert recommend({"flip": variant(outage_s=0.0, feasible=False),
                      "normal": variant(outage_s=5.0)}) == "normal"
