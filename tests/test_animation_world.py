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
