"""Elements: TLE/OMM reading and validation, selection, the bundled sample, reference files."""

from __future__ import annotations

import csv
import json
import logging
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from sgp4.exporter import export_omm
from sgp4.io import fix_checksum

from leosteer.elements import (
    LINE1_TEMPLATE,
    LINE2_TEMPLATE,
    Satellite,
    bundled_epoch_day_s,
    bundled_sample_path,
    decode_catalog_number,
    epoch_warning,
    format_age,
    load_bundled,
    parse_tle,
    parse_tle_lenient,
    read_elements,
    select_satellite,
    tle_checksum,
)
from leosteer.errors import ElementsError
from leosteer.timescale import DAY_S, parse_time_utc

# The shared reference data sit beside the repository (../shared), here and in CI.
SHARED = Path(__file__).resolve().parents[1].parent / "shared"
needs_shared = pytest.mark.skipif(
    not (SHARED / "data").is_dir(), reason=f"reference data folder {SHARED / 'data'} is absent"
)
CATALOG = SHARED / "data" / "catalog" / "celestrak_active_2023-03-26.txt"
VALLADO_TLE = SHARED / "data" / "sgp4-verification" / "SGP4-VER.TLE"
VALLADO_OUT = SHARED / "data" / "sgp4-verification" / "tcppver.out"

ISS_NAME = "ISS (ZARYA)             "  # CelesTrak pads names to 24 characters
ISS_1 = "1 25544U 98067A   23085.29744338  .00025913  00000+0  46726-3 0  9995"
ISS_2 = "2 25544  51.6429  19.2151 0005757 132.7658   1.9442 15.49574754388936"
IRIDIUM_1 = "1 43255U 18030G   23085.19337185  .00000743  00000+0  25824-3 0  9993"
IRIDIUM_2 = "2 43255  86.3946  63.1832 0002481  85.8568 274.2912 14.34220175261190"

# Tolerances as physical quantities.
ONE_MILLIMETRE_KM = 1e-6
ONE_METRE_KM = 1e-3
# OMM epochs are truncated to whole microseconds; POSIX seconds near 2023 resolve ~0.2 us.
OMM_EPOCH_TOLERANCE_S = 2e-6


def _fixed(line: str) -> str:
    """The line with its checksum recomputed (after a test edited it)."""
    return str(fix_checksum(line))


@pytest.fixture(scope="module")
def iss_lines() -> tuple[str, str]:
    return ISS_1, ISS_2


def _write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_bytes(text.encode())
    return path


# ----------------------------------------------------------------------------------------------
# Formats


def test_three_line_form(iss_lines: tuple[str, str]) -> None:
    sats = parse_tle(f"{ISS_NAME}\n{iss_lines[0]}\n{iss_lines[1]}\n")
    assert [(s.name, s.norad_id) for s in sats] == [("ISS (ZARYA)", 25544)]
    assert sats[0].line1 == iss_lines[0] and sats[0].line2 == iss_lines[1]


def test_two_line_form_gets_norad_name(iss_lines: tuple[str, str]) -> None:
    (sat,) = parse_tle(f"{iss_lines[0]}\n{iss_lines[1]}\n")
    assert sat.name == "NORAD 25544"


def test_zero_prefixed_names_crlf_blank_lines_trailing_spaces(iss_lines: tuple[str, str]) -> None:
    text = (
        f"\r\n0 ISS (ZARYA)   \r\n{iss_lines[0]}   \r\n{iss_lines[1]}\t \r\n\r\n\r\n"
        f"0 IRIDIUM 148\r\n{IRIDIUM_1}\r\n{IRIDIUM_2}"  # no final newline
    )
    sats = parse_tle(text)
    assert [(s.name, s.norad_id) for s in sats] == [("ISS (ZARYA)", 25544), ("IRIDIUM 148", 43255)]
    assert all(len(s.line1 or "") == 69 and len(s.line2 or "") == 69 for s in sats)


def test_mixed_two_and_three_line_entries(iss_lines: tuple[str, str]) -> None:
    text = f"{iss_lines[0]}\n{iss_lines[1]}\nIRIDIUM 148\n{IRIDIUM_1}\n{IRIDIUM_2}\n"
    assert [s.name for s in parse_tle(text)] == ["NORAD 25544", "IRIDIUM 148"]


def _alpha5(lines: tuple[str, str], catalog: str) -> tuple[str, str]:
    line1, line2 = (_fixed(line[:2] + catalog + line[7:]) for line in lines)
    return line1, line2


