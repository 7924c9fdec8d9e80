"""The asyncio shell around :class:`service.core.FlightCore`: links, clock, failsafes, logs, zenoh.

One UDP socket speaks MAVLink with the autopilot (:mod:`protocol.mavlink`), a fixed-rate loop on
the monotonic clock feeds the latest estimate to the core and streams its command as
SET_ATTITUDE_TARGET, and zenoh (:mod:`protocol.monitor`) carries plans, state and status out and
targets in. Everything here is I/O and bookkeeping; the flight logic is the core's.

Safe behaviours, each logged with its reason:

* estimate missing, stale or non-finite (non-finite messages are rejected on arrival), or a plan
  that fails verification: the core commands level attitude at hover thrust; if that lasts longer
  than ``failsafe_grace`` the service hands the vehicle back (HOLD or LAND) and stops streaming;
* nothing heard from the vehicle for ``link_timeout``: hand back (the request may not get
  through; then the autopilot's own offboard-loss rule takes over once the stream stops);
* the autopilot leaves OFFBOARD by itself (pilot, failsafe): the service stops streaming and does
  not fight it;
* SIGINT/SIGTERM or any exit: hand back, then close the logs.
"""

from __future__ import annotations

import asyncio
import csv
import logging
import math
import os
import socket
import time
from dataclasses import dataclass, field

import numpy as np

from protocol import monitor
from protocol.frames import flu_to_frd, ned_to_zup, zup_to_ned
from protocol.mavlink import (MAIN_AUTO, MAIN_OFFBOARD, RESULT_NAMES, SUB_LAND, SUB_LOITER, Codec,
                              Endpoint, TlogWriter, attitude_of, mode_name, mode_of, position_of)
from pymavlink.dialects.v20 import common as mavlink

from .control.position import heading_of
from .core import CoreConfig, Estimate, FlightCore, Geofence, Output

log = logging.getLogger("skylap.daemon")


@dataclass(frozen=True)
class ServiceConfig:
    """Daemon settings; the defaults fly the built-in SITL on PX4's default ports."""

    connect: str = "udpin:0.0.0.0:14540"
    rate_hz: float = 100.0
    system_id: int = 1  #: our MAVLink system id (a companion shares the vehicle's)
    component_id: int = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
    target_system: int | None = None  #: None: the first autopilot heard
    thrust_at_full: float = 20.0  #: mass-normalised thrust [m/s^2] at normalised thrust 1
    vehicle_id: str | None = None  #: zenoh name; None: sysid<N>
    zenoh: bool = True
    zenoh_listen: tuple[str, ...] = (monitor.DEFAULT_LISTEN,)
    zenoh_connect: tuple[str, ...] = ()
    plan_publish_hz: float = 20.0
    state_publish_hz: float = 10.0
    log_dir: str | None = "logs"
    failsafe_grace: float = 0.5  #: [s] of failsafe before handing back
    handback: str = "hold"  #: "hold" or "land", on exit and after a failsafe
    link_timeout: float = 3.0  #: [s] without any message from the vehicle
    command_timeout: float = 0.5  #: [s] per COMMAND_LONG attempt
    command_attempts: int = 4
    offboard_prestream: float = 1.2  #: [s] of setpoints before asking for OFFBOARD (PX4: > 1 s)
    auto_arm: bool = True  #: ``serve`` arms and takes OFFBOARD when it gets a target
    switch_radius: float = 1.0  #: waypoint switching radius [m]
    geofence_lower_ned: tuple[float, float, float] | None = None
    geofence_upper_ned: tuple[float, float, float] | None = None
    core: CoreConfig = field(default_factory=CoreConfig)

    def __post_init__(self) -> None:
        Endpoint.parse(self.connect)
        if not 50.0 <= self.rate_hz <= 100.0:
            raise ValueError(f"rate_hz must be within 50..100 Hz, got {self.rate_hz}")
        if self.handback not in ("hold", "land"):
            raise ValueError(f"handback must be 'hold' or 'land', got {self.handback!r}")
        if not self.thrust_at_full > 0:
            raise ValueError(f"thrust_at_full must be > 0, got {self.thrust_at_full}")
        if (self.geofence_lower_ned is None) != (self.geofence_upper_ned is None):
            raise ValueError("a geofence needs both geofence_lower_ned and geofence_upper_ned")
        if self.geofence_lower_ned is not None and not np.all(
                np.array(self.geofence_lower_ned) < np.array(self.geofence_upper_ned)):
            raise ValueError("geofence_lower_ned must be below geofence_upper_ned on every axis")

    def geofence(self) -> Geofence | None:
        if self.geofence_lower_ned is None:
            return None
        a, b = ned_to_zup(self.geofence_lower_ned), ned_to_zup(self.geofence_upper_ned)
        return Geofence(np.minimum(a, b), np.maximum(a, b))


