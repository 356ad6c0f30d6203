"""Shared fixtures: small skeletons and clips written as real USD files."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

from retarget.animation import Animation
from retarget.rotations import quat_from_axis_angle, quat_normalize
from retarget.skeleton import Z_UP_TO_Y_UP, Skeleton

# CI replays the same examples every run (a landing never hangs on a lucky draw); developers' runs draw new ones,
# which is where new faults are found: ``RETARGET_FUZZ_EXAMPLES=20000 pytest tests/test_fuzz.py`` for a long hunt.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

# the tests never fill the user's cache of compiled robot models (tests/test_robot_model_cache.py turns it on in
# a temporary folder)
os.environ.setdefault("RETARGET_NO_MODEL_CACHE", "1")

ROOT = Path(__file__).resolve().parents[1]
CMU_BVH = ROOT.parent / "shared" / "data" / "cmu_01_01.bvh"
SAMPLE_DATA = ROOT / "sample_data"


def small_skeleton(up_axis: str = "Y", mpu: float = 1.0) -> Skeleton:
    """A 7-joint humanoid-ish tree with non-identity rest rotations."""
    names = ["Hips", "Spine", "Head", "LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg"]
    parents = [-1, 0, 1, 0, 3, 0, 5]
    offsets = np.array(
        [[0, 1.0, 0], [0, 0.3, 0], [0, 0.4, 0], [0.1, -0.05, 0], [0, -0.45, 0], [-0.1, -0.05, 0], [0, -0.45, 0]]
    )
    rng = np.random.default_rng(7)
    rots = quat_normalize(np.array([0, 0, 0, 1.0]) + 0.2 * rng.normal(size=(7, 4)))
    skel = Skeleton.from_offsets(names, parents, offsets, rots)
    to_world = Z_UP_TO_Y_UP if up_axis == "Z" else np.eye(4)
    return Skeleton(skel.joint_paths, skel.parents, skel.rest_translations, skel.rest_rotations, to_world, mpu, up_axis)


def wavy_animation(skeleton: Skeleton, frames: int = 12, fps: float = 30.0) -> Animation:
    """Every joint turning back and forth about its own axis, the root also moving."""
    j = skeleton.num_joints
    t = np.arange(frames) / fps
    axes = np.random.default_rng(3).normal(size=(j, 3))
    angles = 0.5 * np.sin(2 * np.pi * t[:, None] + np.arange(j)[None, :])
    from retarget.rotations import quat_multiply

    rots = quat_multiply(skeleton.rest_rotations[None], quat_from_axis_angle(axes[None], angles))
    trans = np.broadcast_to(skeleton.rest_translations, (frames, j, 3)).copy()
    trans[:, 0, 0] += 0.5 * t
    return Animation(skeleton, trans, rots, np.arange(frames, dtype=float), fps)


@pytest.fixture
def cmu_bvh() -> Path:
    if not CMU_BVH.exists():
        pytest.skip(f"{CMU_BVH} is not beside the project")
    return CMU_BVH


@pytest.fixture
def tiny_disk(tmp_path):
    """A 96 KiB tmpfs: too small for a retargeted clip (needs root and mount permission)."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    yield mnt
    subprocess.run(["umount", str(mnt)], capture_output=True)


G1_XML = ROOT.parent / "shared" / "data" / "robots" / "unitree_g1" / "g1.xml"

TEST_ROBOT_XML = """<mujoco model="testbot">
  <compiler angle="degree"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="base" pos="0 0 0.93">
      <freejoint name="root"/>
      <geom type="box" size="0.07 0.12 0.06"/>
      {legs}
      <body name="waist_a" pos="0 0 0.08">
        <joint name="w_twist" axis="0 0 1" range="-40 40"/>
        <geom type="sphere" size="0.05"/>
        <body name="upper" pos="0 0 0.12">
          <joint name="w_bend" axis="0 1 0" range="-20 60"/>
          <joint name="w_lean" axis="1 0 0" range="-25 25" pos="0 0 -0.02"/>
          <geom type="box" pos="0 0 0.15" size="0.06 0.13 0.15"/>
          <body name="cam" pos="0.02 0 0.42"><geom type="sphere" size="0.08"/></body>
          {arms}
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
_LEG = """<body name="{s}_hip_1" pos="0 {y} -0.06">
        <joint name="{s}_hip_x" axis="1 0 0" range="{rx}"/>
        <joint name="{s}_hip_y" axis="0 1 0" range="-120 45"/>
        <joint name="{s}_hip_z" axis="0 0 1" range="-45 45" pos="0 0 -0.01"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.36" size="0.04"/>
        <body name="{s}_hip_2" pos="0 0 -0.4">
          <joint name="{s}_j4" axis="0 1 0" range="0 150"/>
          <geom type="capsule" fromto="0 0 -0.02 0 0 -0.36" size="0.035"/>
          <body name="{s}_hip_3" pos="0 0 -0.4">
            <joint name="{s}_j5" axis="0 1 0" range="-45 30"/>
            <joint name="{s}_j6" axis="1 0 0" range="-20 20"/>
            <geom name="{s}_sole" type="box" pos="0.04 0 -0.04" size="0.1 0.04 0.02"/>
          </body>
        </body>
      </body>"""
_ARM = """<body name="{s}_arm_1" pos="0 {y} 0.26">
            <joint name="{s}_shoulder" type="ball" range="0 120"/>
            <geom type="capsule" fromto="0 0 0 0 {dy} -0.26" size="0.03"/>
            <body name="{s}_arm_2" pos="0 {dy} -0.28">
              <joint name="{s}_j7" axis="0 1 0" range="-10 140" pos="0 0 0.01"/>
              <geom type="capsule" fromto="0 0 0 0 {dy} -0.24" size="0.025"/>
              <body name="{s}_arm_3" pos="0 {dy} -0.26"><geom type="sphere" size="0.04"/></body>
            </body>
          </body>"""


def test_robot_xml() -> str:
    """MJCF text of a small humanoid robot unlike G1: other names (``base``, ``l_hip_1`` ...), three hinges in
    one hip body (one of them off the body's origin), two in the ankle and the chest, ball-jointed shoulders,
    welded hands and head, arms hanging in an A-pose; Z up, facing +X, soles on the floor at z = 0."""
    legs = "\n      ".join(_LEG.format(s=s, y=y, rx=rx) for s, y, rx in (("l", 0.09, "-30 90"), ("r", -0.09, "-90 30")))
    arms = "\n          ".join(_ARM.format(s=s, y=y, dy=dy) for s, y, dy in (("l", 0.17, 0.06), ("r", -0.17, -0.06)))
    return TEST_ROBOT_XML.format(legs=legs, arms=arms)


@pytest.fixture
def test_robot(tmp_path) -> Path:
    """The robot of :func:`test_robot_xml`, written as an MJCF file."""
    path = tmp_path / "testbot.xml"
    path.write_text(test_robot_xml())
    return path


@pytest.fixture
def g1_xml() -> Path:
    if not G1_XML.exists():
        pytest.skip(f"{G1_XML} is not beside the project")
    return G1_XML
