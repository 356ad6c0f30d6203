"""Outputs the way pipelines use them: a layer over the target (sublayer or reference) that shows exactly what
the flattened output shows, .usdz packages made with usd-core's packaging, outputs that still resolve when their
folder is moved, only the target's own files ever copied, validation issues of the input reported as such."""

from __future__ import annotations

import shutil
import warnings
import zipfile

import numpy as np
import pytest
from usd_figure import SKELETON, usd_joint_world, usd_skinned_points, write_figure

from retarget.animation import Animation
from retarget.io import usd
from retarget.rotations import quat_from_axis_angle, quat_multiply

BODY = "/World/Mover/Figure/Body"
pytestmark = pytest.mark.filterwarnings("ignore:.*the transforms above skeleton .* are animated")


def _new_motion(anim: Animation) -> Animation:
    """Another animation of the same skeleton (a retarget's output stands in): turned joints, every frame."""
    j = anim.skeleton.num_joints
    turn = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.02 * np.arange(anim.num_frames)[:, None] * np.ones(j))
    return Animation(anim.skeleton, anim.translations, quat_multiply(anim.rotations, turn), anim.time_codes,
                     anim.time_codes_per_second)  # fmt: skip


def _unresolved(path) -> list[str]:
    from pxr import Sdf, UsdUtils

    _, _, unresolved = UsdUtils.ComputeAllDependencies(Sdf.AssetPath(str(path)))
    return list(unresolved)


@pytest.fixture
def scene(tmp_path):
    """``assets/figure.usdz`` (the textured figure) and an empty ``shots/`` folder beside it."""
    target = write_figure(tmp_path / "assets")
    (tmp_path / "shots").mkdir()
    return tmp_path, target, _new_motion(usd.read_asset(target).animation)


@pytest.mark.parametrize("mode", ["sublayer", "reference"])
def test_layer_holds_only_the_animation_and_shows_what_the_flattened_output_shows(scene, mode):
    from pxr import Sdf, Usd, UsdSkel

    root, target, anim = scene
    flat = usd.write_retargeted(root / "shots" / "flat.usda", target, anim)
    lay = usd.write_retargeted(root / "shots" / "anim.usda", target, anim, layer=mode)
    layer = Sdf.Layer.FindOrOpen(str(lay))
    # only the animation, the binding as an over on the skeleton, and the stage metadata
    if mode == "sublayer":
        assert list(layer.subLayerPaths) == ["../assets/figure.usdz"]
    else:
        refs = layer.GetPrimAtPath("/World").referenceList.prependedItems
        assert [r.assetPath for r in refs] == ["../assets/figure.usdz"] and refs[0].primPath == "/World"
    specs = {}
    layer.Traverse("/", lambda p: specs.setdefault(str(p), layer.GetPrimAtPath(p)) if p.IsPrimPath() else None)
    defined = sorted(p for p, s in specs.items() if s.specifier == Sdf.SpecifierDef)
    assert defined == sorted([f"{SKELETON}/RetargetedAnimation"] + (["/World"] if mode == "reference" else []))
    assert specs[SKELETON].specifier == Sdf.SpecifierOver
    assert str(root) not in lay.read_text()  # nothing absolute
    assert lay.stat().st_size < flat.stat().st_size / 3
    assert layer.timeCodesPerSecond == 24 and layer.startTimeCode == 0 and layer.endTimeCode == 48
    stage = Usd.Stage.Open(str(lay))
    assert stage.GetMetadata("upAxis") == "Z" and stage.GetMetadata("metersPerUnit") == 0.01
    bound = UsdSkel.BindingAPI(stage.GetPrimAtPath(SKELETON)).GetAnimationSourceRel().GetTargets()
    assert [str(p) for p in bound] == [f"{SKELETON}/RetargetedAnimation"]
    for t in (0.0, 13.0, 47.0):
        np.testing.assert_allclose(usd_joint_world(lay, t), usd_joint_world(flat, t), rtol=0, atol=1e-9)
        np.testing.assert_allclose(usd_skinned_points(lay, t, BODY), usd_skinned_points(flat, t, BODY), atol=1e-9)
    # and it is our animation: read back it equals what was written (float32 in the file)
    back = usd.read_asset(lay).animation
    np.testing.assert_allclose(back.world_positions("skeleton"), anim.world_positions("skeleton"), atol=1e-5)
    assert not np.allclose(usd_joint_world(lay, 30.0), usd_joint_world(target, 30.0), atol=1e-3)
    assert _unresolved(lay) == [] and usd.validate(lay) == []


