"""The companion daemon: the asyncio shell that starts, runs and stops the parts, in order.

Every tick of the fixed-rate loop (:mod:`service.loop`) takes the newest estimate
(:mod:`service.estimates`), steps the controller (the pure :class:`service.core.FlightCore`, or
another :class:`service.fasttime.Controller` such as the lap runner), streams its command as
SET_ATTITUDE_TARGET over the link (:mod:`service.link`) while the offboard session
(:mod:`service.offboard`) says so, and hands records to the flight log (:mod:`service.flightlog`)
and zenoh (:mod:`service.monitoring`), both of which write on threads of their own. The session
decides when to arm, take OFFBOARD and hand back; this module only carries out its requests.
"""

from __future__ import annotations

import asyncio
import logging
import math
import socket
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from protocol import monitor
from protocol.frames import flu_to_frd, ned_to_zup
from protocol.autopilots import GUID_OPTIONS_THRUST, Autopilot, autopilot_of, heartbeat_mode
from protocol.mavlink import Codec, Endpoint, ball_of, param_name, pendulum_of
from protocol.signing import Policy, SigningSetup

from .control.position import heading_of
from .control.setpoint import SetpointKind, SetpointSettings
from .core import CoreConfig, CoreMode, Estimate, FlightCore, Geofence, GeofenceError, Output, prepare
from .counters import Counters
from .estimates import ESTIMATE_MESSAGES, EstimateAssembler
from .fasttime import Controller, PendulumConsumer, SightingConsumer
from .flightlog import FlightLog, LogLimits
from .link import MavlinkLink, is_autopilot_heartbeat
from .loop import LoopStats, fixed_rate
from .monitoring import Monitoring
from .offboard import OffboardSession, OffboardSettings, Phase, Request, VehicleView
from .planning.decoupling import JerkBound
from .reporting import Schedule, csv_row, plan_message, state_message, status_message

log = logging.getLogger("skylap.daemon")

TickObserver = Callable[[float, Estimate | None, Output], None]
HOVER_THRUST_TOLERANCE = 0.1  #: relative disagreement with thrust_at_full that is warned about
NO_KEY = ("the autopilot signs its MAVLink messages and skylap has no key, so its commands would "
          "be ignored: set [service] signing and signing_key_file; not taking OFFBOARD")
#: The SITL profile's geofence (local NED): 100 m around home, from 0.3 m above the ground to 50 m.
SITL_GEOFENCE_NED = ((-100.0, -100.0, -50.0), (100.0, 100.0, -0.3))


