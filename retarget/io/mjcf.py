"""Robots as targets: MJCF and URDF files compiled by MuJoCo, their bodies as the target skeleton.

The only module that imports ``mujoco`` (lazily: without the ``robot`` extra a robot file gets one line saying
what to install). ``mujoco.MjModel.from_xml_path`` compiles MJCF and URDF alike; this module reads the compiled
model's body tree, joints and geoms:

* every body of the robot's tree (the world body's child holding the free joint, else its largest subtree) is a
  skeleton joint named after the body, whose frame is the body's frame in MuJoCo's world (Z up, metres); a URDF
  is compiled with its links without joints kept as bodies (MuJoCo's URDF reader would weld a fixed-base
  robot's base link into the world, leaving its legs and torso as separate trees);
* a robot without a free joint is bolted to the world: its root is locked where the model puts it, and its qpos
  has no root part. To let its root move, give it one: ``<freejoint/>`` in the MJCF root body, or in a URDF a
  joint of ``type="floating"`` from a link named ``world`` to the base link;
* a body with several rotational joints (``hip_x``, ``hip_y``, ``hip_z`` in one body) gets one skeleton joint per
  MuJoCo joint, at the joint's anchor, named after the joint, the last one taking the body's name: each carries
  one hinge limit, so together their limit is the product of the hinges;
* hinge joints become :class:`~retarget.constraints.Hinge` limits with the model's ranges (unlimited: the whole
  turn), ball joints a cone with a twist range inside the ball's range, the free joint the free root; bodies
  without a rotational joint (and slide joints, held at their reference) are locked at rest.

The skeleton's space is MuJoCo's world (Z up), so ``skeleton_to_world`` is the Z-up to Y-up change, as for a Z-up
USD stage. :class:`RobotModel` keeps the map from skeleton joints back to the model's ``qpos``:
:meth:`RobotModel.qpos` turns a pose of the skeleton into ``(F, nq)`` qpos in MuJoCo's own convention and
:meth:`RobotModel.pose` turns qpos back into a pose.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from retarget.constraints.base import Constraint
from retarget.constraints.frames import JointFrame
from retarget.constraints.hinge import Hinge, pack_hinge
from retarget.constraints.layout import KIND_HINGE
from retarget.errors import InputError
from retarget.io.asset import AssetInfo, SkelAsset
from retarget.io.formats import format_of
from retarget.rotations import quat_conjugate, quat_multiply, quat_rotate, quat_up_row
from retarget.skeleton import Skeleton, up_axis_matrix
from retarget.timings import phase

INSTALL_HINT = "install the robot extra: pip install -e '.[robot]'"
BALL_CONE_SHARE = 0.9
"""A ball joint of range ``r`` becomes a swing cone of ``0.9 r`` and the twist that keeps the whole turn within
``r`` (``cos(r/2) = cos(swing/2) cos(twist/2)``), so its qpos never leaves the model's range."""

FREE, BALL, SLIDE, HINGE = 0, 1, 2, 3
"""MuJoCo's ``mjtJoint`` codes."""
_KIND_NAMES = {FREE: "free", BALL: "ball", SLIDE: "slide", HINGE: "hinge"}


def import_mujoco(path: str | os.PathLike = ""):
    """The ``mujoco`` module, or an :class:`InputError` naming ``path`` and the extra to install."""
    try:
        import mujoco
    except ImportError:
        raise InputError(path, f"a robot model needs MuJoCo; {INSTALL_HINT}") from None
    return mujoco


@contextmanager
def mujoco_warnings(mujoco) -> Iterator[list[str]]:
    """MuJoCo's warnings within the block, kept in the list yielded (one line each) instead of printed: by default
    MuJoCo prints them (not one line) and appends them to a ``MUJOCO_LOG.TXT`` in the current folder."""
    said: list[str] = []
    before = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: said.append(" ".join(str(message).split())))
    try:
        yield said
    finally:
        mujoco.set_mju_user_warning(before)


@dataclass(frozen=True)
class Locked(Constraint):
    """No rotation away from rest: a body welded to its parent (packed as a hinge of empty range)."""

    def pack_frame(self, frame: JointFrame) -> tuple[int, np.ndarray]:
        return KIND_HINGE, pack_hinge(frame.rest_rotation, frame.bone_axis, (1.0, 0.0, 0.0), 0.0, 0.0)


@dataclass(frozen=True)
class RobotJoint:
    """One MuJoCo joint and where it lives in the skeleton.

    Attributes:
        name: the joint's name in the model (``joint{id}`` when unnamed).
        kind: ``"free"``, ``"ball"``, ``"slide"`` or ``"hinge"``.
        skeleton_joint: the skeleton joint it turns (``-1`` for a slide joint or a joint outside the robot's
            tree, a free prop, which are held at their reference).
        qpos_address: first index of its coordinates in ``qpos``.
        axis: ``(3,)`` unit axis in the body's frame (hinge, slide).
        range: ``(lo, hi)`` in radians (hinge), the largest angle (ball, ``(0, r)``), or ``None`` when unlimited.
        qpos0: ``(n,)`` its reference coordinates (a hinge's ``ref``; the free joint's starting pose).
        body: the name of the body it belongs to.
    """

    name: str
    kind: str
    skeleton_joint: int
    qpos_address: int
    axis: tuple[float, float, float]
    range: tuple[float, float] | None
    qpos0: tuple[float, ...]
    body: str

    @property
    def width(self) -> int:
        """How many ``qpos`` entries it has."""
        return {"free": 7, "ball": 4}.get(self.kind, 1)


