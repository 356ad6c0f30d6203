"""Twist joints take their share of the limb's twist (no candy-wrapper forearms)."""

import numpy as np
import pytest
from conftest import SAMPLE_DATA

import retarget
from retarget.io import load
from retarget.rotations import quat_from_axis_angle, quat_identity, quat_multiply, quat_rotate, swing_twist
from retarget.skeleton import Skeleton
from retarget.twist_joints import find_twist_joints, spread_twist


def _arm() -> Skeleton:
    names = ["upperarm", "lowerarm", "hand", "lowerarm_twist_01", "upperarm_twist_01"]
    parents = [-1, 0, 1, 1, 0]
    offsets = np.array([[0, 0, 0], [0.3, 0, 0], [0.25, 0, 0], [0.125, 0, 0], [0.1, 0, 0]])
    return Skeleton.from_offsets(names, parents, offsets)


def test_twist_joints_are_found_by_structure_whatever_their_names():
    """glTF-style numbered names: the leaves on the forearm and upper arm bones are the same twist joints."""
    skel = _arm()
    opaque = Skeleton.from_offsets([f"arm_joint_L_{k}" for k in range(5)], list(skel.parents), skel.rest_translations)
    a = [(t.joint, t.driver, t.fraction) for t in find_twist_joints(skel, {0, 1, 2})]
    b = [(t.joint, t.driver, t.fraction) for t in find_twist_joints(opaque, {0, 1, 2})]
    assert a == b and len(a) == 2
    # a leaf off the bone (a prop, a finger) is no twist joint
    off = Skeleton.from_offsets(["a", "b", "c", "d"], [-1, 0, 1, 1], np.array([[0, 0, 0], [0.3, 0, 0], [0.25, 0, 0],
                                                                              [0.1, 0.05, 0]]))  # fmt: skip
    assert find_twist_joints(off, {0, 1, 2}) == []


def _twist_angle(q, axis):
    _, t = swing_twist(q, axis)
    return 2 * np.arctan2(np.sum(t[..., :3] * axis, axis=-1), t[..., 3])


def test_finds_twist_joints_and_their_share():
    skel = _arm()
    found = {t.joint: t for t in find_twist_joints(skel, {0, 1, 2})}
    assert set(found) == {3, 4}
    assert found[3].driver == 2 and found[3].fraction == pytest.approx(0.5)
    assert found[4].driver == 1 and found[4].fraction == pytest.approx(1 / 3)


def test_a_turning_wrist_turns_the_forearm_twist_joint_half_as_much():
    skel = _arm()
    angles = np.radians(np.linspace(-120, 120, 9))
    rot = quat_identity((9, 5))
    # the hand twists about the forearm (+X) and also bends a little (swing), which must not leak into twist
    rot[:, 2] = quat_multiply(
        quat_from_axis_angle(np.array([0, 0, 1.0]), 0.3), quat_from_axis_angle(np.array([1.0, 0, 0]), angles)
    )
    out = spread_twist(skel, rot, find_twist_joints(skel, {0, 1, 2}))
    np.testing.assert_allclose(out[:, 2], rot[:, 2])  # the driven joints are untouched
    hand_twist = _twist_angle(rot[:, 2], np.array([1.0, 0, 0]))
    np.testing.assert_allclose(_twist_angle(out[:, 3], np.array([1.0, 0, 0])), 0.5 * hand_twist, atol=1e-9)
    # the twist joint only twists: its bone axis does not move
    np.testing.assert_allclose(quat_rotate(out[:, 3], np.array([1.0, 0, 0])), np.tile([1.0, 0, 0], (9, 1)), atol=1e-9)


def test_pipeline_drives_twist_joints_of_a_target():
    """The sample character with Unreal-style forearm twist joints added: they follow the hands."""
    character = load(SAMPLE_DATA / "target_character.usda").skeleton
    paths, parents = list(character.joint_paths), list(character.parents)
    trans, rots = list(character.rest_translations), list(character.rest_rotations)
    for side in ("l", "r"):
        fore, hand = character.index(f"lowerarm_{side}"), character.index(f"hand_{side}")
        paths.append(f"{character.joint_paths[fore]}/lowerarm_twist_01_{side}")
        parents.append(fore)
        trans.append(0.5 * character.rest_translations[hand])
        rots.append(np.array([0, 0, 0, 1.0]))
    target = Skeleton(tuple(paths), np.array(parents), np.array(trans), np.array(rots), character.skeleton_to_world,
                      character.meters_per_unit, character.up_axis, character.prim_path)  # fmt: skip
    clip = load(SAMPLE_DATA / "source_walk.usda").animation
    rot_src = clip.rotations.copy()
    turn = np.radians(70) * np.sin(np.linspace(0, 2 * np.pi, clip.num_frames))
    for name in ("LeftHand", "RightHand"):
        j = clip.skeleton.index(name)
        axis = clip.skeleton.rest_translations[j] / np.linalg.norm(clip.skeleton.rest_translations[j])
        rot_src[:, j] = quat_multiply(rot_src[:, j], quat_from_axis_angle(axis, turn))
    from retarget.animation import Animation

    clip = Animation(clip.skeleton, clip.translations, rot_src, clip.time_codes, clip.time_codes_per_second)
    result = retarget.retarget(clip, target)
    rot = result.animation.rotations
    for side in ("l", "r"):
        hand, twist = target.index(f"hand_{side}"), target.index(f"lowerarm_twist_01_{side}")
        axis = target.rest_translations[hand] / np.linalg.norm(target.rest_translations[hand])
        from retarget.rotations import quat_conjugate

        delta = quat_multiply(quat_conjugate(target.rest_rotations[hand]), rot[:, hand])
        hand_twist = _twist_angle(delta, quat_rotate(quat_conjugate(target.rest_rotations[hand]), axis))
        joint_twist = _twist_angle(rot[:, twist], axis)
        np.testing.assert_allclose(joint_twist, 0.5 * hand_twist, atol=1e-6)
        assert np.abs(hand_twist).max() > np.radians(30)  # the wrists turn (within their limits)
