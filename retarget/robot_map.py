"""Human roles onto a robot's bodies: pelvis, torso, hips, knees, ankles, shoulders, elbows and wrists.

A robot's body tree differs from a character's: each hinge is often a body of its own (G1's hip is three bodies,
``hip_pitch``, ``hip_roll`` and ``hip_yaw``, a few centimetres apart), and names follow no animation convention.
The robot is labelled by topology, with names only to break ties and to tell the sides apart:

* the **pelvis** is the root (the body with the free joint);
* the **legs** are the chains to the two lowest leaves; the **arms** the chains to the two leaves farthest
  apart sideways among the others; the **torso** is where the arms meet, a **head** the highest other leaf;
* along a limb, the **knee** (**elbow**) is the body named so, else the one that splits the limb's length from
  its first body to its leaf most evenly. The **hip** (**shoulder**) role goes to the body just above it (the
  last of the hip's bodies, whose frame is the thigh's), the **ankle** (**wrist**) to the limb's last body (a
  toe, named so, keeps its own role);
* the **left** side is the one whose names say so, else MuJoCo's and ROS's convention (x forward, y left).

Names are read with the one humanoid vocabulary, :func:`retarget.humanoid.parse_name` (sides ``l_``, ``left_``,
``_R``, ``KneeR``; a knee is a name that votes strongly for the ``shin`` part, an elbow for the ``forearm``, a toe
for the ``toe``), so a robot's names mean what they mean on a character.

The human's roles come from :func:`retarget.automap.label_skeleton` and keep its names (``left_thigh`` is the
hip role, ``left_shin`` the knee, ``left_foot`` the ankle, ``left_upper_arm`` the shoulder, ``left_forearm`` the
elbow, ``left_hand`` the wrist), so configs and reports read the same for robots and characters.

Example::

    mapping = robot_map(source_skeleton, robot_skeleton)
    config = robot_config(source_skeleton, robot_skeleton)
"""

from __future__ import annotations

import numpy as np

from retarget.automap import DEFAULT_WEIGHTS, HINGE_ARM_WEIGHTS, JointMatch, Mapping, label_skeleton, role_kind
from retarget.config import Config, EffectorConfig, RetargetConfig, SolverConfig
from retarget.humanoid import REQUIRED, parse_name
from retarget.skeleton import Skeleton

ROBOT_PARTS = {
    "hips": "pelvis", "chest": "torso", "head": "head", "thigh": "hip", "shin": "knee", "foot": "ankle",
    "toe": "toe", "upper_arm": "shoulder", "forearm": "elbow", "hand": "wrist",
}  # fmt: skip
"""Role kind (as :mod:`retarget.automap` names it) -> the robot part it maps onto."""
_LIMB_ROLES = ("thigh", "shin", "foot", "toe", "upper_arm", "forearm", "hand")
ROBOT_ROLES = ("hips", "chest", "head", *(f"{side}_{part}" for side in ("left", "right") for part in _LIMB_ROLES))
_TINY = 1e-6
_STRONG = 3.0
"""A name's vote (:meth:`retarget.humanoid.NameInfo.votes`) that says which part a body is: ``knee``, ``elbow``,
``toe`` and their synonyms vote this strongly, a bare ``leg`` or ``foot`` less."""


def is_robot_skeleton(skeleton: Skeleton) -> bool:
    """Whether ``skeleton`` was read from a robot model (it carries the map back to the model's qpos)."""
    return getattr(skeleton, "robot", None) is not None


def label_robot(robot: Skeleton) -> dict[str, int]:
    """Role -> skeleton joint index for a robot (see the module docstring); roles not found are left out."""
    pos = robot.rest_positions()  # Y-up world, metres
    leaves = [j for j, kids in enumerate(robot.children) if not kids]
    root = int(np.flatnonzero(robot.parents < 0)[0])
    roles: dict[str, int] = {"hips": root}
    if len(leaves) < 2:
        return roles
    to_skel = np.linalg.inv(robot.skeleton_to_world[:3, :3])
    lateral = lambda j: float((to_skel @ (pos[j] - pos[root]))[1])  # noqa: E731  (skeleton +y: left)
    feet = sorted(leaves, key=lambda j: pos[j, 1])[:2]
    legs = _sided(robot, feet, lateral)
    rest = [j for j in leaves if j not in feet]
    arms: list[int] = []
    if len(rest) >= 2:
        a = max(rest, key=lateral)
        b = min(rest, key=lateral)
        if a != b and lateral(a) > 0 > lateral(b):
            arms = [a, b]
    arm_sides = _sided(robot, arms, lateral) if arms else {}
    for side, leaf in legs.items():
        roles.update({f"{side}_{k}": j for k, j in _limb(robot, pos, leaf, root, ("thigh", "shin", "foot"))})
    chest = None
    if arms:
        chest = _lca(robot, arms[0], arms[1])
        roles["chest"] = chest
        for side, leaf in arm_sides.items():
            parts = ("upper_arm", "forearm", "hand")
            roles.update({f"{side}_{k}": j for k, j in _limb(robot, pos, leaf, chest, parts)})
        others = [j for j in rest if j not in arms and chest in robot.chain(j) and j != chest]
        if others:
            head = max(others, key=lambda j: pos[j, 1])
            if pos[head, 1] > pos[chest, 1]:
                roles["head"] = head
    return roles


