"""Long clips (issue 19 point 4): the chunked world-pose path gives exactly the values of the whole-clip one, and a
clip retargeted in pieces (forced small: 256 frames, a boundary inside a foot contact) the whole clip's output.

A 20x repeat of the sample walk is retargeted through ``retarget run`` (click's CliRunner) twice: once as today,
once with :data:`retarget.animation.KEEP_WORLD_BYTES` at 0 and a 97-frame :data:`retarget.skeleton.POSE_CHUNK`,
so that every world pose (clip, goals, post-solve steps, output) is computed chunk by chunk. The USD files and the
reports (less their timings) must be the same.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
from click.testing import CliRunner
from conftest import SAMPLE_DATA

import retarget.animation as animation
import retarget.pipeline as pipeline
import retarget.skeleton as skeleton
from retarget.automap import auto_map, default_config
from retarget.io import load
from retarget.io.usd import write_asset
from retarget.pipeline import retarget
from retarget.rotations import quat_angle_between, quat_normalize
from retarget_cli.main import cli


def _timeless(value):
    """The report without its wall and CPU figures (they differ run to run)."""
    if isinstance(value, dict):
        return {k: _timeless(v) for k, v in value.items() if "second" not in k and "per_s" not in k}
    if isinstance(value, list):
        return [_timeless(v) for v in value]
    return value


def _same_report(a, b) -> bool:
    """Two reports (:func:`_timeless`) the same, a number within one unit of its last written digit: a figure
    that lies on a rounding boundary (55.565 mm, held in float32 in pieces: 3e-6 mm off) may round either way."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same_report(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(_same_report(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float | int) and not isinstance(b, bool):
        written = [repr(float(v)) for v in (a, b)]
        if any("e" in w or "n" in w for w in written):  # 1e-05, inf, nan: as written
            return written[0] == written[1]
        digits = max(len(w.partition(".")[2]) for w in written)
        return abs(a - b) <= 10.0**-digits * 1.000001
    return a == b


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


# --- a long clip in pieces (retarget.pipeline.Retargeter._run_in_pieces) -------------------------------------------
def _repeat(clip, reps: np.ndarray):
    """``clip``'s frames ``reps`` (indices) as a new clip, one time code per frame."""
    return clip._with(clip.time_codes[0] + np.arange(len(reps), dtype=np.float64), clip.translations[reps],
                      clip.rotations[reps], None, None)  # fmt: skip


def _whole_and_pieces(monkeypatch, source, target, config=None, piece=256):
    """``retarget`` on the whole clip, then with every clip cut into ``piece``-frame pieces."""
    whole = retarget(source, target, config)
    with monkeypatch.context() as m:
        m.setattr(pipeline, "LONG_FRAMES", 0)
        m.setattr(pipeline, "PIECE_FRAMES", piece)
        parts = retarget(source, target, config)
    return whole, parts


def _same(whole, parts, piece: int) -> None:
    """The two results within 1e-6 m and 1e-4 degrees, their reports (less timings) the same, and a piece boundary
    inside a source foot contact."""
    a, b = whole.animation, parts.animation
    assert np.abs(a.translations - b.translations).max() < 1e-6
    assert np.degrees(quat_angle_between(a.rotations, quat_normalize(np.float64(b.rotations)))).max() < 1e-4
    # a long clip's errors and violations are held in float32 (6e-8 of themselves)
    assert np.allclose(whole.position_error, parts.position_error, rtol=1e-6, atol=1e-9)
    assert np.allclose(whole.violation, parts.violation, rtol=0, atol=1e-6)
    assert np.abs(whole.reached_positions - parts.reached_positions).max() < 1e-6
    assert np.array_equal(whole.goals.source_contact, parts.goals.source_contact)
    assert (whole.goals.ground, whole.goals.source_ground, whole.goals.floor) == (
        parts.goals.ground, parts.goals.source_ground, parts.goals.floor)  # fmt: skip
    assert np.abs(whole.goals.positions - parts.goals.positions).max() < 1e-6
    assert whole.ground == parts.ground == whole.goals.ground
    assert _same_report(_timeless(parts.report.to_json()), _timeless(whole.report.to_json()))
    contact = whole.goals.source_contact.any(axis=1)
    cuts = np.arange(piece, a.num_frames, piece)
    assert len(cuts) and np.any(contact[cuts] & contact[cuts - 1]), "no piece boundary inside a contact"


