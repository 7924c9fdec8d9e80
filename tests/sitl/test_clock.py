"""The SITL's real-time pacing: a stall gives up its deficit, it never makes the clock race."""

import pytest

from sitl.clock import RealtimeClock


def run_from(clock: RealtimeClock, sim: float, walls, dt=0.001) -> float:
    """Step a simulation to each target like the SITL loop does; the final simulation time."""
    for wall in walls:
        target = clock.target(wall, sim)
        while sim < target - 1e-9:
            sim += dt
    return sim


def test_follows_wall_time_times_speed():
    clock = RealtimeClock(speed=2.0)
    walls = [100.0 + 0.002 * k for k in range(1001)]
    assert run_from(clock, 0.0, walls) == pytest.approx(4.0, abs=0.002)
    assert clock.overruns == 0


def test_after_a_stall_the_clock_runs_at_wall_rate_again():
    clock = RealtimeClock()
    walls = [0.002 * k for k in range(501)]  # 1 s
    walls += [1.3 + 0.002 * k for k in range(1501)]  # stalled 0.3 s, then 3 s more
    sim = run_from(clock, 0.0, walls)
    assert clock.overruns == 1
    # The 0.3 s stall is given up except resume_lag: 4.3 s of wall is 4.02 s of simulation.
    assert sim == pytest.approx(4.3 - 0.3 + clock.resume_lag, abs=0.003)
    # And the pace afterwards is the wall's: one more second of wall is one of simulation.
    before = sim
    later = run_from(clock, sim, [4.3 + 0.002 * k for k in range(1, 501)])
    assert later - before == pytest.approx(1.0, abs=0.003)


def test_repeated_stalls_never_accumulate_a_lead():
    clock = RealtimeClock()
    sim, wall = 0.0, 0.0
    for _ in range(20):  # 0.5 s of running at 2 ms per wake-up, then a 0.25 s stall, 20 times
        walls = [wall + 0.002 * k for k in range(1, 251)]
        sim = run_from(clock, sim, walls)
        wall = walls[-1] + 0.25
    assert clock.overruns == 19  # the stall after the last run was never seen
    # Each slip leaves resume_lag of the 0.252 s between two wake-ups; the first wake-up is t = 0.
    lost = 19 * (0.252 - clock.resume_lag)
    assert sim == pytest.approx(walls[-1] - 0.002 - lost, abs=0.003)
