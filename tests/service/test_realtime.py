"""``--realtime``: granted where permitted, refused with a clear line and carried on otherwise."""

import subprocess
import sys

SCRIPT = """
import os
from service.realtime import request_realtime
for granted, what in request_realtime():
    print(granted, what)
print("policy", os.sched_getscheduler(0) & ~getattr(os, "SCHED_RESET_ON_FORK", 0) == os.SCHED_FIFO)
child = os.fork()
if child == 0:
    os._exit(0 if os.sched_getscheduler(0) == os.SCHED_OTHER else 1)
print("child normal", os.waitpid(child, 0)[1] == 0)
"""


def test_the_outcome_is_reported_and_matches_the_process_state():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    scheduling, memory = lines[0], lines[1]
    assert "scheduling:" in scheduling and "memory:" in memory
    fifo = scheduling.startswith("True")
    assert lines[2] == f"policy {fifo}"  # what it says is what the process got
    if not fifo:
        assert "not permitted" in scheduling and "instead" in scheduling
    assert lines[3] == "child normal True"  # children never inherit the real-time class
