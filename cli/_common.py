"""Helpers shared by the commands: reading any supported input, printing JSON."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

INPUT = click.Path(path_type=Path)
"""An input file; its existence and format are checked by the library, so a bad one exits 1 with one line."""


def echo_json(obj) -> None:
    click.echo(json.dumps(obj, indent=2, default=_default))


def _default(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o).__name__)


def is_terminal() -> bool:
    return sys.stderr.isatty()
