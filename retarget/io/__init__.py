"""Readers and writers. Nothing downstream of :func:`load` knows the file format.

Robot models (MJCF, URDF: :mod:`retarget.io.mjcf`) load as a target skeleton without animation or meshes.
"""

from __future__ import annotations

import os
from pathlib import Path

from retarget.errors import InputError

BVH_EXTENSIONS = (".bvh",)


def is_bvh(path: str | os.PathLike) -> bool:
    return Path(path).suffix.lower() in BVH_EXTENSIONS


def load(path: str | os.PathLike, skeleton: str | None = None, *, meters_per_unit: float | None = None):
    """Read a USD, BVH or robot file into a :class:`retarget.io.usd.SkelAsset` (BVH: no meshes, Y-up metres;
    a robot: its :class:`~retarget.io.mjcf.RobotSkeleton`, Z-up metres, no animation).

    For a BVH, ``meters_per_unit`` gives its unit (default: guessed from the skeleton's height, see
    :func:`retarget.io.bvh.guess_meters_per_unit`); the asset's ``info.meters_per_unit`` is the unit the file
    was read in, with ``meters_per_unit_authored`` true only when it was given (false: guessed)."""
    from retarget.io import usd
    from retarget.io.mjcf import is_robot

    if is_robot(path):
        from retarget.io.mjcf import compile_model, read_robot, robot_meshes

        if meters_per_unit is not None:
            raise InputError(path, "--meters-per-unit applies to BVH files; robot models are in metres")
        robot = read_robot(path)
        meshes = robot_meshes(compile_model(path), robot)
        info = usd.StageInfo("Z", True, 1.0, True, 1.0, False, 0.0, 0.0)  # no clock: a pose, not a clip
        return usd.SkelAsset(str(path), robot, None, meshes, info, tuple(m.name for m in meshes))
    if is_bvh(path):
        from retarget.io.bvh import read_bvh_units

        anim, mpu = read_bvh_units(path, meters_per_unit)
        info = usd.StageInfo("Y", False, mpu, meters_per_unit is not None, anim.time_codes_per_second, True,
                             float(anim.time_codes[0]), float(anim.time_codes[-1]))  # fmt: skip
        return usd.SkelAsset(str(path), anim.skeleton, anim, (), info)
    if meters_per_unit is not None:
        raise InputError(path, "--meters-per-unit applies to BVH files; USD files carry their own units")
    return usd.read_asset(path, skeleton)


def check_extension(path: str | os.PathLike) -> None:
    """Refuse a file whose extension no reader takes, naming every one that is read."""
    from retarget.io.mjcf import ROBOT_EXTENSIONS
    from retarget.io.usd import USD_EXTENSIONS

    known = (*USD_EXTENSIONS, *BVH_EXTENSIONS, *ROBOT_EXTENSIONS)
    if Path(path).suffix.lower() not in known:
        raise InputError(path, f"not a file retarget reads (expected one of {', '.join(known)})")


def describe(path: str | os.PathLike, meters_per_unit: float | None = None) -> dict:
    """What ``retarget inspect`` shows: file metadata and, per skeleton, joints, frames, meshes (USD or BVH).
    ``meters_per_unit`` is the unit of a BVH (default: guessed); ``meters_per_unit_source`` says where the
    value shown comes from: ``authored`` or ``fallback`` (USD), ``given`` or ``guessed`` (BVH)."""
    from retarget.io import usd
    from retarget.io.mjcf import describe_robot, is_robot

    if is_robot(path):
        return describe_robot(path)
    check_extension(path)
    if is_bvh(path):
        assets, fmt = [load(path, meters_per_unit=meters_per_unit)], "bvh"
    else:
        found = usd.find_skeletons(usd.open_stage(path))
        if not found:
            raise InputError(path, "no UsdSkel Skeleton prim in this file")
        assets, fmt = [usd.read_asset(path, s, warn_units=False) for s in found], "usd"
        if meters_per_unit is not None:
            raise InputError(path, "--meters-per-unit applies to BVH files; USD files carry their own units")
    info = assets[0].info
    units = ("given" if fmt == "bvh" else "authored") if info.meters_per_unit_authored else (
        "guessed" if fmt == "bvh" else "fallback")  # fmt: skip
    return {
        "file": str(path),
        "format": fmt,
        "up_axis": info.up_axis,
        "up_axis_authored": info.up_axis_authored,
        "meters_per_unit": info.meters_per_unit,
        "meters_per_unit_authored": info.meters_per_unit_authored,
        "meters_per_unit_source": units,
        "time_codes_per_second": info.time_codes_per_second,
        "time_codes_per_second_authored": info.time_codes_per_second_authored,
        "skeletons": [_skeleton_summary(a, "(bvh)" if fmt == "bvh" else a.skeleton.prim_path) for a in assets],
    }


def _skeleton_summary(asset, label: str) -> dict:
    skel, anim = asset.skeleton, asset.animation
    entry = {
        "path": label,
        "joints": skel.num_joints,
        "hierarchy": [
            {"name": n, "path": jp, "parent": int(pi)}
            for n, jp, pi in zip(skel.names, skel.joint_paths, skel.parents, strict=True)
        ],  # fmt: skip
        "animated": anim is not None,
        "animation": asset.animation_path or None,
        "meshes": list(asset.mesh_paths),
        "height_m": round(skel.height(), 4),
    }
    if anim is not None:
        entry.update(frames=anim.num_frames, first_time_code=float(anim.time_codes[0]),
                     last_time_code=float(anim.time_codes[-1]), fps=round(anim.fps, 4))  # fmt: skip
    return entry