@dataclass(frozen=True)
class ServiceConfig:
    """Daemon settings; the defaults fly the built-in SITL on PX4's default ports."""

    connect: str = "udpin:127.0.0.1:14540"  #: loopback: PX4 SITL, or an autopilot bridged locally
    #: "px4", "ardupilot" or "auto" (from the heartbeat): whose modes and parameters to use; a
    #: vehicle that announces another autopilot is not flown
    autopilot: str = "auto"
    rate_hz: float = 100.0
    system_id: int = 1  #: our MAVLink system id (a companion shares the vehicle's)
    component_id: int = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
    target_system: int | None = None  #: None: the first autopilot that answers the handshake
    #: "host" or "host:port" the autopilot must speak from; None: any address (loopback by default)
    autopilot_address: str | None = None
    thrust_at_full: float = 20.0  #: mass-normalised thrust [m/s^2] at normalised thrust 1
    vehicle_id: str | None = None  #: zenoh name; None: sysid<N>
    zenoh: bool = True
    zenoh_listen: tuple[str, ...] = (monitor.DEFAULT_LISTEN,)
    zenoh_connect: tuple[str, ...] = ()
    #: a zenoh JSON5 session config (authentication, access control, TLS), used instead of the
    #: loopback peer on zenoh_listen / zenoh_connect
    zenoh_config: str | None = None
    #: a ``skylap hub`` endpoint: the session is a client of that router (a fleet on one
    #: fabric) and listens on nothing; instead of zenoh_listen / zenoh_connect
    zenoh_hub: str | None = None
    plan_publish_hz: float = 20.0
    state_publish_hz: float = 10.0
    log_dir: str | None = "logs"
    log_part_mb: float = 100.0  #: each .tlog / .csv part, before the next one starts
    log_keep_mb: float = 2000.0  #: all skylap logs in log_dir; the oldest are deleted beyond it
    failsafe_grace: float = 0.5  #: [s] of failsafe within failsafe_window before handing back
    failsafe_window: float = 2.0  #: [s]
    handback: str = "hold"  #: "hold" or "land", on exit and after a failsafe
    link_timeout: float = 3.0  #: [s] without any message from the vehicle
    command_timeout: float = 0.5  #: [s] per COMMAND_LONG attempt
    command_attempts: int = 4
    offboard_prestream: float = 1.2  #: [s] of setpoints before asking for OFFBOARD (PX4: > 1 s)
    auto_arm: bool = False  #: a zenoh target may arm the vehicle and take OFFBOARD
    switch_radius: float = 1.0  #: waypoint switching radius [m]
    #: "attitude" (safe to hold: the autopilot holds an attitude if the daemon stops) or "rates"
    #: (Paper II's interface); the lap runner always sends rates, which its learning models assume
    setpoint: str = "attitude"
    #: MC_ROLL_P, MC_PITCH_P, MC_YAW_P, used when the autopilot does not report them
    attitude_gains: tuple[float, float, float] = (6.5, 6.5, 2.8)
    signing: str = "off"  #: MAVLink 2 signing policy: off, sign or require (protocol.signing)
    signing_key_file: str | None = None  #: 32 bytes (or 64 hex digits), mode 0600
    signing_link_id: int = 1
    #: "sitl": a simulated vehicle, flown inside SITL_GEOFENCE_NED unless a geofence is given;
    #: "vehicle": a real one, which the daemon refuses to fly without an explicit geofence
    profile: str = "sitl"
    #: Targets outside this box (local NED metres, around home) are rejected before planning.
    geofence_lower_ned: tuple[float, float, float] | None = None
    geofence_upper_ned: tuple[float, float, float] | None = None
    core: CoreConfig = field(default_factory=CoreConfig)
    #: ``[planner] jerk_bound = "auto"``, a service file's default: once the autopilot names its
    #: mixer, ``verified`` beside one that never raises the thrust (PX4's MC_AIRMODE 0, its default),
    #: the core's own mode (``split``) beside any other or when it does not say
    jerk_bound_auto: bool = False

    def core_beside(self, airmode: float | None) -> CoreConfig:
        """The core's configuration beside a mixer of PX4's MC_AIRMODE ``airmode`` (None: not
        known): ``verified`` under 0 if ``jerk_bound_auto``. ``verified`` is the fastest proven
        mode, an anytime refinement of ``peak`` within the tick's budget (README, "Which jerk mode
        the daemon plans with"), but its plans, like ``peak``'s, brake at the least thrust, and a
        mixer that raises the thrust there to keep the torques (MC_AIRMODE 1 and 2, ArduPilot's)
        slows those brakings: there ``split``'s climbs arrive sooner. A bytewise INT32 0 is the
        float 0 too, so either encoding of the parameter reads the same."""
        if self.jerk_bound_auto and airmode == 0:
            return replace(self.core, planner=replace(self.core.planner, jerk_bound=JerkBound.VERIFIED))
        return self.core

    def __post_init__(self) -> None:
        Endpoint.parse(self.connect)
        self.autopilot_endpoint()
        if self.autopilot not in ("auto", "px4", "ardupilot"):
            raise ValueError(f"autopilot must be auto, px4 or ardupilot, got {self.autopilot!r}")
        if not 50.0 <= self.rate_hz <= 100.0:
            raise ValueError(f"rate_hz must be within 50..100 Hz, got {self.rate_hz}")
        if not self.thrust_at_full > 0:
            raise ValueError(f"thrust_at_full must be > 0, got {self.thrust_at_full}")
        if self.profile not in ("sitl", "vehicle"):
            raise ValueError(f"profile must be sitl or vehicle, got {self.profile!r}")
        given = (self.geofence_lower_ned is not None, self.geofence_upper_ned is not None)
        if given == (False, False) and self.profile == "vehicle":
            raise ValueError("profile vehicle: a real vehicle needs a geofence: set geofence_lower_ned "
                             "and geofence_upper_ned (local NED metres around home)")
        if given in ((True, False), (False, True)):
            raise ValueError("set both geofence_lower_ned and geofence_upper_ned, or neither")
        lower, upper = (np.array(v, float) for v in self.fence_ned())
        if lower.shape != (3,) or upper.shape != (3,) or not np.all(np.isfinite([lower, upper])) \
                or not np.all(lower < upper):
            raise ValueError("geofence_lower_ned and geofence_upper_ned must be 3 finite numbers "
                             f"N, E, D with lower < upper on every axis, got {self.geofence_lower_ned} "
                             f"and {self.geofence_upper_ned}")
        self.offboard()  # checks handback and the failsafe timings
        self.signing_setup()
        self.setpoint_settings()
        self.log_limits()
        if self.zenoh and self.zenoh_config is not None:
            if self.zenoh_hub is not None:
                raise ValueError("zenoh_hub and zenoh_config exclude each other (the config file "
                                 "says how to reach a router itself)")
            monitor.session_config(config_file=self.zenoh_config)

    def log_limits(self) -> LogLimits:
        return LogLimits(int(self.log_part_mb * 1e6), int(self.log_keep_mb * 1e6))

    def setpoint_settings(self) -> SetpointSettings:
        if self.setpoint not in tuple(SetpointKind):
            raise ValueError(f"setpoint must be attitude or rates, got {self.setpoint!r}")
        return SetpointSettings(SetpointKind(self.setpoint), self.attitude_gains)

    def autopilot_endpoint(self) -> tuple[str, int | None] | None:
        """``autopilot_address`` as (host, port or None)."""
        if self.autopilot_address is None:
            return None
        host, _, port = self.autopilot_address.partition(":")
        try:
            socket.inet_aton(host)
            number = int(port) if port else None
            if number is not None and not 0 < number < 65536:
                raise ValueError
        except (OSError, ValueError):
            raise ValueError("autopilot_address must be an IPv4 host or host:port, got "
                             f"{self.autopilot_address!r}") from None
        return host, number

    def fence_ned(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The geofence's (lower, upper) corners in local NED: the given ones, or the SITL's."""
        if self.geofence_lower_ned is None:
            return SITL_GEOFENCE_NED
        return self.geofence_lower_ned, self.geofence_upper_ned

    def geofence(self) -> Geofence:
        a, b = (ned_to_zup(v) for v in self.fence_ned())
        return Geofence(np.minimum(a, b), np.maximum(a, b))

    def check_target_ned(self, point) -> None:
        """Raise GeofenceError, in the user's frame, for a target outside the box."""
        (lo, hi), p = self.fence_ned(), np.asarray(point, float)
        if not (np.all(np.isfinite(p)) and np.all(p >= lo) and np.all(p <= hi)):
            raise GeofenceError(
                f"target N,E,D [{', '.join(f'{v:.6g}' for v in p)}] is outside the geofence: N {lo[0]:g}..{hi[0]:g}, "
                f"E {lo[1]:g}..{hi[1]:g} m, altitude {-hi[2]:g}..{-lo[2]:g} m")

    def signing_setup(self) -> SigningSetup:
        return SigningSetup(Policy(self.signing), self.signing_key_file, self.signing_link_id)

    def offboard(self) -> OffboardSettings:
        return OffboardSettings(prestream=self.offboard_prestream, failsafe_grace=self.failsafe_grace,
                                failsafe_window=self.failsafe_window, link_timeout=self.link_timeout,
                                handback=self.handback)


class Service:
    """The daemon. ``await start()``, fly (``set_mission_ned``, ``engage``), ``await stop()``."""

    def __init__(self, config: ServiceConfig | None = None):
        self.config = cfg = config or ServiceConfig()
        self.counters = Counters()
        self.core = FlightCore(cfg.core, cfg.geofence())
        if cfg.jerk_bound_auto:
            prepare(cfg.core_beside(0))  # the planner it may switch to at engage (1 s), off the loop
        self.controller: Controller = self.core
        self.codec = Codec(cfg.system_id, cfg.component_id, cfg.signing_setup())
        self.setpoint = cfg.setpoint_settings()
        self.stats = LoopStats(cfg.rate_hz)
        self.flightlog: FlightLog | None = None
        self.link = MavlinkLink(Endpoint.parse(cfg.connect), self.codec, self.counters,
                                cfg.target_system, tap=self._log_message,
                                autopilot_address=cfg.autopilot_endpoint())
        self.link.handlers = {"HEARTBEAT": self._on_heartbeat,
                              "EXTENDED_SYS_STATE": self._on_extended_sys_state,
                              "PARAM_VALUE": self._on_param_value,
                              "DEBUG_VECT": self._on_sighting,
                              **{kind: self._on_estimate for kind in ESTIMATE_MESSAGES}}
        self.estimates = EstimateAssembler()
        self.session = OffboardSession(cfg.offboard())
        self.monitoring = Monitoring(cfg.zenoh_listen, cfg.zenoh_connect, self.counters, cfg.zenoh_config,
                                     cfg.zenoh_hub)
        self.vehicle = VehicleView()
        self.vehicle_id = cfg.vehicle_id
        self.autopilot: Autopilot | None = None  #: known from the bound vehicle's heartbeat
        self.autopilot_refused: str | None = None  #: why the vehicle's autopilot is not flown
        self.autopilot_params: dict[str, float] = {}  #: PARAM_VALUEs the autopilot sent
        self.last_output: Output | None = None
        self.tick_observers: list[TickObserver] = []
        self._schedule = Schedule({"plan": cfg.plan_publish_hz, "state": cfg.state_publish_hz, "status": 1.0})
        self._failsafe_since: float | None = None
        self._tasks: list[asyncio.Task] = []
        self._requests: set[asyncio.Task] = set()

    # -- what the session and the link know --------------------------------------------------------

    @property
    def engaged(self) -> bool:
        return self.session.engaged

    @property
    def handed_back(self) -> str | None:
        return self.session.handed_back

    @property
    def target_system(self) -> int | None:
        return self.link.target_system

    @property
    def vehicle_armed(self) -> bool:
        return self.vehicle.armed

    @property
    def log_paths(self) -> list[str]:
        return self.flightlog.paths if self.flightlog is not None else []

    def estimate(self) -> Estimate | None:
        return self.estimates.estimate()

    # -- lifecycle ---------------------------------------------------------------------------------

    async def start(self) -> None:
        self.flightlog = FlightLog(self.config.log_dir, self.counters, self.config.log_limits())
        await self.link.open()
        log.info("MAVLink on %s", self.config.connect)
        self._tasks = [asyncio.create_task(self._heartbeat_loop()),
                       asyncio.create_task(self._control_loop())]

    async def stop(self) -> dict:
        """Hand the vehicle back if it is ours, stop the loops, close logs; the loop summary."""
        await self.hand_back(f"service stopping ({self.config.handback})")
        for task in self._tasks + list(self._requests):
            task.cancel()
        await asyncio.gather(*self._tasks, *self._requests, return_exceptions=True)
        self.link.close()
        summary = self.stats.summary()
        self.monitoring.publish("status", lambda: self._status(final=True))
        log.info("loop: %s", ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                                       for k, v in summary.items()))
        if self.counters:
            log.info("counters: %s", dict(self.counters))
        self.monitoring.close()
        if self.flightlog is not None:
            self.flightlog.close()
        self.codec.save_signing_timestamp()
        return summary

    def _log_message(self, raw: bytes) -> None:
        if self.flightlog is not None:
            self.flightlog.message(raw)

    # -- MAVLink in --------------------------------------------------------------------------------

    def _on_heartbeat(self, msg, now: float) -> None:
        if not is_autopilot_heartbeat(msg):
            return
        if self.autopilot is None and self.autopilot_refused is None:
            self._identify_autopilot(msg)
        mode = heartbeat_mode(msg)
        armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if mode != self.vehicle.mode or armed != self.vehicle.armed:
            log.info("vehicle: %s, %s", mode, "armed" if armed else "disarmed")
        offboard = self.autopilot is not None and mode == self.autopilot.offboard_mode
        self.vehicle = replace(self.vehicle, mode=mode, offboard=offboard, mode_time=now, armed=armed)
        if self.vehicle_id is None:
            self.vehicle_id = f"sysid{self.target_system}"
        if self.config.zenoh:
            self.monitoring.start(self.vehicle_id, self._on_target_payload)

    def _identify_autopilot(self, heartbeat) -> None:
        """PX4 or ArduPilot, from the bound vehicle's first heartbeat, against ``autopilot``."""
        announced, wanted = autopilot_of(heartbeat), self.config.autopilot
        if announced is None:
            self.autopilot_refused = (f"the vehicle's heartbeat announces MAV_AUTOPILOT {heartbeat.autopilot}, "
                                      "neither PX4 nor ArduPilot, whose modes skylap knows")
        elif wanted not in ("auto", announced.name):
            self.autopilot_refused = (f"the vehicle announces {announced.label}, but autopilot is set "
                                      f"to {wanted}: not flying it with the wrong modes")
        else:
            self.autopilot = announced
            log.info("autopilot: %s (flies %s, hands back in %s)", announced.label,
                     announced.offboard_mode, announced.hold_mode)
            return
        log.error(self.autopilot_refused)

    def _on_extended_sys_state(self, msg, now: float) -> None:
        self.vehicle = replace(self.vehicle, landed_state=msg.landed_state, landed_time=now)

    def _on_param_value(self, msg, now: float) -> None:
        self.autopilot_params[param_name(msg)] = float(msg.param_value)

    async def read_autopilot_params(self, wait: float = 1.0) -> str | None:
        """Ask for the parameters that decide how a setpoint is flown, and log them: the loss
        timeout (PX4 COM_OF_LOSS_T, ArduPilot GUID_TIMEOUT: how long a held setpoint is flown
        after the daemon stops; a warning when unknown or above 1 s), the hover thrust
        (MPC_THR_HOVER, MOT_THST_HOVER: a warning when it disagrees with ``thrust_at_full`` by
        more than 10 %), for attitude setpoints the attitude gains, which the daemon then uses
        (the configured ones, with a warning, when the autopilot does not say), and ArduPilot's
        GUID_OPTIONS. Why the vehicle must not be flown, if it must not: ArduPilot reads the
        thrust as a climb rate unless GUID_OPTIONS has bit 3."""
        autopilot = self.autopilot
        if autopilot is None:
            return self.autopilot_refused or "the autopilot is not known yet"
        loss, hover, gain_names = (autopilot.loss_timeout_param, autopilot.hover_thrust_param,
                                   autopilot.attitude_gain_params)
        mixer = autopilot.airmode_param if self.config.jerk_bound_auto else None
        names = (loss, hover, *gain_names, *(("GUID_OPTIONS",) if autopilot.name == "ardupilot" else ()),
                 *((mixer,) if mixer else ()))
        for name in names:
            self.autopilot_params.pop(name, None)  # a ground station may have changed it
            self.link.send(self.codec.param_request_read(self.target_system, name))
        deadline = time.monotonic() + wait
        while any(n not in self.autopilot_params for n in names) and time.monotonic() < deadline:
            await asyncio.sleep(0.02)
        value = self.autopilot_params.get(loss)
        if value is None:
            log.warning("the autopilot did not report %s: a held setpoint may be flown for an "
                        "unknown time if the daemon stops", loss)
        elif value > 1.0:
            log.warning("%s = %.1f s: the autopilot flies a held setpoint that long if the daemon "
                        "stops (PX4's default is 1 s, ArduPilot's 3 s)", loss, value)
        else:
            log.info("%s = %.2f s", loss, value)
        self._check_hover_thrust(hover, self.autopilot_params.get(hover))
        if self.setpoint.kind is SetpointKind.ATTITUDE:
            gains = tuple(self.autopilot_params.get(n, math.nan) for n in gain_names)
            try:
                self.setpoint = replace(self.setpoint, gains=gains)
                log.info("attitude setpoints with the autopilot's gains %s = %s", "/".join(gain_names), gains)
            except ValueError:
                log.warning("the autopilot did not report usable %s (%s): attitude setpoints assume "
                            "%s", "/".join(gain_names), gains, self.setpoint.gains)
        if self.config.jerk_bound_auto:
            self._choose_jerk_bound(autopilot)
        options = self.autopilot_params.get("GUID_OPTIONS")
        if autopilot.name == "ardupilot" and (options is None or not int(options) & GUID_OPTIONS_THRUST):
            said = "did not report GUID_OPTIONS" if options is None else f"has GUID_OPTIONS = {int(options)}"
            return (f"ArduPilot {said}: without bit 3 ({GUID_OPTIONS_THRUST}) it reads SET_ATTITUDE_TARGET's "
                    "thrust as a climb rate; set GUID_OPTIONS to "
                    f"{int(options or 0) | GUID_OPTIONS_THRUST} (a ground station's param set) and retry")
        return None

    def _choose_jerk_bound(self, autopilot: Autopilot) -> None:
        """``jerk_bound_auto``: the planner :meth:`ServiceConfig.core_beside` the autopilot's mixer."""
        name = autopilot.airmode_param
        airmode = self.autopilot_params.get(name) if name else None
        planner = self.config.core_beside(airmode).planner
        if name is None:
            why = f"{autopilot.label} names no airmode"
        elif airmode is None:
            why = f"the autopilot did not report {name}"
        else:
            why = f"{name} = {airmode:g}"
        log.info("jerk_bound auto: %s, planning with %s", why, planner.jerk_bound.value)
        if planner != self.core.config.planner:
            self.core.use_planner(planner)

    def _check_hover_thrust(self, name: str, hover: float | None) -> None:
        """The thrust the autopilot hovers at against the one ``thrust_at_full`` implies."""
        expected = self.core.config.limits.g / self.config.thrust_at_full
        if hover is None or not (math.isfinite(hover) and 0 < hover < 1):
            log.info("the autopilot did not report a usable %s (%s): thrust_at_full %.2f m/s^2 "
                     "is taken as right", name, hover, self.config.thrust_at_full)
        elif abs(hover / expected - 1) > HOVER_THRUST_TOLERANCE:
            log.warning("%s = %.3f, but thrust_at_full = %.2f m/s^2 implies %.3f: every thrust "
                        "sent is off by %+.0f %%; set [service] thrust_at_full = %.2f, or measure "
                        "it with skylap identify", name, hover, self.config.thrust_at_full,
                        expected, 100 * (expected / hover - 1), self.core.config.limits.g / hover)
        else:
            log.info("%s = %.3f agrees with thrust_at_full %.2f m/s^2", name, hover, self.config.thrust_at_full)

    def _on_sighting(self, msg, now: float) -> None:
        """A ball's or the pendulum's sighting from the autopilot's link, to a controller that
        takes them."""
        ball, pendulum = ball_of(msg), pendulum_of(msg)
        if ball is not None:
            if isinstance(self.controller, SightingConsumer):
                self.controller.sighting(now, ball.time, ball.throw, ball.pos)
        elif pendulum is not None:
            if isinstance(self.controller, PendulumConsumer):
                self.controller.pendulum(now, pendulum.time, pendulum.offset)
        else:
            self.counters.count("debug_vect_ignored", "not a ball or pendulum sighting")

    def _on_estimate(self, msg, now: float) -> None:
        rejected = self.estimates.update(msg, now)
        if rejected is not None:
            self.counters.count(rejected.category, rejected.reason)

    # -- targets -----------------------------------------------------------------------------------

    def hold_here(self) -> None:
        """Hold where the vehicle is, or at the nearest point of the geofence (on the ground:
        its floor)."""
        est = self.estimate()
        if est is None:
            raise RuntimeError("no estimate to hold at")
        fence = self.core.geofence
        self.core.set_target(np.clip(est.pos, fence.lower, fence.upper), heading=heading_of(est.attitude))

    def set_mission_ned(self, waypoints, heading_deg: float | None = None) -> None:
        """Fly NED waypoints (raises GeofenceError / ValueError for a bad one, keeping the old)."""
        heading = None if heading_deg is None else -math.radians(heading_deg)
        for waypoint in waypoints:
            self.config.check_target_ned(waypoint)
        self.core.set_mission([ned_to_zup(w) for w in waypoints], self.config.switch_radius, heading)

    def _on_target_payload(self, payload: bytes) -> None:
        try:
            target = monitor.Target.from_json(payload)
            self.set_mission_ned(target.waypoints, heading_deg=target.heading_deg)
        except ValueError as exc:  # PayloadError, GeofenceError
            reason = str(exc)
            self.counters.count("targets_rejected")
            log.error("target rejected: %s", reason)
            self.monitoring.publish("ack", lambda: monitor.Ack(False, reason))
            return
        log.info("target from zenoh: %s", target.waypoints)
        engage, flying = self.config.auto_arm and not self.session.streaming, self.engaged
        self.monitoring.publish("ack", lambda: monitor.Ack(True, None, target.waypoints, engage, flying))
        if engage:
            asyncio.get_running_loop().create_task(self._engage_logged())

    async def _engage_logged(self) -> None:
        try:
            await self.engage()
        except RuntimeError as exc:
            log.error("could not take the vehicle: %s", exc)

    # -- the session's requests --------------------------------------------------------------------

    def _command_for(self, request: Request) -> tuple[int, Callable[[int], bytes]]:
        sysid, codec, autopilot = self.target_system, self.codec, self.autopilot
        if request is Request.ARM:
            return mavlink.MAV_CMD_COMPONENT_ARM_DISARM, lambda c: codec.arm(sysid, True, c)
        mode = {Request.OFFBOARD: autopilot.offboard_mode, Request.HOLD: autopilot.hold_mode,
                Request.LAND: autopilot.land_mode}[request]
        return mavlink.MAV_CMD_DO_SET_MODE, lambda c: codec.set_mode(sysid, autopilot, mode, c)

    async def _carry_out(self, request: Request | None) -> None:
        """Send ``request`` and what the session asks for next, until it asks for nothing."""
        cfg = self.config
        while request is not None:
            command_id, make = self._command_for(request)
            result = await self.link.command(command_id, make, request.value, cfg.command_timeout,
                                             cfg.command_attempts)
            request = self.session.on_result(request, result, time.monotonic())

    def _dispatch(self, request: Request | None) -> None:
        if request is not None:
            task = asyncio.get_running_loop().create_task(self._carry_out(request))
            self._requests.add(task)
            task.add_done_callback(self._requests.discard)

    async def wait_vehicle(self, timeout: float = 10.0) -> None:
        """Until the autopilot's heartbeat and a complete estimate have arrived; raises
        RuntimeError with the reason if they do not."""
        deadline = time.monotonic() + timeout
        while self.vehicle.mode is None or self.estimate() is None:
            if self.link.candidate_signs and not self.config.signing_setup().enabled:
                raise RuntimeError(NO_KEY)
            if time.monotonic() > deadline:
                raise RuntimeError(f"no autopilot heartbeat and estimate on {self.config.connect} "
                                   f"within {timeout:.0f} s")
            await asyncio.sleep(0.05)

    async def engage(self) -> None:
        """Stream setpoints, arm if needed, take the offboard mode (PX4 OFFBOARD, ArduPilot
        GUIDED_NOGPS); raises RuntimeError with the reason if the vehicle must not be flown or
        its autopilot refuses."""
        await self.wait_vehicle()
        if self.link.peer_signs and not self.config.signing_setup().enabled:
            raise RuntimeError(NO_KEY)
        refused = await self.read_autopilot_params()
        if refused is not None:
            raise RuntimeError(refused)
        if self.core.target is None:
            self.hold_here()
        self.session.engage(time.monotonic())
        while self.session.phase is not Phase.ENGAGED:
            if self.session.phase is Phase.IDLE:
                raise RuntimeError(self.session.refused or self.session.handed_back or "not engaged")
            await asyncio.sleep(0.02)

    async def hand_back(self, reason: str, kind: str | None = None) -> None:
        """Ask for HOLD or LAND, then stop streaming (the autopilot's loss rule covers a lost ACK)."""
        await self._carry_out(self.session.hand_back(time.monotonic(), reason, kind))

    def set_controller(self, controller: Controller | None) -> None:
        """Fly ``controller`` from the next tick on (None: the replanning core)."""
        self.controller = controller if controller is not None else self.core

    # -- loops -------------------------------------------------------------------------------------

    async def _heartbeat_loop(self) -> None:
        while True:
            self.link.send(self.codec.heartbeat())
            await asyncio.sleep(1.0)

    async def _control_loop(self) -> None:
        async for now, lost in fixed_rate(self.config.rate_hz, self.stats):
            try:
                self._tick(now, lost)
            except Exception:  # the loop must survive a bug in a tick
                self.counters.count("tick_errors")
                log.exception("tick failed")

    def _tick(self, now: float, lost: float = 0.0) -> None:
        """One tick at ``now``, ``lost`` seconds of ticks after the one before."""
        est = self.estimate()
        if not self.session.streaming:
            if self.flightlog is not None:  # the log covers the landing and what came before
                self.flightlog.row(self._row(now, time.time(), est, None, None, None))
            self._publish_periodic(now, None, None)
            return
        out = self.controller.step(est, now)
        thrust = min(max(out.command.thrust / self.config.thrust_at_full, 0.0), 1.0)
        attitude = self.setpoint.attitude(out.attitude, out.command.rates)
        if attitude is None:
            self.link.send(self.codec.rate_setpoint(self.target_system, flu_to_frd(out.command.rates), thrust))
        else:
            self.link.send(self.codec.attitude_setpoint(self.target_system, attitude, thrust))
        done = time.monotonic()
        self.stats.ticks += 1
        self.stats.computes.append(done - now)
        if est is not None:
            self.stats.latencies.append(done - est.time)
        self.last_output = out
        failsafe = str(out.failsafe or "failsafe") if out.mode is CoreMode.FAILSAFE else None
        if failsafe is not None and self._failsafe_since is None:
            self._failsafe_since = now
            self.counters.count("failsafe_episodes")
            log.warning("failsafe: %s: level attitude at hover thrust", failsafe)
        elif failsafe is None and self._failsafe_since is not None:
            log.info("failsafe cleared after %.2f s", now - self._failsafe_since)
            self._failsafe_since = None
        self._dispatch(self.session.update(now, replace(self.vehicle, last_heard=self.link.last_heard),
                                           failsafe, lost))
        for observe in self.tick_observers:
            observe(now, est, out)
        if self.flightlog is not None:
            self.flightlog.row(self._row(now, time.time(), est, out, thrust, done - now))
        self._publish_periodic(now, out, est)

    def _row(self, now, wall, est, out, thrust, compute):
        """The CSV row of this tick, built on the log's thread (the mode's name too)."""
        mode, target = self.vehicle.mode, self.core.target
        return lambda: csv_row(now, wall, est, out, thrust, compute, mode, target)

    def _publish_periodic(self, now: float, out: Output | None, est: Estimate | None) -> None:
        if not self.monitoring.open:
            return
        flown = None  #: the interception ``out.plan`` flies
        for intercept in () if out is None else out.interceptions:
            if intercept[0] == "replan":
                flown = intercept
            else:  # the candidates and the chosen one: once per throw, every one
                self.monitoring.publish("plan", lambda i=intercept: plan_message(i[1].plan, now, intercept=i))
        if out is not None and out.plan is not None and self._schedule.due("plan", now):
            plan = out.plan
            self.monitoring.publish("plan", lambda: plan_message(plan, now, intercept=flown))
        if out is not None and self._schedule.due("state", now):
            self.monitoring.publish("state", lambda: state_message(now, est, out, self.config.thrust_at_full))
        if self._schedule.due("status", now):
            self.monitoring.publish("status", self._status)

    def _status(self, final: bool = False) -> monitor.Status:
        return status_message(time.monotonic(), self.vehicle, self.session, self.last_output,
                              self.estimate(), self.core, self.stats.summary(), dict(self.counters), final)
