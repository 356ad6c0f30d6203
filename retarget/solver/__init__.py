"""The DMIK solver (:mod:`retarget.solver.dmik`) and its minimizer, weighted QCP (:mod:`retarget.solver.qcp`)."""

from retarget import fk_kernel  # noqa: F401  (the skeleton's compiled pose composition, loaded as the kernels are)
from retarget.solver import cache_load
from retarget.solver.dmik import DmikSolver, Effector, SolveResult, SolverSettings

cache_load.install()  # the kernels (all imported by dmik) load from numba's cache without the compiler's set-up

__all__ = ["DmikSolver", "Effector", "SolveResult", "SolverSettings"]
