"""Variants of a real clip: the SAME world motion re-expressed the ways real files differ (docs/quality.md).

Each variant is built from a real :class:`~retarget.animation.Animation` (the CMU BVH, the sample walk) by exact
operations that leave every original joint's world position unchanged on every frame (to rounding, ~1e-12 m):

* **renaming** in the styles real files use (``_L``/``.L``/``l_``/``Left``, Mixamo, Rigify ``DEF-`` with ``.001``
  segment bones, UE5, opaque glTF numbering);
* **re-framing**: each joint's local frame turned by a constant rotation ``C_j`` (world rotation ``W_j -> W_j C_j``,
  offsets ``T_j -> C_parent^-1 T_j``, local rotations ``L_j -> C_parent^-1 L_j C_j``): bone axes along x or -y,
  and the zero-rotation rest lying along +x (the standing pose then lives in the motion, as Maya exports do);
* **rest changes** (an arms-down rest) that the absolute motion does not see;
* **structure**: a ground root bone above the hips (animated, or static with the hips carrying everything),
  Rigify segment bones split into the limbs, toes removed;
* **units and axes**: Z-up centimetres (``skeleton_to_world`` = the Z-up change, ``meters_per_unit`` 0.01).

Every variant carries its own ground-truth role table (``roles``: role -> joint name), known from the
construction and never from the product's automap, so a benchmark can tell which joint is which.

Roles: ``hips``, ``chest`` (the spine joint the arms branch from), ``neck``, ``head``, ``root`` (ground root bone,
when there is one) and, per side ``left_``/``right_``: ``clavicle``, ``upper_arm``, ``forearm``, ``hand``,
``thigh``, ``shin``, ``foot``, ``toe``.

Inside the library every length is metres and the world is Y-up; the arrays of an :class:`Animation` are
``(F, J, 3)`` translations (metres) and ``(F, J, 4)`` xyzw rotations.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from retarget.animation import Animation
from retarget.rotations import (
    matrix_to_quat,
    quat_between,
    quat_conjugate,
    quat_from_axis_angle,
    quat_identity,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_matrix,
)
from retarget.skeleton import Z_UP_TO_Y_UP, Skeleton

ROOT = Path(__file__).resolve().parents[1]
CMU_BVH = ROOT.parent / "shared" / "data" / "cmu_01_01.bvh"
SAMPLE_DATA = ROOT / "sample_data"

LIMB_PARTS = ("clavicle", "upper_arm", "forearm", "hand", "thigh", "shin", "foot", "toe")
TRUNK_ROLES = ("hips", "chest", "neck", "head")
ROLES = TRUNK_ROLES + tuple(f"{s}_{p}" for s in ("left", "right") for p in LIMB_PARTS)
"""Every role a role table may hold (plus ``root`` for a ground root bone)."""


# --- ground-truth labels of the real sources ------------------------------------------------------------------
# A label is (part, side, k): side "" / "left" / "right"; k numbers joints of the same part along a chain
# (spine 0..n-1 from the hips up, neck 0.., finger 0..). Parts beyond the roles: spine, hip_joint, finger, thumb,
# root, and "<part>_seg" for a segment bone split into a limb (Rigify's ``.001``).


def _sided(left: str, right: str, table: dict[str, tuple[str, int]]) -> dict[str, tuple[str, str, int]]:
    out = {}
    for name, (part, k) in table.items():
        out[name.format(S=left)] = (part, "left", k)
        out[name.format(S=right)] = (part, "right", k)
    return out


_MOCAP_LIMBS = {"{S}UpLeg": ("thigh", 0), "{S}Leg": ("shin", 0), "{S}Foot": ("foot", 0), "{S}Shoulder": ("clavicle", 0),
                "{S}Arm": ("upper_arm", 0), "{S}ForeArm": ("forearm", 0), "{S}Hand": ("hand", 0)}  # fmt: skip
"""``LeftUpLeg``-style limb names, shared by the CMU clip and the sample walk."""

CMU_LABELS: dict[str, tuple[str, str, int]] = {
    "Hips": ("hips", "", 0),
    "LowerBack": ("spine", "", 0),
    "Spine": ("spine", "", 1),
    "Spine1": ("spine", "", 2),
    "Neck": ("neck", "", 0),
    "Neck1": ("neck", "", 1),
    "Head": ("head", "", 0),
    **_sided("L", "R", {"{S}HipJoint": ("hip_joint", 0), "{S}Fingers": ("finger", 1), "{S}Thumb": ("thumb", 0)}),
    **_sided("Left", "Right", {**_MOCAP_LIMBS, "{S}ToeBase": ("toe", 0), "{S}FingerBase": ("finger", 0)}),
}
"""The CMU BVH's joints (``cmu_01_01.bvh``)."""

WALK_LABELS: dict[str, tuple[str, str, int]] = {
    "Hips": ("hips", "", 0),
    "Spine": ("spine", "", 0),
    "Chest": ("spine", "", 1),
    "Neck": ("neck", "", 0),
    "Head": ("head", "", 0),
    **_sided("Left", "Right", {**_MOCAP_LIMBS, "{S}Toe": ("toe", 0)}),
}
"""The sample walk's joints (``sample_data/source_walk.usda``)."""

CHARACTER_LABELS: dict[str, tuple[str, str, int]] = {
    "pelvis": ("hips", "", 0),
    "spine_01": ("spine", "", 0),
    "spine_02": ("spine", "", 1),
    "spine_03": ("spine", "", 2),
    "neck_01": ("neck", "", 0),
    "head": ("head", "", 0),
    **_sided("l", "r", {"clavicle_{S}": ("clavicle", 0), "upperarm_{S}": ("upper_arm", 0),
                        "lowerarm_{S}": ("forearm", 0), "hand_{S}": ("hand", 0), "thigh_{S}": ("thigh", 0),
                        "calf_{S}": ("shin", 0), "foot_{S}": ("foot", 0), "ball_{S}": ("toe", 0)}),
}  # fmt: skip
"""The joints of ``sample_data/target_character.usda``."""

ROBOT_LABELS: dict[str, tuple[str, str, int]] = {
    "pelvis": ("hips", "", 0),
    "torso": ("spine", "", 0),
    "head": ("head", "", 0),
    **_sided("left", "right", {"{S}_shoulder": ("upper_arm", 0), "{S}_elbow": ("forearm", 0),
                               "{S}_wrist": ("hand", 0), "{S}_hip_yaw": ("hip_joint", 0),
                               "{S}_hip_roll": ("hip_joint", 1), "{S}_hip_pitch": ("thigh", 0),
                               "{S}_knee": ("shin", 0), "{S}_ankle": ("foot", 0), "{S}_toe": ("toe", 0)}),
}  # fmt: skip
"""The joints of ``sample_data/target_robot.usda`` (no neck, no clavicles)."""

ARM_PARTS = frozenset({"clavicle", "upper_arm", "forearm", "hand", "finger", "thumb", "upper_arm_seg", "forearm_seg",
                       "upper_arm_twist", "forearm_twist"})  # fmt: skip
LEG_PARTS = frozenset({"hip_joint", "thigh", "shin", "foot", "toe", "thigh_seg", "shin_seg", "thigh_twist",
                       "shin_twist"})  # fmt: skip


def limb_of(label: tuple[str, str, int]) -> str:
    """``"left arm"``, ``"right leg"`` or ``"trunk"`` (hips, spine, neck, head, root) for a joint's label."""
    part, side, _ = label
    if part in ARM_PARTS:
        return f"{side} arm"
    if part in LEG_PARTS:
        return f"{side} leg"
    return "trunk"


@dataclass(frozen=True, eq=False)
class Variant:
    """One re-expression of a clip.

    Attributes:
        name: the variant's name (``"cmu+x_rest+root+opaque"``: the base, then each operation in order).
        animation: the clip on the variant's skeleton; its world joint motion equals the original's.
        labels: ``(part, side, k)`` of each joint (see the module doc), in joint order.
        origin: for each joint, the name of the original joint it is (``""`` for a joint the variant added).
        turn_deg: the whole world motion turned by this many degrees about +y (a skeleton facing elsewhere):
            the original joints move as the original's turned by it.
        exact: ``False`` when the variant loses information (joints merged, fingers replaced): its original
            joints then move only near the original's.
        bvh: keyword arguments of :func:`write_bvh` when the variant is a BVH matter (rotation order, position
            channels, units), so the benchmark writes it as BVH that way; ``None`` otherwise.
    """

    name: str
    animation: Animation
    labels: tuple[tuple[str, str, int], ...]
    origin: tuple[str, ...]
    turn_deg: float = 0.0
    exact: bool = True
    bvh: dict | None = None

    @property
    def skeleton(self) -> Skeleton:
        return self.animation.skeleton

    def limb_of_joint(self, j: int) -> str:
        """:func:`limb_of` joint ``j``'s label."""
        return limb_of(self.labels[j])

    @property
    def roles(self) -> dict[str, str]:
        """Role -> joint name in this variant (only roles the skeleton has)."""
        return roles_from_labels(self.skeleton.names, self.labels)


