"""Ctrl-C: the batch's fork server and workers never take it, a Ctrl-C a library swallowed still stops the
command, and the command ends by SIGINT after its one line (what a shell loop around it needs)."""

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

SOURCE = SAMPLE_DATA / "source_walk.usda"
TARGET = SAMPLE_DATA / "target_character.usda"


def _blocked_and_ignored(pid: int) -> tuple[int, int]:
    """The SigBlk and SigIgn masks of process ``pid`` (bit ``n - 1`` is signal ``n``)."""
    fields = dict(line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines() if ":" in line)
    return int(fields["SigBlk"], 16), int(fields["SigIgn"], 16)


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_the_fork_server_starts_with_ctrl_c_blocked_and_the_batch_keeps_its_handler(tmp_path):
    """The fork server imports for a second before it ignores SIGINT itself; it must start with SIGINT blocked
    (it printed a traceback under the batch's one line). Multiprocessing's resource tracker unblocks SIGINT when
    it starts, and the server used to start right after it, unblocked; ignoring SIGINT in the batch's process
    meanwhile dropped a Ctrl-C that the kernel gave to one of its other threads."""
    script = f"""
import signal, sys
sys.path[:0] = {sys.path!r}
from retarget import batching
before = signal.getsignal(signal.SIGINT)
batching.start_fork_server(2)
from multiprocessing import forkserver
print(forkserver._forkserver._forkserver_pid, signal.getsignal(signal.SIGINT) is before, flush=True)
sys.stdin.read()
"""
    proc = subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "CI": "1"}, cwd=tmp_path)  # fmt: skip
    try:
        pid, kept = proc.stdout.readline().split()
        blocked, _ = _blocked_and_ignored(int(pid))
        assert blocked & (1 << (signal.SIGINT - 1)), f"fork server SigBlk {blocked:x}"
        assert kept == "True"
    finally:
        proc.communicate("", timeout=60)


def test_a_ctrl_c_a_library_swallowed_stops_the_command_before_its_work(tmp_path):
    """trimesh's optional imports catch BaseException, so a Ctrl-C during them ran the whole command anyway."""
    from retarget_cli import _common
    from retarget_cli.main import cli

    out = tmp_path / "out.usda"
    _common.CTRL_C.append(signal.SIGINT)
    try:
        result = CliRunner().invoke(cli, ["run", str(SOURCE), str(TARGET), "-o", str(out), "-q"])
    finally:
        _common.CTRL_C.clear()
    assert isinstance(result.exception, SystemExit) and result.exit_code == 1, result.output  # click's Abort
    assert "Aborted" in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_ctrl_c_turned_into_another_error_is_still_a_ctrl_c(tmp_path, monkeypatch):
    """numba turns a KeyboardInterrupt inside its import into an ImportError: that was reported as a bug
    (exit 70, "numba._devicearray failed to import")."""
    from retarget_cli import _common
    from retarget_cli.main import cli

    def interrupted_import(*args, **kwargs):
        _common.CTRL_C.append(signal.SIGINT)
        raise ImportError("numba._devicearray failed to import")

    monkeypatch.setattr("retarget.pipeline.retarget_file", interrupted_import)
    try:
        result = CliRunner().invoke(cli, ["run", str(SOURCE), str(TARGET), "-o", str(tmp_path / "o.usda"), "-q"])
    finally:
        _common.CTRL_C.clear()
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
