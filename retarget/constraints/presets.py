"""The humanoid preset: anatomical limits for the joints of any humanoid, recognised by name.

Names are split into words (``LeftUpLeg`` -> left, up, leg; ``thigh_l`` -> thigh, l; ``mixamorig:LeftArm``,
``L_Elbow``, ``Hip.L``, ``Bip01 L Thigh``), a side word picks the side, and the remaining words pick the role.
Words that mean different joints in different conventions are settled by the hierarchy: a ``Shoulder`` whose
child is an elbow is the upper arm (SMPL), otherwise the clavicle (CMU, Mixamo); a ``Foot`` below an ``Ankle``
is the toe; a ``Hand`` below a ``Wrist`` is left free. Twist and roll helper bones are left free.

Limits are written in the character's body frame at rest: up is +Y, left runs from the right-side joints to
the left-side ones (level), forward = left x up, and for a limb "out" is its own side. So the preset fits any
bone-axis convention and any rest pose (T, A, arms down): a hinge's range is the bend from straight, shifted
by the rest bend; a cone is centred on the rest direction; a ball joint whose rest direction is not well inside
its cones gets an extra cone round it. The rest pose is always allowed.

==========  ============  ============================================================================
role        constraint    limits (degrees)
==========  ============  ============================================================================
hip         kusudama      a capsule from down (tilted 10 back) 50 to forward (flexed 95) 40: flexion to
                          135, extension 60, abduction and adduction 50; twist -60..60
knee        hinge         the shin goes back: bend -10..150, axis normal to the shin and forward
ankle       cone          55 round the rest direction tilted 10 down; twist -45..45
toe         hinge         the toes go up: bend -45..70
clavicle    cone          30 round the rest direction tilted 10 up; twist -30..30
shoulder    kusudama      a loop of cones: back-down 45, forward-in 60, overhead 35, out 55, back-down:
                          all but into the chest and far behind; twist -100..100 measured from the arm
                          hanging relaxed
elbow       hinge         the forearm goes forward: bend -10..155, axis normal to the arm and forward
wrist       cone          75 round the rest direction; twist -90..90 (the forearm's turn: the elbow is a hinge)
spine       cone          40 round the rest direction tilted 10 forward; twist -40..40, each spine joint
neck        cone          55 round the rest direction tilted 5 forward; twist -70..70, each neck joint
head        cone          50 round the rest direction; twist -70..70
==========  ============  ============================================================================

A joint split into single-axis joints (robots: ``left_hip_yaw``, ``left_hip_roll``, ``left_hip_pitch``) gets a
hinge per axis about the body's up, forward or left axis, with the ranges of ``_AXIS_RANGES``.
"""

from __future__ import annotations

import re

import numpy as np

from retarget.constraints.base import Constraint
from retarget.constraints.frames import bone_directions
from retarget.constraints.hinge import Hinge
from retarget.constraints.kusudama import Cone, Kusudama, pack_swing_twist, swing_nearest
from retarget.skeleton import Skeleton

_SIDES = {"left": "L", "l": "L", "lf": "L", "lft": "L", "right": "R", "r": "R", "rt": "R", "rgt": "R"}
_LIMB_ROLES = {
    "hip": {"upleg", "upperleg", "thigh", "hip", "femur", "legupper"},
    "knee": {"leg", "lowerleg", "calf", "shin", "knee", "tibia", "loleg", "crus", "leglower"},
    "ankle": {"foot", "ankle"},
    "toe": {"toe", "toebase", "toes", "ball", "football"},
    "clavicle": {"shoulder", "clavicle", "collar", "collarbone", "clav"},
    "shoulder": {"arm", "upperarm", "uparm", "humerus", "armupper"},
    "elbow": {"forearm", "lowerarm", "elbow", "loarm", "armlower"},
    "wrist": {"hand", "wrist"},
}
_CENTRAL_ROLES = {
    "spine": {
        "spine",
        "chest",
        "upperchest",
        "lowerback",
        "torso",
        "abdomen",
        "back",
        "waist",
        "spinelower",
        "spineupper",
        "spinemid",
    },  # fmt: skip
    "neck": {"neck", "neckupper", "necklower"},
    "head": {"head"},
}
_AXIS_WORDS = ("yaw", "pitch", "roll")
_HELPER_WORDS = {"twist", "end", "nub", "tip", "ik", "fk", "pole", "target", "helper", "dummy", "null",
                 "offset", "ctrl", "control", "jiggle", "bend", "mch", "socket", "site"}  # fmt: skip
_IGNORED_WORDS = {"bip", "mixamorig", "def", "jnt", "joint", "link", "bn", "bone", "b", "sk", "cc", "base"}


