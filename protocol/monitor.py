"""The zenoh monitoring contract: key expressions, zenoh configuration, versioned JSON payloads.

Keys live under ``skylap/<vehicle>/``: ``plan`` (each published replan: per-axis switching times
and a sampled polyline), ``state`` (estimate and command, decimated), ``status`` (mode, loop
statistics), ``learning`` (per-lap statistics), ``target`` (subscribed by the service: a new
target is flown at once) and ``ack`` (the service's answer to each target: accepted, or rejected
with the reason). Every payload is a JSON object with ``"schema": SCHEMA`` and ``"kind"``;
positions are local NED metres. Each kind is a :class:`Message` dataclass with ``to_json`` and
``from_json`` (which checks it); this module opens no session.
"""

from __future__ import annotations

import json
import math
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar, Iterable

SCHEMA = 1
TOPICS = ("plan", "state", "status", "learning", "target", "ack")
DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


class PayloadError(ValueError):
    """A payload that does not follow the schema."""


ANY_VEHICLE = "*"  #: in :func:`key`: every vehicle's topic, for a subscriber


def key(vehicle: str, topic: str) -> str:
    """The key expression of a vehicle's topic, or every vehicle's with :data:`ANY_VEHICLE`."""
    if topic not in TOPICS:
        raise ValueError(f"unknown topic {topic!r}; topics are {TOPICS}")
    if vehicle != ANY_VEHICLE and (not vehicle or any(c in vehicle for c in "/*$?#")):
        raise ValueError(f"vehicle id must be a plain name, got {vehicle!r}")
    return f"skylap/{vehicle}/{topic}"


def session_config(listen: Iterable[str] = (), connect: Iterable[str] = (), config_file: str | None = None,
                   hub: str | None = None):
    """The zenoh.Config of a skylap session: the loopback default of :func:`zenoh_config_json`;
    given ``hub`` (a ``skylap hub`` router's endpoint), a client of that router, which listens on
    nothing (peers connected to a router were not routed between, measured with zenoh 1.x);
    given ``config_file``, that zenoh JSON5 file as it is (its mode, endpoints, authentication,
    access control and TLS). Raises ValueError naming the file if it cannot be used."""
    import zenoh

    if hub is not None:
        return zenoh.Config.from_json5(json.dumps({
            "mode": "client", "connect": {"endpoints": [hub]},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}))
    if config_file is None:
        return zenoh.Config.from_json5(zenoh_config_json(listen, connect))
    try:
        return zenoh.Config.from_file(config_file)
    except Exception as exc:  # zenoh.ZError, a missing file, bad JSON5
        raise ValueError(f"zenoh config {config_file}: {exc}") from None


def zenoh_config_json(listen: Iterable[str] = (), connect: Iterable[str] = ()) -> str:
    """Peer mode, multicast and gossip scouting off, explicit endpoints (JSON5 for zenoh.Config)."""
    return json.dumps({
        "mode": "peer",
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": list(connect)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    })


def encode(kind: str, body: dict[str, Any]) -> bytes:
    """JSON payload with the schema version; non-finite numbers become null."""
    def clean(value):
        if isinstance(value, float) and not math.isfinite(value):
            return None
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(v) for v in value]
        return value

    return json.dumps({"schema": SCHEMA, "kind": kind, **clean(body)},
                      separators=(",", ":")).encode()


def decode(payload: bytes, kind: str | None = None) -> dict[str, Any]:
    """Parse and check a payload; raises :class:`PayloadError` with the reason."""
    try:
        data = json.loads(bytes(payload).decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PayloadError(f"not JSON: {exc}") from None
    if not isinstance(data, dict):
        raise PayloadError("payload must be a JSON object")
    if data.get("schema") != SCHEMA:
        raise PayloadError(f"schema {data.get('schema')!r} not supported (expected {SCHEMA})")
    if kind is not None and data.get("kind") != kind:
        raise PayloadError(f"expected kind {kind!r}, got {data.get('kind')!r}")
    return data


def _vector(value, name: str) -> list[float]:
    if not (isinstance(value, list) and len(value) == 3
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    for v in value)):
        raise PayloadError(f"{name} must be 3 finite numbers [N, E, D], got {value!r}")
    return [float(v) for v in value]


def _number(value, name: str, optional: bool = False) -> None:
    if optional and value is None:
        return
    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)):
        raise PayloadError(f"{name} must be a finite number, got {value!r}")


@dataclass(frozen=True)
class Message:
    """One payload of a topic (``KIND``): ``to_json()`` and ``from_json()`` round-trip it. Fields
    are JSON's types (lists, dicts); unknown fields of a newer sender are ignored."""

    KIND: ClassVar[str] = ""

    def to_json(self) -> bytes:
        return encode(self.KIND, {f.name: getattr(self, f.name) for f in fields(self)})

    @classmethod
    def from_json(cls, payload: bytes):
        data = cls._fields_of(decode(payload, cls.KIND))
        values = {}
        for f in fields(cls):
            if f.name in data:
                values[f.name] = data[f.name]
            elif f.default is MISSING and f.default_factory is MISSING:
                raise PayloadError(f"a {cls.KIND} message needs {f.name!r}")
        message = cls(**values)
        message.check()
        return message

    @classmethod
    def _fields_of(cls, data: dict) -> dict:
        return data

    def check(self) -> None:
        """Raise :class:`PayloadError` for a value the schema does not allow."""