def test_alpha5_catalog_number(iss_lines: tuple[str, str]) -> None:
    line1, line2 = _alpha5(iss_lines, "A0001")
    (sat,) = parse_tle(f"OBJECT A\n{line1}\n{line2}\n")
    assert sat.norad_id == 100001
    (two_line,) = parse_tle(f"{line1}\n{line2}\n")
    assert two_line.name == "NORAD 100001"
    assert select_satellite([sat], "A0001") is sat
    assert select_satellite([sat], "100001") is sat


def _encode_alpha5(norad_id: int) -> str:
    letters = "ABCDEFGHJKLMNPQRSTUVWXYZ"
    return letters[norad_id // 10000 - 10] + f"{norad_id % 10000:04d}"


@given(st.integers(min_value=100000, max_value=339999))
@example(100000)
@example(339999)
@example(180000)  # 'J': the letter after the skipped 'I'
def test_alpha5_decoding_round_trip(norad_id: int) -> None:
    assert decode_catalog_number(_encode_alpha5(norad_id)) == norad_id


def test_epoch_mean_motion_and_period() -> None:
    (sat,) = parse_tle(f"IRIDIUM 148\n{IRIDIUM_1}\n{IRIDIUM_2}\n")
    # 23085.19337185 = 2023-03-26 + 0.19337185 day (SOURCES.md: 04:38:27.3 UTC).
    expected_s = parse_time_utc("2023-03-26T00:00:00Z") + 0.19337185 * DAY_S
    assert sat.epoch_s == pytest.approx(expected_s, abs=1e-3)
    assert sat.mean_motion_rev_day == pytest.approx(14.34220175, abs=1e-8)
    assert sat.period_s == pytest.approx(DAY_S / 14.34220175, abs=1e-3)


def test_satellite_equality_ignores_satrec() -> None:
    a = parse_tle(f"X\n{IRIDIUM_1}\n{IRIDIUM_2}\n")[0]
    b = parse_tle(f"X\n{IRIDIUM_1}\n{IRIDIUM_2}\n")[0]
    assert a == b and a.satrec is not b.satrec
    assert "satrec" not in repr(a)
    assert isinstance(a, Satellite)


# ----------------------------------------------------------------------------------------------
# OMM: the same elements as JSON, CSV and XML give the same positions as the TLE


def _omm_fields(sat: Satellite) -> dict[str, object]:
    return export_omm(sat.satrec, sat.name)


def _write_omm_json(path: Path, fields: list[dict[str, object]]) -> None:
    path.write_text(json.dumps(fields))


def _write_omm_csv(path: Path, fields: list[dict[str, object]]) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(fields[0]))
        writer.writeheader()
        writer.writerows(fields)


_META = {"OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME", "TIME_SYSTEM"}
_META |= {"MEAN_ELEMENT_THEORY"}
_MEAN = {"EPOCH", "MEAN_MOTION", "ECCENTRICITY", "INCLINATION", "RA_OF_ASC_NODE"}
_MEAN |= {"ARG_OF_PERICENTER", "MEAN_ANOMALY"}


def _write_omm_xml(path: Path, fields: list[dict[str, object]]) -> None:
    # The CCSDS NDM/XML layout CelesTrak serves (FORMAT=xml), which sgp4.omm.parse_xml reads.
    ndm = ET.Element("ndm")
    for record in fields:
        segment = ET.SubElement(ET.SubElement(ET.SubElement(ndm, "omm"), "body"), "segment")
        metadata = ET.SubElement(segment, "metadata")
        data = ET.SubElement(segment, "data")
        mean = ET.SubElement(data, "meanElements")
        tle = ET.SubElement(data, "tleParameters")
        for key, value in record.items():
            parent = metadata if key in _META else mean if key in _MEAN else tle
            ET.SubElement(parent, key).text = str(value)
    ET.ElementTree(ndm).write(path, xml_declaration=True, encoding="utf-8")


OmmWriter = Callable[[Path, list[dict[str, object]]], None]


def _positions_km(sat: Satellite, times_s: np.ndarray) -> np.ndarray:
    minutes = (times_s - sat.epoch_s) / 60.0
    return np.array([sat.satrec.sgp4_tsince(float(m))[1] for m in minutes])


