"""Time and transforms as UsdSkel sees them: sparse keys read at every time code of the stage, interpolated as
UsdSkel interpolates, animated prims above the skeleton composed per frame; compared with usd-core's own
``UsdSkel.SkeletonQuery`` values at every time code."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from usd_figure import SKELETON, skel_query, usd_joint_world, usd_skinned_points, write_figure

from retarget.io import usd
from retarget.rotations import quat_slerp, transform_from_parts
from retarget.skeleton import up_axis_matrix
from retarget_cli.main import cli


def _usd_local(path, times):
    """``(F, J, 4, 4)`` joint local transforms (file units) from ``UsdSkel.SkeletonQuery`` at ``times``."""
    from pxr import Usd

    stage = Usd.Stage.Open(str(path))
    query = skel_query(stage, SKELETON)
    out = [np.array(query.ComputeJointLocalTransforms(Usd.TimeCode(float(t))), dtype=np.float64) for t in times]
    return np.swapaxes(np.array(out).reshape(len(times), -1, 4, 4), -1, -2)


def _in_file_units(world: np.ndarray, up_axis: str, mpu: float) -> np.ndarray:
    """Library world transforms (metres, Y-up) back to the file's frame and units."""
    m = np.linalg.inv(up_axis_matrix(up_axis)) @ world
    m[..., :3, 3] /= mpu
    return m


def _assert_rel(actual, expected, rel=1e-6):
    scale = max(1.0, float(np.abs(expected).max()))
    np.testing.assert_allclose(actual, expected, rtol=0, atol=rel * scale)


@pytest.fixture(scope="module")
def figure(tmp_path_factory):
    return write_figure(tmp_path_factory.mktemp("figure"))


def test_sparse_keys_are_read_at_every_time_code_of_the_stage(figure):
    anim = usd.read_asset(figure).animation
    # keyed at time codes 0 and 40 only; the stage plays 0..48 at 24 time codes per second
    assert anim.num_frames == 49 and anim.time_codes_per_second == 24.0
    np.testing.assert_array_equal(anim.time_codes, np.arange(49.0))
    assert anim.fps == 24.0
    mpu = anim.skeleton.meters_per_unit
    local = transform_from_parts(anim.translations / mpu, anim.rotations)
    expected = _usd_local(figure, anim.time_codes)
    _assert_rel(local, expected, 1e-6)
    # between the keys: linear translations and slerped rotations, held after the last key
    first, last = anim.rotations[0], anim.rotations[40]
    np.testing.assert_allclose(np.abs(np.sum(anim.rotations[10] * quat_slerp(first, last, 0.25), -1)), 1.0, atol=1e-6)
    np.testing.assert_allclose(anim.translations[20], 0.5 * (anim.translations[0] + anim.translations[40]), atol=1e-7)
    np.testing.assert_array_equal(anim.rotations[48], anim.rotations[40])
    assert not np.allclose(anim.rotations[10], anim.rotations[0], atol=1e-3)


def test_joint_world_transforms_equal_usdskel_under_an_animated_xform(figure):
    anim = usd.read_asset(figure).animation
    assert anim.skeleton_to_world is not None  # /World/Mover translates and turns over the range
    ours = _in_file_units(anim.world_transforms(), anim.skeleton.up_axis, anim.skeleton.meters_per_unit)
    for k, t in enumerate(anim.time_codes):
        _assert_rel(ours[k], usd_joint_world(figure, float(t)), 1e-6)
    # the frozen placement (what was read before) is metres away by the end of the range
    frozen = anim.skeleton.forward_kinematics(anim.translations, anim.rotations)
    assert np.linalg.norm(frozen[-1, 0, :3, 3] - anim.world_transforms()[-1, 0, :3, 3]) > 0.5


def test_keys_denser_than_the_time_codes_and_no_authored_range(tmp_path):
    keys = tuple(np.arange(0.0, 6.01, 0.5))
    path = write_figure(tmp_path, keys=keys, time_range=None, mover_keys=(0.0, 3.0, 6.0), usdz=False)
    anim = usd.read_asset(path).animation
    np.testing.assert_array_equal(anim.time_codes, np.array(keys))
    ours = _in_file_units(anim.world_transforms(), "Z", 0.01)
    for k, t in enumerate(anim.time_codes):
        _assert_rel(ours[k], usd_joint_world(path, float(t)), 1e-6)


