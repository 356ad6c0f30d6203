"""Defects found reviewing session 6's changes (virtual toes, the quaternion forward kinematics, the labeller, the
root-motion warning), each driven as a user would: the ``retarget`` CLI in a subprocess on built variants."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import variants as V
from test_viz import Rrd

from retarget.io import load
from retarget.samples import sample_paths

FRAMES = 40


def _cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "CI": "1", "NUMBA_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "retarget_cli", *args], capture_output=True, text=True, env=env)


def test_the_recording_draws_a_toeless_source_without_its_virtual_toes(tmp_path):
    """The virtual toes (:mod:`retarget.virtual_toes`) are the solve's: the recording's source figure is the
    source file's skeleton, joint for joint (it drew two ``*_toe`` joints the file does not have)."""
    walk = V.load_sources(FRAMES)[0]
    src = V.write_usd(V.remove_parts(walk, ("toe",), "no_toes"), tmp_path / "walk_no_toes.usda")
    names = list(load(src).skeleton.names)
    out, rrd = tmp_path / "out.usda", tmp_path / "out.rrd"
    done = _cli("run", str(src), str(sample_paths()["target_character"]), "-o", str(out), "--rrd", str(rrd), "-q",
                "--frames", "5:30")  # fmt: skip
    assert done.returncode == 0, done.stderr
    rec = Rrd(rrd)
    assert list(rec.static("world/source/skeleton/joints", "Points3D:labels")) == names
    _, rows = rec.temporal("world/source/skeleton/joints", "Points3D:positions")
    assert len(rows) == 25 and all(np.asarray(r).size == 3 * len(names) for r in rows)
