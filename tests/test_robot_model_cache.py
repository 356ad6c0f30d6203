"""MuJoCo's compiled robot models kept on disk (retarget.robot_model_cache): saved once, loaded again, a new key
for an edited file, off with RETARGET_NO_MODEL_CACHE=1, never a failure, the folder bounded."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from conftest import ROOT  # noqa: E402

from retarget import robot_model_cache  # noqa: E402
from retarget.io.mjcf import _compiled, compile_model  # noqa: E402

G1 = ROOT.parent / "shared" / "data" / "robots" / "unitree_g1" / "g1.xml"

MODEL = """<mujoco model="arm">
  <compiler meshdir="parts"/>
  <asset><mesh name="link" file="link.obj"/></asset>
  <worldbody>
    <body name="base">
      <freejoint/>
      <geom type="box" size="0.1 0.1 0.1"/>
      <body name="upper" pos="0 0 0.2">
        <joint name="shoulder" type="hinge" axis="0 1 0" range="-1 1"/>
        <geom type="mesh" mesh="link"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _cube(size: float) -> str:
    verts = [(x, y, z) for x in (-size, size) for y in (-size, size) for z in (-size, size)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    lines = [f"v {x} {y} {z}" for x, y, z in verts] + ["f " + " ".join(map(str, f)) for f in faces]
    return "\n".join(lines) + "\n"


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """The cache on, in a temporary folder; the in-memory models forgotten before and after."""
    folder = tmp_path / "cache"
    monkeypatch.delenv(robot_model_cache.DISABLE_VARIABLE, raising=False)
    monkeypatch.setenv(robot_model_cache.FOLDER_VARIABLE, str(folder))
    _compiled.cache_clear()
    yield folder
    _compiled.cache_clear()


def _robot(tmp_path, size: float = 0.05):
    (tmp_path / "parts").mkdir(exist_ok=True)
    (tmp_path / "parts" / "link.obj").write_text(_cube(size))
    path = tmp_path / "arm.xml"
    path.write_text(MODEL)
    return path


def _saved(folder):
    return sorted(folder.glob("*.mjb")) if folder.exists() else []


def test_a_compiled_model_is_saved_and_loaded_again(tmp_path, cache):
    path = _robot(tmp_path)
    first = compile_model(path)
    (saved,) = _saved(cache)
    os.utime(saved, (1.0, 1.0))  # long unused
    _compiled.cache_clear()
    again = compile_model(path)
    assert saved.stat().st_mtime > 1.0  # loaded from the file (a load marks it used)
    assert _saved(cache) == [saved]
    for name in ("geom_aabb", "geom_rbound", "mesh_vert", "body_pos", "jnt_range", "jnt_axis"):
        assert np.array_equal(getattr(first, name), getattr(again, name)), name
    data = mujoco.MjData(again)
    data.qpos[7] = 0.5
    mujoco.mj_kinematics(again, data)
    assert np.allclose(data.xpos[2], [0.0, 0.0, 0.2])


def test_an_edited_mesh_is_another_key_never_a_stale_model(tmp_path, cache):
    path = _robot(tmp_path, 0.05)
    small = compile_model(path)
    _compiled.cache_clear()
    (tmp_path / "parts" / "link.obj").write_text(_cube(0.08))  # the model file itself untouched
    mujoco.mj_clearCache(mujoco.mj_getCache())  # MuJoCo's own in-process cache of meshes, as in a new process
    big = compile_model(path)
    assert len(_saved(cache)) == 2
    assert np.abs(big.mesh_vert).max() > np.abs(small.mesh_vert).max() * 1.5


def test_off_with_the_variable(tmp_path, cache, monkeypatch):
    monkeypatch.setenv(robot_model_cache.DISABLE_VARIABLE, "1")
    compile_model(_robot(tmp_path))
    assert _saved(cache) == []


def test_a_truncated_file_is_compiled_again(tmp_path, cache, monkeypatch):
    """A file cut short is removed unread and the model compiled and saved again; MuJoCo, never asked to read
    it, writes no MUJOCO_LOG.TXT into the current folder."""
    monkeypatch.chdir(tmp_path)
    path = _robot(tmp_path)
    compile_model(path)
    (saved,) = _saved(cache)
    saved.write_bytes(saved.read_bytes()[:100])
    _compiled.cache_clear()
    model = compile_model(path)
    assert model.nbody == 3
    assert saved.stat().st_size > 100  # saved whole again
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_a_model_with_a_missing_mesh_is_never_saved(tmp_path, cache):
    path = _robot(tmp_path)
    (tmp_path / "parts" / "link.obj").unlink()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = compile_model(path)
    assert model.nbody == 3 and any("not found" in str(w.message) for w in caught)
    assert _saved(cache) == []


def test_the_folder_stays_under_its_bound(tmp_path, cache, monkeypatch):
    (tmp_path / "a").mkdir()
    compile_model(_robot(tmp_path / "a"))
    (first,) = _saved(cache)
    monkeypatch.setattr(robot_model_cache, "MAX_BYTES", first.stat().st_size + 1)
    os.utime(first, (1.0, 1.0))
    (tmp_path / "b").mkdir()
    compile_model(_robot(tmp_path / "b", 0.07))
    (kept,) = _saved(cache)
    assert kept != first  # the least recently used went


@pytest.mark.skipif(not G1.exists(), reason="no ../shared/data (Unitree G1)")
def test_g1_from_the_cache_is_the_model_compiled_from_its_files(cache):
    compiled = compile_model(G1)
    (saved,) = _saved(cache)
    _compiled.cache_clear()
    loaded = compile_model(G1)
    for name in dir(compiled):
        value = getattr(compiled, name)
        if isinstance(value, np.ndarray) and name.startswith(("geom_", "body_", "jnt_", "mesh_", "qpos0")):
            assert np.array_equal(value, getattr(loaded, name)), name
    assert saved.stat().st_size > 1e6


def test_a_killed_writers_partial_file_is_removed(tmp_path, cache):
    path = _robot(tmp_path)
    compile_model(path)
    (saved,) = _saved(cache)
    saved.unlink()
    dead = cache / f".{saved.stem}.partial-999999999.mjb"  # no process has that id
    dead.write_bytes(b"half a model")
    _compiled.cache_clear()
    compile_model(path)
    assert not dead.exists() and _saved(cache) == [saved]


def test_a_run_with_the_model_from_the_cache_writes_the_same_trajectory(tmp_path, test_robot, cache, monkeypatch):
    from click.testing import CliRunner
    from conftest import SAMPLE_DATA

    from retarget_cli.main import cli

    source = SAMPLE_DATA / "source_walk.usda"
    monkeypatch.setenv(robot_model_cache.DISABLE_VARIABLE, "1")
    plain = CliRunner().invoke(cli, ["run", str(source), str(test_robot), "-o", str(tmp_path / "a.npz"), "-q"])
    assert plain.exit_code == 0, plain.output
    assert _saved(cache) == []
    monkeypatch.delenv(robot_model_cache.DISABLE_VARIABLE)
    for name in ("b.npz", "c.npz"):  # compiled and saved, then loaded from the saved file
        _compiled.cache_clear()
        result = CliRunner().invoke(cli, ["run", str(source), str(test_robot), "-o", str(tmp_path / name), "-q"])
        assert result.exit_code == 0, result.output
        assert len(_saved(cache)) == 1
    expected = np.load(tmp_path / "a.npz")["qpos"]
    for name in ("b.npz", "c.npz"):
        np.testing.assert_array_equal(np.load(tmp_path / name)["qpos"], expected)
