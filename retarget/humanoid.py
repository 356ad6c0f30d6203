"""The humanoid vocabulary: side and limb words, role names, the labelling of a skeleton into roles, the body
frame and the reference pose. Mapping (:mod:`retarget.automap`), the joint-limit preset
(:mod:`retarget.constraints.presets`), twist joints (:mod:`retarget.twist_joints`) and the viewer's colours all
read a skeleton through this module, so they agree on which joint is which.

**Roles.** ``hips``, the spine chain (``spine`` ... ``chest``, the joint the arms hang from), the neck chain,
``head``, and per side (``left_``/``right_``) the leg parts ``thigh shin foot toe`` and the arm parts
``clavicle upper_arm forearm hand``. A role names the joint whose bone it is: ``left_thigh`` is the hip joint,
``left_shin`` the knee, ``left_upper_arm`` the shoulder joint.

**Labelling** (:func:`label_skeleton`) takes three kinds of evidence, in this order of authority:

* **Topology** finds the limbs whatever the names and the pose: a limb is a chain of at least three joints,
  and the limbs come in mirror pairs (two chains from one joint whose longest paths have nearly equal bone
  length). The leg pair branches from the hips; the arm pair branches from the chest, a joint on a third
  branch of the hips. Bone lengths do not depend on the pose, so a rest pose lying along x is labelled like a
  standing one. Helper joints (fingers, twist and roll bones, IK targets, end sites, Rigify ``.001`` segments)
  are never part of a chain's structure.
* **Geometry in the reference pose** gives the body frame -- up from the hips to the chest, forward from the
  feet's heel-to-toe direction, left = up x forward -- and so the side of each chain: the chain lying towards
  ``left`` is the left one. Names decide only when the pose cannot (no toes to give forward).
* **Names** say which joint of a limb chain is which part. A name is split into words
  (``mixamorig:LeftUpLeg`` -> ``left up leg`` -> ``left upleg``, ``thigh_l``, ``LHipJoint``, ``UpperArm.R``)
  and the words vote for parts with a strength (``thigh``/``upleg`` strongly, a sided ``hip`` weakly,
  ``shoulder`` equally for the clavicle and the upper arm). A word that most joints of a chain carry
  (``arm_joint_L_1`` ... ``arm_joint_L_4``) says nothing. The parts of a chain are chosen in anatomical order
  to maximise the votes plus a geometric vote for the two longest consecutive bones (thigh and shin, upper arm
  and forearm).

A part chosen only on a weak vote is **unsure** (:attr:`Labels.unsure`): the preset gives it no limit.

**Reference pose** (:func:`reference_pose`): the rest pose when it stands (spine within 35 degrees of up, both
feet below the hips by half a leg); else the rest pose turned upright about the hips when that stands (a rest
lying along x, as Maya exports with a rotation baked in have); else the most upright frame of the motion; else
the rest turned upright anyway (a pose built from the skeleton's own structure).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from functools import cache

import numpy as np

from retarget.skeleton import Skeleton

SIDES = ("left", "right")
LEG_PARTS = ("thigh", "shin", "foot", "toe")
ARM_PARTS = ("clavicle", "upper_arm", "forearm", "hand")
ROLE_ORDER = (
    "hips", "spine", "chest", "neck", "head",
    *(f"{side}_{part}" for side in SIDES for part in LEG_PARTS),
    *(f"{side}_{part}" for side in SIDES for part in ARM_PARTS),
)  # fmt: skip
"""Roles in the order they are listed; middle spine and neck joints (``spine_2``, ``neck_2``) follow their chain."""

REQUIRED = {
    "left leg": "left_foot", "right leg": "right_foot", "left arm": "left_hand", "right arm": "right_hand",
    "spine": "hips", "head": "head",
}  # fmt: skip
"""The body parts a humanoid map needs, each by the role that must be matched for it."""

LEGS_FROM_SPINE_DEGREES = 115.0
"""A humanoid's feet lie more than this from its spine's direction, seen from the hips (standing about 180, sitting
on air about 135); a quadruped's hang across its spine (about 90)."""

ARM_ALONG_LEGS_DEGREES = 30.0
"""Legs across the spine are a humanoid's (seated with the legs forward) unless an arm points within this of their
direction, as a quadruped's front legs do."""

FORWARD_SHARE = 0.3
"""A heel-to-toe step gives the body's forward only when its level part is at least this share of its length."""

AXIS_WORDS = ("yaw", "pitch", "roll")
"""Words naming one single-axis joint of a joint split into several (robots: ``left_hip_pitch``)."""


def role_kind(role: str) -> str:
    """The role without its side or chain index: ``left_upper_arm`` -> ``upper_arm``, ``spine_2`` -> ``spine``."""
    role = re.sub(r"^(left|right)_", "", role)
    return re.sub(r"_\d+$", "", role)


def role_side(role: str) -> str | None:
    """``"left"``, ``"right"`` or ``None`` (a trunk role)."""
    m = re.match(r"^(left|right)_", role)
    return m.group(1) if m else None


# --- names ---------------------------------------------------------------------------------------------------

_SIDE_WORDS = {"l": "left", "left": "left", "lf": "left", "lft": "left",
               "r": "right", "right": "right", "rt": "right", "rgt": "right"}  # fmt: skip