def test_outputs_still_resolve_when_moved(scene, tmp_path_factory):
    root, target, anim = scene
    flat = usd.write_retargeted(root / "shots" / "flat.usda", target, anim)
    usd.write_retargeted(root / "shots" / "flat.usdc", target, anim)
    usd.write_retargeted(root / "shots" / "anim.usda", target, anim, layer="sublayer")
    # the texture inside the target .usdz is copied beside the flattened output and named relatively
    assert (root / "shots" / "figure_assets" / "textures" / "skin.png").is_file()
    assert "@./figure_assets/textures/skin.png@" in flat.read_text() and "figure.usdz[" not in flat.read_text()
    expected = {t: usd_joint_world(flat, t) for t in (0.0, 30.0)}
    # the shots folder alone, elsewhere: the flattened outputs resolve everything
    alone = tmp_path_factory.mktemp("elsewhere") / "shots"
    shutil.copytree(root / "shots", alone)
    shutil.rmtree(root / "shots")
    for name in ("flat.usda", "flat.usdc"):
        assert _unresolved(alone / name) == [], name
        for t, m in expected.items():
            np.testing.assert_allclose(usd_joint_world(alone / name, t), m, atol=1e-9)
    # assets and shots moved together: the layer finds the target by its relative path
    together = tmp_path_factory.mktemp("together")
    shutil.copytree(root / "assets", together / "assets")
    shutil.copytree(alone, together / "shots")
    shutil.rmtree(root / "assets")
    assert _unresolved(together / "shots" / "anim.usda") == []
    for t, m in expected.items():
        np.testing.assert_allclose(usd_joint_world(together / "shots" / "anim.usda", t), m, atol=1e-9)


def test_usdz_output_is_a_proper_package(scene, capfd):
    root, target, anim = scene
    capfd.readouterr()
    out = usd.write_retargeted(root / "shots" / "walk.usdz", target, anim)
    captured = capfd.readouterr()
    assert "Warning" not in captured.err and "Failed" not in captured.err, captured.err
    with zipfile.ZipFile(out) as z:
        names = z.namelist()
    assert names[0] == "walk.usdc"  # the root layer, named after the output
    assert "textures/skin.png" in names and not any(n.endswith(".usdz") for n in names)
    assert not any("partial" in n for n in names)
    assert sorted(p.name for p in (root / "shots").iterdir()) == ["walk.usdz"]  # nothing left beside it
    moved = root / "moved.usdz"
    shutil.move(out, moved)
    assert _unresolved(moved) == [] and usd.validate(moved) == []
    flat = usd.write_retargeted(root / "shots" / "flat.usda", target, anim)
    for t in (0.0, 30.0):
        np.testing.assert_allclose(usd_joint_world(moved, t), usd_joint_world(flat, t), atol=1e-9)
    assert usd.read_asset(moved).animation.num_frames == 49


def test_a_layer_cannot_be_a_usdz(scene):
    from retarget.errors import OutputError

    root, target, anim = scene
    with pytest.raises(OutputError, match="self-contained"):
        usd.write_retargeted(root / "shots" / "anim.usdz", target, anim, layer="sublayer")


