"""The simulated vehicle: plant, commander, link effects and telemetry, with no sockets.

It answers as PX4 or, with ``autopilot = "ardupilot"``, as ArduPilot Copter
(:mod:`sitl.commander` has the two profiles' mode rules).

:class:`SimVehicle` answers decoded MAVLink messages and steps in simulation time, so the UDP
endpoint (:mod:`sitl.endpoint`) and the fast-time harness (:mod:`service.fasttime`) drive the
same object. Everything malformed or unknown is counted in ``stats`` by category, never raised.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from protocol.autopilots import AUTOPILOTS, GUID_OPTIONS_THRUST
from protocol.mavlink import ATTITUDE_IGNORE, IGNORE_ROLL_PITCH_RATES, IGNORE_YAW_RATE, VehicleSnapshot, param_name
from protocol.frames import GRAVITY
from protocol.signing import Policy, SigningSetup

from .ball import Ball, BallConfig
from .commander import Behaviour, Commander, Event
from .holdcontrol import HoldGains, climb_command, hold_command
from .link import Link, LinkEffects, Setpoint
from .pendulum import Pendulum, PendulumConfig
from .plant import Plant, PlantConfig, PlantState
from .ratecontrol import attitude_loop

log = logging.getLogger("skylap.sitl")

STREAMED = {
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    mavlink.MAVLINK_MSG_ID_ODOMETRY: 30.0, mavlink.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 5.0, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
}
POSITION_MESSAGES = (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ODOMETRY)
ON_REQUEST = (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
MAX_RATE_HZ = 200.0
MAX_BODY_RATE = 50.0  #: setpoints beyond this [rad/s] are rejected as out of range
#: ArduPilot's climb rates for SET_ATTITUDE_TARGET thrust 1 and 0 without GUID_OPTIONS bit 3
#: (WPNAV_SPEED_UP, WPNAV_SPEED_DN defaults) [m/s]
ARDUPILOT_CLIMB_UP, ARDUPILOT_CLIMB_DOWN = 2.5, 1.5


@dataclass(frozen=True)
class VehicleConfig:
    """Vehicle settings; ``None`` ports follow PX4's numbering for ``instance``."""

    instance: int = 0
    sysid: int | None = None
    host: str = "127.0.0.1"
    offboard_local_port: int | None = None
    offboard_remote_port: int | None = None
    gcs_local_port: int | None = None
    gcs_remote_port: int | None = None
    telemetry_hz: float = 50.0
    speed: float = 1.0  #: real-time factor
    autopilot: str = "px4"  #: "px4" or "ardupilot": whose heartbeat, modes and parameters
    #: COM_OF_LOSS_T (PX4) or GUID_TIMEOUT (ArduPilot) [s]; None: the autopilot's default, 1 or 3 s
    offboard_loss_timeout: float | None = None
    #: ArduPilot's GUID_OPTIONS; bit 3 (8) makes SET_ATTITUDE_TARGET's thrust a thrust, not a climb rate
    guid_options: int = 0
    estimate_latency: float = 0.015  #: [s]; with command_latency, ~30 ms loop latency
    command_latency: float = 0.015
    pos_noise: float = 0.002  #: estimate noise std [m]
    vel_noise: float = 0.01  #: [m/s]
    att_noise: float = 0.002  #: [rad]
    rate_noise: float = 0.0  #: gyro noise std [rad/s]; 0: the body rates as the plant has them
    packet_loss: float = 0.02  #: probability a SET_ATTITUDE_TARGET is dropped
    thrust_at_full: float = 20.0  #: mass-normalised thrust [m/s^2] at normalised thrust 1
    #: attitude controller gains [1/s] for attitude setpoints: PX4's MC_*_P, ArduPilot's ATC_ANG_*_P
    attitude_gains: tuple[float, float, float] = (6.5, 6.5, 2.8)
    seed: int = 0
    signing: str = "off"  #: MAVLink 2 signing policy: off, sign or require (protocol.signing)
    signing_key_file: str | None = None
    signing_link_id: int = 0
    plant: PlantConfig = field(default_factory=PlantConfig)
    ball: BallConfig = field(default_factory=BallConfig)  #: thrown balls ([ball]; none by default)
    #: an inverted pendulum on the vehicle ([pendulum]; none by default)
    pendulum: PendulumConfig = field(default_factory=PendulumConfig)

    def __post_init__(self) -> None:
        self.signing_setup()  # a bad policy or link id is an error before anything runs
        if self.autopilot not in AUTOPILOTS:
            raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOTS)}, got {self.autopilot!r}")
        if not (isinstance(self.guid_options, int) and 0 <= self.guid_options < 2 ** 32):
            raise ValueError(f"guid_options must be an integer bit mask, got {self.guid_options!r}")
        if not (isinstance(self.instance, int) and 0 <= self.instance <= 254):
            raise ValueError(f"instance must be an integer 0-254, got {self.instance!r}")
        if not 1 <= self.system_id <= 255:  # 0 is MAVLink's broadcast id
            raise ValueError(f"sysid must be 1-255 (0 is the broadcast id), got {self.system_id!r}")
        gains = np.asarray(self.attitude_gains, dtype=float)
        if gains.shape != (3,) or not np.all(np.isfinite(gains)) or not np.all(gains > 0):
            raise ValueError(f"attitude_gains must be 3 finite numbers > 0, got {self.attitude_gains}")

    def ports(self) -> dict[str, int]:
        def port(given: int | None, px4_base: int) -> int:
            return px4_base + self.instance if given is None else given

        return {"offboard_local": port(self.offboard_local_port, 14580),
                "offboard_remote": port(self.offboard_remote_port, 14540),
                "gcs_local": port(self.gcs_local_port, 18570),
                "gcs_remote": port(self.gcs_remote_port, 14550)}

    @property
    def system_id(self) -> int:
        return self.sysid if self.sysid is not None else 1 + self.instance

    def signing_setup(self) -> SigningSetup:
        return SigningSetup(Policy(self.signing), self.signing_key_file, self.signing_link_id)

    def link_effects(self) -> LinkEffects:
        return LinkEffects(self.estimate_latency, self.command_latency, self.pos_noise,
                           self.vel_noise, self.att_noise, self.rate_noise, self.packet_loss)