@pytest.mark.parametrize(
    ("name", "writer"),
    [
        ("elements.json", _write_omm_json),
        ("elements.csv", _write_omm_csv),
        ("elements.xml", _write_omm_xml),
        ("json_without_extension.txt", _write_omm_json),
        ("xml_without_extension.dat", _write_omm_xml),
    ],
)
def test_omm_round_trip_matches_tle(tmp_path: Path, name: str, writer: OmmWriter) -> None:
    tle_sats = parse_tle(f"IRIDIUM 148\n{IRIDIUM_1}\n{IRIDIUM_2}\nLUCKY\n" + _lucky7())
    path = tmp_path / name
    writer(path, [_omm_fields(s) for s in tle_sats])
    omm_sats = read_elements(path)
    assert [(s.name, s.norad_id) for s in omm_sats] == [(s.name, s.norad_id) for s in tle_sats]
    for tle_sat, omm_sat in zip(tle_sats, omm_sats, strict=True):
        assert omm_sat.line1 is None
        assert omm_sat.epoch_s == pytest.approx(tle_sat.epoch_s, abs=OMM_EPOCH_TOLERANCE_S)
        times_s = tle_sat.epoch_s + np.linspace(0.0, DAY_S, 25)
        gap_km = np.linalg.norm(
            _positions_km(omm_sat, times_s) - _positions_km(tle_sat, times_s), axis=1
        )
        assert gap_km.max() < ONE_METRE_KM


def _lucky7() -> str:
    return (
        "1 44406U 19038W   23085.19471330  .00019247  00000+0  85508-3 0  9996\n"
        "2 44406  97.6759  62.2750 0017809 231.2985 128.6658 15.21438257205696\n"
    )


def test_omm_json_single_object_and_z_epoch(tmp_path: Path) -> None:
    (tle_sat,) = parse_tle(f"IRIDIUM 148\n{IRIDIUM_1}\n{IRIDIUM_2}\n")
    fields = _omm_fields(tle_sat)
    fields["EPOCH"] = str(fields["EPOCH"]) + "Z"
    path = _write(tmp_path, "one.json", json.dumps(fields))
    (sat,) = read_elements(path)
    assert sat.epoch_s == pytest.approx(tle_sat.epoch_s, abs=OMM_EPOCH_TOLERANCE_S)


def test_omm_missing_field_names_it(tmp_path: Path) -> None:
    (tle_sat,) = parse_tle(f"IRIDIUM 148\n{IRIDIUM_1}\n{IRIDIUM_2}\n")
    fields = _omm_fields(tle_sat)
    del fields["MEAN_MOTION"]
    path = _write(tmp_path, "bad.json", json.dumps([fields]))
    with pytest.raises(ElementsError, match=r"bad\.json record 1 \(IRIDIUM 148\).*MEAN_MOTION"):
        read_elements(path)


def test_broken_json_is_an_elements_error(tmp_path: Path) -> None:
    path = _write(tmp_path, "broken.json", '[{"OBJECT_NAME": ')
    with pytest.raises(ElementsError, match=r"broken\.json is not a readable OMM JSON file"):
        read_elements(path)


# ----------------------------------------------------------------------------------------------
# Bad TLE input: the message names the file, the line, the problem, and shows the template


def _error(text: str, name: str = "bad.tle") -> str:
    with pytest.raises(ElementsError) as info:
        parse_tle(text, name)
    return str(info.value)


def test_bad_checksum(iss_lines: tuple[str, str]) -> None:
    good = tle_checksum(iss_lines[1])
    bad_line2 = iss_lines[1][:68] + str((good + 4) % 10)
    message = _error(f"ISS\n{iss_lines[0]}\n{bad_line2}\n")
    summary, template, user = message.splitlines()
    assert summary.startswith("bad.tle line 3: checksum is ")
    assert f"add up to {good} (mod 10)" in summary
    assert "download fresh elements" in summary
    assert template.strip() == LINE2_TEMPLATE
    assert user.strip() == bad_line2


def test_truncated_line(iss_lines: tuple[str, str]) -> None:
    message = _error(f"ISS\n{iss_lines[0][:50]}\n{iss_lines[1]}\n")
    assert message.splitlines()[0].startswith("bad.tle line 2: the line has 50 columns")
    assert "69" in message.splitlines()[0]
    assert LINE1_TEMPLATE in message


def test_truncated_file_after_line1(iss_lines: tuple[str, str]) -> None:
    message = _error(f"ISS\n{iss_lines[0]}\n")
    assert "line 2: line 1 is not followed by line 2" in message


def test_truncated_file_after_name() -> None:
    assert "the name 'ISS' is not followed by its two element lines" in _error("ISS\n")


