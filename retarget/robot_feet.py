"""A robot's feet on the floor: foot goals placed by the soles of the model's own collision geoms.

A character's foot goal puts its ankle at the height it has standing at rest (:func:`retarget.contacts.foot_heights`);
a robot's sole is a set of collision geoms whose lowest point depends on how the foot is turned: a foot turned
toe up as the human's heel strikes puts its heel below the floor when its ankle stays at the standing height,
and the floor pass after the solve (:func:`retarget.robot_motion.robot_trajectory`) then lifts the whole robot,
hands and pelvis with it.

So for a robot, each foot effector's goal is moved up or down with the foot turned as its goal rotation says:
the sole's lowest point (the lowest corner of the bounding boxes of the collision geoms on the foot's body,
:attr:`retarget.io.mjcf.RobotModel.collision_points`) is exactly on the floor while the source foot is planted
(grounded: no float), never below it otherwise, and the hold blends in and out over
:data:`retarget.contacts.BLEND_SECONDS` (a smoothstep of the frames' distance from the contact) so the foot does
not pop. Horizontal planting is left to :func:`retarget.contacts.plant_feet`.
"""

from __future__ import annotations

import numpy as np

from retarget.contacts import BLEND_SECONDS
from retarget.rotations import quat_up_row


def sole_drops(rig, rotations: np.ndarray) -> np.ndarray:
    """``(F, K)`` metres (<= 0 when the sole is below the effector point): the height of each foot effector's
    lowest collision point above the effector point, the foot turned by ``rotations`` ``(F, K, 4)`` (world
    rotations of the foot joints' frames, xyzw), for the foot effectors of ``rig`` (a
    :class:`retarget.rig.Rig` with a robot target, :attr:`retarget.rig.EffectorMap.feet`) in order; ``NaN`` for a
    foot whose body has no collision geom."""
    robot, effs = rig.robot, rig.effectors
    out = np.full(rotations.shape[:2], np.nan)
    for i, k in enumerate(effs.feet):
        points = robot.collision_points[robot.collision_joints == int(effs.target_joints[k])]
        if not len(points):
            continue
        local = points - effs.offsets[k]  # from the effector point, in the joint's frame
        out[:, i] = (quat_up_row(rotations[:, i]) @ local.T).min(axis=1)  # (F, P) heights of the points, Y up
    return out


def contact_weight(contact: np.ndarray, blend: int) -> np.ndarray:
    """``(F,)`` in ``[0, 1]``: 1 on the frames of ``contact`` ``(F,)`` bool, falling by a smoothstep to 0 over
    the ``blend`` frames on either side of each contact."""
    f = len(contact)
    frames = np.flatnonzero(contact)
    if not len(frames):
        return np.zeros(f)
    at = np.searchsorted(frames, np.arange(f))
    after = frames[np.minimum(at, len(frames) - 1)]
    before = frames[np.maximum(at - 1, 0)]
    distance = np.minimum(np.abs(after - np.arange(f)), np.abs(np.arange(f) - before)).astype(np.float64)
    return np.where(distance <= blend, 0.5 + 0.5 * np.cos(np.pi * distance / (blend + 1)), 0.0)


def ground_soles(rig, pos_goal: np.ndarray, rot_goal: np.ndarray, contact: np.ndarray, fps: float):
    """Foot goals ``(F, E, 3)`` (target world, Y up, metres) whose soles stand on the robot's floor
    (:attr:`retarget.rig.Rig.robot_floor`) during ``contact`` ``(F, E)`` and never go below it (see the module
    docstring); ``rot_goal`` ``(F, E, 4)`` are the goal rotations (world, xyzw)."""
    feet = list(rig.effectors.feet)
    out = pos_goal.copy()
    if not feet:
        return out
    floor = rig.robot_floor
    drops = sole_drops(rig, rot_goal[:, feet])
    blend = max(1, int(round(BLEND_SECONDS * fps)))
    for i, k in enumerate(feet):
        if np.isnan(drops[0, i]):
            continue
        standing = floor - drops[:, i]  # the effector's height with its sole on the floor
        w = contact_weight(contact[:, k], blend)
        out[:, k, 1] = np.maximum((1.0 - w) * out[:, k, 1] + w * standing, standing)
    return out
