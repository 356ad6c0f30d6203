"""Weighted QCP against numpy's eigh of the same key matrix, weighted Kabsch (SVD), and exact rotations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from retarget.rotations import quat_between, quat_from_rotvec, quat_multiply, quat_rotate, quat_to_matrix
from retarget.solver.qcp import key_matrix, qcp_rotation, qcp_superpose, rotation_eigh


def quat_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between the rotations of unit quaternions, insensitive to sign (about half the angle)."""
    return float(min(np.abs(a - b).max(), np.abs(a + b).max()))


def kabsch(moved: np.ndarray, target: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted Kabsch by SVD: the rotation matrix minimising sum w |R u - v|^2."""
    m = np.einsum("i,ia,ib->ab", weights, moved, target)
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


def gram(moved: np.ndarray, target: np.ndarray, weights: np.ndarray) -> tuple[float, float]:
    """Relative gap between the two largest eigenvalues of the key matrix, and its scale."""
    ev = np.linalg.eigvalsh(key_matrix(moved, target, weights))
    scale = max(np.abs(ev).max(), 1e-300)
    return (ev[-1] - ev[-2]) / scale, scale


def fit(q: np.ndarray, moved: np.ndarray, target: np.ndarray, weights: np.ndarray) -> float:
    """tr(R M), the quantity the rotation maximises."""
    return float(np.einsum("i,ia,ia->", weights, quat_rotate(q, moved), target))


@st.composite
def point_sets(draw):
    """Weighted point sets: a random rotation of random points plus noise, at scales from 1e-3 to 1e3."""
    n = draw(st.integers(2, 12))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    scale = 10.0 ** draw(st.floats(-3, 3))
    moved = rng.normal(size=(n, 3)) * scale
    q = quat_from_rotvec(rng.normal(size=3) * draw(st.floats(0, 3)))
    noise = draw(st.sampled_from([0.0, 1e-6, 0.01, 0.3, 1.0]))
    target = quat_rotate(q, moved) + rng.normal(size=(n, 3)) * noise * scale
    weights = rng.uniform(0.0, 10.0, n) * (rng.uniform(size=n) > 0.15)
    if not weights.any():
        weights[0] = 1.0
    return moved, target, weights


@settings(max_examples=400, deadline=None)
@given(point_sets())
def test_matches_eigh_and_kabsch(data):
    moved, target, weights = data
    q = qcp_rotation(moved, target, weights)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-12 and q[3] >= 0
    reference = rotation_eigh(moved, target, weights)
    gap, scale = gram(moved, target, weights)
    # never a worse fit than eigh's, whatever the conditioning
    assert fit(q, moved, target, weights) >= fit(reference, moved, target, weights) - 1e-12 * scale
    if gap > 1e-5:  # the rotation is well defined: it must be the same one
        assert quat_distance(q, reference) < 1e-9
        assert np.abs(quat_to_matrix(q) - kabsch(moved, target, weights)).max() < 1e-9


def test_thousands_of_random_sets_match_eigh():
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(3000):
        n = rng.integers(2, 15)
        moved = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-2, 2)
        target = quat_rotate(quat_from_rotvec(rng.normal(size=3) * 2), moved)
        target += rng.normal(size=(n, 3)) * rng.uniform(0, 0.5) * np.abs(moved).mean()
        weights = rng.exponential(size=n)
        if gram(moved, target, weights)[0] > 1e-5:
            worst = max(worst, quat_distance(qcp_rotation(moved, target, weights),
                                             rotation_eigh(moved, target, weights)))  # fmt: skip
    assert worst < 1e-9


@pytest.mark.parametrize("scale", [1e-6, 1e-3, 1.0, 1e3, 1e6])
def test_exact_rotation_recovered_at_any_scale(scale):
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = quat_from_rotvec(rng.normal(size=3) * 1.5)
        moved = rng.normal(size=(6, 3)) * scale
        got = qcp_rotation(moved, quat_rotate(q, moved), rng.uniform(0.1, 2.0, 6))
        assert quat_distance(got, q if q[3] >= 0 else -q) < 1e-11


def test_superpose_recovers_a_rigid_motion():
    rng = np.random.default_rng(4)
    q = quat_from_rotvec(np.array([0.4, -1.2, 2.0]))
    t = np.array([0.3, -2.0, 5.0])
    moved = rng.normal(size=(7, 3)) + 3.0
    rot, trans = qcp_superpose(moved, quat_rotate(q, moved) + t, rng.uniform(0.5, 2, 7))
    assert quat_distance(rot, q) < 1e-12
    assert np.allclose(trans, t, atol=1e-12)


def test_one_pair_is_the_shortest_arc():
    rng = np.random.default_rng(5)
    for _ in range(100):
        u, v = rng.normal(size=(2, 3))
        q = qcp_rotation(u[None], v[None], np.array([2.5]))
        assert quat_distance(q, quat_between(u, v)) < 1e-12
    # only one pair carries weight: the others are ignored
    u, v = rng.normal(size=(2, 4, 3))
    q = qcp_rotation(u, v, np.array([0.0, 0.0, 1.0, 0.0]))
    assert quat_distance(q, quat_between(u[2], v[2])) < 1e-12


def test_antiparallel_pair_turns_half_a_turn():
    u = np.array([[0.3, -0.2, 0.9]])
    q = qcp_rotation(u, -2.0 * u, np.ones(1))
    assert np.allclose(quat_rotate(q, u[0]) / np.linalg.norm(u), -u[0] / np.linalg.norm(u), atol=1e-12)
    assert abs(q[3]) < 1e-12


def test_collinear_points_take_the_smallest_rotation():
    # every rotation that maps the line onto the line is optimal: the one chosen is the shortest arc
    d, e = np.array([1.0, 2.0, -0.5]), np.array([-0.3, 0.2, 1.0])
    moved = np.outer([1.0, 2.0, -1.5, 0.5], d)
    target = np.outer([1.0, 2.0, -1.5, 0.5], e)
    q = qcp_rotation(moved, target, np.array([1.0, 0.5, 2.0, 1.0]))
    assert quat_distance(q, quat_between(d, e)) < 1e-9
    # and the antiparallel collinear case still maps the line onto its reverse
    q = qcp_rotation(moved, -moved, np.ones(4))
    assert np.allclose(quat_rotate(q, d), -d, atol=1e-9)


def test_reflected_set_is_fit_optimally():
    # the mirror image of a symmetric set: the top eigenvalue is threefold, any of its rotations is optimal
    moved = np.eye(3)
    target = np.diag([1.0, 1.0, -1.0])
    w = np.ones(3)
    q = qcp_rotation(moved, target, w)
    assert fit(q, moved, target, w) == pytest.approx(fit(rotation_eigh(moved, target, w), moved, target, w))
    assert quat_distance(q, np.array([0.0, 0.0, 0.0, 1.0])) < 1e-9  # the smallest of them: no rotation


@pytest.mark.parametrize(
    "moved, target, weights",
    [
        (np.zeros((4, 3)), np.ones((4, 3)), np.ones(4)),  # coincident moved points
        (np.ones((3, 3)), np.ones((3, 3)) * 2.0, np.zeros(3)),  # zero weights
        (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)),  # empty
        (np.array([[np.nan, 0, 0], [0, 1, 0]]), np.eye(3)[:2], np.ones(2)),  # NaN point
        (np.eye(3), np.eye(3)[::-1].copy(), np.array([1.0, np.inf, 1.0])),  # infinite weight
        (np.eye(3), np.eye(3), -np.ones(3)),  # negative weights count as zero
    ],
)
def test_unusable_input_gives_identity(moved, target, weights):
    assert np.array_equal(qcp_rotation(moved, target, weights), [0.0, 0.0, 0.0, 1.0])


def test_composition_convention():
    # the result rotates moved points onto the targets: q (u) = v, and it composes like rotations.py
    a = quat_from_rotvec(np.array([0.0, 0.0, np.pi / 2]))
    b = quat_from_rotvec(np.array([np.pi / 2, 0.0, 0.0]))
    u = np.eye(3)
    q = qcp_rotation(u, quat_rotate(quat_multiply(b, a), u), np.ones(3))
    assert quat_distance(q, quat_multiply(b, a)) < 1e-12
