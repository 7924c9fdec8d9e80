"""Running the SITL as a user does, for the demo, the benches and the tests.

:func:`running_sitl` starts ``skylap sitl`` in its own process (its own interpreter and GIL, like
PX4 SITL beside an offboard client) on free loopback ports, waits for its first heartbeat and
stops it on exit.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Iterator

from pymavlink import mavutil

from .config import toml_value


def loopback_ports() -> dict[str, int]:
    """Four free loopback UDP ports, as :class:`sitl.vehicle.VehicleConfig` keys."""
    ports = {}
    for key in ("offboard_local_port", "offboard_remote_port", "gcs_local_port", "gcs_remote_port"):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            ports[key] = s.getsockname()[1]
    return ports


def free_tcp_port() -> int:
    """A free loopback TCP port (for a zenoh endpoint)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class SitlProcess:
    """A running ``skylap sitl``: its ports, its process and a ground-station connection."""

    ports: dict[str, int]
    process: subprocess.Popen
    gcs: mavutil.mavfile  #: listening on the ground-station port, as QGroundControl would
    command: list[str]
    log: object  #: the process's output file

    def restart(self) -> None:
        """Kill the SITL and start a new one on the same ports (a reboot: the new vehicle
        starts disarmed on the ground)."""
        self.process.kill()
        self.process.wait()
        self.process = subprocess.Popen(self.command, stdout=self.log, stderr=subprocess.STDOUT)

    @property
    def connect(self) -> str:
        """The URL an offboard client (``skylap serve --connect``) listens on."""
        return f"udpin:127.0.0.1:{self.ports['offboard_remote_port']}"


@contextmanager
def running_sitl(vehicle: dict | None = None, plant: dict | None = None,
                 start_timeout: float = 30.0, airframe: str | None = None,
                 ball: dict | None = None, pendulum: dict | None = None) -> Iterator[SitlProcess]:
    """``skylap sitl`` on free loopback ports with ``[vehicle]``/``[plant]``/``[ball]``/``[pendulum]`` overrides
    and optionally an ``--airframe`` profile."""
    ports = loopback_ports()
    with tempfile.TemporaryDirectory(prefix="skylap-sitl-") as tmp:
        config = os.path.join(tmp, "sitl.toml")
        with open(config, "w") as fh:
            fh.write("[vehicle]\n" + "".join(f"{k} = {toml_value(v)}\n"
                                             for k, v in {**ports, **(vehicle or {})}.items()))
            for name, table in (("plant", plant), ("ball", ball), ("pendulum", pendulum)):
                if table:
                    fh.write(f"[{name}]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in table.items()))
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ports['gcs_remote_port']}",
                                         source_system=255, source_component=190)
        log = open(os.path.join(tmp, "sitl.log"), "w+")
        command = [sys.executable, "-m", "service.cli", "sitl", "--config", config,
                   *(["--airframe", airframe] if airframe else [])]
        sitl = SitlProcess(ports, subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT), gcs,
                           command, log)
        try:
            started = time.monotonic()
            while gcs.wait_heartbeat(timeout=1.0) is None:
                if sitl.process.poll() is not None:
                    log.seek(0)
                    raise RuntimeError(f"skylap sitl exited with {sitl.process.returncode}: "
                                       f"{log.read()[-2000:]}")
                if time.monotonic() - started > start_timeout:
                    raise RuntimeError(f"skylap sitl sent no heartbeat within {start_timeout:.0f} s")
            yield sitl
        finally:
            gcs.close()
            sitl.process.terminate()
            try:
                sitl.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                sitl.process.kill()
                sitl.process.wait()
            log.close()


@contextmanager
def serving(sitl: SitlProcess, hold_ned, *args: str, zenoh_connect: str | None = None,
            zenoh_hub: str | None = None) -> Iterator[subprocess.Popen]:
    """``skylap serve --mission N,E,D`` against ``sitl`` in its own process (zenoh only when
    ``zenoh_connect`` or ``zenoh_hub`` is given, logs in a temporary directory, stderr to
    ``serve.log`` there); stopped (SIGTERM, then SIGKILL) on exit."""
    zenoh = ["--no-zenoh"]
    if zenoh_hub is not None:
        zenoh = ["--zenoh-hub", zenoh_hub]
    elif zenoh_connect is not None:
        zenoh = ["--zenoh-connect", zenoh_connect, "--zenoh-listen", f"tcp/127.0.0.1:{free_tcp_port()}"]
    with tempfile.TemporaryDirectory(prefix="skylap-serve-") as tmp:
        log = open(os.path.join(tmp, "serve.log"), "w")
        process = subprocess.Popen(
            [sys.executable, "-m", "service.cli", "serve", "--connect", sitl.connect,
             "--mission", ",".join(f"{v:g}" for v in hold_ned), *zenoh, "--log-dir", tmp, *args],
            stdout=subprocess.DEVNULL, stderr=log)
        try:
            yield process
        finally:
            process.send_signal(signal.SIGCONT)
            process.terminate()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
            log.close()
