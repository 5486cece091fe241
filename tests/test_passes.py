"""Passes against skyfield's find_events on the same elements: satellites and stations the
code was not tuned on, high, middle and southern latitudes."""

from __future__ import annotations

import numpy as np
import pytest
from skyfield.api import EarthSatellite, wgs84

from leosteer.elements import select_satellite
from leosteer.passes import AOS_LOS_TOLERANCE_S as AOS_LOS_TOLERANCE_S_SEARCH
from leosteer.passes import find_passes, find_passes_many
from leosteer.station import HorizonMask, Station
from leosteer.timescale import skyfield_times, skyfield_timescale

from .conftest import PRAGUE, REF_END_S, REF_START_S

AOS_LOS_TOLERANCE_S = 1.0
TCA_TOLERANCE_S = 2.0
MAX_EL_TOLERANCE_DEG = 0.05
STATIONS = {
    "svalbard": Station(78.23, 15.39, 450.0),
    "prague": PRAGUE,
    "cape-town": Station(-33.93, 18.42, 20.0),
}


def skyfield_passes(sat, station, start_s, end_s, min_el_deg=0.0):
    """Complete rise-culminate-set passes from skyfield (highest culmination of each)."""
    ts = skyfield_timescale()
    es = EarthSatellite(sat.line1, sat.line2, ts=ts)
    topos = wgs84.latlon(station.latitude_deg, station.longitude_deg, station.altitude_m)
    t, events = es.find_events(topos, skyfield_times(start_s), skyfield_times(end_s),
                               altitude_degrees=min_el_deg)
    out, rise, culms = [], None, []
    for ti, ev in zip(t, events, strict=True):
        ts_ = float(ti.utc_datetime().timestamp())
        if ev == 0:
            rise, culms = ts_, []
        elif ev == 1 and rise is not None:
            alt = (es - topos).at(ti).altaz()[0].degrees
            culms.append((alt, ts_))
        elif ev == 2 and rise is not None and culms:
            alt, tca = max(culms)
            out.append((rise, tca, ts_, alt))
            rise = None
    return out


def assert_same_passes(sat, station, start_s, end_s, min_el_deg=0.0):
    ours = [p for p in find_passes(sat, station, start_s, end_s) if not p.partial]
    ref = skyfield_passes(sat, station, start_s, end_s, min_el_deg)
    assert len(ours) == len(ref), f"{sat.name}: {len(ours)} passes vs skyfield {len(ref)}"
    for p, (aos, tca, los, max_el) in zip(ours, ref, strict=True):
        assert abs(p.aos_s - aos) < AOS_LOS_TOLERANCE_S
        assert abs(p.los_s - los) < AOS_LOS_TOLERANCE_S
        assert abs(p.tca_s - tca) < TCA_TOLERANCE_S
        assert abs(p.max_elevation_deg - max_el) < MAX_EL_TOLERANCE_DEG


def test_reference_case_has_22_passes_like_skyfield(iridium148):
    assert len(find_passes(iridium148, PRAGUE, REF_START_S, REF_END_S)) == 22
    assert_same_passes(iridium148, PRAGUE, REF_START_S, REF_END_S)


@pytest.mark.parametrize("station_name", list(STATIONS))
def test_random_catalog_satellites_match_skyfield(catalog, station_name):
    rng = np.random.default_rng(abs(hash(station_name)) % 2**32)
    leo = [s for s in catalog if s.period_s < 130 * 60]
    for i in rng.choice(len(leo), size=12, replace=False):
        sat = leo[int(i)]
        assert_same_passes(sat, STATIONS[station_name], sat.epoch_s, sat.epoch_s + 86400.0)


def test_batched_equals_one_by_one(catalog):
    sats = catalog[100:140]
    many = find_passes_many(sats, PRAGUE, REF_START_S, REF_START_S + 43200.0, batch_size=16)
    for sat, passes in zip(sats, many, strict=True):
        single = find_passes(sat, PRAGUE, REF_START_S, REF_START_S + 43200.0)
        assert len(passes) == len(single)
        for a, b in zip(passes, single, strict=True):  # same passes, to the search's tolerance
            assert abs(a.aos_s - b.aos_s) < 2 * AOS_LOS_TOLERANCE_S_SEARCH
            assert abs(a.los_s - b.los_s) < 2 * AOS_LOS_TOLERANCE_S_SEARCH


def test_minimum_elevation_matches_skyfield(iridium148):
    station = Station(PRAGUE.latitude_deg, PRAGUE.longitude_deg, PRAGUE.altitude_m, 10.0)
    assert_same_passes(iridium148, station, REF_START_S, REF_END_S, min_el_deg=10.0)
    assert all(p.max_elevation_deg > 10.0 for p in find_passes(iridium148, station,
                                                                REF_START_S, REF_END_S))


def test_short_low_passes_are_not_missed(targets):
    """Passes that peak below 2 deg last a few minutes: they must all be found."""
    sat = targets["IRIDIUM 148"]
    ours = find_passes(sat, PRAGUE, REF_START_S, REF_END_S)
    low = [p for p in ours if p.max_elevation_deg < 2.0]
    assert len(low) >= 3
    assert len(ours) == len(skyfield_passes(sat, PRAGUE, REF_START_S, REF_END_S))


def test_pass_cut_by_window_is_partial(iridium148):
    full = find_passes(iridium148, PRAGUE, REF_START_S, REF_END_S)[1]
    cut_start = full.aos_s + 120.0
    cut = find_passes(iridium148, PRAGUE, cut_start, full.los_s + 600.0)[0]
    assert cut.partial and cut.aos_s == cut_start
    assert abs(cut.los_s - full.los_s) < AOS_LOS_TOLERANCE_S
    cut_end = find_passes(iridium148, PRAGUE, full.aos_s - 600.0, full.los_s - 60.0)[-1]
    assert cut_end.partial and cut_end.los_s == full.los_s - 60.0


def test_geostationary_satellite_gives_one_partial_pass_or_none(catalog):
    goes = select_satellite(catalog, "GOES 16")  # at 75.2 W: above Cape Town's horizon? no
    over_americas = Station(-23.0, -46.6, 760.0)  # Sao Paulo sees GOES 16 all day
    passes = find_passes(goes, over_americas, REF_START_S, REF_START_S + 86400.0)
    assert len(passes) == 1 and passes[0].partial
    assert passes[0].duration_s == pytest.approx(86400.0)
    never = find_passes(goes, Station(35.7, 139.7, 40.0), REF_START_S, REF_START_S + 86400.0)
    assert never == []  # Tokyo is on the other side of the Earth


def test_horizon_mask_shortens_passes(iridium148):
    wall = HorizonMask((0.0, 90.0, 180.0, 270.0), (20.0, 0.0, 0.0, 0.0))  # a hill to the north
    masked = Station(PRAGUE.latitude_deg, PRAGUE.longitude_deg, PRAGUE.altitude_m,
                     horizon=wall)
    plain = find_passes(iridium148, PRAGUE, REF_START_S, REF_END_S)
    hidden = find_passes(iridium148, masked, REF_START_S, REF_END_S)
    assert sum(p.duration_s for p in hidden) < sum(p.duration_s for p in plain)
    for p in hidden:  # at AOS and LOS the satellite sits on the mask
        for t, az in ((p.aos_s, p.aos_azimuth_deg), (p.los_s, p.los_azimuth_deg)):
            from leosteer.lookangles import look_angles

            la = look_angles(iridium148.satrec, masked, np.array([t]))
            if not p.partial:
                assert la.el_deg[0] == pytest.approx(masked.threshold_deg(az), abs=0.01)
