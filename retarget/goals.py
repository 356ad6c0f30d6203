"""Effector goals for every frame of a clip (retargeting steps 3 and 4, and the foot contacts of step 6).

For each effector ``e`` and frame ``t``, in the target's Y-up metre world:

* **rotation**: ``R_goal = R_src(t) R_src_rest^-1 R_tgt_ref``, the source joint's world turn from its reference
  pose applied to the target joint's reference pose, all in the heading-aligned world; a trunk joint's turned
  further so that the trunk follows the source trunk's shape (:func:`follow_trunk`);
* **root position**: the root effector's joint moves horizontally as the source's does from its rest place,
  scaled by the legs' ratio (``[retarget] root_motion``: ``scaled``, ``in_place`` or ``fixed``), and vertically
  as the source hips do above the source's ground (:func:`hips_height`, :func:`height_ratio`): the leg goals are
  the source's feet relative to its hips, scaled, so horizontally the feet are where the source's are from the
  hips joint (issue 15's figure; the legs hang from hip joints placed elsewhere under it on other skeletons);
* **positions**: with ``proportions = "chain"`` where the effector joints are when the target takes the rotations
  copied from the source (:func:`copy_rotations`, :func:`chain_goals`), the head's moved part of the way onto
  the source's neck directions (:func:`lay_head`), the legs' goals the source's offsets from the root scaled;
  else the source's offsets from the root, scaled, for every effector;
* **feet**: heights measured from the ground (:func:`retarget.contacts.foot_heights`), held during source
  contacts (:func:`retarget.contacts.plant_feet`: on the source's own path, or still with ``planting = "still"``),
  a robot's soles on its floor (:mod:`retarget.robot_feet`); the
  hips come down where a leg could not reach its ankle's goal (:func:`hips_give_way`).

Everything is a function of the frozen :class:`retarget.rig.Rig` and arrays, batched over frames.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from retarget.animation import Animation
from retarget.config import ROOT_MOTIONS
from retarget.contacts import (
    BLEND_SECONDS,
    foot_heights,
    gaussian_filter,
    plant_feet,
    runs,
    smooth_goals,
    source_contacts,
    source_ground,
    toe_pivots,
)
from retarget.errors import ConfigError
from retarget.humanoid import Labels, still_joints
from retarget.rig import EffectorMap, Rig, ankle_pairs, rooted_at_hips
from retarget.rotations import (
    matrix_to_quat,
    quat_between,
    quat_conjugate,
    quat_multiply,
    quat_rotate,
    transform_points,
    yaw_between,
)
from retarget.skeleton import Skeleton

SOFT_REACH = 0.97
"""Fraction of a leg's length beyond which an ankle goal's distance from the hip is eased onto the leg's length
(see :func:`hips_give_way`)."""
OWN_MARGIN = 0.02
"""Fraction of a leg: a target leg up to this much straighter than the source's own (a planted foot held where
the source's creeps) is left to reach without lowering the hips; plus :func:`build_margin`."""
BUILD_MARGIN = 0.025
"""Fraction of a leg: at most this much more straightness for a target whose hips joint sits lower above its hip
joints than the source's (:func:`build_margin`)."""
REACH_SMOOTHING = 0.05
"""Seconds: how far a hips drop is spread in time."""


@dataclass(frozen=True, eq=False)
class Goals:
    """Per-frame effector goals in the target's world (Y-up metres).

    Attributes:
        positions: ``(F, E, 3)``.
        rotations: ``(F, E, 4)`` xyzw.
        initial_rotations: ``(F, J, 4)`` target local rotations copied from the source (the solver's start).
        root_positions: ``(F, 3)`` the root joint's goal position (world).
        contact: ``(F, E)`` bool, effectors held by a foot contact.
        source_contact: ``(F, E)`` bool, effectors whose source foot is planted (whether or not contacts
            hold the goals).
        ground: the ground's height in the target world for this clip, metres (:func:`clip_ground`).
        source_ground: the source's, in its (heading-aligned) world, metres
            (:func:`retarget.contacts.source_ground`).
        floor: metres, target world: no foot joint ends below it (``ground``, or lower where the held feet keep
            the source's own path and the source's feet go below its ground, :data:`retarget.config.PLANTINGS`).
        pivot: ``(F, E)`` bool or ``None``: the toe effectors on frames where the held foot turns on its planted
            toe, its heel lifted (:func:`retarget.contacts.toe_pivots`; :func:`retarget.post_solve.reach_feet`).
        toe_turn: ``(F, E)`` radians about the vertical (+Y) or ``None``: the turn of each held toe's goal about its
            ankle's goal that the post-solve takes before aiming the toe at it (:func:`toe_turns`).
    """

    positions: np.ndarray
    rotations: np.ndarray
    initial_rotations: np.ndarray
    root_positions: np.ndarray
    contact: np.ndarray
    source_contact: np.ndarray | None = None
    ground: float = 0.0
    source_ground: float = 0.0
    floor: float = 0.0
    pivot: np.ndarray | None = None
    toe_turn: np.ndarray | None = None


@dataclass(frozen=True)
class Leg:
    """A target leg whose ankle has an effector, with the source leg it follows.

    Attributes:
        hip: the target's thigh joint; ankle: its ankle's effector; reach: hip to ankle along the chain, metres.
        source_hip: the source's thigh joint; source_reach: the same length on the source, metres.
    """

    hip: int
    ankle: int
    reach: float
    source_hip: int
    source_reach: float


