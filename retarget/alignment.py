"""Rest alignment between a source and a target skeleton (retargeting steps 2 and 3).

Source and target rest poses differ (T-pose against A-pose, other bone axes, another facing). Three things make
them comparable, all computed once from the rest poses and the joint pairs ``(target joint, source joint)``:

* a **heading** ``H``: the turn about the vertical that takes the source's facing onto the target's, so a
  character facing +Z drives one facing -X. The facing is the body's forward, ``left x up``, from the hip joints'
  left-right axis (right thigh to left thigh) and the spine's up (hips to chest), in the standing rests: knees
  and elbows a rest holds bent, arms held out, forward or down, and toes one skeleton lacks do not turn it
  (:func:`facing_heading`). Without both thighs mapped it is the turn that best lays the mapped trunk and leg
  joints over the target's (:func:`best_heading`);
* a **reference pose** of the target: its rest pose with every mapped bone turned to point where the matching
  source rest bone points (after ``H``), except the feet, which keep their rest orientation (both rest poses
  stand flat-footed, whatever the angle of the bone from ankle to toe). Orientation goals are then
  ``R_goal(t) = H R_src(t) R_src_rest^-1 H^-1 R_tgt_ref``, so bone axes never need to agree;
* a **scale**: target leg length over source leg length (:func:`leg_length`, the hips' height with the legs
  straightened).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from retarget.rotations import (
    matrix_to_quat,
    quat_between,
    quat_conjugate,
    quat_from_axis_angle,
    quat_multiply,
    quat_rotate,
)
from retarget.skeleton import Skeleton

if TYPE_CHECKING:
    from retarget.humanoid import Labels

FOOT_BAND = 0.15
"""Fraction of the leg length above the lowest rest joint in which a joint counts as part of a foot."""


@dataclass(frozen=True, eq=False)
class Alignment:
    """What rest alignment found.

    Attributes:
        heading: ``(4,)`` xyzw turn about +Y applied to the source world.
        heading_deg: the same as an angle, for reports.
        reference_rotations: ``(J_target, 4)`` local rotations of the target's reference pose.
        scale: target size over source size.
        source_leg_length: metres.
        target_leg_length: metres.
        target_sole: metres the target's ground lies below its lowest joint in its standing rest: 0, except
            for a target whose ankles end its legs (no toe joints): its ankles stand as high above the ground as
            the source's do, scaled (see :func:`align_rest`).
    """

    heading: np.ndarray
    heading_deg: float
    reference_rotations: np.ndarray
    scale: float
    source_leg_length: float
    target_leg_length: float
    target_sole: float = 0.0


def leg_length(skeleton: Skeleton, root: int, body: tuple[int, ...] | None = None, foot: int | None = None) -> float:
    """Standing height of joint ``root`` (the hips) above the ground, metres: the leg straightened.

    Walks the chain from the lowest rest joint up to ``root``: a bone within 45 degrees of vertical (thigh,
    shin, even splayed or in an A-pose) counts with its full length, any other bone (the pelvis' hip offset,
    the foot) with its vertical extent. A rest pose with legs splayed outward, as in CMU's, then gives the
    same leg length as the straight stance the motion stands in. ``body``: the joints that may be lowest
    (default all; :attr:`retarget.humanoid.Labels.body` leaves out a ground root bone and IK helpers).
    ``foot``: walk from this joint instead (the ankle: a leg without the foot's own height, the same with or
    without toe joints).
    """
    pos = skeleton.rest_positions()
    body = np.arange(skeleton.num_joints) if not body else np.asarray(body)
    lowest = int(body[np.argmin(pos[body, 1])]) if foot is None else foot
    chain = skeleton.chain(lowest, root)
    if chain[-1] != root:  # the lowest joint is not below the root: fall back on the rest height
        return float(pos[root, 1] - pos[body, 1].min())
    bones = pos[chain[:-1]] - pos[chain[1:]]
    length = np.linalg.norm(bones, axis=1)
    drop = np.abs(bones[:, 1])
    upright = drop > np.cos(np.pi / 4) * length
    return float(np.where(upright, length, drop).sum())


def best_heading(source_points: np.ndarray, target_points: np.ndarray, weights: np.ndarray | None = None) -> float:
    """Angle (rad) about +Y that best maps ``source_points`` onto ``target_points`` (both (N, 3), root-relative).

    Two-dimensional Procrustes on the horizontal components: ``atan2(sum w (s x t)_y, sum w s.t)``.
    """
    s = source_points[:, [0, 2]]
    t = target_points[:, [0, 2]]
    w = np.ones(len(s)) if weights is None else weights
    # rotation about +Y maps (x, z) -> (x cos + z sin, -x sin + z cos)
    dot = np.sum(w * (s[:, 0] * t[:, 0] + s[:, 1] * t[:, 1]))
    cross = np.sum(w * (s[:, 1] * t[:, 0] - s[:, 0] * t[:, 1]))
    return float(np.arctan2(cross, dot))


HIP_WIDTH_MIN = 0.02
"""A facing is read from the hip joints only when they lie at least this fraction of the hips-to-chest distance
apart (else the left-right axis is noise: :func:`facing_heading` gives way to :func:`best_heading`)."""


def facing_heading(
    source_positions: np.ndarray, target_positions: np.ndarray, mapping: dict[int, int], root_pair: tuple[int, int],
    target_labels: Labels,
) -> float | None:  # fmt: skip
    """Angle (rad) about +Y taking the source body's forward onto the target's, or ``None`` when the target's
    thighs and chest are not all mapped or a body's forward lies near the vertical.

    Forward is ``left x up``: left from the right hip joint to the left one (the ``right_thigh`` and
    ``left_thigh`` roles of ``target_labels``, and the source joints mapped onto them), up from the hips
    (``root_pair``) to the chest (the top of the target's spine and its source joint). Both read the trunk alone:
    bent knees, arms held anywhere and toes do not move them.

    Args:
        source_positions, target_positions: ``(J, 3)`` world positions of the standing rests, metres.
        mapping: target joint -> source joint.
        root_pair: ``(target, source)`` hips.
        target_labels: the target's :func:`retarget.humanoid.label_skeleton` labels.
    """
    t_left, t_right = (target_labels.roles.get(f"{side}_thigh") for side in ("left", "right"))
    t_chest = target_labels.spine[-1] if target_labels.spine else None
    if t_chest is None or not {t_left, t_right, t_chest} <= set(mapping):
        return None
    t_hips, s_hips = root_pair
    forwards = []
    for pos, (left, right, hips, chest) in (
        (source_positions, (mapping[t_left], mapping[t_right], s_hips, mapping[t_chest])),
        (target_positions, (t_left, t_right, t_hips, t_chest)),
    ):
        across, up = pos[left] - pos[right], pos[chest] - pos[hips]
        length = np.linalg.norm(up)
        if length < 1e-9 or np.linalg.norm(across) < HIP_WIDTH_MIN * length:
            return None
        forward = np.cross(across, up)
        forward /= np.linalg.norm(forward) or 1.0
        if np.hypot(forward[0], forward[2]) < 0.5:  # a body lying down: no facing about the vertical
            return None
        forwards.append(forward[None])
    return best_heading(*forwards)


def _labels(skeleton: Skeleton) -> Labels:
    from retarget.humanoid import label_skeleton

    return label_skeleton(skeleton)


def _first_mapped_descendants(skeleton: Skeleton, joint: int, mapped: set[int], positions: np.ndarray) -> list[int]:
    """The mapped joints nearest below ``joint``; a mapped joint at ``joint``'s own place (a zero-length joint,
    as CMU's ``Neck`` and ``LeftShoulder`` at ``Spine1``) gives no direction, so the ones below it count
    instead."""
    out, stack = [], list(skeleton.children[joint])
    while stack:
        c = stack.pop()
        if c in mapped and np.linalg.norm(positions[c] - positions[joint]) > 1e-6:
            out.append(c)
        else:
            stack.extend(skeleton.children[c])
    return sorted(out)


def _kabsch(u: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Rotation (xyzw) best taking directions ``u`` onto ``v`` (N, 3); shortest arc for one direction."""
    if len(u) == 1:
        return quat_between(u[0], v[0])
    h = (u * w[:, None]).T @ v
    a, _, bt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(bt.T @ a.T)) or 1.0
    r = bt.T @ np.diag([1.0, 1.0, d]) @ a.T
    return matrix_to_quat(r)


