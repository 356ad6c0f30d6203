"""A command's outputs are all or nothing, never an input or each other, and never overwrite unasked
The CLI as a user runs it, on real files."""

import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import SAMPLE_DATA
from hostile_files import bvh_text, start_batch

from retarget.errors import OutputError
from retarget.io import usd
from retarget.io.usd import PackagingWarning
from retarget.outputs import OutputSet, partial_path, write_text_atomic
from retarget_cli.main import cli

SOURCE = SAMPLE_DATA / "source_walk.usda"
ROBOT = SAMPLE_DATA / "target_robot.usda"
ROOT = Path(__file__).resolve().parents[1]


def _run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture
def work(tmp_path):
    """Copies of the inputs in a folder of their own, and their bytes to compare afterwards."""
    src, tgt = tmp_path / "src.usda", tmp_path / "robot.usda"
    shutil.copy(SOURCE, src)
    shutil.copy(ROBOT, tgt)
    return tmp_path, src, tgt, {p: p.read_bytes() for p in (src, tgt)}


def _untouched(folder, before, extra=()):
    assert sorted(p.name for p in folder.iterdir()) == sorted([p.name for p in before] + list(extra))
    for p, data in before.items():
        assert p.read_bytes() == data


def test_a_failing_recording_leaves_no_output(work, monkeypatch):
    folder, src, tgt, before = work
    import retarget.viz.record as record

    def full_disk(result, path, **kw):
        Path(path).write_bytes(b"half a recording")
        raise OutputError(f"{path}: could not write (No space left on device)")

    monkeypatch.setattr(record, "record_result", full_disk)
    r = _run("run", src, tgt, "-o", folder / "o.usda", "--rrd", folder / "o.rrd", "--report", folder / "o.json",
             "--frames", "0:3", "-q")  # fmt: skip
    assert r.exit_code == 1 and "No space left" in r.stderr
    _untouched(folder, before)


def test_outputs_appear_together(work):
    folder, src, tgt, before = work
    r = _run("run", src, tgt, "-o", folder / "o.usda", "--rrd", folder / "o.rrd", "--report", folder / "o.json",
             "--frames", "0:3", "-q")  # fmt: skip
    assert r.exit_code == 0, r.output
    _untouched(folder, before, ["o.usda", "o.rrd", "o.json"])


@pytest.mark.parametrize("alias", ["same", "dotdot", "symlink", "hardlink", "case"])
def test_two_outputs_or_an_input_under_another_name_are_refused(work, alias):
    folder, src, tgt, before = work
    (folder / "sub").mkdir()
    out = folder / "o.usda"
    if alias == "same":
        other = out
    elif alias == "dotdot":
        other = folder / "sub" / ".." / "o.usda"
    elif alias == "symlink":
        other = folder / "sub" / "link.json"
        other.symlink_to(out)
    elif alias == "hardlink":
        out.write_text("earlier")
        other = folder / "sub" / "hard.json"
        os.link(out, other)
    else:
        other = folder / "O.USDA"
    before_all = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    r = _run("run", src, tgt, "-o", out, "--report", other, "--force", "--frames", "0:3")
    assert r.exit_code == 1, r.output
    assert ("twice" in r.stderr or "not a regular file" in r.stderr) and len(r.stderr.strip().splitlines()) == 1
    assert {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()} == before_all
    # an output naming an input through the same tricks
    (folder / "sub" / "tgt.usda").symlink_to(tgt)
    os.link(src, folder / "sub" / "src_hard.usda")
    for target_alias in (folder / "sub" / ".." / "robot.usda", folder / "sub" / "tgt.usda",
                         folder / "sub" / "src_hard.usda", folder / "ROBOT.usda"):  # fmt: skip
        r = _run("run", src, tgt, "-o", folder / "fine.usda", "--report", target_alias, "--force", "--frames", "0:3")
        assert r.exit_code == 1 and "input" in r.stderr, (target_alias, r.output)
    for p, data in before.items():
        assert p.read_bytes() == data
    assert not (folder / "fine.usda").exists()


