"""The fixed part of a retarget: what one source skeleton onto one target skeleton with one config is, built once.

:func:`build_rig` finds it (reference poses, labels, the effector map, rest alignment, which effectors are feet,
the ground); the goals (:mod:`retarget.goals`), the contacts (:mod:`retarget.contacts`), the post-solve steps
and the report (:mod:`retarget.report`) are functions of the frozen :class:`Rig` it returns and of arrays, so
each can be called and tested on its own. :class:`retarget.pipeline.Retargeter` adds the solver to it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from retarget.alignment import Alignment, align_rest
from retarget.config import Config
from retarget.contacts import Feet, foot_effectors
from retarget.errors import ConfigError
from retarget.humanoid import Labels, Reference, label_skeleton, reference_pose
from retarget.skeleton import Skeleton

if TYPE_CHECKING:
    from retarget.io.mjcf import RobotModel


def _frozen(a, dtype) -> np.ndarray:
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class EffectorMap:
    """The effectors: which target joint follows which source joint, and how.

    Attributes:
        target_joints: ``(E,)`` target joint indices.
        source_joints: ``(E,)`` source joint indices.
        names: ``(E,)`` effector labels (for reports and plots).
        targets, sources: ``(E,)`` the target and source joint names as the config gives them.
        offsets: ``(E, 3)`` effector points in their target joints' frames, metres.
        position_weights: ``(E,)`` (0: an orientation-only effector).
        orientation_weights: ``(E, 3)`` per axis (all 0: a position-only effector).
        root: the effector carrying the root motion (an index into the effectors).
        feet: the effectors on feet (:func:`retarget.contacts.foot_effectors`), in order; none on a robot bolted
            to the world (:attr:`Rig.fixed_base`).
    """

    target_joints: np.ndarray
    source_joints: np.ndarray
    names: tuple[str, ...]
    targets: tuple[str, ...]
    sources: tuple[str, ...]
    offsets: np.ndarray
    position_weights: np.ndarray
    orientation_weights: np.ndarray
    root: int
    feet: tuple[int, ...] = ()

    def __len__(self) -> int:
        return len(self.target_joints)

    @property
    def pairs(self) -> list[tuple[int, int]]:
        """``(target joint, source joint)`` of every effector."""
        return list(zip(self.target_joints.tolist(), self.source_joints.tolist(), strict=True))


def effector_map(source: Skeleton, target: Skeleton, config: Config) -> EffectorMap:
    """The :class:`EffectorMap` of a resolved ``config`` (no feet yet: they need the alignment's leg length). The
    root effector is the config's ``[retarget] root_joint``'s, else the one nearest the target's root."""
    effs = config.effectors
    if not effs:
        raise ConfigError(config.path, "effector", "no effectors: map at least one source joint")
    target_joints = _frozen([target.index(e.target) for e in effs], np.int64)
    name = config.retarget.root_joint
    if name is not None:
        hits = np.flatnonzero(target_joints == target.index(name))
        if not len(hits):
            raise ConfigError(config.path, "retarget.root_joint", f"{name!r} has no effector")
        root = int(hits[0])
    else:
        root = int(np.argmin(target.depth[target_joints]))
        _warn_limb_root(target, int(target_joints[root]), effs[root].label, config.path)
    return EffectorMap(
        target_joints=target_joints,
        source_joints=_frozen([source.index(e.source) for e in effs], np.int64),
        names=tuple(e.label for e in effs),
        targets=tuple(e.target for e in effs),
        sources=tuple(e.source for e in effs),
        offsets=_frozen([e.offset for e in effs], np.float64),
        position_weights=_frozen([e.position_weight for e in effs], np.float64),
        orientation_weights=_frozen([e.orientation_weights for e in effs], np.float64),
        root=root,
    )


def _warn_limb_root(target: Skeleton, joint: int, label: str, path: str) -> None:
    """Warn when the root motion would follow a limb: the effector nearest the root (``joint``, no
    ``[retarget] root_joint`` given) carries fewer than half the target's joints below it (a hand, a foot: not the
    hips), so the whole body floats to follow it while nothing holds the hips or the feet."""
    if 2 * (len(target.descendants[joint]) + 1) < target.num_joints:
        import warnings

        warnings.warn(
            f"{path or 'config'}: the root motion follows effector {label!r} ({target.names[joint]}), a limb's "
            "joint: the body floats to reach it; map the hips and the feet, or set [retarget] root_joint",
            stacklevel=3,
        )


@dataclass(frozen=True, eq=False)
class Rig:
    """One source skeleton, one target skeleton and one config, as every per-clip step uses them.

    Attributes:
        config: the config, resolved against both skeletons (:meth:`retarget.config.Config.resolve`).
        source_rest, target_rest: the skeletons as given (the target's is a robot's
            :class:`~retarget.io.mjcf.RobotSkeleton` for a robot).
        source_reference, target_reference: their reference poses (:func:`retarget.humanoid.reference_pose`).
        source_labels, target_labels: the humanoid labels of the reference skeletons.
        source_body, target_body: joint indices of the bodies (the joints that stand on the floor's level when
            lowest: no ground root bone, no IK helpers).
        effectors: the effector map, feet included.
        alignment: heading, reference rotations, scale and leg lengths (:func:`retarget.alignment.align_rest`).
        feet: the foot effectors' clearances and legs (:class:`retarget.contacts.Feet`).
        ground: the ground's height in the target world, metres (:func:`ground_height`); a clip's goals may put it
            elsewhere (:attr:`shared_ground`, :func:`retarget.goals.clip_ground`).
        shared_ground: whether the target's ground is only its file's convention (a rest rooted at the hips, BVH
            style: the ground at height 0, :func:`ground_height`) and the source's rest is rooted at its hips as
            well: the two files then share the convention, and on the source's own legs the target's ground is the
            source's, found from the clip's contacts, scaled (a clip onto its own skeleton stands where it stood).
        robot: a robot target's model (:class:`retarget.io.mjcf.RobotModel`), else ``None``.
    """

    config: Config
    source_rest: Skeleton
    target_rest: Skeleton
    source_reference: Reference
    target_reference: Reference
    source_labels: Labels
    target_labels: Labels
    source_body: np.ndarray
    target_body: np.ndarray
    effectors: EffectorMap
    alignment: Alignment
    feet: Feet
    ground: float
    shared_ground: bool = False
    robot: RobotModel | None = None

    @property
    def source(self) -> Skeleton:
        """The source skeleton in its reference pose (what goals are measured against)."""
        return self.source_reference.skeleton

    @property
    def target(self) -> Skeleton:
        """The target skeleton in its reference pose (what is solved)."""
        return self.target_reference.skeleton

    @property
    def fixed_base(self) -> bool:
        """Whether the target is a robot bolted to the world (no free joint): its root cannot move or turn, the
        goals follow the source's motion about its hips (:func:`retarget.robot_motion.pinned_motion`) and no
        effector is a foot."""
        return self.robot is not None and self.robot.fixed_base

    @property
    def robot_floor(self) -> float:
        """A robot target's floor in the target world: :attr:`ground` less the height of its lowest joint above
        its soles at rest (MuJoCo's z = 0 by default), metres."""
        lowest = float(self.target_rest.rest_positions()[:, 1].min())
        return self.ground - (lowest - self.robot.sole_height)


def build_rig(
    source: Skeleton, target: Skeleton, config: Config,
    source_reference: Reference | None = None, target_reference: Reference | None = None,
) -> Rig:  # fmt: skip
    """The :class:`Rig` of ``source`` onto ``target`` with ``config``; ``source_reference``,
    ``target_reference``: each skeleton's reference pose (default: found from its rest,
    :func:`retarget.humanoid.reference_pose`)."""
    resolved = config.resolve(source, target)
    src_ref = source_reference or reference_pose(source, None, rest_choice(config.source))
    tgt_ref = target_reference or reference_pose(target, None, target_choice(target, config))
    src, tgt = src_ref.skeleton, tgt_ref.skeleton
    src_labels, tgt_labels = label_skeleton(src), label_skeleton(tgt)
    source_body = _frozen(src_labels.body or range(src.num_joints), np.int64)
    target_body = _frozen(tgt_labels.body or range(tgt.num_joints), np.int64)
    effs = effector_map(src, tgt, resolved)
    pairs = effs.pairs
    scale = resolved.retarget.scale
    ankles = ankle_pairs(effs, src_labels, tgt_labels)
    alignment = align_rest(src, tgt, pairs, pairs[effs.root], None if scale == "auto" else float(scale),
                           (src_ref.standing_rest, tgt_ref.standing_rest),
                           (tuple(source_body.tolist()), tuple(target_body.tolist())),
                           ankles[0] if ankles else (None, None), (src_labels, tgt_labels))  # fmt: skip
    s_rest = src_ref.standing_rest.rest_positions()
    robot = getattr(target, "robot", None)
    # none on a robot bolted to the world, whose feet are not planted on a floor its hips cannot follow
    fixed = robot is not None and robot.fixed_base
    feet = () if fixed else foot_effectors(s_rest, source_body, effs.source_joints, alignment.source_leg_length)
    effs = replace(effs, feet=feet)
    ground = ground_height(resolved, target, tgt, tgt_labels, target_body, alignment.target_leg_length, robot,
                           alignment.target_sole)  # fmt: skip
    shared = (
        resolved.retarget.ground is None
        and robot is None
        and rooted_at_hips(tgt.rest_positions(), tgt_labels, target_body, alignment.target_leg_length)
        and rooted_at_hips(src.rest_positions(), src_labels, source_body, alignment.source_leg_length)
    )
    t_rest = tgt_ref.standing_rest.rest_positions()
    foot_set = Feet.of(effs.source_joints, effs.target_joints, feet, s_rest, t_rest, source_body, target_body,
                       alignment.source_leg_length, alignment.target_leg_length, alignment.target_sole,
                       [s for s, _ in ankles])  # fmt: skip
    return Rig(resolved, source, target, src_ref, tgt_ref, src_labels, tgt_labels, source_body, target_body, effs,
               alignment, foot_set, ground, bool(shared), robot)  # fmt: skip


def ankle_pairs(effectors: EffectorMap, source_labels: Labels, target_labels: Labels) -> list[tuple[int, int]]:
    """``(source, target)`` joints of the effectors that map a source ankle (the ``foot`` role) onto the
    target's ankle."""
    out = []
    for side in ("left", "right"):
        s, t = source_labels.roles.get(f"{side}_foot"), target_labels.roles.get(f"{side}_foot")
        if s is not None and any(a == s and b == t for b, a in effectors.pairs):
            out.append((s, t))
    return out


def ground_height(
    config: Config, target_rest: Skeleton, target: Skeleton, labels: Labels, body: np.ndarray, leg: float,
    robot: RobotModel | None, sole: float = 0.0,
) -> float:  # fmt: skip
    """The ground's height in the target world, metres: the config's; for a robot, as high above the floor
    (MuJoCo's z = 0) as its lowest joint is above the model's soles at rest; else the target's lowest body joint
    in its reference pose ``target`` (``body`` its body joints) less ``sole`` (a toeless target's ground lies
    below its ankles, :attr:`retarget.alignment.Alignment.target_sole`), except for a rest rooted at the hips
    (BVH style: the hips at the origin, the feet below it, ``leg`` the target's leg length), whose file puts the
    ground at height 0."""
    if config.retarget.ground is not None:
        return float(config.retarget.ground)
    if robot is not None:
        return float(target_rest.rest_positions()[:, 1].min()) - robot.sole_height
    pos = target.rest_positions()
    if rooted_at_hips(pos, labels, body, leg):
        return 0.0
    return float(pos[body, 1].min()) - sole


def rooted_at_hips(positions: np.ndarray, labels: Labels, body: np.ndarray, leg: float) -> bool:
    """Whether a rest (joint positions ``(J, 3)``, Y up, metres; ``labels`` its labels, ``body`` its body
    joints, ``leg`` its leg length in metres) is rooted at the hips, BVH style: the hips at height 0 and the feet
    below them, so that its file's motion puts the ground at height 0."""
    hips = labels.roles.get("hips")
    lowest = float(positions[body, 1].min())
    return hips is not None and leg > 0 and abs(positions[hips, 1]) < 0.1 * leg and lowest < -0.5 * leg


def rest_choice(side) -> str:
    """A config side's reference choice usable without motion (a frame needs the clip)."""
    return side.reference if isinstance(side.reference, str) else "auto"


def target_choice(target: Skeleton, config: Config | None) -> str:
    """The target's reference choice: the config's (rest only); a robot's is its model's own pose (``qpos0``),
    which its joint ranges, its qpos and its sole height are measured from."""
    choice = rest_choice(config.target) if config else "auto"
    return "rest" if choice == "auto" and getattr(target, "robot", None) is not None else choice
