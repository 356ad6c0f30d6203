"""Reading and writing TOML values with the key path of every mistake: the one reader of config files.

:class:`Table` wraps one TOML table (a ``dict`` from :func:`loads_toml`) at its key path and offers typed getters
that raise :class:`~retarget.errors.ConfigError` naming the file, the exact key and what is allowed::

    robot.toml: effector[3].position_weight: -1 is out of range; allowed: at least 0 (a weight)
    rig.toml: constraints.LeftArm.cones[0].angle: is missing; a kusudama cone needs direction, angle

Sub-tables and arrays of tables get their own :class:`Table` with the longer key path; :meth:`Table.finish`
refuses keys that were not read. :func:`toml_value` and :func:`toml_key` write values and keys back as TOML text
that :func:`loads_toml` reads to the same values. :mod:`retarget.config` (the whole file) and
:mod:`retarget.constraints.tables` (one ``[constraints.JOINT]`` table) both read through this module.
"""

from __future__ import annotations

import difflib
import json
import math
import os
import re
import tomllib
from typing import Any

from retarget.errors import ConfigError

Vec3 = tuple[float, float, float]


def loads_toml(text: str, path: str | os.PathLike = "") -> dict:
    """Parse TOML text, turning a syntax error into a :class:`ConfigError` that names the line."""
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise ConfigError(path, "(file)", "invalid TOML: nested too deeply") from None
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\s*\(at (?:line (\d+), column (\d+)|end of document)\)$", msg)
        where = f"line {m.group(1)}, column {m.group(2)}" if m and m.group(1) else "end of file"
        reason = msg[: m.start()] if m else msg
        raise ConfigError(path, where, f"invalid TOML: {reason[:1].lower()}{reason[1:]}") from None


