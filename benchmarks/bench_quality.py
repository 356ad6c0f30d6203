"""Motion quality of retargets: the figures of issue 7, on the sample clip and the CMU clip, onto both samples.

    python benchmarks/bench_quality.py [--cmu ../shared/data/cmu_01_01.bvh]

Prints, per source and target: effector error, foot speed during contact (target vs source, leg lengths per
second), lowest foot height above the ground, jitter ratio (second differences of joint positions, output over
scaled source), largest frame-to-frame joint rotation (output vs source), joint-limit violation, and speed.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cmu", type=Path, default=ROOT.parent / "shared" / "data" / "cmu_01_01.bvh")
    args = parser.parse_args()

    import retarget
    from retarget.samples import sample_paths

    samples = sample_paths()
    sources = {"sample walk": samples["source_walk"]}
    if args.cmu.exists():
        sources["CMU 01_01"] = args.cmu
    header = (f"{'source':12s} {'target':10s} {'frames':>6s} {'err mm':>7s} {'max mm':>7s} {'ori deg':>7s} "
              f"{'contact v t/s':>13s} {'lowest mm':>9s} {'jitter':>6s} {'rot step t/s':>13s} {'viol deg':>8s} "
              f"{'frames/s':>8s}")  # fmt: skip
    print(header)
    for sname, source in sources.items():
        for tname in ("character", "robot"):
            retarget.retarget(source, samples[f"target_{tname}"], frames=(0, 10))  # warm the compiled code
            started = time.perf_counter()
            rep = retarget.retarget(source, samples[f"target_{tname}"]).report
            wall = time.perf_counter() - started
            q = rep["quality"]
            print(f"{sname:12s} {tname:10s} {rep['frames']:6d} {rep['position_error_mm']['mean']:7.1f} "
                  f"{rep['position_error_mm']['max']:7.1f} {rep['orientation_error_deg']['mean']:7.2f} "
                  f"{q['foot_contact_speed_target']:6.3f}/{q['foot_contact_speed_source']:6.3f} "
                  f"{1000 * q['lowest_foot_height_m']:9.1f} {q['jitter_ratio']:6.2f} "
                  f"{q['max_rotation_step_deg']:6.1f}/{q['source_max_rotation_step_deg']:6.1f} "
                  f"{rep['constraint_violation_deg']['max']:8.4f} {rep['frames'] / wall:8.0f}")  # fmt: skip
    print("\nissue-5 shape figures (mean / 95th percentile): feet relative to the hips (heights above the ground)")
    print("as a fraction of the leg length, on frames where the source leg is bent; hands relative to the shoulder")
    print("as a fraction of the arm's length; head relative to the chest as a fraction of the neck's length")
    import sys

    sys.path.insert(0, str(ROOT / "tests"))
    import numpy as np
    from test_pipeline import reach, relative_errors

    pairs = [("left_foot", "hips"), ("right_foot", "hips"), ("left_hand", "left_upper_arm"),
             ("right_hand", "right_upper_arm"), ("head", "chest")]  # fmt: skip
    for sname, source in sources.items():
        for tname in ("character", "robot"):
            result = retarget.retarget(source, samples[f"target_{tname}"])
            err = relative_errors(result, pairs)
            cells = []
            for end, _ in pairs:
                ok = (reach(result, end, end.replace("foot", "thigh")) if end.endswith("foot")
                      else np.ones(result.animation.num_frames, bool))  # fmt: skip
                cells.append(f"{end} {100 * err[end][ok].mean():.1f}/{100 * np.percentile(err[end][ok], 95):.1f}%")
            print(f"{sname:12s} {tname:10s} " + "  ".join(cells))

    print("\ncontact v: mean horizontal foot speed while the source foot is planted (leg lengths/s), target/source;")
    print("lowest: lowest foot joint above the ground; rot step: largest frame-to-frame joint turn, target/source;")
    print("frames/s: whole retarget (goals, solve, report) on one thread, wall clock.")


if __name__ == "__main__":
    main()
