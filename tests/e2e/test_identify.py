"""``skylap identify`` over MAVLink against the SITL process (issue 17: "once over UDP"): the
micro airframe's parameters within 15 % of its true ones, a configuration the service loads, and
a goto from hover flown with it that holds within issue 17's criteria."""

import json

import pytest

from service.config import service_config
from sitl.airframes import PROFILES, true_parameters
from sitl.vehicle import VehicleConfig

pytestmark = pytest.mark.realtime

WELL_IDENTIFIED = ("delay", "natural_freq", "damping", "thrust_at_full", "motor_tau")


@pytest.mark.long(36)
def test_identify_over_udp_finds_the_micro_airframe(micro_sitl, tmp_path, skylap):
    base, out = tmp_path / "base.toml", tmp_path / "identified.toml"
    base.write_text(f"[service]\nthrust_at_full = {PROFILES['micro'].airframe.a_max:.3f}\n")
    logs = ("--no-zenoh", "--log-dir", str(tmp_path / "logs"))
    result = skylap("identify", "--connect", micro_sitl.connect, "--rounds", "2", "--config", str(base),
                    "--out", str(out), "--json", "--no-land", "--start", "0,0,-4", *logs, timeout=150)
    assert result.returncode == 0, result.stderr[-3000:]
    assert micro_sitl.wait_mode("HOLD", 3)  # --no-land: handed back in HOLD
    found = json.loads(result.stdout.strip().splitlines()[-1])["identified"]
    true = true_parameters(PROFILES["micro"].apply(VehicleConfig()))
    errors = {k: found[k]["value"] / true[k] - 1 for k in WELL_IDENTIFIED}
    assert max(abs(e) for e in errors.values()) < 0.15, errors
    config = service_config(str(out), {})
    assert config.core.thrust_lag == pytest.approx(found["motor_tau"]["value"], rel=1e-3)
    # From the hover the identification ended in, a goto flown with what it found, held for 5 s
    # as issue 17's own holds were. The hold starts at the arrival (0.1 m, 0.1 m/s), while the
    # vehicle still swings: beside a busy process its first second had 0.047-0.084 m/s RMS, the
    # next two 0.027-0.028 (three runs' logs), so a 3 s hold read 0.036-0.053.
    goto = skylap("fly", "goto", "3,0,-5", "--connect", micro_sitl.connect, "--config", str(out),
                  "--json", "--hold", "5", "--no-land", *logs, timeout=90)
    assert goto.returncode == 0, goto.stderr[-3000:]
    flight = json.loads(goto.stdout.strip().splitlines()[-1])
    assert flight["hold"]["rms_speed_mps"] < 0.05 and flight["hold"]["rms_rates_radps"] < 1.5, flight
    assert flight["final_pos_error_m"] < 0.1, flight
