"""Orbital elements: TLE and OMM reading, validation, satellite lookup, bundled sample, CelesTrak.

Everything here turns text from users or from CelesTrak into `Satellite` objects whose `satrec`
is an `sgp4.api.Satrec`; the propagation itself lives in `lookangles.py`.

TLE validation is stricter than sgp4's C parser (which accepts almost anything): every line is
checked against the official column template, the mod-10 checksum and the catalog number of its
partner line, and a failure names the file, the line and the column, with the template printed
above the user's line (as python-sgp4's own pure-Python parser does).

The bundled sample `data/sample.tle` holds 35 satellites copied verbatim (3-line form, names
padded to 24 characters, LF line ends) from the CelesTrak GROUP=active snapshot
`shared/data/catalog/celestrak_active_2023-03-26.txt` (epochs around 2023-03-26; see
`shared/data/SOURCES.md`, section 2, for its provenance and checksum). It includes the three
reference targets IRIDIUM 148 (43255), LUCKY-7 (44406) and ASTROCAST 0.2 (44083), ISS (ZARYA),
weather satellites (NOAA 15/18/19/20, METEOR-M 2), cubesats, two STARLINKs, two geostationary
satellites (GOES 16, ES'HAIL 2) and a Molniya-orbit satellite (MERIDIAN 7).
"""

from __future__ import annotations

import difflib
import json
import logging
import math
import os
import re
import statistics
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from http.client import HTTPException
from importlib import resources
from pathlib import Path
from typing import Any

from sgp4 import omm
from sgp4.api import Satrec

from .errors import ElementsError
from .timescale import DAY_S, JD_UNIX_EPOCH, format_utc

log = logging.getLogger("leosteer")

# The official column templates (the same text as sgp4.io.LINE1/LINE2): N digit (or blank),
# C classification, A international-designator piece, '+' sign (blank, '+' or '-'),
# '-' exponent sign; '.' and ' ' are literal.
LINE1_TEMPLATE = "1 NNNNNC NNNNNAAA NNNNN.NNNNNNNN +.NNNNNNNN +NNNNN-N +NNNNN-N N NNNNN"
LINE2_TEMPLATE = "2 NNNNN NNN.NNNN NNN.NNNN NNNNNNN NNN.NNNN NNN.NNNN NN.NNNNNNNNNNNNNN"
TLE_LINE_LENGTH = 69
_TEMPLATES = {1: LINE1_TEMPLATE, 2: LINE2_TEMPLATE}
_TEMPLATE_CHARS = {
    "N": "0123456789 ",
    "C": "ABCDEFGHIJKLMNOPQRSTUVWXYZ ",
    "A": "ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 ",
    "+": "+- ",
    "-": "+- ",
    ".": ".",
    " ": " ",
    "1": "1",
    "2": "2",
}
_TEMPLATE_WORDS = {
    "N": "a digit or a blank",
    "C": "a classification letter (U, C or S)",
    "A": "a letter, digit or blank",
    "+": "a sign ('+', '-' or blank)",
    "-": "an exponent sign ('+' or '-')",
    ".": "'.'",
    " ": "a blank",
    "1": "'1'",
    "2": "'2'",
}
# Alpha-5 catalog numbers (100000-339999): the first digit becomes a letter, skipping I and O.
_ALPHA5_LETTERS = "ABCDEFGHJKLMNPQRSTUVWXYZ"
_ALPHA5_RE = re.compile(r"^[A-HJ-NP-Z]\d{4}$")
_FIX_HINT = "fix the line or download fresh elements"
_MIN_PER_DAY = 1440.0
_EARTH_MU_KM3_S2 = 398600.4418

# Epoch-age warning. Published comparisons of SGP4/TLE predictions against precise orbits find
# along-track errors for LEO of about 1 km at epoch growing by roughly 1-3 km per day (Kelso,
# "Validation of SGP4 and IS-GPS-200D Against GPS Precision Ephemerides", AAS 07-127, 2007;
# Flohrer et al., "Assessment and categorization of TLE orbit errors for the US SSN catalogue",
# AMOS 2008). We use the top of that range, linearly, as a conservative order of magnitude: for
# low, high-drag satellites the growth is faster than linear, so the figure is a floor there.
EPOCH_WARNING_AGE_S = 3.0 * DAY_S
ALONG_TRACK_ERROR_KM_PER_DAY = 3.0

