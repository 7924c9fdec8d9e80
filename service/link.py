"""The MAVLink link to the autopilot: UDP transport, binding, per-message dispatch, commands.

The link binds to the first autopilot it hears (a HEARTBEAT from component 1 of a vehicle, or of
the configured ``target_system``): its system id and, for ``udpin``, the address it speaks from.
The socket is then connected to that address, so the kernel drops every datagram from another
one before it is queued; messages of another system or component are dropped and counted. A
second sender can neither take the link nor feed estimates, nor crowd the autopilot's datagrams
out of the socket's buffer. Messages from the bound autopilot go to the
handler registered for their type. COMMAND_LONGs are resent until a COMMAND_ACK arrives.
"""

from __future__ import annotations

import asyncio
import logging
import socket
import time
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from protocol.mavlink import COMPONENT_AUTOPILOT, RESULT_NAMES, Codec, Endpoint
from protocol.signing import frame_is_signed

from .counters import Counters

log = logging.getLogger("skylap.link")

Handler = Callable[[object, float], None]  #: (message, receive time)


def is_autopilot_heartbeat(msg) -> bool:
    return (msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == COMPONENT_AUTOPILOT
            and msg.type != mavlink.MAV_TYPE_GCS and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID)


class MavlinkLink(asyncio.DatagramProtocol):
    def __init__(self, endpoint: Endpoint, codec: Codec, counters: Counters,
                 target_system: int | None = None, tap: Callable[[bytes], None] | None = None):
        self.endpoint, self.codec, self.counters = endpoint, codec, counters
        self.target_system = target_system
        self.remote: tuple[str, int] | None = None if endpoint.mode == "udpin" else (endpoint.host, endpoint.port)
        self.tap = tap  #: sees every raw message sent and accepted (the tlog)
        self.handlers: dict[str, Handler] = {}
        self.transport: asyncio.DatagramTransport | None = None
        self.last_heard: float | None = None  #: when the bound autopilot last sent anything
        self.peer_signs = False  #: the bound autopilot's frames carry MAVLink 2 signatures
        self._bound = False
        self._socket: socket.socket | None = None
        self._acks: dict[int, asyncio.Future] = {}

    async def open(self) -> None:
        local = (self.endpoint.host, self.endpoint.port) if self.endpoint.mode == "udpin" \
            else ("0.0.0.0", 0)
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.bind(local)
        if self.remote is not None:
            self._socket.connect(self.remote)
        await asyncio.get_running_loop().create_datagram_endpoint(lambda: self, sock=self._socket)

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()

    def connection_made(self, transport) -> None:
        self.transport = transport

    # -- inbound ----------------------------------------------------------------------------------

    def datagram_received(self, data: bytes, addr) -> None:
        try:
            self._receive(data, addr, time.monotonic())
        except Exception:  # one bad message must never take the daemon down
            self.counters.count("handler_errors")
            log.exception("error handling a datagram from %s", addr)

    def _receive(self, data: bytes, addr, now: float) -> None:
        if self._bound and self.endpoint.mode == "udpin" and addr != self.remote:
            self.counters.count("other_addresses", f"datagram from {addr}, bound to {self.remote}")
            return
        for msg in self.codec.decode(data):
            if msg.get_type() == "BAD_DATA":
                if "signature" in str(getattr(msg, "reason", "")).lower():
                    self.counters.count("signature_rejected", "unsigned or wrongly signed frame dropped")
                else:
                    self.counters.count("bad_data")
                continue
            if not self._bound:
                if not (is_autopilot_heartbeat(msg) and self.target_system in (None, msg.get_srcSystem())):
                    self.counters.count("before_autopilot")
                    continue
                self._bind(msg, addr)
            if msg.get_srcSystem() != self.target_system:
                self.counters.count("other_systems")
                continue
            if msg.get_srcComponent() != COMPONENT_AUTOPILOT:
                self.counters.count("other_components")
                continue
            self.last_heard = now
            self.peer_signs = self.peer_signs or frame_is_signed(msg.get_msgbuf())
            if self.tap is not None:
                self.tap(msg.get_msgbuf())
            kind = msg.get_type()
            if kind == "COMMAND_ACK":
                self._on_ack(msg)
            handler = self.handlers.get(kind)
            if handler is not None:
                handler(msg, now)

    def _bind(self, msg, addr) -> None:
        self.target_system = msg.get_srcSystem()
        if self.endpoint.mode == "udpin":
            self.remote = addr  # reply where the autopilot speaks from
            # From now on the kernel drops datagrams from any other address before they reach
            # the socket's buffer: a flood costs no CPU and cannot crowd out the autopilot's.
            self._socket.connect(addr)
        self._bound = True
        log.info("autopilot found: system %d at %s:%d", self.target_system, *addr)

    def _on_ack(self, msg) -> None:
        fut = self._acks.get(msg.command)
        if fut is not None and not fut.done() and msg.result != mavlink.MAV_RESULT_IN_PROGRESS:
            fut.set_result(msg.result)

    # -- outbound ---------------------------------------------------------------------------------

    def send(self, raw: bytes) -> None:
        if self.transport is None or self.remote is None:
            return
        self.transport.sendto(raw, self.remote)
        if self.tap is not None:
            self.tap(raw)

    async def command(self, command_id: int, make: Callable[[int], bytes], name: str,
                      timeout: float, attempts: int) -> int | None:
        """Send the COMMAND_LONG built by ``make(confirmation)`` until ACKed; the MAV_RESULT,
        or None when no ACK came after ``attempts``."""
        for attempt in range(attempts):
            fut = asyncio.get_running_loop().create_future()
            self._acks[command_id] = fut
            self.send(make(attempt))
            try:
                result = await asyncio.wait_for(asyncio.shield(fut), timeout)
            except asyncio.TimeoutError:
                log.info("%s: no ACK (attempt %d)", name, attempt + 1)
                continue
            finally:
                self._acks.pop(command_id, None)
            log.info("%s: %s", name, RESULT_NAMES.get(result, result))
            return result
        log.error("%s: no COMMAND_ACK after %d attempts", name, attempts)
        return None
