"""Flight logs: parts, pruning, and nothing lost from the part being written."""

import csv
import os
import time

import pytest

from service.counters import Counters
from service.flightlog import CSV_COLUMNS, FlightLog, LogLimits


def _row(k):
    return (float(k), 1.7e9 + k, "plan", "OFFBOARD", *[0.123456] * 12, 0.5, 1.0, 2.0, -3.0, None, 0.5, "")


def test_logs_are_split_into_parts_and_the_oldest_deleted_beyond_the_budget(tmp_path):
    old = tmp_path / "skylap-20200101-000000-1.csv"
    old.write_bytes(b"x" * 30_000)
    os.utime(old, (time.time() - 3600, time.time() - 3600))
    unrelated = tmp_path / "notes.txt"
    unrelated.write_bytes(b"y" * 30_000)
    flightlog = FlightLog(str(tmp_path), Counters(), LogLimits(max_part_bytes=10_000, keep_bytes=50_000))
    for k in range(2000):  # about 160 kB of rows and 60 kB of MAVLink
        flightlog.row(lambda k=k: _row(k))
        flightlog.message(b"\xfd" + bytes(21))
        if k % 200 == 0:
            time.sleep(0.01)  # distinct modification times, like a real flight
    flightlog.close()
    assert not old.exists() and unrelated.exists()
    parts = sorted(p for p in tmp_path.glob("skylap-*.csv"))
    assert len(flightlog.paths) >= 2 * 15  # a .tlog and a .csv per part
    total = sum(p.stat().st_size for p in tmp_path.glob("skylap-*"))
    assert total <= 50_000 + 2 * 10_100, total  # the budget, plus the part being written
    last = [p for p in flightlog.paths if p.endswith(".csv")][-1]
    with open(last) as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS and rows[-1][0] == "1999.0000"  # nothing lost at the end
    assert all(open(p).readline().startswith("t,unix_time,mode") for p in parts)


@pytest.mark.parametrize("limits", [dict(max_part_bytes=0), dict(max_part_bytes=10, keep_bytes=5)])
def test_bad_log_limits_are_named(limits):
    with pytest.raises(ValueError, match="log limits"):
        LogLimits(**limits)
