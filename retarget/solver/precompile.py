"""The solver's first compile shared between two processes, so that two cores do it in about half the time.

numba compiles one function at a time in a process, and when a kernel calls another it first looks in its
on-disk cache. :func:`shared_first_compile` therefore starts a second Python process (``python -m
retarget.solver.precompile``) that compiles one half of the kernels into the cache (:data:`HELPER_SHARE`) while
this process compiles the other half (:data:`MAIN_SHARE`); then the solve compiles what calls them and finds the
helper's half in the cache. Each kernel is compiled for the exact argument types the solve passes it (built
from a real :class:`~retarget.solver.dmik.DmikSolver`'s model), and nothing is run. Nothing depends on the
helper: if it is slow, fails or is missing, this process compiles what it lacks itself. The helper is ended
when the context exits, whatever happens, so no process is left running.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import subprocess
import sys
import warnings
from collections.abc import Iterator

import numpy as np

HELPER_SHARE = ("rotation_from_entries", "anderson_mix", "_prepare_goals", "_forward", "_place_effectors",
                "_effector_errors", "_chart", "_unchart", "_final_errors")  # fmt: skip
"""Kernels the helper process compiles: leaves of the solve that do not reach the constraint kernels (which this
process compiles anyway), in the order the solve needs them."""
MAIN_SHARE = ("_rectify_pose", "_pass")
"""Kernels this process compiles before the solve (the constraint dispatch under them is the largest part)."""


def _signatures(solver) -> dict[str, tuple]:
    """Each kernel's argument types, as :func:`retarget.solver.kernels.solve_frames` passes them for ``solver``."""
    from numba import typeof

    f64_1, f64_2 = typeof(np.empty(1)), typeof(np.empty((1, 1)))
    ok = typeof(np.empty((1, 2), dtype=np.bool_))
    names = ("parents", "order", "start", "list_eff", "list_factor", "eff_joint", "eff_offset", "eff_wpos", "eff_wori",
             "kinds", "params")  # fmt: skip
    t = {name: typeof(value) for name, value in zip(names, solver._model(), strict=True)}
    cfg_t = typeof(solver._config())
    return {
        "rotation_from_entries": (typeof((0.0,) * 9), typeof(0.0)),
        "anderson_mix": (f64_1, f64_1, f64_1, f64_1, f64_2, f64_2, typeof(np.int64(-1)), f64_2, f64_1, f64_1),
        "_prepare_goals": (t["eff_wpos"], t["eff_wori"], f64_2, f64_2, ok, f64_2),
        "_forward": (t["parents"], f64_2, f64_2, f64_2),
        "_place_effectors": (t["eff_joint"], t["eff_offset"], f64_2, f64_2, f64_2),
        "_effector_errors": (f64_2, f64_2, typeof(0.0), f64_1),
        "_chart": (t["order"], t["parents"], f64_2, f64_2, f64_2, f64_1),
        "_unchart": (t["order"], t["parents"], f64_2, f64_1, f64_2, f64_2),
        "_final_errors": (t["eff_joint"], t["eff_wori"], f64_2, ok, f64_2, f64_2, f64_2, f64_1, f64_1),
        "_rectify_pose": (t["kinds"], t["params"], f64_2),
        "_pass": (t["order"], t["start"], t["parents"], t["list_eff"], t["list_factor"], t["eff_joint"], t["kinds"],
                  t["params"], cfg_t, f64_2, f64_2, f64_2, f64_2, f64_2, f64_2),
    }  # fmt: skip


def _kernel(name: str):
    from retarget.constraints import compiled
    from retarget.solver import anderson, kernels, qcp

    for module in (kernels, anderson, qcp, compiled):
        if hasattr(module, name):
            return getattr(module, name)
    raise KeyError(name)


def compile_share(solver, names: tuple[str, ...]) -> None:
    """Compile the named kernels for ``solver``'s argument types (into numba's cache), without running them."""
    signatures = _signatures(solver)
    for name in names:
        try:
            _kernel(name).compile(signatures[name])
        except TypeError as exc:  # the kernel's arguments changed and _signatures lags: a bug, loudly in tests
            if os.environ.get("RETARGET_STRICT_PRECOMPILE"):
                raise
            warnings.warn(f"precompile skipped {name}: {exc}", RuntimeWarning, stacklevel=2)


_helper: subprocess.Popen | None = None
"""The helper process of this process, once started (by :func:`start_helper` or :func:`shared_first_compile`)."""


def start_helper() -> bool:
    """Start the helper process now, when the solver is not in numba's cache and two cores are there: a command
    calls this first, so the helper compiles while the command reads its files. ``True`` when one runs."""
    global _helper
    from retarget.solver.compile_cache import solver_is_cached

    if _helper is not None:
        return _helper.poll() is None
    if solver_is_cached() is not False or (os.cpu_count() or 1) < 2:
        return False
    with contextlib.suppress(OSError):
        _helper = subprocess.Popen([sys.executable, "-m", "retarget.solver.precompile", str(os.getpid())],
                                   stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)  # fmt: skip
        atexit.register(stop_helper)
    return _helper is not None


def stop_helper() -> None:
    """End the helper process, if one runs (its compiled kernels are already in the cache)."""
    global _helper
    if _helper is not None:
        _helper.kill()
        _helper.wait()
        _helper = None


@contextlib.contextmanager
def shared_first_compile(solver) -> Iterator[None]:
    """Within the context, a first compile is shared with the helper process (started here unless a command
    started it already); nothing happens when the solver is already in numba's cache or one core is free."""
    if _helper is None and not start_helper():
        yield
        return
    try:
        compile_share(solver, MAIN_SHARE)
        yield
    finally:
        stop_helper()


def _helper_solver():
    """A small humanoid-free solver with every argument type of a real one (constraints, effectors)."""
    from retarget.skeleton import Skeleton
    from retarget.solver.dmik import DmikSolver, Effector

    skeleton = Skeleton.from_offsets(["a", "b", "c"], [-1, 0, 1], np.array([[0, 1.0, 0], [0, 0.5, 0], [0, 0.5, 0]]))
    return DmikSolver(skeleton, [Effector("c"), Effector("b", 0.5, 0.0)])


def main(parent: int | None = None) -> None:
    """The helper process: compile :data:`HELPER_SHARE`, and end with the process that started it (Linux:
    ``PR_SET_PDEATHSIG``), so a killed run leaves nothing behind."""
    import ctypes
    import signal

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    if parent is not None and os.getppid() != parent:  # it was gone before the signal was asked for
        return
    compile_share(_helper_solver(), HELPER_SHARE)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else None)
