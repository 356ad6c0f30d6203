"""The frames constraints are written in: the library's Y-up world with the skeleton at rest, and each joint's
rest frame, where they are packed.

A user gives directions and axes as they look in a viewer with the character in its rest pose. Packing turns
them into the joint's own rest frame with the rest world rotation ``W0``, so a limit means the same thing
whatever bone-axis convention the rig uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retarget.rotations import matrix_to_quat, quat_conjugate, quat_rotate
from retarget.skeleton import Skeleton

_TINY = 1e-9


@dataclass(frozen=True)
class JointFrame:
    """One joint at rest.

    Attributes:
        rest_rotation: ``(4,)`` ``R0``, the rest local rotation (xyzw, relative to the parent).
        world_rotation: ``(4,)`` ``W0``, the rest rotation in the world.
        bone_axis: ``(3,)`` unit bone direction in the joint's local frame.
        bone_direction: ``(3,)`` the same direction in the world at rest.
    """

    rest_rotation: np.ndarray
    world_rotation: np.ndarray
    bone_axis: np.ndarray
    bone_direction: np.ndarray

    def to_rest(self, world_vector) -> np.ndarray:
        """A world direction (at rest) in the joint's rest frame, unit length."""
        v = np.asarray(world_vector, dtype=np.float64)
        v = quat_rotate(quat_conjugate(self.world_rotation), v)
        return v / np.linalg.norm(v)


def bone_directions(skeleton: Skeleton) -> np.ndarray:
    """``(J, 3)`` unit world direction of each bone at rest.

    A joint's bone points towards its children: the mean of the unit directions to each child, where a child
    at the same place as the joint (a zero-length joint, common in BVH) lends its own bone direction. A leaf,
    or a joint whose children cancel out, takes its parent's bone direction; a lone root points up.
    """
    pos = skeleton.rest_positions()
    n = skeleton.num_joints
    out = np.zeros((n, 3))
    known = np.zeros(n, dtype=bool)
    for j in range(n - 1, -1, -1):
        total = np.zeros(3)
        for c in skeleton.children[j]:
            off = pos[c] - pos[j]
            length = np.linalg.norm(off)
            if length > _TINY:
                total += off / length
            elif known[c]:
                total += out[c]
        length = np.linalg.norm(total)
        if length > _TINY:
            out[j] = total / length
            known[j] = True
    for j in range(n):
        if known[j]:
            continue
        p = skeleton.parents[j]
        if p >= 0 and known[p]:
            out[j] = out[p]
        else:
            off = pos[j] - pos[p] if p >= 0 else np.zeros(3)
            length = np.linalg.norm(off)
            out[j] = off / length if length > _TINY else np.array([0.0, 1.0, 0.0])
        known[j] = True
    return out


def rest_world_rotations(skeleton: Skeleton) -> np.ndarray:
    """``(J, 4)`` rest rotation of each joint in the world (xyzw)."""
    return matrix_to_quat(skeleton.rest_transforms("world")[:, :3, :3])


def joint_frames(skeleton: Skeleton) -> list[JointFrame]:
    """The rest frame of every joint."""
    world = rest_world_rotations(skeleton)
    dirs = bone_directions(skeleton)
    local = quat_rotate(quat_conjugate(world), dirs)
    local /= np.linalg.norm(local, axis=-1, keepdims=True)
    return [JointFrame(skeleton.rest_rotations[j].copy(), world[j], local[j], dirs[j])
            for j in range(skeleton.num_joints)]  # fmt: skip
