"""Rows of issue 18's fault matrix as end-to-end tests: `skylap serve` and `skylap sitl` in their
own processes over UDP, the fault injected while the vehicle holds 3 m up (``bench/faults.py``
runs every row and prints the figures)."""

import pytest

from service import faults
from service.harness import running_sitl, serving

pytestmark = pytest.mark.realtime

HOLD_NED = (0.0, 0.0, -3.0)


def _holding(sitl):
    watch = faults.FlightWatch(sitl, HOLD_NED)
    assert watch.watch(60, until=faults.FlightWatch.holding), "never held 3 m up"
    watch.reset()
    return watch


@pytest.mark.long(12)
def test_short_dropouts_flapping_estimates_and_a_flood_are_ridden_through_on_a_lossy_link():
    with running_sitl(vehicle={"packet_loss": 0.2}) as sitl, serving(sitl, HOLD_NED) as daemon:
        watch = _holding(sitl)
        watch.run(faults.dropout(0.1), sitl, daemon, 1.5)
        watch.run(faults.flapping(cycles=5), sitl, daemon, 3.0)
        estimates = watch.outcome()
        watch.reset()
        watch.run(faults.flood(20_000), sitl, daemon, 2.0)
        flooded = watch.outcome()
        assert daemon.poll() is None, "the daemon died"
    assert estimates.held and not estimates.impact, estimates
    # Nothing the attacker sent moved the vehicle more than 0.1 m.
    assert flooded.held and flooded.worst_off_m < 0.1, flooded


def test_a_daemon_stalled_for_2_s_is_handed_back_before_anything_hits_the_ground():
    with running_sitl() as sitl, serving(sitl, HOLD_NED) as daemon:
        watch = _holding(sitl)
        watch.run(faults.sigstop(2.0), sitl, daemon, 4.0)
        outcome = watch.outcome()
    assert outcome.handed_back and "HOLD" in outcome.modes, outcome
    assert not outcome.impact and outcome.lowest_m > 2.5 and outcome.worst_tilt_deg < 30, outcome
