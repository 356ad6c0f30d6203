"""Joint matching by name and topology: which source joint drives which target joint, for ``retarget map``.

Each skeleton is labelled with canonical humanoid **roles** (``hips``, ``chest``, ``head``, ``left_thigh``,
``right_hand``, ...), then the roles found in both are paired. Labelling takes two kinds of evidence:

* **Topology** (from the rest pose, Y-up world) finds the structure whatever the names: the two lowest leaf chains
  that hang from a common joint are the legs and that joint is the hips; the head (by name, else the highest
  leaf) gives the spine path; the two leaves farthest out to either side are the hands and their common ancestor
  is the chest. The spine chain runs from the hips (excluded) to the chest, the neck chain from the chest to the
  head (both excluded). Helper bones (IK, twist, fingers, end sites) hang off these paths and are never labelled.
* **Names** say which joint of a limb chain is which part and which side it is on. A name is split into words
  (``mixamorig:LeftUpLeg`` -> ``left up leg``, ``thigh_l`` -> ``thigh l``, ``LHipJoint`` -> ``l hip joint``,
  ``UpperArm.R`` -> ``upper arm r``) and the words vote for parts with a strength (``thigh``/``upleg`` strongly
  for the thigh, a sided ``hip`` weakly; ``shoulder`` equally for the clavicle and the upper arm). The parts of a
  chain are then chosen in their anatomical order (thigh, shin, foot, toe; clavicle, upper arm, forearm, hand)
  to maximise the votes, plus a small geometric vote for the two longest consecutive bones (thigh and shin,
  upper arm and forearm), so ``LHipJoint`` loses to ``LeftUpLeg`` and ``LeftShoulder`` becomes the clavicle when
  ``LeftArm`` follows it but the upper arm in a ``left_shoulder, left_elbow, left_wrist`` robot arm.
* **Sides** come from the names; when a chain's names carry no side, from the rest pose: the forward direction is
  the average heel-to-toe direction of the feet (+Z when there are no toes) and left is ``up x forward``.

Spine and neck joints are paired along their chains: bottom with bottom and top (the chest) with top; the joints
in between by their relative position along the chain, so a 3-joint spine maps onto a 2-joint one without a
forced pair.

Example::

    mapping = auto_map(source_skeleton, target_skeleton)
    for m in mapping.matches:
        print(m.role, m.source, m.target)
    config = default_config(mapping, source_skeleton, target_skeleton)
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache

import numpy as np

from retarget.config import Config, EffectorConfig, RetargetConfig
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

# --- names ---------------------------------------------------------------------------------------------------

_SIDE_WORDS = {"l": "left", "left": "left", "lf": "left", "lft": "left",
               "r": "right", "right": "right", "rt": "right", "rgt": "right"}  # fmt: skip
_COMPOUNDS = {
    ("up", "leg"): "upleg", ("upper", "leg"): "upleg", ("lower", "leg"): "lowerleg",
    ("up", "arm"): "upperarm", ("upper", "arm"): "upperarm", ("lower", "arm"): "lowerarm", ("fore", "arm"): "forearm",
    ("toe", "base"): "toe", ("hip", "joint"): "hipjoint", ("collar", "bone"): "clavicle", ("finger", "base"): "finger",
}  # fmt: skip
_LIMB_WORDS: dict[str, tuple[tuple[str, float], ...]] = {
    "thigh": (("thigh", 3.0),), "upleg": (("thigh", 3.0),), "femur": (("thigh", 3.0),),
    "hip": (("thigh", 1.0),), "hipjoint": (("thigh", 1.0),),
    "shin": (("shin", 3.0),), "calf": (("shin", 3.0),), "knee": (("shin", 3.0),), "lowerleg": (("shin", 3.0),),
    "tibia": (("shin", 3.0),), "leg": (("shin", 2.0),),
    "ankle": (("foot", 3.0),), "foot": (("foot", 2.0), ("toe", 1.0)),
    "toe": (("toe", 3.0),), "toes": (("toe", 3.0),), "ball": (("toe", 3.0),),
    "clavicle": (("clavicle", 3.0),), "collar": (("clavicle", 3.0),), "clav": (("clavicle", 3.0),),
    "shoulder": (("clavicle", 1.0), ("upper_arm", 1.0)),
    "upperarm": (("upper_arm", 3.0),), "humerus": (("upper_arm", 3.0),), "arm": (("upper_arm", 2.0),),
    "forearm": (("forearm", 3.0),), "lowerarm": (("forearm", 3.0),), "elbow": (("forearm", 3.0),),
    "wrist": (("hand", 3.0),), "hand": (("hand", 2.0),),
}  # fmt: skip
_HIPS_WORDS = {"hips", "pelvis", "hip"}
_IGNORED_WORDS = {
    # fingers: under the hand, never mapped
    "finger", "fingers", "thumb", "index", "middle", "ring", "pinky", "pinkie", "little", "metacarpal", "digit",
    # helpers: IK targets, twist/roll bones, end sites, attachments
    "twist", "roll", "ik", "pole", "ctrl", "control", "helper", "corrective", "attach", "socket", "weapon", "prop",
    "end", "nub", "tip", "top", "site", "dummy", "null", "target", "jiggle", "offset",
}  # fmt: skip


@dataclass(frozen=True)
class NameInfo:
    """What a joint name says: its side (``"left"``, ``"right"`` or ``None``) and its lower-case words."""

    side: str | None
    words: tuple[str, ...]

    @property
    def ignored(self) -> bool:
        """A finger or helper joint: never given a role."""
        return any(w in _IGNORED_WORDS for w in self.words)

    def votes(self, part: str) -> float:
        """How strongly the name says it is ``part`` of a limb (0 when it does not)."""
        if self.ignored:
            return 0.0
        return max((s for w in self.words for p, s in _LIMB_WORDS.get(w, ()) if p == part), default=0.0)

    def says(self, word: str) -> bool:
        return not self.ignored and word in self.words


@cache
def parse_name(name: str) -> NameInfo:
    """Split a joint name into words and a side, across naming conventions.

    ``mixamorig:LeftForeArm`` -> left (fore arm -> forearm); ``upperarm_l`` -> left (upperarm);
    ``LHipJoint`` -> left (hipjoint); ``Bip01 R Calf`` -> right (calf); ``DEF-thigh.L`` -> left (thigh).
    """
    base = re.sub(r"^mixamorig\d*_", "", name.rsplit(":", 1)[-1])
    words: list[str] = []
    for chunk in re.split(r"[^A-Za-z0-9]+", base):
        words += [w.lower() for w in re.findall(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+", chunk)]
    split: list[str] = []
    for w in words:
        # lower-case glued sides: "lefthand", "rightfoot"
        m = re.fullmatch(r"(left|right)([a-z]+)", w)
        split += [m.group(1), m.group(2)] if m else [w]
    merged: list[str] = []
    for w in split:
        if merged and (merged[-1], w) in _COMPOUNDS:
            merged[-1] = _COMPOUNDS[(merged[-1], w)]
        else:
            merged.append(w)
    sides = {_SIDE_WORDS[w] for w in merged if w in _SIDE_WORDS}
    side = sides.pop() if len(sides) == 1 else None
    return NameInfo(side, tuple(w for w in merged if w not in _SIDE_WORDS and not w.isdigit()))


# --- labelling one skeleton ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Labels:
    """The humanoid structure found in one skeleton.

    Attributes:
        roles: role -> joint index, for ``hips``, ``head`` and the sided limb roles (``left_thigh``, ...).
        spine: joint indices from just above the hips up to the chest (the joint the arms hang from), bottom first.
        neck: joint indices between the chest and the head, bottom first.
        fraction: joint index -> relative position (0..1) along its spine or neck chain.
    """

    roles: dict[str, int]
    spine: tuple[int, ...]
    neck: tuple[int, ...]
    fraction: dict[int, float]


def label_skeleton(skeleton: Skeleton) -> Labels:
    """Find the hips, spine, neck, head, legs and arms of a humanoid skeleton (see the module docstring)."""
    return _Labeller(skeleton).labels()


class _Labeller:
    def __init__(self, skeleton: Skeleton) -> None:
        self.skel = skeleton
        self.pos = skeleton.rest_positions()
        self.height = max(skeleton.height(), 1e-9)
        self.info = [parse_name(n) for n in skeleton.names]
        self.leaves = [j for j, kids in enumerate(skeleton.children) if not kids]

    # topology helpers
    def is_under(self, joint: int, ancestor: int) -> bool:
        """``joint`` is ``ancestor`` or one of its descendants."""
        while joint >= 0 and joint != ancestor:
            joint = int(self.skel.parents[joint])
        return joint == ancestor

    def lca(self, a: int, b: int) -> int:
        above = set(self.skel.chain(a))
        return next(j for j in self.skel.chain(b) if j in above)

    def path(self, ancestor: int, joint: int) -> list[int]:
        """Joints from just below ``ancestor`` down to ``joint``."""
        return self.skel.chain(joint, ancestor)[-2::-1]

    def bone(self, a: int, b: int) -> float:
        return float(np.linalg.norm(self.pos[b] - self.pos[a]))

    def horizontal(self, v: np.ndarray) -> np.ndarray:
        return np.array([v[0], 0.0, v[2]])

    def labels(self) -> Labels:
        roles: dict[str, int] = {}
        legs = self.find_legs()
        hips = legs[0] if legs else self.named_hips()
        head = self.find_head(hips, legs)
        if hips is not None and head is not None and not self.is_under(head, hips):
            hips = self.lca(hips, head)
        if hips is not None:
            roles["hips"] = hips
        if head is not None:
            roles["head"] = head
        arms = self.find_arms(hips, head, legs) if hips is not None and head is not None else None
        chest = None
        if arms is not None:
            chest = arms[0] if self.is_under(head, arms[0]) else self.lca(arms[0], head)
        leg_parts = [self.limb_parts(c, LEG_PARTS) for c in legs[1:]] if legs else []
        arm_parts = [self.limb_parts(c, ARM_PARTS) for c in arms[1:]] if arms else []
        forward = self.forward(leg_parts)
        for chains, parts in ((legs, leg_parts), (arms, arm_parts)):
            if chains:
                for side, found in zip(self.sides(chains[0], chains[1:], forward), parts, strict=True):
                    roles.update({f"{side}_{part}": j for part, j in found.items()})
        spine, neck = self.trunk(hips, chest, head)
        neck_base = chest if chest is not None else (spine[-1] if spine else hips)
        fraction = {**self.fractions(hips, spine), **self.fractions(neck_base, [*neck, head] if neck else [])}
        return Labels(roles, tuple(spine), tuple(neck), fraction)

    def find_legs(self) -> tuple[int, list[int], list[int]] | None:
        """(hips, left-or-right chain, other chain): the two lowest leaf chains hanging well below a common joint."""
        low = sorted(self.leaves, key=lambda j: self.pos[j, 1])[:8]
        pairs = sorted(((a, b) for i, a in enumerate(low) for b in low[i + 1 :]),
                       key=lambda ab: self.pos[ab[0], 1] + self.pos[ab[1], 1])  # fmt: skip
        for a, b in pairs:
            c = self.lca(a, b)
            chains = [self.path(c, a), self.path(c, b)]
            drops = [self.pos[c, 1] - self.pos[x, 1] for x in (a, b)]
            apart = np.linalg.norm(self.horizontal(self.pos[a] - self.pos[b]))
            if all(len(ch) >= 3 for ch in chains) and min(drops) > 0.25 * self.height and apart > 0.02 * self.height:
                return c, chains[0], chains[1]
        return None

    def named_hips(self) -> int | None:
        named = [j for j, i in enumerate(self.info) if i.side is None and any(i.says(w) for w in _HIPS_WORDS)]
        return min(named, key=lambda j: self.skel.depth[j]) if named else (0 if self.skel.num_joints else None)

    def find_head(self, hips: int | None, legs) -> int | None:
        named = [j for j, i in enumerate(self.info) if i.says("head") and i.side is None]
        if named:
            return min(named, key=lambda j: self.skel.depth[j])
        in_legs = [ch[0] for ch in legs[1:]] if legs else []
        tops = [j for j in self.leaves if not any(self.is_under(j, r) for r in in_legs)]
        if not tops:
            return None
        top = max(tops, key=lambda j: self.pos[j, 1])
        parent = int(self.skel.parents[top])
        # a long last bone is the head itself (skull base to crown), not a neck bone ending in the head
        if parent >= 0 and parent != hips and self.bone(parent, top) > 0.06 * self.height:
            return parent
        return top

    def find_arms(self, hips: int, head: int, legs) -> tuple[int, list[int], list[int]] | None:
        """(chest, one arm chain, the other): the leaves farthest out on either side, below the spine path."""
        excluded = [ch[0] for ch in legs[1:]] if legs else []
        excluded.append(head)
        candidates = [j for j in self.leaves if self.is_under(j, hips) and j != hips
                      and not any(self.is_under(j, r) for r in excluded) and not self.is_under(head, j)]  # fmt: skip
        out = {j: self.horizontal(self.pos[j] - self.pos[hips]) for j in candidates}
        far = [j for j in candidates if np.linalg.norm(out[j]) > 0.12 * self.height]
        if not far:
            return None
        a = max(far, key=lambda j: np.linalg.norm(out[j]))
        others = [j for j in far if float(out[j] @ out[a]) < 0]
        if not others:
            return None
        b = max(others, key=lambda j: np.linalg.norm(out[j]))
        chest = self.lca(a, b)
        return chest, self.path(chest, a), self.path(chest, b)

    def limb_parts(self, chain: list[int], parts: tuple[str, ...]) -> dict[str, int]:
        """Assign ``parts`` (in order) to joints of ``chain`` (in order), maximising name and geometric votes."""
        n = len(chain)
        votes = np.array([[self.info[j].votes(p) for p in parts] for j in chain])
        # geometric vote: the two longest consecutive bones are the long bones of the limb (thigh+shin,
        # upper arm+forearm); on a near tie the more distal pair wins (a long clavicle before the upper arm)
        bones = [self.bone(chain[k], chain[k + 1]) for k in range(n - 1)]
        first_long = 0 if parts is LEG_PARTS else 1
        pair = [bones[k] + bones[k + 1] for k in range(n - 2)]
        if pair:
            longest = max(pair)
            k = max(i for i, s in enumerate(pair) if s >= 0.9 * longest)
            for p in range(len(parts)):
                row = k + p - first_long
                if 0 <= row < n and not self.info[chain[row]].ignored:
                    votes[row, p] += 0.5

        @cache
        def best(i: int, p: int) -> tuple[float, tuple[tuple[int, int], ...]]:
            if i == n or p == len(parts):
                return 0.0, ()
            options = [best(i + 1, p), best(i, p + 1)]
            if votes[i, p] > 0:
                score, picks = best(i + 1, p + 1)
                options.append((score + votes[i, p], ((i, p), *picks)))
            return max(options, key=lambda o: o[0])

        return {parts[p]: chain[i] for i, p in best(0, 0)[1]}

    def forward(self, leg_parts: list[dict[str, int]]) -> np.ndarray:
        """The facing direction: the average heel-to-toe direction, horizontal; +Z when there are no toes."""
        steps = [
            self.horizontal(self.pos[p["toe"]] - self.pos[p["foot"]]) for p in leg_parts if {"foot", "toe"} <= set(p)
        ]
        v = np.sum(steps, axis=0) if steps else np.zeros(3)
        n = np.linalg.norm(v)
        return v / n if n > 1e-9 else np.array([0.0, 0.0, 1.0])

    def sides(self, root: int, chains: list[list[int]], forward: np.ndarray) -> list[str]:
        """The side of each of two chains: from their names when those tell them apart, else from the rest pose."""
        named = []
        for chain in chains:
            said = [self.info[j].side for j in chain if self.info[j].side]
            named.append(max(SIDES, key=said.count) if said else None)
        if named[0] and named[1] and named[0] != named[1]:
            return named
        if named[0] or named[1]:
            known = 0 if named[0] else 1
            other = "right" if named[known] == "left" else "left"
            return [named[0], other] if known == 0 else [other, named[1]]
        left = np.cross([0.0, 1.0, 0.0], forward)
        reach = [float(np.mean(self.pos[chain], axis=0) @ left - self.pos[root] @ left) for chain in chains]
        return ["left", "right"] if reach[0] >= reach[1] else ["right", "left"]

    def trunk(self, hips: int | None, chest: int | None, head: int | None) -> tuple[list[int], list[int]]:
        """The spine chain (above the hips, up to the chest) and the neck chain (between chest and head)."""
        if hips is None or head is None:
            return [], []
        if chest is None or chest == hips:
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
    """

    matches: tuple[JointMatch, ...]
    unmatched_source: tuple[str, ...]
    unmatched_target: tuple[str, ...]
    source_only: tuple[str, ...] = ()
    target_only: tuple[str, ...] = ()

    def get(self, role: str) -> JointMatch | None:
        return next((m for m in self.matches if m.role == role), None)

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(m.role for m in self.matches)


