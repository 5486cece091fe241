"""The HTML report: self-contained, one row per pass, the verdict a glance needs, written
atomically, and loading in a real headless chromium with every picture and no errors."""

from __future__ import annotations

import base64
import json
import os
import re
import struct
from html.parser import HTMLParser
from pathlib import Path

import pytest

from leosteer import plots, report
from leosteer.errors import LeosteerError
from leosteer.passes import find_passes
from leosteer.rotator import preset
from leosteer.simulate import Scenario, WindowPlan, plan_passes
from leosteer.timescale import DAY_S, format_utc, parse_time_utc

from .conftest import PRAGUE

STRATEGIES = ("normal", "flip", "lead")
DAY_START_S = parse_time_utc("2023-03-24T00:00:00Z")
WINDOW_S = (DAY_START_S, DAY_START_S + DAY_S)
ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts"
CHROMIUM = Path(os.environ.get("LEOSTEER_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
PAGE_TIMEOUT_MS = 30_000


@pytest.fixture(scope="module")
def day_plan(iridium148) -> WindowPlan:
    """One day of IRIDIUM 148 over Prague, SPID RAS, 10 deg beam: 7 passes, one at 83 deg."""
    passes = find_passes(iridium148, PRAGUE, *WINDOW_S)
    return plan_passes(iridium148, PRAGUE, Scenario(preset("spid-ras"), 10.0), passes, STRATEGIES)


@pytest.fixture(scope="module")
def slow_plan(iridium148) -> WindowPlan:
    """The 83 deg pass with a 2 deg/s azimuth and a 6 deg beam: normal tracking must lose."""
    start = parse_time_utc("2023-03-24T02:45:00Z")
    passes = find_passes(iridium148, PRAGUE, start, start + 1800.0)
    caps = preset("spid-ras").replace(az_rate_deg_s=2.0)
    return plan_passes(iridium148, PRAGUE, Scenario(caps, 6.0), passes, STRATEGIES)


@pytest.fixture(scope="module")
def day_report(day_plan, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report") / "report"
    return report.write_report(
        day_plan, out, inputs={"elements": "iridium148_2023-085.tle"}, window_s=WINDOW_S
    )


class PageParser(HTMLParser):
    """The parts of the page the tests look at: images, links, pass-table rows."""

    def __init__(self) -> None:
        super().__init__()
        self.images: list[dict[str, str]] = []
        self.urls: list[str] = []
        self.pass_rows: list[dict[str, str]] = []
        self._table: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: v or "" for k, v in attrs}
        if tag == "img":
            self.images.append(a)
        self.urls += [a[k] for k in ("src", "href") if k in a]
        if tag == "table":
            self._table = a.get("id")
        if tag == "tr" and self._table == "passes":
            self.pass_rows.append(a)

    def handle_endtag(self, tag: str) -> None:
        if tag == "table":
            self._table = None


def parse(index: Path) -> PageParser:
    parser = PageParser()
    parser.feed(index.read_text(encoding="utf-8"))
    return parser


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_report_is_self_contained(day_report, day_plan):
    page = parse(day_report)
    expected_images = sum(1 + len(report.shown_strategies(pp, "normal")) for pp in day_plan.passes)
    assert len(page.images) == expected_images
    for img in page.images:
        assert img["src"].startswith("data:image/png;base64,")
        width, height = png_size(base64.b64decode(img["src"].split(",", 1)[1]))
        assert (width, height) == (int(img["width"]), int(img["height"]))
    remote = [u for u in page.urls if re.match(r"[a-z]+://", u)]
    assert remote == []


def test_report_has_one_row_per_pass_and_the_inputs(day_report, day_plan):
    page = parse(day_report)
    assert len(page.pass_rows) == 1 + len(day_plan.passes)  # the header row, then the passes
    text = day_report.read_text(encoding="utf-8")
    sat = day_plan.satellite
    for fact in (
        sat.name,
        str(sat.norad_id),
        format_utc(sat.epoch_s),
        "spid-ras",
        "10 deg (HPBW",
        "50.102778, 14.392222, 243 m",
        "iridium148_2023-085.tle",
    ):
        assert fact in text
    for pp in day_plan.passes:
        assert format_utc(pp.pass_.aos_s) in text


def test_plan_json_sits_beside_the_page(day_report, day_plan):
    data = json.loads((day_report.parent / "plan.json").read_text(encoding="utf-8"))
    assert data == json.loads(json.dumps(day_plan.to_dict()))


def test_elements_age_is_relative_to_the_window(day_plan):
    rows = report.describe_inputs(day_plan, WINDOW_S, {})
    epoch_s = day_plan.satellite.epoch_s
    start_day = (WINDOW_S[0] - epoch_s) / DAY_S
    assert f"starts {abs(start_day):.2f} days before the epoch" in rows["elements age"]
    assert start_day < 0  # the day planned lies before the elements' epoch (2023-03-26)


def test_a_pass_that_needs_another_strategy_is_highlighted(slow_plan, tmp_path):
    (pp,) = slow_plan.passes
    normal_s = pp.simulations["normal"].metrics.outage_s
    best_s = pp.simulations[pp.recommended].metrics.outage_s
    assert pp.recommended != "normal" and best_s < normal_s  # the physics the case relies on
    verdict, needs = report.pass_verdict(pp, "normal")
    assert needs
    assert f"normal loses {normal_s - best_s:.0f} s more" in verdict
    index = report.write_report(slow_plan, tmp_path / "r", inputs={})
    page = parse(index)
    assert page.pass_rows[1]["class"] == "needs"
    assert "1 needs another strategy than normal (#1)" in index.read_text(encoding="utf-8")


def test_passes_kept_by_normal_are_not_highlighted(day_plan):
    for pp in day_plan.passes:
        normal_s = pp.simulations["normal"].metrics.outage_s
        best_s = pp.simulations[pp.recommended].metrics.outage_s
        assert report.pass_verdict(pp, "normal")[1] == (best_s < normal_s)


def test_empty_window_gives_a_page(day_plan, tmp_path):
    empty = WindowPlan(day_plan.satellite, day_plan.station, day_plan.scenario, STRATEGIES)
    index = report.write_report(empty, tmp_path / "r", inputs={})
    assert len(parse(index).pass_rows) == 1
    assert "No passes in the window." in index.read_text(encoding="utf-8")


def test_interrupted_run_leaves_the_previous_report(slow_plan, tmp_path, monkeypatch):
    out = tmp_path / "report"
    index = report.write_report(slow_plan, out, inputs={})
    before = index.read_bytes()

    def broken(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "time_series_figure", broken)
    with pytest.raises(KeyboardInterrupt):
        report.write_report(slow_plan, out, inputs={})
    assert index.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]  # no staging left


def test_rewrite_replaces_the_previous_report(slow_plan, tmp_path):
    out = tmp_path / "report"
    report.write_report(slow_plan, out, inputs={"run": "marker-alpha"})
    report.write_report(slow_plan, out, inputs={"run": "marker-beta"})
    text = (out / "index.html").read_text(encoding="utf-8")
    assert "marker-beta" in text and "marker-alpha" not in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


def test_never_replaces_a_directory_with_other_files(slow_plan, tmp_path):
    out = tmp_path / "work"
    out.mkdir()
    (out / "notes.txt").write_text("keep me", encoding="utf-8")
    with pytest.raises(LeosteerError, match="other files than an earlier leosteer report"):
        report.write_report(slow_plan, out, inputs={})
    assert (out / "notes.txt").read_text(encoding="utf-8") == "keep me"


# ----------------------------------------------------------------------------------------------
# The page in a real browser


def no_browser(message: str) -> None:
    """Fail: CI must run this test. Skip only when asked to, on a machine without a browser."""
    message += "; or set LEOSTEER_ALLOW_NO_BROWSER=1 to skip this test"
    if os.environ.get("LEOSTEER_ALLOW_NO_BROWSER") == "1":
        pytest.skip(message)
    pytest.fail(message)


def launch_chromium(playwright):
    if not CHROMIUM.exists():
        no_browser(f"{CHROMIUM} is missing; install Debian's chromium (.ci/run does: apt-get install chromium)")
    return playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)


@pytest.mark.browser
def test_report_in_headless_chromium(day_report, day_plan):
    try:
        from playwright import sync_api
    except ImportError:
        no_browser("the playwright package is missing; pip install -e '.[dev]'")
    errors: list[str] = []
    with sync_api.sync_playwright() as pw:
        browser = launch_chromium(pw)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(day_report.as_uri(), wait_until="load", timeout=PAGE_TIMEOUT_MS)
            widths = page.eval_on_selector_all("img", "imgs => imgs.map(i => i.naturalWidth)")
            rows = page.locator("#passes tbody tr").count()
            ARTIFACTS.mkdir(exist_ok=True)
            shot = ARTIFACTS / "report.png"
            page.screenshot(path=str(shot), full_page=False)
        finally:
            browser.close()
    assert widths and min(widths) > 0
    assert len(widths) == len(parse(day_report).images)
    assert rows == len(day_plan.passes)
    assert errors == []
    assert shot.stat().st_size > 10_000
