"""How much joint constraints cost: nanoseconds per ``rectify`` call, and a whole retarget with and without the
humanoid preset.

    .venv/bin/python benchmarks/bench_constraints.py [--repeats N]

Prints one table per measurement. The rectify figures come from a compiled loop over 200 000 random local
rotations per constraint (the call the solver makes per bone per pass), through the tuple form and the
buffer form; "moved" is the share of calls that had to move the rotation. The retarget figures solve
``sample_data/source_walk.usda`` (and the CMU clip beside the project, if there) onto the robot and the
character, best of ``--repeats`` interleaved runs, compile time excluded; the passes per frame show how much
of a difference comes from the solver converging differently.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from numba import njit

from retarget.constraints import pack_constraints
from retarget.constraints.compiled import rectify_into, rectify_quat
from retarget.constraints.layout import KIND_NAMES
from retarget.constraints.presets import humanoid_preset
from retarget.rotations import quat_normalize
from retarget.samples import target_character, target_robot

ROOT = Path(__file__).resolve().parents[1]


@njit  # not cached: a cached copy would keep a stale rectify after the constraint kernels change
def _loop_into(kind, row, qs, out):
    moved = 0
    for i in range(qs.shape[0]):
        moved += rectify_into(kind, row, qs[i], out[i])
    return moved


@njit
def _loop_quat(kind, row, qs, out):
    moved = 0
    for i in range(qs.shape[0]):
        o, changed = rectify_quat(kind, row, (qs[i, 0], qs[i, 1], qs[i, 2], qs[i, 3]))
        out[i, 0] = o[0]
        moved += changed
    return moved


def _best_ns(loop, kind, row, qs, out, repeats: int = 3) -> tuple[float, int]:
    loop(kind, row, qs[:10], out[:10])
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        moved = loop(kind, row, qs, out)
        best = min(best, time.perf_counter() - t)
    return best / len(qs) * 1e9, moved


def rectify_costs(n: int = 200_000) -> None:
    skel = target_robot()
    preset = humanoid_preset(skel)
    kinds, params = pack_constraints(skel, preset)
    rng = np.random.default_rng(0)
    # rotations a solver would see: mostly near rest, some far off
    qs = quat_normalize(np.array([0, 0, 0, 1.0]) + 0.6 * rng.normal(size=(n, 4)))
    out = np.empty_like(qs)
    print(f"rectify, {n} random local rotations per joint (robot with the humanoid preset), best of 3")
    print(f"{'joint':<18}{'kind':<10}{'rectify_quat ns':>16}{'rectify_into ns':>16}{'moved':>8}")
    for j in sorted(preset):
        quat_ns, moved = _best_ns(_loop_quat, kinds[j], params[j], qs, out)
        into_ns, _ = _best_ns(_loop_into, kinds[j], params[j], qs, out)
        print(f"{skel.names[j]:<18}{KIND_NAMES[int(kinds[j])]:<10}{quat_ns:16.1f}{into_ns:16.1f}{moved / n:8.0%}")


def retarget_costs(repeats: int) -> None:
    from retarget.automap import auto_map, default_config
    from retarget.io import load
    from retarget.pipeline import Retargeter

    clips = {"walk": load(ROOT / "sample_data" / "source_walk.usda").animation}
    cmu = ROOT.parent / "shared" / "data" / "cmu_01_01.bvh"
    if cmu.exists():
        clips["cmu"] = load(cmu).animation
    print(f"\nretargets, best of {repeats} interleaved runs: solver seconds, passes per frame, microseconds per pass")
    print(f"{'clip':<6}{'target':<11}{'free':>22}{'preset':>22}{'ratio':>7}{'per pass':>9}{'max violation':>15}")
    for clip_name, clip in clips.items():
        for name, target in (("robot", target_robot()), ("character", target_character()[0])):
            config = default_config(auto_map(clip.skeleton, target), clip.skeleton, target)
            runs = {"free": Retargeter(clip.skeleton, target, replace(config, preset=None, constraints={})),
                    "preset": Retargeter(clip.skeleton, target, replace(config, preset="humanoid"))}  # fmt: skip
            best = {label: (np.inf, 0.0, 0.0) for label in runs}
            for rt in runs.values():
                rt.run(clip)
            for _ in range(repeats):
                for label, rt in runs.items():
                    result = rt.run(clip)
                    seconds = result.report["solve_seconds"]
                    passes = float(np.sum(result.passes))
                    best[label] = min(best[label], (seconds, passes / clip.num_frames, seconds / passes * 1e6))
                    if label == "preset":
                        worst = float(np.max(result.violation))
            cells = [f"{s:.3f} {p:5.1f} {us:5.1f}" for s, p, us in (best["free"], best["preset"])]
            ratio = best["preset"][0] / best["free"][0]
            per_pass = best["preset"][2] / best["free"][2]
            print(f"{clip_name:<6}{name:<11}{cells[0]:>22}{cells[1]:>22}{ratio:7.2f}{per_pass:9.2f}{worst:13.2g} deg")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rectify_costs()
    retarget_costs(args.repeats)


if __name__ == "__main__":
    main()