def align_rest(
    source: Skeleton,
    target: Skeleton,
    pairs: list[tuple[int, int]],
    root_pair: tuple[int, int],
    scale: float | None = None,
    shapes: tuple[Skeleton, Skeleton] | None = None,
    bodies: tuple[tuple[int, ...], tuple[int, ...]] | None = None,
    ankles: tuple[int | None, int | None] = (None, None),
    labels: tuple[Labels, Labels] | None = None,
) -> Alignment:
    """Heading, reference pose and scale for joint ``pairs`` of ``(target index, source index)``.

    Args:
        source: the source skeleton (its rest pose).
        target: the target skeleton.
        pairs: mapped joints; a target joint listed twice uses its first source joint.
        root_pair: the ``(target, source)`` pair that carries the root motion (the hips).
        scale: a fixed scale, or ``None`` for the leg-length ratio.
        shapes: the ``(source, target)`` skeletons to measure the heading and the leg lengths on (their
            standing rests, when ``source``/``target`` carry a reference pose taken from a motion frame);
            default ``source`` and ``target``.
        bodies: the ``(source, target)`` joints that may stand lowest (see :func:`leg_length`); default all.
        ankles: the ``(source, target)`` ankle joints to measure the legs from, when both are known.
        labels: the ``(source, target)`` :func:`retarget.humanoid.label_skeleton` labels of ``source`` and
            ``target``, when the caller has them; default labelled here.
    """
    src_body, tgt_body = bodies if bodies is not None else ((), ())
    src_shape, tgt_shape = shapes if shapes is not None else (source, target)
    mapping: dict[int, int] = {}
    for t, s in pairs:
        mapping.setdefault(t, s)
    src_pos = source.rest_positions()
    tgt_pos = target.rest_positions()
    t_root, s_root = root_pair
    tgt_idx = np.array(list(mapping.keys()))
    src_idx = np.array([mapping[t] for t in tgt_idx])
    sp, tp = src_shape.rest_positions(), tgt_shape.rest_positions()
    tgt_labels = labels[1] if labels is not None else None
    angle = facing_heading(sp, tp, mapping, root_pair, tgt_labels or _labels(tgt_shape))
    if angle is None:
        fit = _trunk_and_legs(tgt_shape, tgt_idx)
        fit = fit if np.count_nonzero(fit) >= 3 else np.ones(len(tgt_idx), dtype=bool)
        angle = best_heading(sp[src_idx[fit]] - sp[s_root], tp[tgt_idx[fit]] - tp[t_root])
    heading = quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), angle)
    src_dir_pos = quat_rotate(heading, src_pos)

    ref = target.rest_rotations.copy()
    mapped = set(mapping)
    rest_world = target.rest_transforms()
    src_ref_rot = matrix_to_quat(source.rest_transforms()[:, :3, :3])
    src_shape_rot = matrix_to_quat(src_shape.rest_transforms()[:, :3, :3])
    low = tgt_pos[list(tgt_body), 1].min() if tgt_body else tgt_pos[:, 1].min()
    floor_band = low + FOOT_BAND * leg_length(target, t_root, tgt_body)
    forearm_turns = _forearm_turns(source, target, mapping, labels)
    for j in sorted(mapped):
        kids = _first_mapped_descendants(target, j, mapped, tgt_pos)
        foot = tgt_pos[j, 1] < floor_band
        if not kids and not foot:
            continue
        world = target.forward_kinematics(target.rest_translations, ref)
        p = target.parents[j]
        parent_rot = matrix_to_quat(world[p, :3, :3]) if p >= 0 else matrix_to_quat(target.skeleton_to_world[:3, :3])
        if foot:
            # a foot: both standing rests stand flat on the ground, whatever the bones' geometry, so it keeps its
            # rest orientation in the world, turned as the source foot turned from its standing rest to its
            # reference pose (nothing when the source's reference is its rest), instead of copying the source
            # foot's bone direction; so does a foot with no mapped joint below it (a source without toes), which
            # would otherwise keep its rest turn from the shin above it, turned with the source's shin
            s = mapping[j]
            dev = quat_multiply(src_ref_rot[s], quat_conjugate(src_shape_rot[s]))
            dev = quat_multiply(quat_multiply(heading, dev), quat_conjugate(heading))
            ref[j] = quat_multiply(
                quat_conjugate(parent_rot), quat_multiply(dev, matrix_to_quat(rest_world[j, :3, :3]))
            )
            continue
        u = world[kids, :3, 3] - world[j, :3, 3]
        v = src_dir_pos[[mapping[c] for c in kids]] - src_dir_pos[mapping[j]]
        keep = (np.linalg.norm(u, axis=1) > 1e-6) & (np.linalg.norm(v, axis=1) > 1e-6)
        if not np.any(keep):
            continue
        u, v = u[keep], v[keep]
        w = np.linalg.norm(v, axis=1)
        u = u / np.linalg.norm(u, axis=1, keepdims=True)
        v = v / w[:, None]
        turn = _kabsch(u, v, w)
        if j in forearm_turns:  # the palm as the source's: its forearm turned so about its own (aligned) bone
            (s_elbow, s_wrist), deg = forearm_turns[j]
            axis = src_dir_pos[s_wrist] - src_dir_pos[s_elbow]
            if np.linalg.norm(axis) > 1e-9:
                turn = quat_multiply(quat_from_axis_angle(axis / np.linalg.norm(axis), np.radians(deg)), turn)
        world_rot = matrix_to_quat(world[j, :3, :3])
        new_world = quat_multiply(turn, world_rot)
        ref[j] = quat_multiply(quat_conjugate(parent_rot), new_world)

    s_ankle, t_ankle = ankles if None not in ankles else (None, None)
    src_leg = leg_length(src_shape, s_root, src_body, s_ankle)
    tgt_leg = leg_length(tgt_shape, t_root, tgt_body, t_ankle)
    if scale is None:
        scale = tgt_leg / src_leg if src_leg > 1e-6 and tgt_leg > 1e-6 else 1.0
    sole = _sole(src_shape, tgt_shape, src_body, tgt_body, s_ankle, t_ankle, float(scale))
    return Alignment(heading, float(np.degrees(angle)), ref, float(scale), src_leg, tgt_leg, sole)


