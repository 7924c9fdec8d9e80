"""The offboard session on a fake clock: handshake, retries, supervision, hand-back."""

import pytest
from pymavlink.dialects.v20 import common as mavlink

from service.offboard import OffboardSession, OffboardSettings, Phase, Request, VehicleView

ACCEPTED, REJECTED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_TEMPORARILY_REJECTED
DT = 0.01
HOLD = "HOLD"


class Clock:
    """Ticks a session at 100 Hz against a vehicle whose view the test sets."""

    def __init__(self, session: OffboardSession):
        self.session, self.now = session, 0.0
        self.request_times: list[float] = []
        self.vehicle = VehicleView(mode=HOLD, mode_time=0.0, armed=False, last_heard=0.0)

    def hear(self, **changes) -> None:
        """Messages from the autopilot arrive now (with ``changes`` to what they report)."""
        fields = {"last_heard": self.now, **changes}
        if "mode" in changes:
            fields["mode_time"] = self.now
        if "landed_state" in changes:
            fields["landed_time"] = self.now
        self.vehicle = VehicleView(**{**self.vehicle.__dict__, **fields})

    def run(self, seconds: float, failsafe=None, heard=True, lost=0.0) -> list[Request]:
        """Tick for ``seconds``; the requests made. ``failsafe`` is a reason or f(t) -> reason;
        ``lost``: seconds of ticks skipped before each tick."""
        requests = []
        for _ in range(round(seconds / DT)):
            self.now += DT + lost
            if heard:
                self.hear()
            reason = failsafe(self.now) if callable(failsafe) else failsafe
            request = self.session.update(self.now, self.vehicle, reason, lost)
            if request is not None:
                requests.append(request)
                self.request_times.append(self.now)
        return requests


def engaged_session(**settings) -> Clock:
    clock = Clock(OffboardSession(OffboardSettings(**settings)))
    clock.session.engage(clock.now)
    assert clock.run(1.3) == [Request.ARM]
    assert clock.session.on_result(Request.ARM, ACCEPTED, clock.now) is Request.OFFBOARD
    clock.hear(armed=True)
    clock.session.on_result(Request.OFFBOARD, ACCEPTED, clock.now)
    assert clock.session.phase is Phase.ENGAGED
    return clock


def test_handshake_streams_first_then_arms_then_takes_offboard():
    clock = Clock(OffboardSession(OffboardSettings(prestream=1.2)))
    clock.session.engage(clock.now)
    assert clock.session.streaming and clock.session.phase is Phase.PRESTREAM
    assert clock.run(1.15) == []  # PX4 wants more than 1 s of setpoints first
    assert clock.run(0.1) == [Request.ARM]
    assert clock.session.on_result(Request.ARM, ACCEPTED, clock.now) is Request.OFFBOARD
    assert clock.session.on_result(Request.OFFBOARD, ACCEPTED, clock.now) is None
    assert clock.session.engaged and clock.session.handed_back is None


def test_an_armed_vehicle_is_not_armed_again():
    clock = Clock(OffboardSession())
    clock.hear(armed=True)
    clock.session.engage(clock.now)
    assert clock.run(1.3) == [Request.OFFBOARD]


def test_temporarily_rejected_offboard_is_retried_then_given_up():
    clock = Clock(OffboardSession(OffboardSettings(offboard_attempts=3, retry_delay=0.5)))
    clock.hear(armed=True)
    clock.session.engage(clock.now)
    assert clock.run(1.3) == [Request.OFFBOARD]
    assert clock.session.on_result(Request.OFFBOARD, REJECTED, clock.now) is None
    assert clock.run(0.45) == []  # waits retry_delay
    assert clock.run(0.1) == [Request.OFFBOARD]
    clock.session.on_result(Request.OFFBOARD, REJECTED, clock.now)
    assert clock.run(0.6) == [Request.OFFBOARD]
    clock.session.on_result(Request.OFFBOARD, REJECTED, clock.now)  # the third: give up
    assert clock.session.phase is Phase.IDLE and not clock.session.streaming
    assert "offboard mode refused after 3 attempt(s): TEMPORARILY_REJECTED" == clock.session.refused


def test_denied_arming_or_no_ack_ends_the_attempt_with_the_reason():
    clock = Clock(OffboardSession())
    clock.session.engage(clock.now)
    clock.run(1.3)
    assert clock.session.on_result(Request.ARM, mavlink.MAV_RESULT_DENIED, clock.now) is None
    assert clock.session.refused == "arming refused: DENIED" and not clock.session.streaming
    clock.session.engage(clock.now)
    clock.run(1.3)
    clock.session.on_result(Request.ARM, None, clock.now)
    assert clock.session.refused == "arming refused: no COMMAND_ACK"


