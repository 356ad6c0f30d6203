"""Long clips (issue 19 point 4): the chunked world-pose path gives exactly the values of the whole-clip one.

A 20x repeat of the sample walk is retargeted through ``retarget run`` (click's CliRunner) twice: once as today,
once with :data:`retarget.animation.KEEP_WORLD_BYTES` at 0 and a 97-frame :data:`retarget.skeleton.POSE_CHUNK`,
so that every world pose (clip, goals, post-solve steps, output) is computed chunk by chunk. The USD files and the
reports (less their timings) must be the same.
"""

from __future__ import annotations

import json

import numpy as np
from click.testing import CliRunner
from conftest import SAMPLE_DATA

import retarget.animation as animation
import retarget.skeleton as skeleton
from retarget.io import load
from retarget.io.usd import write_asset
from retarget_cli.main import cli


def _timeless(value):
    """The report without its wall and CPU figures (they differ run to run)."""
    if isinstance(value, dict):
        return {k: _timeless(v) for k, v in value.items() if "second" not in k and "per_s" not in k}
    if isinstance(value, list):
        return [_timeless(v) for v in value]
    return value


def test_world_pose_chunks_match_whole(monkeypatch):
    clip = load(SAMPLE_DATA / "source_walk.usda").animation
    whole_pos, whole_rot = clip.world_pose()
    monkeypatch.setattr(animation, "KEEP_WORLD_BYTES", 0)
    fresh = clip.at(slice(None))  # nothing kept yet
    pos, rot = fresh.world_pose(chunk=7)
    assert np.array_equal(pos, whole_pos) and np.array_equal(rot, whole_rot)
    assert np.array_equal(fresh.world_positions(), whole_pos)
    assert not fresh.__dict__.get("_kept_world")  # a long clip keeps none of its transforms


def test_chunked_long_clip_gives_the_same_outputs(tmp_path, monkeypatch):
    clip = load(SAMPLE_DATA / "source_walk.usda").animation
    n = 20
    reps = np.tile(np.arange(clip.num_frames), n)
    long = clip._with(clip.time_codes[0] + np.arange(len(reps), dtype=np.float64), clip.translations[reps],
                      clip.rotations[reps], None, None)  # fmt: skip
    source = tmp_path / "long_walk.usda"
    write_asset(source, long.skeleton, long)
    target = SAMPLE_DATA / "target_character.usda"

    def run(name: str) -> tuple[bytes, dict]:
        out, rep = tmp_path / f"{name}.usda", tmp_path / f"{name}.json"
        done = CliRunner().invoke(cli, ["run", str(source), str(target), "-o", str(out), "--report", str(rep)])
        assert done.exit_code == 0, done.output
        return out.read_bytes(), _timeless(json.loads(rep.read_text()))

    usd, report = run("whole")
    assert report["frames"] == n * clip.num_frames
    monkeypatch.setattr(animation, "KEEP_WORLD_BYTES", 0)
    monkeypatch.setattr(skeleton, "POSE_CHUNK", 97)
    chunked_usd, chunked_report = run("chunked")
    assert chunked_report == report
    assert chunked_usd.replace(b"chunked", b"whole") == usd
