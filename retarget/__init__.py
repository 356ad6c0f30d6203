"""retarget: move skeletal animation from one skeleton to another without a DCC.

Read UsdSkel (or BVH through :mod:`retarget.io.bvh`), map source joints to weighted effectors on a target
skeleton with joint constraints, solve every frame with DMIK, and write USD plus a rerun recording.
"""

from retarget.animation import Animation
from retarget.errors import ConfigError, InputFileError, OutputError, RetargetError, SkeletonError
from retarget.skeleton import Skeleton

__version__ = "0.1.0"

__all__ = [
    "Animation",
    "ConfigError",
    "InputFileError",
    "OutputError",
    "RetargetError",
    "Skeleton",
    "SkeletonError",
    "__version__",
]