def test_mismatched_catalog_numbers(iss_lines: tuple[str, str]) -> None:
    message = _error(f"{iss_lines[0]}\n{IRIDIUM_2}\n")
    assert message.startswith("bad.tle line 2: catalog number '43255' differs from '25544'")
    assert LINE2_TEMPLATE in message


def test_wrong_line_number_on_line2(iss_lines: tuple[str, str]) -> None:
    line2 = "3" + iss_lines[1][1:]
    message = _error(f"ISS\n{iss_lines[0]}\n{line2}\n")
    assert message.startswith("bad.tle line 3: column 1 is '3' but line 2")
    assert LINE2_TEMPLATE in message


def test_wrong_line_number_on_line1(iss_lines: tuple[str, str]) -> None:
    line1 = "3" + iss_lines[0][1:]
    message = _error(f"{line1}\n{iss_lines[1]}\n")
    assert message.startswith("bad.tle line 1: column 1 is '3' but line 1")
    assert LINE1_TEMPLATE in message and line1 in message


def test_bad_column_is_named(iss_lines: tuple[str, str]) -> None:
    line1 = _fixed(iss_lines[0][:23] + "," + iss_lines[0][24:])  # the epoch's decimal point
    message = _error(f"ISS\n{line1}\n{iss_lines[1]}\n")
    assert "line 2: column 24 is ',' where the template has '.'" in message


def test_letter_in_a_number_is_named(iss_lines: tuple[str, str]) -> None:
    line2 = _fixed(iss_lines[1][:10] + "x" + iss_lines[1][11:])  # inclination
    message = _error(f"ISS\n{iss_lines[0]}\n{line2}\n")
    assert "column 11 is 'x' where the template has a digit or a blank" in message


def test_extra_columns_on_line1_are_rejected(iss_lines: tuple[str, str]) -> None:
    message = _error(f"{iss_lines[0]} 123\n{iss_lines[1]}\n")
    assert "the line has 73 columns but a TLE line has 69" in message


def test_no_satellites_in_text() -> None:
    with pytest.raises(ElementsError, match="holds no satellites"):
        parse_tle("\n\n   \n", "blank.tle")


def test_lenient_skips_bad_entries(iss_lines: tuple[str, str]) -> None:
    bad = iss_lines[1][:68] + str((tle_checksum(iss_lines[1]) + 1) % 10)
    text = f"ISS\n{iss_lines[0]}\n{bad}\nIRIDIUM 148\n{IRIDIUM_1}\n{IRIDIUM_2}\n"
    sats, messages = parse_tle_lenient(text, "mixed.tle")
    assert [s.name for s in sats] == ["IRIDIUM 148"]
    assert len(messages) == 1 and messages[0].startswith("mixed.tle line 3: checksum")


def test_lenient_file_read_logs_skips(
    tmp_path: Path, iss_lines: tuple[str, str], caplog: pytest.LogCaptureFixture
) -> None:
    text = f"ISS\n{iss_lines[0][:40]}\n{iss_lines[1]}\nIRIDIUM 148\n{IRIDIUM_1}\n{IRIDIUM_2}\n"
    path = _write(tmp_path, "mixed.tle", text)
    with caplog.at_level(logging.WARNING, logger="leosteer"):
        sats = read_elements(path, strict=False)
    assert [s.name for s in sats] == ["IRIDIUM 148"]
    assert "mixed.tle line 2: the line has 40 columns" in caplog.text
    with pytest.raises(ElementsError, match="mixed.tle line 2"):
        read_elements(path)


def test_empty_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "empty.tle", "")
    with pytest.raises(ElementsError, match=r"empty\.tle is empty; give a TLE"):
        read_elements(path)


def test_binary_file_with_nul_bytes(tmp_path: Path) -> None:
    path = _write(tmp_path, "image.tle", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    with pytest.raises(ElementsError, match=r"image\.tle holds NUL bytes: it is a binary file"):
        read_elements(path)


def test_undecodable_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "latin.tle", b"ISS \xff\xfe\n")
    with pytest.raises(ElementsError, match=r"latin\.tle is not UTF-8/ASCII text \(byte 0xff"):
        read_elements(path)


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.tle"
    with pytest.raises(ElementsError, match=r"nowhere\.tle' does not exist; .*--tle"):
        read_elements(path)


def test_names_without_elements(tmp_path: Path) -> None:
    path = _write(tmp_path, "names.txt", "ISS\nHUBBLE\n")
    with pytest.raises(ElementsError, match=r"names\.txt line 2: .*expected line 1 of 'ISS'"):
        read_elements(path)


