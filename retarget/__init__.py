"""retarget: move skeletal animation from one skeleton to another without a DCC.

Read UsdSkel (or BVH through :mod:`retarget.io.bvh`), map source joints to weighted effectors on a target
skeleton with joint constraints, solve every frame with DMIK, and write USD plus a rerun recording.
"""

from retarget.animation import Animation
from retarget.errors import (
    ConfigError,
    InputError,
    InputFileError,
    OutputError,
    RetargetError,
    SkeletonError,
    SolverError,
)
from retarget.skeleton import Skeleton

__version__ = "0.1.0"


def __getattr__(name: str):
    # the entry points import the pipeline lazily, so ``import retarget`` stays light
    if name == "retarget":
        from retarget.pipeline import retarget

        return retarget
    if name == "batch":
        from retarget.batching import batch

        return batch
    if name in ("Retargeter", "Result"):
        from retarget import pipeline

        return getattr(pipeline, name)
    raise AttributeError(f"module 'retarget' has no attribute {name!r}")


__all__ = [
    "Animation",
    "ConfigError",
    "InputError",
    "InputFileError",
    "OutputError",
    "RetargetError",
    "Skeleton",
    "SkeletonError",
    "SolverError",
    "batch",
    "retarget",
    "__version__",
]
