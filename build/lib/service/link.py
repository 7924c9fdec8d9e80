"""The MAVLink link to the autopilot: UDP transport, binding, per-message dispatch, commands.

The link binds to the first autopilot that answers a handshake, never to whoever speaks first:
a HEARTBEAT from component 1 of a vehicle (of the configured ``target_system``, and from the
configured ``autopilot_address`` when set) makes it ask that address for AUTOPILOT_VERSION
(MAV_CMD_REQUEST_MESSAGE, as MAVSDK does), and the first address whose autopilot answers is bound:
its system id and, for ``udpin``, the address it speaks from.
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


HANDSHAKE_EVERY = 0.5  #: [s] between handshakes to one candidate address
MAX_CANDIDATES = 16  #: addresses remembered before binding (the oldest is forgotten)


class MavlinkLink(asyncio.DatagramProtocol):
    def __init__(self, endpoint: Endpoint, codec: Codec, counters: Counters,
                 target_system: int | None = None, tap: Callable[[bytes], None] | None = None,
                 autopilot_address: tuple[str, int | None] | None = None):
        self.endpoint, self.codec, self.counters = endpoint, codec, counters
        self.target_system = target_system
        self.autopilot_address = autopilot_address  #: (host, port or None for any port)
        #: before binding: address -> (system, when last asked, its last heartbeat)
        self._candidates: dict[tuple, tuple[int, float, object]] = {}
        self.candidate_signs = False  #: an unbound autopilot's heartbeats carry signatures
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
        # Once bound, the connected socket only delivers the autopilot's datagrams.
        for msg in self.codec.decode(data):
            if msg.get_type() == "BAD_DATA":
                if "signature" in str(getattr(msg, "reason", "")).lower():
                    self.counters.count("signature_rejected", "unsigned or wrongly signed frame dropped")
                else:
                    self.counters.count("bad_data")
                continue
            if not self._bound:
                heartbeat = self._handshake(msg, addr, now)
                if heartbeat is None:
                    continue
                self._bind(msg, addr)
                self._accept(heartbeat, now)  # the announcement, so its mode is known at once
            if msg.get_srcSystem() != self.target_system:
                self.counters.count("other_systems")
                continue
            if msg.get_srcComponent() != COMPONENT_AUTOPILOT:
                self.counters.count("other_components")
                continue
            self._accept(msg, now)

    def _accept(self, msg, now: float) -> None:
        """A message of the bound autopilot: to its handler."""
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

    def _handshake(self, msg, addr, now: float):
        """Before binding: ask autopilots that announce themselves; when ``msg`` is the answer
        that binds ``addr``, the heartbeat that announced it, else None."""
        system = msg.get_srcSystem()
        if is_autopilot_heartbeat(msg) and self.target_system in (None, system):
            if self.autopilot_address is not None and (
                    addr[0] != self.autopilot_address[0] or self.autopilot_address[1] not in (None, addr[1])):
                self.counters.count("unexpected_autopilot_address", f"autopilot heartbeat from {addr}")
                return None
            self.candidate_signs = self.candidate_signs or frame_is_signed(msg.get_msgbuf())
            asked = self._candidates.get(addr)
            if asked is None or asked[0] != system or now - asked[1] >= HANDSHAKE_EVERY:
                if asked is None and len(self._candidates) >= MAX_CANDIDATES:
                    self._candidates.pop(next(iter(self._candidates)))
                self._send_to(self.codec.command_long(system, mavlink.MAV_CMD_REQUEST_MESSAGE,
                                                      [mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION]), addr)
                asked = (system, now)
            self._candidates[addr] = (*asked[:2], msg)
            return None
        asked = self._candidates.get(addr)
        if asked is not None and asked[0] == system and msg.get_srcComponent() == COMPONENT_AUTOPILOT \
                and msg.get_type() == "AUTOPILOT_VERSION":
            self._candidates.clear()
            return asked[2]
        self.counters.count("before_autopilot")
        return None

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
        if self.remote is not None:
            self._send_to(raw, self.remote)

    def _send_to(self, raw: bytes, addr) -> None:
        if self.transport is None:
            return
        self.transport.sendto(raw, addr)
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
