"""gfopt._csv: the messages every numeric CSV reader gives, and both readers that use it."""

from __future__ import annotations

import pytest

from gfopt import catalogue
from gfopt._csv import parse_row, read_text
from gfopt.errors import FormatError


def test_read_text_names_a_missing_or_unreadable_file(tmp_path):
    (tmp_path / "ok.csv").write_text("t\n1\n", encoding="utf-8")
    assert read_text(tmp_path / "ok.csv", missing="m", unreadable="u") == "t\n1\n"
    with pytest.raises(FormatError, match=r"gone\.csv: no such thing$"):
        read_text(tmp_path / "gone.csv", missing="no such thing", unreadable="u")
    (tmp_path / "latin1.csv").write_bytes(b"t\n\xe9\n")
    with pytest.raises(FormatError, match=r"latin1\.csv: cannot read it \(.*codec can't decode"):
        read_text(tmp_path / "latin1.csv", missing="m", unreadable="cannot read it")
    (tmp_path / "adir").mkdir()
    with pytest.raises(FormatError, match=r"adir: cannot read it \(.*Is a directory"):
        read_text(tmp_path / "adir", missing="m", unreadable="cannot read it")


def test_parse_row_names_the_line_and_the_first_bad_column():
    names = ["t", "x", "y"]
    assert parse_row(["0", " 1.5", "inf"], names, "f:2") == [0.0, 1.5, float("inf")]
    with pytest.raises(FormatError, match=r"^f:2: has 2 fields, the header has 3$"):
        parse_row(["0", "1"], names, "f:2")
    with pytest.raises(FormatError, match=r"^f:3: column x: 'one' is not a number$"):
        parse_row(["0", " one ", "zero"], names, "f:3")
    # With `finite`, the first cell that is not finite is named, before a later bad cell.
    with pytest.raises(FormatError, match=r"^f:4: column x: value is not finite$"):
        parse_row(["0", "nan", "zero"], names, "f:4", finite=True)


def test_both_readers_say_which_file_is_missing(tmp_path):
    from gfopt.calibrate import read_recording
    from gfopt.simulate import read_trajectory_csv

    with pytest.raises(FormatError, match=r"nope\.csv: no such trajectory file$"):
        read_trajectory_csv(tmp_path / "nope.csv")
    layout = catalogue.load("hm2017-proposed")
    with pytest.raises(FormatError, match=r"nope\.csv: no such recording file$"):
        read_recording(tmp_path / "nope.csv", layout)
    header = "t,segment,command," + ",".join(f"a_{i}" for i in layout.ids)
    (tmp_path / "rec.csv").write_text(header + "\n0,0,0" + ",0" * (layout.n_sensors - 1) + "\n")
    with pytest.raises(FormatError, match=r"rec\.csv:2: has \d+ fields, the header has \d+$"):
        read_recording(tmp_path / "rec.csv", layout)
