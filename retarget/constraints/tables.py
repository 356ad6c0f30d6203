"""Constraints from their config-file form, a ``[constraints.JOINT]`` table, checked with precise messages.

The tables (directions and axes in the Y-up world with the character at rest, angles in degrees)::

    {type = "hinge", axis = [1, 0, 0], min = 0, max = 150}
    {type = "cone", direction = [0, -1, 0], angle = 60, twist = [-30, 30]}      # twist optional
    {type = "kusudama", cones = [{direction = [0, -1, 0], angle = 60}, ...], twist = [-60, 60]}
    # cone and kusudama also take twist_axis = [x, y, z]: where twist is measured from (see Kusudama)
    {type = "twist-only", min = -90, max = 90}                                  # or type = "twist"

Each constraint writes itself back with its ``to_table()`` (:class:`~retarget.constraints.base.Constraint`), a
table this module reads to an equal constraint. The tables are read with :class:`retarget.toml_table.Table`, the
reader of the whole config file.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

from retarget.constraints.base import Constraint
from retarget.constraints.hinge import Hinge
from retarget.constraints.kusudama import Cone, Kusudama
from retarget.constraints.layout import MAX_CONES
from retarget.constraints.twist import Twist
from retarget.toml_table import Table, show

_KEYS = {
    "hinge": ("type", "axis", "min", "max"),
    "cone": ("type", "direction", "angle", "twist", "twist_axis"),
    "kusudama": ("type", "cones", "twist", "twist_axis"),
    "twist-only": ("type", "min", "max"),
}
_TYPES = {"hinge": "hinge", "cone": "cone", "kusudama": "kusudama", "twist-only": "twist-only",
          "twist": "twist-only"}  # fmt: skip


def constraint_from_table(table: Mapping, where: str = "", path: str | os.PathLike = "") -> Constraint:
    """The constraint a config table describes.

    Args:
        table: the table's contents, e.g. ``{"type": "hinge", "axis": [1, 0, 0], "min": 0, "max": 150}``.
        where: the table's key path for messages, e.g. ``"constraints.LeftForeArm"``.
        path: the config file, for messages.

    Raises:
        ConfigError: naming the file, the exact key (``constraints.LeftArm.cones[1].angle``) and what is wrong:
            an unknown type or key, a missing key, a non-number, a zero-length vector, an angle out of range,
            an empty or inverted range, cones that cannot be joined.
    """
    t = Table(dict(table) if isinstance(table, Mapping) else table, where, path)
    if "type" not in t.data:
        raise t.fail("type", f"is missing; expected one of {', '.join(_KEYS)}")
    kind = _TYPES.get(t.data["type"]) if isinstance(t.data["type"], str) else None
    if kind is None:
        raise t.fail("type", f"unknown constraint type {t.data['type']!r}; expected one of {', '.join(_KEYS)}")
    t.finish(_KEYS[kind])
    if kind == "hinge":
        t.require(("axis", "min", "max"), "a hinge constraint")
        lo, hi = _angle_range(t, t.data["min"], t.data["max"], "min", "max")
        return Hinge(t.vector("axis", None, direction=True), lo, hi)
    if kind == "twist-only":
        t.require(("min", "max"), "a twist-only constraint")
        return Twist(*_angle_range(t, t.data["min"], t.data["max"], "min", "max"))
    twist = _twist(t) if "twist" in t.data else None
    twist_axis = t.vector("twist_axis", None, direction=True)
    if kind == "cone":
        t.require(("direction", "angle"), "a cone constraint")
        cones = [_cone(t)]
    else:
        t.require(("cones",), "a kusudama constraint")
        items = t.data["cones"]
        if not isinstance(items, list | tuple):
            raise t.fail("cones", f"expected a list of {{direction, angle}} tables, got {show(items)}")
        if not 1 <= len(items) <= MAX_CONES:
            raise t.fail("cones", f"needs 1 to {MAX_CONES} cones, got {len(items)}")
        cones = []
        for c in t.array_of_tables("cones", start=0):
            c.finish(("direction", "angle"))
            c.require(("direction", "angle"), "a kusudama cone")
            cones.append(_cone(c))
    try:
        return Kusudama(tuple(cones), twist, twist_axis)
    except ValueError as err:
        raise t.fail("cones", str(err)) from None


def _angle_range(t: Table, lo: object, hi: object, name_lo: str, name_hi: str) -> tuple[float, float]:
    """``(lo, hi)`` degrees, found at keys ``name_lo`` and ``name_hi``: within -180..180 and not empty."""
    a, b = t.number_value(lo, name_lo), t.number_value(hi, name_hi)
    for v, name in ((a, name_lo), (b, name_hi)):
        if not -180.0 <= v <= 180.0:
            raise t.fail(name, f"{v:g} degrees is outside the allowed -180..180")
    if a > b:
        raise t.fail(name_lo, f"range is inverted: {name_lo} = {a:g} is above {name_hi} = {b:g}")
    if a == b:
        raise t.fail(name_lo, f"range is empty: {name_lo} and {name_hi} are both {a:g}")
    return a, b


def _twist(t: Table) -> tuple[float, float]:
    value = t.data["twist"]
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise t.fail("twist", f"expected [min, max] in degrees, got {show(value)}")
    return _angle_range(t, value[0], value[1], "twist[0]", "twist[1]")


def _cone(t: Table) -> Cone:
    """The cone of keys ``direction`` and ``angle`` of ``t`` (a lone cone's table or one of ``cones``)."""
    angle = t.number_value(t.data["angle"], "angle")
    if not 0.0 < angle <= 180.0:
        raise t.fail("angle", f"{angle:g} degrees is outside the allowed range (0, 180]")
    return Cone(t.vector("direction", None, direction=True), angle)
