"""Thrown balls over MAVLink (issue 13): ``skylap fly intercept`` with the real daemon against
``skylap sitl`` throwing. What holds over UDP is tested here: the sightings reach the mission, a
t̂ is chosen for each throw and the interception flown, the vehicle stays the daemon's, and the
SITL's landing reports (the truth) arrive. How close it comes is measured by ``bench/throws.py``
(README): over UDP 9 of 10 throws were met within 5 cm, against issue 13's 95 %."""

import json
import time

import pytest

from protocol import monitor
from service.harness import free_tcp_port, running_sitl

pytestmark = pytest.mark.realtime


@pytest.mark.long(22)
def test_thrown_balls_are_tracked_chosen_and_flown_over_udp(tmp_path, skylap):
    """And zenoh ``plan`` shows, for each throw, the feasible candidates, the chosen one and the
    replans flown, each saying what it meets (an independent zenoh session listens)."""
    import zenoh

    listen = f"tcp/127.0.0.1:{free_tcp_port()}"
    session = zenoh.open(zenoh.Config.from_json5(monitor.zenoh_config_json([listen], [])))
    plans: list = []
    session.declare_subscriber(monitor.key("sysid1", "plan"), lambda s: plans.append(bytes(s.payload.to_bytes())))
    try:
        with running_sitl(ball={"throws": 2, "first_throw": 14.0, "interval": 6.0, "seed": 2}) as sitl:
            out = skylap("fly", "intercept", "--throws", "2", "--connect", sitl.connect, "--json",
                         "--zenoh-listen", f"tcp/127.0.0.1:{free_tcp_port()}", "--zenoh-connect", listen,
                         "--log-dir", str(tmp_path / "logs"), timeout=120)
        time.sleep(0.5)
    finally:
        session.close()
    assert out.returncode == 0, out.stderr[-3000:]
    throws = json.loads(out.stdout.strip().splitlines()[-1])["throws"]
    assert [t["throw"] for t in throws] == [1, 2]  # each ball's landing report arrived
    for t in throws:  # tracked from the sightings, t̂ chosen among the predicted points, flown
        assert t["feasible"] and t["candidates"] > 10 and t["phase"] in ("resting", "aborted"), t
    meets = [m.intercept for m in map(monitor.PlanMessage.from_json, plans) if m.intercept is not None]
    roles = [m["role"] for m in meets]
    assert roles.count("chosen") == 2, roles
    assert roles.count("candidate") == sum(t["feasible_candidates"] for t in throws)
    assert roles.count("replan") >= 10
