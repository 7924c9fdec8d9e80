"""``skylap identify`` over MAVLink against the SITL process (issue 17: "once over UDP"): the
micro airframe's parameters within 15 % of its true ones, and a configuration the service loads."""

import json

import pytest

from service.config import service_config
from service.harness import running_sitl
from sitl.airframes import PROFILES, true_parameters
from sitl.vehicle import VehicleConfig

pytestmark = pytest.mark.realtime

WELL_IDENTIFIED = ("delay", "natural_freq", "damping", "thrust_at_full", "motor_tau")


def test_identify_over_udp_finds_the_micro_airframe(tmp_path, skylap):
    base, out = tmp_path / "base.toml", tmp_path / "identified.toml"
    base.write_text(f"[service]\nthrust_at_full = {PROFILES['micro'].airframe.a_max:.3f}\n")
    with running_sitl(vehicle={"rate_noise": 0.02}, airframe="micro") as sitl:
        result = skylap("identify", "--connect", sitl.connect, "--rounds", "2", "--config", str(base),
                        "--out", str(out), "--json", "--no-zenoh", "--log-dir", str(tmp_path / "logs"),
                        timeout=150)
    assert result.returncode == 0, result.stderr[-3000:]
    found = json.loads(result.stdout.strip().splitlines()[-1])["identified"]
    true = true_parameters(PROFILES["micro"].apply(VehicleConfig()))
    errors = {k: found[k]["value"] / true[k] - 1 for k in WELL_IDENTIFIED}
    assert max(abs(e) for e in errors.values()) < 0.15, errors
    config = service_config(str(out), {})
    assert config.core.thrust_lag == pytest.approx(found["motor_tau"]["value"], rel=1e-3)
