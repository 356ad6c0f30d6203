"""What each step costs a clip onto its own skeleton: bench_quality.py's identity check with steps switched off.

    python benchmarks/bench_identity_parts.py [--frames 300] [--off STEP[,STEP]] CLIP [CLIP ...]

CLIP: a clip of ``bench_quality.py`` (``walk``, ``cmu``, ``walk+static_root+suffix``, ...). Each is written as
``bench_quality`` writes it, retargeted with the default config onto its own skeleton written rest-only to USD, and
measured from the files with :func:`bench_quality.identity_errors` (mean joint position error in mm, the same with
each frame's hips offset removed, mean bone direction error in degrees). ``--off`` switches steps off, for a
diagnosis only (a measuring tool: it patches the library in this process):

* ``contacts``: ``[retarget] contacts = false``;
* ``preset``: no humanoid preset limits;
* ``soft_reach``: the soft reach limit at the leg's full length (``retarget.goals.SOFT_REACH`` ~1);
* ``give_way``: the hips never come down for the legs (``retarget.goals.hips_give_way``);
* ``iterations``: four times the solver's iterations (a step *added*: the solver's convergence);
* ``still``, ``source``: ``[retarget] planting`` set so (``auto`` by default).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import warnings
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_quality as B  # noqa: E402

STEPS = ("contacts", "preset", "soft_reach", "give_way", "iterations", "still", "source")


def switch_off(off: set[str]) -> None:
    """Patch the library so that the default config and the goals leave out the steps ``off``."""
    import retarget.automap as automap
    import retarget.goals as goals
    from retarget.solver.dmik import PLAIN_ITERATIONS

    made = automap.default_config

    def config(*args, **kwargs):
        c = made(*args, **kwargs)
        r = c.retarget
        if "contacts" in off:
            r = replace(r, contacts=False)
        for mode in ("still", "source"):
            if mode in off:
                r = replace(r, planting=mode)
        c = replace(c, retarget=r)
        if "preset" in off:
            c = replace(c, preset=None)
        if "iterations" in off:
            # unset: the budget without the polish (the larger), four times
            c = replace(c, solver=replace(c.solver, iterations=4 * (c.solver.iterations or PLAIN_ITERATIONS)))
        return c

    automap.default_config = config
    if "soft_reach" in off:
        goals.SOFT_REACH = 1.0 - 1e-5
    if "give_way" in off:
        goals.hips_give_way = lambda *args, **kwargs: None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("clips", nargs="+", help="clips of bench_quality.py (walk, cmu, walk+no_toes, ...)")
    parser.add_argument("--frames", type=int, default=300, help="frames of each clip (default 300)")
    parser.add_argument("--off", default="", help=f"steps to switch off, comma-separated: {', '.join(STEPS)}")
    args = parser.parse_args()
    off = {s for s in args.off.split(",") if s}
    if off - set(STEPS):
        parser.error(f"unknown steps {sorted(off - set(STEPS))}; known: {', '.join(STEPS)}")
    switch_off(off)
    print(f"{'off':24s} {'clip':32s} {'pos mm':>8s} {'root-free':>9s} {'bone deg':>8s}")
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clips = {c.name: c for c in B.make_clips(args.frames, Path(tmp))}
        for name in args.clips:
            if name not in clips:
                print(f"{args.off or '-':24s} {name:32s} not a clip (the CMU clip may be absent)")
                continue
            c = clips[name]
            s, o, _, _ = B.run_pair(c, c.own_target, Path(tmp) / "out.usda", args.frames)
            pos, rel, ang = B.identity_errors(s, o, c.roles["hips"])
            print(f"{args.off or '-':24s} {name:32s} {pos:8.2f} {rel:9.2f} {ang:8.3f}", flush=True)


if __name__ == "__main__":
    main()
