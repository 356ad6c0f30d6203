"""The command line on public-style assets: a skinned, textured figure in a .usdz, keyed sparsely under an
animated Xform, retargeted to a layer, a flattened file and a package that all open clean and show the same
motion after being moved; --fps, --start-at-zero, batch --layer; BVH units on every command."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import ROOT, SAMPLE_DATA
from usd_figure import SKELETON, usd_joint_world, usd_skinned_points, write_figure

from retarget.io import usd
from retarget_cli.main import cli

SOURCE = SAMPLE_DATA / "source_walk.usda"
BODY = "/World/Mover/Figure/Body"


def _retarget(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "CI": "1", "NUMBA_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-m", "retarget_cli", *args], capture_output=True, text=True, cwd=ROOT, env=env
    )


def _unresolved(path) -> list[str]:
    from pxr import Sdf, UsdUtils

    return list(UsdUtils.ComputeAllDependencies(Sdf.AssetPath(str(path)))[2])


def test_public_style_figure_round_trips(tmp_path, tmp_path_factory):
    work = tmp_path / "job"
    clip = write_figure(work / "clips", name="clip")  # the source: 2 keys over 0..48, under a moving Xform
    target = write_figure(work / "assets", keys=(0.0,), mover_keys=(0.0,))  # the target: the same figure, still
    shots = work / "shots"
    shots.mkdir()
    outs = {"flat": shots / "flat.usda", "layer": shots / "anim.usda", "ref": shots / "ref.usda",
            "pkg": shots / "pkg.usdz"}  # fmt: skip
    for key, out in outs.items():
        extra = {"layer": ["--layer"], "ref": ["--layer", "reference"]}.get(key, [])
        done = _retarget("run", str(clip), str(target), "-o", str(out), "-q", *extra)
        assert done.returncode == 0, done.stderr
        assert "Warning" not in done.stderr and "Failed" not in done.stderr and "warning" not in done.stderr, (
            done.stderr
        )
    # sparse keys read at every time code; the moving Xform above the source skeleton is followed
    anim = usd.read_asset(outs["flat"]).animation
    assert anim.num_frames == 49 and anim.time_codes_per_second == 24
    root_path = anim.world_positions("skeleton")[:, 0]
    assert np.linalg.norm(root_path[-1] - root_path[0]) > 0.4  # metres: the Mover's 65 cm, not the keys' 8 cm
    expected = {t: usd_joint_world(outs["flat"], t) for t in (0.0, 20.0, 48.0)}
    skinned = usd_skinned_points(outs["flat"], 20.0, BODY)
    # everything moved to another machine's folder
    moved = tmp_path_factory.mktemp("moved") / "job"
    shutil.copytree(work, moved)
    shutil.rmtree(work)
    for key, out in outs.items():
        path = moved / "shots" / out.name
        assert _unresolved(path) == [], key
        assert usd.validate(path) == [], key
        for t, m in expected.items():
            np.testing.assert_allclose(usd_joint_world(path, t), m, rtol=0, atol=1e-4, err_msg=key)
        mesh = BODY
        np.testing.assert_allclose(usd_skinned_points(path, 20.0, mesh), skinned, atol=1e-3, err_msg=key)
    with zipfile.ZipFile(moved / "shots" / "pkg.usdz") as z:
        assert z.namelist() == ["pkg.usdc", "textures/skin.png"]
    # the flattened output and the package alone, without the target beside them
    alone = tmp_path_factory.mktemp("alone")
    for name in ("flat.usda", "figure_assets", "pkg.usdz"):
        src = moved / "shots" / name
        (shutil.copytree if src.is_dir() else shutil.copy)(src, alone / name)
    shutil.rmtree(moved)
    for name in ("flat.usda", "pkg.usdz"):
        assert _unresolved(alone / name) == [], name
        np.testing.assert_allclose(usd_joint_world(alone / name, 20.0), expected[20.0], atol=1e-4)


def test_a_target_under_an_animated_xform_is_named_in_a_warning(tmp_path):
    target = write_figure(tmp_path / "assets")
    done = _retarget("run", str(SOURCE), str(target), "-o", str(tmp_path / "walk.usda"), "-q", "--frames", "0:10")
    assert done.returncode == 0, done.stderr
    assert "the transforms above skeleton /World/Mover/Figure/Skeleton are animated" in done.stderr


def test_fps_and_start_at_zero(tmp_path):
    target = write_figure(tmp_path / "assets", keys=(0.0,), mover_keys=(0.0,))
    out = tmp_path / "walk.usda"
    result = CliRunner().invoke(cli, ["run", str(SOURCE), str(target), "-o", str(out), "--frames", "30:91",
                                      "--fps", "15", "--start-at-zero", "-q"])  # fmt: skip
    assert result.exit_code == 0, result.output
    from pxr import Usd

    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == 15 and stage.GetStartTimeCode() == 0 and stage.GetEndTimeCode() == 30
    anim = usd.read_asset(out).animation
    assert anim.num_frames == 31 and anim.time_codes[0] == 0 and anim.fps == 15
    plain = tmp_path / "plain.usda"
    CliRunner().invoke(cli, ["run", str(SOURCE), str(target), "-o", str(plain), "--frames", "30:91", "-q"])
    assert usd.read_asset(plain).animation.time_codes[0] == 30
    assert usd.read_asset(plain).animation.num_frames == 61


def test_batch_layer(tmp_path):
    target = write_figure(tmp_path / "assets", keys=(0.0,), mover_keys=(0.0,))
    result = CliRunner().invoke(cli, ["batch", str(SOURCE), "-t", str(target), "-o", str(tmp_path / "out"),
                                      "--layer", "--jobs", "1", "-q"])  # fmt: skip
    assert result.exit_code == 0, result.output
    from pxr import Sdf

    layer = Sdf.Layer.FindOrOpen(str(tmp_path / "out" / "source_walk.usdc"))
    assert list(layer.subLayerPaths) == ["../assets/figure.usdz"]
    out = tmp_path / "out" / "source_walk.usdc"
    assert _unresolved(out) == [] and usd.read_asset(out).animation_path == f"{SKELETON}/RetargetedAnimation"
    assert usd.read_asset(out).animation.num_frames == 151 and out.stat().st_size < 200_000


def _write_bvh(path, scale_to_units: float = 100.0) -> None:
    """The sample source skeleton as a BVH in centimetres (``scale_to_units`` units per metre), 3 still
    frames."""
    from retarget.samples import source_skeleton

    skel = source_skeleton()
    pos = skel.rest_positions("skeleton") * scale_to_units
    lines = ["HIERARCHY"]
    order = []

    def emit(j: int, depth: int) -> None:
        pad = "  " * depth
        off = pos[j] - (pos[skel.parents[j]] if skel.parents[j] >= 0 else 0.0)
        kind = "ROOT" if skel.parents[j] < 0 else "JOINT"
        lines.append(f"{pad}{kind} {skel.names[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {off[0]:.4f} {off[1]:.4f} {off[2]:.4f}")
        chans = "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" if kind == "ROOT" else (
            "3 Zrotation Xrotation Yrotation")  # fmt: skip
        lines.append(f"{pad}  CHANNELS {chans}")
        order.append(j)
        kids = skel.children[j]
        for c in kids:
            emit(c, depth + 1)
        if not kids:
            lines.append(f"{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 {0.05 * scale_to_units:.4f} 0\n{pad}  }}")
        lines.append(f"{pad}}}")

    emit(0, 0)
    values = [*pos[0], *([0.0] * (3 + 3 * (len(order) - 1)))]
    lines += ["MOTION", "Frames: 3", "Frame Time: 0.0333333"] + [" ".join(f"{v:.4f}" for v in values)] * 3
    path.write_text("\n".join(lines) + "\n")


def test_bvh_units_on_every_command(tmp_path):
    bvh = tmp_path / "clip.bvh"
    _write_bvh(bvh)
    guessed = CliRunner().invoke(cli, ["inspect", str(bvh)])
    assert guessed.exit_code == 0, guessed.output
    assert "metres per unit  0.01 (guessed from the skeleton's height" in guessed.output
    assert "up axis          Y (BVH has none: taken as Y-up)" in guessed.output
    given = CliRunner().invoke(cli, ["inspect", str(bvh), "--meters-per-unit", "0.02"])
    assert "metres per unit  0.02 (given)" in given.output
    info = json.loads(CliRunner().invoke(cli, ["inspect", "--json", str(bvh), "--meters-per-unit", "0.02"]).output)
    small = json.loads(CliRunner().invoke(cli, ["inspect", "--json", str(bvh)]).output)
    assert info["meters_per_unit_source"] == "given" and small["meters_per_unit_source"] == "guessed"
    assert info["skeletons"][0]["height_m"] == pytest.approx(2 * small["skeletons"][0]["height_m"], rel=1e-3)
    usd_file = tmp_path / "a.usda"
    bad = CliRunner().invoke(cli, ["inspect", str(SOURCE), "--meters-per-unit", "0.01"])
    assert bad.exit_code == 1 and "applies to BVH files" in bad.output
    assert not usd_file.exists()

    target = SAMPLE_DATA / "target_character.usda"
    cfg = tmp_path / "map.toml"
    mapped = CliRunner().invoke(cli, ["map", str(bvh), str(target), "-o", str(cfg), "--meters-per-unit", "0.02"])
    assert mapped.exit_code == 0, mapped.output
    height = 2 * small["skeletons"][0]["height_m"]
    assert f"BVH, {len(info['skeletons'][0]['hierarchy'])} joints, {height:.2f} m tall" in cfg.read_text()
    scales = []
    for mpu in ("0.01", "0.02"):
        rep = tmp_path / f"rep{mpu}.json"
        out = tmp_path / f"out{mpu}.usda"
        run = CliRunner().invoke(cli, ["run", str(bvh), str(target), "-o", str(out), "--report", str(rep), "-q",
                                       "--meters-per-unit", mpu])  # fmt: skip
        assert run.exit_code == 0, run.output
        scales.append(json.loads(rep.read_text())["scale"])
    assert scales[0] == pytest.approx(2 * scales[1], rel=1e-3)
    out_dir = tmp_path / "batch"
    b = CliRunner().invoke(cli, ["batch", str(bvh), "-t", str(target), "-o", str(out_dir), "--jobs", "1", "-q",
                                 "--meters-per-unit", "0.02"])  # fmt: skip
    assert b.exit_code == 0, b.output
    assert (out_dir / "clip.usdc").is_file()
