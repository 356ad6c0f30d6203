"""retarget.load / retarget.save through the one format table (retarget/io/formats.py), on real files.

USD is written and read back with usd-core, BVH is parsed from text written by tests/variants.py, robot
trajectories are played by mujoco; the sources are variants of the real clips (other names, units, up axes),
and a toy format registered by this file alone is picked up by load, batch's clip discovery, inspect and view.
"""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest
import variants
from click.testing import CliRunner
from conftest import SAMPLE_DATA

import retarget
from retarget.batching import batch, find_clips
from retarget.errors import InputError, OutputError
from retarget.io import formats
from retarget_cli.main import cli

TARGET = SAMPLE_DATA / "target_character.usda"


@pytest.fixture(scope="module")
def walk():
    return variants.load_sources(frames=12)[0]


def world(anim) -> np.ndarray:
    return anim.world_positions()


def test_every_extension_has_one_format_and_a_module():
    seen = {}
    for f in formats.FORMATS:
        module = f.load()
        assert (not f.reads or callable(module.read)) and (not f.writes or callable(module.write)), f.name
        for ext in f.extensions:
            assert ext == ext.lower() and ext.startswith(".") and ext not in seen, (ext, f.name, seen.get(ext))
            seen[ext] = f.name
            assert formats.format_of(f"clip{ext.upper()}") is f
    assert formats.format_of("notes.txt") is None and formats.format_of("noext") is None
    assert set(formats.extensions(reads=True, clips=True)) == {".usd", ".usda", ".usdc", ".usdz", ".bvh"}


@pytest.mark.parametrize("style", ["mixamo", "opaque"])
def test_bvh_variant_loads_as_written(walk, tmp_path, style):
    """A renamed variant written as BVH in centimetres: retarget.load gives the same world motion in metres."""
    v = variants.rename(walk, style)
    path = variants.write_bvh(v, tmp_path / f"{style}.bvh", units_per_meter=100.0)
    asset = retarget.load(path, meters_per_unit=0.01)
    assert isinstance(asset, retarget.SkelAsset) and asset.meshes == ()
    order = [asset.skeleton.names.index(n) for n in v.skeleton.names]  # BVH lists joints depth first
    assert sorted(asset.skeleton.names) == sorted(v.skeleton.names)
    assert asset.info.meters_per_unit == 0.01 and asset.info.meters_per_unit_authored
    np.testing.assert_allclose(world(asset.animation)[:, order], world(v.animation), atol=1e-4)
    guessed = retarget.load(path)  # the unit guessed from the height
    assert guessed.info.meters_per_unit == 0.01 and not guessed.info.meters_per_unit_authored


@pytest.mark.parametrize("variant", ["z_up_cm", "opaque"])
def test_usd_animation_round_trip(walk, tmp_path, variant):
    """retarget.save of an Animation writes USD in the skeleton's own units and up axis (Z-up centimetres for
    the z_up_cm variant); retarget.load reads the same world motion back."""
    v = variants.z_up_cm(walk) if variant == "z_up_cm" else variants.rename(walk, "opaque")
    path = variants.write_usd(v, tmp_path / "src.usda")
    clip = retarget.load(path).animation
    out = retarget.save(clip, tmp_path / "again.usdc")
    assert out == tmp_path / "again.usdc"
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(out))
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(clip.skeleton.meters_per_unit)
    assert UsdGeom.GetStageUpAxis(stage) == clip.skeleton.up_axis
    back = retarget.load(out)
    assert back.info.meters_per_unit_authored and back.skeleton.names == clip.skeleton.names
    np.testing.assert_allclose(world(back.animation), world(v.animation), atol=1e-5)