def _words(name: str) -> list[str]:
    name = re.split(r"[:|]", name)[-1]
    name = re.sub(r"([a-z])([A-Z])", r"\1 \2", name)
    name = re.sub(r"([A-Z])([A-Z][a-z])", r"\1 \2", name)
    name = re.sub(r"(\d+)", r" \1 ", name)
    return [w for w in re.split(r"[^a-zA-Z0-9]+", name.lower()) if w]


def _role(words: list[str], axis_words: bool) -> tuple[str | None, str | None, str | None]:
    """``(role, side, axis)`` a joint's name words suggest; ``axis`` is yaw, pitch or roll for one joint of a
    joint split into single-axis joints (robots), recognised only when ``axis_words``."""
    if any(w in _HELPER_WORDS for w in words) or (not axis_words and "roll" in words):
        return None, None, None
    side = axis = None
    rest: list[str] = []
    for w in words:
        if w in _SIDES and side is None:
            side = _SIDES[w]
        elif w in _AXIS_WORDS and axis_words and axis is None:
            axis = w
        elif not w.isdigit() and w not in _IGNORED_WORDS:
            rest.append(w)
    compact = "".join(rest)
    for role, names in (_LIMB_ROLES if side else _CENTRAL_ROLES).items():
        if compact in names:
            return role, side, axis
    return None, None, None


def humanoid_roles(skeleton: Skeleton) -> dict[int, tuple[str, str | None, str | None]]:
    """``{joint: (role, side, axis)}`` for the joints the preset recognises: side ``"L"``, ``"R"`` or ``None``,
    axis ``"yaw"``, ``"pitch"``, ``"roll"`` for a single-axis joint of a split joint, else ``None``."""
    words = [_words(n) for n in skeleton.names]
    axis_words = any("yaw" in w or "pitch" in w for w in words)
    found = {}
    for j, w in enumerate(words):
        role, side, axis = _role(w, axis_words)
        if role is not None:
            found[j] = (role, side, axis)
    parents = skeleton.parents
    for j, (role, side, axis) in sorted(found.items()):
        p = int(parents[j])
        parent = found.get(p, (None, None, None)) if p >= 0 else (None, None, None)
        if role == "ankle" and parent[0] == "ankle" and "foot" in words[j]:
            found[j] = ("toe", side, axis)
        elif role == "wrist" and parent[0] == "wrist" and "hand" in words[j]:
            del found[j]
        elif role == "elbow" and parent[0] == "clavicle" and "shoulder" in words[p]:
            found[p] = ("shoulder", parent[1], parent[2])
    # a zero-length joint above a limb joint with the same name (CMU's LHipJoint above LeftUpLeg) is left free
    for j, (role, side, axis) in list(found.items()):
        if (
            role in _LIMB_ROLES
            and axis is None
            and any(found.get(c, (None,))[0] == role and found[c][1] == side for c in skeleton.children[j])
        ):
            del found[j]
    return found


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _tilt(v, towards, degrees: float) -> np.ndarray:
    """Unit ``v`` turned by ``degrees`` towards ``towards`` (in their common plane)."""
    v = _unit(v)
    t = np.asarray(towards, dtype=np.float64)
    t = t - np.dot(t, v) * v
    if np.linalg.norm(t) < 1e-9:
        return v
    t = _unit(t)
    a = np.radians(degrees)
    return np.cos(a) * v + np.sin(a) * t