@dataclass(frozen=True)
class Response:
    """What a message asks the vehicle to send back to its sender: messages, then a COMMAND_ACK."""

    result: int | None = None  #: MAV_RESULT for a COMMAND_LONG
    messages: tuple[int, ...] = ()  #: message ids requested with MAV_CMD_REQUEST_MESSAGE
    params: tuple[str, ...] = ()  #: parameters to send as PARAM_VALUE


class SimVehicle:
    """A simulated quadrotor: ``handle`` messages, ``step`` time, read ``due_telemetry``."""

    def __init__(self, config: VehicleConfig | None = None, plant: Plant | None = None):
        self.config = config or VehicleConfig()
        self.plant = plant or Plant(self.config.plant, PlantState())
        self.commander = Commander(self.config.offboard_loss_timeout, self.config.autopilot)
        self.guid_options = self.config.guid_options
        self.link = Link(self.config.link_effects(), self.config.seed)
        self.ball = Ball(self.config.ball)
        self.pendulum = Pendulum(self.config.pendulum) if self.config.pendulum.present else None
        #: STATUSTEXTs to send (the ball's landings, the pendulum's release and fall), oldest first
        self.reports: list[str] = []
        self._sightings: deque = deque(maxlen=1024)  #: (time taken, throw, position), until due
        self._pendulum_sightings: deque = deque(maxlen=1024)  #: (time taken, offset NED), until due
        self.hold_gains = HoldGains()
        self._attitude_gains = np.array(self.config.attitude_gains, dtype=float)
        self.stats: dict[str, int] = {}
        self.position_fault = mavlink.FAILURE_TYPE_OK  #: injected with MAV_CMD_INJECT_FAILURE
        self._setpoint: Setpoint | None = None
        self._rates = dict(STREAMED)
        self._rates[mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION] = self.config.telemetry_hz
        self._rates[mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED] = self.config.telemetry_hz
        self._next_send = {mid: 0.0 for mid in self._rates}

    @classmethod
    def hovering(cls, config: VehicleConfig | None = None, pos_ned=(0.0, 0.0, -5.0)) -> "SimVehicle":
        """Airborne at ``pos_ned``, armed and in the offboard mode (the fast-time harness's start)."""
        config = config or VehicleConfig()
        vehicle = cls(config, Plant.hovering(config.plant, pos_ned))
        commander = vehicle.commander
        commander.armed, commander.mode = True, commander.autopilot.offboard_mode
        return vehicle

    # -- bookkeeping ------------------------------------------------------------------------------

    def count(self, category: str) -> None:
        """Counters are per category (a fixed set of names), never per value received."""
        self.stats[category] = self.stats.get(category, 0) + 1

    def report(self) -> str:
        return "sitl statistics: " + ", ".join(f"{k}={v}" for k, v in sorted(self.stats.items()))

    @property
    def sim_time(self) -> float:
        return self.plant.state.time

    @property
    def armed(self) -> bool:
        return self.commander.armed

    @property
    def offboard(self) -> bool:
        return self.commander.offboard

    # -- inbound --------------------------------------------------------------------------------

    def handle(self, msg) -> Response:
        """Act on one decoded message: what to send back to its sender."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.count("signature_rejected" if "signature" in str(getattr(msg, "reason", "")).lower()
                       else "bad_crc_or_garbage")
        elif getattr(msg, "target_system", 0) not in (0, self.config.system_id):
            self.count("other_sysid")
        elif kind == "SET_ATTITUDE_TARGET":
            self._on_setpoint(msg)
        elif kind == "COMMAND_LONG":
            return self._on_command(msg)
        elif kind == "HEARTBEAT":
            self.count("heartbeats_in")
        elif kind == "PARAM_REQUEST_LIST":
            return Response(params=tuple(self.parameters()))
        elif kind == "PARAM_REQUEST_READ":
            return self._on_param_read(msg)
        elif kind == "PARAM_SET":
            return self._on_param_set(msg)
        elif kind == "SET_MODE":
            self._request_mode(msg.base_mode, msg.custom_mode)
        else:
            self.count("ignored_messages")
        return Response()

    def _on_setpoint(self, msg) -> None:
        """Like PX4: the attitude, when not ignored, takes precedence over the rates."""
        mask = msg.type_mask
        attitude = None
        if not mask & ATTITUDE_IGNORE:
            attitude = np.array(msg.q, dtype=float)
            if not (np.all(np.isfinite(attitude)) and abs(np.linalg.norm(attitude) - 1.0) < 0.01):
                self.count("setpoint_out_of_range")
                return
            rates = np.zeros(3)
        elif mask & IGNORE_ROLL_PITCH_RATES:
            self.count("setpoint_unsupported_mask")
            return
        else:
            rates = np.array([msg.body_roll_rate, msg.body_pitch_rate,
                              0.0 if mask & IGNORE_YAW_RATE else msg.body_yaw_rate])
        if not (np.all(np.isfinite(rates)) and math.isfinite(msg.thrust)) \
                or np.any(np.abs(rates) > MAX_BODY_RATE) or not 0.0 <= msg.thrust <= 1.0:
            self.count("setpoint_out_of_range")
            return
        self.accept_setpoint(rates, msg.thrust, attitude)

    @property
    def thrust_is_climb_rate(self) -> bool:
        """ArduPilot without GUID_OPTIONS bit 3 reads SET_ATTITUDE_TARGET's thrust as a climb rate."""
        return self.config.autopilot == "ardupilot" and not self.guid_options & GUID_OPTIONS_THRUST

    def accept_setpoint(self, rates_frd: np.ndarray, thrust: float,
                        attitude: np.ndarray | None = None) -> None:
        """A valid setpoint (FRD rad/s or an attitude NED -> FRD, normalised thrust) arriving now:
        it may be lost, and acts after the command latency. The fast-time harness feeds
        setpoints in here."""
        if attitude is not None:
            attitude = np.asarray(attitude, dtype=float) / np.linalg.norm(attitude)
        climb = None
        if self.thrust_is_climb_rate:  # ArduPilot: 0.5 holds, 1 climbs at WPNAV_SPEED_UP
            climb = 2 * (thrust - 0.5) * (ARDUPILOT_CLIMB_UP if thrust > 0.5 else ARDUPILOT_CLIMB_DOWN)
        setpoint = Setpoint(np.asarray(rates_frd, dtype=float), thrust * self.config.thrust_at_full, attitude,
                            climb)
        if not self.link.send_setpoint(self.sim_time, setpoint):
            self.count("setpoint_dropped")
            return
        self.count("setpoints")
        self.commander.setpoint_received(self.sim_time)

    def _on_command(self, msg) -> Response:
        cmd = msg.command
        # MAVSDK sends NaN for unused parameters; read them as 0.
        p1, p2, p3 = (v if math.isfinite(v) else 0.0 for v in (msg.param1, msg.param2, msg.param3))
        state, commander = self.plant.state, self.commander
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            result = commander.arm(p1 >= 0.5, p2, state.pos, state.landed)
            log.info("arm %s: result %d", p1 >= 0.5, result)
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            result = self._request_mode(int(p1), commander.autopilot.custom_of_set_mode(int(p2), int(p3)))
        elif cmd == mavlink.MAV_CMD_GET_HOME_POSITION:
            self.count("commands")
            return Response(mavlink.MAV_RESULT_ACCEPTED, (mavlink.MAVLINK_MSG_ID_HOME_POSITION,))
        elif cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            if int(p1) in ON_REQUEST:
                self.count("commands")
                return Response(mavlink.MAV_RESULT_ACCEPTED, (int(p1),))
            result = self._restart_stream(int(p1))
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(int(p1), p2)
        elif cmd == mavlink.MAV_CMD_INJECT_FAILURE:
            result = self._inject_failure(int(p1), int(p2))
        else:
            self.count("unknown_commands")
            return Response(mavlink.MAV_RESULT_UNSUPPORTED)
        self.count("commands")
        return Response(result)

    def _request_mode(self, flags: int, custom_mode: int) -> int:
        """A mode request, from DO_SET_MODE or SET_MODE; its MAV_RESULT."""
        commander = self.commander
        result = commander.set_mode(flags, custom_mode, self.sim_time, self.plant.state.pos)
        if result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED:
            self.count("offboard_refused_no_stream")
        log.info("mode %s requested: result %d", commander.autopilot.mode_name(custom_mode), result)
        return result

    def parameters(self) -> dict[str, tuple[float, int]]:
        """The parameters a ground station or the daemon asks for, by the autopilot's names:
        name -> (value, type)."""
        cfg, real, integer = self.config, mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT32
        autopilot = self.commander.autopilot
        if cfg.autopilot == "ardupilot":
            own = {"GUID_OPTIONS": (self.guid_options, integer), "SYSID_THISMAV": (cfg.system_id, integer)}
        else:
            own = {"COM_OBL_RC_ACT": (0, integer),  # offboard loss: position hold, as PX4's default
                   "MAV_SYS_ID": (cfg.system_id, integer), "SYS_FAILURE_EN": (1, integer),
                   autopilot.airmode_param: (cfg.plant.airmode, integer)}  # the mixer's, [plant] airmode
        return {autopilot.loss_timeout_param: (self.commander.offboard_loss_timeout, real),
                autopilot.hover_thrust_param: (GRAVITY / cfg.thrust_at_full, real),
                **{name: (float(gain), real)
                   for name, gain in zip(autopilot.attitude_gain_params, self._attitude_gains)},
                **own}

    def _on_param_read(self, msg) -> Response:
        names = list(self.parameters())
        name = param_name(msg)
        if msg.param_index >= 0:
            name = names[msg.param_index] if msg.param_index < len(names) else ""
        if name not in names:
            self.count("unknown_params")
            return Response()
        return Response(params=(name,))

    def _on_param_set(self, msg) -> Response:
        """PARAM_SET of a parameter the SITL flies by (the loss timeout in (0, 60] s, the
        attitude gains in (0, 20] 1/s, ArduPilot's GUID_OPTIONS); like PX4 and ArduPilot, the
        answer is the parameter's value after the request, so a refused one comes back unchanged
        (and is logged)."""
        name, value = param_name(msg), float(msg.param_value)
        autopilot = self.commander.autopilot
        if name not in self.parameters():
            self.count("unknown_params")
            return Response()
        ok = math.isfinite(value)
        if name == autopilot.loss_timeout_param and ok and 0 < value <= 60:
            self.commander.offboard_loss_timeout = value
        elif name in autopilot.attitude_gain_params and ok and 0 < value <= 20:
            self._attitude_gains[autopilot.attitude_gain_params.index(name)] = value
        elif name == "GUID_OPTIONS" and ok and value == int(value) and 0 <= value < 2 ** 32:
            self.guid_options = int(value)
        else:
            self.count("params_refused")
            log.warning("PARAM_SET %s = %s refused (read-only or out of range)", name, value)
            return Response(params=(name,))
        log.info("parameter %s set to %g", name, value)
        return Response(params=(name,))

    def _restart_stream(self, msg_id: int) -> int:
        if msg_id in self._rates:
            self._next_send[msg_id] = 0.0
        else:
            return mavlink.MAV_RESULT_UNSUPPORTED
        return mavlink.MAV_RESULT_ACCEPTED

    def _inject_failure(self, unit: int, kind: int) -> int:
        """PX4's failure injection for the position estimate (GPS or VIO): OK restores it, OFF
        stops LOCAL_POSITION_NED and ODOMETRY, GARBAGE fills them with NaN."""
        if unit not in (mavlink.FAILURE_UNIT_SENSOR_GPS, mavlink.FAILURE_UNIT_SENSOR_VIO) or kind not in (
                mavlink.FAILURE_TYPE_OK, mavlink.FAILURE_TYPE_OFF, mavlink.FAILURE_TYPE_GARBAGE):
            return mavlink.MAV_RESULT_UNSUPPORTED
        self.position_fault = kind
        log.warning("position estimate failure injected: type %d", kind)
        return mavlink.MAV_RESULT_ACCEPTED

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        if msg_id not in self._rates:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if interval_us == -1:
            self._rates[msg_id] = 0.0
        elif interval_us == 0:
            self._rates[msg_id] = STREAMED[msg_id]
        elif interval_us > 0:
            self._rates[msg_id] = min(1e6 / interval_us, MAX_RATE_HZ)
        else:
            return mavlink.MAV_RESULT_DENIED
        return mavlink.MAV_RESULT_ACCEPTED

    # -- simulation -------------------------------------------------------------------------------

    def step(self, dt: float) -> None:
        """Advance the simulation by ``dt`` of simulation time."""
        now, state, commander = self.sim_time, self.plant.state, self.commander
        arrived = self.link.arrived_setpoint(now)
        if arrived is not None:
            self._setpoint = arrived
        event = commander.update(now, state.pos, state.landed)
        if event is Event.OFFBOARD_LOST:
            log.warning("%s (after %.1f s): %s in %s", event.value, commander.offboard_loss_timeout,
                        commander.behaviour.value, commander.mode)
            self.count("offboard_loss")
        elif event is not None:
            log.info(event.value)
        behaviour = commander.behaviour
        if not commander.armed:
            rates, thrust, motors_on = np.zeros(3), 0.0, False
        elif behaviour is Behaviour.SETPOINTS and self._setpoint is not None:
            sp = self._setpoint
            rates = sp.rates if sp.attitude is None else attitude_loop(state.quat, sp.attitude,
                                                                        self._attitude_gains)
            thrust = sp.thrust if sp.climb_rate is None else climb_command(state, sp.climb_rate, self.hold_gains)
            motors_on = True
        elif state.landed and behaviour is not Behaviour.LAND:
            rates, thrust, motors_on = np.zeros(3), 0.0, True  # armed, idling on the ground
        elif behaviour in (Behaviour.LEVEL, Behaviour.SETPOINTS):  # no setpoint yet: level
            rates, thrust = hold_command(state, state.pos, self.hold_gains, level=True)
            motors_on = True
        else:
            (rates, thrust), motors_on = hold_command(state, commander.hold_position, self.hold_gains,
                                                      landing=behaviour is Behaviour.LAND), True
        self.plant.step(dt, rates, thrust, motors_on=motors_on)
        self.link.record(self.plant.state)
        landed = self.ball.step(now, dt, self.plant.state.pos)
        seen = self.ball.measurement(now + dt)
        if seen is not None:
            self._sightings.append((now + dt, *seen))
        if landed is not None:
            self.reports.append(landed.report())
            log.info(landed.report())
        if self.pendulum is not None:
            self._step_pendulum(now, dt)

    def advance(self, steps: int) -> None:
        """``steps`` integration steps, to the bit as as many ``step(dt)`` calls would make them.
        A stretch in which only the plant (and the autopilot's attitude loop) moves
        (:meth:`_quiet_steps`) is integrated in one compiled call: the fast-time harness's
        flights between ticks."""
        dt = self.plant.config.dt
        while steps > 0:
            quiet = self._quiet_steps(steps)
            if quiet > 1:
                sp = self._setpoint
                if self.commander.armed:
                    trajectory = self.plant.stretch(quiet, sp.rates, sp.thrust, True, sp.attitude,
                                                    self._attitude_gains)
                else:
                    trajectory = self.plant.stretch(quiet, np.zeros(3), 0.0, False)
                self.link.record_stretch(trajectory)
                steps -= quiet
            else:
                self.step(dt)
                steps -= 1

    def _quiet_steps(self, steps: int) -> int:
        """How many of the next ``steps`` steps would, in :meth:`step`, do nothing but integrate
        the plant under the same setpoint: disarmed, or flying a rate or attitude setpoint, with no
        setpoint arriving, no commander rule firing, no ball thrown or in flight and no pendulum."""
        commander, ball, dt = self.commander, self.ball, self.plant.config.dt
        if self.pendulum is not None or (ball.current is not None and ball.current.flying) \
                or (commander.landing and commander.armed):
            return 0
        sp = self._setpoint
        if commander.armed and (commander.behaviour is not Behaviour.SETPOINTS or sp is None
                                or sp.climb_rate is not None):
            return 0
        arrival = self.link.next_arrival()
        last = commander.last_setpoint() if commander.offboard and not commander.setpoints_lost else None
        throw = ball.config.first_throw + len(ball.throws) * ball.config.interval \
            if len(ball.throws) < ball.config.throws else math.inf
        now, quiet = self.sim_time, 0  # each step's time, and the tests of step(), as they are there
        while quiet < steps and not (arrival <= now or now >= throw
                                     or (last is not None and now - last > commander.offboard_loss_timeout)):
            quiet += 1
            now += dt
        return quiet

    def _step_pendulum(self, now: float, dt: float) -> None:
        s = self.plant.state
        event = self.pendulum.step(now, dt, self.pendulum.base_velocity(s.vel, s.quat, s.rates),
                                   not s.landed)
        if event is not None:
            self.reports.append(event)
            (log.warning if self.pendulum.fallen else log.info)(event)
        seen = self.pendulum.measurement(now + dt)
        if seen is not None:
            self._pendulum_sightings.append((now + dt, seen))

    def _due(self, queue: deque) -> list:
        """A tracker's sightings due now: ``estimate_latency`` after they were taken, as old as
        the estimates when they arrive, as from a motion-capture pipeline."""
        due, now = [], self.sim_time
        while queue and queue[0][0] <= now - self.config.estimate_latency + 1e-9:
            due.append(queue.popleft())
        return due

    def due_sightings(self) -> list[tuple[float, int, np.ndarray]]:
        """The ball's sightings (time taken, throw, NED position) due now."""
        return self._due(self._sightings)

    def due_pendulum(self) -> list[tuple[float, np.ndarray]]:
        """The pendulum's sightings (time taken, centre of mass from its base NED) due now."""
        return self._due(self._pendulum_sightings)

    def estimate(self) -> PlantState:
        """The delayed, noisy state the vehicle reports."""
        return self.link.estimate(self.plant.state)

    def landed_state(self, landed: bool) -> int:
        if landed:
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        return mavlink.MAV_LANDED_STATE_LANDING if self.commander.landing else mavlink.MAV_LANDED_STATE_IN_AIR

    def due_telemetry(self) -> tuple[list[int], VehicleSnapshot | None]:
        """The streamed message ids due now and the snapshot they report; ``([], None)`` when
        nothing is due. While the position estimate is off, its messages are not sent."""
        now = self.sim_time
        due = [mid for mid, hz in self._rates.items() if hz > 0 and now >= self._next_send[mid]]
        if not due:
            return [], None
        for mid in due:
            self._next_send[mid] = max(self._next_send[mid] + 1.0 / self._rates[mid], now)
        if self.position_fault == mavlink.FAILURE_TYPE_OFF:
            due = [mid for mid in due if mid not in POSITION_MESSAGES]
        return due, self.snapshot()

    def snapshot(self) -> VehicleSnapshot:
        """What the telemetry reports now (a GARBAGE position fault fills it with NaN)."""
        est = self.estimate()
        if self.position_fault == mavlink.FAILURE_TYPE_GARBAGE:
            est.pos, est.vel = np.full(3, np.nan), np.full(3, np.nan)
        return VehicleSnapshot(self.sim_time, est.pos, est.vel, est.quat, est.rates,
                               self.commander.armed, self.commander.custom_mode(),
                               self.landed_state(est.landed),
                               self.position_fault == mavlink.FAILURE_TYPE_OK, self.commander.autopilot)