CELESTRAK_GP_URL = "https://celestrak.org/NORAD/elements/gp.php"
_NO_GP_DATA = "No GP data found"
_USER_AGENT = "leosteer/0.1 (antenna-rotator steering; python urllib)"
_GROUP_RE = re.compile(r"^[A-Za-z0-9_.-]+$")


@dataclass(frozen=True)
class Satellite:
    """One element set: a name, its NORAD catalog number and the sgp4 record built from it."""

    name: str
    norad_id: int
    satrec: Satrec = field(compare=False, repr=False)
    epoch_s: float
    line1: str | None = None
    line2: str | None = None

    @property
    def mean_motion_rev_day(self) -> float:
        # no_kozai is in rad/min.
        return float(self.satrec.no_kozai) * _MIN_PER_DAY / (2.0 * math.pi)

    @property
    def period_s(self) -> float:
        return DAY_S / self.mean_motion_rev_day


def _satrec_epoch_s(satrec: Satrec) -> float:
    # Keep the whole and fractional Julian days apart until the end to keep sub-ms precision.
    return (satrec.jdsatepoch - JD_UNIX_EPOCH) * DAY_S + satrec.jdsatepochF * DAY_S


# ----------------------------------------------------------------------------------------------
# TLE validation


def tle_checksum(line: str) -> int:
    """The mod-10 checksum of a TLE line: digits add their value, '-' adds 1, over columns 1-68."""
    return sum(int(c) if c.isdigit() else (c == "-") for c in line[:68]) % 10


def decode_catalog_number(text: str) -> int:
    """A 5-character catalog number, Alpha-5 included ("A0001" -> 100001)."""
    text = text.strip()
    if _ALPHA5_RE.match(text):
        return (_ALPHA5_LETTERS.index(text[0]) + 10) * 10000 + int(text[1:])
    return int(text)


def _line_error(where: str, number: int, line: str, problem: str) -> str:
    """A message: summary line, then the column template above the user's line."""
    return f"{where}: {problem}; {_FIX_HINT}\n  {_TEMPLATES[number]}\n  {line}"


def _column_problem(line: str, number: int) -> str | None:
    """The first column that does not fit the official template, in words."""
    template = _TEMPLATES[number]
    for i, (char, want) in enumerate(zip(line, template, strict=False)):
        if i == 2 and char in _ALPHA5_LETTERS:
            continue  # an Alpha-5 catalog number has a letter in column 3
        if char not in _TEMPLATE_CHARS[want]:
            return f"column {i + 1} is {char!r} where the template has {_TEMPLATE_WORDS[want]}"
    return None


def _check_line(line: str, number: int, where: str, verify_checksum: bool = True) -> str:
    """Validate one TLE line; return its first 69 columns or raise ElementsError."""
    problem: str | None
    if line[:1] != str(number):
        wrong = (
            f"column 1 is {line[:1]!r} but line {number} of an element set starts with '{number}'"
        )
        raise ElementsError(_line_error(where, number, line, wrong))
    if len(line) < TLE_LINE_LENGTH:
        problem = (
            f"the line has {len(line)} columns but a TLE line has {TLE_LINE_LENGTH} (truncated?)"
        )
        raise ElementsError(_line_error(where, number, line, problem))
    # Vallado's SGP4-VER.TLE appends start/stop/step after column 69 of line 2: only the
    # first 69 columns are the element set, so extra columns are fine after a blank.
    if len(line) > TLE_LINE_LENGTH and (number == 1 or line[TLE_LINE_LENGTH] != " "):
        problem = f"the line has {len(line)} columns but a TLE line has {TLE_LINE_LENGTH}"
        raise ElementsError(_line_error(where, number, line, problem))
    core = line[:TLE_LINE_LENGTH]
    problem = _column_problem(core, number)
    if problem is None and not core[68].isdigit():
        problem = f"column 69 (the checksum) is {core[68]!r}, not a digit"
    if problem is None and verify_checksum and tle_checksum(core) != int(core[68]):
        problem = (
            f"checksum is {core[68]} but the line's digits and minus signs add up to "
            f"{tle_checksum(core)} (mod 10)"
        )
    if problem is not None:
        raise ElementsError(_line_error(where, number, line, problem))
    return core