def roles_from_labels(names, labels) -> dict[str, str]:
    """The role table of joints ``names`` labelled ``labels``; ``chest`` is the highest spine joint, ``neck`` the
    chest when there is no neck joint."""
    out: dict[str, str] = {}
    spine = [(k, n) for n, (p, _, k) in zip(names, labels, strict=True) if p == "spine"]
    for n, (part, side, k) in zip(names, labels, strict=True):
        if part in ("hips", "head", "root") or (part == "neck" and k == 0):
            out[part] = n
        elif part in LIMB_PARTS and side:
            out[f"{side}_{part}"] = n
    if spine:
        out["chest"] = max(spine)[1]
    elif "hips" in out:
        out["chest"] = out["hips"]
    if "neck" not in out and "chest" in out:
        out["neck"] = out["chest"]  # no neck joint (a robot): the chest carries the head
    return out


def original(name: str, animation: Animation, labels: dict[str, tuple[str, str, int]]) -> Variant:
    """The unchanged clip as a variant, its joints labelled by ``labels`` (joint name -> label)."""
    missing = [n for n in animation.skeleton.names if n not in labels]
    if missing:
        raise KeyError(f"{name}: no label for joints {missing}")
    names = animation.skeleton.names
    return Variant(name, _world_rooted(animation), tuple(labels[n] for n in names), tuple(names))


def _world_rooted(anim: Animation) -> Animation:
    """The same clip with ``skeleton_to_world`` baked into the roots (identity ``skeleton_to_world``)."""
    skel = anim.skeleton
    m = skel.skeleton_to_world
    if np.allclose(m, np.eye(4)):
        return anim
    if not np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-9):
        raise ValueError("skeleton_to_world must be rigid")
    roots = skel.parents < 0
    q = matrix_to_quat(m[:3, :3])
    rest_t, rest_r = skel.rest_translations.copy(), skel.rest_rotations.copy()
    rest_t[roots] = rest_t[roots] @ m[:3, :3].T + m[:3, 3]
    rest_r[roots] = quat_multiply(q, rest_r[roots])
    t, r = anim.translations.copy(), anim.rotations.copy()
    t[:, roots] = t[:, roots] @ m[:3, :3].T + m[:3, 3]
    r[:, roots] = quat_multiply(q, r[:, roots])
    new = Skeleton(skel.joint_paths, skel.parents, rest_t, rest_r, np.eye(4), 1.0, "Y", skel.prim_path)
    return Animation(new, t, r, anim.time_codes, anim.time_codes_per_second, anim.scales)


# --- exact operations -----------------------------------------------------------------------------------------


def _with(v: Variant, suffix: str, skel: Skeleton, t, r, labels=None, origin=None) -> Variant:
    a = v.animation
    anim = Animation(skel, t, r, a.time_codes, a.time_codes_per_second)
    return replace(v, name=f"{v.name}+{suffix}" if suffix else v.name, animation=anim,
                   labels=tuple(labels or v.labels), origin=tuple(origin or v.origin))  # fmt: skip


def _world_rotations(skel: Skeleton, rotations: np.ndarray) -> np.ndarray:
    """``(..., J, 4)`` world rotations of local ``rotations`` (skeleton space; ``skeleton_to_world`` is identity)."""
    zero = np.zeros((*np.shape(rotations)[:-1], 3))
    return matrix_to_quat(skel.forward_kinematics(zero, rotations, "skeleton")[..., :3, :3])


def reframe(v: Variant, frames: np.ndarray, suffix: str, rest_rotations: np.ndarray | None = None) -> Variant:
    """Turn each joint's local frame by the constant rotation ``frames[j]`` (``(J, 4)`` xyzw).

    World rotations become ``W_j C_j`` on every frame and in the rest, world positions do not change: offsets
    become ``C_parent^-1 T_j``, local rotations ``C_parent^-1 L_j C_j`` (a root's parent frame is the world).
    ``rest_rotations`` (``(J, 4)``), when given, replaces the re-framed rest rotations (allowed for the roots,
    whose rest rotation no animated value depends on, and for any joint when the new rest is a new pose).
    """
    skel, a = v.skeleton, v.animation
    c = quat_normalize(frames)
    cp = np.where(skel.parents[:, None] >= 0, c[np.maximum(skel.parents, 0)], quat_identity((skel.num_joints,)))
    cpi = quat_conjugate(cp)
    child = skel.parents >= 0

    def local(t, r):
        t2 = np.where(child[:, None], quat_rotate(cpi, t), t)
        return t2, quat_multiply(cpi, quat_multiply(r, c))

    rt, rr = local(skel.rest_translations, skel.rest_rotations)
    if rest_rotations is not None:
        rr = rest_rotations
    t, r = local(a.translations, a.rotations)
    return _with(v, suffix, replace(skel, rest_translations=rt, rest_rotations=rr), t, r)


def zero_rest(v: Variant, turn: np.ndarray, suffix: str, pose: np.ndarray | None = None) -> Variant:
    """A zero-rotation rest shaped as ``pose`` turned by ``turn`` about the root.

    ``pose`` (``(J, 4)``, world rotations of the original joints; the original rest by default) is what the
    offsets take the shape of; ``turn`` (xyzw) rotates it (``+y -> +x`` makes a rest lying along x). Every rest
    rotation is the identity; the motion compensates, so the world motion is unchanged. Like BVH, Maya and
    FBX exports whose offsets hold the whole shape.
    """
    skel = v.skeleton
    world_rest = _world_rotations(skel, skel.rest_rotations) if pose is None else pose
    frames = quat_conjugate(quat_multiply(np.asarray(turn, dtype=np.float64), world_rest))  # C_j = P_j^-1 Q^-1
    return reframe(v, frames, suffix, rest_rotations=quat_identity((skel.num_joints,)))


def _main_child(skel: Skeleton, labels, j: int) -> int | None:
    """The child a joint's bone points at: the one with most joints below it (spine before legs at the hips)."""
    kids = skel.children[j]
    if not kids:
        return None
    spine = [k for k in kids if labels[k][0] in ("spine", "neck", "head")]
    return max(spine or kids, key=lambda k: len(skel.descendants[k]))


def bone_axes(v: Variant, axis: str) -> Variant:
    """Joint frames turned so each bone points along the local ``axis`` (``"x"`` or ``"-y"``) in the rest."""
    skel = v.skeleton
    local_axis = {"x": np.array([1.0, 0, 0]), "-y": np.array([0, -1.0, 0])}[axis]
    second = {"x": np.array([0, 1.0, 0]), "-y": np.array([1.0, 0, 0])}[axis]
    pos = skel.rest_positions(space="skeleton")
    world = _world_rotations(skel, skel.rest_rotations)
    frames = np.empty((skel.num_joints, 4))
    for j in range(skel.num_joints):
        k = _main_child(skel, v.labels, j)
        d = pos[k] - pos[j] if k is not None else np.zeros(3)
        up = j
        while np.linalg.norm(d) < 1e-6 and skel.parents[up] >= 0:  # a leaf or a zero bone: its parent's bone
            up = int(skel.parents[up])
            d = pos[j] - pos[up]
        d = d / np.linalg.norm(d) if np.linalg.norm(d) > 1e-6 else np.array([0, 1.0, 0])
        # the frame B with B @ local_axis = d, then its second axis turned about d towards world z / x
        b = quat_between(local_axis, d)
        want = np.array([0, 0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0, 0])
        s = quat_rotate(b, second)
        w = want - np.dot(want, d) * d
        if np.linalg.norm(w) > 1e-6:
            w /= np.linalg.norm(w)
            ang = np.arctan2(np.dot(np.cross(s, w), d), np.dot(s, w))
            b = quat_multiply(quat_from_axis_angle(d, ang), b)
        frames[j] = quat_multiply(quat_conjugate(world[j]), b)  # C_j = W_j^-1 B_j
    return reframe(v, frames, f"axes_{axis.replace('-', 'neg_')}")


def _arm_turns(v: Variant, down_deg: float) -> dict[int, np.ndarray]:
    """Per upper-arm joint, the world rotation that lowers the rest arm ``down_deg`` below horizontal."""
    skel = v.skeleton
    pos = skel.rest_positions(space="skeleton")
    out = {}
    roles = v.roles
    for side in ("left", "right"):
        ua, fa = roles.get(f"{side}_upper_arm"), roles.get(f"{side}_forearm")
        if ua is None or fa is None:
            continue
        j, k = skel.index(ua), skel.index(fa)
        d = pos[k] - pos[j]
        horiz = np.array([d[0], 0.0, d[2]])
        horiz /= np.linalg.norm(horiz)
        a = np.radians(down_deg)
        out[j] = quat_between(d, np.cos(a) * horiz + np.sin(a) * np.array([0, -1.0, 0]))
    return out


