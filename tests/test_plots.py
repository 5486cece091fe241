"""Pictures: produced, the expected size, not blank, drawn where the antenna really points, and
two reference plots equal to committed baselines within a stated RMS tolerance.

The reference plots use command plans built here (not the strategies module's, which evolves):
IRIDIUM 148's 83 deg pass over Prague on 2023-03-24, a SPID RAS slowed to 2 deg/s in azimuth
so that chasing the satellite through culmination loses seconds, and a hand-made flip that works
over the zenith. Regenerate the baselines with LEOSTEER_UPDATE_BASELINE=1 after a deliberate
change to the pictures, and look at them before committing.
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib.image as mpimg
import matplotlib.style as mplstyle
import numpy as np
import pytest
from matplotlib.testing.compare import compare_images

from leosteer import plots
from leosteer.antenna import joint_to_sky
from leosteer.errors import LeosteerError
from leosteer.passes import find_passes
from leosteer.rotator import preset
from leosteer.simulate import PassSimulator, Scenario, Simulation
from leosteer.station import HorizonMask
from leosteer.strategies import CommandPlan
from leosteer.timescale import parse_time_utc

from .conftest import PRAGUE

BASELINE_DIR = Path(__file__).resolve().parent / "baseline"
UPDATE_BASELINE = os.environ.get("LEOSTEER_UPDATE_BASELINE") == "1"
# RMS over all pixels on the 0..255 scale. The same matplotlib renders these plots to RMS 0;
# another FreeType or anti-aliasing moves text edges by a pixel, typically well below 1. The
# smallest real change tested, 34 s of track drawn in the wrong colour, scores 3.3
# (test_tolerance_sees_a_real_change).
BASELINE_RMS_TOLERANCE = 2.0
BEAMWIDTH_DEG = 10.0
SLOW_SPID = preset("spid-ras").replace(az_rate_deg_s=2.0)
MIN_PIXEL_STD = 0.05  # a blank (one-colour) picture has 0; these plots are around 0.2
ANGLE_TOLERANCE_DEG = 1e-9


@pytest.fixture(scope="module")
def simulator(iridium148) -> PassSimulator:
    start = parse_time_utc("2023-03-24T02:45:00Z")
    (pass_,) = find_passes(iridium148, PRAGUE, start, start + 1800.0)
    assert pass_.max_elevation_deg > 80.0  # the reference overhead pass
    return PassSimulator(iridium148, PRAGUE, Scenario(SLOW_SPID, BEAMWIDTH_DEG), pass_)


def chase_plan(sim: PassSimulator) -> CommandPlan:
    """Point at the satellite, azimuth unwrapped onto 0..360 at AOS (no overlap needed)."""
    az, el = sim.target_sky(sim.cmd_t_s)
    az = np.degrees(np.unwrap(np.radians(az)))
    return CommandPlan("normal", sim.cmd_t_s, az, el)


def zenith_flip_plan(sim: PassSimulator) -> CommandPlan:
    """Work in the vertical plane of the AOS azimuth: of (az, el) and (az + 180, 180 - el)
    take the one whose azimuth is within 90 deg of that plane, so el runs 0..180."""
    az, el = sim.target_sky(sim.cmd_t_s)
    plane = az[0]
    far = np.abs((az - plane + 180.0) % 360.0 - 180.0) > 90.0
    az_axis = np.where(far, az + 180.0, az)
    az_axis = plane + (az_axis - plane + 180.0) % 360.0 - 180.0
    return CommandPlan("flip", sim.cmd_t_s, az_axis, np.where(far, 180.0 - el, el), geometry="flip")


@pytest.fixture(scope="module")
def sims(simulator) -> dict[str, Simulation]:
    out = {
        "normal": simulator.run(chase_plan(simulator)),
        "flip": simulator.run(zenith_flip_plan(simulator)),
    }
    assert out["normal"].metrics.outage_s > 0.0  # the slow azimuth must lag at culmination
    assert out["flip"].antenna_el_deg.max() > 90.0
    return out


def pixels(path: Path) -> np.ndarray:
    return mpimg.imread(path)


def assert_picture(path: Path, size_in: tuple[float, float]) -> None:
    img = pixels(path)
    expected = (round(size_in[1] * plots.DPI), round(size_in[0] * plots.DPI))
    assert img.shape[:2] == expected
    assert float(img[..., :3].std()) > MIN_PIXEL_STD


def test_time_series_png_has_the_size_and_content(sims, simulator, tmp_path):
    fig = plots.time_series_figure(sims["normal"], simulator.pass_, BEAMWIDTH_DEG, "ref")
    assert f"{sims['normal'].metrics.outage_s:.0f} s lost" in fig.get_suptitle()
    path = plots.save_figure(fig, tmp_path / "ts.png")
    assert_picture(path, plots.TIME_SERIES_SIZE_IN)


def test_sky_plot_png_has_the_size_and_content(sims, simulator, tmp_path):
    fig = plots.sky_plot_figure(sims, simulator.pass_, BEAMWIDTH_DEG, "ref")
    path = plots.save_figure(fig, tmp_path / "sky.png")
    assert_picture(path, plots.SKY_PLOT_SIZE_IN)


@pytest.mark.parametrize(("suffix", "magic"), [(".svg", b"<?xml"), (".pdf", b"%PDF")])
def test_save_figure_picks_the_format_by_suffix(sims, simulator, tmp_path, suffix, magic):
    fig = plots.sky_plot_figure(sims, simulator.pass_, BEAMWIDTH_DEG, "ref")
    path = plots.save_figure(fig, tmp_path / f"sky{suffix}")
    assert path.read_bytes().startswith(magic)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left
    assert not fig.axes  # the figure was cleared


def test_save_figure_rejects_an_unknown_suffix(tmp_path):
    fig = plots.new_figure((2.0, 2.0))
    with pytest.raises(LeosteerError, match=r"\.png, \.svg or \.pdf"):
        plots.save_figure(fig, tmp_path / "picture.jpg")
    assert list(tmp_path.iterdir()) == []


def test_target_in_axis_angles_is_the_target_on_the_antennas_branch(sims):
    for sim in sims.values():
        t_az, t_el = plots.target_in_axis_angles(sim)
        sky_az, sky_el = joint_to_sky(t_az, t_el)
        d_az = (sky_az - sim.target_az_deg + 180.0) % 360.0 - 180.0
        assert np.abs(d_az).max() < ANGLE_TOLERANCE_DEG
        assert np.abs(sky_el - sim.target_el_deg).max() < ANGLE_TOLERANCE_DEG
        cmd_az, cmd_el = plots.command_in_force(sim)
        assert np.all(np.abs(t_az - cmd_az) <= 180.0)
        assert np.array_equal(t_el > 90.0, cmd_el > 90.0)


def test_target_keeps_an_overlap_branch(sims):
    sim = sims["normal"]
    shifted_plan = CommandPlan(
        "normal", sim.plan.cmd_t_s, sim.plan.cmd_az_deg + 360.0, sim.plan.cmd_el_deg
    )
    shifted = Simulation(**{**sim.__dict__, "plan": shifted_plan})
    t_az, _ = plots.target_in_axis_angles(shifted)
    base_az, _ = plots.target_in_axis_angles(sim)
    assert np.allclose(t_az, base_az + 360.0)


def test_sky_plot_draws_the_flip_where_it_points(sims, simulator):
    fig = plots.sky_plot_figure(sims, simulator.pass_, BEAMWIDTH_DEG, "ref")
    (line,) = [ln for ln in fig.axes[0].lines if ln.get_label().startswith("antenna flip")]
    r = np.asarray(line.get_ydata(), float)
    _, sky_el = joint_to_sky(sims["flip"].antenna_az_deg, sims["flip"].antenna_el_deg)
    assert np.allclose(r, 90.0 - sky_el)
    assert r.min() >= 0.0  # never "beyond the zenith" on the plot


def test_polar_track_crossing_north_has_no_jump():
    theta, _ = plots.polar_track([350.0, 355.0, 0.0, 5.0], [10.0, 11.0, 12.0, 13.0])
    assert np.abs(np.diff(np.degrees(theta))).max() < 10.0


def test_sky_plot_shows_a_horizon_mask(sims, simulator):
    mask = HorizonMask((0.0, 180.0), (5.0, 15.0))
    fig = plots.sky_plot_figure(sims, simulator.pass_, BEAMWIDTH_DEG, "ref", horizon=mask)
    labels = [a.get_label() for a in fig.axes[0].collections]
    assert "horizon mask" in labels


def test_heatmap(tmp_path):
    values = np.arange(12.0).reshape(3, 4)
    fig = plots.heatmap_figure(
        values,
        [1, 2, 3, 4],
        [10, 20, 30],
        "beamwidth (deg)",
        "rate (deg/s)",
        "outage",
        "outage (s)",
    )
    path = plots.save_figure(fig, tmp_path / "heat.png")
    assert float(pixels(path)[..., :3].std()) > MIN_PIXEL_STD
    with pytest.raises(LeosteerError, match="shape"):
        plots.heatmap_figure(values.T, [1, 2, 3, 4], [10, 20, 30], "x", "y", "t", "c")


def test_write_pass_plots(sims, simulator, tmp_path):
    paths = plots.write_pass_plots(sims, simulator.pass_, 3, BEAMWIDTH_DEG, tmp_path, fmt="png")
    assert [p.name for p in paths] == ["pass03_sky.png", "pass03_normal.png", "pass03_flip.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)
    with pytest.raises(LeosteerError, match="png, svg or pdf"):
        plots.write_pass_plots(sims, simulator.pass_, 3, BEAMWIDTH_DEG, tmp_path, fmt="gif")


# ----------------------------------------------------------------------------------------------
# Baseline images


def reference_figures(sims, simulator) -> dict[str, plots.Figure]:
    title = plots.pass_title(simulator.pass_, 2)
    return {
        "sky_plot_pass2.png": plots.sky_plot_figure(
            sims, simulator.pass_, BEAMWIDTH_DEG, title, highlight="normal"
        ),
        "time_series_pass2_normal.png": plots.time_series_figure(
            sims["normal"], simulator.pass_, BEAMWIDTH_DEG, title
        ),
    }


@pytest.mark.parametrize("name", ["sky_plot_pass2.png", "time_series_pass2_normal.png"])
def test_matches_the_baseline(sims, simulator, tmp_path, name):
    target = BASELINE_DIR / name if UPDATE_BASELINE else tmp_path / name
    with mplstyle.context("default"):  # no matplotlibrc of the machine's
        actual = plots.save_figure(reference_figures(sims, simulator)[name], target)
    if UPDATE_BASELINE:
        pytest.skip(f"baseline {name} written")
    result = compare_images(str(BASELINE_DIR / name), str(actual), BASELINE_RMS_TOLERANCE)
    assert result is None, result


def test_tolerance_sees_a_real_change(sims, simulator, tmp_path):
    """The same sky plot with the normal strategy's outage recoloured as in beam (the only
    change: a short stretch of track at culmination) must fail the comparison."""
    normal = sims["normal"]
    lost_s = float(np.count_nonzero(~normal.in_beam))
    hidden = Simulation(**{**normal.__dict__, "in_beam": np.ones_like(normal.in_beam)})
    with mplstyle.context("default"):
        fig = plots.sky_plot_figure(
            {**sims, "normal": hidden},
            simulator.pass_,
            BEAMWIDTH_DEG,
            plots.pass_title(simulator.pass_, 2),
            highlight="normal",
        )
        actual = plots.save_figure(fig, tmp_path / "changed.png")
    result = compare_images(
        str(BASELINE_DIR / "sky_plot_pass2.png"), str(actual), BASELINE_RMS_TOLERANCE
    )
    assert result is not None, f"{lost_s:.0f} s of recoloured track went unnoticed"
