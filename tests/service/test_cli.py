import json
import os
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


def test_plan_capped_within_the_motors_thrust_rate():
    r = run("plan", "--to", "0,0,-2", "--jerk-bound", "capped", "--thrust-rate-max", "150", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["feasible"] is True and 100 < out["max_thrust_rate"] <= 150 * (1 + 1e-9)


def test_plan_peak_and_split():
    """2 m up: 0.920 s with ``peak`` (its vertical jerk unbounded where nothing moves across),
    1.161 s with ``split``; both feasible."""
    durations = []
    for mode in ("peak", "split"):
        r = run("plan", "--to", "0,0,-2", "--jerk-bound", mode, "--json")
        assert r.returncode == 0, r.stderr
        out = json.loads(r.stdout.strip().splitlines()[-1])
        assert out["feasible"] is True
        durations.append(out["duration"])
    assert durations[0] == pytest.approx(0.920, abs=0.002) and durations[1] == pytest.approx(1.161, abs=0.002)


def test_thesis_example_from_the_cli():
    r = run("plan", "--to", "8,0,-8", "--jerk-bound", "paper", "--frame-yaw", "0", "--json")
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["duration"] == pytest.approx(2.78, rel=0.02)


@pytest.mark.parametrize("args, word", [
    (("--to", "1,2"), "--to"),
    (("--to", "1,0,0", "--a-min", "25"), "a_min"),
    (("--to", "1,0,0", "--omega-max", "-1"), "--omega-max"),
    (("--to", "1,0,0", "--thrust-rate-max", "0"), "--thrust-rate-max"),
    (("--to", "inf,0,0"), "--to"),
    (("--to", "1,0,0", "--acc", "0,0,-30"), "thrust"),
])
def test_errors_exit_non_zero_with_one_line(args, word):
    r = run("plan", *args)
    assert r.returncode != 0
    assert word in r.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize("toml,said", [
    ("[plant]\nbogus = 1\n", "bogus"),
    ("[plant\n", "--config"),
    ("[ball]\nthrows = -1\n", "[ball]: throws must be an integer >= 0"),
    ('[vehicle]\nautopilot = "inav"\n', "autopilot must be one of px4, ardupilot, got 'inav'"),
])
def test_sitl_rejects_a_bad_config_file(tmp_path, toml, said):
    bad = tmp_path / "bad.toml"
    bad.write_text(toml)
    r = run("sitl", "--config", str(bad))
    assert r.returncode == 2 and said in r.stderr


@pytest.mark.parametrize("toml,word", [
    ("[service]\nbogus = 1\n", "bogus"),
    ("[service]\nrate_hz = 200\n", "rate_hz"),
    ("[service]\nconnect = \"tcp:1:2\"\n", "connection URL"),
    ("[core]\nlatency = -1\n", "latency"),
    ("[limits]\na_max = 0.5\n", "a_max"),
    ("[limits]\nthrust_rate_max = -300\n", "thrust_rate_max must be > 0"),
    ("[limits]\nthrust_rate_max = nan\n", "thrust_rate_max must be > 0"),
    ("[servce]\n", "unknown tables"),
    ("[planner]\njerk_bound = \"loose\"\n", "loose"),
    ("[planner]\nzmin_step = 0\n", "zmin_step"),
    ("[service]\ngeofence_lower_ned = [0, 0, 0]\n", "or neither"),
    ("[service]\ngeofence_lower_ned = [0, 0, 0]\ngeofence_upper_ned = [10, 10, 0]\n", "lower < upper"),
    ("[service]\nprofile = \"vehicle\"\n", "a real vehicle needs a geofence"),
    ("[service]\nprofile = \"drone\"\n", "profile"),
    ("[service]\nsetpoint = \"velocity\"\n", "setpoint"),
    ("[service]\nautopilot_address = \"px4:14580\"\n", "autopilot_address"),
    ("[service]\nautopilot = \"inav\"\n", "autopilot must be auto, px4 or ardupilot"),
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


# Issue 15's CLI defects, each as the user met it.

def _main(*argv):
    """``skylap ARGV`` in process: the exit status (argparse's errors exit through SystemExit)."""
    from service.cli import main

    try:
        return main(list(argv))
    except SystemExit as exit:
        return exit.code


@pytest.mark.parametrize("argv, option", [
    (("plan", "--to", "1,0,0", "--frame-yaw", "foo"), "--frame-yaw"),
    (("plan", "--to", "1,0,0", "--plot", "/nonexistent/x.png"), "--plot"),
    (("plan", "--to", "0,0,0"), "--to"),  # was a zero plan: thrust [inf, 0], JSON Infinity
    (("plan", "--to", "1,0,0", "--optimize", "none", "--alpha-x", "-1"), "--alpha-x"),  # was 2.9e59 s
    (("sitl", "--instance", "-1"), "instance"),  # was system id 0, the broadcast id
    (("fly", "lap", "circle", "--laps", "0"), "--laps"),
    (("fly", "lap", "circle", "--time-scaling", "--no-store"), "--time-scaling"),
    (("fly", "lap", "circle", "--step", "measured", "--measure-laps", "1", "--no-store"), "--measure-laps"),
    (("identify", "--fast-time", "--out", "/nonexistent/x.toml"), "--out"),
])
def test_bad_values_are_one_line_errors_naming_the_value(capsys, argv, option):
    assert _main(*argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and option in err.strip().splitlines()[-1], err


def test_sysid_zero_is_refused():
    from sitl.vehicle import VehicleConfig

    with pytest.raises(ValueError, match="broadcast"):
        VehicleConfig(sysid=0)


def test_negative_vectors_work_for_every_option():
    from service.cli import build_parser
    from service.cli.common import join_negative_values

    def parse(*argv):
        return build_parser().parse_args(join_negative_values(list(argv)))

    assert parse("serve", "--mission", "-1,0,-5;2,0,-5").mission == "-1,0,-5;2,0,-5"
    assert parse("fly", "lap", "circle", "--center", "-1,0,-5").center == "-1,0,-5"
    assert parse("identify", "--start", "-2,1,-3").start == "-2,1,-3"
    assert parse("plan", "--to", "-1,0,-1", "--from", "-3,2,-5").start == "-3,2,-5"
    assert parse("fly", "lap", "circle", "--speed-step", "-0.1").speed_step == -0.1


def test_version_and_help_for_every_option_with_its_default(capsys):
    import argparse

    from service.cli import _subparsers, build_parser

    assert _main("--version") == 0
    assert capsys.readouterr().out.startswith("skylap ")
    parser = build_parser()
    missing = [(sp.prog, a.option_strings or a.dest) for sp in (parser, *_subparsers(parser))
               for a in sp._actions if a.help is None and not isinstance(a, argparse._SubParsersAction)]
    assert missing == []
    assert _main("plan", "--help") == 0
    assert "(default: 20.0)" in capsys.readouterr().out  # --a-max


def test_plan_intercept_json_contract_and_an_unreachable_point(capsys):
    """Issue 13: the plan contract plus the interception's fields; an unreachable point is one
    line that says how far beyond reach it is."""
    assert _main("plan", "--intercept", "3,0,-1", "--at", "1.0", "--from", "0,0,0", "--json") == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["intercept_time"] == 1.0 and out["intercept_error_m"] < 1e-3 and out["feasible"]
    assert out["time_to_rest_s"] == pytest.approx(out["duration"]) and out["time_to_rest_s"] > 1.0
    assert 0 < out["c_x"] <= 1 and 0 < out["c_z"] <= 1 and len(out["axis_cases"]) == 3
    assert _main("plan", "--intercept", "30,0,-1", "--at", "0.5") == 2
    assert "m beyond the reachable set along x" in capsys.readouterr().err
    assert _main("plan", "--intercept", "3,0,-1") == 2
    assert "--at" in capsys.readouterr().err


PLANS = (["--to", "10,0,-5"], ["--to", "3,4,2", "--samples", "0.25"], ["--to", "0,0,-0.5", "--optimize", "none"],
         ["--to", "20,-5,-10", "--optimize", "alpha", "--frame-yaw", "30"],
         ["--to", "5,0,-5", "--vel", "1,0,0", "--acc", "0.5,0,1", "--jerk-bound", "verified"],
         ["--intercept", "3,1,-2", "--at", "2"],
         ["--intercept", "3,1,-2", "--at", "2", "--space-min", "-10,-10,-10", "--space-max", "10,10,0"])
#: ``skylap plan`` for each of PLANS in one process; prints their JSON, then whether numba was imported
PLAN_ALL = """
import contextlib, io, json, sys
from service.cli import main
for argv in json.loads(sys.argv[1]):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["plan", *argv, "--json"]) == 0
    result = json.loads(out.getvalue())
    result.pop("compute_us")
    print(json.dumps(result, sort_keys=True))
print("numba imported" if "numba" in sys.modules else "no numba")
"""


def test_plan_runs_ahead_of_time_kernels_without_numba_and_plans_exactly_what_the_jit_plans():
    """Issue 15: ``skylap plan`` starts in 0.3-0.5 s (bench/startup.py) because it runs the
    kernels compiled ahead of time, without importing numba; its plans are bit for bit the JIT's."""
    def plans(aot: str):
        out = subprocess.run([sys.executable, "-c", PLAN_ALL, json.dumps(PLANS)], capture_output=True,
                             text=True, timeout=120, env={**os.environ, "SKYLAP_AOT": aot})
        assert out.returncode == 0, out.stderr[-2000:]
        return out.stdout.strip().splitlines()
    ahead, jit = plans("1"), plans("0")
    assert ahead[-1] == "no numba" and jit[-1] == "numba imported"
    assert len(ahead) == len(PLANS) + 1 and ahead == jit[:-1] + ["no numba"]


def test_a_failed_ahead_of_time_build_is_said_and_the_plan_made_with_the_jit(tmp_path):
    blocked = tmp_path / "not-a-directory"
    blocked.write_text("")
    out = subprocess.run([sys.executable, "-m", "service.cli", "plan", "--to", "1,0,0", "--json"],
                         capture_output=True, text=True, timeout=120,
                         env={**os.environ, "SKYLAP_CACHE": str(blocked)})
    assert out.returncode == 0, out.stderr
    assert "first run: compiling the planner ahead of time" in out.stderr
    assert "the ahead-of-time build failed" in out.stderr and "planning with numba's JIT" in out.stderr
    assert json.loads(out.stdout)["feasible"] is True


ZENOH_BUSY_AT_EXIT = """
import sys, threading, zenoh
from service.cli import entry
config = zenoh.Config()
config.insert_json5("scouting/multicast/enabled", "false")
session = zenoh.open(config)
publisher = session.declare_publisher("skylap/test/busy")
def publish_forever():
    while True:
        publisher.put("x")
threading.Thread(target=publish_forever, daemon=True).start()
sys.argv = ["skylap", "plan", "--to", "1,0,0", "--json"]
entry()
"""


def test_the_executable_exits_cleanly_while_zenoh_is_busy_on_another_thread():
    """A zenoh call returning to a Python thread during the interpreter's finalisation aborts the
    process (SIGABRT, "FATAL: exception not rethrown"): this script, ending in ``sys.exit(main())``
    instead, aborted in 10 of 10 runs with eclipse-zenoh 1.10.2 on Python 3.11. ``entry`` skips the finalisation;
    the plan's JSON still arrives whole."""
    for _ in range(3):
        r = subprocess.run([sys.executable, "-c", ZENOH_BUSY_AT_EXIT], capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 0, r.stderr[-2000:]
        assert json.loads(r.stdout.strip().splitlines()[-1])["feasible"] is True


def test_jerk_bound_auto_flies_verified_in_fast_time_only_beside_a_px4_mixer_that_never_raises_the_thrust():
    """The fast-time commands fly the core the daemon would fly beside their SITL: ``verified`` under
    MC_AIRMODE 0 (PX4's default), the configured ``split`` under 1 and 2 and beside ArduPilot,
    which reports no airmode; and always without a wall clock."""
    from dataclasses import replace

    from service.cli.common import fast_time_core
    from service.config import service_config
    from service.daemon import ServiceConfig
    from service.planning.decoupling import JerkBound
    from sitl.vehicle import VehicleConfig

    auto = service_config(None, {})

    def flown(config, airmode, autopilot="px4"):
        vehicle = VehicleConfig(autopilot=autopilot, plant=replace(VehicleConfig().plant, airmode=airmode))
        core = fast_time_core(config, vehicle)
        assert core.plan_deadline is None and core.limits == config.core.limits
        return core.planner.jerk_bound

    assert flown(auto, 0) is JerkBound.VERIFIED
    assert flown(auto, 1) is flown(auto, 2) is flown(auto, 0, "ardupilot") is JerkBound.SPLIT
    assert flown(ServiceConfig(), 0) is JerkBound.SPLIT  # a mode the configuration names is kept
    assert auto.core_beside(None) is auto.core


def test_the_planner_table_chooses_the_daemons_jerk_bound(tmp_path):
    from service.config import ConfigError, service_config
    from service.planning.decoupling import JerkBound

    default = service_config(None, {})
    assert default.jerk_bound_auto and default.core.planner.jerk_bound is JerkBound.SPLIT
    chosen = tmp_path / "service.toml"
    chosen.write_text('[planner]\njerk_bound = "tight"\n')
    named = service_config(str(chosen), {})
    assert not named.jerk_bound_auto and named.core.planner.jerk_bound is JerkBound.TIGHT
    chosen.write_text('[planner]\njerk_bound = "auto"\neps = 0.002\n')
    auto = service_config(str(chosen), {})
    assert auto.jerk_bound_auto and auto.core.planner.jerk_bound is JerkBound.SPLIT and auto.core.planner.eps == 0.002
    chosen.write_text('[planner]\njerk_bound = "fastest"\n')
    with pytest.raises(ConfigError, match=r"\[planner\].*fastest"):
        service_config(str(chosen), {})

