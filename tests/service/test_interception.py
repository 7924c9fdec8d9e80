"""The interception mission in fast time (issue 13): thrown balls met mid-flight by the SITL
vehicle, the interception replanned every tick from the tracker's latest prediction."""

import math

import numpy as np

from protocol.frames import ned_to_zup
from service.core import Estimate, FlightCore
from service.daemon import ServiceConfig
from service.interception import InterceptRunner, Phase, fly_throws
from sitl.ball import BallConfig
from sitl.vehicle import SimVehicle, VehicleConfig

START = (0.0, 0.0, -3.0)


def throws(count: int, seed: int, **ball):
    vehicle = SimVehicle.hovering(VehicleConfig(seed=seed, ball=BallConfig(throws=count, seed=seed, **ball)),
                                  pos_ned=START)
    config = ServiceConfig()
    runners = []

    def runner():
        core = FlightCore(config.core, config.geofence())
        core.set_target(ned_to_zup(START))
        runners.append(InterceptRunner(core))
        return runners[-1]
    return fly_throws(runner, vehicle, count), runners, vehicle


def test_feasible_throws_are_met_within_5_cm_as_the_prediction_moves():
    results, runners, vehicle = throws(3, seed=3)
    feasible = [r for r in results if r["feasible"]]
    assert len(feasible) >= 2, results
    hits = [r for r in feasible if r["miss_m"] < 0.05]
    assert len(hits) >= len(feasible) - 1, [r["miss_m"] for r in feasible]
    assert max(r["q_hat_shift_m"] for r in feasible) > 0.05  # the prediction moved, and was met
    # Then at rest, inside the geofence.
    assert np.linalg.norm(vehicle.plant.state.vel) < 0.2 and -vehicle.plant.state.pos[2] > 0.3


def test_a_ball_out_of_reach_is_never_chased():
    """Thrown away from the vehicle: no feasible interception, and the vehicle holds."""
    results, runners, vehicle = throws(1, seed=0, azimuth_deg=0.0, azimuth_std_deg=0.0)
    assert results[0]["feasible"] is False and runners[0].phase is Phase.INFEASIBLE
    assert results[0]["feasible_candidates"] == 0 < results[0]["candidates"]
    assert np.linalg.norm(vehicle.plant.state.pos - START) < 0.1
    assert math.isnan(results[0]["miss_m"])


def test_a_ball_below_the_floor_is_no_candidate_and_nothing_breaks():
    config = ServiceConfig()
    core = FlightCore(config.core, config.geofence())
    core.set_target(ned_to_zup(START))
    runner = InterceptRunner(core)
    vehicle = SimVehicle.hovering(VehicleConfig(), pos_ned=START)
    for k in range(40):  # rolling on the ground 0.2 m below the prediction's floor
        runner.sighting(k * 0.005, k * 0.005, 1, np.array([2.0 - 0.01 * k, 0.0, -0.2]))
    est = vehicle.estimate()
    out = runner.step(Estimate.from_ned(0.2, est.pos, est.vel, est.quat, est.rates), 0.2)
    assert runner.phase is Phase.WAITING and np.all(np.isfinite(out.command.rates))