def test_save_result_with_and_without_the_target(walk, tmp_path):
    """A result saved over its target is the target asset animated; saved alone, a new asset of the result's
    skeleton and meshes. Both read back as the solved animation."""
    bvh = variants.write_bvh(variants.rename(walk, "leftright"), tmp_path / "walk.bvh")
    result = retarget.retarget(bvh, TARGET)
    over = retarget.save(result, tmp_path / "over.usda", target=TARGET)
    alone = retarget.save(result, tmp_path / "alone.usdz")
    layer = retarget.save(result, tmp_path / "layer.usda", target=TARGET, layer="sublayer")
    for path in (over, alone, layer):
        back = retarget.load(path)
        assert back.animation is not None and back.animation.num_frames == result.animation.num_frames
        np.testing.assert_allclose(world(back.animation), world(result.animation), atol=1e-5)
    assert len(retarget.load(alone).meshes) == len(result.target_meshes) > 0
    assert "target_character.usda" in (tmp_path / "layer.usda").read_text()  # a layer over the target
    with pytest.raises(OutputError, match="refusing to overwrite an input"):
        retarget.save(result, TARGET, target=TARGET)
    with pytest.raises(OutputError, match="exists"):
        retarget.save(result, over, target=TARGET, force=False)


def test_robot_result_saves_as_trajectory(test_robot, tmp_path):
    mujoco = pytest.importorskip("mujoco")
    result = retarget.retarget(SAMPLE_DATA / "source_walk.usda", test_robot, frames=(0, 8))
    npz = retarget.save(result, tmp_path / "motion.npz", target=test_robot)
    data = np.load(npz)
    np.testing.assert_array_equal(data["qpos"], result.qpos)
    assert str(data["model"]) == str(test_robot)
    model = mujoco.MjModel.from_xml_path(str(test_robot))
    assert data["qpos"].shape == (8, model.nq)
    csv = retarget.save(result, tmp_path / "motion.csv")
    assert csv.read_text().splitlines()[1].startswith("time_code,")
    with pytest.raises(OutputError, match=r"motion\.usda: output must end in one of \.npz, \.csv"):
        retarget.save(result, tmp_path / "motion.usda")
    assert not (tmp_path / "motion.usda").exists()


def test_unsupported_extensions_are_one_line_naming_the_file(walk, tmp_path):
    fbx = tmp_path / "clip.fbx"
    fbx.write_text("Kaydara FBX Binary")
    with pytest.raises(InputError) as info:
        retarget.load(fbx)
    known = ", ".join(formats.extensions(reads=True))
    assert str(info.value) == f"{fbx}: not a file retarget reads (expected one of {known})"
    with pytest.raises(InputError, match=r"clip\.fbx: no such file"):
        retarget.load(tmp_path / "missing" / "clip.fbx")
    anim = walk.animation
    for out in (tmp_path / "out.fbx", tmp_path / "out.npz", tmp_path / "noext"):
        with pytest.raises(OutputError) as info:
            retarget.save(anim, out)  # an animation's result is USD, never a trajectory
        assert str(info.value).startswith(f"{out}: output must end in one of .usd") and "\n" not in str(info.value)
        assert not out.exists()
    for args in (["inspect", str(fbx)], ["view", str(fbx), "--rrd", str(tmp_path / "v.rrd")],
                 ["map", str(fbx), str(TARGET), "-o", str(tmp_path / "m.toml")],
                 ["run", str(fbx), str(TARGET), "-o", str(tmp_path / "o.usda")]):  # fmt: skip
        result = CliRunner().invoke(cli, args)
        assert result.exit_code == 1, (args, result.output)
        assert result.output.count("\n") == 1 and f"{fbx}: not a file retarget reads" in result.output, args
    bvh = variants.write_bvh(walk, tmp_path / "walk.bvh")
    result = CliRunner().invoke(cli, ["convert", str(bvh), str(tmp_path / "walk.fbx")])
    assert result.exit_code == 1 and f"{tmp_path / 'walk.fbx'}: output must end in one of .usd" in result.output
    result = CliRunner().invoke(cli, ["run", str(bvh), str(bvh), "-o", str(tmp_path / "o.usda")])
    assert result.exit_code == 1 and result.output.count("\n") == 1, result.output
    assert f"{bvh}: a target must be a USD or robot model file" in result.output


# --- a format added by this test alone ------------------------------------------------------------------------

