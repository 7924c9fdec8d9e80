"""Run the real SITL endpoint in a thread on free loopback ports."""

import asyncio
import threading
from contextlib import contextmanager

from sitl.vehicle import SimVehicle, VehicleConfig, loopback_ports


@contextmanager
def running_sitl(**overrides):
    ports = loopback_ports()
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