def auto_map(source: Skeleton, target: Skeleton) -> Mapping:
    """Match source joints to target joints by humanoid role (see the module docstring)."""
    src, tgt = label_skeleton(source), label_skeleton(target)
    pairs: dict[str, tuple[int, int]] = {}
    for role in ROLE_ORDER:
        if role in src.roles and role in tgt.roles:
            pairs[role] = (src.roles[role], tgt.roles[role])
    spine = _pair_chain(src.spine, tgt.spine, src.fraction, tgt.fraction, "spine", top="chest")
    neck = _pair_chain(src.neck, tgt.neck, src.fraction, tgt.fraction, "neck", top=None)
    rows = [(role, *pairs[role]) for role in ("hips",) if role in pairs]
    rows += sorted(spine, key=lambda r: tgt.spine.index(r[2])) + sorted(neck, key=lambda r: tgt.neck.index(r[2]))
    rows += [(role, *pairs[role]) for role in ROLE_ORDER if role in pairs and role != "hips"]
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
    )


def _pair_chain(src: tuple[int, ...], tgt: tuple[int, ...], src_frac: dict[int, float], tgt_frac: dict[int, float],
                name: str, top: str | None) -> list[tuple[str, int, int]]:  # fmt: skip
    """Pair two chains: bottom with bottom, top with top (when ``top`` names that role), the rest by position.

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
    # the remaining joints: nearest relative position first, keeping both chains' order
    options = sorted((abs(src_frac[s] - tgt_frac[t]), i, k) for i, s in enumerate(s_mid) for k, t in enumerate(t_mid))
    chosen: list[tuple[int, int]] = []
    for gap, i, k in options:
        if gap <= 0.25 and all((i - ci) * (k - ck) > 0 for ci, ck in chosen):
            chosen.append((i, k))
    for i, k in sorted(chosen):
        out.append((f"{name}_{tgt.index(t_mid[k]) + 1}", s_mid[i], t_mid[k]))
    return out


def _ref(skeleton: Skeleton, joint: int) -> str:
    """A joint's name when it is unique in the skeleton, else its path."""
    name = skeleton.names[joint]
    return name if skeleton.names.count(name) == 1 else skeleton.joint_paths[joint]