def _sided(robot: Skeleton, pair: list[int], lateral) -> dict[str, int]:
    """The two leaves of ``pair`` by side: names first (along their chains), else the lateral coordinate."""
    if len(pair) != 2:
        return {}
    said = [_chain_side(robot, j) for j in pair]
    if said[0] is not None and said[1] is not None and said[0] != said[1]:
        return {said[0]: pair[0], said[1]: pair[1]}
    a, b = sorted(pair, key=lateral, reverse=True)
    return {"left": a, "right": b}


def _chain_side(robot: Skeleton, leaf: int) -> str | None:
    for j in robot.chain(leaf):
        side = parse_name(robot.names[j]).side
        if side is not None:
            return side
    return None


def _lca(robot: Skeleton, a: int, b: int) -> int:
    above = set(robot.chain(a))
    return next(j for j in robot.chain(b) if j in above)


def _says(robot: Skeleton, joint: int, part: str) -> bool:
    """Whether the joint's name says strongly that it is ``part`` (a role kind: ``shin`` for a knee)."""
    return parse_name(robot.names[joint], split_axes=True).votes(part) >= _STRONG


def _limb(robot: Skeleton, pos: np.ndarray, leaf: int, base: int, parts: tuple[str, str, str]):
    """``(part, joint)`` pairs along the chain from below ``base`` down to ``leaf``: the upper part, the bend
    (knee or elbow: the role kind ``parts[1]``) and the end (ankle or wrist), plus a toe when the leaf is named
    one."""
    chain = robot.chain(leaf, base)[-2::-1]  # first body of the limb ... leaf
    if len(chain) < 3:
        return []
    named = [k for k, j in enumerate(chain) if _says(robot, j, parts[1])]
    if named:
        k_bend = named[0]
    else:
        along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos[chain], axis=0), axis=-1))])
        moving = [k for k in range(1, len(chain) - 1) if along[k] > along[k - 1] + _TINY]
        if not moving:
            return []
        k_bend = min(moving, key=lambda k: abs(along[k] - 0.5 * along[-1]))
    # the bend's body is the last of its zero-length joints (a body with several hinges)
    while k_bend + 1 < len(chain) - 1 and np.linalg.norm(pos[chain[k_bend + 1]] - pos[chain[k_bend]]) < _TINY:
        k_bend += 1
    upper = k_bend - 1
    while upper > 0 and np.linalg.norm(pos[chain[upper]] - pos[chain[k_bend]]) < _TINY:
        upper -= 1
    out = [(parts[0], chain[upper]), (parts[1], chain[k_bend])]
    end = len(chain) - 1
    if parts[2] == "foot" and _says(robot, chain[end], "toe") and end - 1 > k_bend:
        out.append(("toe", chain[end]))
        end -= 1
    if end > k_bend:
        out.append((parts[2], chain[end]))
    return out


