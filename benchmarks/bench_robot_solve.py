"""The robot path's solve span in its three parts, with solver settings overridden: where its time goes.

    NUMBA_NUM_THREADS=1 python benchmarks/bench_robot_solve.py [--set extrapolate=0.85 --set tolerance=2e-4]

Retargets the CMU clip in ``../shared/data`` onto Unitree G1 (``--bvh``, ``--robot`` for others) with the config
``retarget run`` makes for it, ``[solver]`` keys replaced by each ``--set KEY=VALUE``, and times (process CPU, the
median of ``--repeats`` runs after one that loads the compiled kernels) the parts of the span
``benchmarks/bench_robot.py`` calls ``solve``: the compiled solve of every frame
(:meth:`retarget.pipeline.Retargeter._solve`), the jump pass (:meth:`~retarget.pipeline.Retargeter.resolve_jumps`)
and the self-collision pass (:func:`retarget.self_collision.avoid_self_collision`, MuJoCo's contact checks and the
touched frames solved again). It prints each part's milliseconds, the frames/s of the span, the passes per frame of
the first solve, the frames that touched themselves before the self-collision pass, and the solver's mean error of
the hands and feet (metres -> mm, after every pass). Quality as the robot's users see it (foot slide, float,
effector error of the written trajectory) is ``bench_robot.py``'s: a setting that looks better here can be worse
there (see ``docs/dmik.md``, "the robot path's solve").
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import fields, replace
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bvh", type=Path, default=DATA / "cmu_01_01.bvh")
    parser.add_argument("--robot", type=Path, default=DATA / "robots" / "unitree_g1" / "g1.xml")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="A [solver] key.")
    args = parser.parse_args()

    from retarget.automap import auto_config
    from retarget.goals import build_goals, skeleton_space
    from retarget.io import load
    from retarget.pipeline import make_retargeter
    from retarget.self_collision import avoid_self_collision

    clip = load(args.bvh).animation.in_memory()
    robot = load(args.robot).skeleton
    config = auto_config(clip.skeleton, robot)
    kinds = {f.name: f.metadata["kind"] for f in fields(config.solver)}
    convert = {"integer": int, "number": float, "boolean": lambda v: v.lower() in ("1", "true")}
    over = {k: convert[kinds[k]](v) for k, v in (item.split("=", 1) for item in args.set)}
    config = replace(config, solver=replace(config.solver, **over))
    rt = make_retargeter(clip, robot, config)
    rig = rt.rig
    goals = build_goals(rig, clip)
    pos, rot = skeleton_space(rig.target, goals)
    f, j, e = clip.num_frames, rig.target.num_joints, len(rig.effectors)
    ends = [k for k, name in enumerate(rt.effector_names) if name.endswith(("_hand", "_foot"))]

    def once():
        rotations = np.empty((f, j, 4))
        translations = np.broadcast_to(rig.target.rest_translations, (f, j, 3)).copy()
        pos_err, rot_err, passes = np.empty((f, e)), np.empty((f, e)), np.empty(f, dtype=np.int64)
        into = rotations, translations, pos_err, rot_err, passes
        t0 = time.process_time()
        rt._solve(pos, rot, rt._start_pose(goals), into, 0, None, f)
        t1 = time.process_time()
        rt.resolve_jumps(clip, pos, rot, *into)
        t2 = time.process_time()
        first = passes.mean()
        solvers = rt.solver, rt._warm_solver
        touched = avoid_self_collision(rig, solvers, pos, rot, rotations, translations, into[2:], clip.fps, {})
        t3 = time.process_time()
        return (t1 - t0, t2 - t1, t3 - t2), first, touched, float(np.nanmean(pos_err[:, ends]))

    once()  # loads the compiled kernels
    runs = [once() for _ in range(args.repeats)]
    ms = 1e3 * np.median([r[0] for r in runs], axis=0)
    _, first, touched, err = runs[0]
    print(f"{args.bvh.name} onto {args.robot.name}, {f} frames; solver {config.solver}")
    print(f"solve {ms[0]:.0f} ms, jumps {ms[1]:.0f} ms, self-collision {ms[2]:.0f} ms: {f / ms.sum() * 1e3:.0f} "
          f"frames/s; {first:.2f} passes a frame, {touched} frames touching, hands and feet {1e3 * err:.3f} mm "
          f"from their goals")  # fmt: skip


if __name__ == "__main__":
    main()
