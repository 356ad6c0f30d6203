"""Print pip constraints pinning every direct dependency (and those of the given extras) to its lower bound.

Usage: ``python .ci/lowest_constraints.py pyproject.toml test,dask > lowest.txt``. A dependency without a
``>=`` lower bound is an error: every runtime dependency must name the lowest version it is tested with.
"""

from __future__ import annotations

import re
import sys
import tomllib


def lowest_pins(pyproject: dict, extras: list[str]) -> list[str]:
    project = pyproject["project"]
    requirements = list(project["dependencies"])
    for extra in extras:
        requirements += project.get("optional-dependencies", {}).get(extra, [])
    pins = {}
    for req in requirements:
        name = re.match(r"[A-Za-z0-9_.-]+", req).group(0).lower()
        low = re.search(r">=\s*([0-9][^,;\s]*)", req)
        if low is None:
            raise SystemExit(f"{req!r} has no lower bound (>=)")
        pins[name] = low.group(1)
    return [f"{name}=={version}" for name, version in sorted(pins.items())]


def main() -> None:
    with open(sys.argv[1], "rb") as f:
        pyproject = tomllib.load(f)
    extras = [e for e in (sys.argv[2] if len(sys.argv) > 2 else "").split(",") if e]
    print("\n".join(lowest_pins(pyproject, extras)))


if __name__ == "__main__":
    main()
