"""The SITL's mixer (sitl.ratecontrol.mix_torques) desaturates as PX4's does for MC_AIRMODE."""

import numpy as np
import pytest

from sitl.plant import PlantConfig
from sitl.ratecontrol import (AIRMODE_DISABLED, AIRMODE_ROLL_PITCH, AIRMODE_ROLL_PITCH_YAW, Airframe,
                              mix_torques)

AIRFRAME = Airframe()
ALLOCATION = AIRFRAME.allocation()
MIX = np.linalg.inv(ALLOCATION)
LO, HI = AIRFRAME.rotor_thrust_min, AIRFRAME.rotor_thrust_max
MODES = (AIRMODE_DISABLED, AIRMODE_ROLL_PITCH, AIRMODE_ROLL_PITCH_YAW)


def wrench(collective, torque, airmode):
    """(collective thrust [N], torques [N m]) the rotors make."""
    out = ALLOCATION @ mix_torques(MIX, collective, np.asarray(torque, dtype=float), LO, HI, airmode)
    return out[0], out[1:]


@pytest.mark.parametrize("airmode", MODES)
def test_within_the_rotor_range_every_mode_is_the_plain_mix(airmode):
    collective, torque = 5.0, np.array([0.02, -0.01, 0.002])
    thrust, made = wrench(collective, torque, airmode)
    assert thrust == pytest.approx(collective, abs=1e-12)
    np.testing.assert_allclose(made, torque, atol=1e-12)


def test_at_low_thrust_only_the_roll_pitch_yaw_airmode_raises_the_thrust_for_a_yaw_torque():
    """Braking at 4 m/s^2 (0.5 N per rotor) while the heading loop asks for yaw torque: PX4's
    default never raises the thrust, and gives up yaw first; airmode 2 raises the thrust."""
    collective, torque = 2.0, np.array([0.0, 0.0, 0.03])  # yaw needs +-0.47 N per rotor
    rp_thrust, rp_torque = wrench(collective, torque, AIRMODE_DISABLED)
    rpy_thrust, rpy_torque = wrench(collective, torque, AIRMODE_ROLL_PITCH_YAW)
    assert rp_thrust <= collective + 1e-12 and abs(rp_torque[2]) < torque[2]
    assert rpy_thrust > collective + 0.3 and rpy_torque[2] == pytest.approx(torque[2])


@pytest.mark.parametrize("airmode", [AIRMODE_DISABLED, AIRMODE_ROLL_PITCH])
def test_roll_and_pitch_come_before_yaw(airmode):
    collective, torque = 2.0, np.array([0.03, 0.0, 0.03])
    thrust, made = wrench(collective, torque, airmode)
    assert made[0] / torque[0] > made[2] / torque[2]
    assert LO * 4 - 1e-12 <= thrust


def test_airmode_1_may_raise_the_thrust_for_roll_but_0_may_not():
    collective, torque = 0.8, np.array([0.05, 0.0, 0.0])  # 0.2 N per rotor, roll needs +-0.1
    t0, m0 = wrench(collective, torque, AIRMODE_DISABLED)
    t1, m1 = wrench(collective, torque, AIRMODE_ROLL_PITCH)
    assert t0 <= collective + 1e-12 < t1
    assert m1[0] > m0[0]


@pytest.mark.parametrize("airmode", MODES)
def test_over_random_wrenches_only_px4s_default_never_raises_the_thrust(airmode):
    rng = np.random.default_rng(airmode)
    raised = 0.0
    for _ in range(2000):
        collective = rng.uniform(4 * LO, 4 * HI)  # the rate loop's range
        thrust, _ = wrench(collective, rng.normal(scale=0.1, size=3), airmode)
        raised = max(raised, thrust - collective)
    if airmode == AIRMODE_DISABLED:
        assert raised <= 1e-12
    else:
        assert raised > 1.0


def test_an_unknown_airmode_is_refused():
    with pytest.raises(ValueError, match="MC_AIRMODE"):
        PlantConfig(airmode=3)
