"""Reading and writing UsdSkel with real files."""

import os
import warnings

import numpy as np
import pytest
from conftest import small_skeleton, wavy_animation

from retarget.errors import InputFileError, OutputError
from retarget.io import describe, usd
from retarget.mesh import SkinnedMesh


def _box_mesh(skel):
    pts = skel.rest_positions(space="skeleton")
    counts = np.array([3] * (len(pts) - 2))
    idx = np.stack([np.zeros(len(pts) - 2, int), np.arange(1, len(pts) - 1), np.arange(2, len(pts))], 1).ravel()
    return SkinnedMesh("Body", pts, counts, idx, np.arange(len(pts))[:, None], np.ones((len(pts), 1)))


@pytest.mark.parametrize("ext", [".usda", ".usdc", ".usd", ".usdz"])
def test_round_trip_every_format(tmp_path, ext):
    skel = small_skeleton(up_axis="Z", mpu=0.01)
    anim = wavy_animation(skel)
    out = usd.write_asset(tmp_path / f"clip{ext}", skel, anim, [_box_mesh(skel)])
    asset = usd.read_asset(out)
    assert asset.info.up_axis == "Z" and asset.info.meters_per_unit == 0.01
    assert asset.animation.num_frames == anim.num_frames
    assert asset.animation.time_codes_per_second == 30
    np.testing.assert_allclose(asset.animation.world_positions(), anim.world_positions(), atol=1e-6)
    assert len(asset.meshes) == 1
    np.testing.assert_allclose(asset.meshes[0].points, _box_mesh(skel).points, atol=1e-6)
    if ext != ".usdz":
        assert usd.validate(out) == []


def test_write_read_write_read_same_positions(tmp_path):
    """Round trip read, write, read: the same joint world positions at every frame."""
    skel = small_skeleton(up_axis="Z", mpu=0.01)
    first = usd.write_asset(tmp_path / "a.usda", skel, wavy_animation(skel), [_box_mesh(skel)])
    a = usd.read_asset(first)
    retargeted = usd.write_retargeted(tmp_path / "b.usda", first, a.animation)
    b = usd.read_asset(retargeted)
    np.testing.assert_allclose(b.animation.world_positions(), a.animation.world_positions(), atol=1e-6)
    assert b.animation_path.endswith("RetargetedAnimation")
    assert len(b.meshes) == 1
    assert usd.validate(retargeted) == []


def _stage(tmp_path, body: str, name: str = "hand.usda"):
    p = tmp_path / name
    p.write_text("#usda 1.0\n" + body)
    return p


SPARSE = """(
    metersPerUnit = 1
    upAxis = "Y"
    timeCodesPerSecond = 10
)
def Xform "World" (
)
{
    double3 xformOp:translate = (5, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    def SkelRoot "Char" (
        prepend apiSchemas = ["SkelBindingAPI"]
    )
    {
        def Skeleton "Skel" (
            prepend apiSchemas = ["SkelBindingAPI"]
        )
        {
            uniform token[] joints = ["A", "A/B", "A/B/C"]
            uniform matrix4d[] bindTransforms = [((1,0,0,0),(0,1,0,0),(0,0,1,0),(0,0,0,1)),
                ((1,0,0,0),(0,1,0,0),(0,0,1,0),(0,1,0,1)), ((1,0,0,0),(0,1,0,0),(0,0,1,0),(0,3,0,1))]
            rel skel:animationSource = </World/Char/Skel/Anim>
            def SkelAnimation "Anim"
            {
                uniform token[] joints = ["A/B/C", "A/B"]
                quatf[] rotations.timeSamples = { 1: [(1,0,0,0), (0.7071068,0,0,0.7071068)], 2: [(1,0,0,0), (1,0,0,0)] }
            }
        }
    }
}
"""


def test_sparse_animation_bind_only_rest_and_prim_transform(tmp_path):
    asset = usd.read_asset(_stage(tmp_path, SPARSE))
    skel, anim = asset.skeleton, asset.animation
    # rest derived from bindTransforms (world) -> local
    np.testing.assert_allclose(skel.rest_translations, [[0, 0, 0], [0, 1, 0], [0, 2, 0]])
    # the prim transform above the skeleton counts
    np.testing.assert_allclose(skel.rest_positions()[0], [5, 0, 0])
    assert anim.num_frames == 2 and anim.time_codes_per_second == 10
    # joint A is not animated: rest; B turns 90 deg about Z at t=1, so C sits at (-2, 1, 0) + (5, 0, 0)
    np.testing.assert_allclose(anim.world_positions()[0, 2], [3, 1, 0], atol=1e-6)
    np.testing.assert_allclose(anim.world_positions()[1, 2], [5, 3, 0], atol=1e-6)