# ----------------------------------------------------------------------------------------------
# Selection


@pytest.fixture(scope="module")
def sample() -> list[Satellite]:
    return load_bundled()


def test_select_by_norad_id(sample: list[Satellite]) -> None:
    assert select_satellite(sample, "43255").name == "IRIDIUM 148"
    assert select_satellite(sample, " 25544 ").name == "ISS (ZARYA)"


def test_select_by_exact_and_loose_name(sample: list[Satellite]) -> None:
    assert select_satellite(sample, "LUCKY-7").norad_id == 44406
    assert select_satellite(sample, "  astrocast 0.2 ").norad_id == 44083
    assert select_satellite(sample, "iss  (zaRYA)").norad_id == 25544


def test_exact_name_wins_over_case_insensitive(iss_lines: tuple[str, str]) -> None:
    text = f"Iss\n{iss_lines[0]}\n{iss_lines[1]}\nISS\n{IRIDIUM_1}\n{IRIDIUM_2}\n"
    sats = parse_tle(text)
    assert select_satellite(sats, "ISS").norad_id == 43255
    assert select_satellite(sats, "Iss").norad_id == 25544


def test_ambiguous_name_lists_candidates(iss_lines: tuple[str, str]) -> None:
    text = f"CUBESAT\n{iss_lines[0]}\n{iss_lines[1]}\ncubesat\n{IRIDIUM_1}\n{IRIDIUM_2}\n"
    with pytest.raises(ElementsError) as info:
        select_satellite(parse_tle(text), "Cubesat")
    message = str(info.value)
    assert "'Cubesat' is ambiguous: 2 satellites match" in message
    assert "'CUBESAT' (25544)" in message and "'cubesat' (43255)" in message
    assert "NORAD id" in message


def test_unknown_name_suggests_closest(sample: list[Satellite]) -> None:
    with pytest.raises(ElementsError) as info:
        select_satellite(sample, "IRIDUM 148", source="sample.tle")
    message = str(info.value)
    assert f"among the {len(sample)} satellites in sample.tle" in message
    assert "closest names: 'IRIDIUM 148' (43255)" in message


def test_unknown_name_suggests_names_containing_it(sample: list[Satellite]) -> None:
    with pytest.raises(ElementsError, match=r"closest names: 'ISS \(ZARYA\)' \(25544\)"):
        select_satellite(sample, "iss")


def test_unknown_norad_id(sample: list[Satellite]) -> None:
    with pytest.raises(
        ElementsError, match=rf"no satellite with NORAD id 99999 among the {len(sample)}"
    ):
        select_satellite(sample, "99999")


# ----------------------------------------------------------------------------------------------
# Epoch age and file age


def test_epoch_warning_only_beyond_three_days(sample: list[Satellite]) -> None:
    sat = select_satellite(sample, "IRIDIUM 148")
    assert epoch_warning(sat, sat.epoch_s - 2 * DAY_S, sat.epoch_s + 3 * DAY_S) is None
    warning = epoch_warning(sat, sat.epoch_s + 9 * DAY_S, sat.epoch_s + 10 * DAY_S)
    assert warning is not None and "\n" not in warning
    assert "IRIDIUM 148 (43255)" in warning and "10.0 days" in warning
    assert "about 30 km" in warning  # 3 km/day for 10 days
    before = epoch_warning(sat, sat.epoch_s - 5 * DAY_S, sat.epoch_s - 4 * DAY_S)
    assert before is not None and "5.0 days" in before


@pytest.mark.parametrize(
    ("age_s", "text"),
    [(5.0, "5 s"), (600.0, "10 min"), (3.2 * 3600, "3.2 h"), (2.1 * DAY_S, "2.1 days")],
)
def test_format_age(age_s: float, text: str) -> None:
    assert format_age(age_s) == text


# ----------------------------------------------------------------------------------------------
# The bundled sample


def test_bundled_sample_is_package_data() -> None:
    path = bundled_sample_path()
    assert path.is_file() and path.name == "sample.tle" and path.parent.name == "data"


def test_bundled_sample_contents(sample: list[Satellite]) -> None:
    assert 30 <= len(sample) <= 40
    ids = {s.norad_id for s in sample}
    assert {43255, 44406, 44083, 25544} <= ids
    assert len(ids) == len(sample)
    # A mix of orbits: LEO, geostationary (~1 rev/day) and Molniya (~2 rev/day, e ~ 0.7).
    assert any(abs(s.mean_motion_rev_day - 1.0027) < 0.01 for s in sample)
    assert any(abs(s.mean_motion_rev_day - 2.0) < 0.05 and s.satrec.ecco > 0.6 for s in sample)


