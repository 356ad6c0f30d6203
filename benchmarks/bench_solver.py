"""DMIK solver benchmark on real motion: speed on one core and residuals, for several pass budgets and variants.

The CMU clip ``../shared/data/cmu_01_01.bvh`` (31 joints, 120 Hz) drives a humanoid with 15 effectors: hands,
feet and head with position and orientation; hips and chest (intermediary, with orientation) and elbows,
knees, shoulders and toes (intermediary, position only). Every frame is warm-started from the one before; the
first starts from the rest pose with ``first_frame_iterations`` and is left out of the statistics. The clip's
frame 0 is left out too: it is a capture glitch, 0.64 m away from frame 1.

Two scenes:

* ``reachable``: the goals are the clip's own forward kinematics on the same skeleton, so every residual can
  reach 0 and what is left is the solver's tracking error.
* ``retarget``: the same goals (scaled by the leg-length ratio) on a skeleton of other proportions, where they
  cannot all be met; the residual reported is against a many-pass solve of the same frames (``--reference``
  passes per frame), i.e. how far a budget is from the converged answer.

Run (from the project root)::

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_solver.py [--frames N] [--repeats R] [--rows REGEX]
        [--pass default|per-effector|aggregated|both]

Frames per second are CPU time of this process (one thread), the median of ``--repeats`` runs.
"""

from __future__ import annotations

import argparse
import os
import re
import time
from dataclasses import replace
from pathlib import Path

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from retarget.constraints import pack_constraints  # noqa: E402
from retarget.constraints.presets import humanoid_preset  # noqa: E402
from retarget.io.bvh import read_bvh  # noqa: E402
from retarget.rotations import matrix_to_quat  # noqa: E402
from retarget.skeleton import Skeleton  # noqa: E402
from retarget.solver import DmikSolver, Effector, SolverSettings  # noqa: E402

CLIP = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "cmu_01_01.bvh"
CMU_METERS_PER_UNIT = 0.0254 / 0.45

ENDS = ["LeftHand", "RightHand", "LeftFoot", "RightFoot", "Head"]
ORIENTED = ["Hips", "Spine1"]
POSITIONS = ["LeftForeArm", "RightForeArm", "LeftLeg", "RightLeg", "LeftArm", "RightArm", "LeftToeBase",
             "RightToeBase"]  # fmt: skip

# the retarget scene's proportions: longer shins and spine, shorter forearms and head
PROPORTIONS = {"LeftLeg": 1.12, "RightLeg": 1.12, "LeftFoot": 1.05, "RightFoot": 1.05, "Spine": 1.15,
               "Spine1": 1.15, "Neck1": 0.9, "Head": 0.9, "LeftArm": 1.1, "RightArm": 1.1, "LeftForeArm": 0.88,
               "RightForeArm": 0.88, "LeftHand": 0.9, "RightHand": 0.9, "LeftToeBase": 1.2,
               "RightToeBase": 1.2}  # fmt: skip


def effectors(falloff: float = 1.0, intermediary_weight: float = 0.5) -> list[Effector]:
    """End effectors with full orientation; intermediary effectors lighter, hips and chest oriented."""
    out = [Effector(name) for name in ENDS]
    out += [Effector(name, intermediary_weight, 1.0, depth_falloff=falloff) for name in ORIENTED]
    out += [Effector(name, intermediary_weight, 0.0, depth_falloff=falloff) for name in POSITIONS]
    return out


def make(skeleton: Skeleton, settings: SolverSettings, limits: bool = False, **kw) -> DmikSolver:
    """A solver with the benchmark's effectors, optionally with the humanoid preset's joint limits."""
    constraints = pack_constraints(skeleton, humanoid_preset(skeleton)) if limits else None
    return DmikSolver(skeleton, effectors(**kw), constraints, settings)


def other_proportions(skeleton: Skeleton) -> Skeleton:
    offsets = skeleton.rest_translations.copy()
    for name, factor in PROPORTIONS.items():
        offsets[skeleton.index(name)] *= factor
    return Skeleton(skeleton.joint_paths, skeleton.parents, offsets, skeleton.rest_rotations)


def leg_length(skeleton: Skeleton) -> float:
    pos = skeleton.rest_positions("skeleton")
    return float(np.linalg.norm(pos[skeleton.index("LeftUpLeg")] - pos[skeleton.index("LeftFoot")]))


