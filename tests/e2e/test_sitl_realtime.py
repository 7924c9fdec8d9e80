"""``skylap sitl`` keeps wall time after its process is stalled (issue 9's runaway clock)."""

import os
import signal
import time

import pytest

pytestmark = pytest.mark.realtime


def sim_and_wall(gcs, count=25):
    """(simulation time, wall time) of the newest of ``count`` ATTITUDE_QUATERNION messages."""
    for _ in range(count):
        msg = gcs.recv_match(type="ATTITUDE_QUATERNION", blocking=True, timeout=5)
        assert msg is not None
    return msg.time_boot_ms / 1000.0, time.monotonic()


def drain(gcs):
    while gcs.recv_match(blocking=False) is not None:
        pass


def test_after_a_stall_simulation_time_runs_at_wall_rate(sitl):
    gcs = sitl.gcs
    sim_and_wall(gcs)
    os.kill(sitl.process.process.pid, signal.SIGSTOP)
    time.sleep(0.3)
    os.kill(sitl.process.process.pid, signal.SIGCONT)
    time.sleep(0.5)
    drain(gcs)  # what was sent while catching up
    sim0, wall0 = sim_and_wall(gcs, 1)
    time.sleep(3.0)
    drain(gcs)
    sim1, wall1 = sim_and_wall(gcs, 1)
    ratio = (sim1 - sim0) / (wall1 - wall0)
    # The bug ran it at 2.2x wall time; a loaded machine may make it slip below 1, never race.
    assert 0.7 < ratio < 1.1, ratio