def _body_frame(skeleton: Skeleton, roles: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(up, left, forward)`` unit world vectors of the character at rest: +Y, from the right hip and shoulder
    joints to the left ones (level), and left x up."""
    pos = skeleton.rest_positions()
    up = np.array([0.0, 1.0, 0.0])
    left = np.array([1.0, 0.0, 0.0])
    # the joints where the limbs start, which sit left and right whatever the rest pose does with the limbs
    proximal = {j: r for j, r in roles.items() if r[0] in ("hip", "clavicle", "shoulder")} or roles
    sides = {side: [j for j, r in proximal.items() if r[1] == side] for side in ("L", "R")}
    if sides["L"] and sides["R"]:
        d = pos[sides["L"]].mean(axis=0) - pos[sides["R"]].mean(axis=0)
        d[1] = 0.0
        if np.linalg.norm(d) > 1e-6:
            left = _unit(d)
    return up, left, np.cross(left, up)


# Ball joints: cones as (out, up, forward) weights and half-angles in degrees. The shoulder's loop: the arm
# hanging and swung back, forward and across the chest, raised overhead, out to the side, and back down. Its
# twist is measured from the arm hanging relaxed (slightly forward and out), as in the ISB shoulder angles,
# so raising the arm from hanging reads as no twist; the twist is singular up, behind and inside, where the
# arm cannot go.
_SHOULDER = (
    ((0.35, -1.0, -0.6), 45.0),
    ((-0.25, -0.1, 1.0), 60.0),
    ((0.35, 1.0, 0.35), 35.0),
    ((1.0, 0.15, -0.1), 55.0),
    ((0.35, -1.0, -0.6), 45.0),
)
_SHOULDER_TWIST_AXIS = (0.3, -1.0, 0.5)
# The hip's capsule along the swing forward: the leg down (tilted 10 back), and forward (flexed 95, 10 out).
_HIP = (((0.0, -0.985, -0.174), 50.0), ((0.174, 0.086, 0.981), 40.0))

# Single-axis joints of a split joint (robots): the range (degrees) about each body axis, measured from a
# neutral bone direction. Positive pitch turns a hanging bone forward, a forward bone up and an upright bone
# back; positive roll turns a limb outward; positive yaw turns about up (mirrored on the right).
_AXIS_RANGES = {
    "hip": ("down", {"pitch": (-40.0, 130.0), "roll": (-35.0, 60.0), "yaw": (-60.0, 60.0)}),
    "shoulder": ("down", {"pitch": (-70.0, 180.0), "roll": (-40.0, 180.0), "yaw": (-90.0, 90.0)}),
    "ankle": ("forward", {"pitch": (-55.0, 35.0), "roll": (-35.0, 35.0), "yaw": (-30.0, 30.0)}),
    "wrist": ("parent", {"pitch": (-80.0, 80.0), "roll": (-45.0, 45.0), "yaw": (-90.0, 90.0)}),
    "clavicle": ("rest", {"pitch": (-20.0, 20.0), "roll": (-15.0, 40.0), "yaw": (-25.0, 25.0)}),
    "spine": ("up", {"pitch": (-70.0, 35.0), "roll": (-40.0, 40.0), "yaw": (-60.0, 60.0)}),
    "neck": ("up", {"pitch": (-60.0, 60.0), "roll": (-45.0, 45.0), "yaw": (-80.0, 80.0)}),
    "head": ("up", {"pitch": (-60.0, 60.0), "roll": (-45.0, 45.0), "yaw": (-80.0, 80.0)}),
}


def _ball(cones, out, up, fwd, twist, rest_dir, twist_axis=None) -> Kusudama:
    """A kusudama from cones given in the body frame (``(out, up, forward)`` weights, degrees)."""

    def world(w):
        return tuple(_unit(w[0] * out + w[1] * up + w[2] * fwd))

    axis = None if twist_axis is None else world(twist_axis)
    if axis is not None and np.dot(axis, rest_dir) < -0.5:  # a rest pose far from it (arms up): the default
        axis = None
    k = Kusudama(tuple(Cone(world(w), a) for w, a in cones), twist, axis)
    return _with_rest(k, rest_dir)


def _with_rest(k: Kusudama, rest_dir: np.ndarray, margin: float = 5.0) -> Kusudama:
    """``k``, with an extra cone round the rest direction unless rest is inside by ``margin`` degrees."""
    dirs = [np.asarray(c.direction) for c in k.cones]
    row = pack_swing_twist((0.0, 0.0, 0.0, 1.0), rest_dir, dirs, np.radians([c.angle_deg for c in k.cones]))
    if all(swing_nearest(row, tuple(p))[0] for p in _probes(rest_dir, margin)):
        return k
    extra = Cone(tuple(rest_dir), margin + 10.0)
    nearest = int(np.argmax([np.dot(_unit(d), rest_dir) for d in dirs]))
    cones = list(k.cones)
    for at in (0, len(cones)) if nearest < len(cones) / 2 else (len(cones), 0):
        try:
            return Kusudama(tuple(cones[:at] + [extra] + cones[at:]), k.twist, k.twist_axis)
        except ValueError:
            continue
    return Kusudama((Cone(tuple(rest_dir), 60.0),), k.twist, k.twist_axis)


def _probes(d: np.ndarray, margin: float) -> list[np.ndarray]:
    """``d`` and four directions ``margin`` degrees round it."""
    p = _unit(np.cross(d, [0.3, 0.5, 0.7]))
    q = np.cross(d, p)
    return [d] + [_tilt(d, s * v, margin) for v in (p, q) for s in (1.0, -1.0)]


def _signed_angle(u, v, axis) -> float:
    """Degrees from ``u`` to ``v`` about unit ``axis``, both projected onto the plane normal to it."""
    u = u - np.dot(u, axis) * axis
    v = v - np.dot(v, axis) * axis
    if np.linalg.norm(u) < 1e-9 or np.linalg.norm(v) < 1e-9:
        return 0.0
    return float(np.degrees(np.arctan2(np.dot(np.cross(u, v), axis), np.dot(u, v))))


def _hinge_range(axis, neutral, b, lo_abs: float, hi_abs: float) -> Hinge:
    """A hinge about ``axis`` whose range is given from ``neutral``, shifted by where the bone ``b`` is at rest,
    and widened if needed so that rest is allowed."""
    rest = _signed_angle(neutral, b, axis)
    lo = min(-2.0, lo_abs - rest)
    hi = max(2.0, hi_abs - rest)
    return Hinge(tuple(axis), max(-180.0, lo), min(180.0, hi))


def _hinge(b, parent_dir, bend_towards, lo_abs: float, hi_abs: float) -> Hinge:
    """A hinge whose positive angle turns the bone ``b`` towards ``bend_towards``, about the axis of the rest
    bend when there is one, else normal to the bone and ``bend_towards``; the range is the bend from
    straight (the bone along ``parent_dir``)."""
    axis = np.cross(parent_dir, b)
    if np.linalg.norm(axis) > np.sin(np.radians(3.0)) and np.dot(b - parent_dir, bend_towards) > 0.0:
        axis = _unit(axis)
    else:
        axis = np.cross(b, bend_towards)
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(b, np.cross(bend_towards, [0.3, 0.5, 0.7]))
        axis = _unit(axis)
    return _hinge_range(axis, parent_dir, b, lo_abs, hi_abs)


def _cone(b, towards, tilt_deg: float, angle: float, twist: tuple[float, float]) -> Kusudama:
    centre = _tilt(b, towards, tilt_deg) if tilt_deg else _unit(b)
    return _with_rest(Kusudama((Cone(tuple(centre), angle),), twist), _unit(b))


def _split_joint(role, side, axis, b, parent_dir, frame) -> Hinge:
    """One single-axis joint of a split joint: a hinge about the body axis named by ``axis``."""
    up, left, fwd = frame
    mirror = -1.0 if side == "R" else 1.0
    axes = {"pitch": -left, "roll": fwd * mirror, "yaw": up * mirror}
    neutral_name, ranges = _AXIS_RANGES[role]
    neutral = {"down": -up, "up": up, "forward": fwd, "parent": parent_dir, "rest": b}[neutral_name]
    return _hinge_range(axes[axis], neutral, b, *ranges[axis])


def humanoid_preset(skeleton: Skeleton) -> dict[int, Constraint]:
    """Anatomical limits for the joints of ``skeleton`` recognised by name (see the module's table).

    Returns ``{joint index: constraint}`` for :func:`retarget.constraints.pack_constraints`; joints not
    recognised stay free. Generous enough that ordinary motion capture (walking, running, jumping, turning)
    stays inside, and the rest pose is always allowed.
    """
    roles = humanoid_roles(skeleton)
    frame = _body_frame(skeleton, roles)
    up, left, fwd = frame
    dirs = bone_directions(skeleton)
    out: dict[int, Constraint] = {}
    for j, (role, side, axis) in roles.items():
        b = dirs[j]
        p = int(skeleton.parents[j])
        parent_dir = dirs[p] if p >= 0 else b
        lateral = left if side == "L" else -left
        if role == "knee":
            out[j] = _hinge(b, parent_dir, -fwd, -10.0, 150.0)
        elif role == "elbow":
            out[j] = _hinge(b, parent_dir, fwd, -10.0, 155.0)
        elif role == "toe":
            out[j] = _hinge(b, parent_dir, up, -45.0, 70.0)
        elif axis is not None:
            out[j] = _split_joint(role, side, axis, _chain_direction(skeleton, roles, dirs, j), parent_dir, frame)
        elif role == "hip":
            out[j] = _ball(_HIP, lateral, up, fwd, (-60.0, 60.0), b)
        elif role == "shoulder":
            out[j] = _ball(_SHOULDER, lateral, up, fwd, (-100.0, 100.0), b, _SHOULDER_TWIST_AXIS)
        elif role == "ankle":
            out[j] = _cone(b, -up, 10.0, 55.0, (-45.0, 45.0))
        elif role == "wrist":
            out[j] = _cone(b, fwd, 0.0, 75.0, (-90.0, 90.0))
        elif role == "clavicle":
            out[j] = _cone(b, up, 10.0, 30.0, (-30.0, 30.0))
        elif role == "spine":
            out[j] = _cone(b, fwd, 10.0, 40.0, (-40.0, 40.0))
        elif role == "neck":
            out[j] = _cone(b, fwd, 5.0, 55.0, (-70.0, 70.0))
        elif role == "head":
            out[j] = _cone(b, fwd, 0.0, 50.0, (-70.0, 70.0))
    return out


def _chain_direction(skeleton: Skeleton, roles: dict, dirs: np.ndarray, j: int) -> np.ndarray:
    """The bone direction at the end of a split joint: that of its last single-axis joint."""
    role, side = roles[j][:2]
    while True:
        nxt = [c for c in skeleton.children[j] if roles.get(c, (None, None, None))[:2] == (role, side)]
        if not nxt:
            return dirs[j]
        j = nxt[0]
