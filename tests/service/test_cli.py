import json
import subprocess
import sys

import numpy as np
import pytest


def run(*args):
    return subprocess.run([sys.executable, "-m", "service.cli", *args], capture_output=True, text=True,
                          timeout=120)


def test_plan_json_contract():
    r = run("plan", "--to", "3,-2,-1", "--from", "-3,2,-5", "--vel=1,-2,0.5", "--samples", "0.1",
            "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("duration", "alpha_x", "alpha_z", "zdd_min", "jerk_max", "frame_yaw_deg", "feasible",
                "max_body_rate", "thrust_min", "thrust_max", "axes", "compute_us", "samples"):
        assert key in out
    assert out["feasible"] is True
    s = out["samples"]
    assert s["t"][0] == 0.0 and s["t"][-1] == pytest.approx(out["duration"])
    assert np.allclose(s["pos_ned"][0], [-3, 2, -5]) and np.allclose(s["pos_ned"][-1], [3, -2, -1])
    assert np.allclose(s["vel_ned"][0], [1, -2, 0.5])
    for name in "xyz":
        ax = out["axes"][name]
        assert all(0 < t < ax["duration"] for t in ax["switch_times"])
    # Hover start: thrust g pointing up, i.e. NED acceleration zero and level attitude.
    assert np.allclose(s["q_ned_frd"][0], [1, 0, 0, 0], atol=1e-12)


def test_thesis_example_from_the_cli():
    r = run("plan", "--to", "8,0,-8", "--jerk-bound", "paper", "--frame-yaw", "0", "--json")
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["duration"] == pytest.approx(2.78, rel=0.02)


@pytest.mark.parametrize("args, word", [
    (("--to", "1,2"), "--to"),
    (("--to", "1,0,0", "--a-min", "25"), "a_min"),
    (("--to", "1,0,0", "--omega-max", "-1"), "--omega-max"),
    (("--to", "inf,0,0"), "--to"),
    (("--to", "1,0,0", "--acc", "0,0,-30"), "thrust"),
])
def test_errors_exit_non_zero_with_one_line(args, word):
    r = run("plan", *args)
    assert r.returncode != 0
    assert word in r.stderr.strip().splitlines()[-1]


def test_sitl_rejects_a_bad_config_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant]\nbogus = 1\n")
    r = run("sitl", "--config", str(bad))
    assert r.returncode == 2 and "bogus" in r.stderr
    broken = tmp_path / "broken.toml"
    broken.write_text("[plant\n")
    r = run("sitl", "--config", str(broken))
    assert r.returncode == 2 and "--config" in r.stderr


@pytest.mark.parametrize("toml,word", [
    ("[service]\nbogus = 1\n", "bogus"),
    ("[service]\nrate_hz = 200\n", "rate_hz"),
    ("[service]\nconnect = \"tcp:1:2\"\n", "connection URL"),
    ("[core]\nlatency = -1\n", "latency"),
    ("[limits]\na_max = 0.5\n", "a_max"),
    ("[servce]\n", "unknown tables"),
    ("[service]\ngeofence_lower_ned = [0, 0, 0]\n", "or neither"),
    ("[service]\ngeofence_lower_ned = [0, 0, 0]\ngeofence_upper_ned = [10, 10, 0]\n", "lower < upper"),
    ("[service]\nprofile = \"vehicle\"\n", "a real vehicle needs a geofence"),
    ("[service]\nprofile = \"drone\"\n", "profile"),
    ("[service]\nsetpoint = \"velocity\"\n", "setpoint"),
    ("[service]\nautopilot_address = \"px4:14580\"\n", "autopilot_address"),
])
def test_service_rejects_bad_config_before_flying(tmp_path, toml, word):
    bad = tmp_path / "service.toml"
    bad.write_text(toml)
    r = run("fly", "goto", "1,0,-2", "--config", str(bad), "--no-zenoh")
    assert r.returncode == 2, r.stderr
    assert word in r.stderr.strip().splitlines()[-1]


def test_fly_goto_needs_valid_waypoints():
    r = run("fly", "goto", "1,0", "--no-zenoh")
    assert r.returncode == 2 and "waypoint" in r.stderr
