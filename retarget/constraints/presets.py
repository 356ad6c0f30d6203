"""The humanoid preset: anatomical limits for the joints of any humanoid, placed by role.

The roles come from the one labeller, :func:`retarget.humanoid.label_skeleton` (the same one the map uses), so
a limit sits on the joint the map calls by that role whatever the names; a role the labeller is unsure of gets
no limit. The ranges are human range-of-motion norms with a margin (:data:`ROM`, with the sources).

Limits are written in the character's body frame in its reference pose (up, left and forward from the
labeller), and for a limb "out" is its own side. So the preset fits any bone-axis convention and any rest pose
(T, A, arms down): a knee or elbow's range is the bend from straight (its parent bone's direction); a cone is
centred on the rest direction; a ball joint whose rest direction is not well inside its cones gets an extra cone
round it. The rest pose is always allowed.

==========  ============  ============================================================================
role        constraint    limits (degrees, see :data:`ROM`)
==========  ============  ============================================================================
thigh       kusudama      a capsule from down (tilted 10 back) 50 to forward (flexed 95) 40: flexion to
                          135, extension 60, abduction and adduction 50; twist -70..70
shin        kusudama      the shin goes back: within 25 of the arc from straight to 160 bent; twist -60..60
foot        cone          65 round the rest direction tilted 15 down; twist -60..60
toe         cone          70 round the rest direction; twist -40..40
clavicle    cone          45 round the rest direction tilted 15 up; twist -50..50
upper_arm   kusudama      a loop of cones: back-down 45, forward-in 60, overhead 35, out 55, back-down:
                          all but into the chest and far behind; twist -120..120 measured from the arm
                          hanging relaxed
forearm     kusudama      the forearm goes forward: within 32 of the arc from straight to 165 bent;
                          twist -110..110 (pronation and supination)
hand        cone          90 round the rest direction; twist -110..110
spine       cone          55 round the rest direction tilted 15 forward; twist -55..55, each spine joint
neck        cone          65 round the rest direction tilted 5 forward; twist -90..90, each neck joint
head        cone          65 round the rest direction; twist -90..90
==========  ============  ============================================================================

A segment bone that continues a limb bone (Rigify's ``thigh.L.001``) is held at its rest turn (a hinge of
:data:`SEGMENT_TURN_DEG`), so the bone it continues bends as one, as on a skeleton without segments.

A robot's knees and elbows are hinges (bend -10..150 and -10..155). A joint split into single-axis joints
(robots: ``left_hip_yaw``, ``left_hip_roll``, ``left_hip_pitch``) gets a hinge per axis
about the body's up, forward or left axis, with the ranges of ``_AXIS_RANGES``.
"""

from __future__ import annotations

import numpy as np

from retarget.constraints.base import Constraint
from retarget.constraints.frames import bone_directions
from retarget.constraints.hinge import Hinge
from retarget.constraints.kusudama import Cone, Kusudama, pack_swing_twist, swing_nearest
from retarget.humanoid import Labels, forearm_turn, label_skeleton, role_kind, role_side
from retarget.skeleton import Skeleton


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
    "thigh": ("down", {"pitch": (-40.0, 130.0), "roll": (-35.0, 60.0), "yaw": (-60.0, 60.0)}),
    "upper_arm": ("down", {"pitch": (-70.0, 180.0), "roll": (-40.0, 180.0), "yaw": (-90.0, 90.0)}),
    "foot": ("forward", {"pitch": (-55.0, 35.0), "roll": (-35.0, 35.0), "yaw": (-30.0, 30.0)}),
    "hand": ("parent", {"pitch": (-80.0, 80.0), "roll": (-45.0, 45.0), "yaw": (-90.0, 90.0)}),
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
    # the kernel's Python source: a first run compiles it in the solver's helper process, not here, before the solve
    if all(swing_nearest.py_func(row, tuple(p))[0] for p in _probes(rest_dir, margin)):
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


def _split_joint(role, side, axis, b, parent_dir, frame) -> Hinge:  # noqa: PLR0913
    """One single-axis joint of a split joint: a hinge about the body axis named by ``axis``."""
    up, left, fwd = frame
    mirror = -1.0 if side == "right" else 1.0
    axes = {"pitch": -left, "roll": fwd * mirror, "yaw": up * mirror}
    neutral_name, ranges = _AXIS_RANGES[role]
    neutral = {"down": -up, "up": up, "forward": fwd, "parent": parent_dir, "rest": b}[neutral_name]
    return _hinge_range(axes[axis], neutral, b, *ranges[axis])


