import numpy as np
from hypothesis import given, strategies as st

from protocol.frames import (flip_vector, flu_to_frd, ned_to_zup, quat_ned_to_rot_zup, quat_to_rot,
                             rot_ned_to_zup, rot_to_quat, rot_zup_to_ned, zup_to_ned)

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


@given(st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=4), st.lists(floats, min_size=3, max_size=3))
def test_scalar_conversions_equal_the_matrix_ones(q, v):
    """The estimate's scalar shortcuts give the general conversions' results to the bit."""
    assert np.array_equal(flip_vector(v), ned_to_zup(v))
    if np.linalg.norm(q) > 0:
        assert np.array_equal(quat_ned_to_rot_zup(q), rot_ned_to_zup(quat_to_rot(q)))


def test_degenerate_quaternion_gives_a_non_finite_attitude():
    for q in ([0.0, 0.0, 0.0, 0.0], [float("nan"), 0.0, 0.0, 1.0], [float("inf"), 0.0, 0.0, 0.0]):
        assert np.isnan(quat_ned_to_rot_zup(q)).all()


def test_level_attitude_maps_body_z_down_in_ned():
    R_ned = rot_zup_to_ned(np.eye(3))
    assert np.allclose(R_ned @ np.array([0, 0, 1.0]), [0, 0, 1.0])  # FRD z (down) is NED down
    thrust_dir_ned = R_ned @ np.array([0, 0, -1.0])
    assert np.allclose(thrust_dir_ned, [0, 0, -1.0])