def _satellite_from_lines(
    name: str | None, line1: str, line2: str, where: tuple[str, str], verify_checksum: bool
) -> Satellite:
    where1, where2 = where
    core1 = _check_line(line1, 1, where1, verify_checksum)
    core2 = _check_line(line2, 2, where2, verify_checksum)
    if core1[2:7] != core2[2:7]:
        problem = (
            f"catalog number {core2[2:7].strip()!r} differs from {core1[2:7].strip()!r} on line 1; "
            "the two lines come from different element sets"
        )
        raise ElementsError(_line_error(where2, 2, line2, problem))
    satrec = _twoline2rv(core1, core2, where1)
    norad_id = decode_catalog_number(core1[2:7])
    return Satellite(
        name=name if name else f"NORAD {norad_id}",
        norad_id=norad_id,
        satrec=satrec,
        epoch_s=_satrec_epoch_s(satrec),
        line1=core1,
        line2=core2,
    )


def _twoline2rv(core1: str, core2: str, where: str) -> Satrec:
    # sgp4's pure-Python parser raises ValueError on fields that do not parse as numbers;
    # its C parser (the one we propagate with) accepts nearly anything, so ask both.
    from sgp4 import io
    from sgp4.earth_gravity import wgs72

    try:
        io.twoline2rv(core1, core2, wgs72)
        satrec = Satrec.twoline2rv(core1, core2)
    except (ValueError, IndexError) as exc:
        reason = str(exc).strip().splitlines()[0]
        raise ElementsError(
            f"{where}: sgp4 cannot read this element set ({reason}); {_FIX_HINT}"
        ) from None
    # A nonzero satrec.error here (SGP4 already fails at epoch, e.g. a decayed orbit) is kept
    # as data: propagation reports it per sample, as for Vallado's test cases 33334-33335.
    return satrec


# ----------------------------------------------------------------------------------------------
# TLE text: grouping lines into entries


@dataclass(frozen=True)
class _Entry:
    """One element set as found in the text, or the error that stops it (with a resume index)."""

    satellite: Satellite | None
    error: str | None
    resume: int


def _numbered_lines(text: str) -> list[tuple[int, str]]:
    """Non-blank, non-comment lines with their 1-based line number; CR and trailing blanks go."""
    out = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.rstrip()
        # '#' lines are comments in Vallado's SGP4-VER.TLE; no TLE or name line starts with '#'.
        if line and not line.startswith("#"):
            out.append((number, line))
    return out


def _is_element_line(line: str) -> bool:
    return line.startswith(("1 ", "2 "))


def _clean_name(line: str) -> str:
    # CelesTrak's 3LE form prefixes names with "0 " to tell them from element lines.
    name = line[2:] if line.startswith("0 ") else line
    return name.strip()