# --- the starting config -------------------------------------------------------------------------------------


def role_kind(role: str) -> str:
    """The role without its side or chain index: ``left_upper_arm`` -> ``upper_arm``, ``spine_2`` -> ``spine``."""
    role = re.sub(r"^(left|right)_", "", role)
    return re.sub(r"_\d+$", "", role)


def auto_config(source: Skeleton, target: Skeleton) -> Config:
    """The config ``retarget run`` uses without ``-c``: :func:`default_config` of :func:`auto_map`."""
    from retarget.robot_map import is_robot_skeleton, robot_config

    if is_robot_skeleton(target):  # a robot's bodies are labelled by retarget.robot_map
        return robot_config(source, target)
    return default_config(auto_map(source, target), source, target)


def default_config(mapping: Mapping, source: Skeleton, target: Skeleton) -> Config:
    """A starting config: one effector per matched role with :data:`DEFAULT_WEIGHTS`, the hips effector carrying
    root motion, and the humanoid constraint preset."""
    effectors = []
    for m in mapping.matches:
        position, orientation = DEFAULT_WEIGHTS[role_kind(m.role)]
        effectors.append(EffectorConfig(m.target, m.source, position, orientation, name=m.role))
    hips = mapping.get("hips")
    root = hips.target if hips is not None else None
    if root is not None and not target.has_joint(root):
        root = None
    return Config(effectors=tuple(effectors), retarget=RetargetConfig(root_joint=root), preset="humanoid")