def build_goals(rig: Rig, clip: Animation, contacts: tuple[np.ndarray, float, float] | None = None) -> Goals:
    """Effector goals for every frame of ``clip`` (an animation of ``rig``'s source skeleton), target world.

    ``contacts``: ``(source_contact (F, E) bool, source ground in metres, the source foot joints' lowest height in
    metres)`` (heading-aligned world) found on the whole clip when ``clip``
    is a part of it (:func:`source_contacts_of`; a long clip's goals are built part by part,
    :mod:`retarget.pipeline`); default: found on ``clip``."""
    a, effs, cfg = rig.alignment, rig.effectors, rig.config.retarget
    if rig.fixed_base:  # a robot bolted to the world follows the motion about the hips (retarget.robot_motion)
        from retarget.robot_motion import pinned_motion

        s_hips = effs.source_joints[effs.root]
        src_world = pinned_motion(clip.world_transforms(), s_hips, rig.source.rest_transforms()[s_hips])
        src_pos, src_rot = src_world[..., :3, 3], matrix_to_quat(src_world[..., :3, :3])
        del src_world
    else:  # (F, J, 3), (F, J, 4): a long clip's in chunks, never all its (F, J, 4, 4) transforms
        src_pos, src_rot = clip.world_pose()
    src_pos = quat_rotate(a.heading, src_pos)
    src_rot = quat_multiply(a.heading, src_rot)
    rest = rig.source.rest_transforms()
    src_rest_rot = quat_multiply(a.heading, matrix_to_quat(rest[:, :3, :3]))
    ref = rig.target.forward_kinematics(rig.target.rest_translations, a.reference_rotations)
    ref_rot = matrix_to_quat(ref[:, :3, :3])
    ref_pos = ref[:, :3, 3]

    s_idx, t_idx = effs.source_joints, effs.target_joints
    # R_goal = R_src(t) R_src_rest^-1 R_tgt_ref, all in the heading-aligned world
    delta = quat_multiply(src_rot[:, s_idx], quat_conjugate(src_rest_rot[s_idx]))
    # the trunk's goals then follow the source trunk's shape (its joints need not match the target's)
    src_ref_pos = quat_rotate(a.heading, rig.source.rest_positions())
    delta = follow_trunk(rig, delta, src_pos, src_ref_pos, ref_pos, clip.rotations)
    rot_goal = quat_multiply(delta, ref_rot[t_idx])

    s_root, t_root = s_idx[effs.root], t_idx[effs.root]
    tracks = foot_tracks(rig, src_pos)
    if contacts is None:  # the same way as on a long clip's whole, from the feet's tracks
        contacts = tracked_contacts(rig, tracks, clip.fps)
    source_contact, src_ground, feet_lowest = contacts
    ground = clip_ground(rig, src_ground)
    # horizontally the root moves from its rest place (a rest that does not stand has no place: the world
    # origin), by the leg ratio; vertically see hips_height
    rest_root = rig.source_rest.rest_positions()[s_root]
    if rig.source_reference.kind != "rest":
        rest_root = np.array([0.0, rest_root[1], 0.0])
    disp = a.scale * (src_pos[:, s_root] - quat_rotate(a.heading, rest_root))
    disp[:, 1] = hips_height(rig, src_pos[:, s_root, 1], src_ground, ground) - ref_pos[t_root, 1]
    mode = "fixed" if rig.fixed_base else cfg.root_motion
    if mode == "in_place":
        disp[:, [0, 2]] = 0.0
    elif mode == "fixed":
        disp[:] = 0.0
    elif mode != "scaled":
        raise ConfigError(rig.config.path, "retarget.root_motion", f"must be one of {ROOT_MOTIONS}")
    root_goal = ref_pos[t_root] + disp
    if rig.target_reference.kind != "rest":  # a rest that does not stand has no place: the world origin
        root_goal[:, [0, 2]] -= ref_pos[t_root, [0, 2]]
    init = copy_rotations(rig.target, a.reference_rotations, t_idx, rot_goal)
    if cfg.proportions == "chain":  # (F, J, 3) the target's joints in the copied pose (world, metres)
        posed = rig.target.world_pose(rig.target.rest_translations, init)[0]
        legs = sorted(leg_effectors(rig.target, effs))
        pos_goal = chain_goals(effs, posed, src_pos, root_goal, legs, a.scale)
        pos_goal = lay_head(rig, pos_goal, posed, src_pos, src_ref_pos, ref_pos)
        del posed
    else:
        pos_goal = root_goal[:, None] + a.scale * (src_pos[:, s_idx] - src_pos[:, s_root, None])
    pos_goal = pos_goal + quat_rotate(rot_goal, effs.offsets)

    pos_goal = foot_heights(rig.feet, src_pos, pos_goal, src_ground, ground, height_ratio(rig))
    floor = ground
    contact = np.zeros(pos_goal.shape[:2], dtype=bool)
    pivot = None
    if cfg.contacts:
        still = feet_held_still(rig)
        pos_goal, contact = plant_feet(rig.feet, source_contact, pos_goal, clip.fps, ground, still), source_contact
        pivot = pivots_of(rig, tracks, source_contact, src_ground, clip.fps)
        if not still and rig.feet.effectors:  # the feet go as low as the source's own do, scaled
            low = feet_lowest - src_ground
            floor = ground + min(0.0, height_ratio(rig) * low)
        if rig.robot is not None:  # a robot's soles, from its collision geoms, on its floor
            from retarget.robot_feet import ground_soles

            pos_goal = ground_soles(rig, pos_goal, rot_goal, contact, clip.fps)
    # a robot model's hips are placed by its own weights (retarget.robot_map) and soles (retarget.robot_feet)
    drop = hips_give_way(rig, root_goal, rot_goal, pos_goal, src_pos, clip.fps) if rig.robot is None else None
    if mode != "fixed" and drop is not None:
        root_goal = root_goal - drop[:, None] * np.array([0.0, 1.0, 0.0])
        rest = np.ones(len(t_idx), dtype=bool)
        rest[list(effs.feet)] = False
        pos_goal[:, rest, 1] -= drop[:, None]
    # before the goal filter, whose ends differ on a long clip's pieces: each frame's goals as on the whole clip
    turn = toe_turns(rig, pos_goal, rot_goal, contact, ref_pos, ref_rot, clip.fps) if cfg.contacts else None
    if cfg.smoothing > 0:
        pos_goal, rot_goal = smooth_goals(pos_goal, rot_goal, clip.fps, cfg.smoothing, contact)
        init = copy_rotations(rig.target, a.reference_rotations, t_idx, rot_goal)
    return Goals(pos_goal, rot_goal, init, root_goal, contact, source_contact, ground, src_ground, floor, pivot, turn)


