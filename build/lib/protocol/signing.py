"""MAVLink 2 message signing: keys, the policy, and a timestamp that only rises.

A link signs with a 32-byte secret shared by both ends, read from a file that only its owner may
read (mode 0600; anything looser is refused, and the key is never logged). The policy is one of

* ``off``: no signing;
* ``sign``: sign everything sent, accept unsigned messages too (a migration step);
* ``require``: sign everything sent and accept only correctly signed messages, except HEARTBEAT
  and RADIO_STATUS, which PX4 also accepts unsigned (so a ground station can still see the link).

Replays are rejected by pymavlink's per-stream timestamp check. The outgoing timestamp (10 us
units since 2015-01-01, MAVLink's signing clock) must never repeat, even across restarts, so it
is kept in ``<key file>.timestamp`` and a link starts above both the clock and the saved value.
"""

from __future__ import annotations

import os
import stat
import time
from dataclasses import dataclass
from enum import Enum

from pymavlink.dialects.v20 import common as mavlink

SIGNING_EPOCH = 1420070400  #: 2015-01-01T00:00:00Z, MAVLink's signing epoch
ALWAYS_ACCEPTED_UNSIGNED = (mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_RADIO_STATUS)
SIGNED_FLAG = 0x01  #: MAVLink 2 incompat_flags bit of a signed frame
MAVLINK2_MAGIC = 0xFD


class Policy(Enum):
    OFF = "off"
    SIGN = "sign"
    REQUIRE = "require"


class SigningError(ValueError):
    """A key file that cannot be used; the message says why (never what the key is)."""


def signing_clock(now: float | None = None) -> int:
    return int(((time.time() if now is None else now) - SIGNING_EPOCH) * 1e5)


@dataclass(frozen=True)
class SigningSetup:
    policy: Policy
    key_file: str | None
    link_id: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "policy", Policy(self.policy))
        if self.policy is not Policy.OFF and not self.key_file:
            raise SigningError(f"signing policy {self.policy.value!r} needs a key file")
        if not 0 <= self.link_id <= 255:
            raise SigningError(f"signing link id must be 0..255, got {self.link_id}")

    @property
    def enabled(self) -> bool:
        return self.policy is not Policy.OFF

    def key(self) -> bytes:
        """The 32-byte secret: the file holds it raw or as 64 hex digits."""
        try:
            info = os.stat(self.key_file)
            with open(self.key_file, "rb") as fh:
                data = fh.read().strip()
        except OSError as exc:
            raise SigningError(f"signing key {self.key_file}: {exc.strerror}") from None
        if info.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise SigningError(f"signing key {self.key_file} is readable by others "
                               f"(mode {stat.S_IMODE(info.st_mode):o}); chmod 600 it")
        if len(data) == 64:
            try:
                data = bytes.fromhex(data.decode())
            except ValueError:
                raise SigningError(f"signing key {self.key_file}: not 64 hex digits") from None
        if len(data) != 32:
            raise SigningError(f"signing key {self.key_file} must hold 32 bytes (or 64 hex digits)")
        return data

    @property
    def timestamp_file(self) -> str:
        return f"{self.key_file}.timestamp"

    def load_timestamp(self) -> int:
        """Above the signing clock and above any timestamp used before."""
        try:
            with open(self.timestamp_file) as fh:
                saved = int(fh.read().strip() or 0)
        except (OSError, ValueError):
            saved = 0
        return max(signing_clock(), saved + 1)

    def save_timestamp(self, timestamp: int) -> None:
        tmp = f"{self.timestamp_file}.tmp"
        with open(tmp, "w") as fh:
            fh.write(str(timestamp))
        os.replace(tmp, self.timestamp_file)

    def apply(self, mav: mavlink.MAVLink) -> None:
        """Sign ``mav``'s outgoing messages and check its incoming ones, per the policy."""
        if not self.enabled:
            return
        signing = mav.signing
        signing.secret_key = self.key()
        signing.link_id = self.link_id
        signing.timestamp = self.load_timestamp()
        signing.sign_outgoing = True
        if self.policy is Policy.SIGN:
            signing.allow_unsigned_callback = lambda _mav, _msg_id: True
        else:
            signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in ALWAYS_ACCEPTED_UNSIGNED


def frame_is_signed(raw: bytes | bytearray) -> bool:
    """Whether a raw MAVLink frame carries a signature (whatever key it was made with)."""
    return len(raw) > 2 and raw[0] == MAVLINK2_MAGIC and bool(raw[2] & SIGNED_FLAG)