def _entry_at(lines: list[tuple[int, str]], i: int, source: str, verify_checksum: bool) -> _Entry:
    """Read the element set that starts at lines[i] (a name line or line 1)."""
    number, line = lines[i]
    name = None
    if not _is_element_line(line):
        name = _clean_name(line)
        if i + 1 >= len(lines):
            return _Entry(None, _truncated(source, number, name), i + 1)
        i += 1
        number, line = lines[i]
        if line.startswith("2 "):
            # The "name" was probably a damaged line 1 (a 2-line file): report that line.
            return _Entry(None, _orphan_line2(lines, i, source), i + 1)
        if not line.startswith("1 "):
            return _Entry(None, _name_without_line1(source, number, name, line), i)
    elif line.startswith("2 "):
        return _Entry(None, _orphan_line2(lines, i, source), i + 1)
    if i + 1 >= len(lines):
        message = f"{source} line {number}: line 1 is not followed by line 2 (the file looks truncated); {_FIX_HINT}"
        return _Entry(None, message, i + 1)
    number2, line2 = lines[i + 1]
    try:
        where = (f"{source} line {number}", f"{source} line {number2}")
        sat = _satellite_from_lines(name, line, line2, where, verify_checksum)
    except ElementsError as exc:
        # Resume after line 1; a following line 2 is then skipped as an orphan.
        return _Entry(None, str(exc), i + 1)
    return _Entry(sat, None, i + 2)


def _truncated(source: str, number: int, name: str) -> str:
    return (
        f"{source} line {number}: the name {name!r} is not followed by its two element lines "
        f"(the file looks truncated); {_FIX_HINT}"
    )


def _name_without_line1(source: str, number: int, name: str, line: str) -> str:
    return _line_error(
        f"{source} line {number}",
        1,
        line,
        f"expected line 1 of {name!r} here (column 1 '1'), found {line[:1]!r}",
    )


def _orphan_line2(lines: list[tuple[int, str]], i: int, source: str) -> str:
    number, line = lines[i]
    if i > 0 and len(lines[i - 1][1]) >= TLE_LINE_LENGTH:
        prev_number, prev = lines[i - 1]
        return _line_error(
            f"{source} line {prev_number}",
            1,
            prev,
            f"column 1 is {prev[:1]!r} but line 1 of an element set must start with '1' "
            f"(line {number} after it is a line 2)",
        )
    return f"{source} line {number}: a line 2 with no line 1 before it; {_FIX_HINT}\n  {line}"


def _iter_entries(text: str, source: str, verify_checksum: bool) -> Iterator[_Entry]:
    lines = _numbered_lines(text)
    i = 0
    while i < len(lines):
        entry = _entry_at(lines, i, source, verify_checksum)
        yield entry
        i = entry.resume
        if entry.error is not None:
            # After an error skip line-2 lines: they belong to the broken entry.
            while i < len(lines) and lines[i][1].startswith("2 "):
                i += 1


def _check_text(text: str, source: str) -> None:
    if "\x00" in text:
        raise ElementsError(
            f"{source} holds NUL bytes: it is a binary file, not TLE or OMM text; "
            "give a TLE (2- or 3-line) or OMM (JSON, CSV, XML) file"
        )


def parse_tle(
    text: str, source: str = "<text>", *, strict: bool = True, verify_checksum: bool = True
) -> list[Satellite]:
    """Parse 2-line or 3-line TLE text. strict: the first bad entry raises ElementsError.

    verify_checksum=False skips the mod-10 check only (Vallado's SGP4-VER.TLE has three test
    cases, 33333-33335, whose checksums were never updated); every other check still applies.
    """
    if not strict:
        sats, messages = parse_tle_lenient(text, source, verify_checksum=verify_checksum)
        for message in messages:
            log.warning("skipped: %s", message.splitlines()[0])
        _require_some(sats, source, messages)
        return sats
    _check_text(text, source)
    sats = []
    for entry in _iter_entries(text, source, verify_checksum):
        if entry.error is not None:
            raise ElementsError(entry.error)
        assert entry.satellite is not None
        sats.append(entry.satellite)
    _require_some(sats, source, [])
    return sats


def parse_tle_lenient(
    text: str, source: str = "<text>", *, verify_checksum: bool = True
) -> tuple[list[Satellite], list[str]]:
    """Parse TLE text, skipping bad entries; return the satellites and one message per skip."""
    _check_text(text, source)
    sats: list[Satellite] = []
    messages: list[str] = []
    for entry in _iter_entries(text, source, verify_checksum):
        if entry.satellite is not None:
            sats.append(entry.satellite)
        elif entry.error is not None:
            messages.append(entry.error)
    return sats, messages


