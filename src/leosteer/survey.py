"""Catalog- and network-scale surveys: every pass of every satellite over every station.

The work is cut into tasks of one batch of satellites (shipped as TLE lines, plain strings) and
one station. A task finds its passes with `passes.find_passes_many` (vectorised over the batch)
and simulates each pass, so memory follows the batch size and the longest pass, not the catalog
or the window. Tasks run in this process or on a Dask cluster; either way the same function runs
on the same batches, so the results are the same table.

One code path for one pass and for a million: every pass runs through `simulate.PassSimulator`,
exactly as `plan_pass` runs it; tests/test_survey.py checks the outage seconds and
recommendations against `plan_pass`.
"""

from __future__ import annotations

import contextlib
import csv
import logging
import os
import shutil
import urllib.parse
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from sgp4.api import SatrecArray

from . import elements
from .elements import Satellite
from .errors import ElementsError, LeosteerError, StationError
from .lookangles import error_reason
from .passes import Pass, find_passes_many
from .rotator import RotatorCaps, load_rotator
from .simulate import PassSimulator, Scenario, recommend
from .station import Station
from .timescale import jd_utc_split

log = logging.getLogger(__name__)

TleRecord = tuple[str, str, str]  # name, line 1, line 2
FAST_STRATEGIES = ("normal", "flip")
DEFAULT_SURVEY_STRATEGIES = ("normal", "flip")
WORKER_MMAP_THRESHOLD_BYTES = 32 * 2**20
DEFAULT_BATCH_SATS = 64  # one task: small enough that two workers finish close together
SUMMARY_NAME = "_summary.csv"  # '_' so that pyarrow's dataset readers skip it


# ----------------------------------------------------------------------------------------------
# Inputs


@dataclass(frozen=True)
class SurveyStation:
    """A named station with its own rotator and antenna."""

    name: str
    station: Station
    scenario: Scenario


@dataclass(frozen=True)
class Catalog:
    records: tuple[TleRecord, ...]
    skipped: tuple[str, ...]  # one message per malformed or decayed entry


def record_of(sat: Satellite) -> TleRecord:
    """A satellite as plain TLE lines (OMM records are exported to TLE by sgp4)."""
    if sat.line1 is not None and sat.line2 is not None:
        return (sat.name, sat.line1, sat.line2)
    from sgp4.exporter import export_tle

    line1, line2 = export_tle(sat.satrec)
    return (sat.name, line1, line2)


def satellites_of(records: Iterable[TleRecord]) -> list[Satellite]:
    text = "\n".join(f"{name}\n{l1}\n{l2}" for name, l1, l2 in records)
    return elements.parse_tle(text, "survey batch") if text else []


def load_catalog(path: str | Path, start_s: float, end_s: float, strict: bool = False) -> Catalog:
    """Read a catalog; skip (or, strict, refuse) malformed entries and decayed satellites."""
    skipped: list[str] = []
    if strict:
        sats = elements.read_elements(path, strict=True)
    else:
        sats, skipped = _read_lenient(Path(path))
    sats, decayed = screen_decayed(sats, start_s, end_s)
    if decayed and strict:
        raise ElementsError(f"{decayed[0]}; leave out --strict to skip such satellites")
    # Round-trip through TLE lines so that this process and the workers build the same Satrecs.
    records = tuple(record_of(s) for s in sats)
    return Catalog(records, tuple(skipped) + tuple(decayed))


def _read_lenient(path: Path) -> tuple[list[Satellite], list[str]]:
    text = elements._read_text(path)
    if elements._sniff_format(path, text) == "tle":
        sats, messages = elements.parse_tle_lenient(text, path.name)
        elements._require_some(sats, path.name, messages)
        return sats, messages
    return elements.read_elements(path, strict=False), []  # OMM: sgp4 logs each skip itself