def toe_turns(rig: Rig, pos_goal, rot_goal, contact, ref_pos, ref_rot, fps: float) -> np.ndarray:
    """``(F, E)`` radians about the vertical (+Y), for each foot's toe effector (:func:`foot_pairs`): over each of
    its contacts, minus the mean of the signed angle from the ankle's ORIENTATION goal's horizontal ankle-to-toe
    direction (the target's reference foot turned by ``rot_goal`` ``(F, E, 4)`` xyzw) to the toe goal's from the
    ankle goal (``pos_goal`` ``(F, E, 3)``, metres, target world; ``ref_pos`` ``(J, 3)``, ``ref_rot`` ``(J, 4)``
    the target's reference pose, world); off a contact it fades out (smoothstep) over twice ``BLEND_SECONDS``
    from the contacts on either side (``contact`` ``(F, E)`` bool, ``fps``). Turned by it about its ankle's goal,
    a held toe's goal keeps only its direction's changes within the contact
    (:func:`retarget.post_solve.reach_feet`): a source whose toes are virtual (pointing the target's own toe-out)
    gives the same output as its original. Each frame's value depends only on contacts within twice
    ``BLEND_SECONDS``, so a long clip's goals built piece by piece agree with the whole clip's."""
    effs = rig.effectors
    f = len(pos_goal)
    out = np.zeros(contact.shape)
    reach = 2 * max(1, int(round(BLEND_SECONDS * fps)))
    for k, toe in foot_pairs(rig):
        spans = runs(contact[:, toe])
        if not len(spans):
            continue
        t_ankle, t_toe = int(effs.target_joints[k]), int(effs.target_joints[toe])
        local = quat_rotate(quat_conjugate(ref_rot[t_ankle]), ref_pos[t_toe] - ref_pos[t_ankle])
        a_goal = pos_goal[:, k] - quat_rotate(rot_goal[:, k], effs.offsets[k])
        b = pos_goal[:, toe] - quat_rotate(rot_goal[:, toe], effs.offsets[toe]) - a_goal
        angle = yaw_between(quat_rotate(rot_goal[:, k], local), b)
        weight, total = np.zeros(f), np.zeros(f)
        for s, e in spans:
            mean = -float(np.mean(angle[s:e]))
            out[s:e, toe] = mean
            x = np.arange(max(0, s - reach), min(f, e + reach))
            d = np.where(x < s, s - x, x - (e - 1)).astype(np.float64)
            w = np.where(d > 0, 0.5 + 0.5 * np.cos(np.pi * d / reach), 0.0)
            weight[x] += w
            total[x] += w * mean
        off = ~contact[:, toe]
        out[off, toe] = total[off] / np.maximum(1.0, weight[off])
    return out


def feet_held_still(rig: Rig) -> bool:
    """Whether ``rig``'s planted feet are held still (``planting = "still"``, or ``"auto"`` between legs that
    differ, :func:`same_legs`) rather than kept on the source's own path (:func:`retarget.contacts.plant_feet`)."""
    cfg = rig.config.retarget
    return cfg.planting == "still" or (cfg.planting == "auto" and not same_legs(rig))


def pivots_of(rig: Rig, tracks: np.ndarray, contact: np.ndarray, source_ground: float, fps: float):
    """``(F, E)`` bool, the toe effectors on the frames where the foot turns on its planted toe
    (:func:`retarget.contacts.toe_pivots`), from the source's :func:`foot_tracks` ``(F, K + 1, 3)``, its contact
    state ``(F, E)`` and ground (metres) at ``fps``; ``None`` where planted feet are not held still (contacts off,
    ``planting`` keeping the source's own path, a robot model's soles)."""
    if not rig.config.retarget.contacts or not feet_held_still(rig) or rig.robot is not None:
        return None
    return toe_pivots(_tracked_feet(rig), foot_pairs(rig), tracks, contact, source_ground, fps)


def foot_pairs(rig: Rig) -> list[tuple[int, int]]:
    """``(ankle effector, toe effector)`` of each target foot whose ankle (the foot role's joint) and a joint
    below it both have a foot effector (:attr:`retarget.rig.EffectorMap.feet`); the first such toe."""
    effs, out = rig.effectors, []
    for side in ("left", "right"):
        ankle = rig.target_labels.roles.get(f"{side}_foot")
        if ankle is None:
            continue
        below = rig.target.descendants[ankle]
        hits = [k for k in effs.feet if int(effs.target_joints[k]) == ankle]
        toes = [k for k in effs.feet if int(effs.target_joints[k]) in below]
        if hits and toes:
            out.append((hits[0], toes[0]))
    return out


