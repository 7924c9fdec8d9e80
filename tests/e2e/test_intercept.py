"""Thrown balls met over MAVLink (issue 13): ``skylap fly intercept`` with the real daemon against
``skylap sitl`` throwing, the SITL's landing reports (the closest approach) as the truth."""

import json

import pytest

from service.harness import running_sitl

pytestmark = pytest.mark.realtime


def test_thrown_balls_are_met_over_udp(tmp_path, skylap):
    with running_sitl(ball={"throws": 2, "first_throw": 14.0, "interval": 6.0, "seed": 2}) as sitl:
        out = skylap("fly", "intercept", "--throws", "2", "--connect", sitl.connect, "--json", "--no-zenoh",
                     "--log-dir", str(tmp_path / "logs"), timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    throws = summary["throws"]
    assert [t["throw"] for t in throws] == [1, 2]
    assert summary["feasible"] == 2 and summary["hits_within_5cm"] == 2, throws
    assert all(t["q_hat_shift_m"] > 0.02 for t in throws)  # the prediction moved, and was met
