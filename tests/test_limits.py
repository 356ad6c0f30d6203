"""The edges of what is accepted: extreme units, 1 and 100,000 frames, 1 and 500 joints, unreachable goals,
a file with several skeletons. Each either works or says clearly why not."""

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLE_DATA

import retarget
from retarget.animation import Animation
from retarget.config import Config, EffectorConfig, SolverConfig
from retarget.io import load, usd
from retarget.rotations import quat_from_axis_angle
from retarget.skeleton import Skeleton
from retarget_cli.main import cli

SOURCE = SAMPLE_DATA / "source_walk.usda"
ROBOT = SAMPLE_DATA / "target_robot.usda"


@pytest.mark.parametrize("mpu", [0.001, 1000.0])
def test_millimetres_and_kilometres_give_the_same_retarget(tmp_path, mpu):
    clip = load(SOURCE).animation.frames(0, 30)
    sk = clip.skeleton
    scaled = Skeleton(sk.joint_paths, sk.parents, sk.rest_translations, sk.rest_rotations, sk.skeleton_to_world,
                      mpu, sk.up_axis, sk.prim_path)  # fmt: skip
    path = usd.write_asset(tmp_path / "clip.usda", scaled, Animation(scaled, clip.translations, clip.rotations,
                           clip.time_codes, clip.time_codes_per_second))  # fmt: skip
    assert usd.read_asset(path).info.meters_per_unit == mpu
    a = retarget.retarget(SOURCE, ROBOT, frames=(0, 30))
    b = retarget.retarget(path, ROBOT)
    np.testing.assert_allclose(b.animation.world_positions(), a.animation.world_positions(), atol=1e-4)


def test_one_frame_clip(tmp_path):
    out = tmp_path / "one.usda"
    result = CliRunner().invoke(cli, ["run", str(SOURCE), str(ROBOT), "-o", str(out), "--frames", "40:41", "-q"])
    assert result.exit_code == 0, result.output
    anim = usd.read_animation(out)
    assert anim.num_frames == 1 and anim.time_codes[0] == 40


def _chain(n: int, length: float = 0.05) -> Skeleton:
    """A vertical chain of ``n`` joints with side branches every 10 joints (a tree, not a line)."""
    names, parents, offsets = [], [], []
    for k in range(n):
        names.append(f"j{k}")
        if k == 0:
            parents.append(-1)
            offsets.append([0, 1.0, 0])
        elif k % 10 == 0 and k > 10:
            parents.append(k - 5)
            offsets.append([length, 0, 0])
        else:
            parents.append(k - 1)
            offsets.append([0, length, 0])
    return Skeleton.from_offsets(names, parents, np.array(offsets))


def _config(*pairs, iterations=20) -> Config:
    effs = tuple(EffectorConfig(target=t, source=s, depth_falloff=1.0) for t, s in pairs)
    return Config(solver=SolverConfig(iterations=iterations), effectors=effs)


def _bent(skel: Skeleton, frames: int) -> Animation:
    j = skel.num_joints
    seconds = np.arange(frames) / 60.0
    angles = 0.5 / j * np.sin(2 * np.pi * 0.5 * seconds)[:, None] * np.ones(j)  # a slow sway
    rot = quat_from_axis_angle(np.array([0, 0, 1.0]), angles)
    trans = np.broadcast_to(skel.rest_translations, (frames, j, 3))
    return Animation(skel, trans, rot, np.arange(frames, dtype=float), 60)


def test_one_joint_skeleton():
    skel = Skeleton.from_offsets(["root"], [-1], np.zeros((1, 3)))
    clip = _bent(skel, 10)
    result = retarget.retarget(clip, skel, _config(("root", "root")))
    assert result.animation.num_frames == 10
    assert np.all(np.isfinite(result.animation.rotations))


def test_five_hundred_joints(tmp_path):
    skel = _chain(500)
    path = usd.write_asset(tmp_path / "big.usdc", skel, _bent(skel, 5))
    info = CliRunner().invoke(cli, ["inspect", "--json", str(path)])
    assert info.exit_code == 0 and '"joints": 500' in info.output
    clip = load(path).animation
    result = retarget.retarget(clip, skel, _config(("j499", "j499"), ("j250", "j250"), ("j0", "j0")))
    assert result.animation.num_frames == 5
    assert result.report["position_error_mm"]["max"] < 5.0


def test_hundred_thousand_frames(tmp_path):
    skel = _chain(8, length=0.2)
    clip = _bent(skel, 100_000)
    path = usd.write_asset(tmp_path / "long.usdc", skel, clip)
    result = retarget.retarget(path, skel, _config(("j7", "j7"), ("j0", "j0"), iterations=5))
    assert result.animation.num_frames == 100_000
    assert np.all(np.isfinite(result.animation.rotations))
    assert result.report["position_error_mm"]["mean"] < 1.0


def test_goals_far_out_of_reach_stay_finite():
    clip = load(SOURCE).animation.frames(0, 20)
    tgt = load(ROBOT).skeleton
    from dataclasses import replace

    from retarget.automap import auto_map, default_config

    cfg = default_config(auto_map(clip.skeleton, tgt), clip.skeleton, tgt)
    cfg = replace(cfg, retarget=replace(cfg.retarget, scale=50.0, proportions="uniform"))
    result = retarget.retarget(clip, tgt, cfg)
    assert np.all(np.isfinite(result.animation.rotations)) and np.all(np.isfinite(result.animation.translations))
    np.testing.assert_allclose(np.linalg.norm(result.animation.rotations, axis=-1), 1.0, atol=1e-9)
    assert result.report["constraint_violation_deg"]["max"] < 0.01


def test_several_skeletons_need_a_choice(tmp_path):
    from pxr import Usd, UsdGeom

    # a new stage referencing the robot twice: editing the robot's own layer would change it for every later
    # test in this process (USD shares open layers)
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    for name in ("Robot", "Second"):
        stage.DefinePrim(f"/{name}").GetReferences().AddReference(str(ROBOT.resolve()), "/Robot")
    two = tmp_path / "two.usda"
    stage.Flatten().Export(str(two))
    result = CliRunner().invoke(cli, ["run", str(SOURCE), str(two), "-o", str(tmp_path / "o.usda")])
    assert result.exit_code == 1 and "choose one of: /Robot/Skeleton, /Second/Skeleton" in result.output
    ok = CliRunner().invoke(cli, ["run", str(SOURCE), str(two), "-o", str(tmp_path / "o.usda"),
                                  "--target-skeleton", "/Second/Skeleton", "--frames", "0:3", "-q"])  # fmt: skip
    assert ok.exit_code == 0, ok.output


def test_effector_without_weights_is_refused(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text('version = 1\n[[effector]]\ntarget = "pelvis"\nsource = "Hips"\nposition_weight = 0\n'
                   "orientation_weight = 0\n")  # fmt: skip
    result = CliRunner().invoke(cli, ["run", str(SOURCE), str(ROBOT), "-o", str(tmp_path / "o.usda"), "-c", str(cfg)])
    assert result.exit_code == 1 and "both 0" in result.output