def trunk_sections(labels: Labels) -> list[list[int]]:
    """A skeleton's trunk as two chains of joint indices, bottom first: hips up to the chest (the joint the arms
    hang from), and the chest up to the head; a section without its ends is left out."""
    hips, head = labels.roles.get("hips"), labels.roles.get("head")
    if hips is None:
        return []
    chest = labels.spine[-1] if labels.spine else hips
    out = [[hips, *labels.spine]] if labels.spine else []
    if head is not None:
        out.append([chest, *labels.neck, head])
    return out


def _arc_points(positions: np.ndarray, chain: list[int]) -> tuple[np.ndarray, float]:
    """Cumulative bone lengths along ``chain`` (metres, ``(len(chain),)``) in ``positions`` ``(J, 3)``, and the
    chain's length."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(positions[chain], axis=0), axis=-1))])
    return arc, float(arc[-1])


def _point_at(pos: np.ndarray, chain: list[int], arc: np.ndarray, s: float) -> np.ndarray:
    """The point ``s`` metres along ``chain`` (``arc`` its cumulative lengths) in ``pos`` ``(F, J, 3)``,
    ``(F, 3)``."""
    k = int(np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(chain) - 2))
    span = arc[k + 1] - arc[k]
    t = (s - arc[k]) / span if span > 0 else 0.0
    return (1.0 - t) * pos[:, chain[k]] + t * pos[:, chain[k + 1]]


TRUNK_MIN = 0.02
"""Fraction of a trunk section's length: a stretch of it shorter than this has no direction to follow."""


def bending_joints(rotations: np.ndarray, rest: np.ndarray, chain: list[int]) -> int:
    """How many joints of a source trunk section ``chain`` (joint indices, bottom first) carry a bend: its first
    joint, and each other that turns from its rest's on the clip (local rotations ``rotations`` ``(F, J_source, 4)``
    xyzw, ``rest`` ``(J_source, 4)``; :func:`retarget.humanoid.still_joints`). A joint that never turns moves
    rigidly with its parent: the section bends as one with one joint fewer (a 5-joint spine made of CMU's 3 by
    splitting bones bends as CMU's does). Every part of a long clip (:mod:`retarget.pipeline`), a single frame too,
    counts the same."""
    if not len(rotations):
        return len(chain)
    return len(chain) - len(still_joints(rotations, rest, chain[1:]))


def follow_trunk(rig: Rig, delta: np.ndarray, src_pos: np.ndarray, src_ref: np.ndarray,
                 ref_pos: np.ndarray, src_local: np.ndarray) -> np.ndarray:  # fmt: skip
    """The effectors' world turns ``delta`` ``(F, E, 4)`` (each source joint's turn from its reference pose), with each
    trunk effector's turned further so that its stretch of the target's trunk points as the same stretch of the
    source's trunk does.

    The trunk is two sections (:func:`trunk_sections`): hips to chest, chest to head. A target trunk joint sits at a
    fraction of its section's length (in the target's aligned reference pose ``ref_pos`` ``(J_t, 3)``); the same
    fraction of the source's section (its reference ``src_ref`` ``(J_s, 3)`` for the lengths, its motion ``src_pos``
    ``(F, J_s, 3)``; heading-aligned world, metres) is its place on the source. From each mapped trunk joint to the
    next one up, the target's stretch, turned with the lower joint's source turn, is turned further (the shortest
    arc) onto the direction of the source's stretch between their places: where the source bends in between (CMU's
    lower back and spine under a robot's one-piece torso; CMU's zero-length bone at the hips) or its reference trunk
    leans otherwise, the lower joint takes that turn too. The hips' turn tilts the hip joints with it: a rigid
    pelvis carrying both the legs and a one-piece trunk follows the trunk (CMU onto the sample robot: trunk 26 -> 2
    degrees, thighs 3 degrees more off the source's). The chest keeps the source chest's turn: the arms hang
    from it and that turn places the source's shoulders. On a clip onto its own skeleton every stretch already
    points as the source's: nothing changes; nor where the two trunks do not have the same sections (a target
    without a head, as the Unitree G1, whose waist joints take the source's bend); nor in a section where the
    target has as many joints as the source (each takes its source joint's turn, the bend comes with them: turned
    further, CMU onto the sample character's longer trunk carried the hands 4% of a leg past the rotation copy's),
    counting only the source joints that bend on the clip (:func:`bending_joints` of its local rotations
    ``src_local`` ``(F, J_s, 4)``: a bone split by a joint that never turns is still one bone); nor the root of a
    robot bolted to the world."""
    effs = rig.effectors
    s_sections, t_sections = trunk_sections(rig.source_labels), trunk_sections(rig.target_labels)
    if len(s_sections) != len(t_sections):
        return delta
    first: dict[int, int] = {}
    for e, j in enumerate(effs.target_joints.tolist()):
        first.setdefault(j, e)
    out = delta.copy()
    chest = rig.target_labels.spine[-1] if rig.target_labels.spine else None
    for s_chain, t_chain in zip(s_sections, t_sections, strict=True):
        if len(t_chain) >= bending_joints(src_local, rig.source.rest_rotations, s_chain):
            continue  # a joint for each of the source's: their own turns already bend it as the source's
        s_arc, s_len = _arc_points(src_ref, s_chain)
        t_arc, t_len = _arc_points(ref_pos, t_chain)
        if s_len <= 0 or t_len <= 0:
            continue
        mapped = [(j, t_arc[k] / t_len) for k, j in enumerate(t_chain) if j in first]
        for (ja, fa), (jb, fb) in zip(mapped, mapped[1:], strict=False):
            if fb - fa < TRUNK_MIN or ja == chest:
                continue
            e = first[ja]
            if rig.fixed_base and e == effs.root:  # a robot bolted to the world: its root never turns
                continue
            now = _point_at(src_pos, s_chain, s_arc, fb * s_len) - _point_at(src_pos, s_chain, s_arc, fa * s_len)
            turned = quat_rotate(delta[:, e], np.broadcast_to(ref_pos[jb] - ref_pos[ja], now.shape))
            out[:, e] = quat_multiply(quat_between(turned, now), delta[:, e])
    return out