def robot_map(source: Skeleton, robot: Skeleton) -> Mapping:
    """Match the source's humanoid roles to the robot's bodies (``retarget map`` prints it)."""
    labels = label_skeleton(source)
    src = dict(labels.roles)
    if "chest" not in src and labels.spine:  # the top of the source's spine chain is its chest
        src["chest"] = labels.spine[-1]
    tgt = label_robot(robot)
    order = [r for r in ROBOT_ROLES if r in src and r in tgt]
    matches = tuple(JointMatch(r, _ref(source, src[r]), _ref(robot, tgt[r])) for r in order)
    used_s, used_t = {src[r] for r in order}, {tgt[r] for r in order}
    # the parts a humanoid map needs, as for a character (retarget.humanoid.REQUIRED); a head only on a robot
    # that has one
    required = {part: role for part, role in REQUIRED.items() if role != "head" or "head" in tgt}
    return Mapping(
        matches,
        tuple(_ref(source, j) for j in range(source.num_joints) if j not in used_s),
        tuple(_ref(robot, j) for j in range(robot.num_joints) if j not in used_t),
        tuple(r for r in ROBOT_ROLES if r in src and r not in tgt),
        tuple(r for r in ROBOT_ROLES if r in tgt and r not in src),
        tuple(part for part, role in required.items() if role not in order),
        target_humanoid={"left_foot", "right_foot"} <= set(tgt),
        source_humanoid=labels.humanoid,
    )


def _ref(skeleton: Skeleton, joint: int) -> str:
    name = skeleton.names[joint]
    return name if skeleton.names.count(name) == 1 else skeleton.joint_paths[joint]


def robot_part(role: str) -> str:
    """The robot part a role maps onto: ``left_shin`` -> ``left knee``."""
    side = role.split("_", 1)[0] if role.startswith(("left_", "right_")) else ""
    part = ROBOT_PARTS.get(role_kind(role), role_kind(role))
    return f"{side} {part}".strip()


ROBOT_TOLERANCE = 1e-4
"""Metres: a robot's frame stops once a pass improves no effector by a tenth of a millimetre (half the passes
of the default 1e-5 on CMU onto G1, the same effector errors)."""


ROBOT_WEIGHTS = {**DEFAULT_WEIGHTS, **HINGE_ARM_WEIGHTS, "hips": (10.0, 1.0), "hand": (30.0, 1.0), "foot": (30.0, 1.0),
                 "shin": (0.0, 0.5)}  # fmt: skip
"""Role kind -> (position_weight, orientation_weight) on a robot: those of :data:`retarget.automap.DEFAULT_WEIGHTS`, but
the wrists and ankles held to their places thirty times harder and the pelvis ten times (a robot's segments rarely
match the human's, and where its hands and feet are matters more than how its links turn; the hips give way before
the feet do), the head at its default (a robot's head sits where its own trunk puts it: held at 30 as the hands and
feet are, its goal pulled the tests' robot's whole body up, its pelvis 24 mm and its planted feet 18 mm above their
goals and its soles 18.6 mm above the floor, against 7.6 mm at 1 and the hands' and feet's
error 32.9 against 12.6 mm; G1 maps no head), the knee without a position goal (its place follows from the thigh's
turn and the ankle's goal), and the arm's links without orientation goals, the elbow held at its place instead
(:data:`retarget.automap.HINGE_ARM_WEIGHTS`: a robot's arm reaches the hand's goal with its own links; and a link's
copied turn takes its twist about the bone from the source's rest pose: the same CMU motion from an arms-down rest
and from its T-pose put G1's left arm on another branch with arm orientations at 0.1, its bodies 36 mm apart on
average, 6 mm with the elbow's place, for hands and feet 0.4 mm further from their goals). On CMU onto G1
(``benchmarks/bench_robot.py``) the ends at 30 took the solver's mean hand and foot error from 1.5 to 0.5 mm (all of
them 10, arm orientations 0.5) and the soles while planted from 1.5 to 0.9 mm above the floor; a pelvis at 5 with the
rest as here lost the torso's branch (12 cm off)."""


def mapping_config(mapping: Mapping, robot: Skeleton) -> Config:
    """A starting config for a robot: one effector per matched role (weights of :data:`ROBOT_WEIGHTS`), the
    pelvis carrying root motion, the solver's tolerance at :data:`ROBOT_TOLERANCE`, and no preset: the robot's
    own joint ranges are its limits."""
    effectors = []
    for m in mapping.matches:
        position, orientation = ROBOT_WEIGHTS[role_kind(m.role)]
        effectors.append(EffectorConfig(m.target, m.source, position, orientation, name=m.role))
    hips = mapping.get("hips")
    root = hips.target if hips is not None and robot.has_joint(hips.target) else None
    return Config(effectors=tuple(effectors), solver=SolverConfig(tolerance=ROBOT_TOLERANCE),
                  retarget=RetargetConfig(root_joint=root), preset=None)  # fmt: skip


def robot_config(source: Skeleton, robot: Skeleton) -> Config:
    """The config ``retarget run`` uses for a robot target without ``-c``."""
    return mapping_config(robot_map(source, robot), robot)