TOY_MODULE = '''
"""A toy skeleton format for the test: JSON with names, parents, rest offsets and per-frame local motion."""
import json
from pathlib import Path

import numpy as np

from retarget.animation import Animation
from retarget.errors import InputError
from retarget.io.asset import AssetInfo, SkelAsset, check_input_file
from retarget.skeleton import Skeleton


def read(path, skeleton=None, *, meters_per_unit=None, warn_units=True):
    check_input_file(Path(path), "toy skeleton")
    try:
        doc = json.loads(Path(path).read_text())
    except ValueError as exc:
        raise InputError(path, f"not JSON ({exc})") from None
    skel = Skeleton.from_offsets(doc["names"], doc["parents"], np.array(doc["offsets"]), np.array(doc["rest"]))
    anim = Animation(skel, np.array(doc["translations"]), np.array(doc["rotations"]),
                     np.arange(len(doc["rotations"]), dtype=float), doc["fps"])
    info = AssetInfo("Y", True, 1.0, True, doc["fps"], True, 0.0, float(anim.num_frames - 1))
    return SkelAsset(str(path), skel, anim, (), info)
'''


def _write_toy(v, path):
    s, a = v.skeleton, v.animation
    doc = {"names": list(s.names), "parents": [int(p) for p in s.parents], "offsets": s.rest_translations.tolist(),
           "rest": s.rest_rotations.tolist(), "translations": a.translations.tolist(),
           "rotations": a.rotations.tolist(), "fps": a.time_codes_per_second}  # fmt: skip
    path.write_text(json.dumps(doc))
    return path


@pytest.fixture
def toy(tmp_path, monkeypatch):
    """The toy format: its module on the path and one row in the table; nothing else in retarget changes."""
    (tmp_path / "toyskel.py").write_text(textwrap.dedent(TOY_MODULE))
    monkeypatch.syspath_prepend(str(tmp_path))
    row = formats.Format("toy", "toy skeleton", (".toyskel",), "toyskel", reads=True, clips=True)
    monkeypatch.setattr(formats, "FORMATS", [*formats.FORMATS, row])
    return row


def test_a_new_format_needs_only_its_module_and_a_row(toy, walk, tmp_path):
    v = variants.rename(variants.ground_root(walk), "ue5")  # another naming and a root bone on the ground
    clips = tmp_path / "clips"
    clips.mkdir()
    path = _write_toy(v, clips / "walk_ue5.toyskel")
    (clips / "notes.txt").write_text("not a clip")

    asset = retarget.load(path)  # retarget.load
    assert asset.skeleton.names == v.skeleton.names
    np.testing.assert_allclose(world(asset.animation), world(v.animation), atol=1e-9)

    assert find_clips([clips]) == [path]  # batch's clip discovery
    assert find_clips([str(clips / "*")]) == [path]

    result = CliRunner().invoke(cli, ["inspect", "--json", str(path)])  # inspect
    assert result.exit_code == 0, result.output
    info = json.loads(result.output)
    assert info["format"] == "toy" and info["skeletons"][0]["joints"] == v.skeleton.num_joints
    assert info["skeletons"][0]["frames"] == v.animation.num_frames and info["skeletons"][0]["path"] == "(toy)"
    table = CliRunner().invoke(cli, ["inspect", str(path)])
    assert table.exit_code == 0 and f"{path}  [toy]" in table.output

    rrd = tmp_path / "toy.rrd"  # view
    result = CliRunner().invoke(cli, ["view", str(path), "--rrd", str(rrd)], env={"CI": "1"})
    assert result.exit_code == 0, result.output
    assert rrd.stat().st_size > 0

    out = tmp_path / "out"  # and a whole batch: discovered, loaded, retargeted, written
    done = batch([clips], TARGET, out, ext=".usda")
    assert [c.status for c in done.clips] == ["ok"], done.clips
    back = retarget.load(out / "walk_ue5.usda")
    assert back.animation.num_frames == v.animation.num_frames

    bad = clips / "broken.toyskel"
    bad.write_text("{")
    with pytest.raises(InputError, match=r"broken\.toyskel: not JSON"):
        retarget.load(bad)
    with pytest.raises(InputError, match="toy skeleton files carry their own units"):
        retarget.load(path, meters_per_unit=0.01)
