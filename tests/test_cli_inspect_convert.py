"""`retarget inspect` and `retarget convert`, driven through click's CliRunner and a real subprocess."""

import json
import os
import subprocess
import sys

from click.testing import CliRunner
from conftest import small_skeleton, wavy_animation

from retarget.io import usd
from retarget_cli.main import cli


def test_inspect_table_and_json(tmp_path):
    skel = small_skeleton(up_axis="Z", mpu=0.01)
    path = usd.write_asset(tmp_path / "a.usda", skel, wavy_animation(skel))
    result = CliRunner().invoke(cli, ["inspect", str(path)])
    assert result.exit_code == 0, result.output
    assert "skeleton /Root/Skeleton: 7 joints" in result.output
    assert "12 frames" in result.output and "up axis          Z" in result.output
    assert "  3    LeftUpLeg\n      4      LeftLeg" in result.output  # indented under LeftUpLeg
    result = CliRunner().invoke(cli, ["inspect", "--json", str(path)])
    info = json.loads(result.output)
    assert info["skeletons"][0]["frames"] == 12 and info["meters_per_unit"] == 0.01


def test_convert_cmu_then_inspect(cmu_bvh, tmp_path):
    out = tmp_path / "cmu.usda"
    result = CliRunner().invoke(cli, ["convert", str(cmu_bvh), str(out)])
    assert result.exit_code == 0, result.output
    assert "31 joints, 2752 frames at 120 fps" in result.output
    info = json.loads(CliRunner().invoke(cli, ["inspect", "--json", str(out)]).output)
    assert info["time_codes_per_second"] == 120 and info["skeletons"][0]["frames"] == 2752
    assert usd.validate(out) == []
    # refuses to overwrite without --force
    result = CliRunner().invoke(cli, ["convert", str(cmu_bvh), str(out)])
    assert result.exit_code == 1 and "exists" in result.output


def test_inspect_bvh(cmu_bvh):
    result = CliRunner().invoke(cli, ["inspect", "--json", str(cmu_bvh)])
    info = json.loads(result.output)
    assert info["format"] == "bvh" and info["skeletons"][0]["joints"] == 31


def _run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "retarget_cli", *args], capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, "CI": "1"})  # fmt: skip


def test_bad_input_one_line_exit_1(tmp_path):
    (tmp_path / "bad.usda").write_text("not usd at all")
    (tmp_path / "bad.bvh").write_text("HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 2 Xrotation\n}\n")
    (tmp_path / "noskel.usda").write_text('#usda 1.0\n(\n upAxis = "Y"\n metersPerUnit = 1\n)\ndef Xform "A" {}\n')
    cases = [
        (["inspect", str(tmp_path / "missing.usd")], "no such file"),
        (["inspect", str(tmp_path / "bad.usda")], "not a readable USD file"),
        (["inspect", str(tmp_path / "noskel.usda")], "no UsdSkel Skeleton prim"),
        (["convert", str(tmp_path / "bad.bvh"), str(tmp_path / "o.usda")], "declares 2 channels"),
    ]
    for args, message in cases:
        proc = _run(*args)
        assert proc.returncode == 1, (args, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0] and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "o.usda").exists()


def test_usage_error_exit_1():
    proc = _run("inspect")
    assert proc.returncode == 1 and "Missing argument" in proc.stderr


def test_help_is_fast_and_lists_commands():
    proc = _run("--help")
    assert proc.returncode == 0 and "inspect" in proc.stdout and "convert" in proc.stdout
    # heavy modules are not imported just to show help
    code = "import sys; from retarget_cli.main import cli; import click.testing as t; "
    code += "t.CliRunner().invoke(cli, ['--help']);"
    code += "print(sorted(m for m in ('pxr', 'numba', 'rerun', 'trimesh') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip()
    assert out == "[]"
