"""Quality and speed figures, shared by the CLI summary, the ``--report`` JSON and the rerun plots.

Every metric here is a plain function of arrays, so tests and benchmarks compute the same numbers as the
report (and tests can compute them independently of a report). :func:`build_report` makes the :class:`Report`
of one retarget from typed values: the :class:`retarget.rig.Rig`, the clip, the output, the goals and the
:class:`SolveOutcome`; :meth:`Report.to_json` is the ``--report`` file.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields

import numpy as np

from retarget.goals import foot_ground, foot_pairs, foot_tracks, legs, pivots_of
from retarget.rotations import quat_angle_between, quat_rotate


def stats(values: np.ndarray, scale: float = 1.0, digits: int = 3) -> dict:
    """``{"mean", "max", "p95"}`` of ``values * scale`` (all frames and items), rounded."""
    v = np.array(values, dtype=np.float64).reshape(-1)  # one copy (a long clip's errors: no more)
    if v.size == 0:
        return {"mean": 0.0, "max": 0.0, "p95": 0.0}
    v *= scale
    mean, top = round(float(v.mean()), digits), round(float(v.max()), digits)
    return {"mean": mean, "max": top, "p95": round(float(np.percentile(v, 95, overwrite_input=True)), digits)}


def contact_speed(positions: np.ndarray, contact: np.ndarray, fps: float, leg_length: float) -> float:
    """Mean horizontal speed (leg lengths per second) of points while in contact.

    Args:
        positions: ``(F, K, 3)`` world positions of the feet (Y up).
        contact: ``(F, K)`` bool.
    """
    if len(positions) < 2:
        return 0.0
    v = np.linalg.norm(np.diff(positions[..., [0, 2]], axis=0), axis=-1) * fps  # (F-1, K)
    both = contact[1:] & contact[:-1]
    if not np.any(both):
        return 0.0
    return float(v[both].mean() / leg_length)


def jitter(positions: np.ndarray) -> float:
    """Mean norm of second differences of joint positions (metres per frame squared), ``(F, J, 3)``."""
    if len(positions) < 3:
        return 0.0
    return float(second_steps(positions).mean())


def second_steps(positions: np.ndarray) -> np.ndarray:
    """``(F - 2, J)`` norms of the second differences of joint positions ``(F, J, 3)`` (metres per frame
    squared)."""
    return np.linalg.norm(np.diff(positions, n=2, axis=0), axis=-1)


def max_rotation_step(rotations: np.ndarray) -> float:
    """Largest frame-to-frame change of any joint's local rotation, degrees (``(F, J, 4)``)."""
    if len(rotations) < 2:
        return 0.0
    return float(np.degrees(quat_angle_between(rotations[1:], rotations[:-1]).max()))


def lowest_height(positions: np.ndarray, ground: float = 0.0) -> float:
    """Lowest height of the given points above the ground, metres (negative: below)."""
    return float(positions[..., 1].min() - ground)