def test_cmu_in_pieces_gives_the_whole_clips_output(monkeypatch, cmu_bvh):
    whole, parts = _whole_and_pieces(monkeypatch, str(cmu_bvh), str(SAMPLE_DATA / "target_character.usda"))
    _same(whole, parts, 256)
    assert whole.report["jumps_solved_again"] == parts.report["jumps_solved_again"]


def test_sample_walk_in_pieces_with_a_long_stand_and_smoothing(monkeypatch):
    """The sample walk at 30 frames/s: walked, then its first frame held for 40 s (one contact over many pieces,
    held at its median over all of it), walked again; with goal smoothing (a wider margin)."""
    clip = load(SAMPLE_DATA / "source_walk.usda").animation
    n = clip.num_frames
    reps = np.concatenate([np.tile(np.arange(n), 3), np.zeros(1200, dtype=np.int64), np.tile(np.arange(n), 3)])
    long = _repeat(clip, reps)
    target = load(SAMPLE_DATA / "target_character.usda").skeleton
    cfg = default_config(auto_map(long.skeleton, target), long.skeleton, target)
    cfg = replace(cfg, retarget=replace(cfg.retarget, smoothing=0.05))
    whole, parts = _whole_and_pieces(monkeypatch, long, target, cfg)
    assert whole.goals.source_contact[3 * n : 3 * n + 1200].any(axis=0).any()
    _same(whole, parts, 256)


def test_cmu_onto_its_own_skeleton_in_pieces(monkeypatch, cmu_bvh):
    """A BVH onto its own skeleton stands on the clip's own ground (both rests rooted at the hips: the two files
    share the convention, :attr:`retarget.rig.Rig.shared_ground`), above the target's rest ground: the result's
    ``ground`` is the clip's in pieces as on the whole clip."""
    clip = load(cmu_bvh).animation.frames(0, 600)
    whole, parts = _whole_and_pieces(monkeypatch, clip, clip.skeleton)
    assert whole.goals.ground > 0.05  # the case: the clip's ground is not the rig's (0: a rest rooted at the hips)
    _same(whole, parts, 256)


def test_a_clip_resampled_from_a_fractional_start_goes_in_pieces(monkeypatch):
    """``frames=(7, None), fps=50`` of a 30 frames/s clip: time codes 11.67, 12.67, ... whose steps of 1 differ in
    their last bits. The clip is still evenly spaced: it goes in pieces (the goals keep the first frame's initial
    rotations alone), with the whole clip's output."""
    clip = load(SAMPLE_DATA / "source_walk.usda").animation
    long = _repeat(clip, np.tile(np.arange(clip.num_frames), 8))
    target = str(SAMPLE_DATA / "target_character.usda")
    whole = retarget(long, target, frames=(7, None), fps=50)
    steps = np.diff(whole.source.time_codes)
    assert not np.all(steps == steps[0])  # the case: not bit for bit even
    with monkeypatch.context() as m:
        m.setattr(pipeline, "LONG_FRAMES", 0)
        m.setattr(pipeline, "PIECE_FRAMES", 256)
        parts = retarget(long, target, frames=(7, None), fps=50)
    assert len(parts.goals.initial_rotations) == 1 < len(whole.goals.initial_rotations)
    _same(whole, parts, 256)


def test_long_clip_through_the_cli_in_pieces(tmp_path, monkeypatch):
    """``retarget run`` of a long clip written to USD: the file read back holds the whole path's values."""
    clip = load(SAMPLE_DATA / "source_walk.usda").animation
    source = tmp_path / "long_walk.usda"
    long = _repeat(clip, np.tile(np.arange(clip.num_frames), 8))
    write_asset(source, long.skeleton, long)
    target = SAMPLE_DATA / "target_character.usda"

    def run(name: str):
        out, rep = tmp_path / f"{name}.usdc", tmp_path / f"{name}.json"
        done = CliRunner().invoke(cli, ["run", str(source), str(target), "-o", str(out), "--report", str(rep)])
        assert done.exit_code == 0, done.output
        return load(out).animation, _timeless(json.loads(rep.read_text()))

    whole, report = run("whole")
    monkeypatch.setattr(pipeline, "LONG_FRAMES", 0)
    monkeypatch.setattr(pipeline, "PIECE_FRAMES", 256)
    parts, parts_report = run("parts")
    assert parts_report == report and parts.num_frames == 8 * clip.num_frames
    assert np.abs(parts.translations - whole.translations).max() < 1e-6
    assert np.degrees(quat_angle_between(quat_normalize(np.float64(parts.rotations)), whole.rotations)).max() < 1e-4