_COMPOUNDS = {
    ("up", "leg"): "upleg", ("upper", "leg"): "upleg", ("lower", "leg"): "lowerleg", ("lo", "leg"): "lowerleg",
    ("up", "arm"): "upperarm", ("upper", "arm"): "upperarm", ("lower", "arm"): "lowerarm", ("fore", "arm"): "forearm",
    ("lo", "arm"): "lowerarm", ("toe", "base"): "toe", ("hip", "joint"): "hipjoint", ("collar", "bone"): "clavicle",
    ("finger", "base"): "finger", ("leg", "upper"): "upleg", ("leg", "lower"): "lowerleg",
    ("arm", "upper"): "upperarm", ("arm", "lower"): "lowerarm",
}  # fmt: skip
_LIMB_WORDS: dict[str, tuple[tuple[str, float], ...]] = {
    "thigh": (("thigh", 3.0),), "upleg": (("thigh", 3.0),), "femur": (("thigh", 3.0),),
    "hip": (("thigh", 1.0),), "hipjoint": (("thigh", 1.0),),
    "shin": (("shin", 3.0),), "calf": (("shin", 3.0),), "knee": (("shin", 3.0),), "lowerleg": (("shin", 3.0),),
    "tibia": (("shin", 3.0),), "crus": (("shin", 3.0),), "leg": (("shin", 2.0),),
    "ankle": (("foot", 3.0),), "foot": (("foot", 2.0), ("toe", 1.0)),
    "toe": (("toe", 3.0),), "toes": (("toe", 3.0),), "ball": (("toe", 3.0),),
    "clavicle": (("clavicle", 3.0),), "collar": (("clavicle", 3.0),), "clav": (("clavicle", 3.0),),
    "shoulder": (("clavicle", 1.0), ("upper_arm", 1.0)),
    "upperarm": (("upper_arm", 3.0),), "humerus": (("upper_arm", 3.0),), "arm": (("upper_arm", 2.0),),
    "forearm": (("forearm", 3.0),), "lowerarm": (("forearm", 3.0),), "elbow": (("forearm", 3.0),),
    "wrist": (("hand", 3.0),), "hand": (("hand", 2.0),),
}  # fmt: skip
_HIPS_WORDS = {"hips", "pelvis", "hip"}
_GROUND_WORDS = {"root", "ground", "reference", "master", "world", "bip"}
"""Words of a root bone's name; ``bip``: 3ds Max Biped's ``Bip01``, the root above ``Bip01 Pelvis``."""
_FINGER_WORDS = {"finger", "fingers", "thumb", "index", "middle", "ring", "pinky", "pinkie", "little", "metacarpal",
                 "digit"}  # fmt: skip
_TWIST_WORDS = {"twist", "roll"}
_HELPER_WORDS = {
    "ik", "pole", "ctrl", "control", "helper", "corrective", "attach", "socket", "weapon", "prop", "mch", "org",
    "end", "nub", "tip", "top", "site", "dummy", "null", "target", "jiggle", "offset",
}  # fmt: skip


@dataclass(frozen=True)
class NameInfo:
    """What a joint name says.

    Attributes:
        side: ``"left"``, ``"right"`` or ``None``.
        words: its lower-case words, without side words and numbers.
        segment: a Rigify-style segment number (``upper_arm.L.001`` -> 1), 0 for the limb part itself.
    """

    side: str | None
    words: tuple[str, ...]
    segment: int = 0

    @property
    def finger(self) -> bool:
        return any(w in _FINGER_WORDS for w in self.words)

    @property
    def twist(self) -> bool:
        """A twist or roll helper bone (``lowerarm_twist_01_l``, ``forearm.roll``); a split joint's ``roll`` axis
        counts as one unless the caller knows the skeleton splits joints by axis."""
        return any(w in _TWIST_WORDS for w in self.words)

    @property
    def helper(self) -> bool:
        """A finger, twist or helper joint: not part of the body's structure."""
        return self.finger or self.twist or any(w in _HELPER_WORDS for w in self.words)

    @property
    def ignored(self) -> bool:
        """A helper joint or a segment bone (part of a limb's structure, not a part of its own): never given a
        role."""
        return self.segment > 0 or self.helper

    @property
    def axis(self) -> str | None:
        """``yaw``, ``pitch`` or ``roll`` when the name carries one."""
        return next((w for w in self.words if w in AXIS_WORDS), None)

    def votes(self, part: str, skip: frozenset[str] = frozenset()) -> float:
        """How strongly the name says it is ``part`` of a limb (0 when it does not); words in ``skip`` say
        nothing."""
        if self.ignored:
            return 0.0
        return max((s for w in self.words if w not in skip for p, s in _LIMB_WORDS.get(w, ()) if p == part),
                   default=0.0)  # fmt: skip

    def says(self, word: str) -> bool:
        return not self.ignored and word in self.words


