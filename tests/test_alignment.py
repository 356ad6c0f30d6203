"""Rest alignment: heading, reference pose and scale between skeletons of other proportions and bone axes."""

import numpy as np
import pytest

from retarget.alignment import align_rest, best_heading, leg_length
from retarget.rotations import quat_from_axis_angle, quat_multiply, quat_normalize, quat_rotate
from retarget.skeleton import Z_UP_TO_Y_UP, Skeleton

NAMES = ["hips", "spine", "head", "l_thigh", "l_shin", "l_foot", "r_thigh", "r_shin", "r_foot",
         "l_arm", "l_forearm", "l_hand", "r_arm", "r_forearm", "r_hand"]  # fmt: skip
PARENTS = [-1, 0, 1, 0, 3, 4, 0, 6, 7, 1, 9, 10, 1, 12, 13]


def t_pose(leg=0.45, arm=0.3) -> Skeleton:
    """Facing +Z, Y up, arms along +-X, identity rest rotations."""
    off = [[0, 2 * leg + 0.05, 0], [0, 0.4, 0], [0, 0.25, 0],
           [0.1, -0.05, 0], [0, -leg, 0], [0, -leg, 0], [-0.1, -0.05, 0], [0, -leg, 0], [0, -leg, 0],
           [0.15, 0.3, 0], [arm, 0, 0], [arm, 0, 0], [-0.15, 0.3, 0], [-arm, 0, 0], [-arm, 0, 0]]  # fmt: skip
    return Skeleton.from_offsets(NAMES, PARENTS, np.array(off, float))


def a_pose_other_axes(leg=0.38, arm=0.36, facing_deg=90.0) -> Skeleton:
    """Arms 45 degrees down, facing turned about Y, random bone axes, Z-up file frame."""
    base = t_pose(leg, arm)
    pos = base.rest_positions()
    # arms down 45 degrees about the forward axis
    for side, (a, b, c) in ((1, (9, 10, 11)), (-1, (12, 13, 14))):
        q = quat_from_axis_angle(np.array([0, 0, 1.0]), -side * np.pi / 4)
        for j in (b, c):
            pos[j] = pos[a] + quat_rotate(q, pos[j] - pos[a])
    yaw = quat_from_axis_angle(np.array([0, 1.0, 0]), np.radians(facing_deg))
    pos = quat_rotate(yaw, pos)
    # arbitrary local frames: rest rotations random, translations expressed in them
    rng = np.random.default_rng(0)
    world_rot = quat_normalize(rng.normal(size=(len(NAMES), 4)))
    local_t = np.zeros_like(pos)
    local_r = np.zeros((len(NAMES), 4))
    to_skel = np.linalg.inv(Z_UP_TO_Y_UP)[:3, :3]
    pos_s = pos @ to_skel.T
    from retarget.rotations import matrix_to_quat, quat_conjugate

    wr = quat_multiply(matrix_to_quat(to_skel), world_rot)
    for j, p in enumerate(PARENTS):
        if p < 0:
            local_t[j], local_r[j] = pos_s[j], wr[j]
        else:
            inv = quat_conjugate(wr[p])
            local_t[j] = quat_rotate(inv, pos_s[j] - pos_s[p])
            local_r[j] = quat_multiply(inv, wr[j])
    return Skeleton(base.joint_paths, base.parents, local_t, local_r, Z_UP_TO_Y_UP, 0.01, "Z")


PAIRS = [(j, j) for j in range(len(NAMES))]


def test_best_heading_recovers_a_turn():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(10, 3))
    q = quat_from_axis_angle(np.array([0, 1.0, 0]), 1.1)
    assert best_heading(pts, quat_rotate(q, pts)) == pytest.approx(1.1)


def test_reference_pose_points_bones_like_the_source():
    src, tgt = t_pose(), a_pose_other_axes()
    a = align_rest(src, tgt, PAIRS, (0, 0))
    assert a.heading_deg == pytest.approx(90.0, abs=1e-6)
    ref = tgt.forward_kinematics(tgt.rest_translations, a.reference_rotations)[:, :3, 3]
    s = quat_rotate(a.heading, src.rest_positions())
    for j, p in enumerate(PARENTS):
        if p < 0:
            continue
        u, v = ref[j] - ref[p], s[j] - s[p]
        if np.linalg.norm(u) > 1e-6:
            cos = np.dot(u, v) / np.linalg.norm(u) / np.linalg.norm(v)
            assert cos > np.cos(np.radians(0.5)), NAMES[j]
    # the arms went from A-pose to T-pose
    assert ref[11, 1] == pytest.approx(ref[9, 1], abs=1e-6)
    # lengths are untouched
    np.testing.assert_allclose(np.linalg.norm(ref[10] - ref[9]), 0.36)


def test_scale_is_leg_length_ratio():
    src, tgt = t_pose(leg=0.45), a_pose_other_axes(leg=0.38)
    a = align_rest(src, tgt, PAIRS, (0, 0))
    assert a.source_leg_length == pytest.approx(leg_length(src, 0)) == pytest.approx(0.95)
    assert a.scale == pytest.approx(0.81 / 0.95)
    assert align_rest(src, tgt, PAIRS, (0, 0), scale=2.0).scale == 2.0


def _offsets(skeleton: Skeleton, changes: dict[str, tuple[float, float, float]], yaw_deg: float = 0.0) -> Skeleton:
    """``skeleton`` (identity rest rotations) with some joints' offsets replaced, then turned ``yaw_deg`` about +Y."""
    off = skeleton.rest_translations.copy()
    for name, o in changes.items():
        off[NAMES.index(name)] = o
    off = quat_rotate(quat_from_axis_angle(np.array([0, 1.0, 0]), np.radians(yaw_deg)), off)
    return Skeleton.from_offsets(NAMES, PARENTS, off)


def test_the_heading_is_the_trunks_facing_whatever_the_knees_and_arms_do():
    """The facing comes from the hip joints' left-right axis and the spine's up: a source whose rest bends its
    knees unevenly (one forward, one out) and holds an arm forward faces as a straight T-pose does, so onto one
    turned 30 degrees the heading is 30 degrees, to rounding; the legs' points alone would turn it."""
    bent = _offsets(t_pose(), {"l_shin": (0, -0.43, 0.12), "l_foot": (0, -0.43, -0.12), "r_shin": (-0.08, -0.44, 0),
                               "r_foot": (0.02, -0.44, -0.03), "l_forearm": (0.05, 0, 0.29)})  # fmt: skip
    straight = _offsets(t_pose(), {}, 30.0)
    for src, tgt, deg in ((bent, straight, 30.0), (straight, bent, -30.0)):
        assert align_rest(src, tgt, PAIRS, (0, 0)).heading_deg == pytest.approx(deg, abs=1e-9)
    legs = [0, 1, 2, 3, 4, 5, 6, 7, 8]
    s, t = (x.rest_positions()[legs] - x.rest_positions()[0] for x in (bent, straight))
    fitted = np.degrees(best_heading(s, t))
    assert abs(fitted - 30.0) > 0.5  # what fitting the trunk's and legs' points gave
