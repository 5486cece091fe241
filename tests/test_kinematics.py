"""Rotator kinematics: invariants as properties (never faster than the rate, never outside the
range), exact arrival times, and one axis at a time for sequential controllers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from leosteer.errors import RotatorError
from leosteer.kinematics import advance_axis, follow
from leosteer.rotator import RotatorCaps, load_rotator, preset

RATE_SLACK_DEG = 1e-9  # floating-point slack on "no faster than the rate"
ARRIVAL_TOLERANCE_S = 1e-6

rates = st.floats(0.2, 20.0)
accels = st.one_of(st.none(), st.floats(0.5, 50.0))


def caps_for(az_rate, el_rate, accel, motion="simultaneous", res=0.1):
    return RotatorCaps("test", -180.0, 540.0, 0.0, 180.0, az_rate, el_rate, accel, accel, res,
                       motion, 1.0, 0.0)


@settings(max_examples=60, deadline=None)
@given(az_rate=rates, el_rate=rates, accel=accels,
       motion=st.sampled_from(["simultaneous", "sequential"]),
       targets=st.lists(st.tuples(st.floats(-400.0, 700.0), st.floats(-30.0, 200.0)),
                        min_size=1, max_size=12),
       seed=st.integers(0, 2**31))
@example(az_rate=4.5, el_rate=4.5, accel=2.0, motion="simultaneous",
         targets=[(530.0, 170.0), (-170.0, 5.0)], seed=1)
def test_never_faster_than_the_rate_nor_outside_the_range(az_rate, el_rate, accel, motion,
                                                          targets, seed):
    caps = caps_for(az_rate, el_rate, accel, motion)
    rng = np.random.default_rng(seed)
    cmd_t = np.sort(rng.uniform(0.0, 60.0, len(targets)))
    cmd_az = np.array([t[0] for t in targets])
    cmd_el = np.array([t[1] for t in targets])
    sample_t = np.linspace(0.0, 90.0, 901)
    az, el, *_ = follow(caps, cmd_t, cmd_az, cmd_el, sample_t, 0.0, 45.0)
    dt = np.diff(sample_t)
    assert np.all(np.abs(np.diff(az)) <= az_rate * dt + RATE_SLACK_DEG)
    assert np.all(np.abs(np.diff(el)) <= el_rate * dt + RATE_SLACK_DEG)
    assert az.min() >= caps.az_min_deg and az.max() <= caps.az_max_deg
    assert el.min() >= caps.el_min_deg and el.max() <= caps.el_max_deg
    if accel is not None:  # velocity changes no faster than the acceleration (fine sampling)
        v = np.diff(az) / dt
        assert np.all(np.abs(np.diff(v)) <= accel * dt[1:] * 2 + 1e-6)


@settings(max_examples=80, deadline=None)
@given(distance=st.floats(0.01, 500.0), rate=rates, accel=accels)
def test_reachable_target_reached_in_the_expected_time(distance, rate, accel):
    amax = math.inf if accel is None else accel
    if accel is None:
        expected = distance / rate
    elif distance >= rate * rate / accel:  # trapezoid: accelerate, cruise, decelerate
        expected = distance / rate + rate / accel
    else:  # triangle: never reaches the rate
        expected = 2.0 * math.sqrt(distance / accel)
    p, v, used, travel = advance_axis(0.0, 0.0, distance, rate, amax, expected + 10.0)
    assert p == distance and v == 0.0
    assert used == pytest.approx(expected, abs=ARRIVAL_TOLERANCE_S, rel=1e-9)
    assert travel == pytest.approx(distance, rel=1e-9)
    # and not a moment earlier
    p_early, *_ = advance_axis(0.0, 0.0, distance, rate, amax, expected * 0.99)
    assert p_early < distance


def test_halfway_after_half_the_time_at_constant_rate():
    caps = preset("spid-ras")
    t = np.array([0.0, 20.0, 40.0, 60.0])
    az, el, sent, trav_az, _ = follow(caps, [0.0], [180.0], [0.0], t, 0.0, 0.0)
    np.testing.assert_allclose(az, [0.0, 90.0, 180.0, 180.0])
    assert sent.tolist() == [True] and trav_az == pytest.approx(180.0)


@settings(max_examples=40, deadline=None)
@given(d_az=st.floats(5.0, 200.0), d_el=st.floats(5.0, 80.0), rate=rates)
def test_sequential_motion_moves_one_axis_at_a_time(d_az, d_el, rate):
    caps = caps_for(rate, rate, None, "sequential", res=0.01)
    t = np.linspace(0.0, (d_az + d_el) / rate + 5.0, 2001)
    az, el, *_ = follow(caps, [0.0], [d_az], [d_el], t, 0.0, 0.0)
    moving_az = np.abs(np.diff(az)) > 1e-12
    moving_el = np.abs(np.diff(el)) > 1e-12
    assert np.count_nonzero(moving_az & moving_el) <= 1  # only the step that hands over
    first = "az" if d_az >= d_el else "el"
    k_az, k_el = np.argmax(moving_az), np.argmax(moving_el)
    assert (k_az < k_el) == (first == "az")
    assert az[-1] == pytest.approx(round(d_az / 0.01) * 0.01)
    assert el[-1] == pytest.approx(round(d_el / 0.01) * 0.01)


def test_tolerance_suppresses_small_commands():
    caps = preset("spid-ras").replace(tolerance_deg=3.0)
    cmd_t = np.arange(10.0)
    cmd_az = np.arange(10.0)  # one degree a second
    _, _, sent, _, _ = follow(caps, cmd_t, cmd_az, np.zeros(10), cmd_t, 0.0, 0.0)
    assert sent.tolist() == [True, False, False, False, True, False, False, False, True, False]


def test_commands_are_quantised_to_the_resolution():
    caps = preset("spid-ras")  # 1 deg
    az, el, *_ = follow(caps, [0.0], [12.4], [33.6], [100.0], 0.0, 0.0)
    assert (az[0], el[0]) == (12.0, 34.0)


@pytest.mark.parametrize("kwargs, fragment", [
    ({"az_rate_deg_s": 0.0}, "azimuth rate"),
    ({"el_rate_deg_s": -1.0}, "elevation rate"),
    ({"resolution_deg": 0.0}, "resolution"),
    ({"az_min_deg": 100.0, "az_max_deg": 0.0}, "inverted"),
    ({"cycle_s": 0.0}, "controller cycle"),
    ({"motion": "diagonal"}, "motion"),
])
def test_bad_rotator_values_are_refused_with_the_range(kwargs, fragment):
    with pytest.raises(RotatorError, match=fragment):
        preset("spid-ras").replace(**kwargs)


def test_unknown_preset_lists_presets():
    with pytest.raises(RotatorError, match="spid-ras"):
        load_rotator("spid-rsa")


def test_rotator_from_toml(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('[rotator]\nbase = "spid-ras"\naz_rate_deg_s = 2.0\n')
    caps = load_rotator(str(f))
    assert caps.az_rate_deg_s == 2.0 and caps.el_max_deg == 180.0
    bad = tmp_path / "bad.toml"
    bad.write_text("[rotator]\naz_rate_deg_s = = 2\n")
    with pytest.raises(RotatorError, match=r"bad.toml: malformed TOML.*line 2"):
        load_rotator(str(bad))