@dataclass(frozen=True, eq=False)
class RobotModel:
    """What the library keeps of a compiled model beside its skeleton.

    Attributes:
        path: the model file.
        nq: length of the model's ``qpos``.
        qpos0: ``(nq,)`` the model's reference configuration.
        joints: every MuJoCo joint, in the model's order (the order of ``qpos``).
        body_ids: ``(J,)`` the MuJoCo body id each skeleton joint stands for, ``-1`` for the inner joints of a
            body with several rotational joints.
        body_offsets: ``(J, 3)`` where the body's origin is in the skeleton joint's frame (minus the joint's
            anchor), metres; zero for joints at their body's origin.
        limits: skeleton joint index -> its constraint.
        sole_height: MuJoCo's world z of the robot's lowest collision-geom point at ``qpos0``, metres
            (:func:`rest_sole_height`): where its soles are when it stands in its reference pose.
        collision_points: ``(P, 3)`` the corners of every collision geom's bounding box, each in the frame of
            ``collision_joints`` ``(P,)``, its body's skeleton joint, metres: what must stay above the floor.
        top_height: MuJoCo's world z of the robot's highest geom point at ``qpos0`` (a mesh's highest vertex, a
            primitive's bounding box), metres; ``nan`` for a robot without geoms.
    """

    path: str
    nq: int
    qpos0: np.ndarray
    joints: tuple[RobotJoint, ...]
    body_ids: np.ndarray
    body_offsets: np.ndarray
    limits: dict[int, Constraint] = field(default_factory=dict)
    sole_height: float = 0.0
    collision_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    collision_joints: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    top_height: float = float("nan")

    @property
    def height(self) -> float | None:
        """Metres from the soles (:attr:`sole_height`) to the top of the robot (:attr:`top_height`) standing in its
        reference pose, or ``None`` without geoms."""
        return None if np.isnan(self.top_height) else self.top_height - self.sole_height

    def lowest_points(self, world: np.ndarray) -> np.ndarray:
        """``(F,)`` the height of the lowest collision point per frame, from joint transforms ``world``
        ``(F, J, 4, 4)`` in the library's Y-up world (``inf`` for a robot without collision geoms)."""
        return self._lowest(world[:, :, 1, :3], world[:, :, 1, 3])

    def lowest_points_of_pose(self, positions: np.ndarray, rotations: np.ndarray) -> np.ndarray:
        """:meth:`lowest_points` from the joints' world pose: ``(F, J, 3)`` positions (metres, Y-up world) and
        ``(F, J, 4)`` unit xyzw rotations (:meth:`retarget.skeleton.Skeleton.world_pose`)."""
        return self._lowest(quat_up_row(rotations), positions[..., 1])

    def _lowest(self, row: np.ndarray, height: np.ndarray) -> np.ndarray:
        """``(F,)`` lowest collision point from each joint's rotation's height row ``(F, J, 3)`` and height
        ``(F, J)``."""
        if not len(self.collision_points):
            return np.full(len(height), np.inf)
        # a point's height = its joint's height row . point + the joint's height: a product per joint (F, 3) @ (3, P_j)
        out = np.full(len(height), np.inf)
        for j in np.unique(self.collision_joints):
            points = self.collision_points[self.collision_joints == j]
            np.minimum(out, (row[:, j] @ points.T).min(axis=1) + height[:, j], out=out)
        return out

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def qpos_names(self) -> tuple[str, ...]:
        """A name for every qpos entry: ``root_x .. root_qz`` for the free joint, ``name_qw..`` for a ball."""
        out: list[str] = []
        for j in self.joints:
            if j.kind == "free":
                out += [f"{j.name}_{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
            elif j.kind == "ball":
                out += [f"{j.name}_{c}" for c in ("qw", "qx", "qy", "qz")]
            else:
                out.append(j.name)
        return tuple(out)

    @property
    def free_root(self) -> RobotJoint | None:
        """The free joint of the robot's root, or ``None`` for a robot bolted to the world."""
        return next((j for j in self.joints if j.kind == "free" and j.skeleton_joint >= 0), None)

    @property
    def fixed_base(self) -> bool:
        """Whether the robot is bolted to the world (no free root joint): its root cannot move or turn."""
        return self.free_root is None

    def _driven(self) -> list[tuple[RobotJoint, int, int]]:
        """``(joint, qpos address, skeleton joint)`` of every joint that turns a skeleton joint."""
        return [(j, j.qpos_address, j.skeleton_joint) for j in self.joints if j.skeleton_joint >= 0]

    def ball_joints(self) -> list[RobotJoint]:
        """The ball joints that turn a skeleton joint, in model order (for the report's limit figures, the only
        joints whose copied pose is measured by the solver's cones, :func:`retarget.robot_motion.limit_moves`)."""
        return [j for j in self.joints if j.kind == "ball" and j.skeleton_joint >= 0]

    def hinge_columns(self) -> tuple[np.ndarray, list[RobotJoint]]:
        """The qpos columns of the hinge joints and the joints themselves, in model order."""
        hinges = [j for j in self.joints if j.kind == "hinge" and j.skeleton_joint >= 0]
        return np.array([j.qpos_address for j in hinges], dtype=np.int64), hinges

    def qpos(self, skeleton: Skeleton, translations: np.ndarray, rotations: np.ndarray) -> np.ndarray:
        """``(F, nq)`` MuJoCo qpos from a skeleton pose.

        Args:
            skeleton: the robot's skeleton (whose rest rotations the angles are measured from).
            translations: ``(F, J, 3)`` local translations, metres (only the root's is read).
            rotations: ``(F, J, 4)`` local rotations, xyzw.

        Returns:
            Root position (metres, MuJoCo's world) and quaternion (w-x-y-z), hinge angles in radians (the hinge's
            reference plus the turn about its axis from rest, within its range), ball quaternions (w-x-y-z), in
            the model's joint order. Hinge angles without limits are unwrapped over frames.
        """
        rotations = np.asarray(rotations, dtype=np.float64)
        f = rotations.shape[0]
        out = np.broadcast_to(self.qpos0, (f, self.nq)).copy()
        rest = skeleton.rest_rotations
        hinges = []
        for j, a, s in self._driven():
            if j.kind == "free":
                out[:, a : a + 3] = translations[:, s]
                out[:, a + 3 : a + 7] = _wxyz(rotations[:, s])
            elif j.kind == "ball":
                out[:, a : a + 4] = _wxyz(quat_multiply(quat_conjugate(rest[s]), rotations[:, s]))
            elif j.kind == "hinge":
                hinges.append((j, a, s))
        if hinges:  # every hinge at once: (F, H) turns about (H, 3) axes from rest
            joints = np.array([s for _, _, s in hinges])
            cols = np.array([a for _, a, _ in hinges])
            axes = np.array([j.axis for j, _, _ in hinges], dtype=np.float64)
            # r = conj(rest) * rotation is linear in the rotation; only its turn about the axis and its w are read
            basis = quat_multiply(quat_conjugate(rest[joints])[:, None], np.eye(4)[None])  # (H, 4, 4): conj(rest) e_i
            forms = np.concatenate([basis[..., :3] @ axes[:, :, None], basis[..., 3:]], axis=-1)  # (H, 4, 2)
            r = np.einsum("fhi,hik->fhk", rotations[:, joints], forms, optimize=True)
            angle = 2.0 * np.arctan2(r[..., 0], r[..., 1])
            angle = (angle + np.pi) % (2.0 * np.pi) - np.pi
            q = np.array([j.qpos0[0] for j, _, _ in hinges]) + angle
            lo = np.array([j.range[0] if j.range is not None else -np.inf for j, _, _ in hinges])
            hi = np.array([j.range[1] if j.range is not None else np.inf for j, _, _ in hinges])
            free = np.array([j.range is None for j, _, _ in hinges])
            q = np.clip(q, lo, hi)
            if free.any():  # hinge angles without limits are unwrapped over frames
                q[:, free] = np.unwrap(q[:, free], axis=0)
            out[:, cols] = q
        return out

    def pose(self, skeleton: Skeleton, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The skeleton pose ``(translations (F, J, 3), rotations (F, J, 4) xyzw)`` that ``qpos`` ``(F, nq)``
        gives: the inverse of :meth:`qpos` (exact for a qpos within the ranges)."""
        qpos = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
        f = qpos.shape[0]
        trans = np.broadcast_to(skeleton.rest_translations, (f, skeleton.num_joints, 3)).copy()
        rots = np.broadcast_to(skeleton.rest_rotations, (f, skeleton.num_joints, 4)).copy()
        rest = skeleton.rest_rotations
        hinges = []
        for j, a, s in self._driven():
            if j.kind == "free":
                trans[:, s] = qpos[:, a : a + 3]
                rots[:, s] = _xyzw(qpos[:, a + 3 : a + 7])
            elif j.kind == "ball":
                rots[:, s] = quat_multiply(rest[s], _xyzw(qpos[:, a : a + 4]))
            elif j.kind == "hinge":
                hinges.append((j, a, s))
        if hinges:  # every hinge at once: (F, H) angles about (H, 3) axes
            axes = np.array([j.axis for j, _, _ in hinges], dtype=np.float64)
            ref = np.array([j.qpos0[0] for j, _, _ in hinges], dtype=np.float64)
            cols = np.array([a for _, a, _ in hinges])
            joints = np.array([s for _, _, s in hinges])
            # rest * (axis sin(a/2), cos(a/2)) = sin(a/2) rest * (axis, 0) + cos(a/2) rest, for every frame at once
            unit = axes / np.linalg.norm(axes, axis=-1, keepdims=True)
            turned = quat_multiply(rest[joints], np.concatenate([unit, np.zeros((len(unit), 1))], axis=-1))
            half = 0.5 * (qpos[:, cols] - ref)[..., None]
            rots[:, joints] = np.sin(half) * turned + np.cos(half) * rest[joints]
        rots /= np.sqrt(np.einsum("fji,fji->fj", rots, rots))[..., None]
        return trans, rots

    def body_positions(self, skeleton: Skeleton, world: np.ndarray) -> np.ndarray:
        """``(F, B, 3)`` positions of the bodies (``body_ids >= 0``, in skeleton order) in MuJoCo's world, from
        skeleton-space joint transforms ``world`` ``(F, J, 4, 4)``."""
        keep = self.body_ids >= 0
        m = world[:, keep]
        return m[..., :3, 3] + np.einsum("fbij,bj->fbi", m[..., :3, :3], self.body_offsets[keep])


@dataclass(frozen=True, eq=False)
class RobotSkeleton(Skeleton):
    """A :class:`Skeleton` made from a robot model; ``robot`` maps it back to the model's qpos."""

    robot: RobotModel | None = None

    def height(self) -> float:
        """The robot's height, metres: from its soles to its top (:attr:`RobotModel.height`, the geoms, not the
        body origins: a head is a mesh on the torso's body), else the skeleton's."""
        height = self.robot.height if self.robot is not None else None
        return super().height() if height is None else float(height)


def _wxyz(q: np.ndarray) -> np.ndarray:
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def _xyzw(q: np.ndarray) -> np.ndarray:
    q = np.concatenate([q[..., 1:], q[..., :1]], axis=-1)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def compile_model(path: str | os.PathLike):
    """The compiled ``mujoco.MjModel`` of an MJCF or URDF file, or an :class:`InputError` with MuJoCo's
    reason on one line. The last few models are kept in memory; the file's modification time is part of that
    key, so an edited model is compiled again (or loaded from :mod:`retarget.robot_model_cache`, whose key
    hashes the files' bytes)."""
    p = Path(path)
    if not p.exists():
        raise InputError(p, "no such file")
    if p.is_dir():
        raise InputError(p, "is a folder, not a robot model")
    try:
        return _compiled(str(p.resolve()), p.stat().st_mtime_ns)
    except InputError as exc:  # named as the user gave it
        raise InputError(p, exc.reason) from None


@lru_cache(maxsize=4)
def _compiled(path: str, mtime_ns: int):
    """The model as compiled from its files, or as saved by :mod:`retarget.robot_model_cache` from an earlier
    compile of the same files (a model that needs repairing is never saved: its warning appears every time).
    MuJoCo's warnings are Python warnings naming the file; one about a NaN in the file is an :class:`InputError`."""
    import warnings

    mujoco = import_mujoco(path)
    with mujoco_warnings(mujoco) as said:
        model = _compile(mujoco, path)
    for line in dict.fromkeys(said):
        if "NaN" in line:  # MuJoCo compiles it as it is: a NaN position, axis or range reaching the solve
            raise InputError(path, f"the model holds a NaN value (MuJoCo: {line})")
        warnings.warn(f"{path}: MuJoCo: {line}", stacklevel=2)
    return model


def _compile(mujoco, path: str):
    """:func:`_compiled`'s model, its MuJoCo warnings left to the caller."""
    from retarget import robot_model_cache

    urdf = Path(path).suffix.lower() == ".urdf"
    key = robot_model_cache.model_key(mujoco, path)
    model = robot_model_cache.load(mujoco, key)
    if model is not None:
        return model
    try:
        model = mujoco.MjModel.from_xml_path(path) if not urdf else _spec(mujoco, path, urdf, repair=False).compile()
        robot_model_cache.store(mujoco, model, key)
        return model
    except (ValueError, mujoco.FatalError) as exc:
        reason = " ".join(str(exc).split())
    try:  # what a kinematic retarget does not need: masses, and the shapes of meshes that are not there
        model = _spec(mujoco, path, urdf, repair=True).compile()
    except (ValueError, mujoco.FatalError):
        raise InputError(path, f"MuJoCo cannot compile this model ({reason[:300]})") from None
    return model


def _spec(mujoco, path: str, urdf: bool, *, repair: bool):
    """The ``MjSpec`` of a model file. A URDF keeps its links without joints as bodies of their own (MuJoCo's
    URDF reader fuses them into their parents, a fixed-base robot's base link into the world, leaving its legs
    and torso as separate trees). ``repair``: moving bodies without mass (URDF links without ``<inertial>``,
    which kinematics does not need) get a tiny one, and meshes whose files are missing (``package://`` paths of
    a ROS package that is not beside the file, say) are found beside the model or left out with their geoms,
    with a warning naming them."""
    spec = mujoco.MjSpec.from_file(path)
    if urdf:
        spec.compiler.fusestatic = False
    if not repair:
        return spec
    spec.compiler.boundmass, spec.compiler.boundinertia = 1e-6, 1e-12
    folder = Path(path).parent / (spec.meshdir or "")
    missing = []
    for mesh in list(spec.meshes):
        if not mesh.file:
            continue
        found = _mesh_file(Path(path).parent, folder, mesh.file)
        if found is not None:
            mesh.file = str(found)
            continue
        missing.append(mesh.file)
        for geom in [g for g in spec.geoms if g.meshname == mesh.name]:
            spec.delete(geom)
        spec.delete(mesh)
    if missing:
        import warnings

        warnings.warn(f"{path}: {len(missing)} mesh file(s) not found ({', '.join(missing[:3])}"
                      f"{', ...' if len(missing) > 3 else ''}); their geoms are left out (the joints are "
                      f"retargeted as they are; the preview and the self-contact checks lose those shapes)",
                      UserWarning, stacklevel=2)  # fmt: skip
    return spec


def _mesh_file(model_dir: Path, mesh_dir: Path, file: str) -> Path | None:
    """Where a model's mesh ``file`` is: as given (absolute, or under the mesh folder), or for a ROS
    ``package://NAME/rest`` path, ``rest`` under the model's folder or its parent (a package checked out
    beside it); ``None`` when none exists. Only regular files count (never a device or a folder)."""
    rel = file.split("://", 1)[1].split("/", 1)[-1] if file.startswith("package://") else file
    candidates = [Path(rel)] if os.path.isabs(rel) else [mesh_dir / rel, model_dir / rel, model_dir.parent / rel]
    return next((c for c in candidates if c.is_file()), None)


def names(model, kind: str) -> list[str]:
    """The names of every body, joint or geom (``kind``: ``"body"``, ``"joint"``, ``"geom"``) of ``model``,
    ``{kind}{id}`` for the unnamed ones, with ``/`` (a path separator here) made ``_``."""
    import mujoco

    obj = {"body": mujoco.mjtObj.mjOBJ_BODY, "joint": mujoco.mjtObj.mjOBJ_JOINT, "geom": mujoco.mjtObj.mjOBJ_GEOM}
    count = {"body": model.nbody, "joint": model.njnt, "geom": model.ngeom}[kind]
    return [(mujoco.mj_id2name(model, obj[kind], i) or f"{kind}{i}").replace("/", "_") for i in range(count)]


def robot_root(model) -> int:
    """The body id of the robot's root: of the world's children with a free joint (else of all of them), the one
    with the most bodies below it (a robot beside free props, or bolted to the world)."""
    kids = [b for b in range(1, model.nbody) if model.body_parentid[b] == 0]
    if not kids:
        raise ValueError("the model has no bodies besides the world")
    free = [b for b in kids if any(model.jnt_type[model.body_jntadr[b] + k] == FREE
                                   for k in range(model.body_jntnum[b]))]  # fmt: skip
    size = {b: 0 for b in kids}
    for b in range(1, model.nbody):
        top = b
        while model.body_parentid[top] != 0:
            top = int(model.body_parentid[top])
        size[top] += 1
    return max(free or kids, key=lambda b: size[b])


def read_robot(path: str | os.PathLike) -> RobotSkeleton:
    """The robot in an MJCF or URDF file as a target skeleton (see the module docstring)."""
    model = compile_model(path)
    _warn_coupled_joints(path, model)
    try:
        return skeleton_from_model(model, str(path))
    except ValueError as exc:
        raise InputError(path, str(exc)) from None


def _warn_coupled_joints(path: str | os.PathLike, model) -> None:
    """A warning naming the joints an equality couples (a URDF ``<mimic>``, an MJCF ``<equality><joint>``): the
    retarget solves every joint on its own, so its trajectory may break the coupling."""
    import warnings

    import mujoco

    joints = names(model, "joint")
    pairs = [f"{joints[model.eq_obj1id[i]]}~{joints[model.eq_obj2id[i]]}" for i in range(model.neq)
             if model.eq_type[i] == mujoco.mjtEq.mjEQ_JOINT and model.eq_obj2id[i] >= 0]  # fmt: skip
    if pairs:
        warnings.warn(f"{path}: joints coupled by an equality (a URDF mimic) are solved independently, so the "
                      f"trajectory may break the coupling: {', '.join(pairs[:4])}{', ...' if len(pairs) > 4 else ''}",
                      UserWarning, stacklevel=3)  # fmt: skip


def read(
    path: str | os.PathLike, skeleton: str | None = None, *, meters_per_unit: float | None = None,
    warn_units: bool = True,
) -> SkelAsset:  # fmt: skip
    """The format table's reader (:mod:`retarget.io.formats`): the robot as a :class:`SkelAsset` of its
    :class:`RobotSkeleton` and visual geoms (:func:`robot_meshes`), Z-up metres, without animation or clock.
    A model holds one robot and is in metres: ``skeleton`` and ``meters_per_unit`` are not used. Timed as the
    phase ``robot model read`` (:mod:`retarget.timings`): the work a batch does once per robot, not per clip."""
    with phase("robot model read"):
        robot = read_robot(path)
        meshes = robot_meshes(compile_model(path), robot)
    info = AssetInfo("Z", True, 1.0, True, 1.0, False, 0.0, 0.0)  # no clock: a pose, not a clip
    return SkelAsset(str(path), robot, None, meshes, info, tuple(m.name for m in meshes))


def skeleton_from_model(model, path: str = "") -> RobotSkeleton:
    """A :class:`RobotSkeleton` from a compiled ``mujoco.MjModel`` (``path`` is kept for messages)."""
    body_names, joint_names = names(model, "body"), names(model, "joint")
    root = robot_root(model)
    in_tree = np.zeros(model.nbody, dtype=bool)
    in_tree[root] = True
    for b in range(root + 1, model.nbody):  # MuJoCo numbers bodies parents first
        in_tree[b] = in_tree[model.body_parentid[b]]
    used_names = set(body_names)
    paths: list[str] = []
    parents: list[int] = []
    trans: list[np.ndarray] = []
    rots: list[np.ndarray] = []
    body_ids: list[int] = []
    offsets: list[np.ndarray] = []
    joints: list[RobotJoint] = []
    limits: dict[int, Constraint] = {}
    pending: list[tuple[int, int]] = []  # (skeleton joint, mujoco joint) of hinge and ball joints
    last_of_body: dict[int, int] = {}
    anchor_of_body: dict[int, np.ndarray] = {}

    def add(name: str, parent: int, t: np.ndarray, r: np.ndarray, body: int, offset: np.ndarray) -> int:
        paths.append(name if parent < 0 else f"{paths[parent]}/{name}")
        parents.append(parent)
        trans.append(np.asarray(t, dtype=np.float64))
        rots.append(np.asarray(r, dtype=np.float64))
        body_ids.append(body)
        offsets.append(np.asarray(offset, dtype=np.float64))
        return len(paths) - 1

    for b in np.flatnonzero(in_tree):
        b = int(b)
        jids = [int(model.body_jntadr[b]) + k for k in range(int(model.body_jntnum[b]))]
        kinds = [int(model.jnt_type[j]) for j in jids]
        if FREE in kinds and b != root:
            raise ValueError(f"body {body_names[b]!r} has a free joint but is not the robot's root")
        turning = [j for j, k in zip(jids, kinds, strict=True) if k in (HINGE, BALL)]
        parent_b = int(model.body_parentid[b])
        pos = np.array(model.body_pos[b], dtype=np.float64)
        quat = _xyzw(np.array(model.body_quat[b], dtype=np.float64))
        if b == root:
            parent, prev_anchor = -1, np.zeros(3)
        else:
            parent, prev_anchor = last_of_body[parent_b], anchor_of_body[parent_b]
        anchors = [np.array(model.jnt_pos[j], dtype=np.float64) for j in turning] or [np.zeros(3)]
        # the first skeleton joint of the body sits at its first anchor: T(pos - a_parent) R(quat) T(a_1)
        t = pos - prev_anchor + quat_rotate(quat, anchors[0])
        if b == root and FREE in kinds:
            t, anchors = pos, [np.zeros(3)]
        r = quat
        for k in range(max(len(turning), 1)):
            last = k == max(len(turning), 1) - 1
            if last:
                name = body_names[b]
            else:
                name = joint_names[turning[k]]
                name = name if name not in used_names else f"{body_names[b]}.{name}"
                used_names.add(name)
            s = add(name, parent, t, r, b if last else -1, -anchors[k] if last else np.zeros(3))
            if turning:
                pending.append((s, turning[k]))
            parent = s
            if not last:
                t, r = anchors[k + 1] - anchors[k], np.array([0.0, 0.0, 0.0, 1.0])
        last_of_body[b] = parent
        anchor_of_body[b] = anchors[-1]
        if not turning and FREE not in kinds:
            limits[parent] = Locked()
        for j, k in zip(jids, kinds, strict=True):
            if k == FREE:
                joints.append(_joint(model, j, joint_names[j], "free", parent, body_names[b]))
            elif k == SLIDE:
                joints.append(_joint(model, j, joint_names[j], "slide", -1, body_names[b]))
    for s, j in pending:
        kind = _KIND_NAMES[int(model.jnt_type[j])]
        joints.append(_joint(model, j, joint_names[j], kind, s, body_names[int(model.jnt_bodyid[j])]))
    for j in range(model.njnt):  # joints of bodies outside the robot's tree: held at their reference
        body = int(model.jnt_bodyid[j])
        if not in_tree[body]:
            joints.append(_joint(model, j, joint_names[j], _KIND_NAMES[int(model.jnt_type[j])], -1, body_names[body]))
    joints.sort(key=lambda jt: jt.qpos_address)
    skeleton = Skeleton(tuple(paths), np.array(parents), np.array(trans), np.array(rots), up_axis_matrix("Z"),
                        meters_per_unit=1.0, up_axis="Z")  # fmt: skip
    limits.update(_limits(skeleton, joints))
    points, point_joints = _collision_points(model, np.array(body_ids), np.array(offsets))
    robot = RobotModel(path, int(model.nq), np.array(model.qpos0, dtype=np.float64), tuple(joints),
                       np.array(body_ids), np.array(offsets), limits, rest_sole_height(model), points,
                       point_joints, rest_top_height(model, np.flatnonzero(in_tree)))  # fmt: skip
    return RobotSkeleton(skeleton.joint_paths, skeleton.parents, skeleton.rest_translations, skeleton.rest_rotations,
                         skeleton.skeleton_to_world, meters_per_unit=1.0, up_axis="Z", robot=robot)  # fmt: skip


def _joint(model, j: int, name: str, kind: str, skeleton_joint: int, body: str) -> RobotJoint:
    a = int(model.jnt_qposadr[j])
    width = {"free": 7, "ball": 4}.get(kind, 1)
    limited = bool(model.jnt_limited[j]) and kind in ("hinge", "ball", "slide")
    rng = (float(model.jnt_range[j, 0]), float(model.jnt_range[j, 1])) if limited else None
    axis = np.array(model.jnt_axis[j], dtype=np.float64)
    axis = axis / max(np.linalg.norm(axis), 1e-12)
    return RobotJoint(name, kind, skeleton_joint, a, tuple(float(v) for v in axis), rng,
                      tuple(float(v) for v in model.qpos0[a : a + width]), body)  # fmt: skip


def _limits(skeleton: Skeleton, joints: list[RobotJoint]) -> dict[int, Constraint]:
    """The constraint of every skeleton joint a hinge or ball joint turns (axes to the world at rest)."""
    from retarget.constraints.frames import joint_frames
    from retarget.constraints.kusudama import Cone, Kusudama

    frames = joint_frames(skeleton)
    out: dict[int, Constraint] = {}
    for j in joints:
        s = j.skeleton_joint
        if j.kind == "hinge":
            world_axis = quat_rotate(frames[s].world_rotation, np.asarray(j.axis))
            lo, hi = (-np.pi, np.pi) if j.range is None else (j.range[0] - j.qpos0[0], j.range[1] - j.qpos0[0])
            lo, hi = np.degrees(max(lo, -np.pi)), np.degrees(min(hi, np.pi))
            out[s] = Hinge(tuple(world_axis), lo, hi) if hi > lo else Locked()
        elif j.kind == "ball" and j.range is not None and 0.0 < j.range[1] < np.pi:
            r = j.range[1]
            swing = BALL_CONE_SHARE * r
            twist = 2.0 * np.arccos(min(1.0, np.cos(r / 2) / np.cos(swing / 2)))
            cone = Cone(tuple(frames[s].bone_direction), float(np.degrees(swing)))
            out[s] = Kusudama((cone,), (-float(np.degrees(twist)), float(np.degrees(twist))))
    return out


def describe_robot(path: str | os.PathLike) -> dict:
    """What ``retarget inspect`` shows for a robot: bodies (with parents), joints (kind, axis, range, qpos
    address) and the skeleton it becomes."""
    skel = read_robot(path)
    model = compile_model(path)
    body_names = names(model, "body")
    robot = skel.robot
    return {
        "file": str(path),
        "format": format_of(path).name,
        "up_axis": "Z",
        "meters_per_unit": 1.0,
        "nq": robot.nq,
        "bodies": [
            {"name": body_names[b], "parent": body_names[int(model.body_parentid[b])] if b else None}
            for b in range(model.nbody)
        ],  # fmt: skip
        "joints": [
            {
                "name": j.name,
                "kind": j.kind,
                "body": j.body,
                "qpos": j.qpos_address,
                "axis": list(j.axis),
                "range_rad": list(j.range) if j.range is not None else None,
            }
            for j in robot.joints
        ],  # fmt: skip
        "skeleton": {
            "joints": skel.num_joints,
            "height_m": round(skel.height(), 4),
            "hierarchy": [{"name": n, "parent": int(p)} for n, p in zip(skel.names, skel.parents, strict=True)],
        },
    }


def describe(path: str | os.PathLike, meters_per_unit: float | None = None) -> dict:
    """The format table's ``describe``: :func:`describe_robot` (``meters_per_unit`` does not apply)."""
    return describe_robot(path)


def _collision_geoms(model) -> np.ndarray:
    """Ids of the geoms that take part in collisions, on the robot's bodies (not the world's floor)."""
    collide = (np.asarray(model.geom_contype) != 0) | (np.asarray(model.geom_conaffinity) != 0)
    return np.flatnonzero(collide & (np.asarray(model.geom_bodyid) != 0))


_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)


def _collision_points(model, body_ids: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bounding-box corners of every collision geom in its body's skeleton joint frame, and that joint."""
    joint_of_body = {int(b): j for j, b in enumerate(body_ids) if b >= 0}
    points, joints = [], []
    for g in _collision_geoms(model):
        j = joint_of_body.get(int(model.geom_bodyid[g]))
        if j is None:
            continue
        aabb = np.asarray(model.geom_aabb[g], dtype=np.float64)
        local = aabb[:3] + _CORNERS * aabb[3:]
        in_body = np.asarray(model.geom_pos[g]) + quat_rotate(_xyzw(np.asarray(model.geom_quat[g])), local)
        points.append(in_body + offsets[j])
        joints.append(np.full(8, j))
    if not points:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    return np.concatenate(points), np.concatenate(joints)


def rest_sole_height(model) -> float:
    """Height (MuJoCo's world z, metres) of the robot's lowest collision-geom point at ``qpos0``: the lowest corner
    of each geom's bounding box (exact for spheres, boxes and capsules standing upright, a little low for meshes).
    """
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    geoms = _collision_geoms(model)
    if not len(geoms):
        return 0.0
    aabb = np.asarray(model.geom_aabb)[geoms]  # (G, 6): centre and half sizes in the geom's frame
    local = aabb[:, None, :3] + _CORNERS[None] * aabb[:, None, 3:]
    mats = np.asarray(data.geom_xmat)[geoms].reshape(-1, 3, 3)
    world = np.asarray(data.geom_xpos)[geoms, None] + np.einsum("gij,gkj->gki", mats, local)
    return float(world[..., 2].min())


def rest_top_height(model, bodies: np.ndarray) -> float:
    """Height (MuJoCo's world z, metres) of the highest point of any geom on ``bodies`` at ``qpos0``: a mesh's
    highest vertex, a primitive's highest bounding-box corner; ``nan`` when they have no geoms."""
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    top = -np.inf
    for g in np.flatnonzero(np.isin(np.asarray(model.geom_bodyid), bodies)):
        mat = np.asarray(data.geom_xmat[g]).reshape(3, 3)
        if int(model.geom_type[g]) == 7:  # mesh
            mesh = int(model.geom_dataid[g])
            v0, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
            local = np.asarray(model.mesh_vert[v0 : v0 + nv], dtype=np.float64)
        elif int(model.geom_type[g]) == 0:  # a plane has no top
            continue
        else:
            aabb = np.asarray(model.geom_aabb[g], dtype=np.float64)
            local = aabb[:3] + _CORNERS * aabb[3:]
        top = max(top, float((data.geom_xpos[g, 2] + local @ mat[2]).max()))
    return top if np.isfinite(top) else float("nan")


def _quaternion_columns(model) -> np.ndarray:
    """``(Q, 4)`` qpos columns of the free and ball joints' quaternions (w first)."""
    types, starts = np.asarray(model.jnt_type), np.asarray(model.jnt_qposadr)
    firsts = [int(a) + (3 if int(t) == 0 else 0) for t, a in zip(types, starts, strict=True) if int(t) in (0, 1)]
    return np.array([[a, a + 1, a + 2, a + 3] for a in firsts], dtype=np.int64).reshape(-1, 4)


def _carried_columns(model) -> np.ndarray:
    """The qpos columns of the root's free joint position when every body but the world's is the robot's (its
    root's subtree, :func:`robot_root`): moving the whole robot then moves every pair of bodies together, so the
    contacts between them (directions, depths) stay what they were; none otherwise (a prop or a fixed body beside
    the robot, whose contacts with it change)."""
    try:
        root = robot_root(model)
    except ValueError:
        return np.zeros(0, dtype=np.int64)
    tops = np.arange(model.nbody)
    parent = np.asarray(model.body_parentid)
    while np.any(parent[tops[1:]] != 0):  # each body's ancestor below the world
        tops[1:] = np.where(parent[tops[1:]] != 0, parent[tops[1:]], tops[1:])
    free = [k for k in range(model.body_jntnum[root]) if model.jnt_type[model.body_jntadr[root] + k] == FREE]
    if not free or np.any(tops[1:] != root):
        return np.zeros(0, dtype=np.int64)
    start = int(model.jnt_qposadr[model.body_jntadr[root] + free[0]])
    return np.arange(start, start + 3)


def _memo_keys(model, qpos: np.ndarray) -> list[bytes]:
    """A key per qpos row: its bytes with every quaternion turned to ``w >= 0`` (``q`` and ``-q`` give MuJoCo the
    same rotation matrices to the last bit, so the same contacts), without the root's position where moving the
    whole robot changes no contact between its bodies (:func:`_carried_columns`: the floor pass lifts frames
    the solve's checks saw)."""
    q = np.array(qpos, dtype=np.float64)
    for cols in _quaternion_columns(model):
        q[:, cols] *= np.where(q[:, cols[0]] < 0, -1.0, 1.0)[:, None]
    q[:, _carried_columns(model)] = 0.0
    return [row.tobytes() for row in q]


def _kept_geom_pairs(model) -> np.ndarray:
    """``(G, G)`` bool: whether a contact between two geoms counts as a self-contact, their bodies being robot
    bodies (not the world) that are neither the same nor parent and child."""
    parent, body = np.asarray(model.body_parentid), np.asarray(model.geom_bodyid)
    a, b = body[:, None], body[None, :]
    return (a != 0) & (b != 0) & (a != b) & (parent[a] != b) & (parent[b] != a)


def self_contacts(model, qpos: np.ndarray, memo: dict | None = None):
    """For each frame of ``qpos`` ``(F, nq)``, the contacts MuJoCo's collision detection finds between collision
    geoms of two robot bodies that are not parent and child (contacts with the world are left out): a list per
    frame of ``(body1, body2, normal, distance)``, the normal ``(3,)`` pointing from body1 to body2 in MuJoCo's
    world and the distance in metres (negative: penetration).

    ``memo``: a dict (empty at first) kept by the caller and passed to each call; a frame whose
    qpos (up to quaternion signs) one of them saw takes the contacts found then (a solve's last check and the
    report's count on the final trajectory share most frames)."""
    import mujoco

    data = mujoco.MjData(model)
    qpos = np.asarray(qpos, dtype=np.float64)
    memo = {} if memo is None else memo
    if memo.get("model") is not model:  # another model's contacts (an edited file compiled again): forgotten
        memo.clear()
        memo["model"] = model
    kept, body = _kept_geom_pairs(model), np.asarray(model.geom_bodyid)
    into, kinematics, collision = data.qpos, mujoco.mj_kinematics, mujoco.mj_collision  # looked up once
    out = []
    for q, key in zip(qpos, _memo_keys(model, qpos), strict=True):
        found = memo.get(key)
        if found is None:
            into[:] = q
            kinematics(model, data)
            collision(model, data)
            found = []
            if data.ncon:
                con = data.contact
                g1, g2 = con.geom1, con.geom2
                keep = np.flatnonzero(kept[g1, g2])
                if len(keep):
                    normals, dists = con.frame[keep, :3], con.dist[keep].tolist()
                    a, b = body[g1[keep]].tolist(), body[g2[keep]].tolist()
                    found = list(zip(a, b, normals, dists, strict=True))
            memo[key] = found
        out.append(found)
    return out


def self_collisions(model, qpos: np.ndarray, memo: dict | None = None) -> np.ndarray:
    """``(F,)`` bool: frames of ``qpos`` ``(F, nq)`` with a contact of :func:`self_contacts` (``memo``: its)."""
    return np.array([bool(c) for c in self_contacts(model, qpos, memo)], dtype=bool)


def _primitive(kind: int, size: np.ndarray):
    """``(vertices, faces)`` of a MuJoCo primitive geom in its own frame, or ``None`` (planes, height fields)."""
    import logging

    import trimesh

    logging.getLogger("trimesh").setLevel(logging.ERROR)
    if kind == 2:  # sphere
        m = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif kind == 4:  # ellipsoid
        m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        m.apply_scale(size[:3])
    elif kind == 3:  # capsule: radius, half-length along z
        m = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[8, 12])
    elif kind == 5:  # cylinder
        m = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=16)
    elif kind == 6:  # box: half extents
        m = trimesh.creation.box(extents=2 * size[:3])
    else:
        return None
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def robot_meshes(model, skeleton: Skeleton) -> tuple:
    """The robot's visual geoms as one rigid :class:`~retarget.mesh.SkinnedMesh` bound to the skeleton: every
    vertex follows its body's skeleton joint with weight 1, at its place with the robot in ``qpos0`` (skeleton
    space, metres). Visual geoms are those that never collide (``contype = conaffinity = 0``), or every geom
    when there are none; meshes come from the compiled model, primitives are made with trimesh."""
    import mujoco

    from retarget.mesh import SkinnedMesh

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    robot = skeleton.robot
    joint_of_body = {int(b): j for j, b in enumerate(robot.body_ids) if b >= 0}
    visual = (np.asarray(model.geom_contype) == 0) & (np.asarray(model.geom_conaffinity) == 0)
    geoms = np.flatnonzero(visual) if visual.any() else np.arange(model.ngeom)
    points, faces, joints = [], [], []
    count = 0
    for g in geoms:
        body = int(model.geom_bodyid[g])
        if body not in joint_of_body:
            continue
        kind = int(model.geom_type[g])
        if kind == 7:  # mesh
            mesh = int(model.geom_dataid[g])
            v0, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
            f0, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
            verts = np.asarray(model.mesh_vert[v0 : v0 + nv], dtype=np.float64)
            tris = np.asarray(model.mesh_face[f0 : f0 + nf], dtype=np.int64)
        else:
            made = _primitive(kind, np.asarray(model.geom_size[g], dtype=np.float64))
            if made is None:
                continue
            verts, tris = made
        world = data.geom_xpos[g] + verts @ np.asarray(data.geom_xmat[g]).reshape(3, 3).T
        points.append(world)
        faces.append(tris + count)
        joints.append(np.full(len(verts), joint_of_body[body]))
        count += len(verts)
    if not points:
        return ()
    tri = np.concatenate(faces)
    return (SkinnedMesh("robot", np.concatenate(points), np.full(len(tri), 3), tri.reshape(-1),
                        np.concatenate(joints), np.ones(count)),)  # fmt: skip
