import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from retarget import rotations as R

finite = st.floats(-1e3, 1e3, allow_nan=False)
quats = arrays(np.float64, (4,), elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 1e-3)
vecs = arrays(np.float64, (3,), elements=finite)


def _axis_matrix(axis: str, a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return {
        "X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


@given(quats, vecs)
def test_rotate_matches_matrix(q, v):
    q = R.quat_normalize(q)
    np.testing.assert_allclose(R.quat_rotate(q, v), R.quat_to_matrix(q) @ v, atol=1e-9 * (1 + np.abs(v).max()))


@given(quats)
def test_matrix_round_trip(q):
    q = R.quat_normalize(q)
    back = R.matrix_to_quat(R.quat_to_matrix(q))
    assert abs(abs(np.dot(back, q)) - 1) < 1e-12


@given(quats, quats, vecs)
def test_multiply_composes(a, b, v):
    a, b = R.quat_normalize(a), R.quat_normalize(b)
    np.testing.assert_allclose(
        R.quat_rotate(R.quat_multiply(a, b), v),
        R.quat_rotate(a, R.quat_rotate(b, v)),
        atol=1e-9 * (1 + np.abs(v).max()),
    )


def test_xyzw_layout():
    q = R.quat_from_axis_angle(np.array([0, 0, 1.0]), np.pi / 2)
    np.testing.assert_allclose(q, [0, 0, np.sqrt(0.5), np.sqrt(0.5)])
    np.testing.assert_allclose(R.quat_rotate(q, [1.0, 0, 0]), [0, 1, 0], atol=1e-15)


def test_euler_orders_are_intrinsic_products():
    angles = np.array([0.3, -0.7, 1.1])
    for order in ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]:
        m = _axis_matrix(order[0], angles[0]) @ _axis_matrix(order[1], angles[1]) @ _axis_matrix(order[2], angles[2])
        np.testing.assert_allclose(R.quat_to_matrix(R.euler_to_quat(angles, order)), m, atol=1e-12)


@given(vecs, vecs)
def test_between_maps_directions(u, v):
    if np.linalg.norm(u) < 1e-3 or np.linalg.norm(v) < 1e-3:
        return
    q = R.quat_between(u, v)
    np.testing.assert_allclose(R.quat_rotate(q, u / np.linalg.norm(u)), v / np.linalg.norm(v), atol=1e-9)


def test_between_nearly_antiparallel():
    """Within 1e-4 rad of a half turn the arc still lands on v (hypothesis once found 3e-5 off here)."""
    u = np.array([1.0, 0.0, 0.0])
    for v in ([-495.0, 0.015625, 0.015625], [-1.0, 1e-7, 0.0], [-1.0, 0.0, 3e-9]):
        v = np.array(v)
        np.testing.assert_allclose(R.quat_rotate(R.quat_between(u, v), u), v / np.linalg.norm(v), atol=1e-12)


def test_between_antiparallel():
    u = np.array([[1.0, 0, 0], [0, 1.0, 0], [0.3, 0.4, 0.5]])
    q = R.quat_between(u, -u)
    np.testing.assert_allclose(R.quat_rotate(q, u), -u, atol=1e-12)


@given(quats, vecs)
def test_swing_twist_recomposes(q, axis):
    if np.linalg.norm(axis) < 1e-3:
        return
    q = R.quat_normalize(q)
    axis = axis / np.linalg.norm(axis)
    swing, twist = R.swing_twist(q, axis)
    assert abs(abs(np.dot(R.quat_multiply(swing, twist), q)) - 1) < 1e-9
    np.testing.assert_allclose(np.cross(twist[:3], axis), 0, atol=1e-9)
    # the swing moves the axis the same way q does, with no turn about it
    np.testing.assert_allclose(R.quat_rotate(swing, axis), R.quat_rotate(q, axis), atol=1e-9)


@settings(max_examples=50)
@given(quats, quats, st.floats(0, 1))
def test_slerp_ends_and_angle(a, b, t):
    a, b = R.quat_normalize(a), R.quat_normalize(b)
    assert abs(abs(np.dot(R.quat_slerp(a, b, 0.0), a)) - 1) < 1e-9
    assert abs(abs(np.dot(R.quat_slerp(a, b, 1.0), b)) - 1) < 1e-9
    total = R.quat_angle_between(a, b)
    assert R.quat_angle_between(a, R.quat_slerp(a, b, t)) <= total + 1e-6


def test_continuous_removes_sign_flips():
    q = R.quat_from_axis_angle(np.array([0, 1.0, 0]), np.linspace(0, 3, 50))
    flipped = q * np.where(np.arange(50) % 3 == 0, -1, 1)[:, None]
    out = R.quat_continuous(flipped)
    assert np.all(np.sum(out[1:] * out[:-1], axis=-1) > 0)
    assert np.allclose(np.abs(np.sum(out * q, axis=-1)), 1)


def test_rotvec_round_trip():
    v = np.array([[0.1, 0.2, -0.3], [0, 0, 0], [3.0, 0, 0]])
    np.testing.assert_allclose(R.quat_to_rotvec(R.quat_from_rotvec(v)), v, atol=1e-12)


def test_yaw_between_is_the_signed_turn_about_up():
    from retarget.rotations import quat_from_rotvec, quat_rotate, yaw_between

    u = np.array([[1.0, 0.3, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    for angle in (0.4, -1.2, 3.0):
        v = quat_rotate(quat_from_rotvec(np.array([0.0, angle, 0.0])), u) + [0.0, 0.5, 0.0]
        assert np.allclose(yaw_between(u[:2], v[:2]), angle)
    assert yaw_between(u[2], u[0]) == 0.0  # a vertical direction has no yaw
