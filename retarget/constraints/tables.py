"""Constraints from their config-file form, a ``[constraints.JOINT]`` table, checked with precise messages.

The tables (directions and axes in the Y-up world with the character at rest, angles in degrees)::

    {type = "hinge", axis = [1, 0, 0], min = 0, max = 150}
    {type = "cone", direction = [0, -1, 0], angle = 60, twist = [-30, 30]}      # twist optional
    {type = "kusudama", cones = [{direction = [0, -1, 0], angle = 60}, ...], twist = [-60, 60]}
    # cone and kusudama also take twist_axis = [x, y, z]: where twist is measured from (see Kusudama)
    {type = "twist-only", min = -90, max = 90}                                  # or type = "twist"
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from retarget.constraints.base import Constraint
from retarget.constraints.hinge import Hinge
from retarget.constraints.kusudama import Cone, Kusudama
from retarget.constraints.layout import MAX_CONES
from retarget.constraints.twist import Twist
from retarget.errors import ConfigError

_KEYS = {
    "hinge": ("type", "axis", "min", "max"),
    "cone": ("type", "direction", "angle", "twist", "twist_axis"),
    "kusudama": ("type", "cones", "twist", "twist_axis"),
    "twist-only": ("type", "min", "max"),
}
_TYPES = {"hinge": "hinge", "cone": "cone", "kusudama": "kusudama", "twist-only": "twist-only",
          "twist": "twist-only"}  # fmt: skip


class _Reader:
    def __init__(self, path: str, where: str) -> None:
        self.path = path
        self.where = where

    def key(self, name: str) -> str:
        return f"{self.where}.{name}" if self.where else name

    def fail(self, name: str, reason: str) -> ConfigError:
        return ConfigError(self.path, self.key(name), reason)

    def number(self, value: object, name: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(name, f"expected a number, got {value!r}")
        if not math.isfinite(value):
            raise self.fail(name, f"expected a finite number, got {value!r}")
        return float(value)

    def vector(self, value: object, name: str) -> tuple[float, float, float]:
        if isinstance(value, str) or not isinstance(value, Sequence) or len(value) != 3:
            raise self.fail(name, f"expected 3 numbers [x, y, z], got {value!r}")
        v = tuple(self.number(c, f"{name}[{i}]") for i, c in enumerate(value))
        if math.hypot(*v) < 1e-9:
            raise self.fail(name, f"has zero length {list(v)}; give a direction")
        return v  # type: ignore[return-value]

    def angle_range(self, lo: object, hi: object, name_lo: str, name_hi: str) -> tuple[float, float]:
        a, b = self.number(lo, name_lo), self.number(hi, name_hi)
        for v, name in ((a, name_lo), (b, name_hi)):
            if not -180.0 <= v <= 180.0:
                raise self.fail(name, f"{v:g} degrees is outside the allowed -180..180")
        if a > b:
            raise self.fail(name_lo, f"range is inverted: {name_lo} = {a:g} is above {name_hi} = {b:g}")
        if a == b:
            raise self.fail(name_lo, f"range is empty: {name_lo} and {name_hi} are both {a:g}")
        return a, b

    def twist(self, value: object) -> tuple[float, float]:
        if isinstance(value, str) or not isinstance(value, Sequence) or len(value) != 2:
            raise self.fail("twist", f"expected [min, max] in degrees, got {value!r}")
        return self.angle_range(value[0], value[1], "twist[0]", "twist[1]")

    def cone(self, table: object, name: str) -> Cone:
        """A cone from ``table``; ``name`` is its key prefix (``"cones[1]"``, or ``""`` for a lone cone)."""
        if not isinstance(table, Mapping):
            raise self.fail(name, f"expected a table {{direction = [x, y, z], angle = degrees}}, got {table!r}")
        self.only(table, ("direction", "angle"), name)
        sub = {key: f"{name}.{key}" if name else key for key in ("direction", "angle")}
        for key in ("direction", "angle"):
            if key not in table:
                raise self.fail(sub[key], "is missing")
        angle = self.number(table["angle"], sub["angle"])
        if not 0.0 < angle <= 180.0:
            raise self.fail(sub["angle"], f"{angle:g} degrees is outside the allowed range (0, 180]")
        return Cone(self.vector(table["direction"], sub["direction"]), angle)

    def only(self, table: Mapping, allowed: Sequence[str], prefix: str = "") -> None:
        for key in table:
            if key not in allowed:
                raise self.fail(f"{prefix}.{key}" if prefix else str(key),
                                f"unknown key; allowed keys are {', '.join(allowed)}")  # fmt: skip

    def required(self, table: Mapping, keys: Sequence[str], kind: str) -> None:
        for key in keys:
            if key not in table:
                raise self.fail(key, f"is missing; a {kind} constraint needs {', '.join(keys)}")


def constraint_from_table(table: Mapping, where: str = "", path: str = "") -> Constraint:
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
    r = _Reader(path, where)
    if not isinstance(table, Mapping):
        raise ConfigError(path, where or "constraint", f"expected a table, got {table!r}")
    if "type" not in table:
        raise r.fail("type", f"is missing; expected one of {', '.join(_KEYS)}")
    kind = _TYPES.get(table["type"]) if isinstance(table["type"], str) else None
    if kind is None:
        raise r.fail("type", f"unknown constraint type {table['type']!r}; expected one of {', '.join(_KEYS)}")
    r.only(table, _KEYS[kind])
    if kind == "hinge":
        r.required(table, ("axis", "min", "max"), kind)
        lo, hi = r.angle_range(table["min"], table["max"], "min", "max")
        return Hinge(r.vector(table["axis"], "axis"), lo, hi)
    if kind == "twist-only":
        r.required(table, ("min", "max"), kind)
        return Twist(*r.angle_range(table["min"], table["max"], "min", "max"))
    twist = r.twist(table["twist"]) if "twist" in table else None
    twist_axis = r.vector(table["twist_axis"], "twist_axis") if "twist_axis" in table else None
    if kind == "cone":
        r.required(table, ("direction", "angle"), kind)
        cones = [r.cone({key: table[key] for key in ("direction", "angle")}, "")]
    else:
        r.required(table, ("cones",), kind)
        items = table["cones"]
        if isinstance(items, str | Mapping) or not isinstance(items, Sequence):
            raise r.fail("cones", f"expected a list of {{direction, angle}} tables, got {items!r}")
        if not 1 <= len(items) <= MAX_CONES:
            raise r.fail("cones", f"needs 1 to {MAX_CONES} cones, got {len(items)}")
        cones = [r.cone(c, f"cones[{i}]") for i, c in enumerate(items)]
    try:
        return Kusudama(tuple(cones), twist, twist_axis)
    except ValueError as err:
        raise r.fail("cones", str(err)) from None