def arms_down(v: Variant, down_deg: float = 60.0) -> Variant:
    """An A/I-pose rest: the rest upper arms turned down; the (absolute) motion is untouched."""
    skel = v.skeleton
    world = _world_rotations(skel, skel.rest_rotations)
    rr = skel.rest_rotations.copy()
    for j, q in _arm_turns(v, down_deg).items():
        p = skel.parents[j]
        rr[j] = quat_multiply(quat_conjugate(world[p]), quat_multiply(q, world[j]))
    a = v.animation
    return _with(v, "arms_down", replace(skel, rest_rotations=rr), a.translations, a.rotations)


def arms_down_zero(v: Variant, down_deg: float = 60.0) -> Variant:
    """An arms-down rest baked into the offsets (zero rest rotations, the motion compensated), as BVH does."""
    skel = v.skeleton
    world = _world_rotations(skel, skel.rest_rotations)
    for j, q in _arm_turns(v, down_deg).items():
        below = [j, *sorted(skel.descendants[j])]
        world[below] = quat_multiply(q, world[below])
    return zero_rest(v, quat_identity(), "arms_down_zero", pose=world)


def x_rest(v: Variant) -> Variant:
    """A zero-rotation rest lying along +x (the body's up turned onto +x about -z): the rest does not stand."""
    turn = quat_from_axis_angle(np.array([0, 0, 1.0]), -np.pi / 2)
    return zero_rest(v, turn, "x_rest")


def split_bone(v: Variant, joint: str, name_part: str, fraction: float = 0.5, label=None) -> Variant:
    """A segment joint inserted on the bone from ``joint`` to its main child, ``fraction`` of the way along
    (labelled ``label``, by default ``("<part>_seg", side, 0)``); it does not turn: ``joint`` carries the motion."""
    skel, a = v.skeleton, v.animation
    j = skel.index(joint)
    k = _main_child(skel, v.labels, j)
    n = skel.num_joints
    order = list(range(k)) + [n] + list(range(k, n))  # the new joint just before the child
    parents = np.append(skel.parents, j)
    parents[k] = n
    ident = quat_identity()

    def split(t, r):
        t = np.concatenate([t, fraction * t[..., k : k + 1, :]], axis=-2)
        t[..., k, :] *= 1.0 - fraction
        r = np.concatenate([r, np.broadcast_to(ident, (*r.shape[:-2], 1, 4))], axis=-2)
        return t, r

    rt, rr = split(skel.rest_translations, skel.rest_rotations)
    t, r = split(a.translations, a.rotations)
    part, side, _ = v.labels[j]
    labels = [*v.labels, label or (f"{part}_seg", side, 0)]
    origin = [*v.origin, ""]
    return _reorder(v, "", order, parents, rt, rr, t, r, labels, origin, name_part)


def _reorder(v, suffix, order, parents, rt, rr, t, r, labels, origin, new_name="added") -> Variant:
    """Joints listed in ``order`` (old indices, the new joint(s) at index >= J), parents re-indexed."""
    skel = v.skeleton
    inv = {old: new for new, old in enumerate(order)}
    par = [inv[int(parents[o])] if parents[o] >= 0 else -1 for o in order]
    added = len(order) - skel.num_joints
    names = list(skel.names) + ([new_name] if added == 1 else [f"{new_name}{i}" for i in range(added)])
    paths = Skeleton.from_offsets([names[o] for o in order], par, rt[order]).joint_paths
    new = replace(skel, joint_paths=paths, parents=np.array(par), rest_translations=rt[order], rest_rotations=rr[order])
    return _with(v, suffix, new, t[:, order], r[:, order], [labels[o] for o in order], [origin[o] for o in order])


def rigify_segments(v: Variant) -> Variant:
    """Rigify's ``.001`` bones: upper arm, forearm, thigh and shin each split in two."""
    for side in ("left", "right"):
        for part in ("upper_arm", "forearm", "thigh", "shin"):
            role = v.roles.get(f"{side}_{part}")
            if role is not None:
                v = split_bone(v, role, f"seg_{side}_{part}")
    return replace(v, name=f"{v.name}+segments")


def ground_root(v: Variant, animated: bool = True) -> Variant:
    """A root bone on the ground above the hips (``y = 0``, the clip's floor).

    ``animated``: the root carries the hips' horizontal motion and heading (yaw), the hips keep the height and
    the rest of their rotation, as Unreal and many mocap libraries export; otherwise the root stays at the
    origin and the hips carry everything. Its rest is the origin, unrotated.
    """
    skel, a = v.skeleton, v.animation
    if skel.parents[0] != -1 or np.count_nonzero(skel.parents < 0) != 1:
        raise ValueError("ground_root needs one root joint")
    f = a.num_frames
    root_t, root_r = np.zeros((f, 3)), quat_identity((f,))
    if animated:
        hips_t, hips_r = a.translations[:, 0], a.rotations[:, 0]
        root_t[:, [0, 2]] = hips_t[:, [0, 2]]
        root_r = _heading(hips_r, v, skel)
    inv = quat_conjugate(root_r)
    hips_t = quat_rotate(inv, a.translations[:, 0] - root_t)
    hips_r = quat_multiply(inv, a.rotations[:, 0])
    t = np.concatenate([root_t[:, None], hips_t[:, None], a.translations[:, 1:]], axis=1)
    r = np.concatenate([root_r[:, None], hips_r[:, None], a.rotations[:, 1:]], axis=1)
    rt = np.concatenate([np.zeros((1, 3)), skel.rest_translations])
    rr = np.concatenate([quat_identity((1,)), skel.rest_rotations])
    parents = np.concatenate([[-1], skel.parents + 1])
    parents[1] = 0
    paths = Skeleton.from_offsets(["root", *skel.names], list(parents), rt).joint_paths
    new = replace(skel, joint_paths=paths, parents=parents, rest_translations=rt, rest_rotations=rr)
    anim = Animation(new, t, r, a.time_codes, a.time_codes_per_second)
    return replace(v, name=f"{v.name}+{'root' if animated else 'static_root'}", animation=anim,
                   labels=(("root", "", 0), *v.labels), origin=("", *v.origin))  # fmt: skip


def _heading(hips_rot: np.ndarray, v: Variant, skel: Skeleton) -> np.ndarray:
    """``(F, 4)`` yaw-only rotations following the body's facing, relative to the rest's facing."""
    roles = v.roles
    pos = skel.rest_positions(space="skeleton")
    left = pos[skel.index(roles["left_thigh"])] - pos[skel.index(roles["right_thigh"])]
    # the hips' rest-relative rotation applied to the rest left direction, flattened: the heading turn
    rel = quat_multiply(hips_rot, quat_conjugate(skel.rest_rotations[0]))
    now = quat_rotate(rel, np.broadcast_to(left, (len(hips_rot), 3)))
    ang = np.arctan2(-now[:, 2], now[:, 0]) - np.arctan2(-left[2], left[0])
    return quat_from_axis_angle(np.array([0, 1.0, 0]), np.unwrap(ang))


def remove_parts(v: Variant, parts: tuple[str, ...], suffix: str) -> Variant:
    """The joints labelled ``parts`` and everything below them removed (the parents become leaves)."""
    skel = v.skeleton
    gone = set()
    for j, (p, _, _) in enumerate(v.labels):
        if p in parts:
            gone |= {j} | set(skel.descendants[j])
    keep = [j for j in range(skel.num_joints) if j not in gone]
    a = v.animation
    return _reorder(v, suffix, keep, skel.parents, skel.rest_translations, skel.rest_rotations, a.translations,
                    a.rotations, v.labels, v.origin)  # fmt: skip


def z_up_cm(v: Variant) -> Variant:
    """The skeleton's space Z-up in centimetres, as USD writes it (``upAxis Z``, ``metersPerUnit 0.01``).

    The library keeps metres inside; ``skeleton_to_world`` becomes the Z-up change, the roots' transforms are
    expressed in the Z-up space, so world positions are unchanged.
    """
    skel, a = v.skeleton, v.animation
    m = np.linalg.inv(Z_UP_TO_Y_UP)[:3, :3]  # world (Y-up) -> skeleton space (Z-up)
    q = matrix_to_quat(m)
    roots = skel.parents < 0
    rt, rr = skel.rest_translations.copy(), skel.rest_rotations.copy()
    rt[roots] = rt[roots] @ m.T
    rr[roots] = quat_multiply(q, rr[roots])
    t, r = a.translations.copy(), a.rotations.copy()
    t[:, roots] = t[:, roots] @ m.T
    r[:, roots] = quat_multiply(q, r[:, roots])
    new = replace(skel, rest_translations=rt, rest_rotations=rr, skeleton_to_world=Z_UP_TO_Y_UP,
                  meters_per_unit=0.01, up_axis="Z")  # fmt: skip
    return _with(v, "z_up_cm", new, t, r)