def _require_some(sats: list[Satellite], source: str, messages: list[str]) -> None:
    if sats:
        return
    if messages:
        raise ElementsError(
            f"{source}: none of its {len(messages)} element sets could be read; the first "
            f"problem: {messages[0]}"
        )
    raise ElementsError(
        f"{source} holds no satellites (no TLE lines or OMM records); give a TLE (2- or 3-line) "
        "or OMM (JSON, CSV, XML) file"
    )


# ----------------------------------------------------------------------------------------------
# OMM (CCSDS Orbit Mean-Elements Message) through sgp4's own readers


def _sniff_format(path: Path, text: str) -> str:
    """'json', 'xml', 'csv' or 'tle': by content first, then by the file's extension."""
    head = text.lstrip()[:1]
    if head in ("[", "{"):
        return "json"
    if head == "<":
        return "xml"
    first = text.lstrip().split("\n", 1)[0]
    if "," in first and ("NORAD_CAT_ID" in first or "OBJECT_NAME" in first):
        return "csv"
    ext = path.suffix.lower().lstrip(".")
    return ext if ext in ("json", "xml", "csv") and not _looks_like_tle(text) else "tle"


def _looks_like_tle(text: str) -> bool:
    return any(line.startswith("1 ") for line in text.splitlines()[:3])


def _omm_records(kind: str, text: str, source: str) -> list[dict[str, Any]]:
    import io as _io

    try:
        if kind == "json":
            data = json.loads(text)
            records = [data] if isinstance(data, dict) else data
            if not isinstance(records, list) or not all(isinstance(r, dict) for r in records):
                raise ValueError("expected a JSON list of objects (one per satellite)")
            return records
        if kind == "csv":
            return list(omm.parse_csv(_io.StringIO(text)))
        return list(omm.parse_xml(_io.StringIO(text)))
    except (ValueError, AttributeError, SyntaxError) as exc:
        # json.JSONDecodeError is a ValueError; ElementTree.ParseError is a SyntaxError.
        raise ElementsError(
            f"{source} is not a readable OMM {kind.upper()} file ({exc}); give CelesTrak's "
            f"FORMAT={kind} output or a TLE file"
        ) from None


def _omm_epoch(value: object) -> str:
    # sgp4.omm wants '%Y-%m-%dT%H:%M:%S.%f'; accept a trailing Z or whole seconds too.
    text = str(value).strip().removesuffix("Z")
    return text if "." in text else text + ".0"


def _satellite_from_omm(record: dict[str, Any], index: int, source: str) -> Satellite:
    fields = {str(k).strip().upper(): v for k, v in record.items()}
    where = f"{source} record {index + 1}"
    if fields.get("OBJECT_NAME"):
        where += f" ({str(fields['OBJECT_NAME']).strip()})"
    try:
        fields["EPOCH"] = _omm_epoch(fields["EPOCH"])
        satrec = Satrec()
        omm.initialize(satrec, fields)
    except KeyError as exc:
        raise ElementsError(
            f"{where}: the OMM field {exc.args[0]} is missing; an OMM record needs EPOCH, "
            "MEAN_MOTION, ECCENTRICITY, INCLINATION, RA_OF_ASC_NODE, ARG_OF_PERICENTER, "
            "MEAN_ANOMALY, NORAD_CAT_ID, BSTAR, MEAN_MOTION_DOT, MEAN_MOTION_DDOT and the TLE "
            "parameters; download it again with FORMAT=json"
        ) from None
    except (ValueError, TypeError) as exc:
        raise ElementsError(
            f"{where}: an OMM field does not parse ({exc}); download it again with FORMAT=json"
        ) from None
    norad_id = int(fields["NORAD_CAT_ID"])
    name = str(fields.get("OBJECT_NAME") or "").strip() or f"NORAD {norad_id}"
    return Satellite(name=name, norad_id=norad_id, satrec=satrec, epoch_s=_satrec_epoch_s(satrec))


