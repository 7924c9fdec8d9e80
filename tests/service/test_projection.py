"""The projection's bookkeeping (issue 17 asked for a check against a hand computation): which
command acts when, and what the state does under it, against closed forms and an independent
fine integration."""

import numpy as np
import pytest
from scipy.linalg import expm

from protocol.frames import GRAVITY as G
from service.control.feedback import project


def _skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


NO_DRAG = np.zeros(2)


def _reference(pos, vel, R, start, end, history, rate_lag, thrust_lag, drag, dt=1e-5):
    """An independent integration: at time u the rates of the command sent last at or before
    u - rate_lag act, and the thrust of the one sent last at or before u - thrust_lag; rotor
    drag drag[0] across the thrust axis, body drag drag[1] quadratic in the speed."""
    pos, vel, R = pos.copy(), vel.copy(), R.copy()
    step = {}  # exp(hat(w) dt) per command's rates
    for u in np.arange(start, end, dt):
        rates_from = history[history[:, 0] <= u + dt / 2 - rate_lag]
        thrust_from = history[history[:, 0] <= u + dt / 2 - thrust_lag]
        if len(rates_from) and len(thrust_from):
            w, thrust = rates_from[-1, 1:4], thrust_from[-1, 4]
            b3 = R[:, 2]
            acc = (b3 * thrust - np.array([0, 0, G]) - drag[0] * (vel - (vel @ b3) * b3)
                   - drag[1] * np.linalg.norm(vel) * vel)
            pos, vel = pos + vel * dt + 0.5 * acc * dt * dt, vel + acc * dt
            key = tuple(w)
            if key not in step:
                step[key] = expm(_skew(w) * dt)
            R = R @ step[key]
    return pos, vel, R


def test_each_command_acts_from_its_send_time_plus_the_lag_until_the_next():
    """Yaw at 1 rad/s sent at 0.00, then 1 m/s^2 above hover sent at 0.10, lag 50 ms, projected
    over [0.10, 0.30]: the yaw acts for 50 ms (0.10-0.15), the climb for 150 ms (0.15-0.30)."""
    history = np.array([[0.0, 0.0, 0.0, 1.0, G], [0.1, 0.0, 0.0, 0.0, G + 1.0]])
    pos, vel, R, R_at_send, thrust = project(np.zeros(3), np.zeros(3), np.eye(3), 0.1, 0.3, 0.1,
                                             history, 0.05, 0.05, 0.005, G, NO_DRAG)
    np.testing.assert_allclose(pos, [0, 0, 0.5 * 0.15 ** 2], atol=1e-12)
    np.testing.assert_allclose(vel, [0, 0, 0.15], atol=1e-12)
    np.testing.assert_allclose(R, expm(_skew([0, 0, 0.05])), atol=1e-12)
    np.testing.assert_allclose(R_at_send, np.eye(3), atol=1e-12)
    assert thrust == G + 1.0


def test_each_path_has_its_own_lag_and_the_checkpoint_is_on_the_way():
    """After hover, yaw at 1 rad/s and 1 m/s^2 above hover sent at 0.0, hover again at 0.1;
    rates lag 20 ms, thrust 70 ms; projected over [0.0, 0.2] with a checkpoint at 0.1: the yaw
    acts over 0.02-0.12, the climb over 0.07-0.17."""
    history = np.array([[-0.1, 0.0, 0.0, 0.0, G], [0.0, 0.0, 0.0, 1.0, G + 1.0], [0.1, 0.0, 0.0, 0.0, G]])
    pos, vel, R, R_check, thrust = project(np.zeros(3), np.zeros(3), np.eye(3), 0.0, 0.2, 0.1,
                                           history, 0.02, 0.07, 0.005, G, NO_DRAG)
    np.testing.assert_allclose(vel, [0, 0, 0.1], atol=1e-12)
    np.testing.assert_allclose(pos, [0, 0, 0.5 * 0.1 ** 2 + 0.1 * 0.03], atol=1e-12)
    np.testing.assert_allclose(R, expm(_skew([0, 0, 0.1])), atol=1e-12)
    np.testing.assert_allclose(R_check, expm(_skew([0, 0, 0.08])), atol=1e-12)
    assert thrust == G


def test_no_command_acts_twice_and_none_is_skipped():
    """Two commands sent before the estimate's time, one after and one sent 'now': integrating
    over [start, end] must use exactly the pieces an independent integration uses, with drag
    (the micro airframe's, and ten times the default's) and without."""
    history = np.array([[0.00, 0.8, 0.0, 0.0, G + 2.0],
                        [0.02, 0.0, -1.2, 0.3, G - 1.0],
                        [0.04, 1.5, 0.5, 0.0, G + 4.0],
                        [0.07, -2.0, 0.0, 0.0, G]])
    R0 = expm(_skew([0.1, -0.2, 0.3]))
    for rate_lag, thrust_lag, drag in [(0.045, 0.045, NO_DRAG), (0.02, 0.072, NO_DRAG), (0.06, 0.01, NO_DRAG),
                                       (0.02, 0.072, np.array([0.3, 0.33])), (0.045, 0.045, np.array([3.0, 0.2]))]:
        args = (np.array([1.0, 2.0, 3.0]), np.array([0.5, -0.4, 0.2]), R0, 0.03, 0.07 + rate_lag)
        pos, vel, R, _, _ = project(*args, 0.07, history, rate_lag, thrust_lag, 0.001, G, drag)
        ref_pos, ref_vel, ref_R = _reference(*args, history, rate_lag, thrust_lag, drag)
        np.testing.assert_allclose(R, ref_R, atol=1e-4)
        np.testing.assert_allclose(vel, ref_vel, atol=1e-4)
        np.testing.assert_allclose(pos, ref_pos, atol=1e-5)


@pytest.mark.parametrize("lag", [0.0, 0.02, 0.045, 0.077])
def test_hover_commands_project_to_rest_for_any_lag(lag):
    history = np.array([[t, 0.0, 0.0, 0.0, G] for t in np.arange(0.0, 0.2, 0.01)])
    pos, vel, R, _, _ = project(np.zeros(3), np.zeros(3), np.eye(3), 0.05, 0.25, 0.1, history, lag,
                                lag, 0.005, G, NO_DRAG)
    np.testing.assert_allclose(np.concatenate([pos, vel]), 0, atol=1e-12)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)
