"""Shared fixtures: small skeletons and clips written as real USD files."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from retarget.animation import Animation
from retarget.rotations import quat_from_axis_angle, quat_normalize
from retarget.skeleton import Z_UP_TO_Y_UP, Skeleton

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
