"""Twist joints: spreading a limb's twist over the helper joints a game character carries for skinning.

Characters built for games add *twist joints* along the forearm and the upper arm (Unreal's
``lowerarm_twist_01_l``, Blender's ``forearm.roll``): leaves beside the limb's own chain, weighted in the skin so
that a turning wrist twists the forearm progressively instead of pinching it at the wrist (the "candy wrapper").
Nothing in the source drives them and no effector pulls them, so the solver leaves them at rest.

Here each twist joint ``T`` under a limb joint ``P`` takes the fraction ``f`` of the twist of ``P``'s driving child
``C`` (the hand, for a forearm twist joint) about the bone ``P -> C``, where ``f`` is how far along that bone ``T``
sits at rest (a joint half way down the forearm turns half as much as the wrist).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retarget.humanoid import is_twist_joint
from retarget.rotations import quat_conjugate, quat_from_axis_angle, quat_multiply, quat_rotate, swing_twist
from retarget.skeleton import Skeleton


@dataclass(frozen=True)
class TwistJoint:
    """One twist joint: ``joint`` follows ``fraction`` of ``driver``'s twist about ``axis`` (unit, in the
    parent's local frame)."""

    joint: int
    parent: int
    driver: int
    fraction: float
    axis: tuple[float, float, float]


ON_BONE_DEGREES = 5.0
"""A leaf joint whose rest offset is within this angle of its parent's bone (towards the driven child), strictly
between its ends, is a twist joint whatever its name (glTF-style ``arm_joint_L_7``)."""


def find_twist_joints(skeleton: Skeleton, driven: set[int]) -> list[TwistJoint]:
    """Twist joints of ``skeleton``: not among ``driven`` (the joints effectors pull), with no driven joint below
    them, under a parent that has a driven child to take the twist from, and either named like one
    (:func:`retarget.humanoid.is_twist_joint`) or, by structure, a leaf lying on the bone from that parent to
    its driven child (:data:`ON_BONE_DEGREES`), so a renamed rig finds the same ones."""
    out = []
    cos_on = np.cos(np.radians(ON_BONE_DEGREES))
    for j, name in enumerate(skeleton.names):
        p = int(skeleton.parents[j])
        if p < 0 or j in driven or driven & skeleton.descendants[j]:
            continue
        drivers = [c for c in skeleton.children[p] if c != j and (c in driven or driven & skeleton.descendants[c])]
        if not drivers:
            continue
        c = drivers[0]
        bone = skeleton.rest_translations[c]
        length = np.linalg.norm(bone)
        if length < 1e-9:
            continue
        axis = bone / length
        offset = skeleton.rest_translations[j]
        along = float(np.dot(offset, axis) / length)
        on_bone = (not skeleton.children[j] and 0.02 < along < 0.98
                   and np.dot(offset, axis) > cos_on * np.linalg.norm(offset))  # fmt: skip
        if is_twist_joint(name) or on_bone:
            out.append(TwistJoint(j, p, c, float(np.clip(along, 0.0, 1.0)), tuple(axis)))
    return out


def spread_twist(skeleton: Skeleton, rotations: np.ndarray, twist_joints: list[TwistJoint]) -> np.ndarray:
    """Local rotations ``(F, J, 4)`` with every twist joint turned by its share of its driver's twist."""
    if not twist_joints:
        return rotations
    out = rotations.copy()
    rest = skeleton.rest_rotations
    for t in twist_joints:
        axis_p = np.asarray(t.axis)
        # the driver's turn away from its rest, and the bone axis, both in the driver's rest frame
        axis_c = quat_rotate(quat_conjugate(rest[t.driver]), axis_p)
        delta = quat_multiply(quat_conjugate(rest[t.driver]), rotations[:, t.driver])
        _, twist = swing_twist(delta, axis_c)
        angle = 2.0 * np.arctan2(np.sum(twist[:, :3] * axis_c, axis=-1), twist[:, 3])
        angle = (angle + np.pi) % (2 * np.pi) - np.pi
        axis_t = quat_rotate(quat_conjugate(rest[t.joint]), axis_p)
        out[:, t.joint] = quat_multiply(rest[t.joint], quat_from_axis_angle(axis_t, t.fraction * angle))
    return out
