"""No traceback reaches a user: a bug is one line naming the command, the input and what failed, exit code 70;
``--debug`` or ``RETARGET_DEBUG=1`` shows the traceback. The error family of retarget/errors.py."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from hostile_files import bvh_text

from retarget import errors
from retarget.io import bvh
from retarget_cli.main import cli

ROOT = Path(__file__).resolve().parents[1]
# an internal failure, planted in our own reader from a subprocess that then runs the real entry point
BROKEN = (
    "import retarget.io.bvh as b\n"
    "def broken(*a, **k):\n"
    "    raise RuntimeError('planted failure')\n"
    "b._read_motion = broken\n"
    "import sys\n"
    "from retarget_cli.main import main\n"
    "sys.argv = ['retarget', *sys.argv[1:]]\n"
    "main()\n"
)


@pytest.fixture
def clip(tmp_path):
    p = tmp_path / "clip.bvh"
    p.write_text(bvh_text())
    return p


def _broken_cli(*args, debug_env=False):
    env = {**os.environ, "CI": "1"}
    env.pop("RETARGET_DEBUG", None)
    if debug_env:
        env["RETARGET_DEBUG"] = "1"
    return subprocess.run([sys.executable, "-c", BROKEN, *map(str, args)], capture_output=True, text=True, env=env,
                          cwd=ROOT)  # fmt: skip


def test_internal_error_is_one_line_exit_70(clip):
    proc = _broken_cli("inspect", clip)
    assert proc.returncode == 70, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    line = lines[0]
    assert "Traceback" not in proc.stderr
    assert line.startswith("retarget inspect: internal error")
    assert str(clip) in line and "RuntimeError: planted failure" in line
    assert "retarget/io/bvh.py" in line  # where it failed
    assert "--debug" in line and "RETARGET_DEBUG=1" in line


@pytest.mark.parametrize("how", ["option", "environment"])
def test_debug_shows_the_traceback(clip, how):
    args = ["--debug", "inspect", clip] if how == "option" else ["inspect", clip]
    proc = _broken_cli(*args, debug_env=how == "environment")
    assert proc.returncode == 70
    assert "Traceback (most recent call last)" in proc.stderr and "def broken" not in proc.stderr
    assert "RuntimeError: planted failure" in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("retarget inspect: internal error")


def test_internal_error_through_click(clip, monkeypatch):
    monkeypatch.delenv("RETARGET_DEBUG", raising=False)

    def broken(*a, **k):
        raise ZeroDivisionError("planted")

    monkeypatch.setattr(bvh, "_read_motion", broken)
    result = CliRunner().invoke(cli, ["convert", str(clip), str(clip.with_suffix(".usda"))])
    assert result.exit_code == 70
    assert "internal error" in result.stderr and "ZeroDivisionError: planted" in result.stderr
    assert "Traceback" not in result.stderr
    assert not clip.with_suffix(".usda").exists()


def test_bad_input_is_exit_1_not_70(tmp_path):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT\n")
    result = CliRunner().invoke(cli, ["inspect", str(bad)])
    assert result.exit_code == 1 and str(bad) in result.stderr and "internal" not in result.stderr


def test_error_family():
    assert issubclass(errors.InputError, errors.RetargetError)
    assert errors.InputFileError is errors.InputError
    assert issubclass(errors.SkeletonError, errors.InputError)
    assert issubclass(errors.SolverError, errors.RetargetError) and issubclass(errors.SolverError, ValueError)
    assert str(errors.InputError("a.bvh", "broken")) == "a.bvh: broken"
    named = errors.SkeletonError("no joints").in_file("x.usda")
    assert isinstance(named, errors.SkeletonError) and str(named) == "x.usda: no joints"
    from retarget.solver import SolverSettings

    with pytest.raises(errors.SolverError):
        SolverSettings(dampening=-1)


def test_a_joint_limit_that_cannot_be_built_is_a_retarget_error():
    """Limits built in code raise the family's ConstraintError (still a ValueError, as Python code expects)."""
    from retarget.constraints import Hinge
    from retarget.constraints.kusudama import Cone, Kusudama

    for build, words in (
        (lambda: Hinge((1, 0, 0), 90, 10), "inverted"),
        (lambda: Hinge((1, 0, 0), 0, 200), "outside -180..180"),
        (lambda: Kusudama([Cone((0, 1, 0), 200.0)]), "outside 0..180"),
    ):
        with pytest.raises(errors.ConstraintError, match=words) as info:
            build()
        assert isinstance(info.value, errors.RetargetError) and isinstance(info.value, ValueError)
