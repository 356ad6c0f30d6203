"""DMIK solver benchmark: how the cost of one pass grows with the skeleton.

Skeletons are made here, humanoid-like trees whose chains and branches all grow with a size ``k``: a spine of
``2k`` joints with a one-joint rib on each side of every other spine joint, a neck and head of ``2k``, two arms
of ``2k`` ending in three fingers of ``k``, two legs of ``2k`` ending in two toes of ``k``, and a tail of ``2k``
(``1 + 26k`` joints, bones 5 cm). One effector (position and full orientation) on every leaf. The goals are a
slowly moving random pose of the same skeleton (reachable), so every frame is a warm-started tracking solve.

Each size is solved with the per-effector pass (``aggregate=False``, every bone loops over the effectors of its
subtree: O(effectors x depth)), with the aggregated pass (``aggregate=True``, per-subtree moments:
O(joints + effectors)) and with the default (``aggregate=None``: the aggregated pass above
``AGGREGATE_ABOVE`` effector entries per joint), interleaved in one run. Time is CPU time of this process
(one thread) for ``--frames`` frames of ``--passes`` passes each (tolerance 0, so every frame takes them
all), the median of ``--repeats``; the time per pass is that over frames x passes. The fitted exponent is the
slope of log(time per pass) against log(joints) by least squares over all sizes.

Run (from the project root)::

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_scaling.py [--repeats R] [--frames F] [--passes P]
"""

from __future__ import annotations

import argparse
import os
import time

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from retarget.rotations import matrix_to_quat, quat_from_rotvec, quat_multiply  # noqa: E402
from retarget.skeleton import Skeleton  # noqa: E402
from retarget.solver import DmikSolver, Effector, SolverSettings  # noqa: E402

SIZES = (1, 2, 3, 5, 8, 12, 18, 26, 38)  # 27 to 989 joints
FEATHERED_SIZES = (1, 2, 3, 4, 6, 9, 14, 20, 29)  # 35 to 987 joints
BONE = 0.05  # metres


def humanoid_tree(k: int, feathered: bool = False) -> Skeleton:
    """The humanoid-like tree of size ``k`` (see the module), ``1 + 26k`` joints, Y up, metres; ``feathered``:
    a one-joint side branch on every joint of the spine, arms and tail as well (``1 + 34k`` joints)."""
    parents: list[int] = [-1]
    offsets: list[tuple[float, float, float]] = [(0.0, 1.0, 0.0)]

    def chain(parent: int, length: int, direction: tuple[float, float, float], feathers: bool = False) -> list[int]:
        out = []
        for _ in range(length):
            parents.append(parent)
            offsets.append(tuple(BONE * d for d in direction))
            parent = len(parents) - 1
            out.append(parent)
        if feathers and feathered:
            for joint in out:
                chain(joint, 1, (direction[1], -direction[0], 0.5))
        return out

    spine = chain(0, 2 * k, (0.0, 1.0, 0.0))
    for i, joint in enumerate(spine):
        if i % 2 == 1 or feathered:
            chain(joint, 1, (1.0, 0.2, 0.3))
            chain(joint, 1, (-1.0, 0.2, 0.3))
    chain(spine[-1], 2 * k, (0.0, 1.0, 0.1))
    for side in (1.0, -1.0):
        arm = chain(spine[-1], 2 * k, (side, 0.0, 0.0), feathers=True)
        for finger in range(3):
            chain(arm[-1], k, (side, 0.0, 0.3 * (finger - 1)))
        leg = chain(0, 2 * k, (0.2 * side, -1.0, 0.0))
        for toe in range(2):
            chain(leg[-1], k, (0.2 * (toe - 0.5), 0.0, 1.0))
    chain(0, 2 * k, (0.0, -0.3, -1.0), feathers=True)
    n = len(parents)
    return Skeleton.from_offsets([f"j{i}" for i in range(n)], parents, np.array(offsets))


def leaves(skeleton: Skeleton) -> list[int]:
    return [j for j, kids in enumerate(skeleton.children) if not kids]