def test_bundled_epoch_day(sample: list[Satellite]) -> None:
    day_s = bundled_epoch_day_s()
    assert day_s == parse_time_utc("2023-03-26T00:00:00Z")
    assert day_s % DAY_S == 0.0


@needs_shared
@pytest.mark.parametrize(
    ("file_name", "norad_id"),
    [
        ("iridium148_2023-085.tle", 43255),
        ("lucky7_2023-085.tle", 44406),
        ("astrocast02_2023-085.tle", 44083),
    ],
)
def test_bundled_lines_equal_shared_targets(
    sample: list[Satellite], file_name: str, norad_id: int
) -> None:
    (reference,) = read_elements(SHARED / "data" / "tle" / file_name)
    bundled = select_satellite(sample, str(norad_id))
    assert (bundled.name, bundled.line1, bundled.line2) == (
        reference.name,
        reference.line1,
        reference.line2,
    )


@needs_shared
def test_bundled_entries_are_verbatim_catalog_lines() -> None:
    catalog_lines = set(CATALOG.read_text().splitlines())
    sample_lines = bundled_sample_path().read_text().splitlines()
    assert len(sample_lines) % 3 == 0
    assert set(sample_lines) <= catalog_lines
    iss = select_satellite(load_bundled(), "ISS (ZARYA)")
    assert iss.line1 in catalog_lines and iss.line2 in catalog_lines


@needs_shared
def test_shared_targets_file() -> None:
    sats = read_elements(SHARED / "data" / "tle" / "targets_2023-085.tle")
    assert sorted(s.norad_id for s in sats) == [43255, 44083, 44406]


# ----------------------------------------------------------------------------------------------
# Reference files: the whole CelesTrak active catalog and Vallado's verification set


@needs_shared
def test_whole_active_catalog_reads_without_errors() -> None:
    sats = parse_tle(CATALOG.read_text(), CATALOG.name)
    assert len(sats) == 7418  # SOURCES.md
    assert len({s.norad_id for s in sats}) == 7418
    assert sum(s.name.startswith("STARLINK") for s in sats) == 3779
    assert sum(s.mean_motion_rev_day > 11.0 for s in sats) == 6650


@needs_shared
def test_vallado_verification_set_strict_checksum() -> None:
    # Three of Vallado's constructed cases (33333-33335) carry stale checksums.
    with pytest.raises(ElementsError, match=r"SGP4-VER\.TLE line 100: checksum is 4"):
        read_elements(VALLADO_TLE)
    sats, messages = parse_tle_lenient(VALLADO_TLE.read_text(), VALLADO_TLE.name)
    assert len(sats) == 30
    assert [m.split(":")[0] for m in messages] == [
        "SGP4-VER.TLE line 100",
        "SGP4-VER.TLE line 103",
        "SGP4-VER.TLE line 106",
    ]


def _tcppver_blocks() -> list[tuple[int, list[list[float]]]]:
    """Vallado's reference output: per case its NORAD id and rows of (tsince_min, x, y, z km)."""
    blocks: list[tuple[int, list[list[float]]]] = []
    for line in VALLADO_OUT.read_text().splitlines():
        fields = line.split()
        if len(fields) == 2 and fields[1] == "xx":
            blocks.append((int(fields[0]), []))
        elif fields:
            blocks[-1][1].append([float(x) for x in fields[:4]])
    return blocks


# tcppver.out prints positions to 1e-8 km; python-sgp4's own test allows 2e-7 of the printed value.
TCPPVER_TOLERANCE_KM = 10 * ONE_MILLIMETRE_KM


@needs_shared
def test_vallado_verification_set_matches_tcppver() -> None:
    # Extra columns after column 69 of line 2 (start, stop, step) are accepted.
    sats = read_elements(VALLADO_TLE, verify_checksum=False)
    assert len(sats) == 33
    blocks = _tcppver_blocks()
    assert [s.norad_id for s in sats] == [norad_id for norad_id, _ in blocks]
    compared = 0
    for sat, (_, rows) in zip(sats, blocks, strict=True):
        for tsince_min, x_km, y_km, z_km in rows:
            error, r_km, _ = sat.satrec.sgp4_tsince(tsince_min)
            if error == 0:
                assert math.dist(r_km, (x_km, y_km, z_km)) < TCPPVER_TOLERANCE_KM
                compared += 1
    assert compared > 500