HEAD_LAID = 0.4
"""Fraction of the way the head's position goal is moved from the copied pose's head onto the head laid along the
source's neck (:func:`lay_head`)."""


def lay_head(rig: Rig, pos_goal: np.ndarray, posed: np.ndarray, src_pos: np.ndarray, src_ref: np.ndarray,
             ref_pos: np.ndarray) -> np.ndarray:  # fmt: skip
    """Position goals ``pos_goal`` ``(F, E, 3)`` (target world, metres) with the head's moved :data:`HEAD_LAID` of
    the way from the copied pose's head (``posed`` ``(F, J_t, 3)``, the target's joints in the copied pose) onto
    the head laid from the copied pose's chest along the source's neck: each stretch of the target's chest-to-head
    section (:func:`trunk_sections`, its aligned reference ``ref_pos`` ``(J_t, 3)``) keeps its length and points
    as the same stretch, by fraction of the section's length, of the source's (its reference ``src_ref``
    ``(J_s, 3)`` for the lengths, its motion ``src_pos`` ``(F, J_s, 3)``; heading-aligned world). The copied
    turns lay the target's neck as its own reference pose bends it, which the alignment turned as a whole with the
    chest's other bones (its clavicles): the walk's head on the sample character came 31.67% of a leg from the
    source's, the benchmark's rotation copy 31.55 (laid fully: 31.59, bone directions 1.47 -> 1.73 degrees; 40%:
    31.64 and 1.55). Unchanged without a head effector, without both trunk sections on either skeleton, or on a
    target without a neck joint, whose head is fixed on its chest: laying it turns the chest and the arms with it
    (CMU's first 60 frames onto the sample robot: upper arms 3.1 degrees off the source's, against 2.9)."""
    t_sections, s_sections = trunk_sections(rig.target_labels), trunk_sections(rig.source_labels)
    head = rig.target_labels.roles.get("head")
    if len(t_sections) != 2 or len(s_sections) != 2 or head is None:
        return pos_goal
    t_chain, s_chain = t_sections[1], s_sections[1]
    s_arc, s_len = _arc_points(src_ref, s_chain)
    t_arc, t_len = _arc_points(ref_pos, t_chain)
    if s_len <= 0 or t_len <= 0 or len(t_chain) < 3:
        return pos_goal
    hits = [e for e, j in enumerate(rig.effectors.target_joints.tolist()) if j == head]
    if not hits:
        return pos_goal
    laid = posed[:, t_chain[0]].copy()
    for k in range(len(t_chain) - 1):
        if t_arc[k + 1] - t_arc[k] <= 0:
            continue
        up = _point_at(src_pos, s_chain, s_arc, t_arc[k + 1] / t_len * s_len)
        d = up - _point_at(src_pos, s_chain, s_arc, t_arc[k] / t_len * s_len)
        laid += (t_arc[k + 1] - t_arc[k]) * d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
    out = pos_goal.copy()
    for e in hits:
        out[:, e] += HEAD_LAID * (laid - posed[:, head])
    return out


def same_legs(rig: Rig, tolerance: float = 0.005) -> bool:
    """Whether the target's legs are the source's own: each leg (:func:`legs`) as long, hip to ankle, within
    ``tolerance`` of its length, and the alignment's scale 1 within it (a clip onto its own skeleton, or onto a
    re-expression of it: other names, rests, axes, units, root bones). ``[retarget] planting = "auto"`` keeps
    the source's own foot path on such legs (:data:`retarget.config.PLANTINGS`)."""
    found = legs(rig)
    if not found or abs(rig.alignment.scale - 1.0) > tolerance:
        return False
    return all(abs(g.reach - g.source_reach) <= tolerance * g.source_reach for g in found)


def clip_ground(rig: Rig, source_ground: float) -> float:
    """The target's ground for a clip whose source ground is ``source_ground`` (metres,
    :func:`retarget.contacts.source_ground`), target world, metres: :attr:`Rig.ground`, except on legs that are the
    source's own (:func:`same_legs`; not a robot, no ``[retarget] ground``), where the clip stands where it stood:
    when the two rests share their files' convention (:attr:`retarget.rig.Rig.shared_ground`) the source's ground
    scaled by the alignment's scale; when the source's rest stands in its clip's world (its reference is its rest,
    not rooted at the hips) :attr:`Rig.ground` moved by as much as the clip's ground lies above the source's
    standing rest's lowest body joint."""
    if rig.config.retarget.ground is not None or rig.robot is not None or not same_legs(rig):
        return rig.ground
    if rig.shared_ground:
        return rig.alignment.scale * source_ground
    placed = rig.source_reference.kind == "rest" and not rooted_at_hips(
        rig.source.rest_positions(), rig.source_labels, rig.source_body, rig.alignment.source_leg_length
    )
    return rig.ground + source_ground - rig.feet.source_lowest if placed else rig.ground


