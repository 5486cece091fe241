"""Shared fixtures: the reference data in ../shared and the reference case."""

from __future__ import annotations

from pathlib import Path

import pytest

from leosteer.elements import Satellite, read_elements
from leosteer.station import Station
from leosteer.timescale import parse_time_utc

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
CATALOG = SHARED_DATA / "catalog" / "celestrak_active_2023-03-26.txt"
TLE_DIR = SHARED_DATA / "tle"

PRAGUE = Station(50.10277778, 14.39222222, 243.0)
REF_START_S = parse_time_utc("2023-03-24T00:00:00Z")
REF_END_S = parse_time_utc("2023-03-27T00:00:00Z")


def require_shared() -> None:
    if not CATALOG.exists():
        pytest.fail(f"reference data missing: {SHARED_DATA} (the repo's sibling shared/ folder)")


@pytest.fixture(scope="session")
def targets() -> dict[str, Satellite]:
    require_shared()
    return {s.name: s for s in read_elements(TLE_DIR / "targets_2023-085.tle")}


@pytest.fixture(scope="session")
def iridium148(targets: dict[str, Satellite]) -> Satellite:
    return targets["IRIDIUM 148"]


@pytest.fixture(scope="session")
def catalog() -> list[Satellite]:
    require_shared()
    return read_elements(CATALOG)