def screen_decayed(
    sats: Sequence[Satellite], start_s: float, end_s: float
) -> tuple[list[Satellite], list[str]]:
    """Satellites whose SGP4 fails at the window's start, middle or end are left out."""
    if not sats:
        return [], []
    t = np.array([start_s, 0.5 * (start_s + end_s), end_s])
    jd, fr = jd_utc_split(t)
    err, _, _ = SatrecArray([s.satrec for s in sats]).sgp4(jd, fr)
    bad = np.flatnonzero(np.any(err != 0, axis=1))
    messages = [
        f"{sats[i].name} ({sats[i].norad_id}): SGP4 fails in the window: "
        f"{error_reason(int(err[i][err[i] != 0][0]))}"
        for i in bad.tolist()
    ]
    bad_set = set(bad.tolist())
    return [s for i, s in enumerate(sats) if i not in bad_set], messages


_STATION_COLUMNS = {
    "name": ("name", "station"),
    "latitude": ("latitude", "latitude_deg", "lat"),
    "longitude": ("longitude", "longitude_deg", "lon"),
    "altitude": ("altitude", "altitude_m", "alt"),
    "rotator": ("rotator",),
    "beamwidth": ("beamwidth", "beamwidth_deg"),
}


def _column(row: dict[str, str], key: str) -> str | None:
    for alias in _STATION_COLUMNS[key]:
        value = row.get(alias)
        if value is not None and value.strip():
            return value.strip()
    return None