class Tracks:
    """What the report reads of a clip's and its output's frames, gathered piece by piece (:meth:`add`, in
    order), so a long clip's ``(F, J, 3)`` positions are never all held: the foot effectors' and the hips' joint
    positions over the whole clip (target world, and the source's heading-aligned, with each frame's lowest
    source body joint), and running sums and maxima of the jitter and the rotation steps, which carry the last
    frames of one piece into the next."""

    def __init__(self, rig, frames: int) -> None:
        """For ``frames`` frames of a clip retargeted with ``rig`` (a :class:`retarget.rig.Rig`)."""
        effs = rig.effectors
        self.rig, self.frames, self.filled = rig, frames, 0
        self.target_joints = np.array([*effs.target_joints[list(effs.feet)], effs.target_joints[effs.root]], int)
        k = len(rig.feet.source_joints)
        self.target = np.empty((frames, k + 1, 3))
        """``(F, K + 1, 3)`` the output's foot effector joints, then its hips (the root effector's joint)."""
        self.source = np.zeros((frames, k + 2, 3))
        """``(F, K + 2, 3)`` heading-aligned source: the lowest body joint's height (column 0, y only), the foot
        joints (:attr:`retarget.contacts.Feet.source_joints`), the hips."""
        found = legs(rig)
        self.hip_joints = (np.array([g.hip for g in found]), np.array([g.source_hip for g in found]))
        """The target's and the source's hip (thigh) joints of the legs (:func:`retarget.goals.legs`)."""
        self.leg_reach = tuple(float(np.mean(r)) if found else 0.0 for r in
                               ([g.reach for g in found], [g.source_reach for g in found]))  # fmt: skip
        """Metres: the target's and the source's mean hip-to-ankle chain length (thigh + shin) of those legs."""
        self.hip_mid = np.zeros((frames, 2, 3)) if len(found) == 2 else None
        """``(F, 2, 3)`` the midpoint of the two hip joints, the output's then the heading-aligned source's;
        ``None`` without two legs."""
        self.jitter_sum, self.source_jitter_sum, self.jitter_count, self.source_jitter_count = 0.0, 0.0, 0, 0
        self.max_step, self.source_max_step = 0.0, 0.0
        self._last = None

    def add(self, clip, rotations: np.ndarray, tgt_pos: np.ndarray) -> None:
        """The next frames: ``clip`` (those of the source :class:`retarget.animation.Animation`), the output's
        local ``rotations`` ``(n, J, 4)`` and world joint positions ``tgt_pos`` ``(n, J, 3)``, metres."""
        rig, a = self.rig, self.rig.alignment
        src_pos = clip.world_positions()
        part = slice(self.filled, self.filled + len(tgt_pos))
        self.target[part] = tgt_pos[:, self.target_joints]
        aligned = quat_rotate(a.heading, src_pos)
        self.source[part, :-1] = foot_tracks(rig, aligned)
        self.source[part, -1] = aligned[:, rig.effectors.source_joints[rig.effectors.root]]
        if self.hip_mid is not None:
            self.hip_mid[part, 0] = tgt_pos[:, self.hip_joints[0]].mean(axis=1)
            self.hip_mid[part, 1] = aligned[:, self.hip_joints[1]].mean(axis=1)
        now = (tgt_pos, src_pos * a.scale, rotations, clip.rotations)
        tgt, src, rot, src_rot = now if self._last is None else (
            np.concatenate([x, y]) for x, y in zip(self._last, now, strict=True))  # fmt: skip
        if len(tgt) >= 3:
            self.jitter_sum += float(second_steps(tgt).sum())
            self.source_jitter_sum += float(second_steps(src).sum())
            self.jitter_count += (len(tgt) - 2) * tgt.shape[1]
            self.source_jitter_count += (len(src) - 2) * src.shape[1]
        self.max_step = max(self.max_step, max_rotation_step(rot))
        self.source_max_step = max(self.source_max_step, max_rotation_step(src_rot))
        self._last = tuple(x[-2:] for x in (tgt, src)) + tuple(x[-1:] for x in (rot, src_rot))
        self.filled = part.stop

    def jitter(self) -> tuple[float, float]:
        """Mean :func:`jitter` of the output and of the scaled source."""
        return self.jitter_sum / max(self.jitter_count, 1), self.source_jitter_sum / max(self.source_jitter_count, 1)


@dataclass(frozen=True, eq=False)
class SolveOutcome:
    """What the solve of one clip gave, as the report reads it.

    Attributes:
        position_error: ``(F, E)`` metres.
        orientation_error: ``(F, E)`` degrees.
        passes: ``(F,)`` solver passes per frame.
        violation: ``(F, J)`` degrees the output lies outside the joint limits.
        copy_violation: ``(F, J)`` degrees the pose copied from the source (the goals' initial rotations) lies
            outside the joint limits.
        seconds: wall time of the whole clip (goals, solve, post-solve steps), seconds.
        solve_seconds: wall time of the solve and what follows it, seconds.
        solve_cpu_seconds: this process's CPU time for the same, seconds.
        warm_up_seconds: wall time of the kernels' warm-up (compile or cache load), seconds.
        jumps_solved_again: frames solved again for a jump (:meth:`retarget.pipeline.Retargeter.resolve_jumps`).
        qpos: ``(F, nq)`` a robot target's joint trajectory, else ``None``.
        self_collision_frames: a robot's frames touching itself before avoidance, else ``None``.
        self_contact_memo: the solve's :func:`retarget.io.mjcf.self_contacts` memo (a robot's), else ``None``.
    """

    position_error: np.ndarray
    orientation_error: np.ndarray
    passes: np.ndarray
    violation: np.ndarray
    copy_violation: np.ndarray
    seconds: float
    solve_seconds: float
    solve_cpu_seconds: float = 0.0
    warm_up_seconds: float = 0.0
    jumps_solved_again: int = 0
    qpos: np.ndarray | None = None
    self_collision_frames: int | None = None
    self_contact_memo: dict | None = None


