"""Run the real SITL endpoint in a thread on free loopback ports."""

import asyncio
import socket
import threading
from contextlib import contextmanager

from sitl.vehicle import SimVehicle, VehicleConfig


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def running_sitl(**overrides):
    ports = dict(offboard_local_port=free_udp_port(), offboard_remote_port=free_udp_port(),
                 gcs_local_port=free_udp_port(), gcs_remote_port=free_udp_port())
    ports.update(overrides)
    vehicle = SimVehicle(VehicleConfig(**ports))
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_until_complete, args=(vehicle.run(),), daemon=True)
    thread.start()
    try:
        yield vehicle
    finally:
        loop.call_soon_threadsafe(vehicle.stop)
        thread.join(timeout=5)