def source_contacts_of(rig: Rig, clip: Animation, chunk: int) -> tuple[np.ndarray, float, float]:
    """``(source_contact (F, E) bool, source ground height in metres, the foot joints' lowest height in metres)``
    of the whole ``clip`` (heading-aligned world), as
    :func:`build_goals` finds them, from its world poses computed ``chunk`` frames at a time: only the feet's
    tracks are kept (:func:`foot_tracks`, ``(F, K + 1, 3)``, not ``(F, J, 3)``)."""
    kept = np.empty((clip.num_frames, len(rig.feet.source_joints) + 1, 3))
    for start in range(0, clip.num_frames, chunk):
        part = slice(start, start + chunk)
        kept[part] = foot_tracks(rig, quat_rotate(rig.alignment.heading, clip.at(part).world_pose()[0]))
    return tracked_contacts(rig, kept, clip.fps)


def tracked_contacts(rig: Rig, tracks: np.ndarray, fps: float) -> tuple[np.ndarray, float, float]:
    """``(source_contact (F, E) bool, source ground height in metres, the foot joints' lowest height in metres)``
    from the source's :func:`foot_tracks` ``(F, K + 1, 3)`` (heading-aligned world) at ``fps`` frames per second:
    what :func:`build_goals` takes as ``contacts``."""
    contact = source_contacts(_tracked_feet(rig), tracks, fps, rig.config.retarget.contacts == "speed")
    lowest = float(tracks[:, 1:, 1].min()) if tracks.shape[1] > 1 and len(tracks) else 0.0
    return contact, foot_ground(rig, tracks, contact), lowest


def foot_tracks(rig: Rig, src_pos: np.ndarray) -> np.ndarray:
    """``(F, K + 1, 3)`` what the source's contacts and ground are found from, of its heading-aligned joint
    positions ``src_pos`` ``(F, J_source, 3)`` (metres): each frame's lowest body joint's height (column 0, y
    only), then the foot joints' positions (:attr:`retarget.contacts.Feet.source_joints`)."""
    out = np.zeros((len(src_pos), len(rig.feet.source_joints) + 1, 3))
    out[:, 0, 1] = src_pos[:, rig.source_body, 1].min(axis=1)
    out[:, 1:] = src_pos[:, rig.feet.source_joints]
    return out


def foot_ground(rig: Rig, tracks: np.ndarray, contact: np.ndarray) -> float:
    """The source's ground height, metres (:func:`retarget.contacts.source_ground`), from its :func:`foot_tracks`
    ``(F, K + 1, 3)`` and its contact state ``(F, E)``."""
    return source_ground(_tracked_feet(rig), tracks, contact, np.array([0]))


def _tracked_feet(rig: Rig):
    """The rig's :class:`retarget.contacts.Feet` whose source joints are the columns of :func:`foot_tracks`."""
    return replace(rig.feet, source_joints=np.arange(1, len(rig.feet.source_joints) + 1))


def hips_height(rig: Rig, source_hips: np.ndarray, source_ground: float, ground: float) -> np.ndarray:
    """The root effector joint's (the hips') goal height ``(F,)``, metres, from the source root effector joint's
    heights ``source_hips`` ``(F,)``, the source's ground (:func:`retarget.contacts.source_ground`) and the
    target's (:func:`clip_ground`), metres.

    The source hips' height above its ankles' standing height on its ground (found from its contacts, whatever its
    rest and whether or not it has toes) scaled by :func:`height_ratio` (the ratio of the two standing hip heights
    measured from the ankles, :attr:`retarget.alignment.Alignment.source_leg_length`, or the thighs' and shins'
    when that is larger), above the target ankles' standing height, the same ground as the foot goals'
    (:func:`retarget.contacts.foot_heights`), so a straight source leg gives a straight target leg. With no ankle
    mapped onto an ankle: the hips' height above the source's ground scaled by the ratio of the two standing
    rests' hip heights.
    """
    a, effs = rig.alignment, rig.effectors
    ankles = ankle_pairs(effs, rig.source_labels, rig.target_labels)
    s_rest = rig.source_reference.standing_rest.rest_positions()
    t_rest = rig.target_reference.standing_rest.rest_positions()
    # a toeless target stands on its sole, below its lowest joint (retarget.alignment.Alignment.target_sole)
    s_low, t_low = s_rest[rig.source_body, 1].min(), t_rest[rig.target_body, 1].min() - a.target_sole
    if ankles:
        s, t = np.array(ankles).T
        s_clear, t_clear = float(np.mean(s_rest[s, 1] - s_low)), float(np.mean(t_rest[t, 1] - t_low))
        return ground + t_clear + height_ratio(rig) * (source_hips - source_ground - s_clear)
    s_h = s_rest[effs.source_joints[effs.root], 1] - s_low
    t_h = t_rest[effs.target_joints[effs.root], 1] - t_low
    ratio = t_h / s_h if s_h > 1e-6 and t_h > 1e-6 else a.scale
    return ground + ratio * (source_hips - source_ground)


def leg_ratio(rig: Rig) -> float:
    """The target's legs over the source's, each from the thigh joint to the ankle along the chain (thigh and shin,
    :func:`legs`), averaged over the legs; the alignment's scale (the standing hips' heights' ratio,
    :attr:`retarget.alignment.Alignment.scale`) without such legs. (Horizontal motion keeps the alignment's scale:
    the legs' ratio there left CMU's feet farther from their place under the character's hips, 3.7% of a leg
    against 3.3%, and bent the walk onto the robot 2.0 degrees against 1.8.)"""
    found = legs(rig)
    if not found:
        return rig.alignment.scale
    return float(np.mean([g.reach for g in found]) / np.mean([g.source_reach for g in found]))


