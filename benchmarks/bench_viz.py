"""Time the rerun recording of a long clip: the 2752-frame CMU clip with a capsule mesh.

    .venv/bin/python benchmarks/bench_viz.py [CLIP.bvh|CLIP.usd] [--runs N]

Two figures, each the median of ``--runs`` runs, with the size of the ``.rrd`` written:

* ``record_files`` end to end, as ``retarget view CLIP --rrd OUT.rrd`` does it: read the clip, build the rigid
  capsule preview, log joints, bones, the mesh (one transform per joint and frame) and the ground, write;
* the same skeleton with a *blended* capsule mesh (``capsule_mesh`` defaults: two influences per vertex), which
  takes the per-vertex path that a file's own skinned mesh takes: linear blend skinning of positions and
  normals in numpy, ``vertex_positions`` and ``vertex_normals`` for every frame.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLIP = ROOT.parent / "shared" / "data" / "cmu_01_01.bvh"


def timed(fn, runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("clip", nargs="?", type=Path, default=CLIP)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()

    import rerun as rr

    from retarget.io import load
    from retarget.viz.log import TARGET_COLOR, log_mesh, log_skeleton, preview_mesh
    from retarget.viz.preview_mesh import capsule_mesh
    from retarget.viz.record import record_files

    asset = load(args.clip)
    anim, skel = asset.animation, asset.skeleton
    rigid, blended = preview_mesh(skel), capsule_mesh(skel)
    print(
        f"{args.clip.name}: {anim.num_frames} frames, {skel.num_joints} joints; capsule mesh "
        f"{len(rigid.points)} vertices, {len(rigid.triangles)} triangles"
    )

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "view.rrd"
        times = timed(lambda: record_files([args.clip], out), args.runs)
        print(
            f"record_files (rigid preview, per-joint transforms): median {statistics.median(times):.2f} s "
            f"of {', '.join(f'{t:.2f}' for t in times)}; {out.stat().st_size / 1e6:.1f} MB"
        )

        out = Path(tmp) / "blended.rrd"

        def log_blended() -> None:
            rec = rr.RecordingStream("retarget-bench")
            rec.save(str(out))
            log_skeleton(rec, "world/clip/skeleton", anim, TARGET_COLOR)
            log_mesh(rec, "world/clip/mesh/Body", skel, anim, blended, color=TARGET_COLOR)
            rec.flush(timeout_sec=120.0)
            rec.disconnect()

        times = timed(log_blended, args.runs)
        print(
            f"blended capsule mesh (per-vertex LBS, positions + normals): median {statistics.median(times):.2f} s "
            f"of {', '.join(f'{t:.2f}' for t in times)}; {out.stat().st_size / 1e6:.1f} MB"
        )


if __name__ == "__main__":
    main()