def test_unauthored_metadata_warns_and_uses_fallbacks(tmp_path):
    body = SPARSE.replace('    metersPerUnit = 1\n    upAxis = "Y"\n    timeCodesPerSecond = 10\n', "")
    with pytest.warns(usd.UnitsWarning, match="upAxis.*metersPerUnit"):
        asset = usd.read_asset(_stage(tmp_path, body))
    assert asset.info.meters_per_unit == 0.01 and not asset.info.meters_per_unit_authored
    assert asset.animation.time_codes_per_second == 24  # USD's fallback
    np.testing.assert_allclose(asset.skeleton.rest_translations[2], [0, 0.02, 0])


def test_several_skeletons_need_a_choice(tmp_path):
    skel = small_skeleton()
    a = usd.write_asset(tmp_path / "a.usda", skel, wavy_animation(skel))
    from pxr import Usd

    stage = Usd.Stage.Open(str(a))
    stage.DefinePrim("/Other").GetReferences().AddReference(str(a), "/Root")
    stage.GetRootLayer().Export(str(tmp_path / "two.usda"))
    with pytest.raises(InputFileError, match="2 skeletons, choose one of: /Root/Skeleton, /Other/Skeleton"):
        usd.read_asset(tmp_path / "two.usda")
    assert usd.read_asset(tmp_path / "two.usda", "/Other/Skeleton").skeleton.prim_path == "/Other/Skeleton"
    with pytest.raises(InputFileError, match="no skeleton '/Nope'"):
        usd.read_asset(tmp_path / "two.usda", "/Nope")


def test_skeleton_without_animation_is_a_target(tmp_path):
    skel = small_skeleton()
    asset = usd.read_asset(usd.write_asset(tmp_path / "t.usda", skel))
    assert asset.animation is None
    with pytest.raises(InputFileError, match="no bound SkelAnimation"):
        usd.read_animation(tmp_path / "t.usda")


@pytest.mark.parametrize(
    ("content", "name", "message"),
    [
        (None, "missing.usda", "no such file"),
        ("hello", "bad.usda", "not a readable USD file"),
        ('#usda 1.0\ndef Xform "A" {}\n', "empty.usda", "no UsdSkel Skeleton prim"),
        ("x", "notes.txt", "not a USD file"),
    ],
)
def test_bad_input_errors(tmp_path, content, name, message):
    p = tmp_path / name
    if content is not None:
        p.write_text(content)
    with pytest.raises(InputFileError, match=message) as info:
        usd.read_asset(p)
    assert "\n" not in str(info.value) and str(p) in str(info.value)


def test_nan_in_animation_is_refused(tmp_path):
    body = SPARSE.replace("(0.7071068,0,0,0.7071068)", "(nan,0,0,0.7071068)")
    with pytest.raises(InputFileError, match="NaN"):
        usd.read_asset(_stage(tmp_path, body))


def test_output_never_overwrites_input_and_is_atomic(tmp_path):
    skel = small_skeleton()
    src = usd.write_asset(tmp_path / "src.usda", skel, wavy_animation(skel))
    before = src.read_bytes()
    anim = usd.read_animation(src)
    with pytest.raises(OutputError, match="refusing to overwrite an input"):
        usd.write_retargeted(src, src, anim)
    assert src.read_bytes() == before
    with pytest.raises(OutputError, match="does not exist"):
        usd.write_retargeted(tmp_path / "no" / "dir" / "o.usda", src, anim)
    assert sorted(os.listdir(tmp_path)) == ["src.usda"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_folder(tmp_path):
    skel = small_skeleton()
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    with pytest.raises(OutputError, match="not writable"):
        usd.write_asset(ro / "a.usda", skel)


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    """A write that fails half-way (here: the export reports failure) leaves no partial file behind."""
    skel = small_skeleton()
    src = usd.write_asset(tmp_path / "src.usda", skel, wavy_animation(skel))
    anim = usd.read_animation(src)

    def failing_export(path):
        with open(path, "w") as f:
            f.write("#usda 1.0\n(partial")
        return False

    real = usd._atomic_export
    monkeypatch.setattr(usd, "_atomic_export", lambda export, out, **kw: real(failing_export, out, **kw))
    with pytest.raises(OutputError, match="could not write"):
        usd.write_retargeted(tmp_path / "out.usda", src, anim)
    assert sorted(os.listdir(tmp_path)) == ["src.usda"]


def test_describe(tmp_path):
    skel = small_skeleton(up_axis="Z", mpu=0.01)
    out = usd.write_asset(tmp_path / "a.usda", skel, wavy_animation(skel), [_box_mesh(skel)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        info = describe(out)
    assert info["up_axis"] == "Z" and info["meters_per_unit"] == 0.01
    (sk,) = info["skeletons"]
    assert sk["joints"] == 7 and sk["frames"] == 12 and sk["animated"] and sk["meshes"] == ["/Root/Body"]
    assert sk["hierarchy"][4] == {"name": "LeftLeg", "path": "Hips/LeftUpLeg/LeftLeg", "parent": 3}
