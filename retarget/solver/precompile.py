"""The solver's first compile shared between two processes, so that two cores do it in about half the time.

numba compiles one function at a time in a process, and when a kernel calls another it first looks in its
on-disk cache. :func:`shared_first_compile` therefore starts a second Python process (``python -m
retarget.solver.precompile``) that compiles kernels into the cache while this process compiles others; the
solve then compiles what calls them and finds the helper's in the cache. Each kernel is compiled for the exact
argument types the solve passes it (built from a real :class:`~retarget.solver.dmik.DmikSolver`'s model), and
nothing is run.

The kernels form a chain that no second core shortens: the constraint code (``_rectified``, which compiles
the constraint dispatch under it) and the rotation fit (``rotation_from_entries``) before the pass that calls
both (``_pass``), and the pass before the solve (``solve_frames``). So the helper starts with the constraint
code (it starts when the command starts, while this process still reads the inputs) while this process
compiles the rotation fit; this process then waits for the constraint code and compiles the pass while the
helper compiles the leaves (:data:`HELPER_SHARE`). While it waits, this process takes leaves from the end of
the helper's list, so neither core idles; the helper reports each kernel it has compiled on its stdout, and
either process loads from the cache what the other compiled already.

Nothing depends on the helper: if it is slow, fails or is missing, this process compiles what it lacks itself
(it waits at most :data:`WAIT_SECONDS` for it). The helper is ended when the context exits, whatever happens,
so no process is left running.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import select
import subprocess
import sys
import time
import warnings
from collections.abc import Iterator

import numpy as np

HELPER_SHARE = ("_rectified", "_forward", "_place_effectors", "_effector_errors", "_fit", "anderson_mix",
                "_final_errors", "_prepare_goals", "_rectify_pose", "_chart", "_unchart", "_extrapolate", "_copy1",
                "_copy2")  # fmt: skip
"""Kernels the helper process compiles, in this order: first the constraint code (``_rectified`` compiles the
constraint dispatch under it), which the pass needs, then the leaves of the solve; this process takes leaves
from the end of the list while it waits."""
HELPER_LAST = ("_gauss_newton",)
"""Kernels the helper compiles after :data:`HELPER_SHARE`, while this process compiles the solve kernel: the
polish's step (which compiles the normal equations under it), which the solve calls through its address
(:class:`retarget.solver.kernels.PolishStep`), so it is needed only when the solve starts to run and this
process never takes it (it waits for it, :func:`wait_for_helper`)."""
CALLS = {"_rectify_pose": "_rectified", "_fit": "_rectified"}
"""Kernels of :data:`HELPER_SHARE` that call another of it: this process takes one only once the helper has
reported what it calls (else it would compile the callee too, which a slow helper, on numba 0.61, made it do)."""
MAIN_SHARE = ("rotation_from_entries",)
"""Kernels this process compiles while the helper compiles the constraint code."""
AFTER_HELPER = ("_pass",)
"""Kernels this process compiles once the helper has compiled the constraint code they call."""
WAIT_SECONDS = 20.0
"""The longest this process waits for the helper at each step before compiling what it lacks itself."""


def _signatures(solver) -> dict[str, tuple]:
    """Each kernel's argument types, as :func:`retarget.solver.kernels.solve_frames` passes them for ``solver``."""
    from numba import typeof

    from retarget.solver.kernels import POLISH_SIGNATURE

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
        "_extrapolate": (f64_2, f64_2, f64_2, f64_2, typeof(0.0), f64_2, f64_2),
        "_fit": (t["order"], t["parents"], t["kinds"], t["params"], t["eff_joint"], t["eff_offset"], f64_2,
                 typeof(0.0), f64_2, f64_2, f64_2, f64_2, f64_1),
        "_copy1": (f64_1, f64_1),
        "_copy2": (f64_2, f64_2),
        "_rectified": (typeof(solver._kinds[0]), typeof(solver._params[0]), typeof((0.0,) * 4)),
        "_rectify_pose": (t["kinds"], t["params"], f64_2),
        "_pass": (t["order"], t["start"], t["parents"], t["list_eff"], t["list_factor"], t["eff_joint"], t["kinds"],
                  t["params"], cfg_t, f64_2, f64_2, f64_2, f64_2, f64_2, f64_2),
        "_gauss_newton": POLISH_SIGNATURE,  # with its return type, as PolishStep asks for it (numba's cache key)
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