def height_ratio(rig: Rig) -> float:
    """Heights above the ground (the hips', a lifted foot's) scale by the standing hips' heights' ratio, but never
    by less than the legs' (:func:`leg_ratio`): a target whose hips sit lower above its thighs than the source's,
    relative to its legs, would otherwise bend its knees more than the source does. Where its legs cannot reach
    that high the hips give way (:func:`hips_give_way`)."""
    return max(rig.alignment.scale, leg_ratio(rig))


def legs(rig: Rig) -> list[Leg]:
    """Each target leg whose ankle has an effector (the thigh role's joint, the effector on the foot role's
    joint) and whose source has a thigh, with both chains' hip-to-ankle lengths."""
    roles, src_roles, effs, out = rig.target_labels.roles, rig.source_labels.roles, rig.effectors, []
    for side in ("left", "right"):
        hip, ankle, s_hip = roles.get(f"{side}_thigh"), roles.get(f"{side}_foot"), src_roles.get(f"{side}_thigh")
        hits = [k for k in effs.feet if int(effs.target_joints[k]) == ankle]
        if hip is None or ankle is None or s_hip is None or not hits:
            continue
        reach = chain_length(rig.target, ankle, hip)
        s_reach = chain_length(rig.source, int(effs.source_joints[hits[0]]), s_hip)
        if reach > 0 and s_reach > 0:
            out.append(Leg(int(hip), hits[0], reach, int(s_hip), s_reach))
    return out


def build_margin(rig: Rig) -> float:
    """Fraction of a leg, ``[0, BUILD_MARGIN]``: how much lower the target's hips joint sits above its hip joints'
    midpoint than the source's, each in its standing rest and in its own legs (:func:`legs`). The feet measured from
    the hips joint (issue 15's figure) need the target's legs that much straighter than the source's: CMU's Hips sit
    12.1% of a leg above its hip joints, the sample character's 7.7% (with :data:`OWN_MARGIN` alone CMU's feet were
    3.3% of a leg off under the character's hips joint, 2.8% with this; bone directions 4.3 -> 4.7 degrees from
    the source's). Zero where the target's sits higher (the sample robot's pelvis, 18%: only bending its knees more
    than the source's brings its feet nearer, see docs/quality.md) and on the source's own legs."""
    found = legs(rig)
    if len(found) < 2:
        return 0.0
    effs = rig.effectors
    s_rest = rig.source_reference.standing_rest.rest_positions()
    t_rest = rig.target_reference.standing_rest.rest_positions()
    s_root, t_root = effs.source_joints[effs.root], effs.target_joints[effs.root]
    s_leg, t_leg = np.mean([g.source_reach for g in found]), np.mean([g.reach for g in found])
    s_up = (s_rest[s_root, 1] - s_rest[[g.source_hip for g in found], 1].mean()) / s_leg
    t_up = (t_rest[t_root, 1] - t_rest[[g.hip for g in found], 1].mean()) / t_leg
    return float(np.clip(s_up - t_up, 0.0, BUILD_MARGIN))


def hips_give_way(rig: Rig, root_goal, rot_goal, pos_goal, src_pos, fps: float) -> np.ndarray:
    """Metres ``(F,)`` to lower the hips goal by so that both ankle goals are reachable, softly.

    A leg's hip joint is where the root effector's goal (position ``root_goal`` ``(F, 3)``, rotation from
    ``rot_goal`` ``(F, E, 4)``) carries it; ``D`` its distance to the ankle goal (``pos_goal`` ``(F, E, 3)``)
    and ``R`` the leg's length. The distance the leg is asked to span is eased onto ``R``
    (:func:`soft_reach`), but never below the source leg's own extension (``src_pos``, ``(F, J_source, 3)``)
    plus ``OWN_MARGIN`` and :func:`build_margin`, times ``R``: a leg no straighter than the source's is left alone.
    The hips come down by what that takes, vertically, so the feet keep their goals (the hips give way before the
    feet). The larger of the two legs' drops is taken, then spread over ``REACH_SMOOTHING`` seconds, so the knee
    straightens smoothly and never snaps."""
    found = legs(rig)
    f = len(root_goal)
    if not found:
        return np.zeros(f)
    effs, tgt = rig.effectors, rig.target
    margin = OWN_MARGIN + build_margin(rig)
    ref = tgt.forward_kinematics(tgt.rest_translations, rig.alignment.reference_rotations)
    t_root = effs.target_joints[effs.root]
    turn = quat_multiply(rot_goal[:, effs.root], quat_conjugate(matrix_to_quat(ref[t_root, :3, :3])))
    drops = []
    for leg in found:
        h = root_goal + quat_rotate(turn, ref[leg.hip, :3, 3] - ref[t_root, :3, 3])
        d = pos_goal[:, leg.ankle] - h
        flat = np.linalg.norm(d[:, [0, 2]], axis=-1)
        dist = np.linalg.norm(d, axis=-1)
        own = np.linalg.norm(src_pos[:, effs.source_joints[leg.ankle]] - src_pos[:, leg.source_hip], axis=-1)
        own = own / leg.source_reach
        want = np.maximum(soft_reach(dist, leg.reach), np.minimum(dist, (own + margin) * leg.reach))
        want = np.maximum(want, flat)  # a goal too far sideways is not reached by lowering the hips
        drops.append(np.maximum(-d[:, 1] - np.sqrt(np.maximum(want**2 - flat**2, 0.0)), 0.0))
    return spread_drop(np.max(drops, axis=0), fps)


