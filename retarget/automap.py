"""Joint matching by name and topology: which source joint drives which target joint, for ``retarget map``.

Each skeleton is labelled with canonical humanoid **roles** (``hips``, ``chest``, ``head``, ``left_thigh``,
``right_hand``, ...) by :func:`retarget.humanoid.label_skeleton` (limbs from topology, sides from the reference
pose's geometry, parts from names), then the roles found in both are paired: a role only ever pairs with the
same role, so a limb is never mapped onto another limb. Pass each skeleton in its reference pose
(:func:`retarget.humanoid.reference_pose`) when its rest pose does not stand.

Spine and neck joints are paired along their chains: bottom with bottom and top (the chest) with top; the joints
in between by their relative position along the chain, so a 3-joint spine maps onto a 2-joint one without a
forced pair. A source joint in between that never turns in the motion (a bone split in two by a joint that never
bends) only repeats its parent's turn: it pairs last, and only with a target joint at its very place along the
chain (:data:`STILL_GAP`; onto its own skeleton, with itself), so it never takes a target joint from the source
joint that bends there, nor holds a target joint that the source's own bend should turn.

Example::

    mapping = auto_map(source_skeleton, target_skeleton)
    for m in mapping.matches:
        print(m.role, m.source, m.target)
    config = default_config(mapping, source_skeleton, target_skeleton)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retarget.animation import Animation
from retarget.config import Config, EffectorConfig, RetargetConfig
from retarget.constraints.presets import hinged
from retarget.humanoid import REQUIRED, ROLE_ORDER, Labels, label_skeleton, role_kind, still_joints
from retarget.skeleton import Skeleton

DEFAULT_WEIGHTS: dict[str, tuple[float, float]] = {
    "hips": (1.0, 1.0),
    "spine": (0.0, 0.3),
    "chest": (0.2, 0.5),
    "neck": (0.0, 0.3),
    "head": (1.0, 1.0),
    "clavicle": (0.0, 0.3),
    "upper_arm": (0.0, 0.5),
    "forearm": (0.3, 0.5),
    "hand": (1.0, 1.0),
    "thigh": (0.0, 0.5),
    "shin": (0.3, 0.5),
    "foot": (1.0, 1.0),
    "toe": (0.5, 0.3),
}
"""Role (without side or chain index) -> (position_weight, orientation_weight) of its effector.

