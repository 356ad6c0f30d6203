"""Readers and writers. Nothing downstream of :func:`load` knows the file format."""

from __future__ import annotations

import os
from pathlib import Path

from retarget.errors import InputFileError

BVH_EXTENSIONS = (".bvh",)


def is_bvh(path: str | os.PathLike) -> bool:
    return Path(path).suffix.lower() in BVH_EXTENSIONS


def load(path: str | os.PathLike, skeleton: str | None = None, *, meters_per_unit: float | None = None):
    """Read a USD or BVH file into a :class:`retarget.io.usd.SkelAsset` (BVH: no meshes, Y-up metres)."""
    from retarget.io import usd

    if is_bvh(path):
        from retarget.io.bvh import read_bvh

        anim = read_bvh(path, meters_per_unit)
        info = usd.StageInfo("Y", False, 1.0, meters_per_unit is not None, anim.time_codes_per_second, True,
                             float(anim.time_codes[0]), float(anim.time_codes[-1]))  # fmt: skip
        return usd.SkelAsset(str(path), anim.skeleton, anim, (), info)
    if meters_per_unit is not None:
        raise InputFileError(path, "--meters-per-unit applies to BVH files; USD files carry their own units")
    return usd.read_asset(path, skeleton)


def describe(path: str | os.PathLike) -> dict:
    """A summary of a USD or BVH file (see :func:`retarget.io.usd.describe`)."""
    from retarget.io import usd

    if not is_bvh(path):
        return usd.describe(path)
    asset = load(path)
    skel, anim = asset.skeleton, asset.animation
    return {
        "file": str(path),
        "format": "bvh",
        "up_axis": "Y",
        "up_axis_authored": False,
        "meters_per_unit": 1.0,
        "meters_per_unit_authored": False,
        "time_codes_per_second": anim.time_codes_per_second,
        "time_codes_per_second_authored": True,
        "skeletons": [
            {
                "path": "(bvh)",
                "joints": skel.num_joints,
                "hierarchy": [
                    {"name": n, "path": jp, "parent": int(pi)}
                    for n, jp, pi in zip(skel.names, skel.joint_paths, skel.parents, strict=True)
                ],  # fmt: skip
                "animated": True,
                "animation": None,
                "meshes": [],
                "height_m": round(skel.height(), 4),
                "frames": anim.num_frames,
                "first_time_code": float(anim.time_codes[0]),
                "last_time_code": float(anim.time_codes[-1]),
                "fps": round(anim.fps, 4),
            }
        ],
    }
