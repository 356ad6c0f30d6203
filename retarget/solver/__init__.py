"""The DMIK solver (:mod:`retarget.solver.dmik`) and its minimizer, weighted QCP (:mod:`retarget.solver.qcp`)."""

from retarget.solver.dmik import DmikSolver, Effector, SolveResult, SolverSettings

__all__ = ["DmikSolver", "Effector", "SolveResult", "SolverSettings"]