End effectors (hands, feet, head) follow position and orientation fully; so do the hips, whose effector carries
the root motion. Intermediate joints are orientation-heavy with low weights: their scaled source positions need
not be reachable on other proportions, while bone directions always are. Every depth falloff is left at 1, so
the hand and foot goals still pull the bones above the elbows and knees."""

HINGE_ARM_WEIGHTS: dict[str, tuple[float, float]] = {"upper_arm": (0.3, 0.0), "forearm": (3.0, 0.0)}
"""The arm's links on a target whose elbows are hinges (a robot's, or the preset's on a skeleton whose joints are
split by axis, :func:`retarget.constraints.presets.hinged`): no orientation goals, the elbow held at its place
instead. A copied turn carries the source upper arm's twist about its bone, which puts a one-axis elbow's bend
off the source's; the elbow's place does not (with :data:`DEFAULT_WEIGHTS` CMU's arms on the sample robot came
out 8 to 10 degrees off the source's, the preset's elbow hinges turning the copied pose 34 degrees on average;
0.5 to 1.0 with these)."""

# --- pairing two skeletons -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class JointMatch:
    """One role found in both skeletons: the source joint that drives the target joint (names, or paths when a
    name is not unique)."""

    role: str
    source: str
    target: str


@dataclass(frozen=True)
class Mapping:
    """The result of :func:`auto_map`.

    Attributes:
        matches: the matched roles, hips and trunk first, then legs and arms (:data:`ROLE_ORDER`).
        unmatched_source, unmatched_target: every joint of each skeleton that drives or receives nothing.
        source_only, target_only: roles found in one skeleton but not the other (``left_toe`` on a robot
            without toes).
        missing: required body parts (:data:`retarget.humanoid.REQUIRED`) not matched.
        target_humanoid, source_humanoid: whether two legs were found in each.
        target_hinged: whether the humanoid preset gives the target hinged knees and elbows
            (:func:`retarget.constraints.presets.hinged`, from the same labels).
    """

    matches: tuple[JointMatch, ...]
    unmatched_source: tuple[str, ...]
    unmatched_target: tuple[str, ...]
    source_only: tuple[str, ...] = ()
    target_only: tuple[str, ...] = ()
    missing: tuple[str, ...] = ()
    target_humanoid: bool = True
    source_humanoid: bool = True
    target_hinged: bool = False

    def problem(self) -> str | None:
        """Why the map is not a whole humanoid map (one line), or ``None`` when every required part matched."""
        if not self.target_humanoid:
            return "the target is not a humanoid skeleton (no two legs below a spine found): map its joints in a config"
        if not self.source_humanoid:
            return "the source is not a humanoid skeleton (no two legs below a spine found): map its joints in a config"
        if self.missing:
            roles = ", ".join(REQUIRED[m] for m in self.missing)
            return f"no joint for the {', '.join(self.missing)} (roles {roles}): map it in a config"
        return None

    def get(self, role: str) -> JointMatch | None:
        return next((m for m in self.matches if m.role == role), None)

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(m.role for m in self.matches)


def auto_map(
    source: Skeleton, target: Skeleton, labels: tuple[Labels, Labels] | None = None, motion: Animation | None = None
) -> Mapping:
    """Match source joints to target joints by humanoid role (see the module docstring); ``labels`` are the
    two skeletons' labels when already known; ``motion``: the source's clip, when there is one (its spine and
    neck joints that never turn pair last, :func:`_still`)."""
    src, tgt = labels if labels is not None else (label_skeleton(source), label_skeleton(target))
    still = _still(motion, src.spine[1:-1] + src.neck[1:]) if motion is not None else frozenset()
    pairs: dict[str, tuple[int, int]] = {}
    for role in ROLE_ORDER:
        if role in src.roles and role in tgt.roles:
            pairs[role] = (src.roles[role], tgt.roles[role])
    spine = _pair_chain(src.spine, tgt.spine, src.fraction, tgt.fraction, "spine", "chest", still)
    neck = _pair_chain(src.neck, tgt.neck, src.fraction, tgt.fraction, "neck", None, still)
    rows = [(role, *pairs[role]) for role in ("hips",) if role in pairs]
    rows += sorted(spine, key=lambda r: tgt.spine.index(r[2])) + sorted(neck, key=lambda r: tgt.neck.index(r[2]))
    for role in ROLE_ORDER:
        if role in pairs and role != "hips":
            rows.append((role, *pairs[role]))
            # segment bones continuing the bone on both sides (Rigify's .001) pair in order
            segs = zip(src.segments.get(role, ()), tgt.segments.get(role, ()), strict=False)
            rows += [(f"{role}_{k}", s, t) for k, (s, t) in enumerate(segs, start=2)]
    ordered: list[tuple[str, int, int]] = []
    for role, s, t in rows:
        if not any(s == os or t == ot for _, os, ot in ordered):
            ordered.append((role, s, t))
    matches = tuple(JointMatch(role, _ref(source, s), _ref(target, t)) for role, s, t in ordered)
    used_s = {s for _, s, _ in ordered}
    used_t = {t for _, _, t in ordered}
    return Mapping(
        matches,
        tuple(_ref(source, j) for j in range(source.num_joints) if j not in used_s),
        tuple(_ref(target, j) for j in range(target.num_joints) if j not in used_t),
        tuple(r for r in ROLE_ORDER if r in src.roles and r not in tgt.roles),
        tuple(r for r in ROLE_ORDER if r in tgt.roles and r not in src.roles),
        tuple(part for part, role in REQUIRED.items() if not any(m.role == role for m in matches)),
        tgt.humanoid,
        src.humanoid,
        hinged(tgt),
    )


def _pair_chain(src: tuple[int, ...], tgt: tuple[int, ...], src_frac: dict[int, float], tgt_frac: dict[int, float],
                name: str, top: str | None, still: frozenset[int]) -> list[tuple[str, int, int]]:  # fmt: skip
    """Pair two chains: bottom with bottom, top with top (when ``top`` names that role), the rest by position
    (``src_frac``, ``tgt_frac``: relative arc length along each chain); source joints in ``still`` last, and only
    onto a target joint within :data:`STILL_GAP` of their place.

    Middle roles are named by the target joint's place in its chain: ``spine_2`` is the second target spine joint.
    """
    if not src or not tgt:
        return []
    out: list[tuple[str, int, int]] = []
    s_mid, t_mid = list(src), list(tgt)
    if top is not None:
        out.append((top, src[-1], tgt[-1]))
        s_mid, t_mid = s_mid[:-1], t_mid[:-1]
    if s_mid and t_mid:
        out.append((name, s_mid[0], t_mid[0]))
        s_mid, t_mid = s_mid[1:], t_mid[1:]
    # the remaining joints: the source's that turn first, then nearest relative position first, keeping both
    # chains' order
    options = sorted((s in still, abs(src_frac[s] - tgt_frac[t]), i, k) for i, s in enumerate(s_mid)
                     for k, t in enumerate(t_mid))  # fmt: skip
    chosen: list[tuple[int, int]] = []
    for is_still, gap, i, k in options:
        if gap <= (STILL_GAP if is_still else 0.25) and all((i - ci) * (k - ck) > 0 for ci, ck in chosen):
            chosen.append((i, k))
    for i, k in sorted(chosen):
        out.append((f"{name}_{tgt.index(t_mid[k]) + 1}", s_mid[i], t_mid[k]))
    return out


STILL_GAP = 0.02
"""Fraction of a chain's length: a source joint that never turns pairs only with a target joint this near its
place along the chain (its own, on a clip onto its own skeleton or a re-expression of it)."""

STILL_FRAMES = 512
"""At most this many frames, spread over the clip, are read to tell whether a joint turns (:func:`_still`)."""


def _still(motion: Animation, joints: tuple[int, ...]) -> frozenset[int]:
    """Which of ``joints`` never turn from their rest's in ``motion`` (:func:`retarget.humanoid.still_joints`), on
    up to :data:`STILL_FRAMES` frames spread over the clip; none of a motion of one frame (a rest pose says nothing
    of what turns)."""
    if motion.num_frames < 2 or not joints:
        return frozenset()
    frames = np.unique(np.linspace(0, motion.num_frames - 1, min(motion.num_frames, STILL_FRAMES)).astype(int))
    return still_joints(motion.at(frames).rotations, motion.skeleton.rest_rotations, joints)


PASSIVE_MAX_DEG = 45.0
"""Degrees: a free target joint copies the free source joint whose direction is nearest to its own in the aligned
reference poses, when within this angle (:func:`passive_pairs`)."""


def passive_pairs(
    source: Skeleton, target: Skeleton, pairs: list[tuple[int, int]], source_positions: np.ndarray,
    target_positions: np.ndarray,
) -> list[tuple[int, int]]:  # fmt: skip
    """``(target, source)`` joints below mapped ``pairs`` that nothing maps and with no mapped joint below them
    (the fingers of two hands): matched child by child by structure, never by name, so a renamed skeleton pairs
    the same joints.

    Below each matched pair, each free target child takes the free source child whose direction from their
    parents is nearest (nearest pairs first, within :data:`PASSIVE_MAX_DEG`), and their children are matched
    in turn. A child's direction is that of its subtree's centroid from the parent; a zero-length leaf has none,
    and pairs only when it is the one child left on both sides (CMU's ``LThumb``).

    Args:
        source, target: the skeletons; ``pairs``: ``(target joint, source joint)`` mapped pairs.
        source_positions: ``(J_s, 3)`` world positions of the source's reference pose turned onto the target's
            heading; target_positions: ``(J_t, 3)`` those of the target's aligned reference pose (its mapped
            bones pointing like the source's, :func:`retarget.alignment.align_rest`). Metres.
    """
    mapped_t, mapped_s = {t for t, _ in pairs}, {s for _, s in pairs}

    def direction(skel: Skeleton, pos: np.ndarray, parent: int, child: int) -> np.ndarray | None:
        sub = [child, *skel.descendants[child]]
        d = pos[sub].mean(axis=0) - pos[parent]
        n = np.linalg.norm(d)
        return d / n if n > 1e-9 else None

    out: list[tuple[int, int]] = []
    stack = list(pairs)
    cos_max = np.cos(np.radians(PASSIVE_MAX_DEG))
    while stack:
        t, s = stack.pop()
        free_s = [(c, direction(source, source_positions, s, c)) for c in source.children[s] if c not in mapped_s]
        free_t = [(c, direction(target, target_positions, t, c)) for c in target.children[t]
                  if c not in mapped_t and not mapped_t & target.descendants[c]]  # fmt: skip
        options = sorted((-float(np.dot(dt, ds)), ct, cs) for ct, dt in free_t for cs, ds in free_s
                         if dt is not None and ds is not None)  # fmt: skip
        used_t: set[int] = set()
        used_s: set[int] = set()
        for neg_cos, ct, cs in options:
            if -neg_cos >= cos_max and ct not in used_t and cs not in used_s:
                used_t.add(ct)
                used_s.add(cs)
                out.append((ct, cs))
                stack.append((ct, cs))
        left_t = [(c, d) for c, d in free_t if c not in used_t]
        left_s = [(c, d) for c, d in free_s if c not in used_s]
        if len(left_t) == 1 == len(left_s) and (left_t[0][1] is None or left_s[0][1] is None):
            out.append((left_t[0][0], left_s[0][0]))  # the one left on both sides, with no direction to refute it
            stack.append(out[-1])
    return out


def _ref(skeleton: Skeleton, joint: int) -> str:
    """A joint's name when it is unique in the skeleton, else its path."""
    name = skeleton.names[joint]
    return name if skeleton.names.count(name) == 1 else skeleton.joint_paths[joint]


# --- the starting config -------------------------------------------------------------------------------------


def auto_config(source: Skeleton, target: Skeleton) -> Config:
    """The config ``retarget run`` uses without ``-c``: :func:`default_config` of :func:`auto_map`."""
    from retarget.robot_map import is_robot_skeleton, robot_config

    if is_robot_skeleton(target):  # a robot's bodies are labelled by retarget.robot_map
        return robot_config(source, target)
    return default_config(auto_map(source, target), source, target)


def default_config(mapping: Mapping, source: Skeleton, target: Skeleton) -> Config:
    """A starting config: one effector per matched role with :data:`DEFAULT_WEIGHTS` (the arm's links with
    :data:`HINGE_ARM_WEIGHTS` on a target the preset gives hinged elbows), the hips effector carrying root motion,
    and the humanoid constraint preset."""
    weights = {**DEFAULT_WEIGHTS, **HINGE_ARM_WEIGHTS} if mapping.target_hinged else DEFAULT_WEIGHTS
    effectors = []
    for m in mapping.matches:
        position, orientation = weights[role_kind(m.role)]
        effectors.append(EffectorConfig(m.target, m.source, position, orientation, name=m.role))
    hips = mapping.get("hips")
    root = hips.target if hips is not None else None
    if root is not None and not target.has_joint(root):
        root = None
    return Config(effectors=tuple(effectors), retarget=RetargetConfig(root_joint=root), preset="humanoid")