def moving_goals(skeleton: Skeleton, joints: list[int], frames: int, rng: np.random.Generator):
    """``(F, E, 3)`` positions and ``(F, E, 4)`` orientations of ``joints`` for a pose that drifts slowly."""
    rotvec = rng.normal(size=(skeleton.num_joints, 3)) * 0.2
    drift = rng.normal(size=(skeleton.num_joints, 3)) * 0.01
    pos, rot = [], []
    for f in range(frames):
        local = quat_multiply(skeleton.rest_rotations, quat_from_rotvec(rotvec + f * drift))
        x = skeleton.forward_kinematics(skeleton.rest_translations, local, "skeleton")[joints]
        pos.append(x[:, :3, 3])
        rot.append(matrix_to_quat(x[:, :3, :3]))
    return np.array(pos), np.array(rot)


def depth(skeleton: Skeleton, joint: int) -> int:
    d = 0
    while joint >= 0:
        joint = int(skeleton.parents[joint])
        d += 1
    return d


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per size and pass; the median is used")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--passes", type=int, default=20, help="passes per frame")
    args = parser.parse_args()
    print(f"one pass against the skeleton size: {args.frames} frames x {args.passes} passes, median of "
          f"{args.repeats}, CPU time, NUMBA_NUM_THREADS={os.environ['NUMBA_NUM_THREADS']}")  # fmt: skip
    for family, feathered, sizes in (("humanoid", False, SIZES), ("feathered", True, FEATHERED_SIZES)):
        measure(family, [humanoid_tree(k, feathered) for k in sizes], args)


def measure(family: str, skeletons: list[Skeleton], args) -> None:
    """Print the time per pass of both passes for each skeleton, and the fitted exponents."""
    rng = np.random.default_rng(0)
    variants = {"per-effector": False, "aggregated": True, "default": None}
    print(f"\n{family} trees")
    print(f"{'joints':>7s} {'effectors':>9s} {'sum depth':>9s} " + " ".join(f"{v + ' us':>16s}" for v in variants)
          + f" {'ratio':>6s}")  # fmt: skip
    joints_of, per_pass = [], {v: [] for v in variants}
    for sk in skeletons:
        ends = leaves(sk)
        pos, rot = moving_goals(sk, ends, args.frames, rng)
        solvers = {}
        for name, aggregate in variants.items():
            settings = SolverSettings(
                iterations=args.passes, first_frame_iterations=args.passes, tolerance=0.0, aggregate=aggregate
            )
            solvers[name] = DmikSolver(sk, [Effector(j) for j in ends], settings=settings)
            solvers[name].solve_sequence(pos[:2], rot[:2])  # compile / load the cache
        times: dict[str, list[float]] = {v: [] for v in variants}
        for _ in range(args.repeats):
            for name, solver in solvers.items():  # interleaved: the machine's load falls on both alike
                start = time.process_time()
                result = solver.solve_sequence(pos, rot)
                times[name].append(time.process_time() - start)
                assert np.all(result.passes == args.passes)
        joints_of.append(sk.num_joints)
        cells = []
        for name in variants:
            us = float(np.median(times[name])) / (args.frames * args.passes) * 1e6
            per_pass[name].append(us)
            cells.append(f"{us:16.2f}")
        ratio = per_pass["per-effector"][-1] / per_pass["aggregated"][-1]
        print(f"{sk.num_joints:7d} {len(ends):9d} {sum(depth(sk, j) for j in ends):9d} {' '.join(cells)} "
              f"{ratio:6.2f}", flush=True)  # fmt: skip
    x = np.log(np.array(joints_of, dtype=float))
    for name in variants:
        slope = np.polyfit(x, np.log(per_pass[name]), 1)[0]
        big = np.array(joints_of) >= 250
        tail = np.polyfit(x[big], np.log(np.array(per_pass[name])[big]), 1)[0]
        print(f"{name:>13s}: time per pass ~ joints^{slope:.2f} from {joints_of[0]} to {joints_of[-1]} joints "
              f"(joints^{tail:.2f} from 250)")  # fmt: skip


if __name__ == "__main__":
    main()