def _forearm_turns(
    source: Skeleton, target: Skeleton, mapping: dict[int, int], labels: tuple[Labels, Labels] | None
) -> dict[int, tuple[tuple, float]]:
    """Target forearm joint -> ((source elbow, source wrist), degrees): the turn about the forearm's bone that gives
    the target's forearm the source's turn from neutral (:func:`retarget.humanoid.forearm_turn`, from the thumbs:
    a source whose rest holds the palms forward drives a target whose rest holds them down). Bone directions are
    copied, a bone's own turn is not, so without this the target's palms would turn 90 degrees the wrong way."""
    from retarget.humanoid import forearm_turn, label_skeleton

    s_lab, t_lab = labels if labels is not None else (label_skeleton(source), label_skeleton(target))
    out = {}
    for side in ("left", "right"):
        j, s_elbow = t_lab.roles.get(f"{side}_forearm"), s_lab.roles.get(f"{side}_forearm")
        s_wrist = s_lab.roles.get(f"{side}_hand")
        if j is None or s_elbow is None or s_wrist is None or mapping.get(j) != s_elbow:
            continue
        deg = forearm_turn(source, s_lab, side) - forearm_turn(target, t_lab, side)
        if abs(deg) > 1e-9:
            out[j] = ((s_elbow, s_wrist), deg)
    return out


