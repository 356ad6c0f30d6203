"""Reading and writing files, whatever their format. Nothing downstream of :func:`load` knows the file format.

:func:`load` reads any input into a :class:`~retarget.io.asset.SkelAsset`; :func:`save` writes a result to any
output. Both choose the format module by the file's extension in :mod:`retarget.io.formats`, the one table of
formats (USD: :mod:`retarget.io.usd`, BVH: :mod:`retarget.io.bvh`, robot models, MJCF and URDF:
:mod:`retarget.io.mjcf`, a robot's joint trajectory: :mod:`retarget.io.trajectory`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from retarget.errors import InputError
from retarget.io import formats

if TYPE_CHECKING:
    from retarget.io.asset import SkelAsset

_ASSET_NAMES = ("AssetInfo", "SkelAsset", "UnitsWarning")
"""Names of :mod:`retarget.io.asset`, imported on first use: the table of formats (``retarget batch``'s clip
discovery) needs no numpy."""


def __getattr__(name: str):
    if name in _ASSET_NAMES:
        from retarget.io import asset

        return getattr(asset, name)
    raise AttributeError(f"module 'retarget.io' has no attribute {name!r}")


__all__ = [
    "AssetInfo",
    "SkelAsset",
    "UnitsWarning",
    "composed_files",
    "describe",
    "formats",
    "load",
    "load_all",
    "save",
]


def load(
    path: str | os.PathLike, skeleton: str | None = None, *, meters_per_unit: float | None = None,
    warn_units: bool = True,
) -> SkelAsset:  # fmt: skip
    """Read one skeleton of any file retarget reads (see :mod:`retarget.io.formats`) as a :class:`SkelAsset`:
    ``asset.animation`` is the clip to retarget (``None`` for a file that holds only a skeleton, a target),
    ``asset.skeleton`` the rest pose, ``asset.meshes`` the meshes skinned to it, ``asset.info`` the file's up
    axis, unit and clock. Everything is in the library's world: Y-up through ``skeleton_to_world``, metres.

    Args:
        path: the file; its extension chooses the reader.
        skeleton: which skeleton, in a file that holds several (a USD prim path, or a unique trailing part).
        meters_per_unit: the unit of a file that has none (BVH; default: guessed from the skeleton's height,
            see :func:`retarget.io.bvh.guess_meters_per_unit`); refused for a format that carries its own.
        warn_units: warn (:class:`UnitsWarning`) when the file does not author its up axis or unit.

    Unknown extensions, missing or unreadable files and bad contents raise :class:`~retarget.errors.InputError`
    naming the file.
    """
    fmt = _reader(path, meters_per_unit)
    return fmt.load().read(path, skeleton, meters_per_unit=meters_per_unit, warn_units=warn_units)


def load_all(
    path: str | os.PathLike, *, meters_per_unit: float | None = None, warn_units: bool = True
) -> list[SkelAsset]:
    """Every skeleton of ``path``, one :class:`SkelAsset` each, in the file's order (arguments as
    :func:`load`); an :class:`~retarget.errors.InputError` when it holds none."""
    module = _reader(path, meters_per_unit).load()
    read_all = getattr(module, "read_all", None)
    if read_all is not None:
        return read_all(path, meters_per_unit=meters_per_unit, warn_units=warn_units)
    return [module.read(path, None, meters_per_unit=meters_per_unit, warn_units=warn_units)]


def _reader(path: str | os.PathLike, meters_per_unit: float | None) -> formats.Format:
    """The format reading ``path``, having refused ``meters_per_unit`` for a format with its own units."""
    fmt = formats.reader(path)
    if meters_per_unit is not None and not fmt.units:
        unitless = sorted({f.label for f in formats.FORMATS if f.units})
        raise InputError(path, f"--meters-per-unit applies to {' and '.join(unitless)} files; "
                               f"{fmt.label} files carry their own units")  # fmt: skip
    return fmt


def describe(path: str | os.PathLike, meters_per_unit: float | None = None) -> dict:
    """What ``retarget inspect`` shows: file metadata and, per skeleton, joints, frames, meshes (the format's
    own ``describe`` when it has one, a robot's bodies and joints, say, else
    :func:`retarget.io.asset.describe_assets`). ``meters_per_unit`` is the unit of a BVH (default: guessed);
    ``meters_per_unit_source`` says where the value shown comes from: ``authored`` or ``fallback`` (USD),
    ``given`` or ``guessed`` (BVH)."""
    from retarget.io.asset import describe_assets

    fmt = formats.reader(path)
    own = getattr(fmt.load(), "describe", None)
    if own is not None:
        return own(path, meters_per_unit)
    return describe_assets(path, fmt, load_all(path, meters_per_unit=meters_per_unit, warn_units=False))


def save(
    result, path: str | os.PathLike, *, target: str | os.PathLike | None = None, layer: str | None = None,
    force: bool = True, inputs: tuple[str | os.PathLike, ...] = (), outputs=None,
) -> Path:  # fmt: skip
    """Write ``result`` (a :class:`~retarget.pipeline.Result`, or an :class:`~retarget.animation.Animation`) to
    ``path``, in the format its extension names (see :mod:`retarget.io.formats`): a robot target's result as its
    joint trajectory (``.npz``, ``.csv``), any other as USD.

    Args:
        result: what :func:`retarget.retarget` returned (or an animation to write as a new asset).
        path: the output; written atomically (a hidden partial file renamed over it).
        target: the target file the result was solved for: a USD output is then the target asset with the
            animation bound to its skeleton (meshes, materials and all); without it, a new asset of the
            result's skeleton and target meshes. A trajectory records it as its model.
        layer: ``"sublayer"`` or ``"reference"``: write only the animation as a USD layer over ``target``.
        force: replace an existing ``path`` (default), else refuse it.
        inputs: files the output must never overwrite (``target`` and the files it is composed of are added).
        outputs: a :class:`retarget.outputs.OutputSet` to write within (``path`` is added to it unless it holds
            it already; the file appears when the set commits); by default one of its own.

    Returns the path written. An output whose extension does not fit the result, that is an input, or that
    cannot be written raises :class:`~retarget.errors.OutputError` naming it; nothing is left behind.
    """
    from retarget.outputs import OutputSet, check_output_path

    robot = getattr(result, "qpos", None) is not None
    protected = tuple(inputs)
    if target is not None:
        protected += (target, *composed_files(target))
    kinds = formats.extensions(writes=True, robot=robot)
    if outputs is not None:
        if Path(path) not in outputs.paths:
            outputs.add(path, kinds)
        else:
            check_output_path(path, (), kinds)  # added by the caller: its kind must still fit the result
        _write(result, path, outputs, target, layer, protected)
        return Path(path)
    with OutputSet(protected, force=force) as own:
        own.add(path, kinds)
        _write(result, path, own, target, layer, protected)
    return Path(path)


def _write(result, path, outputs, target, layer, inputs) -> None:
    module = formats.format_of(path).load()
    module.write(result, outputs.staged(path), target=target, layer=layer, inputs=inputs)


def composed_files(*paths: str | os.PathLike) -> tuple[Path, ...]:
    """The files each of ``paths`` is composed of, by its format module's optional ``layer_files`` (USD: its
    own and every layer it sublayers or references; other formats are one file and add none): what an output
    must never replace."""
    found: list[Path] = []
    for p in paths:
        fmt = formats.format_of(p)
        layer_files = None if fmt is None else getattr(fmt.load(), "layer_files", None)
        found.extend(() if layer_files is None else layer_files(p))
    return tuple(found)