def _capsule(b, straight, bend_towards, max_bend: float, width: float, twist: tuple[float, float]) -> Kusudama:
    """A bending joint that also turns a little off its plane and about its bone (a human knee or elbow): the
    bone's direction within ``width`` degrees of the arc from ``straight`` (the parent bone's direction) to
    ``max_bend`` degrees towards ``bend_towards``; twist in ``twist``."""
    straight = _unit(straight)
    towards = np.asarray(bend_towards, dtype=np.float64)
    towards = towards - np.dot(towards, straight) * straight
    if np.linalg.norm(towards) < 1e-6:  # the rest bone is along the bend direction: bend normal to it
        towards = np.cross(straight, np.cross(bend_towards, [0.3, 0.5, 0.7]))
    bent = _tilt(straight, towards, max_bend)
    return _with_rest(Kusudama((Cone(tuple(straight), width), Cone(tuple(bent), width)), twist), _unit(b))


# Ranges from human range-of-motion norms: the American Academy of Orthopaedic Surgeons' averages (Greene and
# Heckman, "The Clinical Measurement of Joint Motion", AAOS 1994) and the normative values of Soucie et al.,
# "Range of motion measurements: reference values and a database for comparison studies", Haemophilia 17
# (2011) 500-507. Motion capture puts more into one joint than anatomy does (a forearm's pronation lands in the
# elbow or the hand joint of a skeleton without twist bones, the spine's bend in fewer joints), and marker
# calibration adds some degrees, so each range carries a margin of 15 to 30 degrees. Degrees throughout.
ROM = {
    # hip: flexion 120, extension 30, abduction 45, adduction 30, rotation 45 each way (AAOS)
    "thigh": {"twist": (-70.0, 70.0)},
    # knee: flexion 135 (AAOS), 140 (Soucie), hyperextension up to 10; tibial rotation about 30 when flexed
    "shin": {"bend": 160.0, "width": 25.0, "twist": (-60.0, 60.0)},
    # ankle: dorsiflexion 20, plantarflexion 50, inversion 35, eversion 15
    "foot": {"cone": 65.0, "tilt": 15.0, "twist": (-60.0, 60.0)},
    # first metatarsophalangeal joint: extension 70, flexion 45
    "toe": {"cone": 70.0, "tilt": 0.0, "twist": (-40.0, 40.0)},
    # sternoclavicular: elevation 45, depression 10, protraction and retraction 15 to 30, axial rotation 30 to 50
    "clavicle": {"cone": 45.0, "tilt": 15.0, "twist": (-50.0, 50.0)},
    # shoulder: flexion 180, extension 60, abduction 180, internal rotation 70, external rotation 90
    "upper_arm": {"twist": (-120.0, 120.0)},
    # elbow: flexion 150, hyperextension up to 10, carrying angle 10 to 15; forearm pronation 80, supination 80 (the
    # width also takes the turn of the forearm seen off the bend plane by motion capture: 27 degrees in CMU 01_01)
    "forearm": {"bend": 165.0, "width": 32.0, "twist": (-110.0, 110.0)},
    # wrist: flexion 80, extension 70, radial deviation 20, ulnar deviation 30; the forearm's turn as twist
    "hand": {"cone": 90.0, "tilt": 0.0, "twist": (-110.0, 110.0)},
    # thoracolumbar spine: flexion 80, extension 25, lateral bending 35, rotation 45 (shared by its joints, but
    # a skeleton may have a single one)
    "spine": {"cone": 55.0, "tilt": 15.0, "twist": (-55.0, 55.0)},
    # cervical spine: flexion 45, extension 45, lateral bending 45, rotation 60 to 80
    "neck": {"cone": 65.0, "tilt": 5.0, "twist": (-90.0, 90.0)},
    "head": {"cone": 65.0, "tilt": 0.0, "twist": (-90.0, 90.0)},
}
"""Per role kind: a cone's half-angle and its tilt off the rest direction (forward for the trunk, down for the
foot, up for the clavicle), a bending joint's largest bend and width, and the twist range."""


SEGMENT_TURN_DEG = 0.01
"""Degrees a segment bone (Rigify's ``thigh.L.001``) may turn about its bone from its rest: held (a hinge's range
cannot be empty), so the bone it continues bends as one bone, as on a skeleton without segments."""


