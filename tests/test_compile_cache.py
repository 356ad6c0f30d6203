"""The first run after an install says that it compiles the solver; later runs say nothing."""

import os
import subprocess
import sys

import pytest
from click.testing import CliRunner
from conftest import SAMPLE_DATA

from retarget.solver.compile_cache import compile_notice, solver_is_cached
from retarget.solver.precompile import HELPER_SHARE
from retarget_cli.main import cli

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
    argv = [sys.executable, "-m", "retarget_cli", "run", str(SOURCE), str(ROBOT), "--frames", "0:3", "-q"]
    cache = tmp_path / "numba-cache"
    first = subprocess.run([*argv, "-o", str(tmp_path / "a.usda")], env=_env(cache), capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    assert "compiling the solver, once: about" in first.stderr
    if (os.cpu_count() or 1) >= 2:  # the helper compiled the polish too, though the robot's solve does not polish
        probe = "from retarget.solver.kernels import _gauss_newton as k; print(len(k._cache._cache_file._load_index()))"
        out = subprocess.run([sys.executable, "-c", probe], env=_env(cache), capture_output=True, text=True)
        assert out.returncode == 0 and out.stdout.strip() == "1", (out.stdout, out.stderr)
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
    """Both shares and the polish's step are compiled for exactly the argument types the solve then uses (one
    signature each, so the solve loads them rather than compiling its own), one solve kernel serves a solve that
    polishes (a target without hinges) and one that does not (the robot), and no process is left when the run
    ends."""
    cache = tmp_path / "numba-cache"
    script = (
        "import numpy as np\n"
        "from retarget.pipeline import retarget\n"
        "from retarget.solver.precompile import AFTER_HELPER, HELPER_LAST, HELPER_SHARE, MAIN_SHARE\n"
        "from retarget.solver.precompile import _helper_solver, _kernel, compile_share\n"
        "compile_share(_helper_solver(), HELPER_SHARE + HELPER_LAST)  # what the helper process compiles, here\n"
        f"retarget({str(SOURCE)!r}, {str(ROBOT)!r}, frames=(0, 3))\n"
        "solver = _helper_solver()\n"
        "assert solver.polish == 1\n"
        "solver.solve(None, None, np.zeros((solver.num_effectors, 3)))\n"
        "for name in HELPER_SHARE + HELPER_LAST + MAIN_SHARE + AFTER_HELPER:\n"
        "    print(name, len(_kernel(name).signatures))\n"
        "from retarget.solver import kernels\n"
        "print('solve', len(kernels.solve_frames.signatures))\n"
    )
    env = {**_env(cache), "RETARGET_STRICT_PRECOMPILE": "1"}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert _processes_with_cache(cache) == []
    counts = dict(line.split() for line in out.stdout.splitlines())
    assert "_gauss_newton" in counts and "solve" in counts, counts
    assert all(n == "1" for n in counts.values()), counts


def test_the_solve_kernel_calls_the_polish_without_compiling_it_in(tmp_path):
    """The solve kernel's machine code holds none of the polish's (numba would optimise and generate it again
    in every kernel that links it: seconds more of a first run's compile in its own process), a solve that
    polishes loads the step from the cache where another process (the first-compile helper) compiled it, and a
    solve without the polish never compiles or loads it."""
    cache = tmp_path / "numba-cache"
    helper = (
        "from retarget.solver.precompile import HELPER_LAST, _helper_solver, compile_share\n"
        "compile_share(_helper_solver(), HELPER_LAST)\n"
    )
    out = subprocess.run([sys.executable, "-c", helper], env=_env(cache), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    script = (
        "import numpy as np\n"
        "from retarget.solver import kernels\n"
        "from retarget.solver.dmik import SolverSettings\n"
        "from retarget.solver.precompile import _helper_solver\n"
        "plain = _helper_solver()\n"
        "plain = type(plain)(plain.skeleton, plain.effectors, settings=SolverSettings(polish=0))\n"
        "plain.solve(None, None, np.zeros((plain.num_effectors, 3)))\n"
        "print('after_plain', len(kernels._gauss_newton.signatures))\n"
        "solver = _helper_solver()\n"
        "goals = np.array([[0.3, 1.5, 0.2], [0.1, 1.0, 0.1]])\n"
        "print('polished', solver.polish, solver.solve(None, None, goals).passes)\n"
        "stats = kernels._gauss_newton.stats\n"
        "print('step', sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))\n"
        "(library,) = [o.library for o in kernels.solve_frames.overloads.values()]\n"
        "linked, todo = set(), [library]\n"
        "while todo:  # the code numba links into the solve kernel, and into what it links\n"
        "    for lib in todo.pop()._linking_libraries:\n"
        "        if lib.name not in linked:\n"
        "            linked.add(lib.name)\n"
        "            todo.append(lib)\n"
        "print('linked', *sorted(linked))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], env=_env(cache), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    lines = {line.split()[0]: line.split()[1:] for line in out.stdout.splitlines()}
    assert lines["after_plain"] == ["0"]  # a solve without the polish: nothing of it compiled or loaded
    assert lines["polished"][0] == "1"
    assert lines["step"] == ["1", "0"]  # loaded from the other process's compile, never compiled here
    assert {"_pass", "_fit", "_forward"} <= set(lines["linked"])  # the pass and the leaves are linked
    assert not {"_gauss_newton", "_normal_equations"} & set(lines["linked"]), lines["linked"]


def test_this_process_compiles_the_pass_on_the_helpers_constraint_code(tmp_path):
    """The helper reports each kernel it compiled; this process waits for the constraint code rather than
    compiling it again (it loads it from the cache), and between them every kernel of the helper's share is
    compiled once."""
    if (os.cpu_count() or 1) < 2:
        pytest.skip("no helper on one core: nothing to share")
    script = (
        "from retarget.solver import precompile as p\n"
        "assert p.start_helper()\n"
        "helper, solver = p._helper, p._helper_solver()\n"
        "p.compile_share(solver, p.MAIN_SHARE)\n"
        "helper.share(solver, 1)\n"
        "p.compile_share(solver, p.AFTER_HELPER)\n"
        "helper.share(solver, len(p.HELPER_SHARE))\n"
        "p.stop_helper()\n"
        "rect = p._kernel('_rectified').stats\n"
        "print('helper', *sorted(helper.done))\n"
        "print('mine', *sorted(helper.mine))\n"
        "print('rectified', sum(rect.cache_hits.values()), sum(rect.cache_misses.values()))\n"
    )
    env = {**_env(tmp_path / "numba-cache"), "RETARGET_STRICT_PRECOMPILE": "1"}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    lines = {line.split()[0]: line.split()[1:] for line in out.stdout.splitlines()}
    assert "_rectified" in lines["helper"] and "_rectified" not in lines["mine"]
    assert set(lines["helper"]) | set(lines["mine"]) >= set(HELPER_SHARE)
    assert lines["rectified"] == ["1", "0"]  # loaded from the helper's compile, never compiled here
    assert _processes_with_cache(tmp_path / "numba-cache") == []