def chain_goals(
    effectors: EffectorMap, posed: np.ndarray, src_pos: np.ndarray, root_goal: np.ndarray, legs: list[int],
    scale: float,
) -> np.ndarray:  # fmt: skip
    """Position goals ``(F, E, 3)`` (target world) that follow the target's own proportions: where the effector
    joints are when the target takes the rotations copied from the source (``posed`` ``(F, J, 3)``: its joints'
    world positions in that pose, metres) with its root effector's joint on ``root_goal`` ``(F, 3)``.

    Lengths are the target's, directions the source's, and bones the source lacks (a zero-length joint, an
    unmapped spine joint) keep their reference pose, so every goal is reachable. The legs' effectors ``legs``
    are the exception: ``scale`` is their own length ratio, so their goals are the source's offsets from the root
    (``src_pos`` ``(F, J_source, 3)``), scaled, which keeps the source's stride and contacts.
    """
    t_idx, s_idx, e_root = effectors.target_joints, effectors.source_joints, effectors.root
    out = posed[:, t_idx] + (root_goal - posed[:, t_idx[e_root]])[:, None]
    if legs:
        offset = src_pos[:, s_idx[legs]] - src_pos[:, s_idx[e_root], None]
        out[:, legs] = root_goal[:, None] + scale * offset
    return out


def leg_effectors(target: Skeleton, effectors: EffectorMap) -> set[int]:
    """Effectors on the chains from the root effector's joint down to the feet."""
    root_joint = int(effectors.target_joints[effectors.root])
    chain_joints: set[int] = set()
    for k in effectors.feet:
        chain = target.chain(int(effectors.target_joints[k]), root_joint)
        chain_joints.update(j for j in chain if j != root_joint)
    return {e for e, j in enumerate(effectors.target_joints) if int(j) in chain_joints}


def copy_rotations(
    target: Skeleton, reference_rotations: np.ndarray, target_joints: np.ndarray, rot_goal: np.ndarray
) -> np.ndarray:
    """Target local rotations ``(F, J, 4)`` whose mapped joints (``target_joints`` ``(E,)``) take their goal's
    world rotation (``rot_goal`` ``(F, E, 4)``, world xyzw; a joint mapped twice takes its first), the others
    their reference pose's (``reference_rotations`` ``(J, 4)`` local): a direct copy."""
    f = len(rot_goal)
    local = np.broadcast_to(reference_rotations, (f, target.num_joints, 4)).copy()
    world = np.empty_like(local)
    goal_of = np.full(target.num_joints, -1)
    for e, j in enumerate(target_joints):
        if goal_of[j] < 0:
            goal_of[j] = e
    base = matrix_to_quat(target.skeleton_to_world[:3, :3])
    for level in target._levels:
        p = target.parents[level]
        parent_world = np.where(p[None, :, None] >= 0, world[:, np.maximum(p, 0)], base)
        world[:, level] = quat_multiply(parent_world, local[:, level])
        mapped = goal_of[level] >= 0
        if np.any(mapped):
            js = level[mapped]
            world[:, js] = rot_goal[:, goal_of[js]]
            local[:, js] = quat_multiply(quat_conjugate(parent_world[:, mapped]), world[:, js])
    return local


def skeleton_space(target: Skeleton, goals: Goals) -> tuple[np.ndarray, np.ndarray]:
    """Goal positions ``(F, E, 3)`` and rotations ``(F, E, 4)`` in ``target``'s skeleton space, where the
    solver works."""
    inv = np.linalg.inv(target.skeleton_to_world)
    return transform_points(inv, goals.positions), quat_multiply(matrix_to_quat(inv[:3, :3]), goals.rotations)


def root_start(target: Skeleton, joint: int, goal: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """The root's local translation ``(3,)`` putting ``joint`` (the root effector's) on its world ``goal``
    ``(3,)`` when ``target`` takes the local ``rotations`` ``(J, 4)``."""
    root = int(np.flatnonzero(target.parents < 0)[0])
    world = target.forward_kinematics(target.rest_translations, rotations)
    shift = goal - world[joint, :3, 3]
    trans = target.rest_translations[root].copy()
    inv_rot = np.linalg.inv(target.skeleton_to_world[:3, :3])
    return trans + inv_rot @ shift


def spread_drop(drop: np.ndarray, fps: float) -> np.ndarray:
    """A per-frame drop ``(F,)`` spread over ``REACH_SMOOTHING`` seconds: each frame's drop reaches its neighbours
    (a running maximum) before a Gaussian smooths it, so the result is smooth and nowhere much smaller."""
    width = max(1, int(round(REACH_SMOOTHING * fps)))
    if len(drop) < 2 or not np.any(drop > 0):
        return drop
    padded = np.concatenate([np.repeat(drop[:1], width, 0), drop, np.repeat(drop[-1:], width, 0)])
    return gaussian_filter(np.lib.stride_tricks.sliding_window_view(padded, 2 * width + 1).max(axis=1), width / 2)


def soft_reach(dist: np.ndarray, reach: float) -> np.ndarray:
    """The distance a leg of length ``reach`` is asked to span for a goal ``dist`` away (metres, any shape):
    ``dist`` up to ``SOFT_REACH * reach``, then eased onto ``reach`` (``R - (R - s) exp(-(D - s) / (R - s))``,
    ``s = SOFT_REACH * R``), continuous in value and slope: the knee straightens smoothly, never fully."""
    s = SOFT_REACH * reach
    return np.where(dist > s, reach - (reach - s) * np.exp(-(dist - s) / max(reach - s, 1e-12)), dist)


def chain_length(skeleton: Skeleton, joint: int, ancestor: int) -> float:
    """Metres: the bone lengths from ``joint`` up to ``ancestor`` (0 when ``ancestor`` is not above it)."""
    chain = skeleton.chain(int(joint), int(ancestor))
    if chain[-1] != ancestor:
        return 0.0
    return float(sum(skeleton.bone_lengths[j] for j in chain[:-1]))