class _Helper:
    """The helper process and what it has reported compiled (one kernel name per line on its stdout)."""

    def __init__(self, proc: subprocess.Popen):
        self.proc = proc
        self.done: set[str] = set()
        """What the helper reported compiled."""
        self.mine: set[str] = set()
        """What this process compiled of the helper's share."""
        self.ended = False
        self._partial = b""

    def poll(self, timeout: float) -> None:
        """Read what the helper reported, waiting up to ``timeout`` seconds for a line."""
        if self.ended:
            return
        ready, _, _ = select.select([self.proc.stdout], [], [], max(0.0, timeout))
        if not ready:
            return
        chunk = os.read(self.proc.stdout.fileno(), 4096)
        if not chunk:
            self.ended = True
            return
        *lines, self._partial = (self._partial + chunk).split(b"\n")
        self.done.update(line.decode(errors="replace").strip() for line in lines)

    def share(self, solver, first: int) -> None:
        """Until the first ``first`` kernels of :data:`HELPER_SHARE` are in the cache (or the helper ends, or
        :data:`WAIT_SECONDS` pass): compile, from the end of the list, kernels the helper has not reached (never
        the one it compiles now, the first it has not reported, nor one calling a kernel it has not reported, see
        :data:`CALLS`), looking at its reports after each; then wait."""
        deadline = time.monotonic() + WAIT_SECONDS
        while True:
            self.poll(0.0)
            pending = [name for name in HELPER_SHARE if name not in self.done and name not in self.mine]
            if not set(pending) & set(HELPER_SHARE[:first]) or self.ended or time.monotonic() >= deadline:
                return
            # never the one it compiles now (the first pending), nor one that calls a kernel it has not reported
            takeable = [name for name in pending[1:] if CALLS.get(name, "") not in pending]
            if takeable:
                compile_share(solver, (takeable[-1],))
                self.mine.add(takeable[-1])
            else:
                self.poll(deadline - time.monotonic())


_helper: _Helper | None = None
"""The helper process of this process, once started (by :func:`start_helper` or :func:`shared_first_compile`)."""


def start_helper() -> bool:
    """Start the helper process now, when the solver is not in numba's cache and two cores are there: a command
    calls this first, so the helper compiles while the command reads its files. ``True`` when one runs."""
    global _helper
    from retarget.solver.compile_cache import solver_is_cached

    if _helper is not None:
        return _helper.proc.poll() is None
    if solver_is_cached() is not False or (os.cpu_count() or 1) < 2:
        return False
    with contextlib.suppress(OSError):
        proc = subprocess.Popen([sys.executable, "-m", "retarget.solver.precompile", str(os.getpid())],
                                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.DEVNULL)  # fmt: skip
        _helper = _Helper(proc)
        atexit.register(stop_helper)
    return _helper is not None


def stop_helper() -> None:
    """End the helper process, if one runs (its compiled kernels are already in the cache)."""
    global _helper
    if _helper is not None:
        _helper.proc.kill()
        _helper.proc.wait()
        _helper.proc.stdout.close()
        _helper = None


def wait_for_helper(name: str) -> None:
    """Wait until the helper process, if one runs, has compiled the kernel ``name`` into numba's cache (or has
    ended, or :data:`WAIT_SECONDS` passed), so that this process loads it rather than compiling it too."""
    if _helper is None:
        return
    deadline = time.monotonic() + WAIT_SECONDS
    while name not in _helper.done and not _helper.ended and time.monotonic() < deadline:
        _helper.poll(deadline - time.monotonic())


@contextlib.contextmanager
def shared_first_compile(solver) -> Iterator[None]:
    """Within the context, a first compile is shared with the helper process (started here unless a command
    started it already); nothing happens when the solver is already in numba's cache or one core is free.
    Before the context's body (the solve, which compiles the top kernel), this process compiles
    :data:`MAIN_SHARE`, then :data:`AFTER_HELPER` once the helper has the constraint code, helping with the
    helper's leaves while it waits, and waits for the rest of them. After the body it waits for
    :data:`HELPER_LAST` too (a solve that polishes waited for it already): a first run whose solve does not
    polish (a hinged robot) still leaves the whole solver in the cache, so that a later run of another target
    neither compiles the polish in its own process nor says again that it compiles."""
    if _helper is None and not start_helper():
        yield
        return
    try:
        helper = _helper
        compile_share(solver, MAIN_SHARE)
        helper.share(solver, 1)  # the constraint code
        compile_share(solver, AFTER_HELPER)
        helper.share(solver, len(HELPER_SHARE))
        yield
        for name in HELPER_LAST:
            wait_for_helper(name)
    finally:
        stop_helper()


def _helper_solver():
    """A small humanoid-free solver with every argument type of a real one (constraints, effectors)."""
    from retarget.skeleton import Skeleton
    from retarget.solver.dmik import DmikSolver, Effector

    skeleton = Skeleton.from_offsets(["a", "b", "c"], [-1, 0, 1], np.array([[0, 1.0, 0], [0, 0.5, 0], [0, 0.5, 0]]))
    return DmikSolver(skeleton, [Effector("c"), Effector("b", 0.5, 0.0)])


def main(parent: int | None = None) -> None:
    """The helper process: compile :data:`HELPER_SHARE`, then :data:`HELPER_LAST`, printing each kernel's name
    when it is in the cache, and end with the process that started it (Linux: ``PR_SET_PDEATHSIG``), so a killed
    run leaves nothing behind."""
    import ctypes
    import signal

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    if parent is not None and os.getppid() != parent:  # it was gone before the signal was asked for
        return
    solver = _helper_solver()
    for name in HELPER_SHARE + HELPER_LAST:
        compile_share(solver, (name,))
        print(name, flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else None)
