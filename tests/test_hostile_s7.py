"""Hostile input against the features added since the last attack (session 7): the robot model cache on disk,
virtual toes, BVH read in blocks of rows, the labeller's refusals, ``--reference-frame``, ``map`` then ``run -c``,
``batch --timings``, interrupts. Every test drives the CLI on real files it writes, and failed before its fix."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import SAMPLE_DATA
from conftest import test_robot_xml as robot_xml
from hostile_files import alive, bvh_text, descendants

ROOT = Path(__file__).resolve().parents[1]
SOURCE = SAMPLE_DATA / "source_walk.usda"


def _cli(*args, cwd, env=None, **kw):
    """``python -m retarget_cli ARGS`` in ``cwd``, with the model cache as ``env`` says (off by default)."""
    environ = {**os.environ, "CI": "1", "NUMBA_NUM_THREADS": "1", **(env or {})}
    return subprocess.run([sys.executable, "-m", "retarget_cli", *map(str, args)], capture_output=True, text=True,
                          env=environ, cwd=cwd, **kw)  # fmt: skip


def _cache_env(folder: Path) -> dict:
    return {"RETARGET_NO_MODEL_CACHE": "0", "RETARGET_MODEL_CACHE_DIR": str(folder)}


@pytest.fixture
def robot(tmp_path) -> Path:
    path = tmp_path / "bot.xml"
    path.write_text(robot_xml())
    return path


def test_a_damaged_cached_model_of_the_right_size_is_compiled_again_silently(tmp_path, robot):
    """A cached model overwritten with zeros (its size kept) made MuJoCo print a warning on stderr and write a
    MUJOCO_LOG.TXT into the user's current folder."""
    pytest.importorskip("mujoco")
    cache, work = tmp_path / "cache", tmp_path / "work"
    work.mkdir()
    first = _cli("run", SOURCE, robot, "-o", tmp_path / "a.npz", "-q", cwd=work, env=_cache_env(cache))
    assert first.returncode == 0, first.stderr
    (saved,) = cache.glob("*.mjb")
    saved.write_bytes(b"\0" * saved.stat().st_size)
    again = _cli("run", SOURCE, robot, "-o", tmp_path / "b.npz", "-q", cwd=work, env=_cache_env(cache))
    assert again.returncode == 0, again.stderr
    assert again.stderr == "" and again.stdout == "", again.stderr
    assert not (work / "MUJOCO_LOG.TXT").exists()
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    assert saved.read_bytes()[:4] != b"\0" * 4  # compiled again and saved over the damaged file