class LoopStats:
    """Tick period, estimate-to-command latency and compute time, in seconds."""

    def __init__(self, rate_hz: float):
        self.rate_hz = rate_hz
        self.periods: list[float] = []
        self.latencies: list[float] = []
        self.computes: list[float] = []
        self.missed = 0
        self.ticks = 0

    def summary(self) -> dict:
        def pct(values, q):
            return float(np.percentile(values, q) * 1000) if values else float("nan")

        jitter = [abs(p - 1 / self.rate_hz) for p in self.periods]
        return {"rate_hz": self.rate_hz, "ticks": self.ticks, "missed_deadlines": self.missed,
                "period_jitter_p50_ms": pct(jitter, 50), "period_jitter_p99_ms": pct(jitter, 99),
                "latency_p50_ms": pct(self.latencies, 50), "latency_p99_ms": pct(self.latencies, 99),
                "compute_p50_ms": pct(self.computes, 50), "compute_p99_ms": pct(self.computes, 99)}


class _Link(asyncio.DatagramProtocol):
    def __init__(self, service: "Service"):
        self.service = service
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        try:
            self.service._on_datagram(data, addr)
        except Exception:  # one bad message must never take the daemon down
            self.service.count("handler_errors")
            log.exception("error handling a datagram from %s", addr)


