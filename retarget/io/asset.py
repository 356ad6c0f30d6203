"""What every reader returns, whatever the file format: a :class:`SkelAsset` with its :class:`AssetInfo`.

A reader (one module per format, chosen by :mod:`retarget.io.formats`) brings the file into the library's world
(Y-up, metres, see :mod:`retarget.skeleton`) and says, in :class:`AssetInfo`, what the file itself declared
(its up axis, unit and clock) and whether each was authored or is the format's fallback or a guess. Nothing
downstream of a reader knows which format the asset came from.
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from retarget.animation import Animation
from retarget.errors import InputError
from retarget.mesh import SkinnedMesh
from retarget.skeleton import Skeleton


class UnitsWarning(UserWarning):
    """A file does not author its up axis, unit or clock (USD: ``upAxis``, ``metersPerUnit``,
    ``timeCodesPerSecond``), so the format's fallback is used (also: a SkelAnimation lacks one of its three
    attributes, so UsdSkel would not apply it)."""


@dataclass(frozen=True)
class AssetInfo:
    """File-level metadata as the file declared it, with whether each value was authored (``False``: the
    format's fallback, or for a unit a guess).

    Attributes:
        up_axis: ``"Y"`` or ``"Z"``, the file's up axis.
        meters_per_unit: metres per file unit, as read (the unit lengths were converted from).
        time_codes_per_second: the file's clock; ``1.0`` with ``start == end == 0`` for a file without one
            (a robot model: a pose, not a clip).
        start_time_code, end_time_code: the file's time range, in its time codes.
    """

    up_axis: str
    up_axis_authored: bool
    meters_per_unit: float
    meters_per_unit_authored: bool
    time_codes_per_second: float
    time_codes_per_second_authored: bool
    start_time_code: float
    end_time_code: float


@dataclass(frozen=True, eq=False)
class SkelAsset:
    """One skeleton read from a file: the skeleton (rest pose, metres, Y-up world through its
    ``skeleton_to_world``), its animation if the file holds one (``None``: a target, not a clip), the meshes
    skinned to it, and the file's :class:`AssetInfo`. ``mesh_paths`` and ``animation_path`` name where in the
    file the meshes and the animation were (empty where the format has no such names)."""

    path: str
    skeleton: Skeleton
    animation: Animation | None
    meshes: tuple[SkinnedMesh, ...]
    info: AssetInfo
    mesh_paths: tuple[str, ...] = field(default=())
    animation_path: str = ""


def check_input_file(p: Path, kind: str) -> None:
    """Refuse what is not a readable regular file (a folder, a FIFO, a device such as /dev/zero); ``kind``
    names the format in the message (``"is a folder, not a BVH file"``)."""
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError(p, "no such file") from None
    except OSError as exc:
        raise InputError(p, exc.strerror or str(exc)) from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(p, f"is a folder, not a {kind} file")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(p, f"is not a regular file (a pipe or a device?), not a {kind} file")
    if not os.access(p, os.R_OK):
        raise InputError(p, "permission denied")


def describe_assets(path: str | os.PathLike, fmt, assets: list[SkelAsset]) -> dict:
    """What ``retarget inspect`` shows for a file of skeletons of the :class:`~retarget.io.formats.Format`
    ``fmt``: its metadata (from the first asset's info) and, per skeleton, joints, hierarchy, frames and meshes.
    A skeleton is shown by its path in the file when the format names them (USD), else as ``(name)``;
    ``meters_per_unit_source`` is ``authored`` or ``fallback``, or for a format without units ``given`` or
    ``guessed``."""
    info = assets[0].info
    words = ("given", "guessed") if fmt.units else ("authored", "fallback")
    return {
        "file": str(path),
        "format": fmt.name,
        "up_axis": info.up_axis,
        "up_axis_authored": info.up_axis_authored,
        "meters_per_unit": info.meters_per_unit,
        "meters_per_unit_authored": info.meters_per_unit_authored,
        "meters_per_unit_source": words[0] if info.meters_per_unit_authored else words[1],
        "time_codes_per_second": info.time_codes_per_second,
        "time_codes_per_second_authored": info.time_codes_per_second_authored,
        "skeletons": [_skeleton_summary(a, a.skeleton.prim_path if fmt.named else f"({fmt.name})") for a in assets],
    }


def _skeleton_summary(asset: SkelAsset, label: str) -> dict:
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


def bake_joint_scales(path: Path, where: str, names, parents: np.ndarray, translations: np.ndarray,
                      scales: np.ndarray) -> np.ndarray:  # fmt: skip
    """Translations ``(F, J, 3)`` (metres) with the joints' uniform local ``scales`` ``(F, J, 3)`` (a BVH's
    ``Xscale`` channels, a SkelAnimation's ``scales``) folded in: a joint scaled by ``s`` moves its children
    ``s`` times as far (its local transform is translate, rotate, scale, as in UsdSkel), which is all a uniform
    scale changes in the joints' world positions and rotations. The library's poses carry no scale, so an
    uneven scale (which would shear the children), or a zero or negative one (a mirror), is refused with an
    :class:`InputError` naming the joint (``names``, one per joint; ``parents`` ``(J,)``, parents first) and the
    frame (``where`` says what in ``path`` holds them)."""
    spread = scales.max(axis=-1) - scales.min(axis=-1)
    bad = (spread > 1e-4 * np.abs(scales).max(axis=-1)) | (scales.min(axis=-1) <= 1e-9)
    if np.any(bad):
        f, j = (int(x) for x in np.argwhere(bad)[0])
        value = ", ".join(f"{v:.6g}" for v in scales[f, j])
        raise InputError(path, f"{where} scales joint {names[j]!r} by ({value}) at frame {f}; only a "
                               f"uniform positive joint scale is supported")  # fmt: skip
    parents = np.asarray(parents)
    cumulative = cumulative_scales(parents, scales.mean(axis=-1))
    out = np.array(translations, dtype=np.float64)
    child = np.flatnonzero(parents >= 0)
    out[:, child] *= cumulative[:, parents[child]][..., None]
    return out


def cumulative_scales(parents: np.ndarray, uniform: np.ndarray) -> np.ndarray:
    """``(F, J)`` each joint's uniform scale ``uniform`` ``(F, J)`` times all its ancestors' (``parents``
    ``(J,)``, parents first): how much farther than its offset each child of the joint sits (see
    :func:`bake_joint_scales`; the USD writer divides it out again)."""
    cumulative = np.empty_like(uniform, dtype=np.float64)
    for j, p in enumerate(np.asarray(parents)):
        cumulative[:, j] = uniform[:, j] * (cumulative[:, p] if p >= 0 else 1.0)
    return cumulative
