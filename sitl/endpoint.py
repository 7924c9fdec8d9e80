"""The SITL's MAVLink endpoint: a :class:`sitl.vehicle.SimVehicle` on UDP, in real time.

Owns the sockets and the loop; the vehicle owns the behaviour. Ports follow PX4 SITL: the
offboard/API link sends from 14580+i to 14540+i, the ground-station link from 18570+i to
14550+i, system id 1+i. The loop paces the simulation with :class:`sitl.clock.RealtimeClock`.
"""

from __future__ import annotations

import asyncio
import logging
import socket
import time

from protocol.mavlink import COMPONENT_AUTOPILOT, Codec

from .clock import RealtimeClock
from .vehicle import SimVehicle, VehicleConfig

log = logging.getLogger("skylap.sitl")

MAX_FRAMES_PER_DATAGRAM = 64  #: a datagram carrying more is cut short (and counted): floods stay cheap
LOOP_SLEEP = 0.002  #: [s] between simulation bursts, so the links are served


class _Link(asyncio.DatagramProtocol):
    def __init__(self, endpoint: "VehicleEndpoint", remote: tuple[str, int]):
        self.endpoint, self.remote = endpoint, remote
        config = endpoint.vehicle.config
        self.codec = Codec(config.system_id, COMPONENT_AUTOPILOT, config.signing_setup())
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        vehicle = self.endpoint.vehicle
        messages = self.codec.decode(data)  # malformed frames come back as BAD_DATA
        if len(messages) > MAX_FRAMES_PER_DATAGRAM:
            vehicle.count("datagrams_truncated")
            messages = messages[:MAX_FRAMES_PER_DATAGRAM]
        for msg in messages:
            try:
                response = vehicle.handle(msg)
            except Exception:  # a bug in one handler must not take the vehicle down
                vehicle.count("handler_errors")
                log.exception("error handling %s", msg.get_type())
                continue
            if response.messages:
                snapshot = vehicle.snapshot()
                for mid in response.messages:
                    self.send(self.codec.telemetry(mid, snapshot), addr)
            if response.params:
                table = vehicle.parameters()
                for name in response.params:
                    value, kind = table[name]
                    self.send(self.codec.param_value(name, value, kind, len(table), list(table).index(name)),
                              addr)
            if response.result is not None:
                self.send(self.codec.command_ack(msg.command, response.result, msg.get_srcSystem(),
                                                 msg.get_srcComponent()), addr)

    def send(self, raw: bytes, addr: tuple[str, int] | None = None) -> None:
        if self.transport is not None:
            self.transport.sendto(raw, addr or self.remote)


class VehicleEndpoint:
    """``await run()`` until ``stop()``: both links open, the vehicle simulated in real time."""

    def __init__(self, config: VehicleConfig | None = None):
        self.vehicle = SimVehicle(config)
        self.links: list[_Link] = []
        self._stop = asyncio.Event()

    @property
    def config(self) -> VehicleConfig:
        return self.vehicle.config

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        cfg, ports = self.config, self.config.ports()
        for local, remote in ((ports["offboard_local"], ports["offboard_remote"]),
                              (ports["gcs_local"], ports["gcs_remote"])):
            link = _Link(self, (cfg.host, remote))
            await loop.create_datagram_endpoint(lambda link=link: link, local_addr=(cfg.host, local),
                                                family=socket.AF_INET)
            self.links.append(link)
        log.info("SITL sysid %d: offboard %d->%d, gcs %d->%d", cfg.system_id,
                 ports["offboard_local"], ports["offboard_remote"], ports["gcs_local"],
                 ports["gcs_remote"])
        vehicle, clock = self.vehicle, RealtimeClock(cfg.speed)
        dt = vehicle.plant.config.dt
        try:
            while not self._stop.is_set():
                target = clock.target(time.monotonic(), vehicle.sim_time)
                while vehicle.sim_time < target - 1e-9:
                    vehicle.step(dt)
                    due, snapshot = vehicle.due_telemetry()
                    sightings = vehicle.due_sightings()
                    pendulum = vehicle.due_pendulum()
                    for link in self.links:
                        for mid in due:
                            link.send(link.codec.telemetry(mid, snapshot))
                        for sighting in sightings:
                            link.send(link.codec.ball_position(*sighting))
                        for sighting in pendulum:
                            link.send(link.codec.pendulum_offset(*sighting))
                        for text in vehicle.reports:
                            link.send(link.codec.statustext(text))
                    vehicle.reports.clear()
                vehicle.stats["realtime_overruns"] = clock.overruns
                await asyncio.sleep(LOOP_SLEEP)
        finally:
            for link in self.links:
                if link.transport is not None:
                    link.transport.close()
            if self.links:
                max(self.links, key=lambda link: link.codec.mav.signing.timestamp).codec.save_signing_timestamp()
            log.info(vehicle.report())

    def stop(self) -> None:
        self._stop.set()