@dataclass(frozen=True, eq=False)
class Report(Mapping):
    """The quality and speed figures of one retarget, in the ``--report`` JSON's keys and order (units in the key
    names: ``_mm``, ``_deg``, ``_m``, ``_seconds``, ``_leg`` leg lengths). Read-only; ``report["frames"]`` reads a
    figure, :meth:`to_json` gives the whole as plain JSON-ready values. ``robot`` (a robot target's figures,
    :func:`retarget.robot_motion.robot_figures`) is left out of the JSON when ``None``."""

    frames: int
    fps: float
    seconds: float
    solve_seconds: float
    frames_per_second: float
    target_height_m: float
    scale: float
    heading_deg: float
    position_error_mm: dict
    position_error_pct_height: dict
    end_effector_error_mm: dict
    orientation_error_deg: dict
    passes: dict
    constraint_violation_deg: dict
    quality: dict
    feet: list
    effectors: list
    jumps_solved_again: int
    reference: dict
    limits: dict
    warm_up_seconds: float
    solve_cpu_seconds: float
    robot: dict | None = None

    def _keys(self) -> list[str]:
        return [f.name for f in fields(self) if f.name != "robot" or self.robot is not None]

    def __getitem__(self, key: str):
        if key not in self._keys():
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys())

    def __len__(self) -> int:
        return len(self._keys())

    def to_json(self) -> dict:
        """The report as a new dict of plain values (what ``--report`` writes)."""
        return {k: copy.deepcopy(getattr(self, k)) for k in self._keys()}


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


