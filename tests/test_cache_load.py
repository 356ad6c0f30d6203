"""The solver's kernels load from numba's cache without numba's compiler set-up (retarget.solver.cache_load),
and solve exactly as numba's own loading does."""

import os
import subprocess
import sys

import numpy as np
from conftest import SAMPLE_DATA

SOURCE = SAMPLE_DATA / "source_walk.usda"
CHARACTER = SAMPLE_DATA / "target_character.usda"

PROBE = """
import sys
import numpy as np
from numba.core.registry import cpu_target
from retarget.pipeline import retarget
result = retarget(sys.argv[3], sys.argv[4], frames=(0, 12))
np.save(sys.argv[1], result.animation.rotations)
print(len(cpu_target.target_context._registries))
"""


def _solve(tmp_path, how: str) -> tuple[np.ndarray, int]:
    out = tmp_path / f"{how}.npy"
    argv = [sys.executable, "-c", PROBE, str(out), how, str(SOURCE), str(CHARACTER)]
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "RETARGET_NUMBA_OWN_LOAD": "1" if how == "numba" else "0"}
    proc = subprocess.run(argv, capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    return np.load(out), int(proc.stdout.split()[-1])


def test_a_warm_process_solves_without_numbas_compiler_set_up_and_as_numba_loads(tmp_path):
    _solve(tmp_path, "numba")  # fills the cache if no earlier test did
    ours, registries = _solve(tmp_path, "light")
    theirs, numba_registries = _solve(tmp_path, "numba")
    assert numba_registries > 0  # numba's loading refreshes its whole target context
    assert registries == 0  # ours only started the runtime: nothing was compiled, no registry installed
    np.testing.assert_array_equal(ours, theirs)


def test_install_changes_only_this_packages_dispatchers_and_once():
    from numba import njit

    from retarget.solver import cache_load, kernels

    @njit(cache=True)
    def foreign(x):  # a module outside the package (this test's): left to numba
        return x + 1

    assert cache_load.install() == 0  # the package's import installed it already
    assert "load_overload" in vars(kernels.solve_frames._cache)
    assert "load_overload" not in vars(foreign._cache)
