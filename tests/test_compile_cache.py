"""The first run after an install says that it compiles the solver; later runs say nothing."""

import os
import subprocess
import sys

from click.testing import CliRunner
from conftest import SAMPLE_DATA

from cli.main import cli
from retarget.solver.compile_cache import compile_notice, solver_is_cached

SOURCE = SAMPLE_DATA / "source_walk.usda"
ROBOT = SAMPLE_DATA / "target_robot.usda"


def _env(cache_dir) -> dict:
    return {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir), "CI": "1"}


def test_an_empty_cache_is_seen_as_such(tmp_path):
    probe = "from retarget.solver.compile_cache import solver_is_cached; print(solver_is_cached())"
    out = subprocess.run([sys.executable, "-c", probe], env=_env(tmp_path), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_the_first_run_says_it_compiles_and_the_second_does_not(tmp_path):
    argv = [sys.executable, "-m", "cli", "run", str(SOURCE), str(ROBOT), "--frames", "0:3", "-q"]
    cache = tmp_path / "numba-cache"
    first = subprocess.run([*argv, "-o", str(tmp_path / "a.usda")], env=_env(cache), capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    assert "compiling the solver, once: about" in first.stderr
    second = subprocess.run([*argv, "-o", str(tmp_path / "b.usda")], env=_env(cache), capture_output=True, text=True)
    assert second.returncode == 0, second.stderr
    assert "compiling" not in second.stderr


def test_a_warm_process_has_nothing_to_say(tmp_path):
    for name in ("x.usda", "y.usda"):  # the first may compile, if no earlier test did
        argv = ["run", str(SOURCE), str(ROBOT), "--frames", "0:3", "-o", str(tmp_path / name)]
        result = CliRunner().invoke(cli, argv)
        assert result.exit_code == 0, result.output
    assert solver_is_cached() is True and compile_notice() is None
    assert "compiling" not in result.output


def _processes_with_cache(cache_dir) -> list[int]:
    """PIDs of live processes whose environment names ``cache_dir`` as their numba cache."""
    found, key = [], f"NUMBA_CACHE_DIR={cache_dir}".encode()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/environ", "rb") as f:
                    if key in f.read().split(b"\0"):
                        found.append(int(entry))
            except OSError:
                pass
    return found


def test_a_first_compile_is_shared_with_a_helper_that_is_gone_afterwards(tmp_path):
    """The helper compiles the solve's leaves into the cache for the argument types the solve uses (so the solve
    loads them instead of compiling them again), and no process is left when the run ends."""
    cache = tmp_path / "numba-cache"
    script = (
        "import sys\n"
        "from retarget.pipeline import retarget\n"
        "from retarget.solver import kernels, qcp\n"
        f"retarget({str(SOURCE)!r}, {str(ROBOT)!r}, frames=(0, 3))\n"
        "for f in (kernels._final_errors, kernels._unchart, qcp.rotation_from_entries):\n"
        "    print(f.__name__, sum(f.stats.cache_hits.values()))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], env=_env(cache), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert _processes_with_cache(cache) == []
    hits = dict(line.split() for line in out.stdout.splitlines())
    # each is loaded from the helper's compile, unless the helper had not written it yet (then the run compiled it)
    assert sum(int(v) for v in hits.values()) >= 1, out.stdout