def test_variants_in_pieces(monkeypatch, cmu_bvh):
    """The CMU clip as a Z-up centimetre source with a ground root bone, onto the walk's skeleton with an animated
    ground root bone (the post-solve moves it under the hips) and Rigify segment bones, each in 256-frame pieces."""
    import variants as V

    from retarget.io.bvh import read_bvh

    source = V.z_up_cm(V.rename(V.ground_root(V.original("cmu", read_bvh(cmu_bvh), V.CMU_LABELS)), "ue5"))
    walk = V.original("walk", load(SAMPLE_DATA / "source_walk.usda").animation, V.WALK_LABELS)
    for target in (V.rename(V.ground_root(walk, animated=True), "ue5"), V.rename(V.rigify_segments(walk), "rigify")):
        whole, parts = _whole_and_pieces(monkeypatch, source.animation, target.skeleton)
        _same(whole, parts, 256)


def test_a_clip_onto_its_own_skeleton_in_pieces(monkeypatch):
    """The walk onto its own skeleton (``planting = "auto"`` keeps the source's foot path and its floor, found on
    the whole clip, not on each piece) in 256-frame pieces."""
    clip = load(SAMPLE_DATA / "source_walk.usda").animation
    long = _repeat(clip, np.tile(np.arange(clip.num_frames), 8))
    whole, parts = _whole_and_pieces(monkeypatch, long, long.skeleton)
    _same(whole, parts, 256)


# --- a long clip's memory: a long BVH as its motion table, float32 errors, no recording arrays -----------------
def test_a_long_bvh_is_held_as_its_motion_table(monkeypatch, cmu_bvh):
    """A BVH of more than TABLE_FRAMES frames holds only its (F, C) motion values; every pose decoded from them is
    the one the short clip's read holds, exactly; its world poses are computed piece by piece."""
    import retarget.io.bvh as bvh

    exact = bvh.read_bvh(cmu_bvh)
    monkeypatch.setattr(bvh, "TABLE_FRAMES", 0)
    table = bvh.read_bvh(cmu_bvh)
    assert isinstance(table, bvh.MotionTable) and table.table.shape == (exact.num_frames, 96)
    assert table.num_frames == exact.num_frames and np.array_equal(table.time_codes, exact.time_codes)
    assert table.time_codes_per_second == exact.time_codes_per_second
    for part in (slice(None), slice(100, 613), np.array([5, 2, 2700])):
        got = table.at(part)
        assert type(got) is animation.Animation
        assert np.array_equal(got.translations, exact.translations[part])
        assert np.array_equal(got.rotations, exact.rotations[part])
    assert np.array_equal(table.translations, exact.translations) and np.array_equal(table.rotations, exact.rotations)
    monkeypatch.setattr(skeleton, "POSE_CHUNK", 97)
    pos, rot = table.world_pose()
    exact_pos, exact_rot = exact.world_pose()
    assert np.array_equal(pos, exact_pos) and np.array_equal(rot, exact_rot)
    assert np.array_equal(table.world_transforms(), exact.world_transforms())
    assert np.array_equal(table.frames(10, 20).rotations, exact.rotations[10:20])


