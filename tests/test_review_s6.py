"""Defects found reviewing session 6's changes (virtual toes, the quaternion forward kinematics, the labeller, the
root-motion warning), each driven as a user would: the ``retarget`` CLI in a subprocess on built variants."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import variants as V
from test_viz import Rrd

from retarget.io import load
from retarget.rotations import quat_from_axis_angle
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


def _seated(v: V.Variant, thigh_deg: float, shin_deg: float, name: str) -> V.Variant:
    """``v`` with a seated rest: the thighs turned ``thigh_deg`` forward, the shins ``shin_deg`` back down."""
    _, left, _ = V._body_axes(v)
    turns = []
    for s in ("left", "right"):
        turns += [(v.roles[f"{s}_thigh"], quat_from_axis_angle(left, np.radians(-thigh_deg))),
                  (v.roles[f"{s}_shin"], quat_from_axis_angle(left, np.radians(shin_deg)))]  # fmt: skip
    return V.rest_turned(v, turns, name)


@pytest.mark.parametrize(("thigh", "shin"), [(90.0, 0.0), (90.0, 45.0)], ids=["floor", "car_seat"])
def test_a_target_whose_rest_sits_with_the_legs_forward_is_a_humanoid(tmp_path, thigh, shin):
    """The labeller's leg test (legs more than 115 degrees from the spine, seen from the hips) took a humanoid
    target seated on the floor (90 degrees) or in a car seat (112) for a quadruped: ``retarget run`` refused it
    as "not a humanoid", which the previous labeller did not. A spine upright in the world is a humanoid's, the
    quadruped's lies level (``test_a_non_humanoid_target_is_refused_in_one_line`` still refuses it)."""
    walk = V.load_sources(FRAMES)[0]
    target = V.write_usd(_seated(walk, thigh, shin, "seated"), tmp_path / "seated.usda", rest_only=True)
    source = V.write_usd(walk, tmp_path / "walk.usda")
    out = tmp_path / "out.usda"
    done = _cli("run", str(source), str(target), "-o", str(out), "-q", "--frames", "0:10")
    assert done.returncode == 0, done.stderr
    assert out.exists()


def test_a_long_toeless_bvh_stays_its_motion_table(tmp_path, monkeypatch):
    """A long BVH is held as its motion table (:class:`retarget.io.bvh.MotionTable`) and decoded a piece at a
    time; the virtual toes decoded the whole clip at once, to add their joints (on mapping and again on the run).
    The toes are now added to each piece decoded: the same output as the clip decoded first, and no more decodes of
    the whole clip than the same clip with its toes takes (here a piece's window spans the short clip)."""
    import retarget.io.bvh as bvh
    import retarget.pipeline as pipeline
    from retarget.pipeline import retarget

    walk = V.load_sources(None)[0]
    target = str(sample_paths()["target_character"])
    monkeypatch.setattr(pipeline, "LONG_FRAMES", 0)
    monkeypatch.setattr(pipeline, "PIECE_FRAMES", 64)
    toeless = V.write_bvh(V.remove_parts(walk, ("toe",), "no_toes"), tmp_path / "walk_no_toes.bvh")
    toed = V.write_bvh(walk, tmp_path / "walk.bvh")
    whole = retarget(str(toeless), target, recording=False)
    monkeypatch.setattr(bvh, "TABLE_FRAMES", 0)
    decode, rows = bvh.MotionTable._decode, []
    monkeypatch.setattr(bvh.MotionTable, "_decode", lambda self, frames: rows.append(len(self.table[frames]) ==
                        len(self.table)) or decode(self, frames))  # fmt: skip
    retarget(str(toed), target, recording=False)
    with_toes, rows[:] = sum(rows), []
    table = retarget(str(toeless), target, recording=False)
    assert sum(rows) == with_toes, (sum(rows), with_toes)
    assert np.abs(table.animation.rotations - whole.animation.rotations).max() < 1e-9
    assert np.abs(table.animation.translations - whole.animation.translations).max() < 1e-9


@pytest.mark.parametrize(("thigh", "shin"), [(90.0, 0.0), (90.0, 90.0)], ids=["floor", "chair"])
def test_a_source_whose_rest_sits_is_scaled_as_it_stands(tmp_path, thigh, shin):
    """A source rest seated on the floor (legs forward) stands neither as it is nor turned upright, so its
    reference is a standing frame of its motion; its leg length was still measured on the seated rest turned
    upright (the hips 0.07 m above the feet): scale 9.9 instead of 0.77, the output metres off. Now on that frame.
    A rest seated on a chair (thighs forward, shins down: the feet half a leg below the hips) is no standing pose
    either (it was taken as one, and the output was 962 mm off)."""
    walk = V.load_sources(FRAMES)[0]
    target = str(sample_paths()["target_character"])
    scales = []
    for name, v in (("walk", walk), ("seated", _seated(walk, thigh, shin, "seated"))):
        source, report = V.write_usd(v, tmp_path / f"{name}.usda"), tmp_path / f"{name}.json"
        done = _cli("run", str(source), target, "-o", str(tmp_path / f"{name}.out.usda"), "--report", str(report),
                    "-q")  # fmt: skip
        assert done.returncode == 0, done.stderr
        scales.append(json.loads(report.read_text())["scale"])
    assert abs(scales[1] - scales[0]) < 0.01 * scales[0], scales