def test_overwrite_rule_every_command(work):
    folder, src, tgt, before = work
    keep = folder / "keep.usda"
    keep.write_text("mine")
    assert _run("run", src, tgt, "-o", keep, "--frames", "0:3").exit_code == 1
    demo = folder / "demo"
    demo.mkdir()
    (demo / "walk_on_robot.report.json").write_text("mine")
    r = _run("demo", "--out", demo, "--no-rrd")
    assert r.exit_code == 1 and "exists" in r.stderr
    assert [p.name for p in demo.iterdir()] == ["walk_on_robot.report.json"]
    assert (demo / "walk_on_robot.report.json").read_text() == "mine"
    lib = folder / "lib"
    lib.mkdir()
    shutil.copy(SOURCE, lib / "walk.usda")
    out = folder / "out"
    out.mkdir()
    (out / "walk.usdc").write_text("unrelated")
    r = _run("batch", lib, "--target", tgt, "--out-dir", out, "--jobs", "1", "-q")
    assert r.exit_code == 1 and "--skip-existing" in r.stderr and "--force" in r.stderr
    assert (out / "walk.usdc").read_text() == "unrelated" and sorted(p.name for p in out.iterdir()) == ["walk.usdc"]
    bvh = folder / "clip.bvh"
    bvh.write_text(bvh_text())
    keep_rrd = folder / "keep.rrd"
    keep_rrd.write_text("mine too")
    assert _run("convert", bvh, keep).exit_code == 1
    assert _run("view", src, "--rrd", keep_rrd).exit_code == 1
    assert keep.read_text() == "mine" and keep_rrd.read_text() == "mine too"


def test_two_runs_to_one_output_one_wins(work):
    folder, src, tgt, before = work
    out = folder / "o.usda"
    args = [sys.executable, "-m", "retarget_cli", "run", str(src), str(tgt), "-o", str(out), "--frames", "0:40", "-q"]
    procs = [subprocess.Popen(args, stderr=subprocess.PIPE, text=True, cwd=ROOT, env={**os.environ, "CI": "1"})
             for _ in range(2)]  # fmt: skip
    codes = sorted(p.wait(timeout=300) for p in procs)
    errors = [p.stderr.read() for p in procs]
    assert codes == [0, 1], errors
    assert any("exists" in e for e in errors)
    assert usd.read_animation(out).num_frames == 40
    _untouched(folder, before, ["o.usda"])


def test_a_file_written_meanwhile_is_not_replaced(tmp_path):
    out = tmp_path / "o.json"
    with pytest.raises(OutputError, match="exists"):
        with OutputSet() as outputs:
            outputs.add(out)
            write_text_atomic(outputs.staged(out), "second")
            out.write_text("first")  # another run finished first
    assert out.read_text() == "first" and os.listdir(tmp_path) == ["o.json"]


def test_a_folder_another_run_makes_meanwhile_is_shared(tmp_path, monkeypatch):
    """Two batch workers copying one texture both find its folder missing; the one that makes it second
    goes on (the race CI met), and does not remove the other's folder when it fails."""
    folder = tmp_path / "figure_assets"
    make = Path.mkdir

    def made_by_another_run_first(self, *args, **kwargs):
        if self == folder:
            make(self)  # the other worker wins the race
        return make(self, *args, **kwargs)

    monkeypatch.setattr(Path, "mkdir", made_by_another_run_first)
    outputs = OutputSet()
    staged = outputs.attach(folder / "skin.png")
    monkeypatch.undo()
    staged.write_bytes(b"png")
    outputs.abort()
    assert folder.is_dir() and os.listdir(folder) == []


def test_batch_summary_never_overwrites_an_input(work):
    folder, src, tgt, before = work
    cfg = folder / "walk.csv"  # a config of any name: the summary's .csv must not land on it
    assert _run("map", src, tgt, "-o", folder / "walk.toml").exit_code == 0
    (folder / "walk.toml").rename(cfg)
    before[cfg] = cfg.read_bytes()
    lib = folder / "lib"
    lib.mkdir()
    clip = lib / "walk.usda"
    shutil.copy(SOURCE, clip)
    before[clip] = clip.read_bytes()
    for summary in (tgt, clip, folder / "walk.json"):
        args = ["batch", lib, "--target", tgt, "-c", cfg, "--out-dir", folder / "out", "--summary", summary, "-q"]
        r = _run(*args, "--force")
        assert r.exit_code == 1 and "input" in r.stderr, (summary, r.output)
        assert not (folder / "out").exists()
    for p, data in before.items():
        assert p.read_bytes() == data, p