# --- naming styles ---------------------------------------------------------------------------------------------


def _side_word(style: str, side: str) -> str:
    return {
        "suffix": {"left": "L", "right": "R"},
        "dot": {"left": "L", "right": "R"},
        "prefix": {"left": "l", "right": "r"},
        "leftright": {"left": "Left", "right": "Right"},
        "mixamo": {"left": "Left", "right": "Right"},
        "rigify": {"left": "L", "right": "R"},
        "ue5": {"left": "l", "right": "r"},
        "opaque": {"left": "L", "right": "R"},
    }[style].get(side, "")


_LIMB_WORDS = {
    # style: part -> template; {S} the side word, {k} the chain index (from 1), {k0} from 0
    "suffix": {"hip_joint": "HipJoint_{S}", "clavicle": "Shoulder_{S}", "upper_arm": "UpperArm_{S}",
               "forearm": "LowerArm_{S}", "hand": "Hand_{S}", "finger": "Finger{k}_{S}", "thumb": "Thumb_{S}",
               "thigh": "UpperLeg_{S}", "shin": "LowerLeg_{S}", "foot": "Foot_{S}", "toe": "Toes_{S}"},
    "dot": {"hip_joint": "hip.{S}", "clavicle": "shoulder.{S}", "upper_arm": "upper_arm.{S}", "forearm": "forearm.{S}",
            "hand": "hand.{S}", "finger": "finger{k}.{S}", "thumb": "thumb.{S}", "thigh": "thigh.{S}",
            "shin": "shin.{S}", "foot": "foot.{S}", "toe": "toe.{S}"},
    "prefix": {"hip_joint": "{S}_hip", "clavicle": "{S}_clavicle", "upper_arm": "{S}_upperarm",
               "forearm": "{S}_forearm", "hand": "{S}_hand", "finger": "{S}_finger{k}", "thumb": "{S}_thumb",
               "thigh": "{S}_thigh", "shin": "{S}_calf", "foot": "{S}_foot", "toe": "{S}_toe"},
    "leftright": {"hip_joint": "{S}Hip", "clavicle": "{S}Shoulder", "upper_arm": "{S}UpperArm",
                  "forearm": "{S}LowerArm", "hand": "{S}Hand", "finger": "{S}Index{k}", "thumb": "{S}Thumb1",
                  "thigh": "{S}UpperLeg", "shin": "{S}LowerLeg", "foot": "{S}Foot", "toe": "{S}Toes"},
    "mixamo": {"hip_joint": "{S}HipJoint", "clavicle": "{S}Shoulder", "upper_arm": "{S}Arm", "forearm": "{S}ForeArm",
               "hand": "{S}Hand", "finger": "{S}HandIndex{k}", "thumb": "{S}HandThumb1", "thigh": "{S}UpLeg",
               "shin": "{S}Leg", "foot": "{S}Foot", "toe": "{S}ToeBase"},  # "mixamorig:" added below
    "rigify": {"hip_joint": "DEF-pelvis.{S}", "clavicle": "DEF-shoulder.{S}", "upper_arm": "DEF-upper_arm.{S}",
               "upper_arm_seg": "DEF-upper_arm.{S}.001", "forearm": "DEF-forearm.{S}",
               "forearm_seg": "DEF-forearm.{S}.001", "hand": "DEF-hand.{S}", "finger": "DEF-f_index.0{k}.{S}",
               "thumb": "DEF-thumb.01.{S}", "thigh": "DEF-thigh.{S}", "thigh_seg": "DEF-thigh.{S}.001",
               "shin": "DEF-shin.{S}", "shin_seg": "DEF-shin.{S}.001", "foot": "DEF-foot.{S}", "toe": "DEF-toe.{S}"},
    "ue5": {"hip_joint": "hip_{S}", "clavicle": "clavicle_{S}", "upper_arm": "upperarm_{S}", "forearm": "lowerarm_{S}",
            "hand": "hand_{S}", "finger": "index_0{k}_{S}", "thumb": "thumb_01_{S}", "thigh": "thigh_{S}",
            "shin": "calf_{S}", "foot": "foot_{S}", "toe": "ball_{S}"},
}  # fmt: skip
_LIMB_WORDS["mixamo"] = {part: "mixamorig:" + t for part, t in _LIMB_WORDS["mixamo"].items()}

_TRUNK_WORDS = {
    # style: (root, hips, spine k (from 0), neck k, head)
    "suffix": ("joint_Root", "Hips", lambda k, n: "Spine" if k == 0 else f"Spine{k}",
               lambda k: "Neck" if k == 0 else f"Neck{k}", "Head"),
    "dot": ("root", "hips", lambda k, n: "spine" if k == 0 else ("chest" if k == n - 1 else f"spine{k}"),
            lambda k: "neck" if k == 0 else f"neck{k}", "head"),
    "prefix": ("root", "pelvis", lambda k, n: f"spine{k + 1}", lambda k: f"neck{k + 1}", "head"),
    "leftright": ("Root", "Hips", lambda k, n: (["Spine", "Chest", "UpperChest"][k] if n <= 3 else f"Spine{k}"),
                  lambda k: "Neck" if k == 0 else f"Neck{k}", "Head"),
    "mixamo": ("mixamorig:Root", "mixamorig:Hips", lambda k, n: "mixamorig:Spine" + (str(k) if k else ""),
               lambda k: "mixamorig:Neck" + (str(k) if k else ""), "mixamorig:Head"),
    "rigify": ("root", "DEF-spine", None, None, None),  # numbered along the trunk: DEF-spine.001 ...
    "ue5": ("root", "pelvis", lambda k, n: f"spine_{k + 1:02d}", lambda k: f"neck_{k + 1:02d}", "head"),
}  # fmt: skip

STYLES = ("suffix", "dot", "prefix", "leftright", "mixamo", "rigify", "ue5", "opaque")
"""Naming styles: ``Shoulder_L``/``UpperArm_L`` (a mocap library), ``upper_arm.L``, ``l_upperarm``,
``LeftUpperArm``, ``mixamorig:LeftArm``, Rigify ``DEF-upper_arm.L`` (+ ``.001`` when segments are split),
UE5 ``upperarm_l``, opaque glTF numbering ``torso_joint_1``/``arm_joint_L_3``/``leg_joint_L_5``."""


def style_names(v: Variant, style: str) -> list[str]:
    """The joint names of ``v`` in a naming style (see :data:`STYLES`)."""
    labels = v.labels
    n_spine = sum(1 for p, _, _ in labels if p == "spine")
    if style == "opaque":
        return _opaque_names(v)
    out = []
    for part, side, k in labels:
        if part in ("root", "hips", "spine", "neck", "head") and style == "rigify":
            trunk = {"root": None, "hips": 0, "spine": 1 + k, "neck": 1 + n_spine + k}
            if part == "head":
                trunk["head"] = 1 + n_spine + sum(1 for p, _, _ in labels if p == "neck")
            idx = trunk[part]
            out.append("root" if idx is None else ("DEF-spine" if idx == 0 else f"DEF-spine.{idx:03d}"))
        elif part in ("root", "hips", "spine", "neck", "head"):
            root, hips, spine, neck, head = _TRUNK_WORDS[style]
            out.append({"root": root, "hips": hips, "head": head}.get(part) or
                       (spine(k, n_spine) if part == "spine" else neck(k)))  # fmt: skip
        else:
            words = _LIMB_WORDS[style]
            template = words.get(part) or words[part.removesuffix("_seg")] + "_seg"
            out.append(template.format(S=_side_word(style, side), k=k + 1))
    if len(set(out)) != len(out):
        raise ValueError(f"style {style} gives duplicate names: {out}")
    return out


def _opaque_names(v: Variant) -> list[str]:
    """glTF-style numbering: ``torso_joint_N`` along the trunk, ``arm_joint_S_N`` / ``leg_joint_S_N`` along limbs."""
    arm = ARM_PARTS
    counters: dict[str, int] = {}
    out = []
    for part, side, _ in v.labels:
        if part == "root":
            out.append("root_joint")
            continue
        if part in arm:
            key = f"arm_joint_{_side_word('opaque', side)}"
        elif side:
            key = f"leg_joint_{_side_word('opaque', side)}"
        else:
            key = "torso_joint"
        counters[key] = counters.get(key, 0) + 1
        out.append(f"{key}_{counters[key]}")
    return out


def rename(v: Variant, style: str) -> Variant:
    """The joints renamed in ``style``; topology, rest and motion unchanged."""
    skel, a = v.skeleton, v.animation
    new = Skeleton.from_offsets(style_names(v, style), list(skel.parents), skel.rest_translations, skel.rest_rotations)
    new = replace(skel, joint_paths=new.joint_paths)
    return _with(v, style, new, a.translations, a.rotations)


# --- the catalogue ---------------------------------------------------------------------------------------------


