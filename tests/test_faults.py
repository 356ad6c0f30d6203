"""Faults around a run: a full disk, a folder that refuses writes, Ctrl-C during `run` and `batch`.

Nothing half-written, inputs untouched, an interrupted batch resumes with --skip-existing.
"""

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import CMU_BVH, SAMPLE_DATA

from retarget.io import usd

SOURCE = SAMPLE_DATA / "source_walk.usda"
ROBOT = SAMPLE_DATA / "target_robot.usda"
ROOT = Path(__file__).resolve().parents[1]


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "retarget_cli", *map(str, args)], capture_output=True, text=True,
                          env={**os.environ, "CI": "1"}, cwd=ROOT, **kw)  # fmt: skip


def test_full_disk_leaves_nothing(tiny_disk):
    proc = _cli("run", SOURCE, ROBOT, "-o", tiny_disk / "out.usda", "--report", tiny_disk / "r.json")
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "could not write" in lines[0] and "Traceback" not in proc.stderr
    assert os.listdir(tiny_disk) == []


def test_folder_that_refuses_writes(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    if os.geteuid() == 0:
        if subprocess.run(["chattr", "+i", str(locked)], capture_output=True).returncode:
            pytest.skip("chattr +i is not available")
    else:
        locked.chmod(0o500)
    try:
        proc = _cli("run", SOURCE, ROBOT, "-o", locked / "out.usda")
        assert proc.returncode == 1
        assert "not writable" in proc.stderr or "could not write" in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1
        assert os.listdir(locked) == []
    finally:
        subprocess.run(["chattr", "-i", str(locked)], capture_output=True)
        locked.chmod(0o700)


def _default_sigint() -> None:
    """Ctrl+C as a terminal delivers it: a test run started in the background by a shell inherits SIGINT ignored."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupt_after(args, seconds: float):
    proc = subprocess.Popen([sys.executable, "-m", "retarget_cli", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "CI": "1"}, cwd=ROOT,
                            preexec_fn=_default_sigint)  # fmt: skip
    time.sleep(seconds)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err


def test_ctrl_c_during_run(tmp_path):
    if not CMU_BVH.exists():
        pytest.skip("the CMU clip is not beside the project")
    cfg = tmp_path / "slow.toml"
    # many passes per frame, so the solve is still running when the signal comes
    mapped = _cli("map", CMU_BVH, ROBOT, "-o", cfg)
    assert mapped.returncode == 0, mapped.stderr
    text = re.sub(r"(?m)^(# )?iterations = .*$", "iterations = 2000", cfg.read_text())
    cfg.write_text(re.sub(r"(?m)^(# )?tolerance = .*$", "tolerance = 0.0", text))
    source = tmp_path / "clip.bvh"
    shutil.copy(CMU_BVH, source)
    before = source.read_bytes()
    code, _, err = _interrupt_after(["run", source, ROBOT, "-o", tmp_path / "out.usda", "-c", cfg,
                                     "--report", tmp_path / "r.json"], 4.0)  # fmt: skip
    assert code == -signal.SIGINT, err  # ended by the signal, as a shell loop around it needs (status 130)
    assert "Interrupted" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.bvh", "slow.toml"]
    assert source.read_bytes() == before


def test_ctrl_c_during_batch_then_resume(tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    for k in range(6):
        shutil.copy(SOURCE, lib / f"clip_{k}.usda")
    out = tmp_path / "out"
    code, _, err = _interrupt_after(["batch", lib, "--target", ROBOT, "--out-dir", out, "--jobs", "2"], 6.0)
    assert code in (0, -signal.SIGINT), err  # 0 only if the whole batch beat the signal
    assert "Traceback" not in err
    done = sorted(out.glob("*.usdc")) if out.exists() else []
    for p in done:  # every file there is whole
        assert usd.read_animation(p).num_frames == 151
    assert not [p for p in (out.iterdir() if out.exists() else []) if ".partial" in p.name]
    resumed = _cli("batch", lib, "--target", ROBOT, "--out-dir", out, "--jobs", "2", "--skip-existing")
    assert resumed.returncode == 0, resumed.stderr
    assert f"{6 - len(done)} retargeted, {len(done)} skipped, 0 failed" in resumed.stdout
    assert len(list(out.glob("*.usdc"))) == 6