class Service:
    """The companion daemon. ``await start()``, fly (``set_mission_ned``, ``engage``), ``await stop()``."""

    def __init__(self, config: ServiceConfig | None = None):
        self.config = config or ServiceConfig()
        self.core = FlightCore(self.config.core, self.config.geofence())
        self.controller = self.core  #: what the loop steps: the core, or a LapRunner for laps
        self.codec = Codec(self.config.system_id, self.config.component_id)
        self.stats = LoopStats(self.config.rate_hz)
        self.counters: dict[str, int] = {}
        self.target_system = self.config.target_system
        self.vehicle_mode: tuple[int, int] | None = None
        self.vehicle_armed = False
        self.last_heard: float | None = None
        self.streaming = False
        self.engaged = False  #: OFFBOARD taken and flying the core's commands
        self.handed_back: str | None = None  #: the reason, once the vehicle was handed back
        self.last_output: Output | None = None
        self.first_plan_duration: float | None = None
        self.first_plan_time: float | None = None
        self._remote: tuple[str, int] | None = None
        self._link: _Link | None = None
        self._position: tuple[float, object] | None = None
        self._attitude: tuple[float, np.ndarray] | None = None
        self._odometry_time = -math.inf
        self._acks: dict[int, asyncio.Future] = {}
        self._tasks: list[asyncio.Task] = []
        self._failsafe_since: float | None = None
        self._handing_back = False
        self._zenoh = None
        self._publishers: dict[str, object] = {}
        self._subscriber = None  #: zenoh's target subscriber (kept alive here)
        self._next_publish = {"plan": 0.0, "state": 0.0, "status": 0.0}
        self._tlog: TlogWriter | None = None
        self._csv = None
        self._csv_writer = None
        self.log_paths: list[str] = []
        self.vehicle_id = self.config.vehicle_id

    # -- lifecycle --------------------------------------------------------------------------------

    def count(self, key: str) -> None:
        self.counters[key] = self.counters.get(key, 0) + 1

    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        ep = Endpoint.parse(self.config.connect)
        self._link = _Link(self)
        if ep.mode == "udpin":
            await loop.create_datagram_endpoint(lambda: self._link, local_addr=(ep.host, ep.port),
                                                family=socket.AF_INET)
        else:
            self._remote = (ep.host, ep.port)
            await loop.create_datagram_endpoint(lambda: self._link, local_addr=("0.0.0.0", 0),
                                                family=socket.AF_INET)
        log.info("MAVLink on %s", self.config.connect)
        self._open_logs()
        self._tasks = [asyncio.create_task(self._heartbeat_loop()),
                       asyncio.create_task(self._control_loop())]

    async def stop(self) -> dict:
        """Hand the vehicle back if it is ours, stop the loops, close logs; the loop summary."""
        if self.engaged:
            await self.hand_back(f"service stopping ({self.config.handback})")
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        if self._link is not None and self._link.transport is not None:
            self._link.transport.close()
        summary = self.stats.summary()
        self.publish("status", self._status_body(final=True))
        log.info("loop: %s", ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                                       for k, v in summary.items()))
        if self.counters:
            log.info("counters: %s", self.counters)
        self._close_logs()
        if self._zenoh is not None:
            try:
                self._zenoh.close()
            except Exception as exc:
                log.warning("zenoh close: %s", exc)
        return summary

    # -- zenoh --------------------------------------------------------------------------------

    def _open_zenoh(self) -> None:
        """Open the session, publishers and the target subscriber; on any failure fly without."""
        if not self.config.zenoh or self._zenoh is not None:
            return
        loop = asyncio.get_running_loop()
        try:
            import zenoh

            conf = zenoh.Config.from_json5(monitor.zenoh_config_json(self.config.zenoh_listen,
                                                                     self.config.zenoh_connect))
            self._zenoh = zenoh.open(conf)
            for topic in ("plan", "state", "status", "learning"):
                self._publishers[topic] = self._zenoh.declare_publisher(
                    monitor.key(self.vehicle_id, topic))

            def on_target(sample) -> None:  # zenoh's thread
                payload = bytes(sample.payload.to_bytes())
                loop.call_soon_threadsafe(self._on_target_payload, payload)

            self._subscriber = self._zenoh.declare_subscriber(
                monitor.key(self.vehicle_id, "target"), on_target)
            log.info("zenoh: publishing under skylap/%s/, listen %s, connect %s", self.vehicle_id,
                     list(self.config.zenoh_listen), list(self.config.zenoh_connect))
        except Exception as exc:
            log.error("zenoh unavailable, flying without monitoring: %s", exc)
            self.count("zenoh_errors")
            self._zenoh, self._publishers = None, {}

    def publish(self, topic: str, body: dict) -> None:
        pub = self._publishers.get(topic)
        if pub is None:
            return
        try:
            pub.put(monitor.encode(topic, body))
        except Exception as exc:
            self.count("zenoh_errors")
            log.debug("zenoh put %s: %s", topic, exc)

    def _on_target_payload(self, payload: bytes) -> None:
        try:
            waypoints, heading = monitor.parse_target(payload)
            self.set_mission_ned(waypoints, heading_deg=heading)
        except ValueError as exc:  # PayloadError, GeofenceError
            self.count("targets_rejected")
            log.error("target rejected: %s", exc)
            return
        log.info("target from zenoh: %s", waypoints)
        if self.config.auto_arm and not self.engaged and self.handed_back is None:
            asyncio.get_running_loop().create_task(self._engage_logged())

    async def _engage_logged(self) -> None:
        try:
            await self.engage()
        except RuntimeError as exc:
            log.error("could not take the vehicle: %s", exc)

    # -- logs -----------------------------------------------------------------------------------

    def _open_logs(self) -> None:
        if not self.config.log_dir:
            return
        try:
            os.makedirs(self.config.log_dir, exist_ok=True)
            stem = os.path.join(self.config.log_dir, time.strftime("skylap-%Y%m%d-%H%M%S")
                                + f"-{os.getpid()}")
            self._tlog = TlogWriter(stem + ".tlog")
            self._csv = open(stem + ".csv", "w", newline="")
            self._csv_writer = csv.writer(self._csv)
            self._csv_writer.writerow(
                ["t", "mode", "n", "e", "d", "vn", "ve", "vd", "p", "q", "r", "thrust",
                 "plan_duration", "compute_ms", "failsafe"])
            self.log_paths = [stem + ".tlog", stem + ".csv"]
            log.info("logging to %s.{tlog,csv}", stem)
        except OSError as exc:
            log.error("cannot write logs in %s: %s (flying without logs)", self.config.log_dir, exc)

    def _close_logs(self) -> None:
        if self._tlog is not None:
            self._tlog.close()
        if self._csv is not None:
            self._csv.close()
        self._tlog = self._csv = self._csv_writer = None

    # -- MAVLink in -----------------------------------------------------------------------------

    def _send(self, raw: bytes) -> None:
        if self._link is None or self._link.transport is None or self._remote is None:
            return
        self._link.transport.sendto(raw, self._remote)
        if self._tlog is not None:
            self._tlog.write(raw)

    def _on_datagram(self, data: bytes, addr) -> None:
        now = time.monotonic()
        for msg in self.codec.decode(data):
            kind = msg.get_type()
            if kind == "BAD_DATA":
                self.count("bad_data")
                continue
            if self.target_system is not None and msg.get_srcSystem() != self.target_system:
                self.count("other_systems")
                continue
            if self._tlog is not None:
                self._tlog.write(msg.get_msgbuf())
            if kind == "HEARTBEAT" and msg.get_srcComponent() == 1 \
                    and msg.type != mavlink.MAV_TYPE_GCS and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
                self._on_heartbeat(msg, addr, now)
                continue
            if msg.get_srcComponent() != 1:
                continue
            self.last_heard = now
            if kind == "COMMAND_ACK":
                fut = self._acks.get(msg.command)
                if fut is not None and not fut.done() and msg.result != mavlink.MAV_RESULT_IN_PROGRESS:
                    fut.set_result(msg.result)
                continue
            self._on_estimate_part(msg, now)

    def _on_heartbeat(self, msg, addr, now: float) -> None:
        if self.target_system is None:
            self.target_system = msg.get_srcSystem()
            log.info("autopilot found: system %d at %s", self.target_system, addr)
        if self.vehicle_id is None:
            self.vehicle_id = f"sysid{self.target_system}"
        if Endpoint.parse(self.config.connect).mode == "udpin":
            self._remote = addr  # reply where the autopilot speaks from
        self.last_heard = now
        mode = mode_of(msg.custom_mode)
        armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if mode != self.vehicle_mode or armed != self.vehicle_armed:
            log.info("vehicle: %s, %s", mode_name(*mode), "armed" if armed else "disarmed")
        self.vehicle_mode, self.vehicle_armed = mode, armed
        if self.engaged and mode[0] != MAIN_OFFBOARD and not self._handing_back:
            self.engaged = self.streaming = False
            self.handed_back = f"autopilot left OFFBOARD for {mode_name(*mode)}"
            log.warning("%s: no longer streaming", self.handed_back)
        self._open_zenoh()

    def _on_estimate_part(self, msg, now: float) -> None:
        kind = msg.get_type()
        if kind not in ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "ODOMETRY"):
            return
        if kind == "ODOMETRY":
            self._odometry_time = now
        elif now - self._odometry_time < 0.5:
            return  # ODOMETRY is streaming: prefer it
        pos, att = position_of(msg), attitude_of(msg)
        for part in (pos.pos, pos.vel) if pos is not None else ():
            if not np.all(np.isfinite(part)):
                self.count("estimates_rejected_nonfinite")
                log.warning("non-finite %s rejected", kind)
                return
        if att is not None and not (np.all(np.isfinite(att)) and np.linalg.norm(att) > 0.5):
            self.count("estimates_rejected_nonfinite")
            log.warning("non-finite or degenerate attitude in %s rejected", kind)
            return
        if pos is not None:
            self._position = (now, pos)
        if att is not None:
            self._attitude = (now, att)

    def estimate(self) -> Estimate | None:
        """The newest complete estimate, stamped with the older part's receive time."""
        if self._position is None or self._attitude is None:
            return None
        (tp, pos), (ta, q) = self._position, self._attitude
        return Estimate.from_ned(min(tp, ta), pos.pos, pos.vel, q)

    # -- commands -------------------------------------------------------------------------------

    async def command(self, command_id: int, make, name: str) -> int:
        """Send the COMMAND_LONG built by ``make(confirmation)`` until ACKed; the MAV_RESULT."""
        cfg = self.config
        for attempt in range(cfg.command_attempts):
            raw = make(attempt)
            fut = asyncio.get_running_loop().create_future()
            self._acks[command_id] = fut
            self._send(raw)
            try:
                result = await asyncio.wait_for(asyncio.shield(fut), cfg.command_timeout)
            except asyncio.TimeoutError:
                log.info("%s: no ACK (attempt %d)", name, attempt + 1)
                continue
            finally:
                self._acks.pop(command_id, None)
            log.info("%s: %s", name, RESULT_NAMES.get(result, result))
            return result
        raise RuntimeError(f"{name}: no COMMAND_ACK after {cfg.command_attempts} attempts")

    async def wait_vehicle(self, timeout: float = 10.0) -> None:
        """Until the autopilot's heartbeat and a complete estimate have arrived."""
        deadline = time.monotonic() + timeout
        while self.target_system is None or self.vehicle_mode is None or self.estimate() is None:
            if time.monotonic() > deadline:
                raise RuntimeError(f"no autopilot heartbeat and estimate on {self.config.connect} "
                                   f"within {timeout:.0f} s")
            await asyncio.sleep(0.05)

    async def engage(self) -> None:
        """Stream setpoints, arm if needed, and take OFFBOARD (PX4's handshake)."""
        await self.wait_vehicle()
        if self.core.target is None:
            self.hold_here()
        self.handed_back = None
        self.streaming = True
        await asyncio.sleep(self.config.offboard_prestream)
        if not self.vehicle_armed:
            result = await self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                                        lambda c: self.codec.arm(self.target_system, True, c), "arm")
            if result != mavlink.MAV_RESULT_ACCEPTED:
                self.streaming = False
                raise RuntimeError(f"arming refused: {RESULT_NAMES.get(result, result)}")
        for attempt in range(5):
            result = await self.command(
                mavlink.MAV_CMD_DO_SET_MODE, lambda c: self.codec.set_mode(self.target_system, MAIN_OFFBOARD, 0, c), "OFFBOARD")
            if result == mavlink.MAV_RESULT_ACCEPTED:
                break
            if result != mavlink.MAV_RESULT_TEMPORARILY_REJECTED:
                self.streaming = False
                raise RuntimeError(f"OFFBOARD refused: {RESULT_NAMES.get(result, result)}")
            await asyncio.sleep(0.5)
        else:
            self.streaming = False
            raise RuntimeError("OFFBOARD temporarily rejected five times")
        self.engaged = True
        self.first_plan_duration = self.first_plan_time = None
        log.info("OFFBOARD: flying")

    async def hand_back(self, reason: str, kind: str | None = None) -> None:
        """Ask for HOLD or LAND, then stop streaming (the autopilot's loss rule covers a lost ACK)."""
        kind = kind or self.config.handback
        self._handing_back = True
        log.warning("handing back (%s): %s", kind.upper(), reason)
        sub = SUB_LAND if kind == "land" else SUB_LOITER
        try:
            if self.target_system is not None:
                await self.command(mavlink.MAV_CMD_DO_SET_MODE,
                                   lambda c: self.codec.set_mode(self.target_system, MAIN_AUTO, sub, c),
                                   kind.upper())
        except RuntimeError as exc:
            log.error("%s; the autopilot's offboard-loss failsafe will take over", exc)
        finally:
            self.streaming = self.engaged = self._handing_back = False
            self.handed_back = reason

    # -- targets --------------------------------------------------------------------------------

    def hold_here(self) -> None:
        est = self.estimate()
        if est is None:
            raise RuntimeError("no estimate to hold at")
        self.core.set_target(est.pos, heading=heading_of(est.attitude))

    def set_mission_ned(self, waypoints, heading_deg: float | None = None) -> None:
        """Fly NED waypoints (raises GeofenceError / ValueError for a bad one, keeping the old)."""
        heading = None if heading_deg is None else -math.radians(heading_deg)
        self.core.set_mission([ned_to_zup(w) for w in waypoints], self.config.switch_radius, heading)
        self.first_plan_duration = self.first_plan_time = None

    # -- loops ----------------------------------------------------------------------------------

    async def _heartbeat_loop(self) -> None:
        while True:
            self._send(self.codec.heartbeat())
            await asyncio.sleep(1.0)

    async def _control_loop(self) -> None:
        period = 1.0 / self.config.rate_hz
        start = time.monotonic()
        k, last_tick = 0, None
        while True:
            k += 1
            wake = start + k * period
            delay = wake - time.monotonic()
            if delay > 0:
                await asyncio.sleep(delay)
            now = time.monotonic()
            if now - wake > period:  # a slot was lost: skip to the next one on the grid
                missed = int((now - wake) / period)
                self.stats.missed += missed
                k += missed
            if last_tick is not None:
                self.stats.periods.append(now - last_tick)
            last_tick = now
            try:
                self._tick(now)
            except Exception:  # the loop must survive a bug in a tick
                self.count("tick_errors")
                log.exception("tick failed")

    def _tick(self, now: float) -> None:
        cfg = self.config
        if self.engaged and not self._handing_back and self.last_heard is not None \
                and now - self.last_heard > cfg.link_timeout:
            self._start_hand_back(f"link lost: nothing from the vehicle for {now - self.last_heard:.1f} s")
        if not self.streaming:
            self._publish_periodic(now, None, None)
            return
        est = self.estimate()
        out = self.controller.step(est, now)
        thrust = float(np.clip(out.command.thrust / cfg.thrust_at_full, 0.0, 1.0))
        self._send(self.codec.rate_setpoint(self.target_system, flu_to_frd(out.command.rates), thrust))
        done = time.monotonic()
        self.stats.ticks += 1
        self.stats.computes.append(done - now)
        if est is not None:
            self.stats.latencies.append(done - est.time)
        self.last_output = out
        if out.plan is not None and self.engaged and self.first_plan_duration is None:
            self.first_plan_duration, self.first_plan_time = out.plan.duration, now
        if out.mode == "failsafe":
            if self._failsafe_since is None:
                self._failsafe_since = now
                log.warning("failsafe: %s: level attitude at hover thrust", out.failsafe)
            elif now - self._failsafe_since > cfg.failsafe_grace and self.engaged \
                    and not self._handing_back:
                self._start_hand_back(f"failsafe for {now - self._failsafe_since:.1f} s: {out.failsafe}")
        elif self._failsafe_since is not None:
            log.info("failsafe cleared after %.2f s", now - self._failsafe_since)
            self._failsafe_since = None
        self._write_row(now, est, out, thrust, done - now)
        self._publish_periodic(now, out, est)

    def _start_hand_back(self, reason: str) -> None:
        self._handing_back = True
        asyncio.get_running_loop().create_task(self.hand_back(reason))

    def _write_row(self, now, est, out: Output, thrust, compute) -> None:
        if self._csv_writer is None:
            return
        pos = zup_to_ned(est.pos) if est is not None else [math.nan] * 3
        vel = zup_to_ned(est.vel) if est is not None else [math.nan] * 3
        rates = flu_to_frd(out.command.rates)
        self._csv_writer.writerow([f"{now:.4f}", out.mode, *(f"{v:.4f}" for v in pos),
                                   *(f"{v:.4f}" for v in vel), *(f"{v:.4f}" for v in rates),
                                   f"{thrust:.4f}",
                                   f"{out.plan.duration:.4f}" if out.plan is not None else "",
                                   f"{compute * 1000:.3f}", out.failsafe or ""])

    def _publish_periodic(self, now: float, out: Output | None, est: Estimate | None) -> None:
        if not self._publishers:
            return
        nxt = self._next_publish
        if out is not None and out.plan is not None and now >= nxt["plan"]:
            nxt["plan"] = now + 1.0 / self.config.plan_publish_hz
            self.publish("plan", plan_message(out.plan, now))
        if out is not None and now >= nxt["state"]:
            nxt["state"] = now + 1.0 / self.config.state_publish_hz
            self.publish("state", {
                "t": now, "mode": out.mode,
                "pos_ned": zup_to_ned(est.pos).tolist() if est else None,
                "vel_ned": zup_to_ned(est.vel).tolist() if est else None,
                "rates_frd": flu_to_frd(out.command.rates).tolist(),
                "thrust": out.command.thrust / self.config.thrust_at_full})
        if now >= nxt["status"]:
            nxt["status"] = now + 1.0
            self.publish("status", self._status_body())

    def _status_body(self, final: bool = False) -> dict:
        out = self.last_output
        return {"final": final, "vehicle_mode": mode_name(*self.vehicle_mode) if self.vehicle_mode else None,
                "armed": self.vehicle_armed, "engaged": self.engaged,
                "core_mode": out.mode if out else None, "failsafe": out.failsafe if out else None,
                "handed_back": self.handed_back,
                "target_ned": zup_to_ned(self.core.target).tolist() if self.core.target is not None else None,
                "waypoints_left": self.core.waypoints_left, "loop": self.stats.summary(),
                "counters": dict(self.counters)}


def plan_message(plan, t: float, samples: int = 40) -> dict:
    """The ``plan`` payload: per-axis switching times (planning frame) and an NED polyline."""
    times = np.linspace(0.0, plan.duration, samples)
    pos = plan.sample(times)[0]
    return {"t": t, "duration_s": plan.duration, "target_ned": zup_to_ned(plan.target).tolist(),
            "frame_yaw_deg": math.degrees(plan.frame_yaw),
            "compute_ms": plan.compute_s * 1000,
            "axes": [{"duration_s": ax.tf, "switch_times": [float(x) for x in ax.switch_times()],
                      "jerk": lim.jerk} for ax, lim in zip(plan.axes, plan.axis_limits)],
            "polyline": {"t": times.round(4).tolist(), "ned": zup_to_ned(pos).round(4).tolist()}}
