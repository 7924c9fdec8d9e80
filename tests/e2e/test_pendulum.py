"""The flying inverted pendulum over MAVLink (issue 14): ``skylap fly pendulum`` with the real
daemon against ``skylap sitl`` carrying a pendulum. What holds over UDP is tested here: the
pendulum's sightings (DEBUG_VECT ``pendulum``) reach the runner, it engages once the pendulum
stands still, and balances it on the daemon's loop. How well is measured by
``bench/pendulum.py --udp`` (README)."""

import json

import pytest

from service.harness import running_sitl

pytestmark = pytest.mark.realtime


@pytest.mark.long(19)
def test_the_daemon_balances_the_pendulum_over_udp(tmp_path, skylap):
    """Placed 10 s after take-off (after ``fly pendulum`` has taken over), held, released:
    balanced to the end, the pendulum well inside its 50 deg fall-off angle."""
    with running_sitl(pendulum={"present": True, "place_at": 10.0, "seed": 1}) as sitl:
        out = skylap("fly", "pendulum", "balance", "--duration", "14", "--connect", sitl.connect, "--json",
                     "--no-zenoh", "--log-dir", str(tmp_path / "logs"), timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["phase"] == "balancing" and not result["fell"] and not result["fell_off"], result
    assert result["engaged_at_s"] is not None and result["balanced_s"] > 4.0, result
    assert result["estimated"]["pendulum_max_deg"] < 20.0, result
