"""Ctrl-C, SIGTERM, SIGHUP: the batch's fork server and workers never take Ctrl-C, a stop a library swallowed
still stops the command (and none of its outputs is written), a second signal never cuts the removal of the
partial files short, and the command ends by SIGINT after its one line (what a shell loop around it needs), or
exits 128 + the signal after "Terminated."."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import CMU_BVH, SAMPLE_DATA
from hostile_files import descendants

from retarget import outputs
from retarget.errors import RetargetError

SOURCE = SAMPLE_DATA / "source_walk.usda"
TARGET = SAMPLE_DATA / "target_character.usda"


@pytest.fixture(autouse=True)
def _fresh_signal_state():
    """Each test starts with no stop recorded, and leaves none (nor its hooks) to the next."""
    from retarget_cli import _common

    hook, checks = sys.unraisablehook, list(outputs.BEFORE_COMMIT)
    _common.STOPS.clear()
    _common._STOPPING.clear()
    yield
    _common.STOPS.clear()
    _common._STOPPING.clear()
    sys.unraisablehook = hook
    outputs.BEFORE_COMMIT[:] = checks


def _blocked_and_ignored(pid: int) -> tuple[int, int]:
    """The SigBlk and SigIgn masks of process ``pid`` (bit ``n - 1`` is signal ``n``)."""
    fields = dict(line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines() if ":" in line)
    return int(fields["SigBlk"], 16), int(fields["SigIgn"], 16)


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_the_fork_server_starts_with_ctrl_c_blocked_and_the_batch_keeps_its_handler(tmp_path):
    """The fork server imports for a second before it ignores SIGINT itself; it must start with SIGINT blocked
    (it printed a traceback under the batch's one line). Multiprocessing's resource tracker unblocks SIGINT when
    it starts, and the server used to start right after it, unblocked; ignoring SIGINT in the batch's process
    meanwhile dropped a Ctrl-C that the kernel gave to one of its other threads. A hangup (SIGHUP to the process
    group) killed the resource tracker, which the batch then started again to unregister its semaphores: one
    KeyError traceback each; the tracker and the server start with SIGHUP blocked."""
    script = f"""
import signal, sys
sys.path[:0] = {sys.path!r}
from retarget import batching
before = signal.getsignal(signal.SIGINT)
batching.start_fork_server(2)
from multiprocessing import forkserver, resource_tracker
print(forkserver._forkserver._forkserver_pid, resource_tracker._resource_tracker._pid,
      signal.getsignal(signal.SIGINT) is before, flush=True)
sys.stdin.read()
"""
    proc = subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "CI": "1"}, cwd=tmp_path)  # fmt: skip
    try:
        pid, tracker, kept = proc.stdout.readline().split()
        blocked, _ = _blocked_and_ignored(int(pid))
        assert blocked & (1 << (signal.SIGINT - 1)), f"fork server SigBlk {blocked:x}"
        assert blocked & (1 << (signal.SIGHUP - 1)), f"fork server SigBlk {blocked:x}"  # so its workers too
        blocked, _ = _blocked_and_ignored(int(tracker))
        assert blocked & (1 << (signal.SIGHUP - 1)), f"resource tracker SigBlk {blocked:x}"
        assert kept == "True"
    finally:
        proc.communicate("", timeout=60)


def test_a_ctrl_c_a_library_swallowed_stops_the_command_before_its_work(tmp_path):
    """trimesh's optional imports catch BaseException, so a Ctrl-C during them ran the whole command anyway."""
    from retarget_cli import _common
    from retarget_cli.main import cli

    out = tmp_path / "out.usda"
    _common.STOPS.append(signal.SIGINT)
    try:
        result = CliRunner().invoke(cli, ["run", str(SOURCE), str(TARGET), "-o", str(out), "-q"])
    finally:
        _common.STOPS.clear()
    assert isinstance(result.exception, SystemExit) and result.exit_code == 1, result.output  # click's Abort
    assert "Aborted" in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_ctrl_c_turned_into_another_error_is_still_a_ctrl_c(tmp_path, monkeypatch):
    """numba turns a KeyboardInterrupt inside its import into an ImportError: that was reported as a bug
    (exit 70, "numba._devicearray failed to import")."""
    from retarget_cli import _common
    from retarget_cli.main import cli

    def interrupted_import(*args, **kwargs):
        _common.STOPS.append(signal.SIGINT)
        raise ImportError("numba._devicearray failed to import")

    monkeypatch.setattr("retarget.pipeline.retarget_file", interrupted_import)
    try:
        result = CliRunner().invoke(cli, ["run", str(SOURCE), str(TARGET), "-o", str(tmp_path / "o.usda"), "-q"])
    finally:
        _common.STOPS.clear()
    assert "Aborted" in result.output and "internal error" not in result.output, result.output


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_ctrl_c_ends_a_run_by_sigint_after_one_line(tmp_path):
    """After its one line the process ends by SIGINT, every time: a Ctrl-C raised inside code pxr runs through
    Python's C API marked it unhandled, and Python then killed the process by SIGINT after ``sys.exit(130)``,
    at random. pxr swallowed a Ctrl-C during its imports (a warning, then the run went on and wrote its files)."""
    if not CMU_BVH.exists():
        pytest.skip("the CMU clip is not beside the project")
    out = tmp_path / "out.usda"
    proc = subprocess.Popen([sys.executable, "-m", "retarget_cli", "run", str(CMU_BVH), str(TARGET), "-o", str(out)],
                            env={**os.environ, "CI": "1"}, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # fmt: skip
    time.sleep(0.5)  # importing (the clip takes seconds more)
    family = descendants(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGINT, err
    assert err.strip().splitlines()[-1] == "Interrupted." and "Traceback" not in err, err
    assert not out.exists()
    assert not [p for p in family if Path(f"/proc/{p}").exists()]


def _script(tmp_path: Path, body: str) -> Path:
    """A script named ``retarget`` (as the console script is) running ``body``, this test's ``sys.path`` first."""
    path = tmp_path / "bin" / "retarget"
    path.parent.mkdir()
    path.write_text(f"import sys\nsys.path[:0] = {sys.path!r}\n{body}")
    return path


def _run_script(script: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(script), *args], env={**os.environ, "CI": "1"}, cwd=cwd,
                          capture_output=True, text=True, timeout=300)  # fmt: skip


def test_a_sigterm_while_the_command_imports_ends_it_with_its_line_and_143(tmp_path):
    """SIGTERM (or SIGHUP) before the command installed its handlers killed the process by the signal, without
    "Terminated."; it is recorded from the first import of the command's package and raised at its first
    check."""
    out = tmp_path / "out.usda"
    script = _script(tmp_path, "import os, signal, retarget_cli\nos.kill(os.getpid(), signal.SIGTERM)\n"
                               "from retarget_cli.main import main\nmain()\n")  # fmt: skip
    done = _run_script(script, "run", str(SOURCE), str(TARGET), "-o", str(out), "-q", cwd=tmp_path)
    assert done.returncode == 128 + signal.SIGTERM, done
    assert done.stderr.strip().splitlines()[-1] == "Terminated." and "Traceback" not in done.stderr, done.stderr
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["bin"]


def test_a_sigterm_inside_pxr_code_is_recorded_then_stops_the_command():
    """pxr's module loader caught the Terminated a SIGTERM raised in its code and printed it as a warning
    ("Warning: in Tf_PyPostProcessModule ... Error occurred postprocessing module pxr.Vt._vt!"), then the run
    went on and wrote its files (exit 0). Inside pxr's Python code a stop is now only recorded, as a Ctrl-C
    was; the next check raises it, as a Terminated."""
    from retarget_cli import _common

    in_pxr = compile("handler(signal.SIGTERM, sys._getframe())", f"{os.sep}x{os.sep}pxr{os.sep}Tf.py", "exec")
    exec(in_pxr, {"handler": _common.on_stop_signal, "signal": signal, "sys": sys})  # raises nothing
    assert _common.STOPS == [signal.SIGTERM]
    with pytest.raises(_common.Terminated) as stop:
        _common.check_interrupted()
    assert stop.value.signum == signal.SIGTERM


def test_a_swallowed_sigterm_ends_the_command_with_143_and_writes_nothing(tmp_path):
    out = tmp_path / "out.usda"
    script = _script(tmp_path, "import signal\nfrom retarget_cli import _common\nfrom retarget_cli.main import main\n"
                               "_common.STOPS.append(signal.SIGTERM)\nmain()\n")  # fmt: skip
    done = _run_script(script, "run", str(SOURCE), str(TARGET), "-o", str(out), "-q", cwd=tmp_path)
    assert done.returncode == 128 + signal.SIGTERM, done
    assert done.stderr.strip().splitlines()[-1] == "Terminated.", done.stderr
    assert not out.exists()


def test_a_second_ctrl_c_does_not_cut_the_removal_of_the_partial_files_short(tmp_path, monkeypatch):
    """Two Ctrl-Cs 50 ms apart: the second raised a KeyboardInterrupt inside the removal of the first one's
    partial files, and those not yet removed stayed (hidden ``.NAME.partial-PID`` files beside the outputs)."""
    from retarget_cli import _common

    before = signal.signal(signal.SIGINT, _common.on_stop_signal)
    real_unlink = Path.unlink

    def unlink_with_a_ctrl_c(self, missing_ok=False):
        os.kill(os.getpid(), signal.SIGINT)  # the user's second Ctrl-C, while the first one's cleanup runs
        return real_unlink(self, missing_ok=missing_ok)

    try:
        with pytest.raises(KeyboardInterrupt):
            with outputs.OutputSet() as files:
                for name in ("a.usda", "a.rrd", "a.json"):
                    files.staged(files.add(tmp_path / name)).write_text("partial")
                monkeypatch.setattr(Path, "unlink", unlink_with_a_ctrl_c)
                os.kill(os.getpid(), signal.SIGINT)  # the first Ctrl-C
    finally:
        monkeypatch.undo()
        signal.signal(signal.SIGINT, before)
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    assert _common.STOPS == [signal.SIGINT] * 4


def test_a_signal_after_the_outcome_is_only_recorded(tmp_path):
    """A Ctrl-C while Python shut down (threading's _shutdown, an atexit function) printed "Exception ignored
    in ...", traceback and all, under the command's last line."""
    out = tmp_path / "out.usda"
    script = _script(tmp_path, "import atexit, os, signal\nfrom retarget_cli.main import main\n"
                               "atexit.register(lambda: os.kill(os.getpid(), signal.SIGINT))\nmain()\n")  # fmt: skip
    done = _run_script(script, "convert", str(SOURCE), str(out), cwd=tmp_path)
    assert done.returncode == 0, done
    assert "Traceback" not in done.stderr and "Exception ignored" not in done.stderr, done.stderr
    assert out.exists()


def test_an_error_that_follows_a_stop_is_the_stop(tmp_path, monkeypatch):
    """``view``: the Ctrl-C came while the viewer started, and the command said "Error: the rerun viewer exited
    with code 1 on starting" (exit 1) instead of stopping."""
    from retarget_cli import _common
    from retarget_cli.main import cli

    def viewer_gone(*args, **kwargs):
        _common.STOPS.append(signal.SIGINT)  # taken inside pxr's code, or a library swallowed it
        raise RetargetError("the rerun viewer exited with code 1 on starting")

    monkeypatch.setattr("retarget.viz.record.record_files", viewer_gone)
    result = CliRunner().invoke(cli, ["view", str(SOURCE)])
    assert "Aborted" in result.output and "viewer" not in result.output, result.output


def test_a_swallowed_ctrl_c_never_lets_a_command_write_its_output(tmp_path, monkeypatch):
    """``map``, ``convert``, ``view`` check for a swallowed Ctrl-C nowhere else: the output is not renamed into
    place after one (``map`` wrote its config and exited 0)."""
    import retarget.automap
    from retarget_cli import _common
    from retarget_cli.main import cli

    real = retarget.automap.auto_map

    def swallowed(*args, **kwargs):
        try:
            os.kill(os.getpid(), signal.SIGINT)
        except KeyboardInterrupt:  # as trimesh's optional imports do
            pass
        return real(*args, **kwargs)

    monkeypatch.setattr(retarget.automap, "auto_map", swallowed)
    before = signal.signal(signal.SIGINT, _common.on_stop_signal)
    try:
        result = CliRunner().invoke(cli, ["map", str(SOURCE), str(TARGET), "-o", str(tmp_path / "m.toml")])
    finally:
        signal.signal(signal.SIGINT, before)
    assert "Aborted" in result.output, result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_an_interrupted_batch_leaves_no_partial_file_of_its_workers(tmp_path):
    """The batch ends its workers at once on a Ctrl-C or SIGTERM (SIGTERM to each, by default fatal), and a
    worker ended mid-write left its hidden ``.CLIP.partial-PID.usdc`` in the output folder. Here every output
    has such a file of a process that has ended, as a worker ended mid-write leaves; the batch is stopped at
    its first clip, before most of the clips start (each clip removes its own leftovers when it starts)."""
    from retarget.batching import batch, output_names

    clips_dir, out = tmp_path / "clips", tmp_path / "out"
    clips_dir.mkdir(), out.mkdir()
    clips = []
    for k in range(6):
        clips.append(clips_dir / f"walk{k}.usda")
        clips[-1].write_bytes(SOURCE.read_bytes())
    ended = subprocess.Popen(["true"])
    ended.wait()
    for dst in output_names(clips, out, ".usdc"):
        (out / f".{dst.stem}.partial-{ended.pid}{dst.suffix}").write_text("half a file")

    def ctrl_c(done, total, clip):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        batch([str(clips_dir)], TARGET, out, jobs=2, progress=ctrl_c)
    assert not [p.name for p in out.iterdir() if ".partial-" in p.name]