@cache
def parse_name(name: str, split_axes: bool = False) -> NameInfo:
    """Split a joint name into words and a side, across naming conventions.

    ``mixamorig:LeftForeArm`` -> left (fore arm -> forearm); ``upperarm_l`` -> left (upperarm);
    ``LHipJoint`` -> left (hipjoint); ``Bip01 R Calf`` -> right (calf); ``DEF-thigh.L.001`` (or
    ``DEF_thigh_L_001`` as USD spells it) -> left (thigh), segment 1 (a segment only beside the bone it
    continues, see :func:`label_skeleton`). With ``split_axes`` a ``roll`` word names an axis of a split joint,
    not a roll helper bone.
    """
    last = name.rsplit(":", 1)[-1]
    m = re.search(r"[._](\d{3})$", last)
    segment = int(m.group(1)) if m else 0
    base = re.sub(r"^mixamorig\d*_", "", last)
    words: list[str] = []
    for chunk in re.split(r"[^A-Za-z0-9]+", base):
        words += [w.lower() for w in re.findall(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+", chunk)]
    split: list[str] = []
    for w in words:
        # lower-case glued sides: "lefthand", "rightfoot"
        g = re.fullmatch(r"(left|right)([a-z]+)", w)
        split += [g.group(1), g.group(2)] if g else [w]
    merged: list[str] = []
    for w in split:
        if merged and (merged[-1], w) in _COMPOUNDS:
            merged[-1] = _COMPOUNDS[(merged[-1], w)]
        else:
            merged.append(w)
    sides = {_SIDE_WORDS[w] for w in merged if w in _SIDE_WORDS}
    side = sides.pop() if len(sides) == 1 else None
    kept = tuple(w for w in merged if w not in _SIDE_WORDS and not w.isdigit())
    if split_axes:
        kept = tuple("axisroll" if w == "roll" else w for w in kept)
    return NameInfo(side, kept, segment)


def is_twist_joint(name: str) -> bool:
    """A twist or roll helper bone by its name."""
    return parse_name(name).twist


# --- labelling -----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Labels:
    """The humanoid structure found in one skeleton (see the module docstring).

    Attributes:
        roles: role -> joint index, for ``hips``, ``head`` and the sided limb roles (``left_thigh``, ...).
        spine: joint indices from just above the hips up to the chest (the joint the arms hang from), bottom first.
        neck: joint indices between the chest and the head, bottom first.
        fraction: joint index -> relative position (0..1) along its spine or neck chain.
        split: joint index -> (limb role, axis) for every single-axis joint of a joint split by axis (robots),
            the role's own joint included.
        unsure: roles chosen on weak evidence.
        ground_root: the root joint, when it is a bone on the ground above the hips (Unreal's ``root``).
        up, forward, left: ``(3,)`` unit world vectors of the body in the pose labelled.
        humanoid: whether two legs were found and they point away from the trunk in the pose labelled
            (:meth:`_Labeller.legs_hang`; else the roles hold what names alone could say, or a quadruped's).
        has_legs: whether two legs were found, whatever the pose (a rest sitting with the legs forward has them:
            its reference pose comes from its motion).
        segments: limb role -> the segment bones that continue its bone (Rigify's ``upper_arm.L.001``), in order.
        body: the joints of the body: all but the ground root and helper bones (IK targets, controls), which
            may lie on or below the floor; the lowest of these stands on the ground.
    """

    roles: dict[str, int]
    spine: tuple[int, ...]
    neck: tuple[int, ...]
    fraction: dict[int, float]
    split: dict[int, tuple[str, str]] = field(default_factory=dict)
    unsure: frozenset[str] = frozenset()
    ground_root: int | None = None
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    forward: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    left: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    humanoid: bool = True
    segments: dict[str, tuple[int, ...]] = field(default_factory=dict)
    body: tuple[int, ...] = ()
    has_legs: bool = True

    def joint_roles(self) -> dict[int, str]:
        """joint -> role for every labelled joint: limb parts, split joints, spine (``spine``/``chest``), neck
        and head."""
        out = {j: r for r, j in self.roles.items() if r != "hips"}
        for j in self.spine:
            out.setdefault(j, "spine")
        for j in self.neck:
            out.setdefault(j, "neck")
        for j, (role, _) in self.split.items():
            out[j] = role
        return out

    def missing(self) -> list[str]:
        """The required body parts (:data:`REQUIRED`) with no joint."""
        return [part for part, role in REQUIRED.items() if role not in self.roles]


def label_skeleton(skeleton: Skeleton, positions: np.ndarray | None = None) -> Labels:
    """Find the hips, spine, neck, head, legs and arms of a humanoid skeleton (see the module docstring).

    Args:
        skeleton: the skeleton.
        positions: ``(J, 3)`` world joint positions of the pose to read sides and the body frame from (its
            reference pose); default the rest pose.
    """
    return _Labeller(skeleton, skeleton.rest_positions() if positions is None else positions).labels()


def _unit(v: np.ndarray, fallback=(0.0, 0.0, 1.0)) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else np.asarray(fallback, dtype=np.float64)


class _Labeller:
    def __init__(self, skeleton: Skeleton, positions: np.ndarray) -> None:
        self.skel = skeleton
        self.pos = np.asarray(positions, dtype=np.float64)
        raw = [parse_name(n) for n in skeleton.names]
        self.split_axes = any(i.axis in ("yaw", "pitch") for i in raw)
        self.info = [parse_name(n, self.split_axes) for n in skeleton.names]
        # a numbered name is a segment bone only beside the bone it continues (``thigh.L`` for ``thigh.L.001``)
        names = set(skeleton.names)
        self.info = [
            i if not i.segment or n[:-4] in names else replace(i, segment=0)
            for n, i in zip(skeleton.names, self.info, strict=True)
        ]
        self.info = self._chain_twists(self.info)
        self.length = skeleton.bone_lengths
        n = skeleton.num_joints
        # longest path (metres) from each joint down through structural (non-helper) joints, and its end
        self.reach = np.zeros(n)
        self.count = np.ones(n, dtype=np.int64)
        self.end = np.arange(n)
        for j in range(n - 1, -1, -1):
            kids = [c for c in skeleton.children[j] if not self.info[c].helper]
            if kids:
                c = max(kids, key=lambda k: self.reach[k] + self.length[k])
                self.reach[j] = self.reach[c] + self.length[c]
                self.count[j] = self.count[c] + 1
                self.end[j] = self.end[c]
        self.size = max(self._diameter(), 1e-9)

    def _chain_twists(self, info: list[NameInfo]) -> list[NameInfo]:
        """A twist or roll bone inside a limb chain (Daz's ``lShldrBend -> lShldrTwist -> lForearmBend``: the
        chain goes on below it) is a segment of that limb's bone, as Rigify's ``.001`` are, not a helper beside
        the chain: the limb is found through it and it takes no role. Twist leaves (Unreal's
        ``upperarm_twist_01_l``) stay helpers."""
        structural = [False] * len(info)
        for j in range(len(info) - 1, -1, -1):
            below = any(structural[c] for c in self.skel.children[j])
            structural[j] = not info[j].helper or (info[j].twist and below and not info[j].finger)
        out = list(info)
        for j, i in enumerate(info):
            if i.helper and structural[j]:
                out[j] = replace(i, words=tuple(w for w in i.words if w not in _TWIST_WORDS), segment=max(i.segment, 1))
        return out

    def _diameter(self) -> float:
        """The longest leaf-to-leaf path through the skeleton's bones, metres (pose-free size)."""
        best = 0.0
        for kids in self.skel.children:
            arms = sorted((self.reach[c] + self.length[c] for c in kids if not self.info[c].helper), reverse=True)
            if len(arms) >= 2:
                best = max(best, arms[0] + arms[1])
            elif arms:
                best = max(best, arms[0])
        return best

    # topology helpers
    def is_under(self, joint: int, ancestor: int) -> bool:
        return joint == ancestor or joint in self.skel.descendants[ancestor]

    def lca(self, a: int, b: int) -> int:
        above = set(self.skel.chain(a))
        return next(j for j in self.skel.chain(b) if j in above)

    def path(self, ancestor: int, joint: int) -> list[int]:
        """Joints from just below ``ancestor`` down to ``joint``."""
        return self.skel.chain(joint, ancestor)[-2::-1]

    def bone(self, a: int, b: int) -> float:
        return float(np.linalg.norm(self.pos[b] - self.pos[a]))

    def chain_length(self, child: int) -> float:
        return float(self.reach[child] + self.length[child])

    def mirror_pairs(self) -> list[tuple[float, int, int, int]]:
        """``(score, branch, child_a, child_b)``: two structural chains from one joint, each of three joints or
        more and a fifth of the body or longer, of nearly equal length."""
        out = []
        for b, kids in enumerate(self.skel.children):
            kids = [c for c in kids if not self.info[c].helper and self.count[c] >= 3]
            for i, x in enumerate(kids):
                for y in kids[i + 1 :]:
                    lx, ly = self.chain_length(x), self.chain_length(y)
                    if min(lx, ly) < 0.2 * self.size:
                        continue
                    ratio = min(lx, ly) / max(lx, ly)
                    score = ratio - 0.05 * abs(int(self.count[x]) - int(self.count[y]))
                    if score > 0.8:
                        out.append((score, b, x, y))
        return sorted(out, reverse=True)

    def find_limbs(self):
        """``(legs, arms)``, each ``(branch joint, child a, child b)`` or ``None``."""
        pairs = self.mirror_pairs()
        best, best_score = (None, None), -1.0
        for s1, b1, x1, y1 in pairs:
            for s2, b2, x2, y2 in pairs:
                if b2 == b1 or not self.is_under(b2, b1) or self.is_under(b2, x1) or self.is_under(b2, y1):
                    continue
                score = s1 + s2
                if score > best_score:
                    best, best_score = ((b1, x1, y1), (b2, x2, y2)), score
        if best[0] is not None:
            return best
        # four limbs from one joint: the lower pair (in the pose, along the trunk) are the legs
        for _, b1, x1, y1 in pairs:
            for _, b2, x2, y2 in pairs:
                if b2 == b1 and len({x1, y1, x2, y2}) == 4:
                    low = [self.pos[self.end[c]] @ np.array([0.0, 1.0, 0.0]) for c in (x1, y1, x2, y2)]
                    if low[0] + low[1] <= low[2] + low[3]:
                        return (b1, x1, y1), (b2, x2, y2)
                    return (b2, x2, y2), (b1, x1, y1)
        if pairs:
            s, b, x, y = pairs[0]
            return (b, x, y), None
        return None, None

    def labels(self) -> Labels:
        legs, arms = self.find_limbs()
        roles: dict[str, int] = {}
        unsure: set[str] = set()
        hips = self.hips_above_legs(legs[0]) if legs else self.named_hips()
        chest = self.chest_below_neck(arms[0], hips) if arms else None
        head = self.find_head(hips, chest, legs, arms)
        if hips is not None:
            roles["hips"] = hips
        if head is not None:
            roles["head"] = head
        leg_chains = [self.path(legs[0], self.end[c]) for c in legs[1:]] if legs else []
        arm_chains = [self.path(arms[0], self.end[c]) for c in arms[1:]] if arms else []
        leg_parts = [self.limb_parts(c, LEG_PARTS) for c in leg_chains]
        arm_parts = [self.limb_parts(c, ARM_PARTS) for c in arm_chains]
        legs_found = [found for found, _ in leg_parts]
        up = self.up(hips, chest, head, legs_found)
        forward, geometric = self.forward(up, legs_found, leg_chains + arm_chains)
        left = _unit(np.cross(up, forward), (1.0, 0.0, 0.0))
        split: dict[int, tuple[str, str]] = {}
        for chains, parts in ((leg_chains, leg_parts), (arm_chains, arm_parts)):
            if not chains:
                continue
            sides, sure = self.sides(chains, left, geometric)
            for side, chain, (found, weak) in zip(sides, chains, parts, strict=True):
                roles.update({f"{side}_{part}": j for part, j in found.items()})
                unsure.update(f"{side}_{part}" for part in (found if not sure else weak))
                split.update(self.split_joints(chain, found, side))
        spine, neck = self.trunk(hips, chest, head)
        neck_base = chest if chest is not None else (spine[-1] if spine else hips)
        fraction = {**self.fractions(hips, spine), **self.fractions(neck_base, [*neck, head] if neck else [])}
        ground = self.ground_root(hips, up, legs_found)
        body = tuple(j for j in range(self.skel.num_joints) if j != ground and not self.info[j].helper)
        segments = {}
        trunk = {*spine, *neck, *roles.values()}
        for role, j in roles.items():
            chain = []
            while True:  # a numbered trunk joint (Rigify's DEF-spine.001) is the trunk's, not a segment
                nxt = [c for c in self.skel.children[j] if self.info[c].segment > 0 and c not in trunk]
                if len(nxt) != 1:
                    break
                j = nxt[0]
                chain.append(j)
            if chain:
                segments[role] = tuple(chain)
        arm_ends = [self.end[c] for c in arms[1:]] if arms else []
        humanoid = legs is not None and self.legs_hang(hips, chest, head, legs_found, arm_ends)
        return Labels(roles, tuple(spine), tuple(neck), fraction, split, frozenset(r for r in unsure if r in roles),
                      ground, up, forward, left, humanoid, segments, body, legs is not None)  # fmt: skip

    def legs_hang(self, hips, chest, head, leg_parts, arm_ends=()) -> bool:
        """Whether the legs point away from the trunk, as a humanoid's do in any pose it is built in (standing,
        lying along an axis, sitting: more than :data:`LEGS_FROM_SPINE_DEGREES` from hips->chest to hips->feet),
        or across it while no arm points along them (a rest seated on the floor, its legs forward, its arms to the
        sides or down: :data:`ARM_ALONG_LEGS_DEGREES`); a quadruped's hind legs hang across its spine, and its front
        legs, the pair on the chest (``arm_ends``: each arm chain's last joint), point the way they do."""
        top = chest if chest is not None else head
        feet = [p.get("foot", p.get("toe")) for p in leg_parts]
        if hips is None or top is None or None in feet or not feet:
            return True
        spine = self.pos[top] - self.pos[hips]
        legs = np.mean([self.pos[f] for f in feet], axis=0) - self.pos[hips]
        if np.linalg.norm(spine) < 1e-9 or np.linalg.norm(legs) < 1e-9:
            return True
        cos = float(np.dot(spine, legs) / (np.linalg.norm(spine) * np.linalg.norm(legs)))
        if cos < np.cos(np.radians(LEGS_FROM_SPINE_DEGREES)):
            return True
        if chest is None or not arm_ends:
            return False
        along = np.cos(np.radians(ARM_ALONG_LEGS_DEGREES))
        for end in arm_ends:
            arm = self.pos[end] - self.pos[chest]
            if np.linalg.norm(arm) < 1e-9 or np.dot(arm, legs) > along * np.linalg.norm(arm) * np.linalg.norm(legs):
                return False
        return True

    def _says_hips(self, j: int) -> bool:
        return self.info[j].side is None and any(self.info[j].says(w) for w in _HIPS_WORDS)

    def hips_above_legs(self, branch: int) -> int:
        """The hips: the joint the legs branch from, unless that is a spine joint below a joint named the hips
        (3ds Max Biped hangs the thighs from ``Bip01 Spine``, under ``Bip01 Pelvis``): then the named one, and
        the branch is the first spine joint."""
        if self._says_hips(branch):
            return branch
        above = self.skel.chain(branch)[1:]
        named = [j for j in above if self._says_hips(j)]
        return named[0] if named and any(self.info[branch].says(w) for w in ("spine", "torso", "abdomen")) else branch

    def chest_below_neck(self, branch: int, hips: int | None) -> int:
        """The chest: the joint the arms branch from, unless that is named a neck (3ds Max Biped hangs the
        clavicles from ``Bip01 Neck``): then the joint below the neck joints, above the hips (the spine's top)."""
        if not self.info[branch].says("neck"):
            return branch
        for j in self.skel.chain(branch)[1:]:
            if j == hips:
                return branch
            if not self.info[j].says("neck"):
                return j
        return branch

    def named_hips(self) -> int | None:
        named = [j for j, i in enumerate(self.info) if i.side is None and any(i.says(w) for w in _HIPS_WORDS)]
        return min(named, key=lambda j: self.skel.depth[j]) if named else (0 if self.skel.num_joints else None)

    def find_head(self, hips, chest, legs, arms) -> int | None:
        """The head: a joint named so on the trunk, else the end of the longest other chain from the chest."""
        excluded = [c for limb in (legs, arms) if limb for c in limb[1:]]
        trunk_top = chest if chest is not None else hips
        if trunk_top is None:
            return None
        named = [j for j, i in enumerate(self.info) if i.says("head") and i.side is None and not i.ignored
                 and self.is_under(j, trunk_top) and not any(self.is_under(j, c) for c in excluded)]  # fmt: skip
        if named:
            return min(named, key=lambda j: self.skel.depth[j])
        kids = [c for c in self.skel.children[trunk_top] if not self.info[c].helper and c not in excluded]
        if chest is None and hips is not None:
            kids = [c for c in kids if not any(self.is_under(x, c) for x in excluded)]
        if not kids:
            return None
        top = int(self.end[max(kids, key=self.chain_length)])
        parent = int(self.skel.parents[top])
        # a last bone much longer than the one before is the head itself (skull base to crown, Mixamo's
        # HeadTop_End), not a neck bone ending in the head
        if parent >= 0 and parent not in (hips, chest) and self.length[top] > 0.035 * self.size:
            before = next((self.length[j] for j in self.skel.chain(parent) if self.length[j] > 1e-6), 0.0)
            if self.length[top] > 1.3 * before:
                return parent
        return top

    def limb_parts(self, chain: list[int], parts: tuple[str, ...]) -> tuple[dict[str, int], set[str]]:
        """Assign ``parts`` (in order) to joints of ``chain`` (in order), maximising name and geometric votes;
        also returns the parts chosen on a weak name vote alone."""
        n = len(chain)
        # a word most joints of the chain carry says nothing about which part a joint is
        counts: dict[str, int] = {}
        for j in chain:
            for w in set(self.info[j].words):
                counts[w] = counts.get(w, 0) + 1
        skip = frozenset(w for w, c in counts.items() if c >= 3 and c > n / 2)
        names = np.array([[self.info[j].votes(p, skip) for p in parts] for j in chain])
        votes = names.copy()
        # geometric vote: the two longest consecutive bones are the long bones of the limb (thigh+shin,
        # upper arm+forearm); on a near tie the more distal pair wins (a long clavicle before the upper arm)
        structural = [k for k in range(n) if not self.info[chain[k]].ignored]
        # a segment bone (Rigify's upper_arm.L.001) is part of the bone it continues: bones run between the
        # joints that are not segments
        kept = [k for k in range(n) if not self.info[chain[k]].segment]
        bones = [sum(self.length[chain[m]] for m in range(a + 1, b + 1)) for a, b in zip(kept, kept[1:], strict=False)]
        first_long = 0 if parts is LEG_PARTS else 1
        pair = {k: bones[k] + bones[k + 1] for k in range(len(bones) - 1)}
        geometric = np.zeros_like(votes)
        if pair:
            longest = max(pair.values())
            k = max(i for i, s in pair.items() if s >= 0.9 * longest)
            for p in range(len(parts)):
                at = k + p - first_long
                if 0 <= at < len(kept) and kept[at] in structural:
                    geometric[kept[at], p] = 0.5
        votes += geometric

        @cache
        def best(i: int, p: int) -> tuple[float, tuple[tuple[int, int], ...]]:
            if i == n or p == len(parts):
                return 0.0, ()
            options = [best(i + 1, p), best(i, p + 1)]
            if votes[i, p] > 0:
                score, picks = best(i + 1, p + 1)
                options.append((score + votes[i, p], ((i, p), *picks)))
            return max(options, key=lambda o: o[0])

        picks = best(0, 0)[1]
        weak = {parts[p] for i, p in picks if names[i, p] < 2.0 and geometric[i, p] == 0.0}
        return {parts[p]: chain[i] for i, p in picks}, weak

    def split_joints(self, chain: list[int], found: dict[str, int], side: str) -> dict[int, tuple[str, str]]:
        """Single-axis joints (``left_hip_yaw``, ``_roll``, ``_pitch``) next to a part's joint, with the same
        words but the axis, belong to that part."""
        if not self.split_axes:
            return {}
        out: dict[int, tuple[str, str]] = {}
        for part, j in found.items():
            info = self.info[j]
            if info.axis is None and "axisroll" not in info.words:
                continue
            stem = {w for w in info.words if w not in AXIS_WORDS and w != "axisroll"}
            k = chain.index(j)
            group = [j]
            for step in (-1, 1):
                i = k + step
                while 0 <= i < len(chain):
                    other = self.info[chain[i]]
                    words = {w for w in other.words if w not in AXIS_WORDS and w != "axisroll"}
                    has_axis = other.axis is not None or "axisroll" in other.words
                    if not has_axis or words != stem or chain[i] in found.values():
                        break
                    group.append(chain[i])
                    i += step
            for g in group:
                axis = self.info[g].axis or "roll"
                out[g] = (f"{side}_{part}", axis)
        return out

    def up(self, hips, chest, head, leg_parts) -> np.ndarray:
        """Up in the pose: from the hips towards the chest (or the head), else from the feet to the hips."""
        if hips is not None:
            for top in (chest, head):
                if top is not None and top != hips:
                    d = self.pos[top] - self.pos[hips]
                    if np.linalg.norm(d) > 1e-6:
                        return _unit(d)
            # each leg's lowest part (its foot, else its shin): one per leg, so the mean lies between the legs
            feet = [p["foot"] if "foot" in p else p["shin"] for p in leg_parts if {"foot", "shin"} & set(p)]
            if feet:
                return _unit(self.pos[hips] - np.mean(self.pos[feet], axis=0), (0.0, 1.0, 0.0))
        return np.array([0.0, 1.0, 0.0])

    def forward(self, up, leg_parts, chains) -> tuple[np.ndarray, bool]:
        """``(forward, from_geometry)``: the average heel-to-toe direction, normal to up; else from the names'
        left and right; else +Z (made normal to up)."""
        steps = [self.pos[p["toe"]] - self.pos[p["foot"]] for p in leg_parts if {"foot", "toe"} <= set(p)]
        level = [d - (d @ up) * up for d in steps]
        # a step that goes mostly down (a robot's ankle roll body just below its pitch body) says nothing about
        # forward: its level part is the up vector's error
        level = [v for v, d in zip(level, steps, strict=True) if np.linalg.norm(v) > FORWARD_SHARE * np.linalg.norm(d)]
        v = np.sum(level, axis=0) if level else np.zeros(3)
        if np.linalg.norm(v) > 1e-6:
            return _unit(v), True
        sided = {s: [j for ch in chains for j in ch if self.info[j].side == s] for s in SIDES}
        if sided["left"] and sided["right"]:
            across = self.pos[sided["left"]].mean(axis=0) - self.pos[sided["right"]].mean(axis=0)
            f = np.cross(across, up)
            if np.linalg.norm(f) > 1e-6:
                return _unit(f), False
        z = np.array([0.0, 0.0, 1.0]) if abs(up[2]) < 0.9 else np.array([0.0, -1.0, 0.0])
        return _unit(z - (z @ up) * up), False

    def sides(self, chains: list[list[int]], left: np.ndarray, geometric: bool) -> tuple[list[str], bool]:
        """The side of each of two chains and whether it is sure: from the pose when the body frame came from
        the feet, else from the names, else from the pose with a guessed forward."""
        # the first joints that sit apart decide: where the limbs start stays on its side whatever the pose
        # does with the limbs (arms folded across the chest)
        gap = 0.0
        for a, b in zip(*chains, strict=False):
            gap = float((self.pos[a] - self.pos[b]) @ left)
            if abs(gap) > 0.01 * self.size:
                break
        by_pose = ["left", "right"] if gap >= 0 else ["right", "left"]
        apart = abs(gap) > 0.01 * self.size
        if geometric and apart:
            return by_pose, True
        named = []
        for chain in chains:
            said = [self.info[j].side for j in chain if self.info[j].side]
            named.append(max(SIDES, key=said.count) if said else None)
        if named[0] and named[1] and named[0] != named[1]:
            return named, True
        if named[0] or named[1]:
            known = 0 if named[0] else 1
            other = "right" if named[known] == "left" else "left"
            return ([named[0], other] if known == 0 else [other, named[1]]), True
        return by_pose, False

    def trunk(self, hips: int | None, chest: int | None, head: int | None) -> tuple[list[int], list[int]]:
        """The spine chain (above the hips, up to the chest) and the neck chain (between chest and head); without
        a head (a robot whose torso carries the arms and nothing above), the spine up to the chest alone."""
        if hips is not None and head is None and chest is not None and chest != hips and self.is_under(chest, hips):
            return self.path(hips, chest), []
        if hips is None or head is None or not self.is_under(head, hips):
            return [], []
        if chest is None or chest == hips or not self.is_under(head, chest):
            above = self.path(hips, head)[:-1]
            necks = [j for j in above if self.info[j].says("neck")]
            cut = above.index(necks[0]) if necks else len(above)
            return above[:cut], above[cut:]
        return self.path(hips, chest), self.path(chest, head)[:-1]

    def fractions(self, base: int | None, chain: list[int]) -> dict[int, float]:
        """Relative arc length of each chain joint from ``base`` to the chain's last joint."""
        if base is None or not chain:
            return {}
        joints = [base, *chain]
        arc = np.cumsum([0.0] + [self.bone(a, b) for a, b in zip(joints, joints[1:], strict=False)])
        return {j: float(arc[k + 1] / arc[-1]) if arc[-1] > 0 else (k + 1) / len(chain) for k, j in enumerate(chain)}

    def ground_root(self, hips, up, leg_parts) -> int | None:
        """The skeleton's root, when it is a separate bone above the hips lying near the feet's level (or named
        ``root`` and at the hips' feet)."""
        if hips is None:
            return None
        root = self.skel.chain(hips)[-1]
        if root == hips:
            return None
        feet = [p[k] for p in leg_parts for k in ("toe", "foot") if k in p]
        if not feet:
            return None
        low = min(float(self.pos[f] @ up) for f in feet)
        leg = float(self.pos[hips] @ up) - low
        if leg <= 1e-6:
            return None
        height = float(self.pos[root] @ up) - low
        named = any(w in _GROUND_WORDS for w in self.info[root].words)
        # a named root may sit at the hips in a rest pose that floats (CMU's hips are at the origin)
        if height < 0.15 * leg or (named and height <= leg + 1e-6):
            return int(root)
        return None


FOREARM_TURN_MIN_DEG = 30.0
"""A forearm turned less than this from neutral (:func:`forearm_turn`) is taken as neutral."""


def forearm_turn(skeleton: Skeleton, labels: Labels, side: str) -> float:
    """Degrees the forearm of ``side`` is turned about its own bone (elbow to wrist) from neutral in the
    skeleton's rest pose (a reference pose), read from the thumb; positive turns right-handed about that bone.

    Neutral is where the thumb side of the hand faces the body's forward (a T-pose with the palms down, an
    arms-down rest with the palms to the thighs). A rest with the palms forward (the anatomical position) is
    supinated 90 degrees. The thumb is the hand's descendant named so (``LThumb``, ``thumb_01_l``), its farthest
    joint from the wrist; without one, with a thumb at the wrist (CMU's), or turned less than
    :data:`FOREARM_TURN_MIN_DEG`, the forearm is taken as neutral: 0. The preset measures the forearm's twist
    range from neutral, and rest alignment turns a target's forearm to the source's turn."""
    elbow, wrist = labels.roles.get(f"{side}_forearm"), labels.roles.get(f"{side}_hand")
    if elbow is None or wrist is None:
        return 0.0
    thumbs = [j for j in sorted(skeleton.descendants[wrist]) if "thumb" in parse_name(skeleton.names[j]).words]
    if not thumbs:
        return 0.0
    pos = skeleton.rest_positions()
    axis = _unit(pos[wrist] - pos[elbow])
    tip = max(thumbs, key=lambda j: np.linalg.norm(pos[j] - pos[wrist]))
    thumb = pos[tip] - pos[wrist] - np.dot(pos[tip] - pos[wrist], axis) * axis
    neutral = labels.forward - np.dot(labels.forward, axis) * axis
    if np.linalg.norm(thumb) < 1e-6 or np.linalg.norm(neutral) < 1e-6:
        return 0.0
    deg = float(np.degrees(np.arctan2(np.dot(np.cross(neutral, thumb), axis), np.dot(neutral, thumb))))
    return deg if abs(deg) >= FOREARM_TURN_MIN_DEG else 0.0


# --- the reference pose --------------------------------------------------------------------------------------

STAND_UP_DEGREES = 35.0
"""A pose stands when its spine (hips to chest) is within this of the world's up."""
STAND_DROP = 0.7
"""... and each foot lies at least this many of its leg's lengths below the hips: a stance, knees bent up to
about 45 degrees; not a seat, whose feet (on a chair: the shin's length) hang about half a leg below the hips."""


@dataclass(frozen=True, eq=False)
class Reference:
    """A skeleton's reference pose: the standing pose mapping, rest alignment and the body frame use.

    Attributes:
        skeleton: the skeleton with this pose as its rest (same joints, parents and transform to the world).
        kind: ``"rest"``, ``"frame"`` (a frame of the motion, turned to face as the rest does) or ``"built"``
            (the rest turned upright).
        frame: the motion frame used when ``kind == "frame"``.
        shape: for a frame, the skeleton's rest turned upright (see :attr:`standing_rest`).
    """

    skeleton: Skeleton
    kind: str
    frame: int | None = None
    shape: Skeleton | None = None

    @property
    def standing_rest(self) -> Skeleton:
        """The skeleton's rest pose, turned upright when it does not stand: where its facing and its leg length
        are measured (a motion frame's stance and facing are the actor's, not the skeleton's)."""
        return self.shape if self.shape is not None else self.skeleton

    def describe(self) -> str:
        return {"rest": "its rest pose", "frame": f"frame {self.frame} of its motion",
                "built": "its rest turned upright"}[self.kind]  # fmt: skip


def _standing_score(skeleton: Skeleton, positions: np.ndarray, labels: Labels) -> float:
    """How well a pose stands: the spine's cosine to +Y plus the feet's drop below the hips in leg lengths;
    negative when it does not stand."""
    hips = labels.roles.get("hips")
    top = labels.spine[-1] if labels.spine else labels.roles.get("head")
    if hips is None or top is None or not labels.has_legs:
        return -1.0
    spine = _unit(positions[top] - positions[hips])
    if spine[1] < np.cos(np.radians(STAND_UP_DEGREES)):
        return -1.0
    drops = []
    for side in SIDES:
        foot = labels.roles.get(f"{side}_foot")
        if foot is None:
            continue
        chain = skeleton.chain(foot, hips)
        leg = float(sum(skeleton.bone_lengths[j] for j in chain[:-1]))
        drop = positions[hips, 1] - positions[foot, 1]
        if leg <= 1e-9 or drop < STAND_DROP * leg:
            return -1.0
        drops.append(drop / leg)
    return float(spine[1] + (np.mean(drops) if drops else 0.0))


def reposed(skeleton: Skeleton, translations: np.ndarray, rotations: np.ndarray) -> Skeleton:
    """``skeleton`` with the pose ``translations`` ``(J, 3)``, ``rotations`` ``(J, 4)`` as its rest (its names,
    placement and, for a robot, its model kept: everything but the rest)."""
    return replace(skeleton, rest_translations=translations, rest_rotations=rotations)


STILL_RADIANS = 1e-4
"""Radians: a joint whose local rotation never turns farther than this from its rest's on a clip bends nothing (a
bone split in two by a joint that never turns, a joint without rotation channels); see :func:`still_joints`."""


def still_joints(rotations: np.ndarray, rest: np.ndarray, joints) -> frozenset[int]:
    """Which of ``joints`` (indices) never turn: their local rotation ``rotations`` ``(F, J, 4)`` (xyzw) stays within
    :data:`STILL_RADIANS` of their rest's (``rest`` ``(J, 4)``) on every frame. Such a joint moves rigidly with its
    parent. Against the rest, not the clip's first frame, so that every part of a long clip counts the same; none of
    no frames."""
    joints = list(joints)
    if not len(rotations) or not joints:
        return frozenset()
    from retarget.rotations import quat_angle_between

    turned = quat_angle_between(rotations[:, joints], rest[joints]).max(axis=0) > STILL_RADIANS
    return frozenset(j for j, t in zip(joints, turned.tolist(), strict=True) if not t)


def reference_pose(skeleton: Skeleton, motion=None, choice: str | int = "auto") -> Reference:
    """The reference pose of ``skeleton`` (see the module docstring).

    Args:
        skeleton: the skeleton.
        motion: an :class:`retarget.animation.Animation` of it, or ``None``.
        choice: ``"auto"``, ``"rest"`` or a frame index of ``motion``.
    """
    from retarget.errors import ConfigError

    if choice == "rest":
        return Reference(skeleton, "rest")
    if not isinstance(choice, str):
        if motion is None or not -motion.num_frames <= int(choice) < motion.num_frames:
            frames = 0 if motion is None else motion.num_frames
            raise ConfigError(None, "reference", f"frame {choice} is not in the motion ({frames} frames)")
        f = int(choice) % motion.num_frames
        labels = label_skeleton(skeleton)
        return Reference(_rest_facing(skeleton, motion, f, labels), "frame", f, _standing_rest(skeleton, labels))
    if choice != "auto":
        raise ConfigError(None, "reference", f"must be 'auto', 'rest' or a frame number, got {choice!r}")
    rest = skeleton.rest_positions()
    labels = label_skeleton(skeleton, rest)
    if not labels.has_legs or _standing_score(skeleton, rest, labels) > 0.0:
        return Reference(skeleton, "rest")
    upright = _upright(skeleton, labels)
    if _standing_score(upright, upright.rest_positions(), labels) > 0.0:
        # a standing rest that lies (a rotation baked into it): the skeleton's own pose, whatever the motion does
        return Reference(upright, "built")
    if motion is not None and motion.num_frames:
        frames = np.unique(np.linspace(0, motion.num_frames - 1, min(motion.num_frames, 60)).astype(int))
        world = motion.at(frames).world_transforms()[..., :3, 3]  # those frames' alone (a long clip's: not all)
        scores = [_standing_score(skeleton, world[k], labels) for k in range(len(frames))]
        k = int(np.argmax(scores))
        if scores[k] > 0.0:
            f = int(frames[k])
            # neither the rest nor it turned upright stands (a rest seated with the legs forward): the frame's
            # stance is the skeleton's best
            return Reference(_rest_facing(skeleton, motion, f, labels), "frame", f)
    return Reference(_upright(skeleton, labels), "built")


def _turned(skeleton: Skeleton, turn: np.ndarray, pivot: np.ndarray) -> Skeleton:
    """``skeleton`` with its whole rest pose turned by the world rotation matrix ``turn`` about the world point
    ``pivot`` (the roots' local transforms change)."""
    from retarget.rotations import matrix_to_quat, quat_multiply

    to_world = skeleton.skeleton_to_world[:3, :3]
    from_world = np.linalg.inv(to_world)
    turn_skel = from_world @ turn @ to_world
    pivot_skel = from_world @ (pivot - skeleton.skeleton_to_world[:3, 3])
    rot = skeleton.rest_rotations.copy()
    trans = skeleton.rest_translations.copy()
    for r in np.flatnonzero(skeleton.parents < 0):
        rot[r] = quat_multiply(matrix_to_quat(turn_skel), rot[r])
        trans[r] = pivot_skel + turn_skel @ (trans[r] - pivot_skel)
    return reposed(skeleton, trans, rot)


def _yaw_matrix(source_forward: np.ndarray, target_forward: np.ndarray) -> np.ndarray:
    """The turn about +Y taking the level part of ``source_forward`` onto that of ``target_forward``."""
    a = np.arctan2(source_forward[0], source_forward[2]) - np.arctan2(target_forward[0], target_forward[2])
    c, s = np.cos(-a), np.sin(-a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rest_facing(skeleton: Skeleton, motion, f: int, labels: Labels) -> Skeleton:
    """Frame ``f`` of ``motion`` as a pose, turned about the vertical through its hips to face where the rest
    pose's body faces (+Z when the rest's forward is vertical), so the reference keeps the skeleton's own
    facing, not the actor's at that frame."""
    frame = motion.at(slice(f, f + 1))  # that frame alone (a long BVH's: not its whole clip decoded)
    pose = reposed(skeleton, frame.translations[0], frame.rotations[0])
    pos = pose.rest_positions()
    at = label_skeleton(pose, pos)
    rest_fwd = labels.forward if abs(labels.forward[1]) < 0.9 else np.array([0.0, 0.0, 1.0])
    turn = _yaw_matrix(at.forward, rest_fwd)
    return _turned(pose, turn, pos[at.roles.get("hips", 0)])


def _standing_rest(skeleton: Skeleton, labels: Labels) -> Skeleton:
    """The rest pose when it stands, else turned upright."""
    rest = skeleton.rest_positions()
    return skeleton if _standing_score(skeleton, rest, labels) > 0.0 else _upright(skeleton, labels)


def _snapped(turn: np.ndarray, within_deg: float = 25.0) -> np.ndarray:
    """The rotation of quarter turns about the axes nearest the rotation matrix ``turn``, when within
    ``within_deg``: a rest lying along an axis was turned by quarter turns (an exporter's axis change), and a
    body's own lean (CMU's spine leans 3 degrees) must not be turned away. Else ``turn`` itself."""
    from itertools import permutations, product

    best, best_trace = turn, -np.inf
    for perm in permutations(range(3)):
        for signs in product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            m[range(3), perm] = signs
            if np.linalg.det(m) > 0 and np.trace(m.T @ turn) > best_trace:
                best, best_trace = m, np.trace(m.T @ turn)
    angle = np.degrees(np.arccos(np.clip((best_trace - 1.0) / 2.0, -1.0, 1.0)))
    return best if angle <= within_deg else turn


def _upright(skeleton: Skeleton, labels: Labels) -> Skeleton:
    """The rest pose turned about its root joint so the body's up is +Y and its forward is level (an exporter
    that baked a rotation into the rest turned it about the root, which it leaves in place)."""
    up, fwd = labels.up, labels.forward
    left = _unit(np.cross(up, fwd))
    fwd = np.cross(left, up)
    body = np.stack([left, up, fwd], axis=1)  # columns: the body's left, up, forward in the world
    root = int(np.flatnonzero(skeleton.parents < 0)[0])
    turn = _snapped(body.T)
    whole = _turned(skeleton, turn, skeleton.rest_positions()[root])
    hips = labels.roles.get("hips")
    if labels.ground_root is None or hips is None or int(skeleton.parents[hips]) != labels.ground_root:
        return whole
    # a ground root bone under the hips already in the lying rest (added to a rest that lay): turn the body
    # about its hips and leave the ground bone where it is, below them, rather than swinging the body off it
    body_only = _turned_below(skeleton, turn, hips)

    def hips_over_root(sk: Skeleton) -> float:
        pos = sk.rest_positions()
        return float(_unit(pos[hips] - pos[labels.ground_root])[1])

    return body_only if hips_over_root(body_only) > hips_over_root(whole) + 1e-6 else whole


def _turned_below(skeleton: Skeleton, turn: np.ndarray, joint: int) -> Skeleton:
    """``skeleton`` with ``joint`` and everything below it turned by the world rotation matrix ``turn`` about
    ``joint`` (its local rotation changes; the rest of the skeleton stays)."""
    from retarget.rotations import matrix_to_quat, quat_multiply

    to_world = skeleton.skeleton_to_world[:3, :3]
    turn_skel = np.linalg.inv(to_world) @ turn @ to_world
    p = int(skeleton.parents[joint])
    parent = skeleton.rest_transforms("skeleton")[p, :3, :3] if p >= 0 else np.eye(3)
    rot = skeleton.rest_rotations.copy()
    rot[joint] = quat_multiply(matrix_to_quat(parent.T @ turn_skel @ parent), rot[joint])
    return reposed(skeleton, skeleton.rest_translations.copy(), rot)
