"""Animation.world_transforms is computed once per space and handed out as copies; a long clip's is not kept."""

import numpy as np
from conftest import small_skeleton

import retarget.animation as animation_module
from retarget.animation import Animation
from retarget.rotations import quat_normalize


def _clip(frames: int = 40, up_axis: str = "Z") -> Animation:
    skel = small_skeleton(up_axis)
    rng = np.random.default_rng(3)
    rot = quat_normalize(np.array([0, 0, 0, 1.0]) + 0.3 * rng.normal(size=(frames, skel.num_joints, 4)))
    trans = np.broadcast_to(skel.rest_translations, (frames, skel.num_joints, 3)).copy()
    trans[:, 0] += rng.normal(size=(frames, 3))
    return Animation(skel, trans, rot, np.arange(frames, dtype=np.float64), 30.0)


def test_world_transforms_are_the_skeletons_and_copies():
    clip = _clip()
    direct = clip.skeleton.forward_kinematics(clip.translations, clip.rotations)
    first = clip.world_transforms()
    assert np.array_equal(first, direct)
    first[:] = 0.0  # the caller's own copy: changing it changes nothing kept
    assert np.array_equal(clip.world_transforms(), direct)
    positions = clip.world_positions()
    positions[:] = 0.0
    assert np.array_equal(clip.world_positions(), direct[..., :3, 3])
    skeleton_space = clip.skeleton.forward_kinematics(clip.translations, clip.rotations, "skeleton")
    assert np.array_equal(clip.world_transforms("skeleton"), skeleton_space)  # each space its own
    assert not np.array_equal(skeleton_space, direct)  # Z up: the two spaces differ


def test_frames_of_a_clip_get_their_own_transforms():
    clip = _clip()
    clip.world_transforms()
    part = clip.frames(5, 15)
    assert np.array_equal(part.world_transforms(), clip.world_transforms()[5:15])


def test_a_long_clip_is_not_kept(monkeypatch):
    monkeypatch.setattr(animation_module, "KEEP_WORLD_BYTES", 1000)
    clip = _clip()
    a, b = clip.world_transforms(), clip.world_transforms()
    assert np.array_equal(a, b) and a is not b
    assert clip.__dict__.get("_kept_world", {}) == {}


def _matrix_pose(skel, trans, rot, space="world"):
    """The pose from the 4x4 transforms, as world_pose gave it before it composed quaternions."""
    from retarget.rotations import matrix_to_quat

    m = skel.forward_kinematics(trans, rot, space)
    return m[..., :3, 3], matrix_to_quat(m[..., :3, :3])


def test_world_pose_composed_as_quaternions_is_the_transforms_pose():
    """Skeleton.world_pose composes quaternions (retarget/fk_kernel.py): the transforms' positions and rotations
    (w >= 0) to rounding, in the world (a Z-up skeleton's turned and moved root) and in skeleton space, for two
    roots and for one set of translations for every frame."""
    from retarget.skeleton import Skeleton

    clip = _clip(25)
    base = clip.skeleton
    moved = base.skeleton_to_world.copy()
    moved[:3, 3] = [0.5, -2.0, 3.0]
    two_roots = Skeleton(base.joint_paths[:3] + ("Other", "Other/Arm"), np.array([-1, 0, 1, -1, 3]),
                         base.rest_translations[:5], base.rest_rotations[:5], moved)  # fmt: skip
    for skel, trans, rot in ((base, clip.translations, clip.rotations),
                             (two_roots, clip.translations[:, :5], clip.rotations[:, :5]),
                             (base, base.rest_translations, clip.rotations)):  # fmt: skip
        for space in ("world", "skeleton"):
            pos, q = skel.world_pose(trans, rot, space)
            want_pos, want_q = _matrix_pose(skel, trans, rot, space)
            assert pos.shape == want_pos.shape and q.shape == want_q.shape
            np.testing.assert_allclose(pos, want_pos, rtol=0, atol=1e-12)
            np.testing.assert_allclose(q, want_q, rtol=0, atol=1e-12)
            assert np.all(q[..., 3] >= 0) and np.allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-14)
    # the clip's world pose is its skeleton's, and not kept as transforms
    pos, q = clip.world_pose()
    np.testing.assert_allclose(pos, _matrix_pose(base, clip.translations, clip.rotations)[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(clip.world_positions(), pos, rtol=0, atol=0)
    assert "world" not in clip.__dict__.get("_kept_world", {})


def test_world_pose_through_a_scaling_or_moving_skeleton_to_world_uses_the_transforms():
    """Prims above the skeleton that scale it (not a rotation and a translation), or that move per frame: the
    pose is the transforms' exactly."""
    from retarget.skeleton import Skeleton

    clip = _clip(10)
    base = clip.skeleton
    scaled = Skeleton(base.joint_paths, base.parents, base.rest_translations, base.rest_rotations,
                      np.diag([2.0, 2.0, 2.0, 1.0]) @ base.skeleton_to_world)  # fmt: skip
    pos, q = scaled.world_pose(clip.translations, clip.rotations)
    want_pos, want_q = _matrix_pose(scaled, clip.translations, clip.rotations)
    assert np.array_equal(pos, want_pos) and np.array_equal(q, want_q)
    per_frame = np.broadcast_to(np.eye(4), (10, 4, 4)).copy()
    per_frame[:, 0, 3] = np.arange(10.0)  # the prim above walks along x
    walking = Animation(base, clip.translations, clip.rotations, clip.time_codes, 30.0, skeleton_to_world=per_frame)
    m = walking.world_transforms()
    pos, _ = walking.world_pose()
    assert np.array_equal(pos, m[..., :3, 3])
    np.testing.assert_allclose(pos[:, 0, 0] - pos[0, 0, 0], np.arange(10.0) + clip.translations[:, 0, 0]
                               - clip.translations[0, 0, 0], atol=1e-12)  # fmt: skip
