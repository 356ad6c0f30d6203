import numpy as np
import pytest
from conftest import small_skeleton, wavy_animation

from retarget.animation import Animation
from retarget.errors import RetargetError, SkeletonError
from retarget.io import usd
from retarget.rotations import quat_identity
from retarget.skeleton import Skeleton


def test_fk_matches_usd_core(tmp_path):
    """Our batched FK equals usd-core's ComputeJointWorldTransforms at every frame (1e-6 relative)."""
    from pxr import Usd, UsdGeom, UsdSkel

    skel = small_skeleton(up_axis="Z", mpu=0.01)
    anim = wavy_animation(skel)
    path = usd.write_asset(tmp_path / "a.usda", skel, anim)
    stage = Usd.Stage.Open(str(path))
    sq = UsdSkel.Cache().GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath("/Root/Skeleton")))
    ours = anim.world_transforms(space="skeleton")
    for k, t in enumerate(anim.time_codes):
        theirs = np.swapaxes(np.array(sq.ComputeJointWorldTransforms(UsdGeom.XformCache(t))), -1, -2)
        theirs[:, :3, 3] *= 0.01  # file units -> metres
        scale = np.abs(theirs).max()
        np.testing.assert_allclose(ours[k], theirs, atol=1e-6 * scale)


def test_world_space_applies_up_axis():
    skel = small_skeleton(up_axis="Z")
    p_skel = skel.rest_positions(space="skeleton")
    p_world = skel.rest_positions()
    np.testing.assert_allclose(p_world[:, 1], p_skel[:, 2])
    np.testing.assert_allclose(p_world[:, 2], -p_skel[:, 1])


def test_names_and_index():
    skel = small_skeleton()
    assert skel.names[2] == "Head"
    assert skel.joint_paths[2] == "Hips/Spine/Head"
    assert skel.index("Head") == skel.index("Hips/Spine/Head") == 2
    with pytest.raises(SkeletonError, match="no joint 'Tail'"):
        skel.index("Tail")
    assert skel.children[0] == (1, 3, 5)
    assert skel.chain(4) == [4, 3, 0]


def test_rejects_bad_hierarchy():
    with pytest.raises(SkeletonError, match="topological"):
        Skeleton(("a", "b"), np.array([1, -1]), np.zeros((2, 3)), quat_identity((2,)))
    with pytest.raises(SkeletonError, match="at least one joint"):
        Skeleton((), np.array([]), np.zeros((0, 3)), np.zeros((0, 4)))


def test_animation_validates_values():
    skel = small_skeleton()
    anim = wavy_animation(skel, frames=3)
    bad = anim.translations.copy()
    bad[1, 2, 0] = np.nan
    with pytest.raises(RetargetError, match="NaN"):
        Animation(skel, bad, anim.rotations, anim.time_codes, 30)
    zero = anim.rotations.copy()
    zero[2, 1] = 0
    with pytest.raises(RetargetError, match="zero quaternion at frame 2"):
        Animation(skel, anim.translations, zero, anim.time_codes, 30)
    # non-unit quaternions are normalised
    scaled = Animation(skel, anim.translations, anim.rotations * 3.0, anim.time_codes, 30)
    np.testing.assert_allclose(np.linalg.norm(scaled.rotations, axis=-1), 1.0)


def test_frames_slice_and_fps():
    anim = wavy_animation(small_skeleton(), frames=10, fps=30)
    assert anim.fps == pytest.approx(30)
    part = anim.frames(2, 5)
    assert part.num_frames == 3 and part.time_codes[0] == 2
    with pytest.raises(RetargetError, match="empty"):
        anim.frames(8, 8)
