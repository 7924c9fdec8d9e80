import numpy as np
from hypothesis import given, strategies as st

from protocol.frames import (flu_to_frd, ned_to_zup, quat_to_rot, rot_ned_to_zup, rot_to_quat,
                             rot_zup_to_ned, zup_to_ned)

floats = st.floats(-100, 100)


def test_ned_is_north_west_up():
    assert np.allclose(ned_to_zup([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    assert np.allclose(flu_to_frd([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3])


@given(st.lists(floats, min_size=3, max_size=3))
def test_vector_round_trip(v):
    assert np.allclose(zup_to_ned(ned_to_zup(v)), v)


@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1))
def test_quaternion_round_trip(q):
    q = np.array(q) / np.linalg.norm(q)
    q = q if q[0] >= 0 else -q
    R = quat_to_rot(q)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    back = rot_to_quat(R)
    assert np.allclose(back, q, atol=1e-9) or np.allclose(back, -q, atol=1e-9)
    assert np.allclose(rot_ned_to_zup(rot_zup_to_ned(R)), R)


def test_level_attitude_maps_body_z_down_in_ned():
    R_ned = rot_zup_to_ned(np.eye(3))
    assert np.allclose(R_ned @ np.array([0, 0, 1.0]), [0, 0, 1.0])  # FRD z (down) is NED down
    thrust_dir_ned = R_ned @ np.array([0, 0, -1.0])
    assert np.allclose(thrust_dir_ned, [0, 0, -1.0])