def test_checks_come_before_any_work(work):
    folder, src, tgt, before = work
    r = _run("run", src, tgt, "-o", folder / "o.usda", "--report", folder / "missing" / "r.json")
    assert r.exit_code == 1 and "does not exist" in r.stderr
    long_name = "x" * 250 + ".usda"  # a legal name; its partial name would be too long
    r = _run("run", src, tgt, "-o", folder / long_name, "--frames", "0:2", "-q")
    assert r.exit_code == 0, r.output
    assert (folder / long_name).exists()
    assert len(partial_path(folder / long_name).name) <= 255
    lib = folder / "lib"
    lib.mkdir()
    shutil.copy(SOURCE, lib / "walk.usda")
    r = _run("batch", lib, "--target", tgt, "--out-dir", folder / "new", "--summary", folder / "no" / "s.json")
    assert r.exit_code == 1 and not (folder / "new").exists()
    r = _run("batch", lib, "--target", tgt, "--out-dir", folder / "new2", "--scheduler", "tcp://127.0.0.1:1")
    assert r.exit_code == 1 and not (folder / "new2").exists()  # no Dask, or no scheduler there


def test_leftovers_of_a_killed_run_are_removed(work):
    folder, src, tgt, before = work
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = folder / f".o.partial-{dead.pid}.usda"
    stale.write_text("half")
    alive = folder / f".o.partial-{os.getppid()}.usda"  # a running process: not ours to remove
    alive.write_text("busy")
    r = _run("run", src, tgt, "-o", folder / "o.usda", "--frames", "0:2", "-q")
    assert r.exit_code == 0
    assert not stale.exists() and alive.exists()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_leave_no_partial_file(tmp_path, sig):
    out, proc = start_batch(tmp_path, SOURCE, ROBOT, 4, "--jobs", "1", "--format", "usda", stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (out.exists() and any(out.iterdir())):
        time.sleep(0.01)  # until the first (partial) file appears
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode in (0, 128 + sig), err
    assert "Traceback" not in err
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]


def test_usdz_packages_only_the_targets_own_files(tmp_path):
    secret = tmp_path / "secret"
    secret.mkdir()
    (secret / "private.txt").write_text("do not ship")
    asset = tmp_path / "asset"
    asset.mkdir()
    (asset / "tex.png").write_bytes(b"\x89PNG texture")
    text = ROBOT.read_text()
    shader = ('def Shader "Leak"\n{\n    asset inputs:a = @/etc/hostname@\n'
              '    asset inputs:b = @../secret/private.txt@\n    asset inputs:c = @./tex.png@\n}\n')  # fmt: skip
    tgt = asset / "robot.usda"
    tgt.write_text(text + "\n" + shader)
    out = tmp_path / "o.usdz"
    with pytest.warns(PackagingWarning, match=r"o\.usdz: 2 asset path.*not packaged.*private\.txt"):
        r = _run("run", SOURCE, tgt, "-o", out, "--frames", "0:2", "-q")
    assert r.exit_code == 0, r.output
    names = zipfile.ZipFile(out).namelist()
    assert "tex.png" in names
    assert not any("private" in n or "hostname" in n for n in names), names
    assert b"do not ship" not in out.read_bytes()


def _figure(tmp_path):
    from usd_figure import write_figure

    shots = tmp_path / "shots"
    shots.mkdir()
    return write_figure(tmp_path / "assets", keys=(0.0,), mover_keys=(0.0,)), shots  # a .usdz with a texture


def test_assets_copied_beside_an_output_are_in_its_transaction(tmp_path, monkeypatch):
    """The target's texture copied beside a .usda output appears with the outputs or not at all."""
    import retarget.viz.record as record

    target, shots = _figure(tmp_path)
    real = record.record_result

    def full_disk(result, path, **kw):
        raise OutputError(f"{path}: could not write (No space left on device)")

    monkeypatch.setattr(record, "record_result", full_disk)
    r = _run("run", SOURCE, target, "-o", shots / "a.usda", "--rrd", shots / "a.rrd", "--frames", "0:2", "-q")
    assert r.exit_code == 1 and "No space left" in r.stderr
    assert list(shots.iterdir()) == []  # no texture, no assets folder, no partial file
    monkeypatch.setattr(record, "record_result", real)
    r = _run("run", SOURCE, target, "-o", shots / "a.usda", "--rrd", shots / "a.rrd", "--frames", "0:2", "-q")
    assert r.exit_code == 0, r.output
    skin = shots / "figure_assets" / "textures" / "skin.png"
    assert sorted(p.name for p in shots.iterdir()) == ["a.rrd", "a.usda", "figure_assets"] and skin.is_file()
    assert "@./figure_assets/textures/skin.png@" in (shots / "a.usda").read_text()