def test_autopilot_leaving_offboard_stops_streaming_without_a_fight():
    clock = engaged_session()
    assert clock.run(1.0) == []
    clock.hear(mode="OFFBOARD", offboard=True)
    assert clock.run(1.0) == []
    clock.hear(mode="POSCTL", offboard=False)  # a pilot switched to POSCTL
    assert clock.run(0.02) == []  # no HOLD or LAND request: the pilot has it
    assert clock.session.phase is Phase.IDLE and not clock.session.streaming
    assert clock.session.handed_back == "autopilot left the offboard mode for POSCTL"


def test_a_heartbeat_sent_before_the_switch_does_not_disengage():
    clock = engaged_session()
    clock.vehicle = VehicleView(**{**clock.vehicle.__dict__, "mode": HOLD, "mode_time": clock.now - 0.5})
    assert clock.run(0.5) == [] and clock.session.engaged


def test_link_timeout_hands_back():
    clock = engaged_session(link_timeout=3.0)
    assert clock.run(2.9, heard=False) == []
    assert clock.run(0.2, heard=False) == [Request.HOLD]
    assert clock.session.phase is Phase.HANDING_BACK and clock.session.streaming
    clock.session.on_result(Request.HOLD, None, clock.now)  # nothing gets through either
    assert clock.session.phase is Phase.IDLE
    assert clock.session.handed_back.startswith("link lost: nothing from the vehicle for 3.0")


def test_failsafe_grace_counts_continuous_failsafe():
    clock = engaged_session(failsafe_grace=0.5, failsafe_window=2.0, handback="land")
    assert clock.run(0.45, failsafe="estimate stale") == []
    assert clock.run(0.1, failsafe="estimate stale") == [Request.LAND]
    clock.session.on_result(Request.LAND, ACCEPTED, clock.now)
    assert "last: estimate stale" in clock.session.handed_back


def test_a_flapping_estimate_adds_up_within_the_window():
    """Issue 9's demo: stale for 10 ms of every 20 never reached a continuous 0.5 s."""
    clock = engaged_session(failsafe_grace=0.5, failsafe_window=2.0)
    flapping = lambda t: "estimate stale" if round(t / DT) % 2 else None  # noqa: E731
    flapping_from = clock.now
    assert clock.run(1.5, failsafe=flapping) == [Request.HOLD]
    assert clock.request_times[-1] - flapping_from == pytest.approx(1.0, abs=0.03)  # 0.5 s in 1 s


def test_short_failsafes_spread_out_are_forgiven():
    clock = engaged_session(failsafe_grace=0.5, failsafe_window=2.0)
    brief = lambda t: "plan failed verification" if (t % 1.0) < 0.1 else None  # noqa: E731
    assert clock.run(10.0, failsafe=brief) == []  # 0.2 s per 2 s window
    assert clock.session.engaged


def test_an_overloaded_loop_hands_back_instead_of_flying_late_commands():
    """Issue 18: beside two busy loops, 2,201 of 3,945 ticks missed and the vehicle hit the ground."""
    clock = engaged_session(failsafe_grace=0.5, failsafe_window=2.0)
    assert clock.run(2.0, lost=0.002) == []  # a sixth of the time lost: 0.33 s per window, flying
    start = clock.now
    assert clock.run(1.0, lost=0.01) == [Request.HOLD]  # then half of it
    # The window then holds 0.33 s * (2 - t) / 2 + 0.5 t of lost ticks: over 0.5 s at t = 0.5 s.
    assert clock.request_times[-1] - start == pytest.approx(0.5, abs=0.03)
    clock.session.on_result(Request.HOLD, ACCEPTED, clock.now)
    assert clock.session.handed_back.startswith("overloaded")


def test_ground_contact_after_take_off_lands_and_hands_back():
    clock = engaged_session()
    clock.hear(landed_state=mavlink.MAV_LANDED_STATE_ON_GROUND)  # still on the ground: fine
    assert clock.run(1.0) == []
    clock.hear(landed_state=mavlink.MAV_LANDED_STATE_IN_AIR)
    assert clock.run(1.0) == []
    clock.hear(landed_state=mavlink.MAV_LANDED_STATE_ON_GROUND)
    assert clock.run(0.02) == [Request.LAND]
    clock.session.on_result(Request.LAND, ACCEPTED, clock.now)
    assert clock.session.handed_back == "ground contact in flight"


def test_hand_back_on_exit_is_asked_once_and_then_idle():
    clock = engaged_session(handback="hold")
    assert clock.session.hand_back(clock.now, "service stopping (hold)") is Request.HOLD
    assert clock.session.hand_back(clock.now, "again") is None  # already under way
    assert clock.run(0.5) == [] and clock.session.streaming  # streams until answered
    clock.session.on_result(Request.HOLD, ACCEPTED, clock.now)
    assert clock.session.handed_back == "service stopping (hold)" and not clock.session.streaming
    assert clock.session.hand_back(clock.now, "not flying") is None


@pytest.mark.parametrize("settings", [dict(handback="glide"), dict(failsafe_grace=3.0),
                                      dict(link_timeout=0)])
def test_bad_settings_are_named(settings):
    with pytest.raises(ValueError, match=next(iter(settings)).split("_")[0]):
        OffboardSettings(**settings)
