"""The zenoh monitoring contract: key expressions, zenoh configuration, versioned JSON payloads.

Keys live under ``skylap/<vehicle>/``: ``plan`` (each published replan: per-axis switching times
and a sampled polyline), ``state`` (estimate and command, decimated), ``status`` (mode, loop
statistics), ``learning`` (per-lap statistics), ``target`` (subscribed by the service: a new
target is flown at once) and ``ack`` (the service's answer to each target: accepted, or rejected
with the reason). Every payload is a JSON object with ``"schema": SCHEMA`` and ``"kind"``;
positions are local NED metres. This module builds and checks payloads; it opens no session.
"""

from __future__ import annotations

import json
import math
from typing import Any, Iterable

SCHEMA = 1
TOPICS = ("plan", "state", "status", "learning", "target", "ack")
DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


class PayloadError(ValueError):
    """A payload that does not follow the schema."""


def key(vehicle: str, topic: str) -> str:
    if topic not in TOPICS:
        raise ValueError(f"unknown topic {topic!r}; topics are {TOPICS}")
    if not vehicle or any(c in vehicle for c in "/*$?#"):
        raise ValueError(f"vehicle id must be a plain name, got {vehicle!r}")
    return f"skylap/{vehicle}/{topic}"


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


def parse_target(payload: bytes) -> tuple[list[list[float]], float | None]:
    """A ``target`` message: ``{"schema": 1, "kind": "target", "ned": [N, E, D]}`` or
    ``"waypoints": [[N, E, D], ...]``, optional ``"heading_deg"``. Returns (waypoints, heading)."""
    data = decode(payload, "target")
    if "waypoints" in data:
        points = data["waypoints"]
        if not isinstance(points, list) or not points:
            raise PayloadError("waypoints must be a non-empty list of [N, E, D]")
        waypoints = [_vector(p, "waypoint") for p in points]
    elif "ned" in data:
        waypoints = [_vector(data["ned"], "ned")]
    else:
        raise PayloadError("a target needs 'ned' or 'waypoints'")
    heading = data.get("heading_deg")
    if heading is not None and not (isinstance(heading, (int, float)) and math.isfinite(heading)):
        raise PayloadError(f"heading_deg must be a finite number, got {heading!r}")
    return waypoints, heading


def target_payload(waypoints: list, heading_deg: float | None = None) -> bytes:
    body: dict[str, Any] = {"waypoints": [list(map(float, p)) for p in waypoints]}
    if heading_deg is not None:
        body["heading_deg"] = heading_deg
    return encode("target", body)


def check_plan(data: dict[str, Any]) -> None:
    """Raise :class:`PayloadError` unless ``data`` is a well-formed plan message."""
    for name in ("duration_s", "target_ned", "axes", "polyline"):
        if name not in data:
            raise PayloadError(f"plan message lacks {name!r}")
    if not (isinstance(data["duration_s"], (int, float)) and data["duration_s"] >= 0):
        raise PayloadError(f"duration_s must be >= 0, got {data['duration_s']!r}")
    _vector(data["target_ned"], "target_ned")
    if len(data["axes"]) != 3:
        raise PayloadError("a plan has three axes")
    for axis in data["axes"]:
        times = axis.get("switch_times")
        if not isinstance(times, list) or times != sorted(times):
            raise PayloadError("switch_times must be a sorted list")
    poly = data["polyline"]
    if not (isinstance(poly, dict) and len(poly.get("t", [])) == len(poly.get("ned", [])) > 0):
        raise PayloadError("polyline needs matching non-empty 't' and 'ned'")
