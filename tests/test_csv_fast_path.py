"""Large CSV logs go through a block reader (pyarrow) with vectorised checks; it must read exactly what the
row parser reads, and hand every file it cannot judge to the row parser, whose messages name row and column."""
from __future__ import annotations

import glob
from pathlib import Path

import pandas as pd
import pytest

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.results import LogSpec
from aliv3_ident.ingest.readers import csv_tidy, max_log_bytes, read_log, sensor_csv

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted(glob.glob(str(ROOT / "data/raw/*/*.csv")) + glob.glob(str(ROOT / "tests/fixtures/**/*.csv"),
                                                                     recursive=True))


def _both(mod, path, monkeypatch):
    """(row parser's result or error text, block reader's result or error text)."""
    out = []
    for limit in (10 ** 12, 0):
        monkeypatch.setattr(mod, "FAST_MIN_BYTES", limit)
        try:
            out.append(mod.read(Path(path)))
        except InputError as e:
            out.append(str(e))
    return out


@pytest.mark.parametrize("mod", [csv_tidy, sensor_csv], ids=["csv", "sensor_csv"])
def test_block_reader_reads_every_campaign_and_fixture_csv_exactly_as_the_row_parser(mod, monkeypatch):
    used = []
    real = csv_tidy.fast_frame

    def spy(*a, **k):
        r = real(*a, **k)
        used.append(r is not None)
        return r

    monkeypatch.setattr(mod, "fast_frame", spy)
    assert len(FILES) > 20
    for f in FILES:
        slow, fast = _both(mod, f, monkeypatch)
        if isinstance(slow, str) or isinstance(fast, str):
            assert slow == fast, f
            continue
        pd.testing.assert_frame_equal(slow, fast, check_exact=True, obj=f)
        assert slow.attrs == fast.attrs, f
    assert sum(used) > 10                          # the block reader did take most of them


@pytest.mark.parametrize("text, column", [
    ("t [s];v [V]\n0;1,5\n1;4.821\n", "v [V]"),          # a '.' in a decimal-comma file
    ("t [s],v [V]\n0,1.5\n1,inf\n", "v [V]"),            # an infinity
    ("t [s],v [V]\n0,1.5\n1,2.5,3\n", "#3"),             # a row longer than the header
    ("t [s],v [V]\n0,1.5\n1,abc\n", "v [V]"),            # not a number
])
def test_what_the_block_reader_refuses_is_named_by_the_row_parser(tmp_path, monkeypatch, text, column):
    p = tmp_path / "log.csv"
    p.write_text(text)
    slow, fast = _both(csv_tidy, p, monkeypatch)
    assert isinstance(fast, str) and fast == slow
    assert "row 3" in fast and column in fast


def test_blank_lines_and_quotes_keep_their_line_numbers(tmp_path, monkeypatch):
    p = tmp_path / "log.csv"
    p.write_text('t [s],v [V],note\n0,1.5,"a, b"\n\n1,2.5,c\n')
    slow, fast = _both(csv_tidy, p, monkeypatch)
    pd.testing.assert_frame_equal(slow, fast, check_exact=True)
    assert list(fast.index) == [2, 4]


def test_the_size_limit_is_a_setting_of_the_log_entry(tmp_path):
    p = tmp_path / "log.csv"
    p.write_text("t [s],v [V]\n" + "0,1.5\n" * 50)
    spec = LogSpec("log", "pwm_rpm", "csv", p, {"max_mb": 0.0001})
    assert max_log_bytes(spec) == 100 and max_log_bytes(LogSpec("l", "k", "csv", p)) == 200_000_000
    with pytest.raises(InputError, match="at most 100 bytes.*max_mb"):
        read_log(spec)
