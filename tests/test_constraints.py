"""The compiled constraint interface: twist, hinge, swing-twist rectification, properties that hold for every
input, continuity, packing from a skeleton and the bone-axis convention."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from retarget.constraints import Cone, Hinge, Kusudama, Twist, pack_constraints, violation_deg
from retarget.constraints.compiled import (
    KIND_CONE,
    KIND_HINGE,
    KIND_KUSUDAMA,
    KIND_NONE,
    KIND_TWIST,
    PARAM_WIDTH,
    pack_cone,
    rectify,
    rectify_all,
    rectify_into,
    rectify_quat,
    violation,
)
from retarget.constraints.frames import bone_directions, joint_frames
from retarget.constraints.hinge import pack_hinge
from retarget.constraints.kusudama import pack_swing_twist
from retarget.constraints.layout import VERSION
from retarget.constraints.twist import twist_of
from retarget.errors import ConfigError
from retarget.rotations import (
    quat_between,
    quat_conjugate,
    quat_from_axis_angle,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_slerp,
)
from retarget.skeleton import Skeleton

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
X, Y, Z = np.eye(3)


def rot(axis, degrees):
    return quat_from_axis_angle(np.asarray(axis, float), np.radians(degrees))


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def angle_between(a, b):
    """Angle in radians between rotations, accurate near 0 (unlike an arccos of the dot product)."""
    d = quat_multiply(quat_conjugate(a), b)
    return 2.0 * np.arctan2(np.linalg.norm(d[..., :3], axis=-1), np.abs(d[..., 3]))


def twist_row(lo, hi, rest=IDENTITY, bone=Y):
    return pack_swing_twist(rest, bone, [], [], (lo, hi))


# --- twist -----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("lo", "hi", "angle", "expected"),
    [
        (-30, 60, 90, 60),
        (-30, 60, -100, -30),
        (-30, 60, 170, 60),  # 110 above max, 160 below min
        (-30, 60, -170, 60),  # 130 above max round the back, 140 below min
        (-30, 60, 10, 10),
        (100, 180, -170, 180),  # a range ending at 180: -170 is 10 past it
        (-180, -100, 170, -180),
        (-180, 180, 179, 179),
        (0, 180, -180, 180),  # a half turn is on the limit whichever sign it is written with
        (-180, 0, 180, -180),
    ],
)
def test_twist_goes_to_the_nearer_end_round_the_circle(lo, hi, angle, expected):
    row = twist_row(lo, hi)
    out = rectify(KIND_TWIST, row, rot(Y, angle))
    assert np.degrees(angle_between(out, rot(Y, expected))) < 1e-9
    assert np.array_equal(rectify(KIND_TWIST, row, out), out)


def test_twist_leaves_the_swing_alone():
    rng = np.random.default_rng(1)
    row = twist_row(-20, 35, rest=quat_normalize(rng.normal(size=4)), bone=unit([1, 2, 3]))
    r0, b = row[0:4], row[4:7]
    for _ in range(200):
        q = quat_normalize(rng.normal(size=4))
        out = rectify(KIND_TWIST, row, q)
        before = quat_rotate(quat_multiply(quat_conjugate(r0), q), b)
        after = quat_rotate(quat_multiply(quat_conjugate(r0), out), b)
        assert np.allclose(before, after, atol=1e-12)
        tw = np.degrees(twist_of(row, quat_multiply(quat_conjugate(r0), out), after))
        assert -20 - 1e-9 <= tw <= 35 + 1e-9
        # the plain swing-twist decomposition agrees, the reference axis being the bone axis
        swing = quat_between(b, after)
        plain = quat_multiply(quat_conjugate(swing), quat_multiply(quat_conjugate(r0), out))
        plain_deg = (np.degrees(2 * np.arctan2(plain[:3] @ b, plain[3])) + 180.0) % 360.0 - 180.0
        assert np.isclose(plain_deg, tw, atol=1e-6)


def test_twist_of_a_swung_bone_is_measured_from_the_reference_axis():
    # with the reference at the bone axis, a pure swing has no twist, whatever its size
    row = twist_row(-10, 10)
    for deg in (30, 90, 150):
        q = rot(X, deg)
        assert violation(KIND_TWIST, row, q) == 0.0
    # twisting that swung bone by 40 about its own axis is 30 too far
    q = quat_multiply(rot(quat_rotate(rot(X, 90), Y), 40), rot(X, 90))
    assert np.isclose(np.degrees(violation(KIND_TWIST, row, q)), 30.0)


# --- hinge -----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("lo", "hi"), [(-10, 150), (100, 180), (-180, -120), (-170, 170), (30, 60)])
def test_hinge_gives_the_nearest_allowed_rotation(lo, hi):
    rng = np.random.default_rng(abs(lo) + hi)
    axis = unit(rng.normal(size=3))
    row = pack_hinge(IDENTITY, Y, axis, np.radians(lo), np.radians(hi))
    allowed = rot(axis, np.linspace(lo, hi, 20001)[:, None] * np.ones(3))
    for _ in range(100):
        q = quat_normalize(rng.normal(size=4))
        out = rectify(KIND_HINGE, row, q)
        best = np.min(angle_between(q[None], allowed))
        assert angle_between(q, out) <= best + 1e-9
        assert np.isclose(violation(KIND_HINGE, row, q), angle_between(q, out), atol=1e-12)
        assert violation(KIND_HINGE, row, out) < 1e-9


def test_hinge_wraps_to_the_nearer_end():
    row = pack_hinge(IDENTITY, Y, X, np.radians(100), np.radians(180))
    out = rectify(KIND_HINGE, row, rot(X, -170))
    assert np.degrees(angle_between(out, rot(X, 180))) < 1e-9
    out = rectify(KIND_HINGE, row, rot(X, 20))
    assert np.degrees(angle_between(out, rot(X, 100))) < 1e-9
    # the swing off the axis goes, the angle stays
    q = quat_multiply(rot(Z, 15), rot(X, 120))
    assert np.degrees(angle_between(rectify(KIND_HINGE, row, q), rot(X, 120))) < 1e-6


# --- properties of every kind ----------------------------------------------------------------------------------

unit_quats = (
    st.lists(st.floats(-1, 1), min_size=4, max_size=4)
    .map(np.array)
    .filter(lambda v: np.linalg.norm(v) > 0.1)
    .map(quat_normalize)
)
unit_vectors = (
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).map(np.array).filter(lambda v: np.linalg.norm(v) > 0.1).map(unit)
)
angles = st.floats(-180, 180)


@st.composite
def constraint_rows(draw):
    kind = draw(st.sampled_from([KIND_CONE, KIND_KUSUDAMA, KIND_TWIST, KIND_HINGE]))
    rest, bone = draw(unit_quats), draw(unit_vectors)
    a, b = sorted([draw(angles), draw(angles)])
    assume(b - a > 1.0)
    if kind == KIND_HINGE:
        return kind, pack_hinge(rest, bone, draw(unit_vectors), np.radians(a), np.radians(b))
    twist = None if draw(st.booleans()) else (a, b)
    if kind == KIND_TWIST:
        return kind, pack_swing_twist(rest, bone, [], [], (a, b))
    n = 1 if kind == KIND_CONE else draw(st.integers(2, 4))
    dirs = [draw(unit_vectors) for _ in range(n)]
    radii = [np.radians(draw(st.floats(1.0, 85.0))) for _ in range(n)]
    try:
        return kind, pack_swing_twist(rest, bone, dirs, radii, twist)
    except ValueError:
        assume(False)


@settings(deadline=None, max_examples=300)
@given(constraint_rows(), unit_quats)
def test_rectify_gives_an_allowed_unit_quaternion_and_is_idempotent(kind_row, q):
    kind, row = kind_row
    out = rectify(kind, row, q)
    assert abs(np.linalg.norm(out) - 1.0) < 1e-12
    assert np.dot(out, q) >= 0.0
    assert violation(kind, row, out) < 1e-9
    again = rectify(kind, row, out)
    assert angle_between(again, out) < 1e-9
    assert np.isclose(violation(kind, row, q), angle_between(q, out), atol=1e-9)


@settings(deadline=None, max_examples=300)
@given(constraint_rows(), unit_quats)
def test_an_allowed_rotation_comes_back_unchanged(kind_row, q):
    kind, row = kind_row
    inside = rectify(kind, row, q)
    assert np.array_equal(rectify(kind, row, inside), inside) or violation(kind, row, inside) == 0.0
    if violation(kind, row, q) == 0.0:
        assert np.array_equal(rectify(kind, row, q), q)


def test_free_joints_and_in_place_rectify():
    q = quat_normalize(np.array([0.3, -0.2, 0.1, 0.9]))
    assert np.array_equal(rectify(KIND_NONE, np.zeros(PARAM_WIDTH), q), q)
    assert violation(KIND_NONE, np.zeros(PARAM_WIDTH), q) == 0.0
    row = pack_cone(IDENTITY, Y, Y, np.radians(20))
    buf = rot(X, 50)
    assert rectify_into(KIND_CONE, row, buf, buf)
    assert np.degrees(angle_between(buf, rot(X, 20))) < 1e-9
    assert not rectify_into(KIND_CONE, row, buf, buf)


def test_violation_in_degrees_for_one_joint_and_for_clips():
    row = pack_cone(IDENTITY, Y, Y, np.radians(20))
    assert np.isclose(violation_deg(KIND_CONE, row, rot(X, 50)), 30.0)
    kinds = np.array([KIND_CONE, KIND_NONE])
    params = np.stack([row, np.zeros(PARAM_WIDTH)])
    clip = np.broadcast_to(rot(X, 50), (5, 2, 4))
    v = violation_deg(kinds, params, clip)
    assert v.shape == (5, 2) and np.allclose(v[:, 0], 30.0) and np.all(v[:, 1] == 0.0)
    fixed = rectify_all(kinds, params, clip)
    assert fixed.shape == clip.shape and np.all(violation_deg(kinds, params, fixed) < 1e-9)


# --- continuity --------------------------------------------------------------------------------------------


def _path(rng, steps=1500):
    """A smooth path of rotations: a slowly turning axis and a swinging angle, about 0.2 degrees per step."""
    t = np.linspace(0.0, 1.0, steps)[:, None]
    keys = quat_normalize(rng.normal(size=(4, 4)))
    seg = np.minimum((t[:, 0] * 3).astype(int), 2)
    local = (t[:, 0] * 3 - seg)[:, None]
    out = quat_slerp(keys[seg], keys[seg + 1], local[:, 0])
    return out


@pytest.mark.parametrize("which", ["kusudama", "hinge", "cone with twist"])
def test_a_goal_moved_smoothly_moves_the_rectified_rotation_smoothly(which):
    rng = np.random.default_rng(11)
    if which == "kusudama":
        # two cones and the band between them: a boundary without corners (chains that bend or narrow in the
        # middle have concave corners, where the nearest allowed direction does jump; see test_presets)
        row = pack_swing_twist(IDENTITY, Y, [unit([0, 1, 0]), unit([1, 0.3, 0.4])], np.radians([35, 20]), (-50, 50))
        kind = KIND_KUSUDAMA
    elif which == "hinge":
        row, kind = pack_hinge(IDENTITY, Y, X, np.radians(-10), np.radians(150)), KIND_HINGE
    else:
        row, kind = pack_cone(IDENTITY, Y, unit([0.2, 1, 0]), np.radians(40), (-60, 45)), KIND_CONE
    checked = 0
    for _ in range(20):
        goals = _path(rng)
        out = np.array([rectify(kind, row, q) for q in goals])
        step_in = angle_between(goals[1:], goals[:-1])
        step_out = angle_between(out[1:], out[:-1])
        # keep away from where the nearest allowed rotation is not unique: the far side of the swing, and the
        # middle of the gap of a twist or hinge range
        r = goals
        far = _far(kind, row, r)
        ok = ~(far[1:] | far[:-1])
        assert np.all(step_out[ok] <= 4.0 * step_in[ok] + 1e-9), np.degrees(np.max(step_out[ok]))
        checked += np.count_nonzero(ok & (step_out > 0))
    assert checked > 2000


def _far(kind, row, q):
    """Rotations within reach of a place where rectification may legitimately jump."""
    out = np.array([rectify(kind, row, x) for x in q])
    moved = angle_between(q, out)
    if kind == KIND_HINGE:
        # the gap of [-10, 150] is centred on -110; the swing off the axis must stay below 90
        return moved > np.radians(70)
    return moved > np.radians(35)


# --- packing from a skeleton ---------------------------------------------------------------------------------


def arm(rest_rotations=None):
    """shoulder -> elbow -> wrist -> tip along +X, with a zero-length joint before the tip."""
    names = ["root", "shoulder", "elbow", "wrist", "knuckle", "tip"]
    parents = [-1, 0, 1, 2, 3, 4]
    offsets = [[0, 1, 0], [0.2, 0, 0], [0.3, 0, 0], [0.25, 0, 0], [0, 0, 0], [0.1, 0, 0]]
    return Skeleton.from_offsets(names, parents, np.array(offsets, float), rest_rotations)


def test_bone_directions_skip_zero_length_joints_and_fill_leaves():
    dirs = bone_directions(arm())
    assert np.allclose(dirs, [[1, 0, 0]] * 6)
    frames = joint_frames(arm())
    assert np.allclose([f.bone_axis for f in frames], [[1, 0, 0]] * 6)


def test_limits_mean_the_same_whatever_the_bone_axis_convention():
    """The same world-space limits on two skeletons with the same rest positions but different rest
    rotations judge the same physical poses alike."""
    rng = np.random.default_rng(4)
    plain = arm()
    local_rest = quat_normalize(rng.normal(size=(6, 4)))
    # rest rotations that differ, with offsets changed so the joints stay where they were
    world = np.zeros((6, 4))
    pos = plain.rest_positions()
    offsets = np.zeros((6, 3))
    for j in range(6):
        p = plain.parents[j]
        world[j] = local_rest[j] if p < 0 else quat_multiply(world[p], local_rest[j])
        offsets[j] = pos[j] if p < 0 else quat_rotate(quat_conjugate(world[p]), pos[j] - pos[p])
    other = Skeleton(plain.joint_paths, plain.parents, offsets, local_rest)
    assert np.allclose(other.rest_positions(), pos)
    limits = {
        1: Kusudama((Cone((1, 0, 0), 30), Cone((0, 0, 1), 20)), twist=(-40, 40)),
        2: Hinge((0, 1, 0), 0, 120),
        3: Twist(-30, 30),
    }
    k1, p1 = pack_constraints(plain, limits)
    k2, p2 = pack_constraints(other, limits)
    assert np.array_equal(k1, k2)
    f1, f2 = joint_frames(plain), joint_frames(other)
    for _ in range(300):
        # a random physical turn of each joint relative to its parent, seen in the world at rest
        turn = quat_normalize(rng.normal(size=(6, 4)))
        q1 = [quat_multiply(f.rest_rotation, quat_multiply(quat_conjugate(f.world_rotation),
              quat_multiply(turn[j], f.world_rotation))) for j, f in enumerate(f1)]  # fmt: skip
        q2 = [quat_multiply(f.rest_rotation, quat_multiply(quat_conjugate(f.world_rotation),
              quat_multiply(turn[j], f.world_rotation))) for j, f in enumerate(f2)]  # fmt: skip
        assert np.allclose(violation_deg(k1, p1, np.array(q1)), violation_deg(k2, p2, np.array(q2)), atol=1e-6)


def test_world_directions_are_read_at_rest():
    skel = arm(quat_normalize(np.tile([0.0, 0.0, 0.0, 1.0], (6, 1))))
    kinds, params = pack_constraints(skel, {"elbow": Kusudama((Cone((1, 0, 0), 10),))})
    assert kinds[2] == KIND_CONE
    assert violation_deg(kinds[2], params[2], IDENTITY) == 0.0
    assert np.isclose(violation_deg(kinds[2], params[2], rot(Z, 40)), 30.0)


def test_pack_constraints_checks_joints():
    with pytest.raises(IndexError):
        pack_constraints(arm(), {9: Twist(-10, 10)})
    with pytest.raises(ConfigError, match="constraints.elbow"):
        pack_constraints(arm(), {2: Kusudama((Cone((1, 0, 0), 10),), (-5, 5), twist_axis=(-1, 0, 0))})


def test_the_tuple_form_matches_and_rows_of_another_layout_are_refused():
    row = pack_cone(IDENTITY, Y, Y, np.radians(20), (-10, 10))
    q = quat_multiply(rot(Y, 30), rot(X, 50))
    out, changed = rectify_quat(KIND_CONE, row, tuple(q))
    assert changed and np.allclose(out, rectify(KIND_CONE, row, q))
    assert rectify_quat(KIND_CONE, row, out) == (out, False)
    stale = row.copy()
    stale[VERSION] = 1.0
    with pytest.raises(ValueError, match="another layout"):
        rectify(KIND_CONE, stale, q)
