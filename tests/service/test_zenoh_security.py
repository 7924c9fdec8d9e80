"""Who may send targets over zenoh (issue 18): authentication and access control, with real
zenoh sessions on loopback and the configuration files the documentation ships."""

import asyncio
import json
import time
from pathlib import Path

import pytest
import zenoh

from service.counters import Counters
from service.daemon import ServiceConfig
from service.harness import free_tcp_port
from service.monitoring import Monitoring

DOCS = Path(__file__).resolve().parents[2] / "docs" / "zenoh"
TARGET = "skylap/v/target"


def _config_from_docs(name: str, tmp_path: Path, port: int, users: Path) -> Path:
    text = (DOCS / name).read_text()
    for endpoint in ("tcp/127.0.0.1:7447", "tcp/0.0.0.0:7447"):
        text = text.replace(endpoint, f"tcp/127.0.0.1:{port}")
    for dictionary in ("/etc/skylap/zenoh-users.txt", "/etc/zenoh/users.txt"):
        text = text.replace(dictionary, str(users))
    path = tmp_path / name
    path.write_text(text)
    return path


def _users(tmp_path: Path) -> Path:
    users = tmp_path / "users.txt"
    users.write_text("skylap:s1\nmonitor:m1\noperator:o1\n")
    users.chmod(0o600)
    return users


def _session(port: int, user: str | None = None, password: str | None = None, mode: str = "peer"):
    conf = {"mode": mode, "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
            "connect": {"endpoints": [f"tcp/127.0.0.1:{port}"], "timeout_ms": 2000, "exit_on_failure": False}}
    if user is not None:
        conf["transport"] = {"auth": {"usrpwd": {"user": user, "password": password}}}
    return zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))


def _put_from(port: int, payload: bytes, **who) -> None:
    session = _session(port, **who)
    try:
        time.sleep(0.3)  # let the session's transport open (or be refused)
        session.put(TARGET, payload)
        time.sleep(0.2)
    finally:
        session.close()


async def _wait_for(received: list, payload: bytes, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while payload not in received and time.monotonic() < deadline:
        await asyncio.sleep(0.05)


async def test_the_daemon_takes_targets_only_from_authenticated_peers(tmp_path):
    port = free_tcp_port()
    config = _config_from_docs("daemon.json5", tmp_path, port, _users(tmp_path))
    received: list[bytes] = []
    monitoring = Monitoring((), (), Counters(), str(config))
    monitoring.start("v", received.append)
    try:
        await asyncio.sleep(1.0)  # the session opens on its thread
        await asyncio.to_thread(_put_from, port, b"anonymous")
        await asyncio.to_thread(_put_from, port, b"wrong password", user="operator", password="nope")
        await asyncio.to_thread(_put_from, port, b"operator", user="operator", password="o1")
        await _wait_for(received, b"operator")
    finally:
        await asyncio.to_thread(monitoring.close)
    assert received == [b"operator"]


def test_the_documented_router_lets_only_operators_send_targets(tmp_path):
    port = free_tcp_port()
    config = _config_from_docs("router.json5", tmp_path, port, _users(tmp_path))
    router = zenoh.open(zenoh.Config.from_file(str(config)))
    daemon = _session(port, "skylap", "s1", mode="client")
    received: list[bytes] = []
    daemon.declare_subscriber(TARGET, lambda sample: received.append(bytes(sample.payload.to_bytes())))
    try:
        time.sleep(0.3)
        _put_from(port, b"monitor", user="monitor", password="m1")
        _put_from(port, b"operator", user="operator", password="o1")
        deadline = time.monotonic() + 10
        while b"operator" not in received and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        daemon.close()
        router.close()
    assert received == [b"operator"]


def test_an_unusable_zenoh_config_is_an_error_before_flying(tmp_path):
    broken = tmp_path / "broken.json5"
    broken.write_text("{ mode: 'peer', listen: ")
    with pytest.raises(ValueError, match="zenoh config"):
        ServiceConfig(zenoh_config=str(broken))
    with pytest.raises(ValueError, match="zenoh config"):
        ServiceConfig(zenoh_config=str(tmp_path / "missing.json5"))
