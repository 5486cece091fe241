"""Regenerate README.md from docs/README.in.md with real outputs (run: .venv/bin/python docs/build_readme.py).

The test suite checks that README.md's figures and make-run block match fresh runs, so the README
never drifts from what the tool prints.
"""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAKE_RUN = ROOT / "docs" / "make_run.args"
EXTRA = ["docs/optimal.md", "docs/survey.md", "docs/hardware.md"]


def leosteer(*args: str) -> str:
    cmd = [sys.executable, "-m", "leosteer", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT)
    return proc.stdout + proc.stderr


def totals(criterion: str) -> float:
    out = leosteer("plan", "--satellite", "IRIDIUM 148", "--station", "50.10277778,14.39222222,243",
                   "--start", "2023-03-24T00:00:00Z", "--end", "2023-03-27T00:00:00Z",
                   "--rotator", "spid-ras", "--beamwidth", "10", "--strategies", "normal",
                   "--criterion", criterion, "--format", "json")
    return json.loads(out)["totals"]["normal"]["outage_s"]


def main() -> None:
    text = (ROOT / "docs" / "README.in.md").read_text()
    run_out = leosteer(*shlex.split(MAKE_RUN.read_text()))
    extra = "".join((ROOT / p).read_text().rstrip() + "\n\n" for p in EXTRA if (ROOT / p).exists())
    yaesu = leosteer(*shlex.split(re.search(r"^\$ leosteer (.*--rotator yaesu-g5500.*)$", text,
                                            re.M).group(1)))
    text = (text.replace("@MAKE_RUN_OUTPUT@", run_out.rstrip())
            .replace("@YAESU_OUTPUT@", yaesu.rstrip())
            .replace("@TRUE_TOTAL@", f"{totals('angle'):g}")
            .replace("@AXIS_TOTAL@", f"{totals('per-axis'):g}")
            .replace("@EXTRA_SECTIONS@\n", extra)
            .replace("@SPEED_TABLE@", (ROOT / "docs" / "speed.md").read_text().rstrip()))
    (ROOT / "README.md").write_text(text)


if __name__ == "__main__":
    main()
