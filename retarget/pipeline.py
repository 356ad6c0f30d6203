"""The retargeting pipeline: a source clip onto a target skeleton (ARCHITECTURE.md, steps 1 to 6).

1. units and up axis: both skeletons arrive in the library's Y-up metre world (``retarget.io``);
2. rest alignment: heading and a target reference pose (:mod:`retarget.alignment`);
3. scale and root motion: the root's path scaled, kept in place, or fixed;
4. goals per frame for every effector, from source forward kinematics;
5. DMIK, the first frame from the pose copied from the source, every later frame warm-started;
6. contacts: planted source feet hold the target's foot goals still, never below the ground.

Everything is batched over frames; the only per-frame loop is inside the compiled solver.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from retarget.alignment import Alignment, align_rest
from retarget.animation import Animation
from retarget.config import Config
from retarget.contacts import (
    BLEND_SECONDS,
    foot_effectors,
    foot_heights,
    gaussian_filter,
    plant_feet,
    smooth_goals,
    source_contacts,
    source_ground,
)
from retarget.errors import ConfigError, InputError, MappingError, RetargetError
from retarget.humanoid import Reference, label_skeleton, reference_pose
from retarget.rotations import (
    matrix_to_quat,
    quat_angle_between,
    quat_between,
    quat_conjugate,
    quat_continuous,
    quat_from_rotvec,
    quat_multiply,
    quat_rotate,
    quat_slerp,
    quat_to_matrix,
    quat_to_rotvec,
    swing_twist,
    transform_points,
)
from retarget.skeleton import Skeleton
from retarget.twist_joints import find_twist_joints, spread_twist

ROOT_MOTIONS = ("scaled", "in_place", "fixed")
JUMP_DEGREES = 20.0
"""A joint turning this much more from one frame to the next than any source joint does marks a jump to solve
again (see :meth:`Retargeter.resolve_jumps`)."""
SOFT_REACH = 0.94
"""Fraction of a leg's length beyond which an ankle goal's distance from the hip is eased onto the leg's length
(see :meth:`Retargeter._hips_give_way`)."""
OWN_MARGIN = 0.02
"""Fraction of a leg: a target leg up to this much straighter than the source's own (a planted foot held where
the source's creeps) is left to reach without lowering the hips."""
REACH_SMOOTHING = 0.05
"""Seconds: how far a hips drop is spread in time."""
CHUNK_FRAMES = 256
"""Frames solved per compiled call; between calls the progress callback runs."""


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
    """

    positions: np.ndarray
    rotations: np.ndarray
    initial_rotations: np.ndarray
    root_positions: np.ndarray
    contact: np.ndarray
    source_contact: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Result:
    """What :func:`retarget` returns.

    Attributes:
        animation: the target animation (its skeleton is the target's).
        report: quality and speed figures (see :mod:`retarget.report`), JSON-ready.
        goals: the effector goals that were solved for.
        source: the source animation as it was used (after ``frames``).
        alignment: heading, reference pose and scale.
        position_error: ``(F, E)`` metres.
        orientation_error: ``(F, E)`` degrees.
        passes: ``(F,)`` solver passes used per frame.
        violation: ``(F, J)`` degrees outside the joint limits (0 inside).
        reached_positions: ``(F, E, 3)`` world positions the effector points reached.
        ground: the ground's height in the target world, metres.
        target_meshes: the target file's skinned meshes (empty when given a :class:`Skeleton`).
        qpos: ``(F, nq)`` a robot target's joint trajectory in MuJoCo's convention
            (:mod:`retarget.robot_motion`), ``None`` for other targets.
    """

    animation: Animation
    report: dict
    goals: Goals
    source: Animation
    alignment: Alignment
    position_error: np.ndarray
    orientation_error: np.ndarray
    passes: np.ndarray
    violation: np.ndarray
    reached_positions: np.ndarray
    ground: float
    effector_names: tuple[str, ...] = field(default=())
    target_meshes: tuple = field(default=())
    qpos: np.ndarray | None = None


ProgressCallback = Callable[[int, int], None]
"""Called as ``progress(frames_done, frames_total)``."""


class Retargeter:
    """Retargets clips from one source skeleton onto one target skeleton with a fixed config.

    Build it once (alignment, constraint packing and the solver's setup happen here) and call :meth:`run` for
    every clip that shares the source skeleton.
    """

    def __init__(
        self, source: Skeleton, target: Skeleton, config: Config,
        source_reference: Reference | None = None, target_reference: Reference | None = None,
    ) -> None:  # fmt: skip
        """``source_reference``, ``target_reference``: each skeleton's reference pose (default: found from its
        rest, :func:`retarget.humanoid.reference_pose`); alignment, goals, limits and the solve use them."""
        from retarget.solver import DmikSolver, Effector, SolverSettings

        self.config = config.resolve(source, target)
        self.source_reference = source_reference or reference_pose(source, None, _rest_choice(config.source))
        self.target_reference = target_reference or reference_pose(target, None, _target_choice(target, config))
        self.source_rest = source
        self.target_rest = target
        self.source = source = self.source_reference.skeleton
        self.target = target = self.target_reference.skeleton
        self.target_labels = label_skeleton(target)
        self.source_body = np.array(label_skeleton(source).body or range(source.num_joints))
        self.target_body = np.array(self.target_labels.body or range(target.num_joints))
        """The joints that stand on the floor's level when lowest (no ground root bone, no IK helpers)."""
        self.source_standing = self.source_reference.standing_rest
        self.target_standing = self.target_reference.standing_rest
        """Each skeleton's rest, turned upright when it does not stand: where feet clearances are measured."""
        self.robot = getattr(self.target_rest, "robot", None)
        """The robot model of a robot target (:class:`retarget.io.mjcf.RobotModel`), else ``None``."""
        effs = self.config.effectors
        if not effs:
            raise ConfigError(self.config.path, "effector", "no effectors: map at least one source joint")
        self.target_joints = np.array([target.index(e.target) for e in effs], dtype=np.int64)
        self.source_joints = np.array([source.index(e.source) for e in effs], dtype=np.int64)
        self.effector_names = tuple(e.label for e in effs)
        self.offsets = np.array([e.offset for e in effs], dtype=np.float64)
        """``(E, 3)`` effector offsets in their joints' frames, metres."""
        root_t = self._root_effector()
        self.root_effector = root_t
        pairs = list(zip(self.target_joints.tolist(), self.source_joints.tolist(), strict=True))
        scale = self.config.retarget.scale
        shapes = self.source_reference.standing_rest, self.target_reference.standing_rest
        bodies = tuple(self.source_body.tolist()), tuple(self.target_body.tolist())
        ankles = self._ankles()
        self.alignment = align_rest(source, target, pairs, pairs[root_t], None if scale == "auto" else float(scale),
                                    shapes, bodies, ankles[0] if ankles else (None, None))  # fmt: skip
        fixed_base = self.robot is not None and self.robot.free_root is None
        self.feet = [] if fixed_base else foot_effectors(self)
        """Indices of the effectors on feet (see :func:`retarget.contacts.foot_effectors`); none on a robot bolted
        to the world, whose feet are not planted on a floor its hips cannot follow."""
        kinds, params = joint_constraints(target, self.config, self.target_labels)
        self.constraint_kinds, self.constraint_params = kinds, params
        s = self.config.solver
        self.settings = SolverSettings(
            iterations=s.iterations,
            first_frame_iterations=s.first_frame_iterations,
            tolerance=s.tolerance,
            dampening=s.dampening,
            stabilize=s.stabilize,
            translate_root=not fixed_base,  # a fixed-base robot (no free joint) cannot move its root
        )
        effectors = [
            Effector(
                joint=int(j),
                position_weight=e.position_weight,
                orientation_weight=e.orientation_weights,
                depth_falloff=e.depth_falloff,
                offset=e.offset,
            )
            for j, e in zip(self.target_joints, effs, strict=True)
        ]
        self.solver = DmikSolver(target, effectors, constraints=(kinds, params), settings=self.settings)
        # a robot has no skinning helpers: every body is a link whose hinge the solve and the qpos hold
        self.twist_joints = [] if self.robot else find_twist_joints(target, set(self.target_joints.tolist()))
        self.passive = passive_pairs(source, target, pairs)
        """``(target joint, source joint)`` pairs below the effectors' joints that no effector drives and that
        match by name (fingers): they copy the source's turn after the solve."""
        # later chunks of a clip continue warm: their first frame gets the ordinary budget
        warm = replace(self.settings, first_frame_iterations=self.settings.iterations)
        self._warm_solver = DmikSolver(target, effectors, constraints=(kinds, params), settings=warm)

    def _root_effector(self) -> int:
        """The effector carrying root motion: the configured root joint, else the one nearest the root."""
        name = self.config.retarget.root_joint
        if name is not None:
            j = self.target.index(name)
            hits = np.flatnonzero(self.target_joints == j)
            if not len(hits):
                raise ConfigError(self.config.path, "retarget.root_joint", f"{name!r} has no effector")
            return int(hits[0])
        return int(np.argmin(self.target.depth[self.target_joints]))

    def ground_height(self) -> float:
        """The ground's height in the target world: the config's; for a robot, as high above the floor (MuJoCo's
        z = 0) as its lowest joint is above the model's soles at rest; else the target's lowest joint in its
        reference pose (a ground root bone and IK helpers left out), except for a rest rooted at the hips (BVH
        style: the hips at the origin, the feet below it), whose file puts the ground at height 0."""
        if self.config.retarget.ground is not None:
            return float(self.config.retarget.ground)
        if self.robot is not None:
            return float(self.target_rest.rest_positions()[:, 1].min()) - self.robot.sole_height
        pos = self.target.rest_positions()
        lowest = float(pos[self.target_body, 1].min())
        hips = self.target_labels.roles.get("hips")
        leg = self.alignment.target_leg_length if hasattr(self, "alignment") else 0.0
        if hips is not None and leg > 0 and abs(pos[hips, 1]) < 0.1 * leg and lowest < -0.5 * leg:
            return 0.0
        return lowest

    def robot_floor(self) -> float:
        """A robot target's floor in the target world: :meth:`ground_height` less the height of its lowest
        joint above its soles at rest (MuJoCo's z = 0 by default), metres."""
        lowest = float(self.target_rest.rest_positions()[:, 1].min())
        return self.ground_height() - (lowest - self.robot.sole_height)

    # --- goals ---------------------------------------------------------------------------------------------
    def goals(self, clip: Animation) -> Goals:
        """Effector goals for every frame of ``clip`` (target world)."""
        a = self.alignment
        src_world = clip.world_transforms()
        fixed_base = not self.settings.translate_root
        if fixed_base:  # a robot bolted to the world follows the motion about the hips (retarget.robot_motion)
            from retarget.robot_motion import pinned_motion

            s_hips = self.source_joints[self.root_effector]
            src_world = pinned_motion(src_world, s_hips, self.source.rest_transforms()[s_hips])
        src_pos = quat_rotate(a.heading, src_world[..., :3, 3])
        src_rot = quat_multiply(a.heading, matrix_to_quat(src_world[..., :3, :3]))
        rest = self.source.rest_transforms()
        src_rest_rot = quat_multiply(a.heading, matrix_to_quat(rest[:, :3, :3]))
        ref = self.target.forward_kinematics(self.target.rest_translations, a.reference_rotations)
        ref_rot = matrix_to_quat(ref[:, :3, :3])
        ref_pos = ref[:, :3, 3]

        s_idx, t_idx = self.source_joints, self.target_joints
        # R_goal = R_src(t) R_src_rest^-1 R_tgt_ref, all in the heading-aligned world
        delta = quat_multiply(src_rot[:, s_idx], quat_conjugate(src_rest_rot[s_idx]))
        rot_goal = quat_multiply(delta, ref_rot[t_idx])

        s_root = self.source_joints[self.root_effector]
        t_root = self.target_joints[self.root_effector]
        source_contact = source_contacts(self, src_pos, clip.fps)
        # horizontally the root moves from its rest place (a rest that does not stand has no place: the world
        # origin), by the leg ratio; vertically see _hips_height
        rest_root = self.source_rest.rest_positions()[s_root]
        if self.source_reference.kind != "rest":
            rest_root = np.array([0.0, rest_root[1], 0.0])
        disp = a.scale * (src_pos[:, s_root] - quat_rotate(a.heading, rest_root))
        disp[:, 1] = self._hips_height(src_pos, source_contact) - ref_pos[t_root, 1]
        mode = "fixed" if fixed_base else self.config.retarget.root_motion
        if mode == "in_place":
            disp[:, [0, 2]] = 0.0
        elif mode == "fixed":
            disp[:] = 0.0
        elif mode != "scaled":
            raise ConfigError(self.config.path, "retarget.root_motion", f"must be one of {ROOT_MOTIONS}")
        root_goal = ref_pos[t_root] + disp
        if self.target_reference.kind != "rest":  # a rest that does not stand has no place: the world origin
            root_goal[:, [0, 2]] -= ref_pos[t_root, [0, 2]]
        init = self._copy_rotations(rot_goal)
        if self.config.retarget.proportions == "chain":
            pos_goal = self._chain_goals(src_pos, root_goal, init)
        else:
            pos_goal = root_goal[:, None] + a.scale * (src_pos[:, s_idx] - src_pos[:, s_root, None])
        pos_goal = pos_goal + quat_rotate(rot_goal, self.offsets)

        pos_goal = foot_heights(self, src_pos, pos_goal, source_contact)
        contact = np.zeros(pos_goal.shape[:2], dtype=bool)
        if self.config.retarget.contacts:
            pos_goal, contact = plant_feet(self, source_contact, pos_goal, clip.fps), source_contact
            if self.robot is not None:  # a robot's soles, from its collision geoms, on its floor
                from retarget.robot_feet import ground_soles

                pos_goal = ground_soles(self, pos_goal, rot_goal, contact, clip.fps)
        # a robot model's hips are placed by its own weights (retarget.robot_map) and soles (retarget.robot_feet)
        drop = self._hips_give_way(root_goal, rot_goal, pos_goal, src_pos, clip.fps) if self.robot is None else None
        if mode != "fixed" and drop is not None:
            root_goal = root_goal - drop[:, None] * np.array([0.0, 1.0, 0.0])
            rest = np.ones(len(self.target_joints), dtype=bool)
            rest[self.feet] = False
            pos_goal[:, rest, 1] -= drop[:, None]
        if self.config.retarget.smoothing > 0:
            pos_goal, rot_goal = smooth_goals(pos_goal, rot_goal, clip.fps, self.config.retarget.smoothing, contact)
            init = self._copy_rotations(rot_goal)
        return Goals(pos_goal, rot_goal, init, root_goal, contact, source_contact)

    def _ankles(self) -> list[tuple[int, int]]:
        """``(source, target)`` joints of the effectors that map a source ankle (the ``foot`` role) onto the
        target's ankle."""
        src = label_skeleton(self.source)
        out = []
        for side in ("left", "right"):
            s, t = src.roles.get(f"{side}_foot"), self.target_labels.roles.get(f"{side}_foot")
            if s is not None and any(int(a) == s and int(b) == t for a, b in
                                     zip(self.source_joints, self.target_joints, strict=True)):  # fmt: skip
                out.append((s, t))
        return out

    def _hips_height(self, src_pos: np.ndarray, contact: np.ndarray) -> np.ndarray:
        """The root effector joint's (the hips') goal height ``(F,)``, metres, from source positions ``src_pos``
        ``(F, J_source, 3)`` and contacts ``contact`` ``(F, E)``.

        The source hips' height above its ankles' standing height on its ground (found from its contacts,
        :func:`retarget.contacts.source_ground`, whatever its rest and whether or not it has toes) scaled by the
        legs' ratio (each leg the standing hips above the ankles, :attr:`Alignment.source_leg_length`), above the
        target ankles' standing height: the ratio of the two standing hip heights measured from the ankles, the
        same ground as the foot goals' (:func:`retarget.contacts.foot_heights`), so a straight source leg gives a
        straight target leg. With no ankle mapped onto an ankle: the hips' height above the source's ground scaled
        by the ratio of the two standing rests' hip heights.
        """
        a, ankles = self.alignment, self._ankles()
        y = src_pos[:, self.source_joints[self.root_effector], 1]
        ground = source_ground(self, src_pos, contact)
        s_rest, t_rest = self.source_standing.rest_positions(), self.target_standing.rest_positions()
        s_low, t_low = s_rest[self.source_body, 1].min(), t_rest[self.target_body, 1].min()
        if ankles:
            s, t = np.array(ankles).T
            s_clear, t_clear = float(np.mean(s_rest[s, 1] - s_low)), float(np.mean(t_rest[t, 1] - t_low))
            return self.ground_height() + t_clear + a.scale * (y - ground - s_clear)
        s_h = s_rest[self.source_joints[self.root_effector], 1] - s_low
        t_h = t_rest[self.target_joints[self.root_effector], 1] - t_low
        ratio = t_h / s_h if s_h > 1e-6 and t_h > 1e-6 else a.scale
        return self.ground_height() + ratio * (y - ground)

    def _legs(self) -> list[tuple[int, int, float, int, float]]:
        """``(hip joint, ankle effector, reach, source hip joint, source reach)`` of each target leg whose ankle
        has an effector: the thigh role's joint, the effector on the foot role's joint, the chain's length from
        hip to ankle (metres), and the same two for the source."""
        roles, src_roles, out = self.target_labels.roles, label_skeleton(self.source).roles, []
        for side in ("left", "right"):
            hip, ankle, s_hip = roles.get(f"{side}_thigh"), roles.get(f"{side}_foot"), src_roles.get(f"{side}_thigh")
            hits = [k for k in self.feet if int(self.target_joints[k]) == ankle]
            if hip is None or ankle is None or s_hip is None or not hits:
                continue
            reach = _chain_length(self.target, ankle, hip)
            s_reach = _chain_length(self.source, int(self.source_joints[hits[0]]), s_hip)
            if reach > 0 and s_reach > 0:
                out.append((int(hip), hits[0], reach, int(s_hip), s_reach))
        return out

    def _hips_give_way(self, root_goal, rot_goal, pos_goal, src_pos, fps: float) -> np.ndarray:
        """Metres ``(F,)`` to lower the hips goal by so that both ankle goals are reachable, softly.

        A leg's hip joint is where the root effector's goal (position ``root_goal`` ``(F, 3)``, rotation from
        ``rot_goal`` ``(F, E, 4)``) carries it; ``D`` its distance to the ankle goal (``pos_goal`` ``(F, E, 3)``)
        and ``R`` the leg's length. The distance the leg is asked to span is eased onto ``R``
        (:func:`soft_reach`), but never below the source leg's own extension (``src_pos``, ``(F, J_source, 3)``)
        plus ``OWN_MARGIN``, times ``R``: a leg no straighter than the source's is left alone. The hips come down
        by what that takes, vertically, so the feet keep their goals (the hips give way before the feet). The
        larger of the two legs' drops is taken, then spread over ``REACH_SMOOTHING`` seconds, so the knee
        straightens smoothly and never snaps."""
        legs = self._legs()
        f = len(root_goal)
        if not legs:
            return np.zeros(f)
        ref = self.target.forward_kinematics(self.target.rest_translations, self.alignment.reference_rotations)
        t_root = self.target_joints[self.root_effector]
        turn = quat_multiply(rot_goal[:, self.root_effector], quat_conjugate(matrix_to_quat(ref[t_root, :3, :3])))
        drops = []
        for hip, k, reach, s_hip, s_reach in legs:
            h = root_goal + quat_rotate(turn, ref[hip, :3, 3] - ref[t_root, :3, 3])
            d = pos_goal[:, k] - h
            flat = np.linalg.norm(d[:, [0, 2]], axis=-1)
            dist = np.linalg.norm(d, axis=-1)
            own = np.linalg.norm(src_pos[:, self.source_joints[k]] - src_pos[:, s_hip], axis=-1) / s_reach
            want = np.maximum(soft_reach(dist, reach), np.minimum(dist, (own + OWN_MARGIN) * reach))
            want = np.maximum(want, flat)  # a goal too far sideways is not reached by lowering the hips
            drops.append(np.maximum(-d[:, 1] - np.sqrt(np.maximum(want**2 - flat**2, 0.0)), 0.0))
        return spread_drop(np.max(drops, axis=0), fps)

    def skeleton_space(self, goals: Goals) -> tuple[np.ndarray, np.ndarray]:
        """Goal positions ``(F, E, 3)`` and rotations ``(F, E, 4)`` in the target's skeleton space, where the
        solver works."""
        inv = np.linalg.inv(self.target.skeleton_to_world)
        return transform_points(inv, goals.positions), quat_multiply(matrix_to_quat(inv[:3, :3]), goals.rotations)

    def _chain_goals(self, src_pos: np.ndarray, root_goal: np.ndarray, copied: np.ndarray) -> np.ndarray:
        """Position goals that follow the target's own proportions: where the effector joints are when the
        target takes the rotations copied from the source (``copied``, ``(F, J, 4)`` local) with its root
        effector's joint on ``root_goal``.

        Lengths are the target's, directions the source's, and bones the source lacks (a zero-length joint, an
        unmapped spine joint) keep their reference pose, so every goal is reachable. The legs are the exception:
        ``scale`` is their own length ratio, so their goals are the source's offsets from the root, scaled, which
        keeps the source's stride and contacts.
        """
        tgt = self.target
        world = tgt.forward_kinematics(tgt.rest_translations, copied)[..., :3, 3]  # (F, J, 3)
        t_idx, s_idx, e_root = self.target_joints, self.source_joints, self.root_effector
        out = world[:, t_idx] + (root_goal - world[:, t_idx[e_root]])[:, None]
        legs = sorted(self._leg_effectors())
        if legs:
            offset = src_pos[:, s_idx[legs]] - src_pos[:, s_idx[e_root], None]
            out[:, legs] = root_goal[:, None] + self.alignment.scale * offset
        return out

    def _leg_effectors(self) -> set[int]:
        """Effectors on the chains from the root effector's joint down to the feet."""
        root_joint = int(self.target_joints[self.root_effector])
        chain_joints: set[int] = set()
        for k in self.feet:
            chain = self.target.chain(int(self.target_joints[k]), root_joint)
            chain_joints.update(j for j in chain if j != root_joint)
        return {e for e, j in enumerate(self.target_joints) if int(j) in chain_joints}

    def _copy_rotations(self, rot_goal: np.ndarray) -> np.ndarray:
        """Target local rotations whose mapped joints take their goal's world rotation (a direct copy)."""
        tgt = self.target
        f = len(rot_goal)
        local = np.broadcast_to(self.alignment.reference_rotations, (f, tgt.num_joints, 4)).copy()
        world = np.empty_like(local)
        goal_of = np.full(tgt.num_joints, -1)
        for e, j in enumerate(self.target_joints):
            if goal_of[j] < 0:
                goal_of[j] = e
        base = matrix_to_quat(tgt.skeleton_to_world[:3, :3])
        for level in tgt._levels:
            p = tgt.parents[level]
            parent_world = np.where(p[None, :, None] >= 0, world[:, np.maximum(p, 0)], base)
            world[:, level] = quat_multiply(parent_world, local[:, level])
            mapped = goal_of[level] >= 0
            if np.any(mapped):
                js = level[mapped]
                world[:, js] = rot_goal[:, goal_of[js]]
                local[:, js] = quat_multiply(quat_conjugate(parent_world[:, mapped]), world[:, js])
        return local

    # --- solve ---------------------------------------------------------------------------------------------
    def run(
        self, clip: Animation, frames: tuple[int | None, int | None] | None = None,
        progress: ProgressCallback | None = None,
    ) -> Result:  # fmt: skip
        """Retarget ``clip`` (an animation of the source skeleton)."""
        if clip.skeleton.num_joints != self.source.num_joints:
            raise RetargetError("the clip's skeleton is not the retargeter's source skeleton")
        if frames is not None:
            clip = clip.frames(*frames)
        started = time.perf_counter()
        goals = self.goals(clip)
        tgt = self.target
        pos_skel, rot_skel = self.skeleton_space(goals)
        root = int(np.flatnonzero(tgt.parents < 0)[0])
        f = clip.num_frames
        rotations = np.empty((f, tgt.num_joints, 4))
        translations = np.broadcast_to(tgt.rest_translations, (f, tgt.num_joints, 3)).copy()
        pos_err = np.empty((f, len(self.target_joints)))
        rot_err = np.empty_like(pos_err)
        passes = np.empty(f, dtype=np.int64)

        start_rot = goals.initial_rotations[0]
        start_trans = tgt.rest_translations.copy()
        if self.settings.translate_root:
            start_trans[root] = self._root_start(goals, start_rot)
        if progress is not None:
            progress(0, f)
        warm_up_seconds = self._warm_up(pos_skel[0], rot_skel[0], start_rot, start_trans)
        solve_started, solve_cpu_started = time.perf_counter(), time.process_time()
        done = 0
        while done < f:
            stop = min(f, done + CHUNK_FRAMES)
            solver = self.solver if done == 0 else self._warm_solver
            res = solver.solve_sequence(pos_skel[done:stop], rot_skel[done:stop], start_rot, start_trans)
            rotations[done:stop] = res.rotations
            translations[done:stop] = res.translations
            pos_err[done:stop] = res.position_error
            rot_err[done:stop] = res.orientation_error
            passes[done:stop] = res.passes
            start_rot, start_trans = res.rotations[-1], res.translations[-1]
            done = stop
            if progress is not None:
                progress(done, f)
        resolved = self.resolve_jumps(clip, pos_skel, rot_skel, rotations, translations, pos_err, rot_err, passes)
        touched = None
        if self.robot is not None:
            from retarget.self_collision import avoid_self_collision

            touched = avoid_self_collision(self, pos_skel, rot_skel, rotations, translations,
                                           (pos_err, rot_err, passes), clip.fps)  # fmt: skip
        solve_seconds = time.perf_counter() - solve_started
        solve_cpu_seconds = time.process_time() - solve_cpu_started
        if self.config.retarget.contacts and self.robot is None:  # a robot model's floor: retarget.robot_motion
            rotations, translations = self._reach_feet(goals, rotations, translations, clip.fps)
            # the legs' exact reach is bent within the limits; rounding can still leave a hair outside them
            rotations = self.solver.rectify(rotations)
            translations = self._keep_feet_above_ground(rotations, translations)
        rotations = self._copy_passive(clip, rotations)
        translations, rotations = self._ground_root_motion(translations, rotations)
        rotations = quat_continuous(spread_twist(tgt, rotations, self.twist_joints), axis=0)
        qpos = None
        if self.robot is not None:  # a robot keeps all of its collision geoms above the floor instead
            from retarget.robot_motion import robot_trajectory

            floor = self.robot_floor() if self.config.retarget.contacts else None
            qpos, translations, rotations = robot_trajectory(self.target_rest, translations, rotations, clip.fps,
                                                             self.config.robot, self.config.path, floor)  # fmt: skip
        out = Animation(self.target_rest, translations, rotations, clip.time_codes, clip.time_codes_per_second)
        from retarget.report import build_report

        violation = self.solver.violation_deg(rotations)
        seconds = time.perf_counter() - started
        out_world = out.world_transforms()
        report = build_report(self, clip, out, out_world[..., :3, 3], goals, pos_err, rot_err, passes, violation,
                              seconds, solve_seconds)  # fmt: skip
        report["jumps_solved_again"] = resolved
        report["reference"] = {"source": self.source_reference.describe(), "target": self.target_reference.describe()}
        moved = self.solver.violation_deg(goals.initial_rotations)
        # a joint split by axis (a robot's hip) gets the whole copied turn on one of its single-axis joints,
        # which says nothing about what its limits do: left out
        moved[:, list(self.target_labels.split)] = 0.0
        if self.robot is not None:  # a robot's hinges: only the turn about their axes (retarget.robot_motion)
            from retarget.robot_motion import limit_moves

            moved = limit_moves(tgt, goals.initial_rotations, self.target_joints, moved)
        report["limits"] = limits_moved(moved, tgt.names)
        report["warm_up_seconds"] = round(warm_up_seconds, 3)
        report["solve_cpu_seconds"] = round(solve_cpu_seconds, 4)  # this process's CPU time: steadier when shared
        if qpos is not None:
            from retarget.robot_motion import robot_figures

            report["robot"] = robot_figures(tgt, qpos, clip.fps, self.config.robot)
            report["robot"]["self_collision_frames_before_avoidance"] = touched
        world = out_world[:, self.target_joints]
        reached = world[..., :3, 3] + quat_rotate(matrix_to_quat(world[..., :3, :3]), self.offsets)
        return Result(out, report, goals, clip, self.alignment, pos_err, rot_err, passes, violation, reached,
                      self.ground_height(), self.effector_names, qpos=qpos)  # fmt: skip

    def _warm_up(self, goal_positions, goal_rotations, rotations, translations) -> float:
        """Run every compiled kernel once on one frame, so that numba's compilation (tens of seconds the first
        time, a cache load after) is not counted as solving time. Returns the seconds it took."""
        from retarget.solver.precompile import shared_first_compile

        started = time.perf_counter()
        with shared_first_compile(self.solver):  # a first compile on two cores
            self.solver.solve_sequence(goal_positions[None], goal_rotations[None], rotations, translations)
            self.solver.solve(rotations, translations, goal_positions, goal_rotations, iterations=1)
        return time.perf_counter() - started

    def resolve_jumps(self, clip, pos_skel, rot_skel, rotations, translations, pos_err, rot_err, passes) -> int:
        """Solve again, from the previous frame's pose with the first frame's budget, every frame where a joint
        turned more than ``JUMP_DEGREES`` beyond the source's own largest turn on that frame; keep the new
        solution when it turns less. Arrays are updated in place; returns how many frames were replaced."""
        if clip.num_frames < 2:
            return 0
        src_step = np.degrees(quat_angle_between(clip.rotations[1:], clip.rotations[:-1]).max(axis=1))
        steps = np.degrees(quat_angle_between(rotations[1:], rotations[:-1]).max(axis=1))
        replaced = 0
        budget = self.settings.first_frame_iterations
        for f in np.flatnonzero(steps > src_step + JUMP_DEGREES) + 1:
            step = np.degrees(quat_angle_between(rotations[f], rotations[f - 1]).max())
            if step <= src_step[f - 1] + JUMP_DEGREES:  # no longer a jump once the frame before was mended
                continue
            res = self.solver.solve(rotations[f - 1], translations[f - 1], pos_skel[f], rot_skel[f], iterations=budget)
            if np.degrees(quat_angle_between(res.rotations, rotations[f - 1]).max()) < step:
                rotations[f], translations[f] = res.rotations, res.translations
                pos_err[f], rot_err[f], passes[f] = res.position_error, res.orientation_error, res.passes
                replaced += 1
        return replaced

    def _reach_feet(self, goals: Goals, rotations: np.ndarray, translations: np.ndarray, fps: float):
        """Local ``(rotations, translations)`` (``(F, J, 4)``, ``(F, J, 3)``) with each leg bent, after the solve,
        so its ankle lands exactly on its goal (an analytic two-bone IK: the knee stays in the plane it bends
        in, the foot keeps its solved world orientation; a free ankle's goal through :func:`soft_reach`). Where a
        held ankle's goal is still beyond its leg's reach from where the solve left the hips, the root first comes
        down by what it takes (spread in time, :func:`spread_drop`): the hips give way before the feet. The
        solver's residual on a planted foot (millimetres that change from frame to frame) would otherwise read as
        sliding and floating.

        Left alone: legs whose hip, knee and ankle are not parent and child in turn. A bend that would leave the
        joint limits is taken only as far as it stays inside them. A robot's hip split into single-axis joints
        bends only at its pitch joint and the knee, in the leg's plane (:meth:`_leg_chains`)."""
        legs = self._leg_chains()
        if not legs:
            return rotations, translations
        tgt = self.target
        world = tgt.forward_kinematics(translations, rotations)
        drops = []
        for hip, knee, ankle, k, _, _ in legs:
            pos = world[..., :3, 3]
            goal = goals.positions[:, k] - quat_rotate(matrix_to_quat(world[:, ankle, :3, :3]), self.offsets[k])
            reach = (1 - 1e-3) * (np.linalg.norm(pos[:, knee] - pos[:, hip], axis=-1)
                                  + np.linalg.norm(pos[:, ankle] - pos[:, knee], axis=-1))  # fmt: skip
            d = goal - pos[:, hip]
            flat = np.linalg.norm(d[:, [0, 2]], axis=-1)
            need = -d[:, 1] - np.sqrt(np.maximum(reach**2 - flat**2, 0.0))
            drops.append(np.where(goals.contact[:, k], np.maximum(need, 0.0), 0.0))
        drop = spread_drop(np.max(drops, axis=0), fps)
        if np.any(drop > 0):
            up_in_skeleton = np.linalg.inv(tgt.skeleton_to_world[:3, :3]) @ np.array([0.0, 1.0, 0.0])
            translations = translations.copy()
            translations[:, tgt.parents < 0] -= drop[:, None, None] * up_in_skeleton
            world = tgt.forward_kinematics(translations, rotations)
        w_rot = matrix_to_quat(world[..., :3, :3])
        pos = world[..., :3, 3]
        out = rotations.copy()
        blend = max(1.0, BLEND_SECONDS * fps)

        def held(e: int) -> np.ndarray:  # (F,) 0..1: how much effector e is held, smoothly
            return gaussian_filter(goals.contact[:, e].astype(np.float64), blend / 2)

        for hip, knee, ankle, k, toe, planar in legs:
            h, kn, a = pos[:, hip], pos[:, knee], pos[:, ankle]
            goal = goals.positions[:, k] - quat_rotate(w_rot[:, ankle], self.offsets[k])
            if planar:  # hip pitch and knee turn about one axis: the goal is met in the leg's plane
                normal = np.cross(kn - h, a - kn)
                size = np.linalg.norm(normal, axis=-1)
                good = size > 1e-8
                if not good.any():
                    continue
                last = np.maximum.accumulate(np.where(good, np.arange(len(good)), -1))
                normal = (normal / np.maximum(size, 1e-12)[:, None])[np.where(last < 0, int(np.argmax(good)), last)]
                goal = goal - np.sum((goal - h) * normal, axis=-1, keepdims=True) * normal
            l1 = np.linalg.norm(kn - h, axis=-1)
            l2 = np.linalg.norm(a - kn, axis=-1)
            to_goal = goal - h
            dist = np.linalg.norm(to_goal, axis=-1)
            u = to_goal / np.maximum(dist, 1e-12)[:, None]
            # a held ankle is met exactly (the hips came down for it); a free one through the soft reach limit,
            # so a goal running out of reach straightens the knee smoothly
            w = held(k)
            d = w * dist + (1.0 - w) * soft_reach(dist, float(np.median(l1 + l2)))
            d = np.clip(d, np.abs(l1 - l2) + 1e-6, (l1 + l2) * (1 - 1e-4))
            bend = (kn - h) - np.sum((kn - h) * u, axis=-1, keepdims=True) * u
            size = np.linalg.norm(bend, axis=-1, keepdims=True)
            ok = size[:, 0] > 1e-4 * np.median(l1 + l2)
            if not ok.any():
                continue
            # a straight leg has no bend plane of its own: it keeps the last one it had (the first, at the start)
            last = np.maximum.accumulate(np.where(ok, np.arange(len(ok)), -1))
            last = np.where(last < 0, int(np.argmax(ok)), last)
            bend = (bend / np.maximum(size, 1e-12))[last]
            bend = bend - np.sum(bend * u, axis=-1, keepdims=True) * u
            bend = bend / np.maximum(np.linalg.norm(bend, axis=-1, keepdims=True), 1e-12)
            cos = np.clip((l1**2 + d**2 - l2**2) / np.maximum(2 * l1 * d, 1e-12), -1.0, 1.0)
            new_knee = h + l1[:, None] * (cos[:, None] * u + np.sqrt(1 - cos**2)[:, None] * bend)
            new_ankle = h + d[:, None] * u
            r1 = quat_between(kn - h, new_knee - h)
            r2 = quat_between(quat_rotate(r1, a - kn), new_ankle - new_knee)
            w_hip = quat_multiply(r1, w_rot[:, hip])
            w_knee = quat_multiply(r2, quat_multiply(r1, w_rot[:, knee]))
            w_ankle = w_rot[:, ankle]
            if toe >= 0:  # a held toe: the foot pitches about the new ankle so the toe stands at its goal's height
                t_joint = int(self.target_joints[toe])
                v = pos[:, t_joint] - a
                toe_goal = goals.positions[:, toe] - quat_rotate(w_rot[:, t_joint], self.offsets[toe])
                length = np.linalg.norm(v, axis=-1)
                rise = np.clip((toe_goal - new_ankle)[:, 1], -length, length)
                ahead = v * [1.0, 0.0, 1.0]
                ahead = ahead / np.maximum(np.linalg.norm(ahead, axis=-1, keepdims=True), 1e-12)
                v_goal = ahead * np.sqrt(length**2 - rise**2)[:, None] + rise[:, None] * np.array([0.0, 1.0, 0.0])
                turn = quat_from_rotvec(quat_to_rotvec(quat_between(v, v_goal)) * held(toe)[:, None])
                w_ankle = quat_multiply(turn, w_ankle)
            parent = w_rot[:, int(tgt.parents[hip])]
            local = (quat_multiply(quat_conjugate(parent), w_hip), quat_multiply(quat_conjugate(w_hip), w_knee),
                     quat_multiply(quat_conjugate(w_knee), w_ankle))  # fmt: skip
            for j, q in zip((hip, knee, ankle), local, strict=True):
                out[:, j] = q
        # a bend that would leave the joint limits is taken only as far as it stays inside them: per frame the
        # largest of a few fractions that adds no violation, then a running minimum and a Gaussian, so it
        # never pops
        before = self.solver.violation_deg(rotations)
        share = np.zeros((len(out), len(legs)))
        for t in (0.25, 0.5, 0.75, 1.0):
            trial = quat_slerp(rotations, out, t)
            after = self.solver.violation_deg(trial)
            for i, (hip, knee, ankle, *_) in enumerate(legs):
                joints = [hip, knee, ankle]
                fits = after[:, joints].max(axis=1) <= before[:, joints].max(axis=1) + 1e-3
                share[fits & (share[:, i] == t - 0.25), i] = t
        width = max(1, int(round(REACH_SMOOTHING * fps)))
        final = rotations.copy()
        for i, (hip, knee, ankle, *_) in enumerate(legs):
            t = share[:, i]
            if len(t) > 1 and np.any(t < 1):
                padded = np.concatenate([np.repeat(t[:1], width), t, np.repeat(t[-1:], width)])
                t = gaussian_filter(np.lib.stride_tricks.sliding_window_view(padded, 2 * width + 1).min(axis=1),
                                    width / 2)  # fmt: skip
            joints = [hip, knee, ankle]
            final[:, joints] = quat_slerp(rotations[:, joints], out[:, joints], t[:, None])
        out = final
        return out, translations

    def _leg_chains(self) -> list[tuple[int, int, int, int, int, bool]]:
        """``(thigh joint, knee, ankle, ankle effector, toe effector, planar)`` of the legs :meth:`_reach_feet`
        bends: the joint the thigh bone hangs from (the knee's parent), the knee, the ankle (the knee's child), its
        effector, the effector of a joint below the ankle (-1 if none), and whether the thigh joint is the pitch
        axis of a hip split by axis (a robot's), whose leg only bends in its own plane."""
        roles, out = self.target_labels.roles, []
        split = self.target_labels.split
        parents = self.target.parents
        for side in ("left", "right"):
            knee, ankle = roles.get(f"{side}_shin"), roles.get(f"{side}_foot")
            if knee is None or ankle is None or int(parents[ankle]) != knee or int(parents[knee]) < 0:
                continue
            hip = int(parents[knee])
            hits = [k for k in self.feet if int(self.target_joints[k]) == ankle]
            toes = [k for k in self.feet if int(self.target_joints[k]) in self.target.descendants[ankle]]
            planar = split.get(hip, ("", ""))[1] == "pitch"
            if hits and parents[hip] >= 0 and not set(split) & {knee, ankle} and (planar or hip not in split):
                out.append((hip, int(knee), int(ankle), hits[0], toes[0] if toes else -1, planar))
        return out

    def _keep_feet_above_ground(self, rotations: np.ndarray, translations: np.ndarray) -> np.ndarray:
        """Lift the root on frames where a foot joint ended below the ground (by the solver's residual)."""
        feet = self.target_joints[self.feet]
        if not len(feet):
            return translations
        tgt = self.target
        world = tgt.forward_kinematics(translations, rotations)
        depth = np.maximum(self.ground_height() - world[:, feet, 1, 3].min(axis=1), 0.0)  # (F,) metres
        if not np.any(depth > 0):
            return translations
        up_in_skeleton = np.linalg.inv(tgt.skeleton_to_world[:3, :3]) @ np.array([0.0, 1.0, 0.0])
        out = translations.copy()
        out[:, tgt.parents < 0] += depth[:, None, None] * up_in_skeleton
        return out

    def _copy_passive(self, clip: Animation, rotations: np.ndarray) -> np.ndarray:
        """Local rotations ``(F, J, 4)`` with every passive joint (:attr:`passive`) turned from its reference
        as its source joint turns from the source's (world turns, heading-aligned)."""
        if not self.passive:
            return rotations
        tgt, a = self.target, self.alignment
        src_world = matrix_to_quat(clip.world_transforms()[..., :3, :3])
        src_ref = matrix_to_quat(self.source.rest_transforms()[:, :3, :3])
        ref = matrix_to_quat(tgt.rest_transforms()[:, :3, :3])
        out = rotations.copy()
        world = matrix_to_quat(tgt.forward_kinematics(tgt.rest_translations, rotations)[..., :3, :3])
        h = np.broadcast_to(a.heading, src_world.shape[:1] + (4,))
        for t, s in sorted(self.passive):  # parents first
            p = int(tgt.parents[t])
            turn = quat_multiply(
                quat_multiply(h, src_world[:, s]), quat_conjugate(quat_multiply(a.heading, src_ref[s]))
            )
            goal = quat_multiply(turn, ref[t])
            out[:, t] = quat_multiply(quat_conjugate(world[:, p]), goal)
            world[:, t] = goal
            for c in sorted(tgt.descendants[t]):  # keep the world rotations below up to date
                world[:, c] = quat_multiply(world[:, int(tgt.parents[c])], out[:, c])
        return out

    def _ground_root_motion(self, translations: np.ndarray, rotations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """When the target's root is a ground bone above the hips (Unreal's ``root``), move it under the hips on
        the ground with the hips' heading, keeping every other joint where it is: the ground bone carries the
        horizontal motion and the heading, the hips the height. ``(F, J, 3)``, ``(F, J, 4)`` local."""
        g, hips = self.target_labels.ground_root, self.target_labels.roles.get("hips")
        tgt = self.target
        if g is None or hips is None or int(tgt.parents[hips]) != g:
            return translations, rotations
        world = tgt.forward_kinematics(translations, rotations)  # (F, J, 4, 4)
        ref = tgt.rest_transforms()
        up = np.array([0.0, 1.0, 0.0])
        turn = quat_multiply(matrix_to_quat(world[:, hips, :3, :3]), quat_conjugate(matrix_to_quat(ref[hips, :3, :3])))
        _, yaw = swing_twist(turn, up)
        new = np.broadcast_to(np.eye(4), world[:, g].shape).copy()
        new[:, :3, :3] = quat_to_matrix(quat_multiply(yaw, matrix_to_quat(ref[g, :3, :3])))
        offset = ref[hips, :3, 3] - ref[g, :3, 3]
        offset[1] = 0.0
        new[:, :3, 3] = world[:, hips, :3, 3] - quat_rotate(yaw, offset)
        new[:, 1, 3] = self.ground_height()
        trans, rots = translations.copy(), rotations.copy()
        local = np.linalg.inv(tgt.skeleton_to_world) @ new
        trans[:, g], rots[:, g] = local[:, :3, 3], matrix_to_quat(local[:, :3, :3])
        inv = np.linalg.inv(new)
        for c in tgt.children[g]:
            child = inv @ world[:, c]
            trans[:, c], rots[:, c] = child[:, :3, 3], matrix_to_quat(child[:, :3, :3])
        return trans, rots

    def _root_start(self, goals: Goals, rotations: np.ndarray) -> np.ndarray:
        """Root local translation putting the root effector's joint on its first goal."""
        tgt = self.target
        root = int(np.flatnonzero(tgt.parents < 0)[0])
        world = tgt.forward_kinematics(tgt.rest_translations, rotations)
        j = self.target_joints[self.root_effector]
        shift = goals.root_positions[0] - world[j, :3, 3]
        trans = tgt.rest_translations[root].copy()
        inv_rot = np.linalg.inv(tgt.skeleton_to_world[:3, :3])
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


def _chain_length(skeleton: Skeleton, joint: int, ancestor: int) -> float:
    """Metres: the bone lengths from ``joint`` up to ``ancestor`` (0 when ``ancestor`` is not above it)."""
    chain = skeleton.chain(int(joint), int(ancestor))
    if chain[-1] != ancestor:
        return 0.0
    return float(sum(skeleton.bone_lengths[j] for j in chain[:-1]))


def passive_pairs(source: Skeleton, target: Skeleton, pairs: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """``(target, source)`` joints below mapped pairs that nothing maps and with no mapped joint below them,
    matched child by child by name, else by their names' words and side (:func:`retarget.humanoid.parse_name`):
    the fingers of two hands named alike."""
    from retarget.humanoid import parse_name

    mapped_t, mapped_s = {t for t, _ in pairs}, {s for _, s in pairs}
    out: list[tuple[int, int]] = []
    stack = list(pairs)
    while stack:
        t, s = stack.pop()
        free_s: dict = {}
        for c in source.children[s]:
            if c not in mapped_s:
                info = parse_name(source.names[c])
                free_s.setdefault(source.names[c], []).append(c)
                free_s.setdefault((info.side, info.words), []).append(c)
        for c in target.children[t]:
            if c in mapped_t or mapped_t & target.descendants[c]:  # the solver turns joints above effectors
                continue
            info = parse_name(target.names[c])
            hits = free_s.get(target.names[c]) or free_s.get((info.side, info.words), [])
            if len(hits) == 1 and info.words:
                out.append((c, hits[0]))
                stack.append((c, hits[0]))
    return out


def limits_moved(moved: np.ndarray, names: tuple[str, ...]) -> dict:
    """How much the joint limits change the motion: ``moved`` is ``(F, J)`` degrees by which the pose copied
    from the source (each mapped joint turned as its source joint turns) lies outside the limits. Returns the
    percentage of frames moved, the mean over those frames of the largest move, and the largest move with its
    joint."""
    per_frame = moved.max(axis=1) if moved.size else np.zeros(len(moved))
    hit = per_frame > 1e-3
    if not np.any(hit):
        return {"frames_percent": 0.0, "mean_deg": 0.0, "max_deg": 0.0, "max_joint": None}
    f, j = np.unravel_index(int(np.argmax(moved)), moved.shape)
    return {"frames_percent": round(100.0 * float(np.mean(hit)), 2), "mean_deg": round(float(per_frame[hit].mean()), 3),
            "max_deg": round(float(moved[f, j]), 3), "max_joint": names[j]}  # fmt: skip


def _rest_choice(side) -> str:
    """A config side's reference choice usable without motion (a frame needs the clip)."""
    return side.reference if isinstance(side.reference, str) else "auto"


def _target_choice(target: Skeleton, config: Config | None) -> str:
    """The target's reference choice: the config's (rest only); a robot's is its model's own pose (``qpos0``),
    which its joint ranges, its qpos and its sole height are measured from."""
    choice = _rest_choice(config.target) if config else "auto"
    return "rest" if choice == "auto" and getattr(target, "robot", None) is not None else choice


def joint_constraints(target: Skeleton, config: Config, labels=None) -> tuple[np.ndarray, np.ndarray]:
    """The solver's ``(kinds, params)`` for the target (in its reference pose, with its ``labels``): the
    preset's limits, overridden by ``[constraints.*]``."""
    from retarget.constraints import Constraint, pack_constraints
    from retarget.constraints.tables import constraint_from_table

    limits: dict[int, Constraint] = {}
    if config.preset == "humanoid":
        from retarget.constraints.presets import humanoid_preset

        limits.update(humanoid_preset(target, labels))
    robot = getattr(target, "robot", None)
    if robot is not None:  # a robot's own joint ranges (retarget.io.mjcf); [constraints.*] tables still win
        limits.update(robot.limits)
    for joint, table in config.constraints.items():
        c = (
            table
            if isinstance(table, Constraint)
            else constraint_from_table(table, f"constraints.{joint}", config.path)
        )
        limits[target.index(joint)] = c
    return pack_constraints(target, limits)


def retarget(
    source: str | Path | Animation,
    target: str | Path | Skeleton,
    config: Config | str | Path | None = None,
    *,
    frames: tuple[int | None, int | None] | None = None,
    progress: ProgressCallback | None = None,
    source_skeleton: str | None = None,
    target_skeleton: str | None = None,
    reference_frame: int | None = None,
    allow_partial: bool = False,
    fps: float | None = None,
    start_at_zero: bool = False,
    meters_per_unit: float | None = None,
) -> Result:
    """Retarget a clip onto a target skeleton.

    Args:
        source: a USD or BVH file, or an :class:`Animation`.
        target: a USD file, or a :class:`Skeleton`.
        config: a :class:`Config`, a TOML path, or ``None`` to auto-map with the humanoid preset.
        frames: ``(start, stop)`` frame indices to retarget (Python slice semantics).
        progress: called as ``progress(done, total)`` while frames are solved.
        source_skeleton, target_skeleton: Skeleton prim paths, when a file holds several (default: the
            config's ``[source]``/``[target]`` skeleton).
        reference_frame: the source frame to use as its reference pose (default: the config's
            ``[source] reference``, else automatic).
        allow_partial: go on when the automatic map misses a required body part (default: refuse with
            :class:`retarget.errors.MappingError`).
        fps: resample the clip (after ``frames``) to this many frames per second, as UsdSkel interpolates
            (:meth:`Animation.resample`); the output then has ``timeCodesPerSecond = fps``.
        start_at_zero: move the time codes so that the first retargeted frame is at time code 0.
        meters_per_unit: metres per unit of a BVH source (default: guessed from its height).

    Returns:
        A :class:`Result` with the target animation, its report and the target's meshes.
    """
    from retarget.config import load_config

    if isinstance(config, str | Path):
        config = load_config(config)
    clip = _load_source(source, source_skeleton or (config.source.skeleton if config else None), meters_per_unit)
    tgt, meshes = _load_target(target, target_skeleton or (config.target.skeleton if config else None))
    retargeter = make_retargeter(clip, tgt, config, reference_frame, allow_partial, source, target)
    # the reference frame counts in the whole clip; then the frames asked for, resampled and retimed
    if frames is not None:
        clip, frames = clip.frames(*frames), None
    if fps is not None:
        try:
            clip = clip.resample(fps)
        except InputError as exc:
            raise exc.in_file(source) if isinstance(source, str | Path) else exc from None
    if start_at_zero:
        clip = clip.starting_at(0.0)
    result = retargeter.run(clip, frames, progress)
    return replace(result, target_meshes=meshes)


def make_retargeter(
    clip: Animation, target: Skeleton, config: Config | None, reference_frame: int | None = None,
    allow_partial: bool = False, source_name: object = None, target_name: object = None,
) -> Retargeter:  # fmt: skip
    """The :class:`Retargeter` of ``clip``'s skeleton onto ``target``, as :func:`retarget` makes it: the reference
    poses (:func:`references`), and without ``config`` the automatic map (a robot's by :mod:`retarget.robot_map`),
    refused with :class:`~retarget.errors.MappingError` when it misses a required body part unless
    ``allow_partial``. ``source_name``, ``target_name``: the files, for the messages."""
    src_ref, tgt_ref = references(clip, target, config, reference_frame)
    from retarget.robot_map import is_robot_skeleton, mapping_config, robot_map

    if config is None:
        from retarget.automap import auto_map, default_config
        from retarget.humanoid import REQUIRED

        robot = is_robot_skeleton(target)
        if robot:  # a robot's bodies are labelled by retarget.robot_map
            mapping = robot_map(src_ref.skeleton, target)
        else:
            labels = label_skeleton(src_ref.skeleton), label_skeleton(tgt_ref.skeleton)
            mapping = auto_map(src_ref.skeleton, tgt_ref.skeleton, labels)
        problem = mapping.problem()
        if problem is not None and (not allow_partial or not mapping.target_humanoid or not mapping.matches):
            # the file that lacks the part: the target when the source has it
            lacks = not mapping.target_humanoid or any(REQUIRED[m] in mapping.source_only for m in mapping.missing)
            where = target_name if lacks else source_name
            hint = "" if not mapping.target_humanoid else "; or pass --allow-partial"
            raise MappingError(f"{where if isinstance(where, str | Path) else 'input'}: {problem}{hint}")
        config = mapping_config(mapping, target) if robot else default_config(mapping, clip.skeleton, target)
    return Retargeter(clip.skeleton, target, config, src_ref, tgt_ref)


def references(clip: Animation, target: Skeleton, config: Config | None, frame: int | None = None):
    """``(source, target)`` :class:`retarget.humanoid.Reference` poses: ``frame`` or the config's
    ``[source] reference`` for the source (searched in ``clip``), the config's ``[target] reference`` for the
    target (rest only)."""
    src_choice = frame if frame is not None else (config.source.reference if config else "auto")
    tgt_choice = _target_choice(target, config)
    return reference_pose(clip.skeleton, clip, src_choice), reference_pose(target, None, tgt_choice)


def retarget_files(
    source: str | Path,
    target: str | Path,
    out: str | Path,
    config: Config | str | Path | None = None,
    *,
    rrd: str | Path | None = None,
    report: str | Path | None = None,
    force: bool = True,
    outputs=None,
    show_axes: bool = False,
    layer: str | None = None,
    **kwargs,
) -> Result:
    """:func:`retarget` a file onto a target file and write ``out``: the target asset (SkelRoot, skeleton,
    meshes, skin bindings) with the animation bound to its skeleton, or with ``layer`` (``"sublayer"`` or
    ``"reference"``) a layer of the animation over the target (see :func:`retarget.io.usd.write_retargeted`), or
    for a robot target (MJCF, URDF) its joint trajectory (``.npz`` or ``.csv``, :mod:`retarget.io.trajectory`);
    and, when given, a rerun recording ``rrd`` and the JSON ``report``.

    The outputs are one :class:`retarget.outputs.OutputSet` (``outputs``, to share one with other work; by
    default a new one): all are checked before any work (an existing one is refused unless ``force``), and
    they appear together or not at all; no output is ever an input.
    """
    from retarget.io.mjcf import is_robot
    from retarget.io.trajectory import TRAJECTORY_EXTENSIONS, write_result_trajectory
    from retarget.io.usd import USD_EXTENSIONS, check_layer, composed_files, write_retargeted
    from retarget.outputs import OutputSet, write_json_atomic

    inputs = (source, target) + ((config,) if isinstance(config, str | Path) else ())
    inputs += composed_files(source, target)
    own = outputs is None
    outs = OutputSet(inputs, force=force) if own else outputs
    outs.inputs = tuple(dict.fromkeys((*outs.inputs, *map(Path, inputs))))
    robot = isinstance(target, str | Path) and is_robot(target)
    try:
        kinds = TRAJECTORY_EXTENSIONS if robot else USD_EXTENSIONS
        for path, extensions in ((out, kinds), (rrd, (".rrd",)), (report, ())):
            if own or path is None or Path(path) not in outs.paths:  # a shared set may hold them already
                outs.add(path, extensions)
        check_layer(Path(out), layer)
        result = retarget(source, target, config, **kwargs)
        if robot:
            write_result_trajectory(outs.staged(out), result, target)
        else:
            write_retargeted(outs.staged(out), target, result.animation, inputs=inputs, layer=layer)
        if report is not None:
            write_json_atomic(outs.staged(report), result.report)
        if rrd is not None:
            from retarget.viz.rerun_log import record_result

            record_result(result, outs.staged(rrd), target_meshes=result.target_meshes, show_axes=show_axes)
    except BaseException:
        if own:
            outs.abort()
        raise
    if own:
        outs.commit()
    return result


def _load_source(source, skeleton: str | None, meters_per_unit: float | None = None) -> Animation:
    if isinstance(source, Animation):
        return source
    from retarget.errors import InputError
    from retarget.io import load

    asset = load(source, skeleton, meters_per_unit=meters_per_unit)
    if asset.animation is None:
        raise InputError(source, f"skeleton {asset.skeleton.prim_path} has no animation to retarget")
    return asset.animation


def _load_target(target, skeleton: str | None) -> tuple[Skeleton, tuple]:
    if isinstance(target, Skeleton):
        return target, ()
    from retarget.errors import InputError
    from retarget.io import is_bvh, load

    if is_bvh(target):
        raise InputError(target, "a target must be a USD file (convert it first with `retarget convert`)")
    asset = load(target, skeleton)
    return asset.skeleton, asset.meshes