def _parse_omm(kind: str, text: str, source: str, strict: bool) -> list[Satellite]:
    sats = []
    messages: list[str] = []
    for index, record in enumerate(_omm_records(kind, text, source)):
        try:
            sats.append(_satellite_from_omm(record, index, source))
        except ElementsError as exc:
            if strict:
                raise
            messages.append(str(exc))
            log.warning("skipped: %s", exc)
    _require_some(sats, source, messages)
    return sats


# ----------------------------------------------------------------------------------------------
# Files


def _read_text(path: Path) -> str:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ElementsError(
            f"element file {str(path)!r} does not exist; give an existing TLE/OMM file with "
            "--tle, or leave --tle out to use the bundled sample"
        ) from None
    except IsADirectoryError:
        raise ElementsError(f"{str(path)!r} is a folder; give a TLE or OMM file") from None
    except OSError as exc:
        raise ElementsError(f"cannot read element file {str(path)!r}: {exc.strerror}") from None
    if b"\x00" in data:
        raise ElementsError(
            f"{path.name} holds NUL bytes: it is a binary file, not TLE or OMM text; give a "
            "TLE (2- or 3-line) or OMM (JSON, CSV, XML) file"
        )
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ElementsError(
            f"{path.name} is not UTF-8/ASCII text (byte {data[exc.start]:#04x} at offset "
            f"{exc.start}); give a TLE or OMM text file"
        ) from None


def read_elements(
    path: str | Path, *, strict: bool = True, verify_checksum: bool = True
) -> list[Satellite]:
    """Read a TLE file or an OMM JSON/CSV/XML file (detected by content, then by extension)."""
    path = Path(path)
    text = _read_text(path)
    if not text.strip():
        raise ElementsError(
            f"{path.name} is empty; give a TLE (2- or 3-line) or OMM (JSON, CSV, XML) file"
        )
    kind = _sniff_format(path, text)
    if kind == "tle":
        return parse_tle(text, path.name, strict=strict, verify_checksum=verify_checksum)
    return _parse_omm(kind, text, path.name, strict)


def bundled_sample_path() -> Path:
    """The bundled offline sample (package data `leosteer/data/sample.tle`)."""
    resource = resources.files("leosteer").joinpath("data", "sample.tle")
    if isinstance(resource, Path):
        return resource
    return Path(__file__).with_name("data") / "sample.tle"  # zipped installs are not supported


@lru_cache(maxsize=1)
def _bundled() -> tuple[Satellite, ...]:
    return tuple(read_elements(bundled_sample_path()))


def load_bundled() -> list[Satellite]:
    """The satellites of the bundled sample (parsed once)."""
    return list(_bundled())


def bundled_epoch_day_s() -> float:
    """UTC midnight (POSIX s) of the day of the bundled sample's median epoch."""
    median_s = statistics.median(sat.epoch_s for sat in _bundled())
    return math.floor(median_s / DAY_S) * DAY_S


# ----------------------------------------------------------------------------------------------
# Selection


def _normalise(name: str) -> str:
    return " ".join(name.split()).casefold()


def _describe(sats: Iterable[Satellite], limit: int = 10) -> str:
    items = [f"{sat.name!r} ({sat.norad_id})" for sat in sats]
    more = f" and {len(items) - limit} more" if len(items) > limit else ""
    return ", ".join(items[:limit]) + more


def _by_id(sats: Sequence[Satellite], query: str) -> list[Satellite] | None:
    if query.isdigit():
        norad_id = int(query)
    elif _ALPHA5_RE.match(query.upper()):
        norad_id = decode_catalog_number(query.upper())
    else:
        return None
    return [sat for sat in sats if sat.norad_id == norad_id]


def _one(matches: list[Satellite], query: str, how: str) -> Satellite:
    # The same satellite twice (e.g. two element sets of one NORAD id) is ambiguous too:
    # which epoch to use is the user's choice.
    if len(matches) == 1:
        return matches[0]
    raise ElementsError(
        f"satellite {query!r} is ambiguous: {len(matches)} satellites match by {how}: "
        f"{_describe(matches)}; give the NORAD id or the exact name"
    )