def foot_figures(rig, fps: float, tracks: Tracks, source_contact: np.ndarray, ground: float) -> list[dict]:
    """Per foot effector of ``rig`` (a :class:`retarget.rig.Rig`): its source contact frames and, over those
    frames, the target's slide, float, penetration and hips-relative error beside the source's own figures.

    * ``slide``: mean horizontal speed of the joint on the source's contact frames where it is the planted point
      (an ankle's not while its foot turns on its toe, :func:`retarget.goals.pivots_of`), leg lengths per second;
    * ``float``: mean height above the joint's standing height (its height in the standing rest above the
      ground; the source's ground is found from its contacts) on those frames, leg lengths and mm;
    * ``penetration``: how far the joint goes below its standing height on any frame, leg lengths and mm;
    * ``hips_relative``: mean distance between ``(p - p_hips) / leg`` of target and source (heading-aligned), leg
      lengths and mm (times the target's leg), ``p_hips`` the hips (root effector) joint: issue 15's figure, with
      its ``leg``, each skeleton's thigh + shin (hip-to-ankle chain, :func:`retarget.goals.legs`, as the quality
      benchmark's); the alignment's leg (:attr:`retarget.alignment.Alignment.target_leg_length`, the standing
      hips' height above the ankles, the one of the figures above) without two legs;
    * ``hip_joints_relative``: mean distance between ``(p - m) / leg`` of target and source, ``m`` the midpoint of
      the two hip (thigh) joints, what the legs hang from, and ``leg`` the thigh + shin (hip-to-ankle chain,
      :func:`retarget.goals.legs`, the quality benchmark's leg): the retarget's own figure, leg lengths and mm
      (``None`` without two legs). The hips joint sits at a different place over the hip joints on different
      skeletons (the sample robot's pelvis origin 18% of a leg above them, a human's Hips near their level), so
      ``hips_relative`` also holds that difference of build, which no pose of the legs removes.

    Args:
        fps: the clip's frames per second.
        tracks: the feet's and hips' tracks of the output and the source (:class:`Tracks`).
        source_contact: ``(F, E)`` the source's contact state per effector.
        ground: the target's ground for the clip, metres (:attr:`retarget.goals.Goals.ground`).
    """
    a, effs, feet = rig.alignment, rig.effectors, rig.feet
    if not feet.effectors:
        return []
    tgt_pos, src_pos = tracks.target, tracks.source
    s_ground = foot_ground(rig, src_pos[:, :-1], source_contact)
    s_stand = s_ground - feet.source_lowest
    # an ankle is not the planted point while its foot turns on its toe (a heel lift, retarget.contacts.toe_pivots)
    pivot = pivots_of(rig, src_pos[:, :-1], source_contact, s_ground, fps)
    turning = {} if pivot is None else {ankle: pivot[:, toe] for ankle, toe in foot_pairs(rig)}
    t_stand = ground - feet.target_lowest + feet.target_sole  # a toeless target stands on its sole
    out = []
    for i, k in enumerate(feet.effectors):
        sj, tj, c = i + 1, i, source_contact[:, k]
        side = {}
        for who, pos, j, stand, leg in (
            ("target", tgt_pos, tj, t_stand + feet.target_heights[i], a.target_leg_length),
            ("source", src_pos, sj, s_stand + feet.source_heights[i], a.source_leg_length),
        ):
            height = pos[:, j, 1] - stand
            planted = c & ~turning.get(k, np.zeros_like(c))
            side[who] = {
                "slide": contact_speed(pos[:, j : j + 1], planted[:, None], fps, leg),
                "float": float(height[c].mean() / leg) if c.any() else 0.0,
                "penetration": float(max(0.0, -height.min()) / leg) if len(height) else 0.0,
            }
        joints, (t_reach, s_reach) = None, tracks.leg_reach
        # the leg (thigh + shin) where both skeletons have legs, else the alignment's
        t_by, s_by = (t_reach, s_reach) if t_reach > 0 and s_reach > 0 else (a.target_leg_length, a.source_leg_length)
        rel_t = (tgt_pos[:, tj] - tgt_pos[:, -1]) / t_by
        rel_s = (src_pos[:, sj] - src_pos[:, -1]) / s_by
        hips = float(np.linalg.norm(rel_t - rel_s, axis=-1).mean()) if len(rel_t) else 0.0
        if tracks.hip_mid is not None and len(rel_t):
            rel_t = (tgt_pos[:, tj] - tracks.hip_mid[:, 0]) / t_reach
            rel_s = (src_pos[:, sj] - tracks.hip_mid[:, 1]) / s_reach
            joints = float(np.linalg.norm(rel_t - rel_s, axis=-1).mean())
        t_leg, s_leg = a.target_leg_length, a.source_leg_length
        t, s = side["target"], side["source"]
        out.append({
            "name": effs.names[k],
            "contact_frames": int(c.sum()),
            "slide_leg_per_s": round(t["slide"], 4), "source_slide_leg_per_s": round(s["slide"], 4),
            "float_leg": round(t["float"], 4), "float_mm": round(1000 * t["float"] * t_leg, 1),
            "source_float_leg": round(s["float"], 4), "source_float_mm": round(1000 * s["float"] * s_leg, 1),
            "penetration_leg": round(t["penetration"], 4), "penetration_mm": round(1000 * t["penetration"] * t_leg, 1),
            "source_penetration_leg": round(s["penetration"], 4),
            "source_penetration_mm": round(1000 * s["penetration"] * s_leg, 1),
            "hips_relative_error_leg": round(hips, 4), "hips_relative_error_mm": round(1000 * hips * t_by, 1),
            "hip_joints_relative_error_leg": None if joints is None else round(joints, 4),
            "hip_joints_relative_error_mm": None if joints is None else round(1000 * joints * t_reach, 1),
        })  # fmt: skip
    return out