@dataclass(frozen=True)
class Target(Message):
    """Subscribed by the service: fly these waypoints (the old form ``"ned": [N, E, D]`` is one)."""

    KIND: ClassVar[str] = "target"
    waypoints: list
    heading_deg: float | None = None

    @classmethod
    def _fields_of(cls, data: dict) -> dict:
        if "waypoints" not in data and "ned" in data:
            return {**data, "waypoints": [data["ned"]]}
        if "waypoints" not in data:
            raise PayloadError("a target needs 'ned' or 'waypoints'")
        return data

    def check(self) -> None:
        if not isinstance(self.waypoints, list) or not self.waypoints:
            raise PayloadError("waypoints must be a non-empty list of [N, E, D]")
        for point in self.waypoints:
            _vector(point, "waypoint")
        _number(self.heading_deg, "heading_deg", optional=True)


@dataclass(frozen=True)
class Ack(Message):
    """The service's answer to every target."""

    KIND: ClassVar[str] = "ack"
    accepted: bool
    reason: str | None = None  #: why it was rejected
    waypoints_ned: list | None = None
    engaging: bool = False  #: the target arms and takes OFFBOARD (auto_arm)
    flying: bool = False  #: the service is flying the vehicle now


@dataclass(frozen=True)
class Status(Message):
    """Once a second and on exit (``final``)."""

    KIND: ClassVar[str] = "status"
    vehicle_mode: str | None
    core_mode: str | None
    loop: dict  #: :meth:`service.loop.LoopStats.summary`
    final: bool = False
    armed: bool = False
    engaged: bool = False
    session: str | None = None  #: the offboard session's phase
    failsafe: str | None = None
    handed_back: str | None = None
    pos_ned: list | None = None
    speed_mps: float | None = None
    estimate_age_s: float | None = None
    target_ned: list | None = None
    waypoints_left: int = 0
    counters: dict = field(default_factory=dict)

    def check(self) -> None:
        if not isinstance(self.loop, dict):
            raise PayloadError("loop must be an object")
        for name in ("speed_mps", "estimate_age_s"):
            _number(getattr(self, name), name, optional=True)


INTERCEPT_ROLES = ("candidate", "chosen", "replan")


@dataclass(frozen=True)
class PlanMessage(Message):
    """Each published replan: per-axis switching times (planning frame) and an NED polyline.

    An interception's plan also says what it meets: ``intercept`` = {``role``: "candidate"
    (one of the times weighed when the ball is first tracked), "chosen" (the candidate nearest
    the t̂ chosen), or "replan" (flown this tick); ``t_hat_s``: seconds after the plan's start;
    ``q_hat_ned``: the ball's predicted point}."""

    KIND: ClassVar[str] = "plan"
    t: float
    duration_s: float
    target_ned: list
    frame_yaw_deg: float
    compute_ms: float
    axes: list  #: three {duration_s, switch_times, jerk}
    polyline: dict  #: {t: [...], ned: [[N, E, D], ...]}
    intercept: dict | None = None

    def check(self) -> None:
        _number(self.duration_s, "duration_s")
        if self.duration_s < 0:
            raise PayloadError(f"duration_s must be >= 0, got {self.duration_s!r}")
        _vector(self.target_ned, "target_ned")
        if not isinstance(self.axes, list) or len(self.axes) != 3:
            raise PayloadError("a plan has three axes")
        for axis in self.axes:
            times = axis.get("switch_times") if isinstance(axis, dict) else None
            if not isinstance(times, list) or times != sorted(times):
                raise PayloadError("switch_times must be a sorted list")
        poly = self.polyline
        if not (isinstance(poly, dict) and len(poly.get("t", [])) == len(poly.get("ned", [])) > 0):
            raise PayloadError("polyline needs matching non-empty 't' and 'ned'")
        meets = self.intercept
        if meets is not None:
            if not isinstance(meets, dict) or meets.get("role") not in INTERCEPT_ROLES:
                raise PayloadError(f"intercept needs a role among {INTERCEPT_ROLES}, got {meets!r}")
            _number(meets.get("t_hat_s"), "intercept.t_hat_s")
            _vector(meets.get("q_hat_ned"), "intercept.q_hat_ned")


@dataclass(frozen=True)
class State(Message):
    """Estimate and command, decimated."""

    KIND: ClassVar[str] = "state"
    t: float
    mode: str
    pos_ned: list | None
    vel_ned: list | None
    rates_frd: list
    thrust: float  #: normalised, 0..1


@dataclass(frozen=True)
class Learning(Message):
    """One learning iteration of ``fly lap``."""

    KIND: ClassVar[str] = "learning"
    iteration: int
    speed: float
    rms_m: float
    peak_m: float
    order: int
    step: float | None
    coefficients: dict  #: {"re": [[...]], "im": [[...]]}


MESSAGES: dict[str, type[Message]] = {m.KIND: m for m in (Target, Ack, Status, PlanMessage, State, Learning)}