def test_a_skeleton_without_animated_prims_keeps_a_fixed_placement(tmp_path):
    path = write_figure(tmp_path, mover_keys=(0.0,), usdz=False)
    anim = usd.read_asset(path).animation
    assert anim.skeleton_to_world is None
    ours = _in_file_units(anim.world_transforms(), "Z", 0.01)
    for t in (0, 17, 48):
        _assert_rel(ours[t], usd_joint_world(path, float(t)), 1e-6)


def test_resample_interpolates_as_usdskel(figure):
    anim = usd.read_asset(figure).animation
    fast = anim.resample(60.0)
    assert fast.time_codes_per_second == 60.0 and fast.num_frames == 121  # 2 s at 60 fps, both ends
    np.testing.assert_allclose(fast.seconds[-1], anim.seconds[-1])
    source_times = fast.time_codes / 60.0 * 24.0
    local = transform_from_parts(fast.translations / 0.01, fast.rotations)
    _assert_rel(local, _usd_local(figure, source_times), 1e-5)
    # at the source's own time codes the world placement is UsdSkel's exactly; between them within a millimetre
    ours = _in_file_units(fast.world_transforms(), "Z", 0.01)
    for k in (0, 5, 50, 77, 120):
        err = ours[k, :, :3, 3] - usd_joint_world(figure, float(source_times[k]))[:, :3, 3]
        assert np.abs(err).max() < (1e-4 if k % 5 == 0 else 0.1), k
    slow = anim.resample(12.0)
    assert slow.num_frames == 25 and slow.time_codes_per_second == 12.0
    np.testing.assert_allclose(slow.rotations[5], anim.rotations[10], atol=1e-6)


def test_inspect_shows_the_frames_usdskel_plays(figure):
    result = CliRunner().invoke(cli, ["inspect", str(figure)])
    assert result.exit_code == 0, result.output
    assert "49 frames, time codes 0..48 at 24 fps" in result.output


def test_skinned_points_follow_the_animation(figure):
    rest = usd_skinned_points(figure, 0.0, "/World/Mover/Figure/Body")
    later = usd_skinned_points(figure, 30.0, "/World/Mover/Figure/Body")
    assert np.abs(later - rest).max() > 10.0  # centimetres: the helper really skins


def test_an_animation_usdskel_would_not_apply_is_read_with_a_warning(tmp_path):
    from pxr import Usd
    from usd_figure import ANIMATION

    path = write_figure(tmp_path, usdz=False)
    stage = Usd.Stage.Open(str(path))
    stage.GetPrimAtPath(ANIMATION).RemoveProperty("scales")
    stage.GetRootLayer().Save()
    # UsdSkel itself shows the rest pose at every time when one of the three attributes is missing
    np.testing.assert_allclose(_usd_local(path, [30.0]), _usd_local(path, [0.0]))
    with pytest.warns(usd.UnitsWarning, match="authors no scales, so UsdSkel"):
        anim = usd.read_asset(path).animation
    assert not np.allclose(anim.rotations[30], anim.rotations[0], atol=1e-3)


@pytest.mark.parametrize("scale, problem", [((-1.0, 1.0, 1.0), "mirror it"), ((0.0, 0.0, 0.0), "scale it to nothing")])
def test_an_animated_transform_above_the_skeleton_is_checked_at_every_frame(tmp_path, scale, problem):
    """The checks on the placement of a skeleton (no mirror, not degenerate) hold at every time code, not only
    the first: the Mover is fine at 0 and mirrored (or flattened) at time code 30."""
    from pxr import Gf, Usd, UsdGeom

    from retarget.errors import InputError

    path = write_figure(tmp_path / "f", usdz=False)
    stage = Usd.Stage.Open(str(path))
    op = UsdGeom.Xformable(stage.GetPrimAtPath("/World/Mover")).AddScaleOp(opSuffix="hostile")
    for t in (0.0, 29.0):
        op.Set(Gf.Vec3f(1.0, 1.0, 1.0), t)
    op.Set(Gf.Vec3f(*scale), 30.0)  # a jump between time codes: no frame in between is degenerate
    stage.GetRootLayer().Save()
    with pytest.raises(InputError, match=problem):
        usd.read_asset(path)
