"""The packages the project installs: every package folder in the source tree, the command under its own name."""

from __future__ import annotations

import importlib
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _config() -> dict:
    with open(ROOT / "pyproject.toml", "rb") as f:
        return tomllib.load(f)["tool"]["setuptools"]


def test_every_package_folder_is_installed():
    """A new subpackage missing from pyproject's list would be absent from a wheel (and from a user's install)."""
    folders = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "retarget").rglob("__init__.py")}
    listed = set(_config()["packages"])
    assert folders <= listed, f"packages missing from pyproject.toml: {sorted(folders - listed)}"
    assert {p for p in listed if p.startswith("retarget.") or p == "retarget"} == folders


def test_the_command_installs_as_retarget_cli_not_cli():
    config = _config()
    assert config["package-dir"] == {"retarget_cli": "cli"}
    module = importlib.import_module("retarget_cli.main")
    assert Path(module.__file__).resolve().parent == ROOT / "cli"
    assert all("retarget_cli." in name for name, _ in module.COMMANDS.values())
    for name, _ in module.COMMANDS.values():
        assert importlib.import_module(name).command is not None


def test_the_package_lists_its_lazy_names_before_importing_them():
    """``dir(retarget)`` and ``__all__`` name every public entry point, and ``import retarget`` stays light: each
    lazy name imports its module only when used."""
    code = (
        "import sys, retarget; names = dir(retarget); "
        "print(all(n in names for n in retarget.__all__), 'numpy' in sys.modules, "
        "all(getattr(retarget, n) is not None for n in retarget.__all__))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["True", "False", "True"]