def test_a_motion_table_in_pieces_without_recording_gives_the_whole_output(monkeypatch, cmu_bvh):
    """The CMU clip held as its motion table, retargeted in 256-frame pieces without the recording's arrays: the
    float64 clip's output retargeted whole; with the recording's arrays, those too; and on the whole-clip path
    (decoded first) the very same values."""
    import retarget.io.bvh as bvh

    target = str(SAMPLE_DATA / "target_character.usda")
    whole = retarget(str(cmu_bvh), target)
    with monkeypatch.context() as m:
        m.setattr(bvh, "TABLE_FRAMES", 0)
        table_whole = retarget(str(cmu_bvh), target)
        assert isinstance(table_whole.source, animation.Animation) and not isinstance(
            table_whole.source, bvh.MotionTable
        )
        m.setattr(pipeline, "LONG_FRAMES", 0)
        m.setattr(pipeline, "PIECE_FRAMES", 256)
        parts = retarget(str(cmu_bvh), target, recording=False)
        drawn = retarget(str(cmu_bvh), target)
    assert np.array_equal(table_whole.animation.rotations, whole.animation.rotations)
    assert _timeless(table_whole.report.to_json()) == _timeless(whole.report.to_json())
    assert parts.source is None and isinstance(drawn.source, bvh.MotionTable)
    _same(whole, drawn, 256)
    b = parts.animation
    assert np.array_equal(b.rotations, drawn.animation.rotations) and np.array_equal(
        b.translations, drawn.animation.translations
    )
    assert _timeless(parts.report.to_json()) == _timeless(drawn.report.to_json())
    assert parts.position_error.dtype == np.float32 and np.array_equal(parts.position_error, drawn.position_error)
    # not kept: NaN of the right shape that holds no memory
    for name in ("reached_positions", "goals.positions", "goals.rotations", "goals.root_positions"):
        got, kept = (getattr(r.goals, name[6:]) if "." in name else getattr(r, name) for r in (parts, drawn))
        assert got.shape == kept.shape and not any(got.strides) and np.isnan(got).all()


def test_a_long_bvh_in_pieces_with_a_recording(tmp_path, monkeypatch, cmu_bvh):
    """``retarget_file`` with a recording of the CMU clip held as its motion table, in 256-frame pieces: the
    recording's arrays are kept (the whole clip's values) and the ``.rrd`` read back shows the feet's contacts."""
    from test_viz import Rrd, planted_frames

    import retarget.io.bvh as bvh
    from retarget.pipeline import retarget_file

    target = SAMPLE_DATA / "target_character.usda"
    whole = retarget(str(cmu_bvh), str(target))
    monkeypatch.setattr(bvh, "TABLE_FRAMES", 0)
    monkeypatch.setattr(pipeline, "LONG_FRAMES", 0)
    monkeypatch.setattr(pipeline, "PIECE_FRAMES", 256)
    rrd = tmp_path / "long.rrd"
    result = retarget_file(cmu_bvh, target, tmp_path / "long.usdc", rrd=rrd, report=tmp_path / "long.json")
    assert isinstance(result.source, bvh.MotionTable)
    assert np.abs(whole.reached_positions - result.reached_positions).max() < 1e-6
    assert np.abs(whole.goals.positions - result.goals.positions).max() < 1e-6
    names, shown = list(result.effector_names), Rrd(rrd)
    planted = [foot for foot in result.report["feet"] if foot["contact_frames"]]
    assert planted
    for foot in planted:
        _, values = shown.temporal(f"contacts/{foot['name']}", "Scalars:scalars")
        contact = whole.goals.source_contact[:, names.index(foot["name"])]
        np.testing.assert_array_equal(planted_frames(np.concatenate(values)), contact)


def test_motion_tables_of_variants_decode_as_read(tmp_path, monkeypatch, cmu_bvh):
    """Variants written as BVH (centimetres with a ground root bone and UE5 names; the walk in millimetres):
    held as motion tables, every pose and world pose is the short read's, exactly."""
    import variants as V

    import retarget.io.bvh as bvh

    cmu = V.rename(V.ground_root(V.original("cmu", bvh.read_bvh(cmu_bvh, max_frames=300), V.CMU_LABELS)), "ue5")
    walk = V.original("walk", load(SAMPLE_DATA / "source_walk.usda").animation, V.WALK_LABELS)
    for v, units in ((cmu, 100.0), (walk, 1000.0)):
        path = V.write_bvh(v, tmp_path / f"{v.name}.bvh", units)
        exact = bvh.read_bvh(path)
        with monkeypatch.context() as m:
            m.setattr(bvh, "TABLE_FRAMES", 0)
            table = bvh.read_bvh(path)
        assert isinstance(table, bvh.MotionTable) and table.skeleton.up_axis == exact.skeleton.up_axis
        kept = table.in_memory()
        assert np.array_equal(kept.translations, exact.translations) and np.array_equal(kept.rotations, exact.rotations)
        assert all(np.array_equal(a, b) for a, b in zip(table.world_pose(), exact.world_pose(), strict=True))