def humanoid_preset(skeleton: Skeleton, labels: Labels | None = None) -> dict[int, Constraint]:
    """Anatomical limits for the joints of ``skeleton`` by their role (see the module's table and :data:`ROM`).

    Args:
        skeleton: the skeleton, in the pose the limits are measured from (its reference pose).
        labels: its :func:`retarget.humanoid.label_skeleton` labels in that pose (default: labelled here).

    Returns:
        ``{joint index: constraint}`` for :func:`retarget.constraints.pack_constraints`. Joints the labeller
        is unsure of, the hips and helper bones get none.
    """
    labels = label_skeleton(skeleton) if labels is None else labels
    up, left, fwd = labels.up, labels.left, labels.forward
    frame = (up, left, fwd)
    dirs = bone_directions(skeleton)
    robot = hinged(labels)
    out: dict[int, Constraint] = {}
    for j, role in labels.joint_roles().items():
        if role in labels.unsure:
            continue
        kind, side = role_kind(role), role_side(role)
        kind = "spine" if kind == "chest" else kind
        b = dirs[j]
        p = int(skeleton.parents[j])
        parent_dir = dirs[p] if p >= 0 else b
        lateral = left if side == "left" else -left
        limits = ROM[kind]
        if j in labels.split:
            axis = labels.split[j][1]
            out[j] = _split_joint(kind, side, axis, _chain_direction(skeleton, labels, dirs, j), parent_dir, frame)
        elif kind == "shin":
            out[j] = _hinge(b, parent_dir, -fwd, -10.0, 150.0) if robot else _capsule(
                b, parent_dir, -fwd, limits["bend"], limits["width"], limits["twist"])  # fmt: skip
        elif kind == "forearm":
            twist = _shifted(limits["twist"], -forearm_turn(skeleton, labels, side))
            out[j] = _hinge(b, parent_dir, fwd, -10.0, 155.0) if robot else _capsule(
                b, parent_dir, fwd, limits["bend"], limits["width"], twist)  # fmt: skip
        elif kind == "thigh":
            out[j] = _ball(_HIP, lateral, up, fwd, limits["twist"], b)
        elif kind == "upper_arm":
            out[j] = _ball(_SHOULDER, lateral, up, fwd, limits["twist"], b, _SHOULDER_TWIST_AXIS)
        else:
            towards = {"foot": -up, "toe": up, "clavicle": up, "hand": fwd}.get(kind, fwd)
            out[j] = _cone(b, towards, limits["tilt"], limits["cone"], limits["twist"])
    for role, segments in labels.segments.items():
        if role in labels.unsure:
            continue
        for j in segments:  # a segment bone continues its bone (Rigify's thigh.L.001): held at its rest turn
            out.setdefault(j, Hinge(tuple(dirs[j]), -SEGMENT_TURN_DEG, SEGMENT_TURN_DEG))
    return out


def _shifted(twist: tuple[float, float], deg: float) -> tuple[float, float]:
    """A twist range moved by ``deg`` degrees, kept within -180..180."""
    return float(np.clip(twist[0] + deg, -180.0, 179.0)), float(np.clip(twist[1] + deg, -179.0, 180.0))


def hinged(labels: Labels) -> bool:
    """Whether the preset gives a skeleton's knees and elbows hinges: one whose joints are split into single-axis
    joints (a robot's ``left_hip_pitch``), whose bending joints then are one-axis too."""
    return bool(labels.split)


def describe_preset(skeleton: Skeleton, preset: dict[int, Constraint], labels: Labels) -> list[tuple[str, str, str]]:
    """``(joint, role, constraint kind)`` rows for every joint the preset limits, in joint order."""
    roles = labels.joint_roles()
    roles.update({j: f"{role} segment" for role, chain in labels.segments.items() for j in chain if j not in roles})
    return [(skeleton.names[j], roles.get(j, "?"), type(c).__name__.lower()) for j, c in sorted(preset.items())]


def _chain_direction(skeleton: Skeleton, labels: Labels, dirs: np.ndarray, j: int) -> np.ndarray:
    """The bone direction at the end of a split joint: that of its last single-axis joint."""
    role = labels.split[j][0]
    while True:
        nxt = [c for c in skeleton.children[j] if labels.split.get(c, (None,))[0] == role]
        if not nxt:
            return dirs[j]
        j = nxt[0]
