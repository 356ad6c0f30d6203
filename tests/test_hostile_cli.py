"""Hostile input through the CLI as a user runs it, on real files (outputs that are all or nothing are in
test_outputs.py): odd names, degenerate units and transforms, huge values, broken lines, clips that raise, killed
batches, a full disk, non-regular files, bounded memory. Each test fails without its fix."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLE_DATA
from hostile_files import (
    NAMES,
    alive,
    bvh_text,
    chain_bvh,
    descendants,
    edited,
    joint_world_metres,
    start_batch,
    usd_clip,
    wrapper,
)

from retarget.io import usd
from retarget_cli.main import cli

ROBOT = SAMPLE_DATA / "target_robot.usda"
SOURCE = SAMPLE_DATA / "source_walk.usda"
ROOT = Path(__file__).resolve().parents[1]


def _run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "retarget_cli", *map(str, args)], capture_output=True, text=True,
                          env={**os.environ, "CI": "1"}, cwd=ROOT, **kw)  # fmt: skip


def _refused(result, path, *words):
    """Exit 1, one line on stderr naming ``path`` and every one of ``words``."""
    err = result.stderr
    lines = err.strip().splitlines()
    assert result.exit_code == 1, (result.exit_code, err)
    assert len(lines) == 1, err
    assert str(path) in lines[0], err
    for w in words:
        assert w in lines[0], err


def test_mixamo_names_keep_their_hierarchy(tmp_path):
    bvh = tmp_path / "mixamo.bvh"
    bvh.write_text(bvh_text(names=[f"mixamorig:{n}" for n in NAMES]))
    out = tmp_path / "mixamo.usda"
    proc = _cli("convert", bvh, out)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr  # no USD warnings either
    skel = usd.read_skeleton(out)
    assert (skel.parents < 0).sum() == 1
    assert skel.names[0] == "mixamorig:Hips" and skel.joint_paths[1] == "mixamorig_Hips/mixamorig_Spine"
    assert skel.index("mixamorig:LeftLeg") == 4  # the original names map
    r = _run("run", bvh, ROBOT, "-o", tmp_path / "o.usda", "-q", "--allow-partial")  # a 7-joint figure
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        ("metersPerUnit = 1", "metersPerUnit = 0", ["metersPerUnit"]),
        ("metersPerUnit = 1", "metersPerUnit = -0.01", ["metersPerUnit"]),
        (
            'def SkelRoot "Root"\n{',
            'def SkelRoot "Root"\n{\n    double3 xformOp:scale = (0, 0, 0)\n'
            '    uniform token[] xformOpOrder = ["xformOp:scale"]',
            ["scale it to nothing"],
        ),
        (
            'def SkelRoot "Root"\n{',
            'def SkelRoot "Root"\n{\n    double3 xformOp:scale = (-1, 1, 1)\n'
            '    uniform token[] xformOpOrder = ["xformOp:scale"]',
            ["mirror"],
        ),
        (
            'def SkelRoot "Root"\n{',
            'def SkelRoot "Root"\n{\n    double3 xformOp:translate = (nan, 0, 0)\n'
            '    uniform token[] xformOpOrder = ["xformOp:translate"]',
            ["NaN"],
        ),
    ],
)
def test_degenerate_units_and_transforms(tmp_path, old, new, words):
    clip = edited(usd_clip(tmp_path / "ok.usda"), tmp_path / "bad.usda", old, new)
    _refused(_run("inspect", clip), clip, *words)
    _refused(_run("run", clip, ROBOT, "-o", tmp_path / "o.usda"), clip, *words)
    assert not (tmp_path / "o.usda").exists()


def test_an_animation_listing_a_joint_twice(tmp_path):
    ok = usd_clip(tmp_path / "ok.usda")
    text = ok.read_text()
    at = text.index("def SkelAnimation")
    anim = text[at:].replace('"Hips/Spine", ', '"Hips/Spine/Head", ', 1)
    clip = tmp_path / "bad.usda"
    clip.write_text(text[:at] + anim)
    _refused(_run("inspect", clip), clip, "animation", "lists joint 'Hips/Spine/Head' twice")


def test_huge_values_never_reach_an_output(tmp_path):
    bvh = tmp_path / "huge.bvh"
    text = bvh_text()
    lines = text.splitlines()
    lines[-1] = "1e308 " + lines[-1].split(" ", 1)[1]
    bvh.write_text("\n".join(lines) + "\n")
    _refused(_run("convert", bvh, tmp_path / "o.usda"), bvh, "beyond")
    cfg = tmp_path / "c.toml"
    assert _run("map", SOURCE, ROBOT, "-o", cfg).exit_code == 0
    for old, new in (('scale = "auto"', "scale = 1e300"), ("offset = [0.0, 0.0, 0.0]", "offset = [1e300, 0, 0]")):
        bad = edited(cfg, tmp_path / "bad.toml", old, new)
        _refused(_run("run", SOURCE, ROBOT, "-o", tmp_path / "o.usda", "-c", bad), bad, "out of range" if "offset"
                 in new else "positive number")  # fmt: skip
    big = edited(usd_clip(tmp_path / "ok.usda"), tmp_path / "big.usda", "metersPerUnit = 1", "metersPerUnit = 3e38")
    _refused(_run("run", big, ROBOT, "-o", tmp_path / "o.usda"), big, "metersPerUnit")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "big.usda", "c.toml", "huge.bvh", "ok.usda"]


def test_a_line_too_long_then_one_too_short(tmp_path):
    columns = 6 + 3 * (len(NAMES) - 1)
    motion = [" ".join(["0"] * (columns // 2)), " ".join(["0"] * (columns - columns // 2))]  # frame 0 wraps
    motion += [" ".join(["1"] * (columns + 1)), " ".join(["2"] * (columns - 1))]
    bvh = tmp_path / "shift.bvh"
    bvh.write_text(bvh_text(frames=3, motion=motion))
    _refused(_run("inspect", bvh), bvh, "line", "values more than")


def test_a_clip_that_raises_anything_is_isolated(tmp_path, monkeypatch):
    lib = tmp_path / "lib"
    lib.mkdir()
    shutil.copy(SOURCE, lib / "good.usda")
    (lib / "bad.bvh").write_text(bvh_text())
    import retarget.io.bvh as bvh_module

    def stop(*a, **k):
        raise StopIteration

    monkeypatch.setattr(bvh_module, "read_bvh_units", stop)  # what the loader calls
    r = _run("batch", lib, "--target", ROBOT, "--out-dir", tmp_path / "out", "--jobs", "1")
    assert r.exit_code == 1 and "Traceback" not in r.output
    assert "1 retargeted, 0 skipped, 1 failed" in r.stdout
    assert "bad.bvh" in r.stderr and "StopIteration" in r.stderr
    assert (tmp_path / "out" / "summary.json").exists() and (tmp_path / "out" / "good.usdc").exists()


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_workers_die_with_a_killed_batch(tmp_path):
    out, proc = start_batch(tmp_path, SOURCE, ROBOT, 8, "--jobs", "2", stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 120
    family: set[int] = set()
    while time.monotonic() < deadline and len(family) < 3:  # forkserver, resource tracker, workers
        family = descendants(proc.pid)
        time.sleep(0.2)
    assert len(family) >= 3, family
    time.sleep(1.0)
    family |= descendants(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(alive(p) for p in family):
        time.sleep(0.2)
    assert not [p for p in family if alive(p)]
    written = sorted(p.name for p in out.iterdir()) if out.exists() else []
    time.sleep(1.5)
    assert (sorted(p.name for p in out.iterdir()) if out.exists() else []) == written  # nothing written after


def test_a_full_disk_during_the_recording(tmp_path, tiny_disk):
    proc = _cli("run", SOURCE, ROBOT, "-o", tmp_path / "o.usda", "--rrd", tiny_disk / "r.rrd", "--frames", "0:60")
    assert proc.returncode == 1, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "r.rrd" in proc.stderr and "Traceback" not in proc.stderr
    assert os.listdir(tiny_disk) == [] and not (tmp_path / "o.usda").exists()


@pytest.mark.parametrize(
    ("case", "words"),
    [
        ("space in a joint", ["not a valid USD joint path"]),
        ("empty joint", ["not a valid USD joint path"]),
        ("singular bind", ["singular"]),
        ("tcps 1e300", ["timeCodesPerSecond"]),
        ("tcps -30 usdc", ["timeCodesPerSecond"]),
    ],
)
def test_usd_refusals_are_one_line(tmp_path, case, words):
    ok = usd_clip(tmp_path / "ok.usda")
    bad = tmp_path / "bad.usda"
    if case == "space in a joint":
        edited(ok, bad, '"Hips/Spine/Head"', '"Hips/Spine/Big Head"')
    elif case == "empty joint":
        edited(ok, bad, '"Hips/Spine/Head"', '""')
    elif case == "singular bind":
        text = ok.read_text().replace("uniform matrix4d[] restTransforms", "uniform matrix4d[] unusedRest")
        bad.write_text(text.replace("bindTransforms = [( (0.98071734039593, -0.13209016944237542, -0.14403362587749494"
                                    ", 0)", "bindTransforms = [( (0, 0, 0, 0)", 1))  # fmt: skip
    elif case == "tcps 1e300":
        edited(ok, bad, "timeCodesPerSecond = 30", "timeCodesPerSecond = 1e300")
    else:
        src = edited(ok, tmp_path / "neg.usda", "timeCodesPerSecond = 30", "timeCodesPerSecond = -30")
        bad = tmp_path / "bad.usdc"
        from pxr import Sdf

        Sdf.Layer.FindOrOpen(str(src)).Export(str(bad))
    proc = _cli("inspect", bad)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and all(w in lines[0] for w in words), proc.stderr


@pytest.mark.parametrize(
    ("text", "code", "words"),
    [
        (chain_bvh(1500), 0, []),
        (bvh_text(frame_time="1e-300"), 1, ["Frame Time"]),
        (bvh_text(frame_time="1e300"), 1, ["Frame Time"]),
        ("\ufeff" + bvh_text(), 0, []),
        (bvh_text(names=["Hips", "Spi/ne", *NAMES[2:]]), 0, []),
    ],
    # short ids: pytest puts the id in PYTEST_CURRENT_TEST, and a 1,500-deep BVH there is too big an environment
    ids=["1500 deep", "frame time 1e-300", "frame time 1e300", "byte-order mark", "slash in a name"],
)
def test_bvh_headers(tmp_path, text, code, words):
    bvh = tmp_path / "clip.bvh"
    bvh.write_text(text, encoding="utf-8")
    proc = _cli("convert", bvh, tmp_path / "o.usda")
    assert proc.returncode == code and "Traceback" not in proc.stderr, proc.stderr
    if code:
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and str(bvh) in lines[0] and all(w in lines[0] for w in words), proc.stderr
    else:
        assert proc.stderr == ""
        skel = usd.read_skeleton(tmp_path / "o.usda")
        assert (skel.parents < 0).sum() == 1  # the hierarchy kept (a "/" in a name would split a path)
        assert skel.names[1] == text.split("JOINT ", 1)[1].split()[0]  # and the original name


def test_meters_per_unit_and_toml(tmp_path):
    bvh = tmp_path / "clip.bvh"
    bvh.write_text(bvh_text())
    _refused(_run("convert", bvh, tmp_path / "o.usda", "--meters-per-unit", "inf"), bvh, "meters per unit")
    deep = tmp_path / "deep.toml"
    deep.write_text("version = 1\nx = " + "[" * 5000 + "]" * 5000 + "\n")
    _refused(_run("run", SOURCE, ROBOT, "-o", tmp_path / "o.usda", "-c", deep), deep, "nested too deeply")
    cfg = tmp_path / "bom.toml"
    assert _run("map", SOURCE, ROBOT, "-o", cfg).exit_code == 0
    cfg.write_bytes(b"\xef\xbb\xbf" + cfg.read_bytes())
    assert _run("run", SOURCE, ROBOT, "-o", tmp_path / "o.usda", "-c", cfg, "--frames", "0:2", "-q").exit_code == 0


def test_two_effectors_on_one_point_of_a_joint_are_refused(tmp_path):
    """Two effectors may share a target joint at different offsets (heel and toe); the same effector twice would
    silently double its weight."""
    cfg = tmp_path / "walk.toml"
    assert _run("map", SOURCE, ROBOT, "-o", cfg).exit_code == 0
    text = cfg.read_text()
    start = text.index("\n[[effector]]")
    first = text[start : text.index("\n[[effector]]", start + 1)]
    dup = tmp_path / "dup.toml"
    dup.write_text(text.replace(first, first + first, 1))
    _refused(_run("run", SOURCE, ROBOT, "-o", tmp_path / "o.usda", "-c", dup), dup, "repeats effector")
    moved = tmp_path / "moved.toml"
    moved.write_text(
        text.replace(first, first + first.replace("offset = [0.0, 0.0, 0.0]", "offset = [0.0, 0.05, 0.0]"), 1)
    )
    assert _run("run", SOURCE, ROBOT, "-o", tmp_path / "o.usda", "-c", moved, "--frames", "0:2", "-q").exit_code == 0


def test_map_writes_a_config_run_accepts_with_odd_names(tmp_path):
    bvh = tmp_path / "odd.bvh"
    bvh.write_text(bvh_text(names=["Hips", "Spine\x7f", *NAMES[2:]]))
    cfg = tmp_path / "odd.toml"
    assert _run("map", bvh, ROBOT, "-o", cfg).exit_code == 0
    r = _run("run", bvh, ROBOT, "-o", tmp_path / "o.usda", "-c", cfg, "-q")
    assert r.exit_code == 0, r.output


def test_batch_names_stay_inside_the_out_dir_and_resume(tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    usd_clip(lib / "walk.usda")
    from pxr import Sdf

    Sdf.Layer.FindOrOpen(str(lib / "walk.usda")).Export(str(lib / "walk.usdc"))
    out = lib / "out"  # inside the source folder
    r = _run("batch", lib, "--target", ROBOT, "--out-dir", out, "--jobs", "1", "-q", "--allow-partial")
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == ["summary.csv", "summary.json", "walk_usda.usdc", "walk_usdc.usdc"]
    r = _run("batch", lib, "--target", ROBOT, "--out-dir", out, "-j", "1", "--skip-existing", "-q", "--allow-partial")
    assert r.exit_code == 0 and "0 retargeted, 2 skipped, 0 failed" in r.stdout, r.output
    assert not list(Path("/").glob("__*walk*"))


def test_non_regular_files_are_refused(tmp_path):
    fifo = tmp_path / "pipe.bvh"
    os.mkfifo(fifo)
    zero = tmp_path / "zero.bvh"
    zero.symlink_to("/dev/zero")
    for bad in (fifo, zero, tmp_path):
        proc = _cli("inspect", bad, timeout=60)
        assert proc.returncode == 1 and str(bad) in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def _peak_rss_kib(code: str) -> int:
    """The peak resident memory of a fresh Python running ``code`` (VmHWM: unlike ``ru_maxrss``, not carried
    over from the forking parent through exec)."""
    probe = "\nprint([ln for ln in open('/proc/self/status') if ln.startswith('VmHWM')][0].split()[1])"
    proc = subprocess.run([sys.executable, "-c", code + probe], capture_output=True, text=True, cwd=ROOT,
                          check=True)  # fmt: skip
    return int(proc.stdout.split()[-1])


def test_bvh_memory_is_bounded(tmp_path):
    """Reading a BVH needs at most 3x its size beyond what the reader needs for a tiny file."""
    frames = 12000
    text = bvh_text(frames=1).rsplit("MOTION", 1)[0]
    columns = 6 + 3 * (len(NAMES) - 1)
    row = " ".join(f"{(k * 7.123456) % 180:.6f}" for k in range(columns))
    big = tmp_path / "big.bvh"
    with open(big, "w") as f:
        f.write(text + f"MOTION\nFrames: {frames * 8}\nFrame Time: 0.008333\n")
        for _ in range(frames * 8):
            f.write(row + "\n")
    small = tmp_path / "small.bvh"
    small.write_text(bvh_text())
    read = "from retarget.io.bvh import read_bvh\nread_bvh({!r})"
    base = _peak_rss_kib(read.format(str(small)))
    peak = _peak_rss_kib(read.format(str(big)))
    size_kib = big.stat().st_size / 1024
    assert size_kib > 15000
    assert peak - base <= 3 * size_kib, (peak, base, size_kib)


CHARACTER = SAMPLE_DATA / "target_character.usda"


def _report(path):
    import json

    return json.loads(Path(path).read_text())


def test_a_scaled_placement_is_a_unit_of_its_own(tmp_path):
    """A centimetre character referenced into a Y-up metre scene under ``rotateX = -90, scale = 0.01`` (how
    scene assembly and FBX-derived exports place one) retargets as the character itself: it was solved as if
    the 0.01 were a rigid transform (2.5 km of error, exit 0). The source under a scale of 100 the same."""
    scene = wrapper(tmp_path / "scene.usda", CHARACTER, rotate_x=-90.0, scale=(0.01, 0.01, 0.01))
    source = wrapper(tmp_path / "src.usda", SOURCE, "/Walker", mpu=0.01, scale=(100.0, 100.0, 100.0))
    for name, src, tgt in (("plain", SOURCE, CHARACTER), ("scene", SOURCE, scene), ("both", source, scene)):
        r = _run("run", src, tgt, "-o", tmp_path / f"out_{name}.usda", "--report", tmp_path / f"{name}.json",
                 "--frames", "0:8", "-q")  # fmt: skip
        assert r.exit_code == 0, r.output
    plain, scaled, both = (_report(tmp_path / f"{n}.json") for n in ("plain", "scene", "both"))
    assert scaled["position_error_mm"]["mean"] < 50, scaled["position_error_mm"]
    for other in (scaled, both):
        assert other["position_error_mm"]["mean"] == pytest.approx(plain["position_error_mm"]["mean"], abs=0.05)
    for t in (0.0, 7.0):  # what UsdSkel shows: the same motion, in metres
        want = joint_world_metres(tmp_path / "out_plain.usda", t)
        np.testing.assert_allclose(joint_world_metres(tmp_path / "out_scene.usda", t), want, atol=1e-4)
        np.testing.assert_allclose(joint_world_metres(tmp_path / "out_both.usda", t), want, atol=1e-4)


def test_an_uneven_scale_above_a_skeleton_is_refused(tmp_path):
    scene = wrapper(tmp_path / "scene.usda", CHARACTER, rotate_x=-90.0, scale=(0.01, 0.02, 0.01))
    _refused(_run("run", SOURCE, scene, "-o", tmp_path / "o.usda"), scene, "unevenly")
    assert not (tmp_path / "o.usda").exists()


def test_a_target_inside_an_instance_is_animated(tmp_path):
    """An instanceable reference to the character: the flattened output was an internal error (USD refuses to
    author below an instance) and a --layer output exited 0 with the character not moving (USD ignores a
    layer's opinions below an instance). Every output now shows what the plain character's does."""
    scene = wrapper(tmp_path / "scene.usda", CHARACTER, "/Character", up="Z", mpu=0.01, instanceable=True)
    outs = {"plain": (CHARACTER,), "flat": (scene,), "sub": (scene, "--layer"),
            "ref": (scene, "--layer", "reference"), "pkg": (scene,)}  # fmt: skip
    for name, (target, *extra) in outs.items():
        out = tmp_path / (f"{name}.usdz" if name == "pkg" else f"{name}.usda")
        proc = _cli("run", SOURCE, target, "-o", out, "--frames", "0:6", "-q", *extra)
        assert proc.returncode == 0, proc.stderr
        assert name == "plain" or "makes not instanceable" in proc.stderr, proc.stderr
    for t in (0.0, 5.0):
        want = joint_world_metres(tmp_path / "plain.usda", t)
        assert np.ptp(want, axis=0).max() > 0.5
        for name in ("flat", "sub", "ref"):
            np.testing.assert_allclose(joint_world_metres(tmp_path / f"{name}.usda", t), want, atol=1e-6)
        np.testing.assert_allclose(joint_world_metres(tmp_path / "pkg.usdz", t), want, atol=1e-6)
    moved = joint_world_metres(tmp_path / "plain.usda", 5.0) - joint_world_metres(tmp_path / "plain.usda", 0.0)
    assert np.abs(moved).max() > 0.05  # the animation is there to compare


def test_bvh_names_with_spaces_read_whole(tmp_path):
    """3ds Max Biped exports name joints ``Bip01 L Thigh``: the reader took ``Bip01`` as the name and refused
    the line."""
    names = [f"Bip01 {n}" for n in NAMES]
    bvh = tmp_path / "biped.bvh"
    bvh.write_text(bvh_text(names=names).replace("JOINT Bip01 Head", "JOINT\tBip01   Head"))
    plain = tmp_path / "plain.bvh"
    plain.write_text(bvh_text())
    for f in (bvh, plain):
        assert _run("convert", f, tmp_path / f"{f.stem}.usda").exit_code == 0
    biped = usd.read_animation(tmp_path / "biped.usda")
    assert biped.skeleton.names == tuple(names) and biped.skeleton.joint_paths[1] == "Bip01_Hips/Bip01_Spine"
    want = usd.read_animation(tmp_path / "plain.usda").world_positions()
    np.testing.assert_allclose(biped.world_positions(), want, atol=1e-9)


def _scaled_bvh(scale: str) -> str:
    """:func:`bvh_text` with 9 channels on the root, its scale channels all ``scale``."""
    text = bvh_text().replace("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
                              "CHANNELS 9 Xposition Yposition Zposition Zrotation Xrotation Yrotation Xscale Yscale "
                              "Zscale", 1)  # fmt: skip
    head, motion = text.split("Frame Time: 0.0333333\n")
    rows = [r.split() for r in motion.splitlines()]
    return head + "Frame Time: 0.0333333\n" + "".join(" ".join(r[:6] + scale.split() + r[6:]) + "\n" for r in rows)


def test_bvh_scale_channels(tmp_path):
    """Joints with 9 channels (position, rotation, scale) were refused; a uniform scale now moves the
    children as far as the same file with its offsets scaled does; an uneven one is refused by name."""
    from hostile_files import OFFSETS

    (tmp_path / "one.bvh").write_text(_scaled_bvh("1 1 1"))
    (tmp_path / "two.bvh").write_text(_scaled_bvh("2 2 2"))
    doubled = [OFFSETS[0]] + [" ".join(str(2 * float(v)) for v in o.split()) for o in OFFSETS[1:]]
    (tmp_path / "long.bvh").write_text(bvh_text(offsets=doubled))
    (tmp_path / "plain.bvh").write_text(bvh_text())
    for name in ("one", "two", "long", "plain"):
        r = _run("convert", tmp_path / f"{name}.bvh", tmp_path / f"{name}.usda", "--meters-per-unit", "0.01")
        assert r.exit_code == 0, r.output
    world = {n: usd.read_animation(tmp_path / f"{n}.usda").world_positions() for n in ("one", "two", "long", "plain")}
    np.testing.assert_allclose(world["one"], world["plain"], atol=1e-9)
    np.testing.assert_allclose(world["two"], world["long"], atol=1e-9)
    uneven = tmp_path / "uneven.bvh"
    uneven.write_text(_scaled_bvh("1 2 1"))
    _refused(_run("inspect", uneven), uneven, "scales joint 'Hips' by (1, 2, 1)", "uniform")


def test_usd_joint_scales_move_the_children(tmp_path):
    """A SkelAnimation scaling a joint (UsdSkel applies it) was read with the scale dropped: the children at
    their unscaled places, silently. The reader's joints now sit where UsdSkel puts them."""
    from pxr import Usd, UsdSkel, Vt

    clip = usd_clip(tmp_path / "clip.usda")
    stage = Usd.Stage.Open(str(clip))
    anim = next(UsdSkel.Animation(p) for p in stage.Traverse() if p.IsA(UsdSkel.Animation))
    attr = anim.GetScalesAttr()
    for t in attr.GetTimeSamples():
        s = np.array(attr.Get(t))
        s[1] = 1.5  # the spine
        attr.Set(Vt.Vec3hArray.FromNumpy(s.astype(np.float16)), t)
    stage.GetRootLayer().Save()
    ours = usd.read_animation(clip)
    for k, t in enumerate(ours.time_codes):
        np.testing.assert_allclose(ours.world_positions()[k], joint_world_metres(clip, t), atol=1e-5)
    stage = Usd.Stage.Open(str(clip))
    attr = next(UsdSkel.Animation(p) for p in stage.Traverse() if p.IsA(UsdSkel.Animation)).GetScalesAttr()
    s = np.array(attr.Get(0.0))
    s[2] = (1.0, 3.0, 1.0)
    attr.Set(Vt.Vec3hArray.FromNumpy(s.astype(np.float16)), 0.0)
    stage.GetRootLayer().Save()
    _refused(_run("inspect", clip), clip, "scales joint", "uniform")


ARM_URDF = """<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <link name="l1"><visual><geometry><mesh filename="meshes/l1.dae"/></geometry></visual></link>
  <link name="l2"><collision><geometry><mesh filename="package://arm/meshes/{mesh}"/></geometry></collision></link>
  <link name="l3"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/><mimic joint="j2" multiplier="0.5"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
</robot>
"""


def _tetra_obj(path: Path) -> Path:
    """A closed OBJ tetrahedron, 10 cm."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    return path


def test_a_kinematic_urdf_with_missing_meshes(tmp_path):
    """A URDF as ROS packages ship them: links without <inertial>, meshes named by package:// paths that are
    not there. MuJoCo refused both ('mass and inertia of moving bodies', 'Error opening file'); the joints are
    all a retarget needs, so the model is read, a missing mesh left out with a warning, one found beside the
    model used."""
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(ARM_URDF.format(mesh="l2.obj"))
    proc = _cli("inspect", urdf)
    assert proc.returncode == 0, proc.stderr
    assert "3 joints" in proc.stdout or "j3" in proc.stdout, proc.stdout
    warn = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(warn) == 2 and all(line.startswith("warning: ") for line in warn), proc.stderr
    assert "package://arm/meshes/l2.obj" in warn[0] and "not found" in warn[0], proc.stderr
    assert "j3~j2" in warn[1] and "solved independently" in warn[1], proc.stderr  # the <mimic>, said
    config = tmp_path / "arm.toml"
    config.write_text('version = 1\n[retarget]\nscale = 1.0\ncontacts = false\n'
                      '[[effector]]\nname = "hand"\ntarget = "l3"\nsource = "Head"\n')  # fmt: skip
    clip = tmp_path / "clip.bvh"
    clip.write_text(bvh_text())
    r = _run("run", clip, urdf, "-c", config, "-o", tmp_path / "arm.npz", "-q")
    assert r.exit_code == 0, r.output
    assert np.load(tmp_path / "arm.npz")["qpos"].shape[0] == 3
    _tetra_obj(tmp_path / "meshes" / "l2.obj")  # the package's mesh beside the model: used, no warning
    (tmp_path / "arm2.urdf").write_text(ARM_URDF.format(mesh="l2.obj"))
    proc = _cli("inspect", tmp_path / "arm2.urdf")
    assert proc.returncode == 0 and "not found" not in proc.stderr, proc.stderr


def test_an_mjcf_with_a_missing_mesh_and_an_include(tmp_path):
    (tmp_path / "legs.xml").write_text(
        '<mujoco><body name="leg" pos="0 0 -0.2"><joint name="hip" axis="0 1 0"/>'
        '<geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.05"/></body></mujoco>'
    )
    model = tmp_path / "robot.xml"
    model.write_text(
        '<mujoco model="m"><asset><mesh name="m" file="gone/torso.stl"/></asset><worldbody>'
        '<body name="torso" pos="0 0 1"><freejoint/><geom type="mesh" mesh="m"/>'
        '<geom type="sphere" size="0.1"/><include file="legs.xml"/></body></worldbody></mujoco>'
    )
    proc = _cli("inspect", model)
    assert proc.returncode == 0, proc.stderr
    assert "gone/torso.stl" in proc.stderr and "hip" in proc.stdout, (proc.stdout, proc.stderr)
    (tmp_path / "legs.xml").unlink()
    _refused(_run("inspect", model), model, "legs.xml")


def test_a_reference_frame_out_of_range_names_where_it_was_given(tmp_path):
    clip = tmp_path / "clip.bvh"
    clip.write_text(bvh_text())
    config = tmp_path / "c.toml"
    config.write_text("version = 1\n[source]\nreference = 99\n")
    _refused(_run("run", clip, ROBOT, "-c", config, "-o", tmp_path / "o.usda"), config, "source.reference", "99")
    _refused(_run("run", clip, ROBOT, "--reference-frame", "99", "-o", tmp_path / "o.usda"), "--reference-frame")


def test_a_z_up_bvh_stands_up(tmp_path):
    """A BVH from a Z-up exporter (3ds Max: the spine along +Z) was read as Y-up: the figure retargeted lying on
    its back, exit 0. Its up axis is now guessed from the rest skeleton, so it reads as the same file
    written Y-up."""
    from hostile_files import OFFSETS

    def z_up(v: str) -> str:
        x, y, z = v.split()
        return f"{x} {-float(z):g} {y}"

    rows = 6 + 3 * (len(NAMES) - 1) - 6
    y_rows = [f"1 90 {5 * f} 0 0 {10 * f} " + " ".join(["0 20 0"] * (rows // 3)) for f in range(4)]
    z_rows = [f"1 {-5 * f} 90 {10 * f} 0 0 " + " ".join(["0 20 0"] * (rows // 3)) for f in range(4)]
    (tmp_path / "y.bvh").write_text(bvh_text(frames=4, motion=y_rows))
    (tmp_path / "z.bvh").write_text(bvh_text(offsets=[z_up(o) for o in OFFSETS], frames=4, motion=z_rows))
    proc = _cli("inspect", tmp_path / "z.bvh")
    assert "up axis          Z (BVH has none: its skeleton stands along Z)" in proc.stdout, proc.stdout
    for n in ("y", "z"):
        assert _run("convert", tmp_path / f"{n}.bvh", tmp_path / f"{n}.usda").exit_code == 0
    want = usd.read_animation(tmp_path / "y.usda").world_positions()
    assert np.ptp(want[0], axis=0)[1] > 0.5  # standing along Y
    np.testing.assert_allclose(usd.read_animation(tmp_path / "z.usda").world_positions(), want, atol=1e-9)
    for t in (0.0, 3.0):  # what UsdSkel shows of the converted file
        np.testing.assert_allclose(joint_world_metres(tmp_path / "z.usda", t), want[int(t)], atol=1e-5)


def test_batch_workers_warnings_are_one_line_each_and_in_the_summary(tmp_path):
    """A warning raised in a batch worker reached stderr as Python's two-line form (``file:line: UnitsWarning:
    ...`` and the source line), before the table; it is now said once, as ``warning: ...``, at the end, and
    kept in the summary."""
    import json

    from pxr import Usd, UsdSkel

    lib = tmp_path / "lib"
    lib.mkdir()
    for k in range(2):
        clip = lib / f"c{k}.usda"
        shutil.copy(SOURCE, clip)
        stage = Usd.Stage.Open(str(clip))
        anim = next(p for p in stage.Traverse() if p.IsA(UsdSkel.Animation))
        anim.RemoveProperty("scales")
        stage.GetRootLayer().Save()
    proc = _cli("batch", lib, "--target", ROBOT, "--out-dir", tmp_path / "out", "--jobs", "2", "-q")
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 2 and all(line.startswith("warning: ") and "authors no scales" in line for line in lines)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert all("authors no scales" in c["warnings"][0] for c in summary["clips"])


def test_a_validation_issue_of_the_target_is_said_to_be_the_targets(tmp_path):
    """The target's own issue (no defaultPrim) was blamed on the output, as USD's message names each file."""
    from pxr import Sdf

    target = tmp_path / "scene.usda"
    layer = Sdf.Layer.CreateNew(str(target))
    layer.subLayerPaths.append(os.path.relpath(CHARACTER, tmp_path))
    layer.Save()
    proc = _cli("run", SOURCE, target, "-o", tmp_path / "o.usda", "--frames", "0:4", "-q")
    assert proc.returncode == 0, proc.stderr
    assert "MissingDefaultPrim" in proc.stderr and f"from the target {target}" in proc.stderr, proc.stderr
    assert "validation issue(s) in" not in proc.stderr, proc.stderr


def test_a_utf16_bvh_reads_as_its_utf8_twin(tmp_path):
    text = bvh_text().replace("\n", "\r\n")
    (tmp_path / "w.bvh").write_text(text, encoding="utf-16")  # Windows tools: a byte-order mark, CRLF
    (tmp_path / "u.bvh").write_text(text, encoding="utf-8")
    for n in ("w", "u"):
        assert _run("convert", tmp_path / f"{n}.bvh", tmp_path / f"{n}.usda").exit_code == 0
    np.testing.assert_array_equal(usd.read_animation(tmp_path / "w.usda").world_positions(),
                                  usd.read_animation(tmp_path / "u.usda").world_positions())  # fmt: skip


def test_messages_name_the_file_and_the_way_out(tmp_path):
    """An empty --frames range named no file; several skeletons did not say which option chooses one."""
    _refused(_run("run", SOURCE, ROBOT, "-o", tmp_path / "o.usda", "--frames", "5:2"), SOURCE, "--frames 5:2")
    from pxr import Usd

    two = tmp_path / "two.usda"
    stage = Usd.Stage.CreateNew(str(two))
    for name in ("A", "B"):
        stage.DefinePrim(f"/{name}").GetReferences().AddReference(os.path.relpath(SOURCE, tmp_path))
    stage.GetRootLayer().Save()
    _refused(_run("run", two, ROBOT, "-o", tmp_path / "o.usda"), two, "/A/", "/B/", "--source-skeleton")


def test_a_scaled_root_joint_reads_as_usdskel_shows_it(tmp_path):
    """A rig with a root joint scaled 0.01 over centimetres (as FBX-derived rigs have) was read with the
    scale dropped: 100 times too big (256 m off what UsdSkel shows), exit 0 with a made-up retarget scale."""
    from hostile_files import under_scaled_root

    clip = under_scaled_root(SOURCE, tmp_path / "scaled.usda")
    ours = usd.read_animation(clip)
    for t in (0.0, 40.0, 150.0):
        k = int(np.flatnonzero(ours.time_codes == t)[0])
        np.testing.assert_allclose(ours.world_positions()[k], joint_world_metres(clip, t), atol=1e-5)
    for name, src in (("plain", SOURCE), ("scaled", clip)):
        r = _run("run", src, CHARACTER, "-o", tmp_path / f"o_{name}.usda", "--report", tmp_path / f"{name}.json",
                 "--frames", "0:6", "-q")  # fmt: skip
        assert r.exit_code == 0, r.output
    plain, scaled = _report(tmp_path / "plain.json"), _report(tmp_path / "scaled.json")
    assert scaled["scale"] == pytest.approx(plain["scale"], rel=1e-3)
    assert scaled["position_error_mm"]["mean"] == pytest.approx(plain["position_error_mm"]["mean"], abs=0.5)


def test_a_target_with_a_scaled_root_joint_skins_as_the_target(tmp_path):
    """The target's rest joint scales are written back as its animation's scales: written as 1, the meshes
    (bound with transforms holding the scale) were skinned twice their size."""
    from hostile_files import target_under_scaled_root
    from usd_figure import usd_skinned_points

    scaled = target_under_scaled_root(CHARACTER, tmp_path / "scaled_target.usda")
    for t in (0.0,):  # the test asset itself is what UsdSkel shows of the character
        np.testing.assert_allclose(usd_skinned_points(scaled, t, "/Character/Body"),
                                   usd_skinned_points(CHARACTER, t, "/Character/Body"), atol=1e-3)  # fmt: skip
    for name, tgt, extra in (("plain", CHARACTER, ()), ("scaled", scaled, ()), ("layer", scaled, ("--layer",))):
        r = _run("run", SOURCE, tgt, "-o", tmp_path / f"o_{name}.usda", "--frames", "0:6", "-q", *extra)
        assert r.exit_code == 0, r.output
    for t in (0.0, 5.0):
        want = usd_skinned_points(tmp_path / "o_plain.usda", t, "/Character/Body")
        for name in ("scaled", "layer"):
            got = usd_skinned_points(tmp_path / f"o_{name}.usda", t, "/Character/Body")
            np.testing.assert_allclose(got, want, atol=0.2)  # centimetres: the solves differ by float rounding


@pytest.mark.parametrize("args", [("run", "{clip}", ROBOT, "-o", "o.usda", "--report", "-"),
                                  ("run", "{clip}", ROBOT, "-o", "-"), ("map", "{clip}", ROBOT, "-o", "-"),
                                  ("convert", "{clip}", "-")])  # fmt: skip
def test_a_dash_is_not_taken_for_a_file_name(tmp_path, monkeypatch, args):
    """``--report -`` (standard output, to a shell user) wrote a file named ``-`` in the working folder."""
    clip = tmp_path / "clip.bvh"
    clip.write_text(bvh_text())
    monkeypatch.chdir(tmp_path)
    r = _run(*(str(a).format(clip=clip) for a in args))
    _refused(r, "-", "standard output")
    assert sorted(os.listdir(tmp_path)) == ["clip.bvh"]


def test_demo_hint_is_a_command_that_runs_with_a_space_in_the_folder(tmp_path):
    import shlex

    out = tmp_path / "my demo"
    r = _run("demo", "--out", out)
    assert r.exit_code == 0, r.output
    hint = next(line for line in r.output.splitlines() if line.startswith("Look at a result with:"))
    words = shlex.split(hint.split(":", 1)[1])
    assert words[0] == "rerun" and Path(words[1]).is_file(), hint


def test_a_skeleton_name_matching_several_says_so(tmp_path):
    from pxr import Usd

    two = tmp_path / "two.usda"
    stage = Usd.Stage.CreateNew(str(two))
    for name in ("A", "B"):
        stage.DefinePrim(f"/{name}").GetReferences().AddReference(os.path.relpath(SOURCE, tmp_path))
    stage.GetRootLayer().Save()
    r = _run("run", two, ROBOT, "-o", tmp_path / "o.usda", "--source-skeleton", "Skeleton")
    _refused(r, two, "could be any of /A/Skeleton, /B/Skeleton", "whole path")
    assert _run("run", two, ROBOT, "-o", tmp_path / "o.usda", "--source-skeleton", "B/Skeleton", "--frames", "0:3",
                "-q").exit_code == 0  # fmt: skip


@pytest.mark.parametrize("unit", ["1e-12", "1e3"])
def test_a_bvh_unit_making_an_absurd_figure_is_refused(tmp_path, unit):
    """``--meters-per-unit 1e-12`` wrote a 0.00 m figure, exit 0."""
    clip = tmp_path / "clip.bvh"
    clip.write_text(bvh_text())
    _refused(_run("convert", clip, tmp_path / "o.usda", "--meters-per-unit", unit), clip, "m tall", "--meters-per-unit")
    assert not (tmp_path / "o.usda").exists()