def select_satellite(
    sats: Sequence[Satellite], query: str, *, source: str | None = None
) -> Satellite:
    """By NORAD id (digits or Alpha-5), then exact name, then case- and blank-insensitive name."""
    wanted = query.strip()
    id_matches = _by_id(sats, wanted)
    if id_matches:
        return _one(id_matches, wanted, "NORAD id")
    exact = [sat for sat in sats if sat.name == wanted]
    if exact:
        return _one(exact, wanted, "exact name")
    loose = [sat for sat in sats if _normalise(sat.name) == _normalise(wanted)]
    if loose:
        return _one(loose, wanted, "name (ignoring case)")
    raise ElementsError(_unknown_message(sats, wanted, source))


def _unknown_message(sats: Sequence[Satellite], query: str, source: str | None) -> str:
    where = f"in {source}" if source else "given"
    held = f"the {len(sats)} satellites {where}"
    if not query:
        return f"no satellite given; name one of {held} by NORAD id or name"
    if query.isdigit() or _ALPHA5_RE.match(query.upper()):
        return (
            f"no satellite with NORAD id {query} among {held}; check the id, or give a file "
            "that holds it with --tle"
        )
    key = _normalise(query)
    by_key: dict[str, Satellite] = {}
    for sat in sats:
        by_key.setdefault(_normalise(sat.name), sat)
    # Names containing the query ("iss" -> "ISS (ZARYA)") first, then difflib's nearest names.
    close = [k for k in by_key if key in k][:5]
    close += [k for k in difflib.get_close_matches(key, by_key, n=5, cutoff=0.5) if k not in close]
    hint = f"; closest names: {_describe(by_key[k] for k in close[:5])}" if close else ""
    return (
        f"no satellite named {query!r} among {held}{hint}; give the exact name (in quotes) "
        "or the NORAD id"
    )


# ----------------------------------------------------------------------------------------------
# Epoch age


def _orbital_speed_km_s(sat: Satellite) -> float:
    # Circular speed at the mean-motion semi-major axis: enough to turn km into seconds of timing.
    n_rad_s = 2.0 * math.pi / sat.period_s
    a_km = (_EARTH_MU_KM3_S2 / n_rad_s**2) ** (1.0 / 3.0)
    return a_km * n_rad_s


def epoch_warning(sat: Satellite, start_s: float, end_s: float) -> str | None:
    """A one-line warning when the window reaches more than 3 days from the elements' epoch."""
    age_s = max(abs(start_s - sat.epoch_s), abs(end_s - sat.epoch_s))
    if age_s <= EPOCH_WARNING_AGE_S:
        return None
    age_day = age_s / DAY_S
    error_km = ALONG_TRACK_ERROR_KM_PER_DAY * age_day
    timing_s = error_km / _orbital_speed_km_s(sat)
    return (
        f"warning: the elements of {sat.name} ({sat.norad_id}) have epoch "
        f"{format_utc(sat.epoch_s)}, {age_day:.1f} days from the window; SGP4's along-track "
        f"error may have grown to about {error_km:.0f} km (~{timing_s:.0f} s early or late, "
        f"assuming up to {ALONG_TRACK_ERROR_KM_PER_DAY:.0f} km/day) - use elements with an "
        "epoch nearer the window"
    )


def format_age(age_s: float) -> str:
    """A file age for people: '45 s', '12 min', '3.2 h', '2.1 days'."""
    if age_s < 120.0:
        return f"{age_s:.0f} s"
    if age_s < 3600.0:
        return f"{age_s / 60.0:.0f} min"
    if age_s < DAY_S:
        return f"{age_s / 3600.0:.1f} h"
    return f"{age_s / DAY_S:.1f} days"


# ----------------------------------------------------------------------------------------------
# CelesTrak GP service with a local cache


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "leosteer"