def _trunk_and_legs(skeleton: Skeleton, joints: np.ndarray) -> np.ndarray:
    """``(len(joints),)`` bool: which ``joints`` are neither in an arm (a clavicle or upper arm and all below it)
    nor toes (and below), by :func:`retarget.humanoid.label_skeleton`: the facing is measured on the trunk and
    legs down to the ankles, which every humanoid has and every rest holds alike, not on arms a rest may hold out,
    forward or down, nor on toes one skeleton has and another lacks."""
    from retarget.humanoid import label_skeleton

    labels = label_skeleton(skeleton)
    arms: set[int] = set()
    for side in ("left", "right"):
        for part in ("clavicle", "upper_arm", "toe"):
            j = labels.roles.get(f"{side}_{part}")
            if j is not None:
                arms |= {j, *skeleton.descendants[j]}
    return np.array([int(j) not in arms for j in joints], dtype=bool)


def _sole(source: Skeleton, target: Skeleton, src_body, tgt_body, s_ankle, t_ankle, scale: float) -> float:
    """Metres the target's ground lies below its lowest joint in its standing rest (``target``): a target
    whose ankle has no joint below it (no toes) does not say how high its ankles stand, so they stand as high
    above the ground as the source's ankle does above its lowest joint, scaled; 0 when the target has toes."""
    if s_ankle is None or t_ankle is None:
        return 0.0
    body = set(tgt_body) if tgt_body else set(range(target.num_joints))
    if body & target.descendants[t_ankle]:
        return 0.0
    sp, tp = source.rest_positions(), target.rest_positions()
    s_low = sp[list(src_body), 1].min() if src_body else sp[:, 1].min()
    t_low = tp[list(tgt_body), 1].min() if tgt_body else tp[:, 1].min()
    return max(0.0, scale * float(sp[s_ankle, 1] - s_low) - float(tp[t_ankle, 1] - t_low))