def goals(animation, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """``(F, E, 3)`` positions and ``(F, E, 4)`` orientations of the named joints, skeleton space."""
    x = animation.world_transforms("skeleton")[:, [animation.skeleton.index(n) for n in names]]
    return x[..., :3, 3].copy(), matrix_to_quat(x[..., :3, :3])


def timed(solvers: list[DmikSolver], pos: np.ndarray, rot: np.ndarray, repeats: int):
    """Each solver's result and frames/s (median of ``repeats``), the solvers' runs interleaved."""
    for solver in solvers:
        solver.solve_sequence(pos[:2], rot[:2])  # compile / load the cache
    times: list[list[float]] = [[] for _ in solvers]
    results = [None] * len(solvers)
    for _ in range(repeats):
        for i, solver in enumerate(solvers):
            start = time.process_time()
            results[i] = solver.solve_sequence(pos, rot)
            times[i].append(time.process_time() - start)
    return [(result, len(pos) / float(np.median(t))) for result, t in zip(results, times, strict=True)]


def variants(settings: SolverSettings, which: str) -> list[tuple[str, SolverSettings]]:
    """The row's settings with the pass ``--pass`` asks for: as they are, or per-effector and aggregated."""
    if which == "default":
        return [("", settings)]
    kinds = {"per-effector": [False], "aggregated": [True], "both": [False, True]}[which]
    return [(" [agg]" if a else " [eff]", replace(settings, aggregate=a)) for a in kinds]


def effector_points(solver: DmikSolver, result) -> np.ndarray:
    x = solver.skeleton.forward_kinematics(result.translations, result.rotations, "skeleton")
    return x[:, solver.joints][..., :3, 3]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--clip", type=Path, default=CLIP)
    parser.add_argument("--frames", type=int, default=None, help="use the first N frames (default: all)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per row; the median is shown")
    parser.add_argument("--reference", type=int, default=400, help="passes per frame of the converged solve")
    parser.add_argument("--rows", default=None, help="only the variants whose label matches this regex")
    parser.add_argument("--pass", dest="which", default="default", choices=["default", "per-effector", "aggregated",
                        "both"], help="which pass to run (both: each row twice, interleaved)")  # fmt: skip
    args = parser.parse_args()

    clip = read_bvh(args.clip, meters_per_unit=CMU_METERS_PER_UNIT, max_frames=args.frames)
    skeleton = clip.skeleton
    names = [e.joint for e in effectors()]
    pos, rot = goals(clip, names)
    pos, rot = pos[1:], rot[1:]
    n_ends = len(ENDS)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=-1).mean() * 1e3
    print(f"clip {args.clip.name}: {len(pos)} frames at {clip.fps:g} Hz, {skeleton.num_joints} joints, "
          f"{len(names)} effectors; goals move {step:.1f} mm per frame on average; "
          f"NUMBA_NUM_THREADS={os.environ['NUMBA_NUM_THREADS']}, {args.repeats} repeats")  # fmt: skip

    plain = {"extrapolate": 0.0, "polish": 0}  # the passes alone, as before the warm-start and polish
    before = {"extrapolate": 0.7, "polish": 0}  # the warm start of the default before the polish
    limits = {"limits": True}

    def polished(iterations: int, extrapolate: float = 0.85) -> SolverSettings:
        return SolverSettings(iterations=iterations, tolerance=0.0, polish=1, extrapolate=extrapolate)

    rows = [
        ("5 passes", SolverSettings(iterations=5, tolerance=0.0, **plain), {}),
        ("10 passes", SolverSettings(iterations=10, tolerance=0.0, **plain), {}),
        ("20 passes", SolverSettings(iterations=20, tolerance=0.0, **plain), {}),
        ("20, extrapolated", SolverSettings(iterations=20, tolerance=0.0, **before), {}),
        ("default (8 + polish, tol 5e-5)", SolverSettings(), {}),
        ("7 + polish", SolverSettings(iterations=7, tolerance=0.0, polish=1), {}),
        ("40 passes", SolverSettings(iterations=40, tolerance=0.0, **plain), {}),
        ("up to 60, tolerance 1e-5 m", SolverSettings(iterations=60, **plain), {}),
        ("20, no acceleration", SolverSettings(iterations=20, tolerance=0.0, acceleration=0, **plain), {}),
        ("40, no acceleration", SolverSettings(iterations=40, tolerance=0.0, acceleration=0, **plain), {}),
        ("100, no acceleration", SolverSettings(iterations=100, tolerance=0.0, acceleration=0, **plain), {}),
        ("20, falloff 0.5", SolverSettings(iterations=20, tolerance=0.0, **plain), {"falloff": 0.5}),
        (
            "20, intermediary weight 1",
            SolverSettings(iterations=20, tolerance=0.0, **plain),
            {"intermediary_weight": 1.0},
        ),
        ("20, acceleration depth 5", SolverSettings(iterations=20, tolerance=0.0, acceleration=5, **plain), {}),
        ("20, humanoid preset limits", SolverSettings(iterations=20, tolerance=0.0, **plain), {"limits": True}),
        ("10, limits", SolverSettings(iterations=10, tolerance=0.0, **plain), {"limits": True}),
        ("15, limits", SolverSettings(iterations=15, tolerance=0.0, **plain), {"limits": True}),
        ("20, limits, extrapolated", SolverSettings(iterations=20, tolerance=0.0, **before), limits),
        ("20, limits, extrapolated, tol 1e-5 (old default)", SolverSettings(iterations=20, **before), limits),
        ("limits, default (8 + polish, tol 5e-5)", SolverSettings(), limits),
        ("7 + polish, limits, tol 4e-5", SolverSettings(iterations=7, tolerance=4e-5), limits),
        ("10 + polish, limits, tol 5e-5", SolverSettings(iterations=10, tolerance=5e-5), limits),
        ("10, limits, extrapolated", SolverSettings(iterations=10, tolerance=0.0, **before), limits),
        ("10 + polish, limits", polished(10, extrapolate=0.0), limits),
        ("7 + polish, limits", polished(7), limits),
        ("8 + polish, limits", polished(8), limits),
        ("7 + polish, limits, tol 1e-5 (default before)", SolverSettings(iterations=7, tolerance=1e-5), limits),
        ("6 + polish, limits", polished(6), limits),
        ("7 + polish, limits, extrapolate 0.7", polished(7, extrapolate=0.7), limits),
    ]
    if args.rows:
        rows = [row for row in rows if re.search(args.rows, row[0])]

    print("\nreachable goals (the clip on its own skeleton): residuals against the goals")
    print(f"{'variant':48s} {'frames/s':>9s} {'mean mm':>8s} {'max mm':>8s} {'ends mm':>8s} {'ends deg':>9s} "
          f"{'passes':>7s}")  # fmt: skip
    for label, settings, kw in rows:
        pairs = variants(settings, args.which)
        timings = timed([make(skeleton, st, **kw) for _, st in pairs], pos, rot, args.repeats)
        for (suffix, _), (result, fps) in zip(pairs, timings, strict=True):
            err = result.position_error[1:] * 1e3
            ends_deg = result.orientation_error[1:, :n_ends].mean()
            print(f"{label + suffix:48s} {fps:9.0f} {err.mean():8.3f} {err.max():8.2f} {err[:, :n_ends].mean():8.3f} "
                  f"{ends_deg:9.4f} {result.passes[1:].mean():7.1f}", flush=True)  # fmt: skip

    target = other_proportions(skeleton)
    tpos = pos * (leg_length(target) / leg_length(skeleton))
    print(f"\nretargeting (other proportions, positions scaled by {leg_length(target) / leg_length(skeleton):.3f}):"
          f" effector points against a {args.reference}-pass solve, and the goal residuals")  # fmt: skip
    print(f"{'variant':48s} {'frames/s':>9s} {'mean mm':>8s} {'max mm':>8s} {'ends mm':>8s} {'goal mm':>8s} "
          f"{'goal ends':>9s} {'passes':>7s}")  # fmt: skip
    references = {}
    for label, settings, kw in rows:
        key = tuple(sorted(kw.items()))
        if key not in references:
            ref_solver = make(target, SolverSettings(iterations=args.reference, tolerance=0.0, **plain), **kw)
            ref = ref_solver.solve_sequence(tpos, rot)
            references[key] = (effector_points(ref_solver, ref), ref)
            gerr = ref.position_error[1:] * 1e3
            print(f"{'  converged ' + str(dict(kw) or ''):48s} {'':9s} {'':8s} {'':8s} {'':8s} {gerr.mean():8.2f} "
                  f"{gerr[:, :n_ends].mean():9.2f} {args.reference:7d}")  # fmt: skip
        pairs = variants(settings, args.which)
        solvers = [make(target, st, **kw) for _, st in pairs]
        timings = timed(solvers, tpos, rot, args.repeats)
        for (suffix, _), solver, (result, fps) in zip(pairs, solvers, timings, strict=True):
            d = np.linalg.norm(effector_points(solver, result) - references[key][0], axis=-1)[1:] * 1e3
            gerr = result.position_error[1:] * 1e3
            print(f"{label + suffix:48s} {fps:9.0f} {d.mean():8.3f} {d.max():8.2f} {d[:, :n_ends].mean():8.3f} "
                  f"{gerr.mean():8.2f} {gerr[:, :n_ends].mean():9.2f} {result.passes[1:].mean():7.1f}",
                  flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
