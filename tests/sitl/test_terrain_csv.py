"""Hostile terrain CSV files: one clear error naming the file (line, column), exit 2, nothing written."""

from __future__ import annotations

import pytest

from sitl.cli import main
from sitl.terrain import TerrainFileError, csvfile, make_terrain


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", r"binary data \(a NUL byte at offset 8\)"),
        (b"distance_m,elevation_m\n0,1\n\xff\xfe,2\n", r"not UTF-8 text \(byte 0xff at offset 27\)"),
        (b"distance_m,elevation_m\n0,1\n1,\n", r"line 3: elevation_m '' is not a number"),
        (b"distance_m,elevation_m\n0,1\n1e400,2\n", r"line 3: distance_m is '1e400', must be finite"),
        (b"distance_m,elevation_m\n0,1\n1,3e9\n", r"line 3: elevation_m '3e9' is beyond \+-1e\+07 m"),
        (b"distance_m,elevation_m\n0,1\nten,2\n", r"line 3: distance_m 'ten' is not a number"),
        (b"elevation_m\n0\n1\n", r"line 1: missing column 'distance_m'"),
        (b"just some words\n", r"no header 'distance_m,elevation_m' and no points"),
    ],
)
def test_hostile_csv_is_one_clear_error(tmp_path, content, match):
    p = tmp_path / "hostile.csv"
    p.write_bytes(content)
    with pytest.raises(TerrainFileError, match=match) as exc:
        make_terrain(f"file:{p}")
    assert str(exc.value).startswith(str(p))


def test_a_spreadsheet_byte_order_mark_is_fine(tmp_path):
    p = tmp_path / "excel.csv"
    p.write_bytes(b"\xef\xbb\xbfdistance_m,elevation_m\r\n0,1\r\n10,3\r\n")
    assert make_terrain(f"file:{p}").height(5.0) == pytest.approx(2.0)


def test_huge_files_are_refused_before_reading(tmp_path, monkeypatch):
    p = tmp_path / "huge.csv"
    with open(p, "wb") as fh:  # a sparse 100 MB file: refused on its size, never read
        fh.truncate(100 * 1024 * 1024)
    with pytest.raises(TerrainFileError, match=r"104.9 MB, larger than the 67 MB"):
        make_terrain(f"file:{p}")
    monkeypatch.setattr(csvfile, "MAX_POINTS", 3)
    q = tmp_path / "many.csv"
    q.write_text("distance_m,elevation_m\n" + "".join(f"{i},0\n" for i in range(4)))
    with pytest.raises(TerrainFileError, match="4 points, more than the 3 allowed"):
        make_terrain(f"file:{q}")


def test_the_cli_exits_2_with_one_line_and_writes_no_truth_log(tmp_path, capsys):
    bad = tmp_path / "garbage.csv"
    bad.write_bytes(bytes(range(256)) * 4)
    truth = tmp_path / "truth.mcap"
    code = main(["--terrain", f"file:{bad}", "--duration", "1", "--out", "udpout:127.0.0.1:9",
                 "--truth-log", str(truth)])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "binary data" in err[0]
    assert not truth.exists()