class Table:
    """One TOML table being validated: typed getters that name the key, and a check for unknown keys.

    Args:
        data: the table's contents (anything else is refused: ``expected a table [where]``).
        where: the table's key path, ``""`` at the top of the file (``"effector[3]"``, ``"constraints.LeftArm"``).
        path: the file, for messages.
    """

    def __init__(self, data: Any, where: str, path: str | os.PathLike) -> None:
        path = str(path)
        if not isinstance(data, dict):
            raise ConfigError(path, where or "(table)", f"expected a table [{where}], got {show(data)}")
        self.data, self.where, self.path = data, where, path

    def key(self, name: str) -> str:
        """The key path of ``name`` in this table: quoted when it is not a bare TOML key, except an array
        element's ``name[k]`` (from :meth:`number_value` and :meth:`vector`)."""
        name = name if re.fullmatch(r"[A-Za-z0-9_-]+\[\d+\]", name) else toml_key(name)
        return f"{self.where}.{name}" if self.where else name

    def fail(self, name: str, reason: str) -> ConfigError:
        """The error for key ``name`` of this table (``""``: the table itself)."""
        return ConfigError(self.path, self.key(name) if name else self.where, reason)

    def get(self, name: str, default: Any) -> Any:
        return self.data.get(name, default)

    def require(self, names: tuple[str, ...], what: str) -> None:
        """Refuse the table unless it has every key of ``names``; ``what`` says who needs them (``"a hinge"``)."""
        for name in names:
            if name not in self.data:
                raise self.fail(name, f"is missing; {what} needs {', '.join(names)}")

    def table(self, name: str) -> Table:
        """The sub-table ``[where.name]`` (empty when absent)."""
        value = self.data.get(name, {})
        if isinstance(value, list):
            raise ConfigError(self.path, self.key(name), f"expected one table [{self.key(name)}], "
                              f"not an array of tables [[{self.key(name)}]]")  # fmt: skip
        return Table(value, self.key(name), self.path)

    def array_of_tables(self, name: str, start: int = 1) -> list[Table]:
        """The tables of ``[[name]]`` (empty when absent), each at ``name[k]`` counting from ``start``."""
        value = self.data.get(name, [])
        if isinstance(value, dict):
            raise ConfigError(self.path, self.key(name), f"expected an array of tables [[{name}]], "
                              f"not a single table [{name}]")  # fmt: skip
        if not isinstance(value, list):
            raise ConfigError(self.path, self.key(name), f"expected [[{name}]] tables, got {show(value)}")
        return [Table(v, f"{self.key(name)}[{k}]", self.path) for k, v in enumerate(value, start=start)]

    def string(self, name: str, default: str | None, allow_empty: bool = False) -> str | None:
        if name not in self.data:
            return default
        value = self.data[name]
        if not isinstance(value, str) or not (value or allow_empty):
            raise self.fail(name, f"expected a non-empty string, got {show(value)}")
        return value

    def boolean(self, name: str, default: bool | None) -> bool | None:
        if name not in self.data:
            return default
        value = self.data[name]
        if not isinstance(value, bool):
            raise self.fail(name, f"expected true or false, got {show(value)}")
        return value

    def choice(self, name: str, default: str | None, allowed: tuple[str, ...]) -> str | None:
        value = self.data.get(name, default)
        if name in self.data and value not in allowed:
            raise self.fail(name, f"expected one of {alternatives(allowed)}, got {show(value)}")
        return value

    def integer(self, name: str, default: int | None, low: int, high: int) -> int | None:
        """Key ``name`` as an integer in ``[low, high]``, or ``default`` (which may be ``None``) when absent."""
        if name not in self.data:
            return default
        value = self.data[name]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(name, f"expected an integer {low} to {high}, got {show(value)}")
        if not low <= value <= high:
            raise self.fail(name, f"{value} is out of range; allowed: {low} to {high}")
        return value

    def number(self, name: str, default: float | None, low: float | None = None, high: float | None = None,
               what: str = "", low_open: bool = False) -> float | None:  # fmt: skip
        """Key ``name`` as a finite float in ``[low, high]`` (``(low, high]`` with ``low_open``; ``None``: no
        bound), or ``default`` when absent; ``what`` names the unit in messages (``"metres"``)."""
        if name not in self.data:
            return default
        return self.number_value(self.data[name], name, low, high, what, low_open)

    def number_value(self, value: Any, name: str, low: float | None = None, high: float | None = None,
                     what: str = "", low_open: bool = False) -> float:  # fmt: skip
        """``value`` (found at key ``name``, e.g. ``"twist[0]"``) checked as :meth:`number` checks a key."""
        if low is None:
            span = ""
        elif high is None or high >= 1e6:
            span = f" {'more than' if low_open else 'at least'} {low:g}"
        else:
            span = f" {'more than ' if low_open else ''}{low:g} to {high:g}"
        unit = f" ({what})" if what else ""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(name, f"expected a number{unit}{span}, got {show(value)}")
        if not math.isfinite(value):
            raise self.fail(name, f"expected a number{unit}{span}, got {show(value)}, which is not finite")
        below = low is not None and not (low < value if low_open else low <= value)
        if below or (high is not None and value > high):
            raise self.fail(name, f"{value:g} is out of range; allowed:{span}{unit}")
        return float(value)

    def vector(self, name: str, default: Vec3 | None, low: float = -1e6, high: float = 1e6,
               direction: bool = False) -> Vec3 | None:  # fmt: skip
        """Key ``name`` as three finite numbers ``[x, y, z]``, each in ``[low, high]``, or ``default`` when
        absent; a ``direction`` must not have zero length."""
        if name not in self.data:
            return default
        value = self.data[name]
        if not isinstance(value, list | tuple) or len(value) != 3:
            raise self.fail(name, f"expected three numbers [x, y, z], got {show(value)}")
        v = tuple(self.number_value(c, f"{name}[{i}]") for i, c in enumerate(value))
        if any(c < low or c > high for c in v):
            raise self.fail(name, f"{show(value)} is out of range; each number >= {low:g} and <= {high:g}")
        if direction and math.hypot(*v) < 1e-9:
            raise self.fail(name, f"has zero length {list(v)}; give a direction")
        return v  # type: ignore[return-value]

    def finish(self, allowed: list[str] | tuple[str, ...]) -> None:
        """Refuse any key not in ``allowed``, suggesting the closest allowed key."""
        for name in self.data:
            if name not in allowed:
                hint = difflib.get_close_matches(name, allowed, n=1, cutoff=0.6)
                where = f"in [{self.where}]" if self.where else "at the top level"
                raise self.fail(name, f"unknown key {where}; allowed: {', '.join(allowed)}"
                                + (f"; did you mean {hint[0]}?" if hint else ""))  # fmt: skip


def alternatives(allowed: tuple[str, ...]) -> str:
    """``"a | b | c"``: the allowed values of a key, for messages and comments."""
    return " | ".join(allowed)


def show(value: Any) -> str:
    """A value as messages quote it: its TOML kind and its text, cut at 40 characters (``an integer 3``)."""
    kind = {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "an array",
            dict: "a table"}.get(type(value), type(value).__name__)  # fmt: skip
    text = toml_value(value) if isinstance(value, bool | int | float | str | list | dict) else repr(value)
    return f"{kind} {text if len(text) <= 40 else text[:37] + '...'}"


def toml_key(key: str) -> str:
    """``key`` as a TOML key: bare when it can be, else a quoted string (``"pelvis/arm_r"``)."""
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def toml_value(value: Any) -> str:
    """``value`` (bool, number, string, list/tuple or dict of these) as TOML text; floats keep every digit."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):  # TOML forbids DEL (U+007F) raw in a string, unlike JSON
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")