def build_report(rig, clip, out, tgt_pos: np.ndarray | Tracks, goals, outcome: SolveOutcome) -> Report:
    """The :class:`Report` of one retarget.

    Args:
        rig: the :class:`retarget.rig.Rig` retargeted with.
        clip: the source :class:`retarget.animation.Animation` as retargeted.
        out: the output :class:`retarget.animation.Animation` (the target's).
        tgt_pos: ``(F, J, 3)`` the output's joint positions in the world, metres, or the :class:`Tracks` of
            ``clip``, ``out`` and those positions (a long clip's, gathered piece by piece).
        goals: the :class:`retarget.goals.Goals` solved for.
        outcome: the solve's errors, passes, violations and timings.
    """
    tgt, effs, a = rig.target, rig.effectors, rig.alignment
    pos_err, rot_err, passes = outcome.position_error, outcome.orientation_error, outcome.passes
    height = tgt.height()
    per = height if height > 1e-6 else 1.0  # a skeleton with no height (one joint): per metre
    f = clip.num_frames
    effectors = []
    for k in range(len(effs)):
        effectors.append(
            {
                "name": effs.names[k],
                "target": effs.targets[k],
                "source": effs.sources[k],
                "position_error_mm": stats(pos_err[:, k], 1000.0, 2),
                "orientation_error_deg": stats(rot_err[:, k], 1.0, 3),
                "contact_frames": int(goals.contact[:, k].sum()),
            }
        )
    # an effector is judged only on what it asks for: an orientation-only effector has no position error
    positional = effs.position_weights > 0
    oriented = effs.orientation_weights.max(axis=1) > 0
    leaf = [k for k, j in enumerate(effs.target_joints)
            if positional[k] and not set(effs.target_joints.tolist()) & tgt.descendants[j]]  # fmt: skip
    tracks = tgt_pos
    if not isinstance(tracks, Tracks):
        tracks = Tracks(rig, f)
        tracks.add(clip, out.rotations, tgt_pos)
    feet = list(effs.feet)
    quality = {}
    if feet:
        src_contact = goals.source_contact[:, feet]
        tgt_feet, src_feet = tracks.target[:, :-1], tracks.source[:, 1:-1]
        tgt_speed = contact_speed(tgt_feet, src_contact, clip.fps, a.target_leg_length)
        src_speed = contact_speed(src_feet, src_contact, clip.fps, a.source_leg_length)
        quality = {
            "foot_contact_speed_target": round(tgt_speed, 4),
            "foot_contact_speed_source": round(src_speed, 4),
            "lowest_foot_height_m": round(lowest_height(tgt_feet, goals.ground), 4),
            "source_lowest_foot_height_m": round(lowest_height(src_feet, 0.0), 4),
            "contact_fraction": round(float(src_contact.mean()), 3),
        }
    tgt_jitter, src_jitter = tracks.jitter()
    quality.update(
        {
            "jitter_ratio": round(tgt_jitter / src_jitter, 3) if src_jitter > 0 else 0.0,
            "max_rotation_step_deg": round(tracks.max_step, 2),
            "source_max_rotation_step_deg": round(tracks.source_max_step, 2),
        }
    )
    moved = outcome.copy_violation.copy()
    # a joint split by axis (a robot's hip) gets the whole copied turn on one of its single-axis joints, which
    # says nothing about what its limits do: left out
    moved[:, list(rig.target_labels.split)] = 0.0
    if rig.robot is not None:  # a robot's hinges: only the turn about their axes (retarget.robot_motion)
        from retarget.robot_motion import limit_moves

        moved = limit_moves(tgt, goals.initial_rotations, effs.target_joints, moved)
    robot = None
    if outcome.qpos is not None:
        from retarget.robot_motion import robot_figures

        robot = robot_figures(tgt, outcome.qpos, clip.fps, rig.config.robot, outcome.self_contact_memo)
        robot["self_collision_frames_before_avoidance"] = outcome.self_collision_frames
    return Report(
        frames=f,
        fps=round(clip.fps, 3),
        seconds=round(outcome.seconds, 3),
        solve_seconds=round(outcome.solve_seconds, 3),
        frames_per_second=round(f / max(outcome.solve_seconds, 1e-9), 1),
        target_height_m=round(height, 4),
        scale=round(a.scale, 4),
        heading_deg=round(a.heading_deg, 2),
        position_error_mm=stats(pos_err[:, positional], 1000.0, 2),
        position_error_pct_height=stats(pos_err[:, positional], 100.0 / per, 3),
        end_effector_error_mm=stats(pos_err[:, leaf], 1000.0, 2),
        orientation_error_deg=stats(rot_err[:, oriented], 1.0, 3),
        passes={"mean": round(float(passes.mean()), 2), "max": int(passes.max())},
        constraint_violation_deg=stats(outcome.violation, 1.0, 4),
        quality=quality,
        feet=foot_figures(rig, clip.fps, tracks, goals.source_contact, goals.ground),
        effectors=effectors,
        jumps_solved_again=outcome.jumps_solved_again,
        reference={"source": rig.source_reference.describe(), "target": rig.target_reference.describe()},
        limits=limits_moved(moved, tgt.names),
        warm_up_seconds=round(outcome.warm_up_seconds, 3),
        solve_cpu_seconds=round(outcome.solve_cpu_seconds, 4),
        robot=robot,
    )
