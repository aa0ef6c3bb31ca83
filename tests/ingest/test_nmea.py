"""The NMEA reader's compiled scan against its reference (numpy checksums, polars string fields).

Both must give the same rows, counts and issues (the warnings with their line numbers) on every kind
of line: good sentences, bad checksums, garbage, blanks, CR line ends, over-long lines, empty and
missing fields, a GGA before any RMC, midnight, and fields only polars reads (the scan hands the file
to the reference). ``span`` must give the first and last second of the rows.
"""

from __future__ import annotations

import gzip
from pathlib import Path
from zoneinfo import ZoneInfo

import pytest

from pipelines.ingest.formats import nmea, nmea_scan

from .leafgen import make_drive, nmea_lines, nmea_sentence

T0 = 1_367_484_661  # 2013-05-02 08:51:01 UTC


def _write(path: Path, lines: list[str], gz: bool = False, eol: str = "\n") -> Path:
    text = (eol.join(lines) + eol).encode("latin-1")
    path.write_bytes(gzip.compress(text) if gz else text)
    return path


def _same(path: Path) -> tuple:
    fast = nmea.read_nmea(path, path.name)
    ref = nmea.read_nmea(path, path.name, fast=False)
    assert fast[0].schema == ref[0].schema
    assert fast[0].equals(ref[0])
    assert fast[1:] == ref[1:]
    s0, s1 = nmea.span(path, path.parent, ZoneInfo("UTC"))
    rows = fast[0]
    assert (s0, s1) == ((rows["ts_us"].min(), rows["ts_us"].max()) if rows.height else (None, None))
    return fast


def _defects() -> list[str]:
    lines = nmea_lines(make_drive(T0, 40))
    lines[3] = lines[3][:-2] + "00"  # bad checksum
    lines[7] = "garbage, not a sentence"
    lines[9] = ""  # blank
    lines[11] = "$GPRMC" + ",x" * 80  # over-long: no sentence
    lines[13] = lines[13].replace("*", "")  # no checksum at all
    lines[15] = nmea_sentence("GPRMC,091000.00,V,,,,,,,020513,,,N")  # no fix, empty fields
    lines[17] = nmea_sentence("GPGGA,091001.00,,,,,0,00,,,M,,M,,")  # fix quality 0
    lines[19] = nmea_sentence("GPGSV,3,1,11,01,02,03,04")  # another sentence: read, not used
    lines[21] = nmea_sentence("GPRMC,091002.00,A,5048.0377,S,00429.7118,W")  # short: no date
    lines[23] = nmea_sentence("GNGGA,091003.5,5048.0377,N,00429.7118,E,2,10,2.0,-0012.5,M,46.0,M,,")
    wrap = [  # a GGA past midnight whose latest RMC was the day before
        nmea_sentence("GPRMC,235959.00,A,5048.0377,N,00429.7118,E,000.1,304.2,020513,,,A"),
        nmea_sentence("GPGGA,000001.00,5048.0377,N,00429.7118,E,1,10,2.0,0118.6,M,46.0,M,,"),
    ]
    return [
        nmea_sentence("GPGGA,085100.00,5048.0377,N,00429.7118,E,1,10,2.0,0118.6,M,46.0,M,,"),
        *lines,
        *wrap,
    ]


def test_scan_equals_reference_on_every_defect(tmp_path: Path) -> None:
    rows, counts, issues = _same(_write(tmp_path / "a.nmea", _defects()))
    assert counts["nmea_bad_checksum"] == 2 and counts["nmea_garbage"] == 2
    messages = [i.message for i in issues]
    assert "2 line(s) fail the NMEA checksum and were skipped (lines 5, 15)" in messages
    assert "2 line(s) are not NMEA sentences and were skipped (lines 9, 13)" in messages
    assert rows.height > 30


def test_the_scan_reads_the_defects_itself(tmp_path: Path) -> None:
    """The defects above are all canonical fields: the scan does not hand the file to polars."""
    import numpy as np

    buf = np.frombuffer(_write(tmp_path / "a.nmea", _defects()).read_bytes(), np.uint8)
    assert nmea_scan.scan(buf)[-1] == -1


@pytest.mark.parametrize(
    "odd",
    [
        "GPRMC,0851.5,A,5048.0377,N,00429.7118,E,000.1,304.2,020513,,,A",  # short time of day
        "GPRMC,085101.00,A,5048.0377,N,00429.7118,E,1e1,304.2,020513,,,A",  # exponent
        "GPRMC,085101.00,A,.5,N,00429.7118,E,000.1,304.2,020513,,,A",  # no integer part
        "GPRMC,085101.00,A,5048.0377,N,00429.7118,E,000.1,304.2,0205131,,,A",  # 7-digit date
        "GPRMC,085101.00,A,5048.0377,N,00429.7118,E,000.1,304.2,310213,,,A",  # no such day
        "GPGGA,085101.00,5048.0377,N,00429.7118,E,1.0,10,2.0,0118.6,M,46.0,M,,",  # quality 1.0
        "GPGGA,085101.00,5048.0377,N,00429.7118,E,1,10,2.0, 118.6,M,46.0,M,,",  # a blank
        "GPGGA,085101.00,5048.03\xe97,N,00429.7118,E,1,10,2.0,0118.6,M,46.0,M,,",  # not ASCII
    ],
)
def test_a_field_only_polars_reads_gives_the_reference(tmp_path: Path, odd: str) -> None:
    lines = nmea_lines(make_drive(T0, 10))
    lines.insert(5, nmea_sentence(odd))
    _same(_write(tmp_path / "odd.nmea", lines))


def test_crlf_gzip_midnight_and_empty(tmp_path: Path) -> None:
    lines = nmea_lines(make_drive(1_367_539_190, 20))  # 2013-05-02 23:59:50 UTC, across midnight
    rows, _, _ = _same(_write(tmp_path / "m.nmea.gz", lines, gz=True, eol="\r\n"))
    assert rows.height == 20
    _same(_write(tmp_path / "e.nmea", []))
    _same(_write(tmp_path / "g.nmea", ["no sentence here", "", "$GPXXX*00"]))
