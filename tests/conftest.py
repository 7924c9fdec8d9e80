"""Fixtures shared by the tests: the SITL in a thread or in its own process, free ports, the CLI.

Tests marked ``realtime`` fly against the wall clock (the SITL and the daemon in real time); the
Makefile runs them in a phase of their own, two at a time, after the fast-time phase, so they
never share the two cores with CPU-heavy tests. Tests marked ``long(seconds)`` start first, the
longest first, and the Makefile hands out one test at a time (``--maxschedchunk 1``): the workers
then finish together instead of one flying the 56 s lap test alone at the end.
"""

import asyncio
import os
import subprocess
import sys
import threading
import time

import pytest
from hypothesis import settings

from protocol.autopilots import heartbeat_mode
from service.harness import loopback_ports, running_sitl
from sitl.endpoint import VehicleEndpoint
from sitl.vehicle import VehicleConfig


# No test asserts a wall-clock time: hypothesis' per-example deadline is one (a kernel loading
# from numba's cache on its first call took 314 ms beside a busy process).
settings.register_profile("skylap", deadline=None)
settings.load_profile("skylap")


def pytest_configure(config):
    config.addinivalue_line("markers", "realtime: flies in real time against the wall clock "
                                       "(run in a serial phase: make test)")
    config.addinivalue_line("markers", "long(seconds): flies about that long; started first, longest "
                                       "first (scheduling only)")


def pytest_collection_modifyitems(items):
    def flight_s(item):
        marker = item.get_closest_marker("long")
        return marker.args[0] if marker is not None else 0.0

    items.sort(key=flight_s, reverse=True)  # stable: the rest keep their order


@pytest.fixture
def sitl_endpoint():
    """The SITL endpoint on free loopback ports, in a thread of this process (its state readable)."""
    endpoint = VehicleEndpoint(VehicleConfig(**loopback_ports()))
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_until_complete, args=(endpoint.run(),), daemon=True)
    thread.start()
    try:
        yield endpoint
    finally:
        loop.call_soon_threadsafe(endpoint.stop)
        thread.join(timeout=5)


class Sitl:
    """``skylap sitl`` in its own process, with helpers that read its modes from the GCS link."""

    def __init__(self, process):
        self.process, self.gcs, self.ports = process, process.gcs, process.ports
        self.connect = process.connect

    def mode(self, timeout=3.0):
        """The mode of the next heartbeat, by its autopilot's name (what was buffered before is
        dropped)."""
        while self.gcs.recv_match(blocking=False) is not None:
            pass
        hb = self.gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=timeout)
        return heartbeat_mode(hb) if hb is not None else None

    def wait_mode(self, wanted, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.mode() == wanted:
                return True
        return False

    def command(self, command, *params):
        params = list(params) + [0.0] * (7 - len(params))
        self.gcs.mav.command_long_send(1, 1, command, 0, *params)


@pytest.fixture
def sitl():
    with running_sitl() as process:
        yield Sitl(process)


@pytest.fixture(params=["px4", "ardupilot"])
def any_autopilot_sitl(request):
    """``skylap sitl`` as PX4, and as ArduPilot with its default GUID_OPTIONS (0)."""
    with running_sitl(vehicle={"autopilot": request.param}) as process:
        sitl = Sitl(process)
        sitl.autopilot = request.param
        yield sitl


@pytest.fixture
def micro_sitl():
    """``skylap sitl --airframe micro``, with a noisy gyro (for the identification)."""
    with running_sitl(vehicle={"rate_noise": 0.02}, airframe="micro") as process:
        yield Sitl(process)


@pytest.fixture
def key_file(tmp_path):
    """A MAVLink signing key, mode 0600, shared by the SITL and the daemon."""
    path = tmp_path / "mavlink.key"
    path.write_text(os.urandom(32).hex())
    os.chmod(path, 0o600)
    return str(path)


@pytest.fixture
def signed_sitl(key_file):
    """``skylap sitl`` requiring signed MAVLink with ``key_file``."""
    with running_sitl(vehicle={"signing": "require", "signing_key_file": key_file}) as process:
        yield Sitl(process)


@pytest.fixture
def skylap():
    """Run ``skylap ARGS...`` in a subprocess; the CompletedProcess."""
    def run(*args, timeout=120):
        return subprocess.run([sys.executable, "-m", "service.cli", *args], capture_output=True,
                              text=True, timeout=timeout)
    return run
