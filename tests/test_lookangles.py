"""Look angles against skyfield's own (sat - station).at(t).altaz(), an independent path."""

from __future__ import annotations

import numpy as np
import pytest
from skyfield.api import EarthSatellite, wgs84

from leosteer.lookangles import error_reason, look_angles, look_angles_many
from leosteer.station import Station
from leosteer.timescale import parse_time_utc, skyfield_times, skyfield_timescale

from .conftest import PRAGUE

ANGLE_TOLERANCE_DEG = 1e-3  # the bound: a thousandth of a degree
RANGE_TOLERANCE_KM = 1e-3  # one metre
RANGE_RATE_TOLERANCE_KM_S = 1e-5  # 1 cm/s


def skyfield_altaz(sat, station: Station, t_s: np.ndarray):
    es = EarthSatellite(sat.line1, sat.line2, ts=skyfield_timescale())
    topos = wgs84.latlon(station.latitude_deg, station.longitude_deg, station.altitude_m)
    alt, az, dist = (es - topos).at(skyfield_times(t_s)).altaz()
    return az.degrees, alt.degrees, dist.km


def separation_deg(az1, el1, az2, el2):
    """Great-circle angle, so that azimuth near the zenith is not over-weighted."""
    a1, e1, a2, e2 = (np.radians(x) for x in (az1, el1, az2, el2))
    c = np.sin(e1) * np.sin(e2) + np.cos(e1) * np.cos(e2) * np.cos(a1 - a2)
    s = np.hypot(np.cos(e2) * np.sin(a1 - a2),
                 np.cos(e1) * np.sin(e2) - np.sin(e1) * np.cos(e2) * np.cos(a1 - a2))
    return np.degrees(np.arctan2(s, c))


def check_against_skyfield(sat, station: Station, t_s: np.ndarray) -> None:
    la = look_angles(sat.satrec, station, t_s)
    az, el, rng = skyfield_altaz(sat, station, t_s)
    assert np.max(np.abs(la.el_deg - el)) < ANGLE_TOLERANCE_DEG
    assert np.max(separation_deg(la.az_deg, la.el_deg, az, el)) < ANGLE_TOLERANCE_DEG
    low = el < 85.0  # azimuth itself is well defined away from the zenith
    d_az = (la.az_deg - az + 180.0) % 360.0 - 180.0
    assert np.max(np.abs(d_az[low])) < ANGLE_TOLERANCE_DEG
    assert np.max(np.abs(la.range_km - rng)) < RANGE_TOLERANCE_KM


@pytest.mark.parametrize("name", ["IRIDIUM 148", "LUCKY-7", "ASTROCAST 0.2"])
def test_reference_satellites_match_skyfield(targets, name):
    t = parse_time_utc("2023-03-24T00:00:00Z") + np.arange(0.0, 3 * 86400.0, 13.7)
    check_against_skyfield(targets[name], PRAGUE, t)


def test_fifty_random_catalog_satellites_match_skyfield(catalog):
    rng = np.random.default_rng(20230326)
    picks = rng.choice(len(catalog), size=50, replace=False)
    stations = [PRAGUE, Station(-33.9, 18.4, 10.0), Station(78.2, 15.6, 400.0)]
    for n, i in enumerate(picks):
        sat = catalog[int(i)]
        t = sat.epoch_s + np.sort(rng.uniform(-86400.0, 86400.0, 200))
        check_against_skyfield(sat, stations[n % 3], t)


def test_range_rate_matches_skyfield(iridium148):
    t = parse_time_utc("2023-03-24T02:53:00Z") + np.arange(0.0, 900.0, 5.0)
    la = look_angles(iridium148.satrec, PRAGUE, t)
    es = EarthSatellite(iridium148.line1, iridium148.line2, ts=skyfield_timescale())
    topos = wgs84.latlon(PRAGUE.latitude_deg, PRAGUE.longitude_deg, PRAGUE.altitude_m)
    *_, range_rate = (es - topos).at(skyfield_times(t)).frame_latlon_and_rates(topos)
    assert np.max(np.abs(la.range_rate_km_s - range_rate.km_per_s)) < RANGE_RATE_TOLERANCE_KM_S


def test_many_satellites_equal_one_at_a_time(targets):
    sats = list(targets.values())
    t = parse_time_utc("2023-03-25T00:00:00Z") + np.arange(0.0, 7200.0, 10.0)
    many = look_angles_many([s.satrec for s in sats], PRAGUE, t)
    assert many.el_deg.shape == (3, t.size)
    for k, sat in enumerate(sats):
        one = look_angles(sat.satrec, PRAGUE, t)
        np.testing.assert_allclose(many.el_deg[k], one.el_deg, atol=1e-9)
        np.testing.assert_allclose(many.az_deg[k], one.az_deg, atol=1e-9)


def test_sgp4_failures_come_back_as_masked_samples(targets):
    """A high-drag cubesat propagated years ahead decays: samples carry the reason, no raise."""
    sat = targets["ASTROCAST 0.2"]
    t = sat.epoch_s + np.array([0.0, 3600.0, 2 * 365.25 * 86400.0])
    la = look_angles(sat.satrec, PRAGUE, t)
    assert la.valid[:2].all()
    assert not la.valid[2]
    assert error_reason(int(la.error[2]))


DENSE_ANGLE_TOLERANCE_DEG = 1e-4  # Hermite interpolation between SGP4 nodes, against SGP4 itself
DENSE_RANGE_TOLERANCE_KM = 5e-5  # 5 cm
DENSE_RANGE_RATE_TOLERANCE_KM_S = 5e-5  # 5 cm/s: SGP4's velocity is not exactly d(position)/dt


@pytest.mark.parametrize("name", ["IRIDIUM 148", "LUCKY-7", "ASTROCAST 0.2"])
def test_dense_track_matches_per_sample_sgp4(targets, name):
    from leosteer.lookangles import look_angles_dense

    sat = targets[name]
    t = sat.epoch_s + np.arange(0.0, 86400.0, 1.0)
    exact = look_angles(sat.satrec, PRAGUE, t)
    dense = look_angles_dense(sat.satrec, PRAGUE, t)
    assert np.max(np.abs(exact.el_deg - dense.el_deg)) < DENSE_ANGLE_TOLERANCE_DEG
    assert np.max(separation_deg(exact.az_deg, exact.el_deg, dense.az_deg, dense.el_deg)
                  ) < DENSE_ANGLE_TOLERANCE_DEG
    assert np.max(np.abs(exact.range_km - dense.range_km)) < DENSE_RANGE_TOLERANCE_KM
    assert np.max(np.abs(exact.range_rate_km_s - dense.range_rate_km_s)
                  ) < DENSE_RANGE_RATE_TOLERANCE_KM_S
    unit = dense.enu_unit
    assert unit is not None
    np.testing.assert_allclose(np.linalg.norm(unit, axis=1), 1.0, atol=1e-12)


def test_dense_track_keeps_sgp4_failures_per_sample(targets):
    from leosteer.lookangles import look_angles_dense

    sat = targets["ASTROCAST 0.2"]
    t = sat.epoch_s + 2 * 365.25 * 86400.0 + np.arange(0.0, 600.0, 1.0)
    assert not look_angles_dense(sat.satrec, PRAGUE, t).valid.any()
