"""What differs between PX4 and ArduPilot on the wire: modes, their numbers, the parameters.

Both fly SET_ATTITUDE_TARGET body rates and thrust from a companion, in different modes under
different names:

=================  ================================  ======================================
                   PX4                               ArduPilot (Copter 4.x)
=================  ================================  ======================================
heartbeat          MAV_AUTOPILOT_PX4 (12)            MAV_AUTOPILOT_ARDUPILOTMEGA (3)
custom_mode        main mode bits 16-23, AUTO sub    the mode number: GUIDED 4, LOITER 5,
                   mode bits 24-31                   LAND 9, BRAKE 17, GUIDED_NOGPS 20
DO_SET_MODE        param2 main, param3 sub           param2 the mode number
companion's mode   OFFBOARD, after > 1 s of stream   GUIDED_NOGPS (or GUIDED), at any time
setpoint loss      COM_OF_LOSS_T, then HOLD          GUID_TIMEOUT, then level at zero climb
                                                     rate, still in GUIDED_NOGPS
thrust             normalised thrust                 a climb rate (0.5: hold) unless
                                                     GUID_OPTIONS bit 3 makes it a thrust
hover thrust       MPC_THR_HOVER                     MOT_THST_HOVER
attitude P gains   MC_ROLL_P, MC_PITCH_P, MC_YAW_P   ATC_ANG_RLL_P, ATC_ANG_PIT_P, ATC_ANG_YAW_P
=================  ================================  ======================================

A mode is named by its autopilot's own name ("OFFBOARD", "GUIDED_NOGPS"); :class:`Autopilot`
turns names into HEARTBEAT and DO_SET_MODE numbers and back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

PX4_AUTO = 4  #: PX4's AUTO main mode, the only one whose sub mode names a different mode
GUID_OPTIONS_THRUST = 8  #: ArduPilot GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET thrust is a thrust


def _px4_custom(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


def _px4_normalise(custom: int) -> int:
    main, sub = (custom >> 16) & 0xFF, (custom >> 24) & 0xFF
    return _px4_custom(main, sub if main == PX4_AUTO else 0)


@dataclass(frozen=True)
class Autopilot:
    """One autopilot's modes and parameters, as a companion and a ground station see them."""

    name: str  #: "px4" or "ardupilot", as in ``--autopilot``
    label: str  #: for people: "PX4", "ArduPilot"
    mav_autopilot: int  #: HEARTBEAT.autopilot
    modes: dict[str, int]  #: mode name -> HEARTBEAT.custom_mode
    offboard_mode: str  #: where the companion's SET_ATTITUDE_TARGET is flown
    hold_mode: str  #: holds position: the hand-back
    land_mode: str  #: lands where it is
    loss_timeout_param: str  #: how long a held setpoint is flown without a new one [s]
    hover_thrust_param: str  #: normalised hover thrust
    attitude_gain_params: tuple[str, str, str]  #: roll, pitch, yaw attitude P gains [1/s]
    flight_sw_version: int  #: AUTOPILOT_VERSION.flight_sw_version the SITL reports
    #: DO_SET_MODE (param2, param3) of a custom_mode, and back
    set_mode_params: Callable[[int], tuple[int, int]]
    custom_of_set_mode: Callable[[int, int], int]
    normalise: Callable[[int], int] = int  #: custom_mode without the bits that do not name the mode
    #: whether the mixer raises the thrust to keep the torques (PX4's MC_AIRMODE, 0: never);
    #: None where the autopilot has no such parameter
    airmode_param: str | None = None

    def mode_name(self, custom_mode: int) -> str:
        custom = self.normalise(custom_mode)
        for name, value in self.modes.items():
            if value == custom:
                return name
        return f"mode {custom_mode:#x}"

    def custom_mode(self, name: str) -> int:
        if name not in self.modes:
            raise ValueError(f"{self.label} has no mode {name!r}; known: {', '.join(self.modes)}")
        return self.modes[name]


PX4 = Autopilot(
    name="px4", label="PX4", mav_autopilot=mavlink.MAV_AUTOPILOT_PX4,
    modes={"MANUAL": _px4_custom(1), "POSCTL": _px4_custom(3), "OFFBOARD": _px4_custom(6),
           "HOLD": _px4_custom(PX4_AUTO, 3), "LAND": _px4_custom(PX4_AUTO, 6)},
    offboard_mode="OFFBOARD", hold_mode="HOLD", land_mode="LAND",
    loss_timeout_param="COM_OF_LOSS_T", hover_thrust_param="MPC_THR_HOVER",
    attitude_gain_params=("MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P"),
    flight_sw_version=0x010F0000,  # 1.15.0
    set_mode_params=lambda custom: ((custom >> 16) & 0xFF, (custom >> 24) & 0xFF),
    custom_of_set_mode=_px4_custom, normalise=_px4_normalise, airmode_param="MC_AIRMODE")

ARDUPILOT = Autopilot(
    name="ardupilot", label="ArduPilot", mav_autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes={"STABILIZE": 0, "ALT_HOLD": 2, "GUIDED": 4, "LOITER": 5, "LAND": 9, "BRAKE": 17,
           "GUIDED_NOGPS": 20},
    offboard_mode="GUIDED_NOGPS", hold_mode="LOITER", land_mode="LAND",
    loss_timeout_param="GUID_TIMEOUT", hover_thrust_param="MOT_THST_HOVER",
    attitude_gain_params=("ATC_ANG_RLL_P", "ATC_ANG_PIT_P", "ATC_ANG_YAW_P"),
    flight_sw_version=0x04050700,  # Copter 4.5.7
    set_mode_params=lambda custom: (custom, 0), custom_of_set_mode=lambda p2, p3: p2)

AUTOPILOTS = {a.name: a for a in (PX4, ARDUPILOT)}


def autopilot_named(name: str) -> Autopilot:
    """``px4`` or ``ardupilot`` (a ValueError naming the choices otherwise)."""
    if name not in AUTOPILOTS:
        raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOTS)}, got {name!r}")
    return AUTOPILOTS[name]


def autopilot_of(heartbeat) -> Autopilot | None:
    """The autopilot a HEARTBEAT announces (None: neither PX4 nor ArduPilot)."""
    for autopilot in AUTOPILOTS.values():
        if heartbeat.autopilot == autopilot.mav_autopilot:
            return autopilot
    return None


def heartbeat_mode(heartbeat) -> str:
    """The mode a HEARTBEAT reports, by its autopilot's name for it."""
    autopilot = autopilot_of(heartbeat)
    return autopilot.mode_name(heartbeat.custom_mode) if autopilot else f"mode {heartbeat.custom_mode:#x}"