def test_a_full_cache_disk_says_nothing(tmp_path, robot, tiny_disk):
    """A cache folder on a full disk made MuJoCo print ``WARNING: Could not save model`` and write a
    MUJOCO_LOG.TXT into the user's current folder."""
    pytest.importorskip("mujoco")
    (tiny_disk / "filler").write_bytes(b"x" * (90 * 1024))  # a few KiB left: less than the model's 33 KB
    work = tmp_path / "work"
    work.mkdir()
    proc = _cli("run", SOURCE, robot, "-o", tmp_path / "a.npz", "-q", cwd=work, env=_cache_env(tiny_disk / "m"))
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "", proc.stderr
    assert not (work / "MUJOCO_LOG.TXT").exists()
    assert not list((tiny_disk / "m").iterdir())  # no partial file left


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def _ctrl_c_as_a_terminal() -> None:
    """In the child before its exec: SIGINT as a terminal delivers it (a test run started in the background by a
    shell inherits it ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_ctrl_c_while_the_batchs_fork_server_imports_is_one_line(tmp_path):
    """Ctrl-C at a terminal reaches the whole process group: the fork server, still importing its preload
    modules, printed a KeyboardInterrupt traceback under the batch's ``Interrupted.``."""
    lib = tmp_path / "clips ü"
    lib.mkdir()
    for k in range(3):
        (lib / f"walk {k}.usda").write_bytes(SOURCE.read_bytes())
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "retarget_cli", "batch", str(lib), "-t", str(SAMPLE_DATA / "target_character.usda"),
           "-o", str(out), "-j", "2"]  # fmt: skip
    env = {**os.environ, "CI": "1", "NUMBA_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_ctrl_c_as_a_terminal)  # fmt: skip
    deadline, family = time.monotonic() + 60, set()
    while time.monotonic() < deadline and not any("forkserver" in _cmdline(p) for p in family):
        family |= descendants(proc.pid)
        time.sleep(0.01)
    assert any("forkserver" in _cmdline(p) for p in family), family
    time.sleep(0.2)  # the server is importing pxr, numba and the solver (over a second)
    family |= descendants(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C does
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGINT, err
    assert err.strip() == "Interrupted.", err
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(alive(p) for p in family):
        time.sleep(0.1)
    assert not [p for p in family if alive(p)]
    assert not out.exists() or not any(out.iterdir())
    assert sorted(p.name for p in lib.iterdir()) == ["walk 0.usda", "walk 1.usda", "walk 2.usda"]


def test_a_batch_into_its_own_source_folder_says_why_it_finds_no_clip(tmp_path):
    """``batch clips -o clips`` said ``clips: matches no .usd/.usda/.usdc/.usdz/.bvh files`` of a folder full of
    clips: a batch never reads its own output folder, and the message did not say so."""
    lib = tmp_path / "clips"
    lib.mkdir()
    (lib / "walk.usda").write_bytes(SOURCE.read_bytes())
    proc = _cli("batch", lib, "-t", SAMPLE_DATA / "target_character.usda", "-o", lib, "-q", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(lib) in lines[0] and "output folder" in lines[0] and "--out-dir" in lines[0], lines
    assert sorted(p.name for p in lib.iterdir()) == ["walk.usda"]


def test_a_frame_as_the_targets_reference_is_refused(tmp_path):
    """``[target] reference = 1000000`` (the config ``map`` writes says ``a frame`` is allowed there) was dropped
    without a word: the run used the target's automatic pose."""
    config = tmp_path / "c.toml"
    config.write_text("version = 1\n[target]\nreference = 1000000\n")
    out = tmp_path / "o.usda"
    proc = _cli("run", SOURCE, SAMPLE_DATA / "target_character.usda", "-c", config, "-o", out, "-q", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(config) in lines[0] and "target.reference" in lines[0], lines
    assert not out.exists()
    mapped = tmp_path / "m.toml"
    proc = _cli("map", SOURCE, SAMPLE_DATA / "target_character.usda", "-o", mapped, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    target_table = mapped.read_text().split("[target]", 1)[1].split("\n[", 1)[0]
    assert "a frame" not in target_table, target_table


def test_a_clip_whose_name_holds_glob_characters_is_that_file(tmp_path):
    """``batch "take [a].usda"`` took the existing file's name for a glob pattern (``[a]`` matching ``a``) and said
    it matches no files."""
    folder = tmp_path / "clips ü"
    folder.mkdir()
    clip = folder / "take [a] #1.usda"
    clip.write_bytes(SOURCE.read_bytes())
    out = tmp_path / "out"
    proc = _cli("batch", clip, "-t", SAMPLE_DATA / "target_character.usda", "-o", out, "-q", "-j", "1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert len(list(out.glob("*.usdc"))) == 1, sorted(out.iterdir())


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ('<body name="base" pos="0 0 0.93">', '<body name="base" pos="nan 0 0.93">'),
        ('range="0 150"', 'range="nan 150"'),
    ],
    ids=["position", "range"],
)
def test_a_nan_in_a_robot_file_is_refused_in_one_line(tmp_path, old, new):
    """A NaN in an MJCF: MuJoCo printed ``WARNING: XML contains a 'NaN'`` twice (and wrote MUJOCO_LOG.TXT into
    the current folder), then the run said ``the rest pose holds NaN or infinite values`` naming no file (a NaN
    position), or went on and wrote an output (a NaN joint range)."""
    pytest.importorskip("mujoco")
    text = robot_xml()
    assert old in text
    robot = tmp_path / "nan bot.xml"
    robot.write_text(text.replace(old, new, 1))
    out = tmp_path / "o.npz"
    proc = _cli("run", SOURCE, robot, "-o", out, "-q", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(robot) in lines[0] and "NaN" in lines[0], lines
    assert proc.stdout == "" and not out.exists() and not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_no_model_cache_false_leaves_the_cache_on(tmp_path, robot):
    """``RETARGET_NO_MODEL_CACHE=false`` turned the cache off (any value but ``0`` did), where
    ``RETARGET_DEBUG=false`` means off."""
    pytest.importorskip("mujoco")
    cache = tmp_path / "cache"
    env = {**_cache_env(cache), "RETARGET_NO_MODEL_CACHE": "false"}
    proc = _cli("run", SOURCE, robot, "-o", tmp_path / "a.npz", "-q", cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr
    assert len(list(cache.glob("*.mjb"))) == 1
    env["RETARGET_NO_MODEL_CACHE"] = "1"
    proc = _cli(
        "run",
        SOURCE,
        robot,
        "-o",
        tmp_path / "b.npz",
        "-q",
        cwd=tmp_path,
        env={**env, "RETARGET_MODEL_CACHE_DIR": str(tmp_path / "c2")},
    )
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / "c2").exists()


def test_map_with_a_negative_reference_frame_then_run_with_its_config(tmp_path):
    """``map --reference-frame -1`` wrote ``reference = -1`` (the last frame, as ``run --reference-frame -1`` takes
    it), which ``run -c`` then refused: ``expected auto | rest or a frame number, got an integer -1``."""
    target = SAMPLE_DATA / "target_character.usda"
    config = tmp_path / "m.toml"
    proc = _cli("map", SOURCE, target, "-o", config, "--reference-frame", "-1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "reference = -1" in config.read_text()
    proc = _cli("run", SOURCE, target, "-c", config, "-o", tmp_path / "o.usda", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    direct = _cli("run", SOURCE, target, "--reference-frame", "-1", "-o", tmp_path / "d.usda", cwd=tmp_path)
    assert direct.returncode == 0, direct.stderr
    line = next(x for x in proc.stdout.splitlines() if x.startswith("reference pose"))
    assert "source frame" in line and line in direct.stdout, (proc.stdout, direct.stdout)
    bad = tmp_path / "bad.toml"
    bad.write_text(config.read_text().replace("reference = -1", "reference = -100000", 1))
    proc = _cli("run", SOURCE, target, "-c", bad, "-o", tmp_path / "b.usda", cwd=tmp_path)
    assert proc.returncode == 1 and "not in the motion" in proc.stderr and str(bad) in proc.stderr, proc.stderr


def test_a_failed_clip_whose_name_holds_a_newline_is_one_line(tmp_path):
    """A clip named ``bad<newline>name.bvh`` that failed: its ``failed:`` line broke in two (and named the file
    twice, the error's name being one line already) and so did its row of the table."""
    lib = tmp_path / "lib"
    lib.mkdir()
    bad = lib / "bad\nname, 'q'.bvh"
    bad.write_text(bvh_text(motion=["0 nan " + " ".join(["1"] * 22)] * 3))
    (lib / "good.usda").write_bytes(SOURCE.read_bytes())
    out = tmp_path / "out"
    proc = _cli("batch", lib, "-t", SAMPLE_DATA / "target_character.usda", "-o", out, "-j", "1", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    failed = [line for line in proc.stderr.splitlines() if line]
    assert len(failed) == 1 and failed[0].startswith("failed: ") and "NaN" in failed[0], proc.stderr
    assert failed[0].count("name, 'q'.bvh") == 1, failed
    rows = proc.stdout.splitlines()
    assert len(rows) == 4 and rows[1].startswith("bad name, 'q'.bvh") and rows[2].startswith("good.usda"), rows


def test_an_output_below_a_file_says_the_file_is_not_a_folder(tmp_path):
    """``-o clip.bvh/out.usda`` said ``folder clip.bvh does not exist`` of a file that exists."""
    from click.testing import CliRunner

    from retarget_cli.main import cli

    clip = tmp_path / "clip.usda"
    clip.write_bytes(SOURCE.read_bytes())
    out = clip / "out.usda"
    r = CliRunner().invoke(cli, ["run", str(clip), str(SAMPLE_DATA / "target_character.usda"), "-o", str(out), "-q"])
    assert r.exit_code == 1, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(out) in lines[0] and "is a file, not a folder" in lines[0], lines
    assert clip.read_bytes() == SOURCE.read_bytes()


def test_skip_existing_does_not_take_a_folder_for_a_done_output(tmp_path):
    """``batch --skip-existing`` counted a folder named like a clip's output as that clip done (skipped, exit 0)."""
    out = tmp_path / "out"
    (out / "walk.usdc").mkdir(parents=True)
    clip = tmp_path / "walk.usda"
    clip.write_bytes(SOURCE.read_bytes())
    target = SAMPLE_DATA / "target_character.usda"
    proc = _cli("batch", clip, "-t", target, "-o", out, "--skip-existing", "-j", "1", "-q", cwd=tmp_path)
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    assert "0 skipped, 1 failed" in proc.stdout, proc.stdout
    failed = proc.stderr.strip().splitlines()
    assert len(failed) == 1 and "walk.usdc" in failed[0] and "folder" in failed[0], failed
    assert (out / "walk.usdc").is_dir()
