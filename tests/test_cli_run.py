"""`retarget run` and `retarget demo` as a user runs them: real files in, real files out."""

import json
import os
import subprocess
import sys

import numpy as np
from click.testing import CliRunner
from conftest import SAMPLE_DATA

from retarget.io import usd
from retarget_cli.main import cli

SOURCE = SAMPLE_DATA / "source_walk.usda"
CHARACTER = SAMPLE_DATA / "target_character.usda"
ROBOT = SAMPLE_DATA / "target_robot.usda"


def test_run_writes_usd_report_and_recording(tmp_path):
    out, rep, rrd = tmp_path / "walk.usda", tmp_path / "walk.json", tmp_path / "walk.rrd"
    result = CliRunner().invoke(
        cli, ["run", str(SOURCE), str(CHARACTER), "-o", str(out), "--report", str(rep), "--rrd", str(rrd)]
    )
    assert result.exit_code == 0, result.output
    assert "151 frames" in result.output and "effector error" in result.output and "joint limits" in result.output
    report = json.loads(rep.read_text())
    assert report["frames"] == 151 and len(report["effectors"]) >= 15
    for key in ("position_error_mm", "position_error_pct_height", "orientation_error_deg", "constraint_violation_deg"):
        assert {"mean", "max"} <= set(report[key])
    # the output drops into the target asset: its SkelRoot, skeleton, mesh and skin binding, plus the animation
    asset = usd.read_asset(out)
    assert asset.skeleton.prim_path == "/Character/Skeleton" and len(asset.meshes) == 1
    assert asset.animation.num_frames == 151 and asset.info.up_axis == "Z" and asset.info.meters_per_unit == 0.01
    assert asset.animation.time_codes_per_second == 30
    assert usd.validate(out) == []
    assert rrd.stat().st_size > 10_000


def test_run_frames_and_config_from_map(tmp_path):
    cfg = tmp_path / "robot.toml"
    assert CliRunner().invoke(cli, ["map", str(SOURCE), str(ROBOT), "-o", str(cfg)]).exit_code == 0
    out = tmp_path / "robot.usdc"
    result = CliRunner().invoke(cli, ["run", str(SOURCE), str(ROBOT), "-o", str(out), "-c", str(cfg),
                                      "--frames", "30:90", "--quiet"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert result.output == ""
    anim = usd.read_animation(out)
    assert anim.num_frames == 60 and anim.time_codes[0] == 30


def test_python_api_matches_cli(tmp_path):
    import retarget

    result = retarget.retarget(SOURCE, ROBOT, frames=(0, 20))
    out = tmp_path / "cli.usda"
    CliRunner().invoke(cli, ["run", str(SOURCE), str(ROBOT), "-o", str(out), "--frames", "0:20", "-q"])
    np.testing.assert_allclose(usd.read_animation(out).world_positions(), result.animation.world_positions(), atol=1e-5)


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "retarget_cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env={**os.environ, "CI": "1"})  # fmt: skip


def test_run_bad_input_one_line_nothing_written(tmp_path):
    bad_cfg = tmp_path / "bad.toml"
    bad_cfg.write_text("version = 1\n[solver]\niterations = -3\n")
    src_copy = tmp_path / "src.usda"
    src_copy.write_bytes(SOURCE.read_bytes())
    before = src_copy.read_bytes()
    cases = [
        (["run", tmp_path / "none.usda", CHARACTER, "-o", tmp_path / "o.usda"], "no such file"),
        (["run", src_copy, CHARACTER, "-o", tmp_path / "o.txt"], "output must end in"),
        (["run", src_copy, CHARACTER, "-o", src_copy, "--force"], "refusing to overwrite an input"),
        (["run", src_copy, CHARACTER, "-o", tmp_path / "o.usda", "-c", bad_cfg], "solver.iterations"),
        (["run", src_copy, CHARACTER, "-o", tmp_path / "o.usda", "--frames", "200:300"], "empty"),
        (["run", src_copy, CHARACTER, "-o", tmp_path / "o.usda", "--rrd", tmp_path / "no" / "x.rrd"], "does not exist"),
        (["run", CHARACTER, CHARACTER, "-o", tmp_path / "o.usda"], "no animation"),
    ]
    for args, message in cases:
        proc = _cli(*args)
        assert proc.returncode == 1, (args, proc.stdout, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], (args, proc.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "src.usda"]
    assert src_copy.read_bytes() == before


def test_run_refuses_to_overwrite_without_force(tmp_path):
    out = tmp_path / "o.usda"
    out.write_text("keep me")
    result = CliRunner().invoke(cli, ["run", str(SOURCE), str(ROBOT), "-o", str(out), "--frames", "0:5"])
    assert result.exit_code == 1 and "exists" in result.output and out.read_text() == "keep me"


def test_demo_end_to_end(tmp_path):
    proc = _cli("demo", "--out", tmp_path / "demo")
    assert proc.returncode == 0, proc.stderr
    names = sorted(p.name for p in (tmp_path / "demo").iterdir())
    assert names == sorted(
        f"walk_on_{t}.{ext}" for t in ("character", "robot") for ext in ("usda", "rrd", "report.json")
    )
    assert "rerun" in proc.stdout
    for t in ("character", "robot"):
        assert usd.validate(tmp_path / "demo" / f"walk_on_{t}.usda") == []