@pytest.mark.parametrize("suffix", [".usdz", ".usda"])
def test_only_the_targets_own_files_are_copied(tmp_path, suffix):
    """A hostile target names files outside its folder: they stay references (with a warning), never copied."""
    (tmp_path / "secret.txt").write_text("top secret")
    foreign = ("/etc/passwd", "../secret.txt", "./textures/skin.png", "./textures/link.png")
    target = write_figure(tmp_path / "assets", usdz=False, extra_assets=foreign)
    (tmp_path / "assets" / "textures" / "link.png").symlink_to(tmp_path / "secret.txt")  # a way out of the folder
    anim = _new_motion(usd.read_asset(target).animation)
    (tmp_path / "out").mkdir()
    out = tmp_path / "out" / f"walk{suffix}"
    with pytest.warns(usd.PackagingWarning, match="3 asset path"):
        usd.write_retargeted(out, target, anim)
    if suffix == ".usdz":
        with zipfile.ZipFile(out) as z:
            names = z.namelist()
            blob = b"".join(z.read(n) for n in names)
        assert names[0] == "walk.usdc" and "textures/skin.png" in names and len(names) == 2
        assert b"top secret" not in blob and b"root:" not in blob
    else:
        copied = sorted(p.relative_to(tmp_path / "out").as_posix() for p in (tmp_path / "out").rglob("*"))
        assert copied == ["figure_assets", "figure_assets/textures", "figure_assets/textures/skin.png", "walk.usda"]
    # the foreign paths are left as references (absolute, as flattening anchored them), not rewritten
    from pxr import Usd

    opened = Usd.Stage.Open(str(out))
    paths = [a.path for a in opened.GetPrimAtPath("/World/Mover/Figure").GetAttribute("extra:assets").Get()]
    own = "./textures/skin.png" if suffix == ".usdz" else "./figure_assets/textures/skin.png"
    assert paths[0] == "/etc/passwd" and paths[1] == str(tmp_path / "secret.txt") and paths[2] == own


def test_validation_names_the_issues_that_come_from_the_input(tmp_path):
    from pxr import Usd

    target = write_figure(tmp_path / "assets", usdz=False)
    anim = _new_motion(usd.read_asset(target).animation)
    stage = Usd.Stage.Open(str(target))
    body = stage.GetPrimAtPath(BODY)
    body.RemoveAPI("SkelBindingAPI")  # skinning primvars without the schema: a validation error of the input
    stage.GetRootLayer().Save()
    assert usd.validate(target)
    out = usd.write_retargeted(tmp_path / "walk.usda", target, anim)
    from_output, from_input = usd.validate_output(out, target)
    assert from_output == [] and from_input and all("Body" in m or "SkelBinding" in m for m in from_input)
    assert usd.validation_lines(out, target) == [f"{len(from_input)} validation issue(s) from the target {target} "
                                                 f"(not from retargeting): {from_input[0]}"]  # fmt: skip
    clean = write_figure(tmp_path / "clean", usdz=False)
    assert usd.validation_lines(usd.write_retargeted(tmp_path / "clean.usda", clean, anim), clean) == []


def test_writing_prints_no_usd_warnings(tmp_path, capfd):
    root, target = tmp_path, write_figure(tmp_path / "assets", mover_keys=(0.0,))
    (root / "shots").mkdir()
    anim = _new_motion(usd.read_asset(target).animation)
    capfd.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name, mode in (("a.usda", None), ("b.usdc", None), ("c.usda", "sublayer"), ("d.usda", "reference")):
            usd.write_retargeted(root / "shots" / name, target, anim, layer=mode)
    err = capfd.readouterr().err
    assert err == "", err


def test_a_layer_and_the_flattened_output_agree_when_the_rates_differ(scene):
    """Output at 60 time codes per second over a 24-per-second target with its own animated Xform: USD retimes
    the target under the layer; the flattened output is retimed the same way."""
    root, target, anim = scene
    fast = anim.resample(60.0)
    flat = usd.write_retargeted(root / "shots" / "flat.usda", target, fast)
    lay = usd.write_retargeted(root / "shots" / "anim.usda", target, fast, layer="sublayer")
    for t in (0.0, 25.0, 71.0, 120.0):
        np.testing.assert_allclose(usd_joint_world(lay, t), usd_joint_world(flat, t), rtol=0, atol=1e-6)
    # the target's Mover ends where it ends in the target: at 2 s, time code 48 there and 120 here
    np.testing.assert_allclose(usd_joint_world(flat, 120.0)[0, :3, 3] - usd_joint_world(flat, 0.0)[0, :3, 3],
                               usd_joint_world(target, 48.0)[0, :3, 3] - usd_joint_world(target, 0.0)[0, :3, 3],
                               atol=2.0)  # fmt: skip


def test_an_output_beside_a_loose_target_names_its_files_in_place(tmp_path):
    target = write_figure(tmp_path, usdz=False)
    anim = _new_motion(usd.read_asset(target).animation)
    out = usd.write_retargeted(tmp_path / "walk.usda", target, anim)
    assert "@./textures/skin.png@" in out.read_text() and not (tmp_path / "figure_assets").exists()
    assert _unresolved(out) == []
