"""The README's promises: the two set-up commands first, and examples and figures that are
true of the current code (they are re-run here)."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest

from leosteer.cli import run

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_readme_opens_with_the_two_commands():
    first_block = README.split("```")[1]
    assert "make run" in first_block and "make test" in first_block


def test_make_run_output_is_the_real_output(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the report (if any) goes to a scratch folder
    args = shlex.split((ROOT / "docs" / "make_run.args").read_text())
    assert run(args) == 0
    out, err = capsys.readouterr()
    block = re.search(r"<!-- make-run-output -->\n```text\n(.*?)\n```", README, re.S)
    assert block, "README lacks the make-run output block"
    assert (out + err).rstrip() == block.group(1)


def test_makefile_runs_the_documented_command():
    makefile = (ROOT / "Makefile").read_text()
    assert "docs/make_run.args" in makefile


EXAMPLES = re.findall(r"^\$ leosteer (.+)$", README, re.M)


@pytest.mark.parametrize("example", EXAMPLES)
def test_readme_examples_run(capsys, example, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run(shlex.split(example)) == 0
    capsys.readouterr()


def test_readme_totals_are_measured(capsys):
    figures = {}
    for criterion in ("angle", "per-axis"):
        assert run(["plan", "--satellite", "IRIDIUM 148", "--station",
                    "50.10277778,14.39222222,243", "--start", "2023-03-24T00:00:00Z",
                    "--end", "2023-03-27T00:00:00Z", "--rotator", "spid-ras", "--beamwidth",
                    "10", "--strategies", "normal", "--criterion", criterion,
                    "--format", "json"]) == 0
        figures[criterion] = json.loads(capsys.readouterr().out)["totals"]["normal"]["outage_s"]
    assert f"`normal` loses **{figures['angle']:g} s**" in README
    assert f'"loses" **{figures["per-axis"]:g} s**' in README
    assert figures["per-axis"] > figures["angle"]


def test_yaesu_example_output_is_the_real_output(capsys):
    command = re.search(r"^\$ leosteer (.*--rotator yaesu-g5500.*)$", README, re.M).group(1)
    assert run(shlex.split(command)) == 0
    out, err = capsys.readouterr()
    block = re.search(r"<!-- yaesu-output -->\n```text\n(.*?)\n```", README, re.S)
    assert (out + err).rstrip() == block.group(1)


def _indented_command(text: str, start: str) -> list[str]:
    """The indented (4-space) shell command beginning with `start`, continuation lines joined."""
    block = re.search(r"^    (" + re.escape(start) + r".*?)(?:\n\n|\Z)", text, re.M | re.S)
    assert block, start
    return shlex.split(block.group(1).replace("\\\n", " "))[1:]


def test_optimal_example_figures_are_measured(capsys):
    """The README's table of lost seconds on the 83-degree pass at 2 deg/s is a real run."""
    args = _indented_command(README, "leosteer plan --satellite \"IRIDIUM 148\" --station "
                                     "50.10277778,14.39222222,243 \\\n        --start "
                                     "2023-03-24T02:50:00Z")
    assert run([*args, "--format", "json"]) == 0
    (p,) = json.loads(capsys.readouterr().out)["passes"]
    for name in ("normal", "flip", "optimal"):
        assert f"| {name} | {p['strategies'][name]['outage_s']:g} |" in README
    lead = p["strategies"]["lead"]
    assert f"| lead ({lead['lead_s']:g} s) | {lead['outage_s']:g} |" in README
