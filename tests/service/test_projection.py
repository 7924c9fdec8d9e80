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


def _reference(pos, vel, R, start, end, history, lag, dt=1e-5):
    """An independent integration: at time u the command sent last at or before u - lag acts."""
    pos, vel, R = pos.copy(), vel.copy(), R.copy()
    for u in np.arange(start, end, dt):
        sent = history[history[:, 0] <= u + dt / 2 - lag]
        if len(sent):
            w, thrust = sent[-1, 1:4], sent[-1, 4]
            acc = R[:, 2] * thrust - np.array([0, 0, G])
            pos, vel = pos + vel * dt + 0.5 * acc * dt * dt, vel + acc * dt
            R = R @ expm(_skew(w) * dt)
    return pos, vel, R


def test_each_command_acts_from_its_send_time_plus_the_lag_until_the_next():
    """Yaw at 1 rad/s sent at 0.00, then 1 m/s^2 above hover sent at 0.10, lag 50 ms, projected
    over [0.10, 0.30]: the yaw acts for 50 ms (0.10-0.15), the climb for 150 ms (0.15-0.30)."""
    history = np.array([[0.0, 0.0, 0.0, 1.0, G], [0.1, 0.0, 0.0, 0.0, G + 1.0]])
    pos, vel, R = project(np.zeros(3), np.zeros(3), np.eye(3), 0.1, 0.3, history, 0.05, 0.005, G)
    np.testing.assert_allclose(pos, [0, 0, 0.5 * 0.15 ** 2], atol=1e-12)
    np.testing.assert_allclose(vel, [0, 0, 0.15], atol=1e-12)
    np.testing.assert_allclose(R, expm(_skew([0, 0, 0.05])), atol=1e-12)


def test_no_command_acts_twice_and_none_is_skipped():
    """Two commands sent before the estimate's time, one after and one sent 'now': integrating
    over [start, end] must use exactly the pieces an independent integration uses."""
    history = np.array([[0.00, 0.8, 0.0, 0.0, G + 2.0],
                        [0.02, 0.0, -1.2, 0.3, G - 1.0],
                        [0.04, 1.5, 0.5, 0.0, G + 4.0],
                        [0.07, -2.0, 0.0, 0.0, G]])
    R0 = expm(_skew([0.1, -0.2, 0.3]))
    args = (np.array([1.0, 2.0, 3.0]), np.array([0.5, -0.4, 0.2]), R0, 0.03, 0.07 + 0.045, history, 0.045)
    pos, vel, R = project(*args[:6], args[6], 0.001, G)
    ref_pos, ref_vel, ref_R = _reference(*args)
    np.testing.assert_allclose(R, ref_R, atol=1e-4)
    np.testing.assert_allclose(vel, ref_vel, atol=1e-4)
    np.testing.assert_allclose(pos, ref_pos, atol=1e-5)


@pytest.mark.parametrize("lag", [0.0, 0.02, 0.045, 0.077])
def test_hover_commands_project_to_rest_for_any_lag(lag):
    history = np.array([[t, 0.0, 0.0, 0.0, G] for t in np.arange(0.0, 0.2, 0.01)])
    pos, vel, R = project(np.zeros(3), np.zeros(3), np.eye(3), 0.05, 0.25, history, lag, 0.005, G)
    np.testing.assert_allclose(np.concatenate([pos, vel]), 0, atol=1e-12)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)
