"""retarget: move skeletal animation from one skeleton to another without a DCC.

Read UsdSkel, BVH or a robot model (MJCF, URDF), map source joints to weighted effectors on a target skeleton
with joint constraints, solve every frame with DMIK, and write USD (or a robot's joint trajectory) plus a rerun
recording::

    import retarget

    clip = retarget.load("walk.bvh").animation      # any file retarget reads: a SkelAsset
    result = retarget.retarget(clip, "character.usda")
    retarget.save(result, "walk_on_character.usdc", target="character.usda")

:func:`load` and :func:`save` choose the format by the file's extension (:mod:`retarget.io.formats`).
"""

from retarget.errors import (
    ConfigError,
    InputError,
    InputFileError,
    OutputError,
    RetargetError,
    SkeletonError,
    SolverError,
)

__version__ = "0.1.0"

_LAZY = {"Animation": "retarget.animation", "SkelAsset": "retarget.io", "load": "retarget.io", "save": "retarget.io",
         "Skeleton": "retarget.skeleton", "retarget": "retarget.pipeline", "Retargeter": "retarget.pipeline",
         "Result": "retarget.pipeline", "batch": "retarget.batching"}  # fmt: skip
"""Names imported from their module on first use: ``import retarget`` (and ``retarget.errors``, which every
command imports to turn errors into one line) stays light, without numpy."""


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'retarget' has no attribute {name!r}")


def __dir__() -> list[str]:
    # the lazy names are listed (for completion and ``help``) before their modules are imported
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "Animation",
    "ConfigError",
    "InputError",
    "InputFileError",
    "OutputError",
    "RetargetError",
    "Result",
    "Retargeter",
    "SkelAsset",
    "Skeleton",
    "SkeletonError",
    "SolverError",
    "batch",
    "load",
    "retarget",
    "save",
    "__version__",
]