def load_stations(
    path: str | Path, default: Scenario, min_elevation_deg: float = 0.0
) -> list[SurveyStation]:
    """A CSV with name, latitude, longitude, altitude and optional rotator, beamwidth columns."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (FileNotFoundError, IsADirectoryError, UnicodeDecodeError):
        raise StationError(
            f"station list {str(p)!r} is not a readable CSV file; check --stations"
        ) from None
    reader = csv.DictReader(text.splitlines())
    header = [h.strip().lower() for h in reader.fieldnames or []]
    reader.fieldnames = header
    missing = [
        k
        for k in ("name", "latitude", "longitude")
        if not any(a in header for a in _STATION_COLUMNS[k])
    ]
    if missing:
        raise StationError(
            f"{p.name} lacks the column(s) {', '.join(missing)}; its header must "
            "be name,latitude,longitude,altitude[,rotator,beamwidth]"
        )
    out: list[SurveyStation] = []
    for lineno, row in enumerate(reader, start=2):
        if not any((v or "").strip() for v in row.values()):
            continue
        out.append(_station_row(row, p.name, lineno, default, min_elevation_deg))
    names = [s.name for s in out]
    if not out or len(set(names)) != len(names):
        raise StationError(f"{p.name} must list at least one station, each name once")
    return out


def _station_row(
    row: dict[str, str], source: str, lineno: int, default: Scenario, min_elevation_deg: float
) -> SurveyStation:
    name = _column(row, "name")
    try:
        lat = float(_column(row, "latitude") or "nan")
        lon = float(_column(row, "longitude") or "nan")
        alt = float(_column(row, "altitude") or 0.0)
        beam = _column(row, "beamwidth")
        beamwidth = float(beam) if beam else default.beamwidth_deg
    except ValueError:
        raise StationError(
            f"{source} line {lineno}: latitude, longitude, altitude and beamwidth "
            "must be numbers (deg, deg, m, deg)"
        ) from None
    if not name:
        raise StationError(f"{source} line {lineno}: the station has no name")
    try:
        station = Station(lat, lon, alt, min_elevation_deg, name=name)
        rotator = _column(row, "rotator")
        caps: RotatorCaps = load_rotator(rotator) if rotator else default.caps
        scenario = Scenario(
            caps,
            beamwidth,
            default.sample_rate_hz,
            default.start_position,
            default.criterion,
            default.optimal_grid_deg,
        )
    except LeosteerError as exc:
        raise type(exc)(f"{source} line {lineno} ({name}): {exc}") from None
    return SurveyStation(name, station, scenario)


# ----------------------------------------------------------------------------------------------
# Simulating the passes of a batch


@dataclass(frozen=True)
class PassOutcome:
    sat_index: int
    pass_: Pass
    outage_s: dict[str, float]
    recommended: str | None


def simulate_passes(
    sats: Sequence[Satellite],
    passes: Sequence[Sequence[Pass]],
    station: Station,
    scenario: Scenario,
    strategies: Sequence[str],
) -> tuple[list[PassOutcome], int]:
    """Every pass through every strategy, by `plan_pass`'s own steps; returns the outcomes and
    the count of masked passes (an SGP4 error during the pass: the satellite decays inside the
    window). Memory follows the longest pass, not the catalog or the window."""
    outcomes: list[PassOutcome] = []
    masked = 0
    for i, sat_passes in enumerate(passes):
        for p in sat_passes:
            sim = PassSimulator(sats[i], station, scenario, p)
            if not sim.valid:
                masked += 1
                continue
            sims = {name: sim.simulate(name) for name in strategies}
            outage = {n: x.metrics.outage_s for n, x in sims.items()}
            outcomes.append(PassOutcome(i, p, outage, recommend(sims)))
    return outcomes, masked


# ----------------------------------------------------------------------------------------------
# Tasks: one batch of satellites and one station


@dataclass(frozen=True)
class SurveyTask:
    index: int
    records: tuple[TleRecord, ...]
    station: SurveyStation
    start_s: float
    end_s: float
    strategies: tuple[str, ...]


@dataclass(frozen=True)
class TaskResult:
    index: int
    table: pa.Table
    masked_passes: int
    satellites: int


def schema(strategies: Sequence[str]) -> pa.Schema:
    utc = pa.timestamp("us", tz="UTC")
    fields = [
        ("station", pa.string()),
        ("satellite", pa.string()),
        ("norad_id", pa.int64()),
        ("aos", utc),
        ("tca", utc),
        ("los", utc),
        ("max_elevation_deg", pa.float64()),
        ("duration_s", pa.float64()),
        ("partial", pa.bool_()),
    ]
    fields += [(f"outage_s_{name}", pa.float64()) for name in strategies]
    fields += [("recommended", pa.string())]
    return pa.schema(fields)


def _utc_us(values_s: list[float]) -> pa.Array:
    us = np.round(np.asarray(values_s, dtype=np.float64) * 1e6).astype(np.int64)
    return pa.array(us, type=pa.timestamp("us", tz="UTC"))


def outcomes_table(
    station_name: str,
    sats: Sequence[Satellite],
    outcomes: Sequence[PassOutcome],
    strategies: Sequence[str],
) -> pa.Table:
    ps = [o.pass_ for o in outcomes]
    columns: dict[str, Any] = {
        "station": pa.array([station_name] * len(ps), pa.string()),
        "satellite": pa.array([sats[o.sat_index].name for o in outcomes], pa.string()),
        "norad_id": pa.array([p.norad_id for p in ps], pa.int64()),
        "aos": _utc_us([p.aos_s for p in ps]),
        "tca": _utc_us([p.tca_s for p in ps]),
        "los": _utc_us([p.los_s for p in ps]),
        "max_elevation_deg": pa.array([p.max_elevation_deg for p in ps], pa.float64()),
        "duration_s": pa.array([p.duration_s for p in ps], pa.float64()),
        "partial": pa.array([p.partial for p in ps], pa.bool_()),
    }
    for name in strategies:
        columns[f"outage_s_{name}"] = pa.array([o.outage_s[name] for o in outcomes], pa.float64())
    columns["recommended"] = pa.array([o.recommended for o in outcomes], pa.string())
    return pa.table(columns, schema=schema(strategies))


def run_task(task: SurveyTask) -> TaskResult:
    """What a worker runs: plain strings in, a small Arrow table out."""
    sats = satellites_of(task.records)
    st = task.station
    passes = find_passes_many(sats, st.station, task.start_s, task.end_s)
    outcomes, masked = simulate_passes(sats, passes, st.station, st.scenario, task.strategies)
    table = outcomes_table(st.name, sats, outcomes, task.strategies)
    return TaskResult(task.index, table, masked, len(sats))


def make_tasks(
    records: Sequence[TleRecord],
    stations: Sequence[SurveyStation],
    start_s: float,
    end_s: float,
    strategies: Sequence[str],
    batch_sats: int = DEFAULT_BATCH_SATS,
) -> list[SurveyTask]:
    if batch_sats < 1:
        raise LeosteerError(f"batch size {batch_sats} must be at least 1 satellite")
    tasks: list[SurveyTask] = []
    for st in stations:
        for b0 in range(0, len(records), batch_sats):
            tasks.append(
                SurveyTask(
                    len(tasks),
                    tuple(records[b0 : b0 + batch_sats]),
                    st,
                    start_s,
                    end_s,
                    tuple(strategies),
                )
            )
    return tasks


# ----------------------------------------------------------------------------------------------
# Running: in this process or on Dask


@dataclass
class SurveyResult:
    table: pa.Table
    masked_passes: int
    strategies: tuple[str, ...]


def _collect(results: Iterable[TaskResult], strategies: Sequence[str]) -> SurveyResult:
    ordered = sorted(results, key=lambda r: r.index)
    tables = [r.table for r in ordered] or [schema(strategies).empty_table()]
    return SurveyResult(
        pa.concat_tables(tables), sum(r.masked_passes for r in ordered), tuple(strategies)
    )


def run_local(
    tasks: Sequence[SurveyTask], progress: Callable[[int], None] | None = None
) -> list[TaskResult]:
    out = []
    for task in tasks:
        out.append(run_task(task))
        if progress is not None:
            progress(len(task.records))
    return out


@contextlib.contextmanager
def dask_client(workers: int | None, scheduler: str | None) -> Any:
    """A client of the given scheduler, or of a local cluster of `workers` processes."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler) as client:
            yield client
        return
    n = workers or 1
    if n < 1:
        raise LeosteerError(f"--workers {n} must be at least 1")
    import dask

    # Dask starts workers with MALLOC_TRIM_THRESHOLD_=65536, which also turns off glibc's
    # adaptive mmap threshold: every array over 128 KiB is then mmapped and unmapped afresh,
    # and a task took 3x the page faults and 70 % more time than in this process (measured:
    # 745,000 minor faults against 222,000 for 8 tasks). A 32 MiB mmap threshold and a trim
    # threshold above it bring the faults down to hundreds; memory stays bounded by the batch.
    with (
        dask.config.set({
            "distributed.nanny.pre-spawn-environ.MALLOC_MMAP_THRESHOLD_":
                str(WORKER_MMAP_THRESHOLD_BYTES),
            "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_":
                str(4 * WORKER_MMAP_THRESHOLD_BYTES),
        }),
        LocalCluster(
            n_workers=n,
            processes=True,
            threads_per_worker=1,
            dashboard_address=":0",
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def run_dask(
    client: Any, tasks: Sequence[SurveyTask], progress: Callable[[int], None] | None = None
) -> list[TaskResult]:
    from dask.distributed import as_completed

    futures = client.map(run_task, list(tasks), pure=False)
    out = []
    for future in as_completed(futures):
        result = future.result()
        out.append(result)
        if progress is not None:
            progress(result.satellites)
        future.release()
    return out


def run_survey(
    records: Sequence[TleRecord],
    stations: Sequence[SurveyStation],
    start_s: float,
    end_s: float,
    strategies: Sequence[str],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    batch_sats: int = DEFAULT_BATCH_SATS,
    progress: Callable[[int], None] | None = None,
) -> SurveyResult:
    """Survey every satellite over every station; Dask when a scheduler or workers are given."""
    tasks = make_tasks(records, stations, start_s, end_s, strategies, batch_sats)
    if scheduler or workers:
        with dask_client(workers, scheduler) as client:
            results = run_dask(client, tasks, progress)
    else:
        results = run_local(tasks, progress)
    return _collect(results, strategies)


# ----------------------------------------------------------------------------------------------
# Summary and output


def summarise(table: pa.Table, strategies: Sequence[str]) -> pa.Table:
    """Per station and satellite (and per station, satellite 'ALL'): passes, passes kept whole
    per strategy, and the share of passes that need the flip (flip loses strictly less)."""
    cols: dict[str, Any] = {
        "station": table["station"],
        "satellite": table["satellite"],
        "norad_id": table["norad_id"],
    }
    aggs: list[tuple[str, str]] = [("norad_id", "count")]
    for name in strategies:
        cols[f"kept_whole_{name}"] = pc.cast(pc.equal(table[f"outage_s_{name}"], 0.0), pa.int64())
        aggs.append((f"kept_whole_{name}", "sum"))
    has_flip = "normal" in strategies and "flip" in strategies
    if has_flip:
        cols["needs_flip"] = pc.cast(
            pc.less(table["outage_s_flip"], table["outage_s_normal"]), pa.int64()
        )
        aggs.append(("needs_flip", "sum"))
    base = pa.table(cols)
    per_sat = base.group_by(["station", "satellite", "norad_id"], use_threads=False).aggregate(aggs)
    per_station = base.group_by(["station"], use_threads=False).aggregate(aggs)
    per_station = per_station.append_column("satellite", pa.array(["ALL"] * per_station.num_rows))
    per_station = per_station.append_column(
        "norad_id", pa.array([None] * per_station.num_rows, pa.int64())
    )
    out = []
    for t in (per_station, per_sat):
        passes = t["norad_id_count"]
        renamed = {
            "station": t["station"],
            "satellite": t["satellite"],
            "norad_id": t["norad_id"],
            "passes": passes,
        }
        for name in strategies:
            renamed[f"kept_whole_{name}"] = t[f"kept_whole_{name}_sum"]
        if has_flip:
            renamed["share_needing_flip"] = pc.divide(
                pc.cast(t["needs_flip_sum"], pa.float64()), pc.cast(passes, pa.float64())
            )
        out.append(pa.table(renamed))
    return pa.concat_tables(out).sort_by([("station", "ascending"), ("norad_id", "ascending")])


def _partition_dir(name: str) -> str:
    """Hive partition folder, URI-encoded as pyarrow's dataset writer encodes it."""
    return f"station={urllib.parse.quote(name, safe='')}"


def write_survey(
    table: pa.Table, summary: pa.Table, out_dir: str | Path, overwrite: bool = False
) -> Path:
    """OUT/station=NAME/part-0.parquet per station and OUT/_summary.csv, all or nothing.

    Everything is written into a hidden folder beside OUT and renamed onto it at the end, so an
    interrupted survey leaves no OUT that looks whole.
    """
    import pyarrow.csv as pacsv

    target = Path(out_dir)
    if target.exists() and not overwrite:
        raise LeosteerError(f"{str(target)!r} already exists; remove it or add --overwrite")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.parent / f".{target.name}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        tmp.mkdir()
        stations = table["station"].unique().to_pylist() if table.num_rows else []
        for name in stations:
            part = table.filter(pc.equal(table["station"], name)).drop_columns(["station"])
            folder = tmp / _partition_dir(name)
            folder.mkdir()
            pq.write_table(part, folder / "part-0.parquet")
        pacsv.write_csv(summary, tmp / SUMMARY_NAME)
        _replace_dir(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target


def _replace_dir(tmp: Path, target: Path) -> None:
    if not target.exists():
        os.replace(tmp, target)
        return
    old = target.parent / f".{target.name}.old-{os.getpid()}"
    os.replace(target, old)
    os.replace(tmp, target)
    shutil.rmtree(old, ignore_errors=True)


def read_survey(out_dir: str | Path) -> pa.Table:
    """The pass table back from OUT (station as a string column, like the one written)."""
    import pyarrow.dataset as ds

    part = ds.partitioning(pa.schema([("station", pa.string())]), flavor="hive")
    table = ds.dataset(str(out_dir), format="parquet", partitioning=part).to_table()
    return table.select(["station"] + [c for c in table.column_names if c != "station"])
