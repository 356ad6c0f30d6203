"""`retarget view ... --rrd`, driven through click's CliRunner (the viewer itself is never spawned here)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLE_DATA, small_skeleton, wavy_animation
from test_viz import Rrd

from retarget.io import usd
from retarget_cli.main import cli


def _clip(tmp_path, name="clip.usda", up_axis="Y", mpu=1.0):
    skel = small_skeleton(up_axis=up_axis, mpu=mpu)
    return usd.write_asset(tmp_path / name, skel, wavy_animation(skel, 8))


def test_view_writes_a_recording(tmp_path):
    a, b = _clip(tmp_path, "a.usda"), _clip(tmp_path, "b.usdc", "Z", 0.01)
    out = tmp_path / "out.rrd"
    result = CliRunner().invoke(cli, ["view", str(a), str(b), "--rrd", str(out)])
    assert result.exit_code == 0, result.output
    assert result.output == f"wrote {out}\n"
    rrd = Rrd(out)
    assert {"world/a/skeleton/joints", "world/b/skeleton/joints", "world/ground"} <= rrd.entities
    assert not any(e.endswith("/axes") for e in rrd.entities)
    frames, joints = rrd.temporal("world/b/skeleton/joints", "Points3D:positions")
    np.testing.assert_array_equal(frames, np.arange(8))
    expected = usd.read_asset(b).animation.world_positions()[7]
    np.testing.assert_allclose(joints[7].reshape(-1, 3), expected, atol=1e-6)


def test_view_axes(tmp_path):
    out = tmp_path / "out.rrd"
    result = CliRunner().invoke(cli, ["view", str(_clip(tmp_path)), "--rrd", str(out), "--axes"])
    assert result.exit_code == 0, result.output
    assert "world/clip/skeleton/axes" in Rrd(out).entities


def test_view_bad_input_one_line_exit_1_nothing_written(tmp_path):
    clip = _clip(tmp_path)
    (tmp_path / "bad.usda").write_text("not usd at all")
    cases = [
        ([str(tmp_path / "missing.usda")], "out.rrd", "no such file"),
        ([str(clip), str(tmp_path / "bad.usda")], "out.rrd", "not a readable USD file"),
        ([str(clip)], "out.usda", "must end in .rrd"),
        ([str(clip)], "nowhere/out.rrd", "does not exist"),
    ]
    before = set(tmp_path.iterdir())
    for files, out, message in cases:
        result = CliRunner().invoke(cli, ["view", *files, "--rrd", str(tmp_path / out)])
        assert result.exit_code == 1, (files, result.output)
        assert message in result.output and result.output.count("\n") == 1, result.output
    assert set(tmp_path.iterdir()) == before


def test_view_needs_a_file():
    result = CliRunner().invoke(cli, ["view"])
    assert result.exit_code == 1 and "Missing argument" in result.output


def test_view_bvh(cmu_bvh, tmp_path):
    out = tmp_path / "cmu.rrd"
    result = CliRunner().invoke(cli, ["view", str(cmu_bvh), "--rrd", str(out)])
    assert result.exit_code == 0, result.output
    rrd = Rrd(out)
    frames, joints = rrd.temporal("world/cmu_01_01/skeleton/joints", "Points3D:positions")
    assert len(frames) == 2752 and joints[0].size == 31 * 3
    seconds, _ = rrd.temporal("world/cmu_01_01/skeleton/joints", "Points3D:positions", "time")
    np.testing.assert_allclose(seconds[-1], 2751 / 120, atol=1e-6)  # 120 fps


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_viewer_that_cannot_start_is_one_line_and_leaves_nothing(monkeypatch):
    """Without a display the rerun viewer exits at once: say so in one error, quickly, instead of waiting for it
    (or failing later in rerun's connection code)."""
    import time

    from retarget.errors import RetargetError
    from retarget.viz.viewer import start_viewer

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("CI", "1")
    started = time.monotonic()
    with pytest.raises(RetargetError, match="rerun viewer"):
        start_viewer(_free_port(), timeout=30.0)
    assert time.monotonic() - started < 25.0


def test_view_without_a_display_exits_1_with_one_line(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run([sys.executable, "-m", "retarget_cli", "view", str(SAMPLE_DATA / "source_walk.usda")],
                          env={**env, "CI": "1"}, capture_output=True, text=True, timeout=120)  # fmt: skip
    if proc.returncode == 0:
        return  # a viewer was already listening on the port: nothing to refuse
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "rerun viewer" in proc.stderr