def _gp_query(group: str | None, norad_id: int | None) -> tuple[dict[str, str], str]:
    """The GP query parameters and the cache file name."""
    if (group is None) == (norad_id is None):
        raise ElementsError(
            "give exactly one of a CelesTrak group (e.g. 'active', 'stations') or a NORAD id"
        )
    if group is not None:
        if not _GROUP_RE.match(group):
            raise ElementsError(
                f"CelesTrak group {group!r} has characters other than letters, digits, "
                "'-', '_' and '.'; give a group name such as 'active', 'stations' or 'weather'"
            )
        return {"GROUP": group, "FORMAT": "tle"}, f"gp_group_{group.lower()}.tle"
    assert norad_id is not None
    if not 0 < norad_id <= 339999:
        raise ElementsError(
            f"NORAD id {norad_id} is outside 1..339999; give the satellite's catalog number"
        )
    return {"CATNR": str(norad_id), "FORMAT": "tle"}, f"gp_catnr_{norad_id}.tle"


def _download(url: str, timeout_s: float) -> str:
    request = urllib.request.Request(url, headers={"User-Agent": _USER_AGENT})
    with urllib.request.urlopen(request, timeout=timeout_s) as response:
        body: bytes = response.read()
    return body.decode("utf-8", errors="replace")


def _write_atomically(path: Path, text: str) -> None:
    # A reader (another leosteer process) sees the old file or the new one, never half of one.
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise


def _validate_gp_body(body: str, url: str, query: dict[str, str]) -> None:
    if body.strip().startswith(_NO_GP_DATA):
        what = f"group {query['GROUP']!r}" if "GROUP" in query else f"NORAD id {query['CATNR']}"
        raise ElementsError(
            f"CelesTrak answered {_NO_GP_DATA!r} for {what}; check the name or id (groups are "
            "listed at https://celestrak.org/NORAD/elements/), or use --tle with a local file"
        )
    try:
        parse_tle(body, url)
    except ElementsError as exc:
        raise ElementsError(
            f"CelesTrak's answer to {url} is not valid TLE text: {str(exc).splitlines()[0]}; "
            "try again later or use --tle with a local file"
        ) from None


def fetch_celestrak(
    *,
    group: str | None = None,
    norad_id: int | None = None,
    cache_dir: Path | None = None,
    base_url: str = CELESTRAK_GP_URL,
    max_age_s: float = 2 * 3600,
    timeout_s: float = 20.0,
) -> tuple[Path, float]:
    """Fetch TLEs from CelesTrak's GP service through a cache; return (file, its age in s).

    CelesTrak updates GP data a few times a day and asks clients not to download the same
    data more than once every 2 hours, hence the default max_age_s.
    """
    query, file_name = _gp_query(group, norad_id)
    folder = cache_dir if cache_dir is not None else default_cache_dir()
    path = folder / file_name
    age_s = time.time() - path.stat().st_mtime if path.exists() else math.inf
    if age_s < max_age_s:
        return path, max(age_s, 0.0)
    url = f"{base_url}?{urllib.parse.urlencode(query)}"
    try:
        body = _download(url, timeout_s)
    except (urllib.error.URLError, HTTPException, OSError) as exc:
        return _fall_back_to_cache(path, age_s, url, exc)
    _validate_gp_body(body, url, query)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        _write_atomically(path, body)
    except OSError as exc:
        raise ElementsError(
            f"cannot write the CelesTrak cache {path} ({exc.strerror}); give a writable cache "
            "folder or set XDG_CACHE_HOME"
        ) from None
    return path, 0.0


def _fall_back_to_cache(path: Path, age_s: float, url: str, exc: Exception) -> tuple[Path, float]:
    reason = getattr(exc, "reason", None) or exc
    if math.isfinite(age_s):
        log.warning(
            "could not download %s (%s); using the cached copy %s, %s old",
            url,
            reason,
            path,
            format_age(age_s),
        )
        return path, age_s
    raise ElementsError(
        f"could not download {url} ({reason}) and there is no cached copy in {path.parent}; "
        "check the network, or use --tle with a local file (without --tle the bundled sample "
        "is used)"
    ) from None
