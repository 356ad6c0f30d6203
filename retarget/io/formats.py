"""The one table of file formats: extension -> the module that reads or writes it, and what each can do.

Every place that asks "can retarget read this file, is it a clip, is it a robot, where can this result go" asks
this table (:func:`retarget.io.load`, :func:`retarget.io.save`, ``retarget batch``'s clip discovery, ``retarget
inspect``, ``view``, ``convert``, ``map``); no other module tests a file's extension.

A format module (``module``, imported only when a file of its kind is read or written) exposes:

- ``read(path, skeleton=None, *, meters_per_unit=None, warn_units=True) -> SkelAsset`` when ``reads``: one
  skeleton of the file (``skeleton`` chooses one when the file holds several; ``meters_per_unit`` is the unit
  of a file that has none; :func:`retarget.io.load` refuses it for formats that carry their own before calling
  ``read``), see :mod:`retarget.io.asset`;
- optionally ``read_all(path, *, meters_per_unit=None, warn_units=True) -> list[SkelAsset]`` (every skeleton of
  the file; default ``[read(path, ...)]``), ``describe(path, meters_per_unit=None) -> dict`` (what
  ``retarget inspect`` shows; default :func:`retarget.io.asset.describe_assets` of ``read_all``) and
  ``layer_files(path) -> tuple[Path, ...]`` (the files it is composed of, which no output may replace);
- ``write(data, path, *, target=None, layer=None, inputs=()) -> Path`` when ``writes``: a
  :class:`~retarget.pipeline.Result` (or, where it makes sense, an :class:`~retarget.animation.Animation`)
  written to ``path``, atomically.

To add a format: write its module, add one :class:`Format` row to :data:`FORMATS`, and test both
(``tests/test_formats.py`` shows a format added by a test alone).
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from retarget.errors import InputError


@dataclass(frozen=True)
class Format:
    """One file format.

    Attributes:
        name: short name, shown by ``retarget inspect`` (``"usd"``, ``"bvh"``).
        label: what the format is called in messages (``"USD"``, ``"robot model"``).
        extensions: lower-case file name endings, with the dot.
        module: the dotted name of the module that reads and/or writes it.
        reads: its module has ``read``: files of this kind are inputs.
        writes: its module has ``write``: results can be written as this kind.
        clips: a file of this kind may hold an animation to retarget (``retarget batch`` looks for these).
        target: a file of this kind may be the target of a retarget.
        robot: read, a robot model (a :class:`~retarget.io.mjcf.RobotSkeleton`); written, a robot result (its
            joint trajectory). Otherwise an animation rig and its animation.
        units: its files carry no unit, so ``meters_per_unit`` (``--meters-per-unit``) applies to them.
        named: a file may hold several skeletons, named by their paths in it (USD prims); otherwise it holds
            one, and messages call it by the format's label.
        package: one file holding its layers and the files they name (USDZ); a format may have a row for its
            plain files and one for its packages, under one ``name``.
    """

    name: str
    label: str
    extensions: tuple[str, ...]
    module: str
    reads: bool = False
    writes: bool = False
    clips: bool = False
    target: bool = False
    robot: bool = False
    units: bool = False
    named: bool = False
    package: bool = False

    def load(self) -> ModuleType:
        """The format's module (imported on first use)."""
        return importlib.import_module(self.module)


FORMATS: list[Format] = [
    Format("usd", "USD", (".usd", ".usda", ".usdc"), "retarget.io.usd", reads=True, writes=True, clips=True,
           target=True, named=True),
    Format("usd", "USD", (".usdz",), "retarget.io.usd", reads=True, writes=True, clips=True, target=True,
           named=True, package=True),
    Format("bvh", "BVH", (".bvh",), "retarget.io.bvh", reads=True, clips=True, units=True),
    Format("mjcf", "robot model", (".xml", ".mjcf"), "retarget.io.mjcf", reads=True, target=True, robot=True),
    Format("urdf", "robot model", (".urdf",), "retarget.io.mjcf", reads=True, target=True, robot=True),
    Format("npz", "joint trajectory", (".npz",), "retarget.io.trajectory", writes=True, robot=True),
    Format("csv", "joint trajectory", (".csv",), "retarget.io.trajectory", writes=True, robot=True),
]  # fmt: skip
"""Every format retarget knows, in the order messages list them. One extension belongs to one row."""


def format_of(path: str | os.PathLike) -> Format | None:
    """The format of ``path`` by its extension (case-insensitive), ``None`` when no format has it."""
    suffix = Path(path).suffix.lower()
    return next((f for f in FORMATS if suffix in f.extensions), None)


def extensions(**wanted: bool) -> tuple[str, ...]:
    """The extensions of every format whose attributes equal ``wanted``: ``extensions(reads=True)``, the
    files retarget reads; ``extensions(name="usd")``, USD's; ``extensions(writes=True, robot=False)``, where an
    animation's result can go."""
    return tuple(e for f in FORMATS if all(getattr(f, k) == v for k, v in wanted.items()) for e in f.extensions)


def is_a(path: str | os.PathLike, **wanted: bool) -> bool:
    """Whether ``path``'s format has every attribute of ``wanted`` (``is_a(p, robot=True, reads=True)``: a
    robot model); ``False`` for an unknown extension."""
    f = format_of(path)
    return f is not None and all(getattr(f, k) == v for k, v in wanted.items())


def reader(path: str | os.PathLike) -> Format:
    """The format that reads ``path``, or an :class:`InputError` naming the file and every extension read (or,
    for a missing file, saying so first)."""
    f = format_of(path)
    if f is None or not f.reads:
        if not os.path.lexists(path):
            raise InputError(path, "no such file")
        known = extensions(reads=True)
        raise InputError(path, f"not a file retarget reads (expected one of {', '.join(known)})")
    return f