def make_variants(base: Variant) -> list[Variant]:
    """Every variant of ``base`` (one name per variant; the base itself not included)."""
    out = [x_rest(base)]
    out += [rename(base, s) for s in STYLES if s != "rigify"]
    out.append(rename(rigify_segments(base), "rigify"))
    out.append(rename(ground_root(base, animated=True), "ue5"))
    out.append(rename(ground_root(base, animated=False), "suffix"))
    out += [bone_axes(base, "x"), bone_axes(base, "-y"), arms_down(base), arms_down_zero(base)]
    out.append(remove_parts(base, ("toe",), "no_toes"))
    out.append(z_up_cm(base))
    # combinations real files have
    out.append(rename(ground_root(x_rest(base)), "opaque"))
    out.append(rename(bone_axes(x_rest(ground_root(base)), "x"), "suffix"))  # a mocap library's export style
    out.append(z_up_cm(rename(ground_root(base), "ue5")))
    out.append(rename(remove_parts(x_rest(base), ("toe",), "no_toes"), "mixamo"))
    out.append(z_up_cm(rename(bone_axes(arms_down(rigify_segments(base)), "-y"), "rigify")))
    return out


def load_sources(frames: int | None = 300) -> list[Variant]:
    """The real sources as variants: the sample walk and (when it is beside the project) the CMU clip.

    ``frames``: keep at most this many frames of each (``None`` for all).
    """
    from retarget.io import load
    from retarget.io.bvh import read_bvh

    walk = load(SAMPLE_DATA / "source_walk.usda").animation
    out = [original("walk", walk if frames is None else walk.frames(0, frames), WALK_LABELS)]
    if CMU_BVH.exists():
        out.append(original("cmu", read_bvh(CMU_BVH, max_frames=frames), CMU_LABELS))
    return out


def all_by_name(frames: int | None = 300, catalogue=None) -> dict[str, Variant]:
    """Every real source (:func:`load_sources`) and every variant of each in ``catalogue`` (a function of the
    base: :func:`make_variants` by default, or :func:`make_more_variants`), by name."""
    out = {}
    for base in load_sources(frames):
        out.update({v.name: v for v in [base, *(catalogue or make_variants)(base)]})
    return out


# --- writing ---------------------------------------------------------------------------------------------------

_USD_UNSAFE = re.compile(r"[^A-Za-z0-9_]")


def usd_name(name: str) -> str:
    """A joint name as USD exporters write it (``:``, ``-``, ``.`` and other non-identifier characters -> ``_``)."""
    out = _USD_UNSAFE.sub("_", name)
    return "_" + out if out[:1].isdigit() else out


def usd_roles(v: Variant) -> dict[str, str]:
    """The role table of ``v`` as written to USD (names through :func:`usd_name`)."""
    return {role: usd_name(n) for role, n in v.roles.items()}


def write_usd(v: Variant, out: str | Path, *, rest_only: bool = False) -> Path:
    """Write the variant as a UsdSkel file (names through :func:`usd_name`), with its animation unless
    ``rest_only`` (a target). Uses the skeleton's units and up axis."""
    from retarget.io.usd import write_asset

    skel = v.skeleton
    paths = Skeleton.from_offsets([usd_name(n) for n in skel.names], list(skel.parents), skel.rest_translations)
    safe = replace(skel, joint_paths=paths.joint_paths, prim_path="/Root/Skeleton")
    a = v.animation
    anim = None if rest_only else Animation(safe, a.translations, a.rotations, a.time_codes, a.time_codes_per_second)
    return write_asset(out, safe, anim)


def quat_to_euler(q: np.ndarray, order: str = "ZXY") -> np.ndarray:
    """``(..., 3)`` intrinsic Tait-Bryan angles in degrees, ``R = R_a(a) @ R_b(b) @ R_c(c)`` for ``order = "abc"``
    (``"ZXY"``: ``(z, x, y)``), as BVH channels list them; the inverse of
    :func:`retarget.rotations.euler_to_quat` (which takes radians)."""
    i, j, k = ("XYZ".index(c) for c in order.upper())
    s = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    m = quat_to_matrix(q)
    b = np.arcsin(np.clip(s * m[..., i, k], -1.0, 1.0))
    a = np.arctan2(-s * m[..., j, k], m[..., k, k])
    c = np.arctan2(-s * m[..., i, j], m[..., i, i])
    return np.degrees(np.stack([a, b, c], axis=-1))