def test_outputs_sharing_copied_assets_follow_the_overwrite_rule(tmp_path):
    target, shots = _figure(tmp_path)
    skin = shots / "figure_assets" / "textures" / "skin.png"
    assert _run("run", SOURCE, target, "-o", shots / "a.usda", "--frames", "0:2", "-q").exit_code == 0
    original = skin.read_bytes()
    r = _run("run", SOURCE, target, "-o", shots / "b.usda", "--frames", "0:2", "-q")  # the same texture: shared
    assert r.exit_code == 0, r.output
    skin.write_bytes(b"edited by hand")
    r = _run("run", SOURCE, target, "-o", shots / "c.usda", "--frames", "0:2", "-q")
    assert r.exit_code == 1 and "skin.png: exists with other contents (use --force" in r.stderr
    assert not (shots / "c.usda").exists() and skin.read_bytes() == b"edited by hand"
    assert not [p for p in shots.rglob(".*")]
    r = _run("run", SOURCE, target, "-o", shots / "c.usda", "--frames", "0:2", "-q", "--force")
    assert r.exit_code == 0, r.output
    assert skin.read_bytes() == original


def test_layer_options_are_checked_before_any_work(tmp_path, monkeypatch):
    import retarget.pipeline as pipeline
    from retarget.batching import batch

    target, shots = _figure(tmp_path)

    def no_work(*args, **kwargs):
        raise AssertionError("retargeted before the outputs were checked")

    monkeypatch.setattr(pipeline, "retarget", no_work)
    r = _run("run", SOURCE, target, "-o", shots / "a.usdz", "--layer")
    assert r.exit_code == 1 and "self-contained" in r.stderr and "Traceback" not in r.output
    r = _run("run", SOURCE, target, "-o", shots / "a.usda", "--rrd", shots / "a.usdz", "--layer", "reference")
    assert r.exit_code == 1 and "a.usdz: output must end in .rrd" in r.stderr
    assert list(shots.iterdir()) == []
    with pytest.raises(OutputError, match="layer mode must be one of"):
        batch([SOURCE], target, shots / "out", layer="over")
    with pytest.raises(OutputError, match="self-contained"):
        batch([SOURCE], target, shots / "out", ext=".usdz", layer="sublayer")
    assert list(shots.iterdir()) == []


def test_a_killed_runs_packing_folder_is_removed(tmp_path):
    """A .usdz is assembled in a hidden working folder; one left by a killed run goes with its partial files."""
    target, shots = _figure(tmp_path)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = shots / f".o.partial-{dead.pid}.work"
    (stale / "textures").mkdir(parents=True)
    (stale / "o.usdc").write_text("half")
    r = _run("run", SOURCE, target, "-o", shots / "o.usdz", "--frames", "0:2", "-q")
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in shots.iterdir()) == ["o.usdz"]
    assert zipfile.ZipFile(shots / "o.usdz").namelist() == ["o.usdc", "textures/skin.png"]


def test_batch_clips_share_the_copied_assets(tmp_path):
    """Clips retargeted at once onto a .usdz target each copy its texture beside their output: one copy, kept."""
    target, shots = _figure(tmp_path)
    clips = tmp_path / "clips"
    clips.mkdir()
    for name in ("a", "b", "c"):
        shutil.copy(SOURCE, clips / f"{name}.usda")
    r = _run("batch", clips, "--target", target, "--out-dir", shots, "--jobs", "2", "--format", "usda", "-q")
    assert r.exit_code == 0, r.output
    assert sorted(p.relative_to(shots).as_posix() for p in shots.rglob("*")) == [
        "a.usda", "b.usda", "c.usda", "figure_assets", "figure_assets/textures", "figure_assets/textures/skin.png",
        "summary.csv", "summary.json"]  # fmt: skip
    r = _run("batch", clips, "--target", target, "--out-dir", shots, "--jobs", "2", "--format", "usda", "-q",
             "--force")  # fmt: skip
    assert r.exit_code == 0, r.output
