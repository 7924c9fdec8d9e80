"""MAVLink 2 signing: key files, the policies, replays, and a timestamp that only rises."""

import os

import pytest

from protocol.mavlink import Codec
from protocol.signing import Policy, SigningError, SigningSetup, frame_is_signed, signing_clock

KEY = bytes(range(32))


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "mavlink.key"
    path.write_bytes(KEY.hex().encode())
    os.chmod(path, 0o600)
    return str(path)


def pair(key_file, sender_policy=Policy.REQUIRE, receiver_policy=Policy.REQUIRE):
    sender = Codec(1, 1, SigningSetup(sender_policy, key_file if sender_policy is not Policy.OFF else None, 0))
    receiver = Codec(245, 190, SigningSetup(receiver_policy, key_file, 1))
    return sender, receiver


def setpoint(codec: Codec) -> bytes:
    return codec.rate_setpoint(1, [0.0, 0.0, 0.0], 0.5)


def test_signed_frames_pass_and_carry_the_flag(key_file):
    sender, receiver = pair(key_file)
    raw = setpoint(sender)
    assert frame_is_signed(raw)
    assert [m.get_type() for m in receiver.decode(raw)] == ["SET_ATTITUDE_TARGET"]


def test_require_rejects_unsigned_frames_except_heartbeats(key_file):
    sender, receiver = pair(key_file, sender_policy=Policy.OFF)
    assert not frame_is_signed(setpoint(sender))
    [msg] = receiver.decode(setpoint(sender))
    assert msg.get_type() == "BAD_DATA" and "signature" in msg.reason.lower()
    assert receiver.decode(sender.heartbeat())[0].get_type() == "HEARTBEAT"
    lenient = Codec(245, 190, SigningSetup(Policy.SIGN, key_file, 1))
    assert lenient.decode(setpoint(sender))[0].get_type() == "SET_ATTITUDE_TARGET"


def test_a_wrong_key_and_a_replay_are_rejected(key_file, tmp_path):
    other = tmp_path / "other.key"
    other.write_bytes(bytes(32 * [7]))
    os.chmod(other, 0o600)
    forger = Codec(1, 1, SigningSetup(Policy.REQUIRE, str(other), 0))
    sender, receiver = pair(key_file)
    assert receiver.decode(setpoint(forger))[0].get_type() == "BAD_DATA"
    raw = setpoint(sender)
    assert receiver.decode(raw)[0].get_type() == "SET_ATTITUDE_TARGET"
    assert receiver.decode(raw)[0].get_type() == "BAD_DATA"  # the same frame again: a replay


def test_the_outgoing_timestamp_only_rises_across_restarts(key_file):
    setup = SigningSetup(Policy.REQUIRE, key_file, 0)
    first = Codec(1, 1, setup)
    for _ in range(10):
        setpoint(first)
    first.mav.signing.timestamp += 10**9  # as if the clock had run far ahead, then stepped back
    first.save_signing_timestamp()
    second = Codec(1, 1, setup)
    assert second.mav.signing.timestamp > first.mav.signing.timestamp > signing_clock()


@pytest.mark.parametrize("mode,content,word", [
    (0o644, KEY, "readable by others"),
    (0o600, b"short", "32 bytes"),
    (0o600, b"z" * 64, "hex"),
])
def test_unusable_key_files_are_refused_without_showing_the_key(tmp_path, mode, content, word):
    path = tmp_path / "bad.key"
    path.write_bytes(content)
    os.chmod(path, mode)
    with pytest.raises(SigningError, match=word) as err:
        SigningSetup(Policy.REQUIRE, str(path)).key()
    assert KEY.hex() not in str(err.value)


def test_a_policy_needs_a_key_file():
    with pytest.raises(SigningError, match="needs a key file"):
        SigningSetup(Policy.REQUIRE, None)
    assert not SigningSetup(Policy.OFF, None).enabled