def write_bvh(v: Variant, out: str | Path, units_per_meter: float = 100.0, rotation_order: str = "ZXY",
              positions: bool = False) -> Path:  # fmt: skip
    """Write the variant as BVH (names kept as they are: ``mixamorig:``, ``DEF-``, ``.L``), Y-up, centimetres
    (``units_per_meter`` 1000: millimetres).

    BVH has no rest rotations: its rest is the zero-rotation pose of the offsets; the motion (root position and
    every joint's rotation, channels in ``rotation_order``) is exact, so the world motion is the variant's.
    ``positions``: position channels on every joint (their constant offsets), as some exporters write. The skeleton
    must be Y-up with non-root translations constant (true of every variant).
    """
    skel, a = v.skeleton, v.animation
    if not np.allclose(skel.skeleton_to_world, np.eye(4)):
        raise ValueError("write_bvh writes Y-up skeletons; convert before z_up_cm")
    if np.count_nonzero(skel.parents < 0) != 1:
        raise ValueError("BVH holds one root")
    lines = ["HIERARCHY"]
    order: list[int] = []  # depth-first, the order of the motion's columns
    moving = np.any(np.abs(a.translations - skel.rest_translations) > 1e-9, axis=(0, 2))
    moving[0] = True  # joints whose translation is animated get position channels
    if positions:
        moving[:] = True
    rot_chans = " ".join(f"{c}rotation" for c in rotation_order.upper())

    def joint(j: int, depth: int) -> None:
        order.append(j)
        pad = "  " * depth
        off = skel.rest_translations[j] * units_per_meter if j else np.zeros(3)
        lines.append(f"{pad}{'ROOT' if j == 0 else 'JOINT'} {skel.names[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        chans = "6 Xposition Yposition Zposition" if moving[j] else "3"
        lines.append(f"{pad}  CHANNELS {chans} {rot_chans}")
        for k in skel.children[j]:
            joint(k, depth + 1)
        if not skel.children[j]:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 1 0", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    joint(0, 0)
    euler = quat_to_euler(a.rotations, rotation_order)  # (F, J, 3)
    cols = []
    for j in order:
        if moving[j]:
            cols.append(a.translations[:, j] * units_per_meter)
        cols.append(euler[:, j])
    rows = np.concatenate(cols, axis=1)
    lines += ["MOTION", f"Frames: {a.num_frames}", f"Frame Time: {1.0 / a.fps:.8f}"]
    lines += [" ".join(f"{x:.6f}" for x in row) for row in rows]
    out = Path(out)
    out.write_text("\n".join(lines) + "\n")
    return out


# --- more kinds real files have (the evaluator's variants) ----------------------------------------------------
# Rest poses (A-pose, palms forward, bent knees and elbows), twist and roll bones (in the chain as Daz Genesis has
# them, leaves beside the chain as UE5 and 3ds Max Biped have them), Biped and Daz naming, 1 and 5 spine joints,
# two necks, a head end joint, five three-joint fingers, a skeleton facing +x or -z, names whose sides lie, other
# joint orders, BVH with other rotation orders, position channels on every joint, and millimetres.

_LIMB_WORDS["biped"] = {
    "hip_joint": "Bip01 {S} Hip", "clavicle": "Bip01 {S} Clavicle", "upper_arm": "Bip01 {S} UpperArm",
    "forearm": "Bip01 {S} Forearm", "hand": "Bip01 {S} Hand", "finger": "Bip01 {S} Finger1{k1}",
    "thumb": "Bip01 {S} Finger0", "thigh": "Bip01 {S} Thigh", "shin": "Bip01 {S} Calf", "foot": "Bip01 {S} Foot",
    "toe": "Bip01 {S} Toe0", "upper_arm_twist": "Bip01 {S} UpperArmTwist", "forearm_twist": "Bip01 {S} ForeArmRoll",
    "thigh_twist": "Bip01 {S} ThighTwist", "shin_twist": "Bip01 {S} CalfTwist",
}  # fmt: skip
_LIMB_WORDS["daz"] = {
    "hip_joint": "{S}Hip", "clavicle": "{S}Collar", "upper_arm": "{S}ShldrBend", "upper_arm_twist": "{S}ShldrTwist",
    "forearm": "{S}ForearmBend", "forearm_twist": "{S}ForearmTwist", "hand": "{S}Hand", "finger": "{S}Index{k}",
    "thumb": "{S}Thumb1", "thigh": "{S}ThighBend", "thigh_twist": "{S}ThighTwist", "shin": "{S}Shin",
    "shin_twist": "{S}ShinTwist", "foot": "{S}Foot", "toe": "{S}Toe",
}  # fmt: skip
_LIMB_WORDS["ue5"].update({"upper_arm_twist": "upperarm_twist_01_{S}", "forearm_twist": "lowerarm_twist_01_{S}",
                           "thigh_twist": "thigh_twist_01_{S}", "shin_twist": "calf_twist_01_{S}"})  # fmt: skip
_TRUNK_WORDS["biped"] = ("Bip01", "Bip01 Pelvis", lambda k, n: "Bip01 Spine" + (str(k) if k else ""),
                         lambda k: "Bip01 Neck" + (str(k) if k else ""), "Bip01 Head")  # fmt: skip
_TRUNK_WORDS["daz"] = ("root", "hip", lambda k, n: (["abdomenLower", "abdomenUpper", "chestLower", "chestUpper"][k]
                                                    if n <= 4 else f"spine{k + 1}"),
                       lambda k: ["neckLower", "neckUpper"][k] if k < 2 else f"neck{k + 1}", "head")  # fmt: skip
_SIDE_WORDS_MORE = {"biped": {"left": "L", "right": "R"}, "daz": {"left": "l", "right": "r"}}

MORE_STYLES = ("biped", "daz")
"""3ds Max Biped (``Bip01 L UpperArm``, ``Bip01 L Forearm``, ``Bip01 Pelvis``, ``Bip01 Spine1``; names with
spaces, so written as BVH) and Daz Genesis (``lShldrBend``/``lShldrTwist``, ``lThighBend``, ``abdomenLower``)."""


def more_names(v: Variant, style: str, swap_sides: bool = False) -> list[str]:
    """The joint names of ``v`` in any style of :data:`STYLES` or :data:`MORE_STYLES`; ``swap_sides`` names every
    left joint as a right one and the other way round (names that lie about the side)."""
    swap = {"left": "right", "right": "left"}
    labels = [(p, swap.get(sd, sd) if swap_sides else sd, k) for p, sd, k in v.labels]
    if style not in MORE_STYLES:
        return style_names(replace(v, labels=tuple(labels)), style)
    root, hips, spine, neck, head = _TRUNK_WORDS[style]
    n_spine = sum(1 for p, _, _ in labels if p == "spine")
    out = []
    for part, side, k in labels:
        if part in ("root", "hips", "spine", "neck", "head"):
            out.append({"root": root, "hips": hips, "head": head}.get(part) or
                       (spine(k, n_spine) if part == "spine" else neck(k)))  # fmt: skip
        elif part in ("head_end",):
            out.append(head + "Nub" if style == "biped" else "head_end")
        else:
            word = _SIDE_WORDS_MORE[style][side]
            out.append(_LIMB_WORDS[style][part].format(S=word, k=k + 1, k1=str(k) if k else ""))
    if len(set(out)) != len(out):
        raise ValueError(f"style {style} gives duplicate names: {out}")
    return out


def rename_more(v: Variant, style: str, swap_sides: bool = False) -> Variant:
    """The joints renamed in any style (:func:`more_names`); topology, rest and motion unchanged."""
    skel, a = v.skeleton, v.animation
    new = Skeleton.from_offsets(more_names(v, style, swap_sides), list(skel.parents), skel.rest_translations)
    suffix = style + ("_mirror_names" if swap_sides else "")
    return _with(v, suffix, replace(skel, joint_paths=new.joint_paths), a.translations, a.rotations)


def _body_axes(v: Variant) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World ``(up, left, forward)`` unit vectors of the rest (up +y; left from the right to the left hip joint)."""
    pos = v.skeleton.rest_positions()
    r = v.roles
    left = pos[v.skeleton.index(r["left_thigh"])] - pos[v.skeleton.index(r["right_thigh"])]
    up = np.array([0.0, 1.0, 0.0])
    left = left - np.dot(left, up) * up
    left /= np.linalg.norm(left)
    return up, left, np.cross(left, up)


def rest_turned(v: Variant, turns: list[tuple[str, np.ndarray]], suffix: str) -> Variant:
    """A new rest: each ``(joint, q)`` turns that joint's rest by the world rotation ``q`` (xyzw) about the
    joint, everything below it turning along; applied in the order given. The motion (absolute local rotations)
    is untouched, so the world motion is the original's and only the rest differs."""
    skel = v.skeleton
    world = _world_rotations(skel, skel.rest_rotations)
    for name, q in turns:
        j = skel.index(name)
        below = [j, *sorted(skel.descendants[j])]
        world[below] = quat_multiply(np.asarray(q, dtype=np.float64), world[below])
    rr = world.copy()
    kids = skel.parents >= 0
    rr[kids] = quat_multiply(quat_conjugate(world[skel.parents[kids]]), world[kids])
    a = v.animation
    return _with(v, suffix, replace(skel, rest_rotations=rr), a.translations, a.rotations)


def a_pose(v: Variant) -> Variant:
    """An A-pose rest: the upper arms 45 degrees below horizontal."""
    return replace(arms_down(v, 45.0), name=f"{v.name}+a_pose")


def palms_forward(v: Variant) -> Variant:
    """A T-pose rest with the palms forward (from the originals' palms down): each forearm supinated, turned 90
    degrees about its own (sideways) bone with the hand and fingers; the upper arm keeps its turn."""
    _, left, _ = _body_axes(v)
    q = quat_from_axis_angle(left, -np.pi / 2)  # about left by -90: palm normal -up -> forward
    return rest_turned(v, [(v.roles[f"{s}_forearm"], q) for s in ("left", "right")], "palms_forward")


def bent_limbs(v: Variant, deg: float = 25.0) -> Variant:
    """A relaxed rest: knees bent ``deg`` (the thighs forward by half of it, the shins back by half, the feet
    flat as they stood) and elbows bent ``deg`` (the hands forward)."""
    up, left, _ = _body_axes(v)
    a = np.radians(deg)
    turns = []
    for s in ("left", "right"):
        turns += [(v.roles[f"{s}_thigh"], quat_from_axis_angle(left, -a / 2)),
                  (v.roles[f"{s}_shin"], quat_from_axis_angle(left, a)),
                  (v.roles[f"{s}_foot"], quat_from_axis_angle(left, -a / 2))]  # fmt: skip
    turns += [(v.roles["left_forearm"], quat_from_axis_angle(up, -a)),
              (v.roles["right_forearm"], quat_from_axis_angle(up, a))]  # fmt: skip
    out = rest_turned(v, turns, "bent_limbs")
    # standing on the same floor: the hips lowered as far as the bent legs raised the feet (the rest's root only)
    skel = out.skeleton
    rise = skel.rest_positions()[:, 1].min() - v.skeleton.rest_positions()[:, 1].min()
    rt = skel.rest_translations.copy()
    rt[skel.parents < 0, 1] -= rise
    return _with(out, "", replace(skel, rest_translations=rt), out.animation.translations, out.animation.rotations)


def chain_twists(v: Variant, parts: tuple[str, ...] = ("upper_arm", "forearm", "thigh")) -> Variant:
    """Twist bones in the limb chains (Daz Genesis' ``lShldrBend -> lShldrTwist -> lForearmBend``): each bone of
    ``parts`` split in two, the second joint carrying the bone's twist about its own axis and the first the rest
    (swing), so the world motion is unchanged to rounding."""
    from retarget.rotations import swing_twist

    for side in ("left", "right"):
        for part in parts:
            joint = v.roles[f"{side}_{part}"]
            v = split_bone(v, joint, f"{joint}Twist", label=(f"{part}_twist", side, 0))
            skel = v.skeleton
            j = skel.index(joint)
            n = next(k for k in skel.children[j] if v.labels[k][0] == f"{part}_twist")
            axis = skel.rest_translations[skel.children[n][0]]
            axis = axis / np.linalg.norm(axis)
            t, r = v.animation.translations, v.animation.rotations.copy()
            delta = quat_multiply(quat_conjugate(skel.rest_rotations[j]), r[:, j])  # L_rest^-1 L(t)
            _, twist = swing_twist(delta, axis)  # about the bone, in the joint's own frame
            r[:, j] = quat_multiply(r[:, j], quat_conjugate(twist))
            r[:, n] = twist
            v = _with(v, "", skel, t, r)
    return replace(v, name=f"{v.name}+chain_twists")


def leaf_twists(v: Variant, parts: tuple[str, ...] = ("upper_arm", "forearm", "thigh")) -> Variant:
    """Twist bones beside the chain (UE5's ``upperarm_twist_01_l``, Biped's ``UpperArmTwist``): a leaf child of
    each bone of ``parts`` halfway along it, turning half the child's twist (an animated helper whose motion the
    original does not have)."""
    from retarget.rotations import swing_twist

    for side in ("left", "right"):
        for part in parts:
            skel, a = v.skeleton, v.animation
            j = skel.index(v.roles[f"{side}_{part}"])
            k = _main_child(skel, v.labels, j)
            n = skel.num_joints
            parents = np.append(skel.parents, j)
            order = list(range(k)) + [n] + list(range(k, n))  # listed before the chain's child
            rt = np.concatenate([skel.rest_translations, 0.5 * skel.rest_translations[k : k + 1]])
            rr = np.concatenate([skel.rest_rotations, quat_identity((1,))])
            axis = skel.rest_translations[k] / np.linalg.norm(skel.rest_translations[k])
            _, twist = swing_twist(quat_multiply(quat_conjugate(skel.rest_rotations[k]), a.rotations[:, k]), axis)
            half = quat_slerp_identity(twist, 0.5)
            t = np.concatenate([a.translations, np.broadcast_to(rt[-1], (a.num_frames, 1, 3))], axis=1)
            r = np.concatenate([a.rotations, half[:, None]], axis=1)
            labels = [*v.labels, (f"{part}_twist", side, 0)]
            v = _reorder(v, "", order, parents, rt, rr, t, r, labels, [*v.origin, ""], f"leaf_{side}_{part}")
    return replace(v, name=f"{v.name}+leaf_twists")


def quat_slerp_identity(q: np.ndarray, fraction: float) -> np.ndarray:
    """``fraction`` of the rotations ``q`` (``(..., 4)``), from the identity."""
    from retarget.rotations import quat_from_rotvec, quat_to_rotvec

    return quat_from_rotvec(fraction * quat_to_rotvec(q))


def spine_count(v: Variant, n: int) -> Variant:
    """The spine (the joints from the hips' child to the chest) with ``n`` joints.

    More: the longest spine bones split (exact: the new joints do not turn). Fewer (``n`` = 1): the joints below
    the chest merged into it, each child keeping its world rotation and its rest offset (the spine's bending
    between them is lost, ``exact`` False), as a rig with one spine bone has it."""

    def spine(x: Variant) -> list[int]:
        return [j for j, (p, _, _) in enumerate(x.labels) if p == "spine"]

    out = v
    while len(spine(out)) < n:
        skel = out.skeleton
        pos = skel.rest_positions()
        inner = [j for j in spine(out) if out.labels[_main_child(skel, out.labels, j)][0] == "spine"]
        j = max(inner, key=lambda j: np.linalg.norm(pos[_main_child(skel, out.labels, j)] - pos[j]))
        out = split_bone(out, skel.names[j], f"spine_split{len(spine(out))}_", label=("spine", "", 99))
    while len(spine(out)) > n:
        out = merge_joint(out, spine(out)[0])
    return replace(_renumbered(out, "spine", "Spine"), name=f"{v.name}+spine{n}")


def _renumbered(v: Variant, part: str, word: str) -> Variant:
    """The joints labelled ``part`` numbered from the hips up (``k`` = 0, 1, ...) and named ``word``,
    ``word1``, ``word2`` ..., as files with such chains name them."""
    skel = v.skeleton
    chain = sorted((j for j, (p, _, _) in enumerate(v.labels) if p == part), key=lambda j: skel.depth[j])
    labels, names = list(v.labels), list(skel.names)
    for k, j in enumerate(chain):
        labels[j] = (part, "", k)
        names[j] = word + (str(k) if k else "")
    paths = Skeleton.from_offsets(names, list(skel.parents), skel.rest_translations).joint_paths
    return _with(v, "", replace(skel, joint_paths=paths), v.animation.translations, v.animation.rotations, labels)


def merge_joint(v: Variant, j: int) -> Variant:
    """Joint ``j`` removed, its children hung from its parent with their world rotations kept and their rest
    offsets (``T_j + R(rest_j) T_k``, constant): positions below move as far as ``j`` turned from its rest."""
    skel, a = v.skeleton, v.animation
    p = int(skel.parents[j])
    rt, rr = skel.rest_translations.copy(), skel.rest_rotations.copy()
    t, r = a.translations.copy(), a.rotations.copy()
    parents = skel.parents.copy()
    for k in skel.children[j]:
        rt[k] = rt[j] + quat_rotate(rr[j], rt[k])
        rr[k] = quat_multiply(rr[j], rr[k])
        t[:, k] = rt[k]
        r[:, k] = quat_multiply(r[:, j], r[:, k])
        parents[k] = p
    keep = [i for i in range(skel.num_joints) if i != j]
    out = _reorder(v, "", keep, parents, rt, rr, t, r, v.labels, v.origin)
    return replace(out, exact=False)


def more_necks(v: Variant, n: int = 2) -> Variant:
    """The neck with ``n`` joints (the neck bone split; exact)."""
    out = v
    while sum(1 for p, _, _ in out.labels if p == "neck") < n:
        necks = [j for j, (p, _, _) in enumerate(out.labels) if p == "neck"]
        out = split_bone(out, out.skeleton.names[necks[-1]], f"neck_split{len(necks)}_", label=("neck", "", 99))
    return replace(_renumbered(out, "neck", "Neck"), name=f"{v.name}+necks{n}")


def head_end(v: Variant, length: float = 0.18) -> Variant:
    """A leaf joint ``length`` metres above the head in the rest (Mixamo's ``HeadTop_End``); exact."""
    skel, a = v.skeleton, v.animation
    j = skel.index(v.roles["head"])
    world = _world_rotations(skel, skel.rest_rotations)
    off = quat_rotate(quat_conjugate(world[j]), np.array([0, length, 0]))
    n = skel.num_joints
    parents = np.append(skel.parents, j)
    rt = np.concatenate([skel.rest_translations, off[None]])
    rr = np.concatenate([skel.rest_rotations, quat_identity((1,))])
    t = np.concatenate([a.translations, np.broadcast_to(off, (a.num_frames, 1, 3))], axis=1)
    r = np.concatenate([a.rotations, quat_identity((a.num_frames, 1))], axis=1)
    out = _reorder(v, "head_end", list(range(n + 1)), parents, rt, rr, t, r, [*v.labels, ("head_end", "", 0)],
                   [*v.origin, ""], "HeadTop_End")  # fmt: skip
    return out


FINGERS = ("Thumb", "Index", "Middle", "Ring", "Pinky")


def five_fingers(v: Variant) -> Variant:
    """Five fingers of three joints on each hand (``LeftHandIndex1..3``, Mixamo-style), the original's finger
    joints removed (``exact`` False when it had some: their motion is lost). The fingers lie along the forearm
    in the rest, side by side across the palm, the thumb forward; they curl slowly in the motion."""
    had = any(p in ("finger", "thumb") for p, _, _ in v.labels)
    out = remove_parts(v, ("finger", "thumb"), "")
    up, left, fwd = _body_axes(out)
    for side in ("left", "right"):
        skel, a = out.skeleton, out.animation
        h = skel.index(out.roles[f"{side}_hand"])
        pos = skel.rest_positions()
        d = pos[h] - pos[skel.index(out.roles[f"{side}_forearm"])]
        d /= np.linalg.norm(d)
        hand_world = _world_rotations(skel, skel.rest_rotations)[h]
        inv = quat_conjugate(hand_world)
        names, parents, rt, labels = list(skel.names), list(skel.parents), list(skel.rest_translations), list(
            out.labels)  # fmt: skip
        curl_axis = np.cross(d, up) if side == "left" else np.cross(up, d)
        for i, finger in enumerate(FINGERS):
            base = 0.03 * d + 0.03 * fwd if i == 0 else 0.09 * d + (2.5 - i) * 0.02 * fwd
            step = (d + fwd) / np.linalg.norm(d + fwd) if i == 0 else d
            prev = h
            for k, length in enumerate((0.035, 0.025, 0.02)):
                off = base if k == 0 else step * length
                names.append(f"{side.title()}Hand{finger}{k + 1}")
                parents.append(prev)
                rt.append(quat_rotate(inv, off))
                labels.append(("thumb" if i == 0 else "finger", side, k))
                prev = len(names) - 1
        m = len(names) - skel.num_joints
        rt = np.array(rt)
        rr = np.concatenate([skel.rest_rotations, quat_identity((m,))])
        # a slow curl about the fingers' own sideways axis (in the hand's frame)
        ang = 0.3 * (1 - np.cos(np.linspace(0, 4 * np.pi, a.num_frames)))
        curl = quat_from_axis_angle(quat_rotate(inv, curl_axis), ang)
        t = np.concatenate([a.translations, np.broadcast_to(rt[skel.num_joints :], (a.num_frames, m, 3))], axis=1)
        r = np.concatenate([a.rotations, np.repeat(curl[:, None], m, axis=1)], axis=1)
        paths = Skeleton.from_offsets(names, parents, rt).joint_paths
        new = replace(skel, joint_paths=paths, parents=np.array(parents), rest_translations=rt, rest_rotations=rr)
        out = _with(out, "", new, t, r, labels, [*out.origin, *([""] * m)])
    return replace(out, name=f"{v.name}+fingers15", exact=v.exact and not had)


def facing(v: Variant, deg: float) -> Variant:
    """The whole clip and its rest turned ``deg`` degrees about +y (the originals face +z: 90 faces +x, 180 -z)."""
    skel, a = v.skeleton, v.animation
    q = quat_from_axis_angle(np.array([0, 1.0, 0]), np.radians(deg))
    roots = skel.parents < 0
    rt, rr = skel.rest_translations.copy(), skel.rest_rotations.copy()
    rt[roots] = quat_rotate(q, rt[roots])
    rr[roots] = quat_multiply(q, rr[roots])
    t, r = a.translations.copy(), a.rotations.copy()
    t[:, roots] = quat_rotate(q, t[:, roots])
    r[:, roots] = quat_multiply(q, r[:, roots])
    name = {90: "facing_x", 180: "facing_neg_z", 270: "facing_neg_x"}.get(int(deg), f"yaw{deg:g}")
    out = _with(v, name, replace(skel, rest_translations=rt, rest_rotations=rr), t, r)
    return replace(out, turn_deg=v.turn_deg + deg)


def reordered(v: Variant, how: str) -> Variant:
    """The joints listed in another order: ``"bfs"`` breadth first (siblings before children), ``"reversed"``
    depth first with each joint's children in reversed order (the CMU legs after the spine and arms)."""
    skel = v.skeleton
    roots = [j for j in range(skel.num_joints) if skel.parents[j] < 0]
    order: list[int] = []
    if how == "bfs":
        level = roots
        while level:
            order += level
            level = [k for j in level for k in skel.children[j]]
    else:

        def visit(j: int) -> None:
            order.append(j)
            for k in reversed(skel.children[j]):
                visit(k)

        for j in roots:
            visit(j)
    a = v.animation
    return _reorder(v, f"order_{how}", order, skel.parents, skel.rest_translations, skel.rest_rotations,
                    a.translations, a.rotations, v.labels, v.origin)  # fmt: skip


def legs_from_spine(v: Variant) -> Variant:
    """The legs hung from the first spine joint instead of the hips (3ds Max Biped's ``Bip01 L Thigh`` under
    ``Bip01 Spine``), with their world motion (:func:`reparented`)."""
    skel = v.skeleton
    hips = skel.index(v.roles["hips"])
    spine = next(k for k in skel.children[hips] if v.labels[k][0] == "spine")
    legs = [k for k in skel.children[hips] if v.limb_of_joint(k).endswith("leg")]
    return reparented(v, legs, spine, "legs_from_spine")


def arms_from_neck(v: Variant) -> Variant:
    """The clavicles hung from the first neck joint instead of the chest (3ds Max Biped's ``Bip01 L Clavicle``
    under ``Bip01 Neck``), with their world motion (:func:`reparented`)."""
    skel = v.skeleton
    chest = skel.index(v.roles["chest"])
    neck = next(k for k in skel.children[chest] if v.labels[k][0] == "neck")
    arms = [k for k in skel.children[chest] if v.limb_of_joint(k).endswith("arm")]
    return reparented(v, arms, neck, "arms_from_neck")


def reparented(v: Variant, joints: list[int], parent: int, suffix: str) -> Variant:
    """``joints`` (children of one joint) hung from ``parent`` instead, each keeping its world motion: its local
    rotation and offset re-expressed in the new parent's frame (the offset is animated unless ``parent`` sits
    where their old parent does and does not move from it, as CMU's spine and neck joints start where their
    parents are)."""
    skel, a = v.skeleton, v.animation
    parents = skel.parents.copy()
    rt, rr = skel.rest_translations.copy(), skel.rest_rotations.copy()
    t, r = a.translations.copy(), a.rotations.copy()
    for k in joints:
        parents[k] = parent
        inv_rest, inv = quat_conjugate(rr[parent]), quat_conjugate(r[:, parent])
        rt[k] = quat_rotate(inv_rest, rt[k] - rt[parent])
        rr[k] = quat_multiply(inv_rest, rr[k])
        t[:, k] = quat_rotate(inv, t[:, k] - t[:, parent])
        r[:, k] = quat_multiply(inv, r[:, k])
    # parents before children: the new parent, then the moved joints, then the rest in their order
    moved = [j for k in joints for j in [k, *sorted(skel.descendants[k])]]
    order = [j for j in range(skel.num_joints) if j not in moved]
    at = order.index(parent) + 1
    order = order[:at] + moved + order[at:]
    return _reorder(v, suffix, order, parents, rt, rr, t, r, v.labels, v.origin)


def as_bvh(v: Variant, suffix: str, **kwargs) -> Variant:
    """The variant to be written as BVH with :func:`write_bvh` ``kwargs`` (``rotation_order``, ``positions``,
    ``units_per_meter``)."""
    return replace(v, name=f"{v.name}+{suffix}", bvh=kwargs)


def make_more_variants(base: Variant) -> list[Variant]:
    """The evaluator's variants of ``base`` (kinds :func:`make_variants` lacks), one name each."""
    out = [a_pose(base), palms_forward(five_fingers(base)), bent_limbs(base)]
    out.append(rename_more(chain_twists(base), "daz"))
    out.append(rename(leaf_twists(base), "ue5"))
    out.append(rename_more(leaf_twists(ground_root(base)), "biped"))
    hips = base.skeleton.index(base.roles["hips"])
    if any(base.labels[k][0] == "spine" and np.allclose(base.skeleton.rest_translations[k], 0.0)
           for k in base.skeleton.children[hips]):  # fmt: skip
        out.append(rename_more(legs_from_spine(ground_root(base)), "biped"))  # Biped's spine starts at the pelvis
    chest = base.skeleton.index(base.roles["chest"])
    if any(base.labels[k][0] == "neck" and np.allclose(base.skeleton.rest_translations[k], 0.0)
           for k in base.skeleton.children[chest]):  # fmt: skip
        out.append(rename_more(arms_from_neck(base), "biped"))  # Biped's neck starts at the chest
    out += [spine_count(base, 1), spine_count(base, 5), more_necks(base, 3), head_end(base), five_fingers(base)]
    out += [facing(base, 90), facing(base, 180)]
    out.append(rename_more(base, "leftright", swap_sides=True))
    out += [reordered(base, "bfs"), reordered(base, "reversed")]
    out.append(as_bvh(base, "bvh_xyz_positions", rotation_order="XYZ", positions=True))
    out.append(as_bvh(base, "bvh_zxy_mm", rotation_order="ZXY", units_per_meter=1000.0))
    # combinations
    out.append(rename_more(facing(bent_limbs(a_pose(base)), 90), "daz", swap_sides=True))
    out.append(five_fingers(head_end(chain_twists(spine_count(base, 5)))))
    return out


# --- non-humanoid skeletons ---------------------------------------------------------------------------------


def non_humanoids() -> dict[str, Skeleton]:
    """Skeletons that are not humanoids (rest only, metres, Y-up): a quadruped, a snake chain, a 2-bone
    cylinder. A retarget onto them must be refused."""
    out = {}
    # quadruped: spine along +z at 0.6 m, four three-joint legs hanging down, neck and head forward, a tail
    names, parents, offs = ["pelvis"], [-1], [[0, 0.6, 0]]

    def add(name, parent, off):
        names.append(name)
        parents.append(names.index(parent))
        offs.append(off)

    add("spine1", "pelvis", [0, 0.02, 0.25])
    add("spine2", "spine1", [0, 0.02, 0.25])
    add("neck", "spine2", [0, 0.15, 0.15])
    add("head", "neck", [0, 0.1, 0.12])
    add("tail1", "pelvis", [0, 0, -0.15])
    add("tail2", "tail1", [0, -0.05, -0.15])
    for end, at in (("front", "spine2"), ("back", "pelvis")):
        for s, x in (("l", 0.12), ("r", -0.12)):
            add(f"{end}_upper_leg_{s}", at, [x, -0.05, 0])
            add(f"{end}_lower_leg_{s}", f"{end}_upper_leg_{s}", [0, -0.25, 0.02])
            add(f"{end}_foot_{s}", f"{end}_lower_leg_{s}", [0, -0.25, -0.02])
            add(f"{end}_toe_{s}", f"{end}_foot_{s}", [0, -0.03, 0.06])
    out["quadruped"] = Skeleton.from_offsets(names, parents, np.array(offs, dtype=np.float64))
    out["snake"] = Skeleton.from_offsets([f"seg{i}" for i in range(12)], [-1, *range(11)],
                                         np.array([[0, 0.05, 0]] + [[0, 0, 0.12]] * 11))  # fmt: skip
    out["cylinder"] = Skeleton.from_offsets(["base", "middle", "top"], [-1, 0, 1],
                                            np.array([[0, 0, 0], [0, 0.5, 0], [0, 0.5, 0]]))  # fmt: skip
    return out
