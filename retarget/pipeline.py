"""The retargeting pipeline: a source clip onto a target skeleton (docs/ARCHITECTURE.md, steps 1 to 7).

1. units and up axis: both skeletons arrive in the library's Y-up metre world (``retarget.io``);
2. rest alignment: heading and a target reference pose, built once into a :class:`retarget.rig.Rig`;
3. scale and root motion, 4. goals per frame for every effector (:mod:`retarget.goals`);
5. DMIK, the first frame from the pose copied from the source, every later frame warm-started;
6. contacts: planted source feet hold the target's foot goals still, never below the ground
   (:mod:`retarget.contacts`; after the solve :mod:`retarget.post_solve`);
7. the report (:mod:`retarget.report`) and the written files (:func:`retarget_file`).

Everything is batched over frames; the only per-frame loop is inside the compiled solver. :class:`Retargeter` is
the rig plus its solvers (build it once per source skeleton, :meth:`Retargeter.run` each clip);
:func:`retarget` loads files and makes one; :func:`retarget_file` also writes the outputs, for ``retarget run``,
``retarget demo`` and each clip of ``retarget batch``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from retarget.alignment import Alignment
from retarget.animation import Animation
from retarget.automap import passive_pairs
from retarget.config import Config, solver_effectors, solver_settings
from retarget.contacts import BLEND_SECONDS
from retarget.errors import InputError, MappingError, RetargetError
from retarget.goals import Goals, build_goals, root_start, skeleton_space, source_contacts_of
from retarget.humanoid import Reference, label_skeleton, reference_pose
from retarget.post_solve import copy_passive, ground_root_motion, keep_feet_above_ground, reach_feet
from retarget.report import Report, SolveOutcome, Tracks, build_report
from retarget.rig import build_rig, target_choice
from retarget.rotations import quat_angle_between, quat_continuous, quat_rotate
from retarget.skeleton import Skeleton
from retarget.timings import phase
from retarget.twist_joints import find_twist_joints, spread_twist
from retarget.virtual_toes import VirtualToe, automatic_toes, with_toes

JUMP_DEGREES = 20.0
"""A joint turning this much more from one frame to the next than any source joint does marks a jump to solve
again (see :meth:`Retargeter.resolve_jumps`)."""
CHUNK_FRAMES = 256
"""Frames solved per compiled call; between calls the progress callback runs."""
LONG_FRAMES = 16_384
"""A human target's clip of more frames is retargeted in pieces (:meth:`Retargeter._run_in_pieces`)."""
PIECE_FRAMES = 4096
"""Frames per piece of a long clip (rounded up to a multiple of ``CHUNK_FRAMES``)."""
HALO_SECONDS = 0.5
"""Seconds of solved frames on each side of a piece that its post-solve steps see (their blends reach
``1.5 BLEND_SECONDS + 5 REACH_SMOOTHING``, 0.43 s)."""
GOAL_MARGIN_SECONDS = 0.2
"""Seconds of frames on each side of a piece's goals that its hips' drop sees (``2.5 REACH_SMOOTHING``), plus
three standard deviations of ``[retarget] smoothing``."""


@dataclass(frozen=True, eq=False)
class Result:
    """What :func:`retarget` returns.

    Attributes:
        animation: the target animation (its skeleton is the target's).
        report: quality and speed figures (:class:`retarget.report.Report`; ``to_json()`` for the file).
        goals: the effector goals that were solved for.
        source: the source animation as it was used (after ``frames``); ``None`` for a long clip retargeted
            without ``recording`` (:meth:`Retargeter.run`: only the recording draws it, and it is freed before the
            output is written).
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

    A long clip's (retargeted in pieces, :meth:`Retargeter._run_in_pieces`) keeps what only the recording draws in
    float32: ``reached_positions`` and the goals' positions, rotations and root positions (its goals'
    ``initial_rotations`` are the first frame's alone, ``(1, J, 4)``).
    """

    animation: Animation
    report: Report
    goals: Goals
    source: Animation | None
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

    Build it once (the :class:`retarget.rig.Rig`: alignment, effectors, feet, ground; constraint packing and the
    solver's setup) and call :meth:`run` for every clip that shares the source skeleton.
    """

    def __init__(
        self, source: Skeleton, target: Skeleton, config: Config,
        source_reference: Reference | None = None, target_reference: Reference | None = None,
    ) -> None:  # fmt: skip
        """``source_reference``, ``target_reference``: each skeleton's reference pose (default: found from its
        rest, :func:`retarget.humanoid.reference_pose`); alignment, goals, limits and the solve use them."""
        from retarget.solver import DmikSolver

        self.rig = rig = build_rig(source, target, config, source_reference, target_reference)
        """The fixed values every clip's goals, post-solve steps and report are computed from."""
        self.config, self.robot, self.target_joints = rig.config, rig.robot, rig.effectors.target_joints
        target = rig.target
        kinds, params = joint_constraints(target, self.config, rig.target_labels)
        self.constraint_kinds, self.constraint_params = kinds, params
        # a fixed-base robot (no free joint) cannot move its root
        self.settings = solver_settings(self.config, fixed_root=rig.fixed_base)
        effectors = solver_effectors(self.config, target)
        self.solver = DmikSolver(target, effectors, constraints=(kinds, params), settings=self.settings)
        # a robot has no skinning helpers: every body is a link whose hinge the solve and the qpos hold
        self.twist_joints = [] if self.robot else find_twist_joints(target, set(self.target_joints.tolist()))
        aligned_t = target.forward_kinematics(target.rest_translations, rig.alignment.reference_rotations)
        aligned_s = quat_rotate(rig.alignment.heading, rig.source.rest_positions())
        self.passive = passive_pairs(rig.source, target, rig.effectors.pairs, aligned_s, aligned_t[:, :3, 3])
        """``(target joint, source joint)`` pairs below the effectors' joints that no effector drives, matched by
        structure (fingers, :func:`retarget.automap.passive_pairs`): they copy the source's turn after the solve."""
        # later chunks of a clip continue warm: their first frame gets the ordinary budget
        warm = replace(self.settings, first_frame_iterations=self.solver.iterations)
        self._warm_solver = DmikSolver(target, effectors, constraints=(kinds, params), settings=warm)
        self.virtual_toes: tuple[VirtualToe, ...] = ()
        """The toes added to the source's clips before they are retargeted (:mod:`retarget.virtual_toes`)."""

    # the rig's values under the names callers know
    source = property(lambda self: self.rig.source, doc="The source skeleton in its reference pose.")
    target = property(lambda self: self.rig.target, doc="The target skeleton in its reference pose.")
    source_reference = property(lambda self: self.rig.source_reference)
    target_reference = property(lambda self: self.rig.target_reference)
    alignment = property(lambda self: self.rig.alignment)
    effector_names = property(lambda self: self.rig.effectors.names)
    root_effector = property(lambda self: self.rig.effectors.root)

    def goals(self, clip: Animation) -> Goals:
        """Effector goals for every frame of ``clip`` (target world, :func:`retarget.goals.build_goals`)."""
        return build_goals(self.rig, clip)

    def skeleton_space(self, goals: Goals) -> tuple[np.ndarray, np.ndarray]:
        """Goal positions ``(F, E, 3)`` and rotations ``(F, E, 4)`` in the target's skeleton space, where the
        solver works."""
        return skeleton_space(self.rig.target, goals)

    def run(
        self, clip: Animation, frames: tuple[int | None, int | None] | None = None,
        progress: ProgressCallback | None = None, recording: bool = True,
    ) -> Result:  # fmt: skip
        """Retarget ``clip`` (an animation of the source skeleton). Not ``recording``: a long clip's arrays that only
        the recording draws are not kept (:meth:`_run_in_pieces`). The result's :attr:`Result.source` is ``clip``
        as given (after ``frames``), without the :attr:`virtual_toes` it was retargeted with: the recording draws
        the source as its file holds it."""
        found = self._run(with_toes(clip, self.virtual_toes), frames, progress, recording)
        if not self.virtual_toes or found.source is None or found.source.skeleton is clip.skeleton:
            return found
        return replace(found, source=clip if frames is None else clip.frames(*frames))

    def _run(
        self, clip: Animation, frames: tuple[int | None, int | None] | None, progress: ProgressCallback | None,
        recording: bool,
    ) -> Result:  # fmt: skip
        """:meth:`run` on ``clip`` with its virtual toes."""
        rig, effs = self.rig, self.rig.effectors
        if clip.skeleton.num_joints != rig.source.num_joints:
            raise RetargetError("the clip's skeleton is not the retargeter's source skeleton")
        if frames is not None:
            clip = clip.frames(*frames)
        if self._in_pieces(clip):
            return self._run_in_pieces(clip, progress, recording)
        clip = clip.in_memory()  # a long BVH held as its motion table (retarget.io.bvh): its poses, decoded
        started = time.perf_counter()
        with phase("goals"):
            goals = build_goals(rig, clip)
            pos_skel, rot_skel = skeleton_space(rig.target, goals)
        tgt = rig.target
        f = clip.num_frames
        rotations = np.empty((f, tgt.num_joints, 4))
        translations = np.broadcast_to(tgt.rest_translations, (f, tgt.num_joints, 3)).copy()
        pos_err = np.empty((f, len(effs)))
        rot_err = np.empty_like(pos_err)
        passes = np.empty(f, dtype=np.int64)

        start_rot, start_trans = self._start_pose(goals)
        if progress is not None:
            progress(0, f)
        with phase("compiled-code load"):
            warm_up_seconds = self._warm_up(pos_skel[0], rot_skel[0], start_rot, start_trans)
        with phase("solve"):
            solve_started, solve_cpu_started = time.perf_counter(), time.process_time()
            into = rotations, translations, pos_err, rot_err, passes
            self._solve(pos_skel, rot_skel, (start_rot, start_trans), into, 0, progress, f)
            resolved = self.resolve_jumps(clip, pos_skel, rot_skel, rotations, translations, pos_err, rot_err, passes)
            touched, memo = None, {}
            if rig.robot is not None:
                from retarget.self_collision import avoid_self_collision

                touched = avoid_self_collision(rig, (self.solver, self._warm_solver), pos_skel, rot_skel, rotations,
                                               translations, (pos_err, rot_err, passes), clip.fps, memo)  # fmt: skip
            solve_seconds = time.perf_counter() - solve_started
            solve_cpu_seconds = time.process_time() - solve_cpu_started
        with phase("post-solve"):
            contacts = rig.config.retarget.contacts
            rotations, translations = self._post_solve(goals, clip, rotations, translations)
            rotations = quat_continuous(rotations, axis=0)
            qpos = None
            if rig.robot is not None:  # a robot keeps all of its collision geoms above the floor instead
                from retarget.robot_motion import robot_trajectory

                floor = rig.robot_floor if contacts else None
                qpos, translations, rotations = robot_trajectory(rig.target_rest, translations, rotations, clip.fps,
                                                                 rig.config.robot, rig.config.path, floor)  # fmt: skip
            out = Animation(rig.target_rest, translations, rotations, clip.time_codes, clip.time_codes_per_second)
            violation = self.solver.violation_deg(rotations)
            seconds = time.perf_counter() - started
            out_pos, out_rot = out.world_pose()  # (F, J, 3), (F, J, 4): chunked on a long clip
            tj = effs.target_joints
            reached = out_pos[:, tj] + quat_rotate(out_rot[:, tj], effs.offsets)
            del out_rot
        with phase("report"):
            if rig.robot is not None and not rig.robot.ball_joints():  # hinges: their own measure (limit_moves)
                copied = np.zeros(goals.initial_rotations.shape[:-1])
            else:
                copied = self.solver.violation_deg(goals.initial_rotations)
            outcome = SolveOutcome(pos_err, rot_err, passes, violation, copied, seconds, solve_seconds,
                                   solve_cpu_seconds, warm_up_seconds, resolved, qpos, touched, memo)  # fmt: skip
            report = build_report(rig, clip, out, out_pos, goals, outcome)
        return Result(out, report, goals, clip, rig.alignment, pos_err, rot_err, passes, violation, reached,
                      goals.ground, effs.names, qpos=qpos)  # fmt: skip

    def _start_pose(self, goals: Goals) -> tuple[np.ndarray, np.ndarray]:
        """The first frame's starting pose ``((J, 4), (J, 3))``: the rotations copied from the source, the root
        placed so the root effector's joint is on its goal (when the root translates)."""
        tgt, effs = self.rig.target, self.rig.effectors
        start_rot, start_trans = goals.initial_rotations[0], tgt.rest_translations.copy()
        if self.settings.translate_root:
            root = int(np.flatnonzero(tgt.parents < 0)[0])
            start_trans[root] = root_start(tgt, int(effs.target_joints[effs.root]), goals.root_positions[0], start_rot)
        return start_rot, start_trans

    def _in_pieces(self, clip: Animation) -> bool:
        """Whether ``clip`` is retargeted :data:`PIECE_FRAMES` frames at a time (:meth:`_run_in_pieces`): a human
        target's clip longer than :data:`LONG_FRAMES` whose frames are evenly spaced (every part then has the
        clip's frame rate; within rounding: a clip resampled from a fractional start, ``--frames 7: --fps 50``,
        has steps of 1 that differ in their last bits)."""
        if self.rig.robot is not None or clip.num_frames <= LONG_FRAMES:
            return False
        steps = np.diff(clip.time_codes)
        return bool(np.allclose(steps, steps[0], rtol=1e-9, atol=0.0))

    def _run_in_pieces(self, clip: Animation, progress: ProgressCallback | None, recording: bool = True) -> Result:
        """:meth:`run` on a long clip in bounded memory: goals, solve, jumps, post-solve steps, world poses and
        the report's inputs piece by piece (:data:`PIECE_FRAMES` frames, a multiple of ``CHUNK_FRAMES``), with the
        same results as the whole-clip path.

        What crosses the pieces: the solve's warm start (the last frame as solved), the frame before a piece for
        the jumps (as solved and as mended), the output's quaternion signs (made continuous from the last frame
        written), and the source contacts and ground, found on the whole clip first
        (:func:`retarget.goals.source_contacts_of`, only the feet's tracks kept). Each piece's goals are built on
        the piece widened by ``margin`` frames (the hips' drop and the goal filter reach that far) and on to the
        ends of any contact that reaches into it (a planted foot is held at its median over the whole contact);
        its post-solve steps run on the piece widened by ``halo`` solved frames (their Gaussian blends and running
        extrema), one piece behind the solve. Kept over the whole clip: the source clip (a long BVH as its file's
        motion table, :class:`retarget.io.bvh.MotionTable`: each piece's poses decoded from it), the output, the
        per-frame errors and violations (float32: each rounded to 6e-8 of itself, a 10 mm error to 1 nm, after the
        float64 solve) and, when ``recording``, the goals and reached points the recording draws (float32); without
        ``recording`` the Result's ``reached_positions`` and goal positions, rotations and root positions are
        read-only NaN of their shapes that take no memory, and its ``source`` is ``None``."""
        rig, effs, tgt = self.rig, self.rig.effectors, self.rig.target
        started = time.perf_counter()
        f, fps, j, e = clip.num_frames, clip.fps, tgt.num_joints, len(effs)
        halo = int(np.ceil(HALO_SECONDS * fps)) + 2
        margin = int(np.ceil((GOAL_MARGIN_SECONDS + 3.0 * rig.config.retarget.smoothing) * fps)) + 2
        blend = max(1, int(round(BLEND_SECONDS * fps)))
        piece = max(PIECE_FRAMES, 2 * halo)
        piece = -(-piece // CHUNK_FRAMES) * CHUNK_FRAMES
        with phase("goals"):
            contacts = source_contacts_of(rig, clip, piece)

        def window(lo: int, hi: int) -> Goals:  # the goals of frames lo:hi, exactly as on the whole clip
            a, b = _covering_contacts(contacts[0], max(0, lo - margin), min(f, hi + margin), blend)
            part = build_goals(rig, clip.at(slice(a, b)), (contacts[0][a:b], *contacts[1:]))
            return _goal_frames(part, slice(lo - a, hi - a))

        # float64 solved poses of this piece (``now``) and the one before (``before``, post-solved a piece behind)
        # and the last ``halo`` frames of the one before that (``tail``); the output is float32, as USD stores it
        out_rot, out_trans = np.empty((f, j, 4), np.float32), np.empty((f, j, 3), np.float32)
        now = before = tail = (np.empty((0, j, 4)), np.empty((0, j, 3)))
        pos_err, rot_err, passes = np.empty((f, e), np.float32), np.empty((f, e), np.float32), np.empty(f, np.int64)
        violation, copied = np.empty((f, j), np.float32), np.empty((f, j), np.float32)
        tracks = Tracks(rig, f)
        shapes = {"reached": (f, e, 3), "positions": (f, e, 3), "rotations": (f, e, 4), "root_positions": (f, 3)}
        if recording:
            kept = {name: np.empty(shape, np.float32) for name, shape in shapes.items()}
        else:  # nothing to draw: read-only NaN that takes no memory
            kept = {name: np.broadcast_to(np.float32(np.nan), shape) for name, shape in shapes.items()}
        reached = kept.pop("reached")
        initial = last = None
        solve_seconds = solve_cpu_seconds = warm_up_seconds = 0.0
        resolved, start, behind = 0, None, None
        if progress is not None:
            progress(0, f)
        for s in [*range(0, f, piece), f]:
            if s < f:
                stop = min(f, s + piece)
                lo, hi = max(0, s - halo), min(f, stop + halo)
                with phase("goals"):
                    goals = window(lo, hi)
                    mine = _goal_frames(goals, slice(s - lo, stop - lo))
                    pos_skel, rot_skel = skeleton_space(tgt, mine)
                    for name, array in kept.items() if recording else ():
                        array[s:stop] = getattr(mine, name)
                if s == 0:
                    initial = mine.initial_rotations[:1].copy()
                    grounds = (mine.ground, mine.source_ground, mine.floor)  # the same for every piece
                    start = self._start_pose(mine)
                    with phase("compiled-code load"):
                        warm_up_seconds = self._warm_up(pos_skel[0], rot_skel[0], *start)
                with phase("solve"):
                    t0, c0 = time.perf_counter(), time.process_time()
                    unmended = start[0]  # the frame before this piece as solved, before any jump was mended
                    before, now = now, (np.empty((stop - s, j, 4)), np.empty((stop - s, j, 3)))
                    into = (*now, pos_err[s:stop], rot_err[s:stop], passes[s:stop])
                    start = self._solve(pos_skel, rot_skel, start, into, s, progress, f)
                    # with the frame before the piece (mended already, never solved again)
                    first = max(0, s - 1)
                    poses = [np.concatenate([b[len(b) - (s - first) :], x]) for b, x in zip(before, now, strict=True)]
                    pad = (lambda x: x) if s == 0 else (lambda x: np.concatenate([x[:1], x]))
                    resolved += self.resolve_jumps(clip.at(slice(first, stop)), pad(pos_skel), pad(rot_skel), *poses,
                                                   *(a[first:stop] for a in (pos_err, rot_err, passes)),
                                                   before=None if s == 0 else unmended)  # fmt: skip
                    now = tuple(x[s - first :] for x in poses)
                    solve_seconds += time.perf_counter() - t0
                    solve_cpu_seconds += time.process_time() - c0
                with phase("report"):
                    copied[s:stop] = self.solver.violation_deg(mine.initial_rotations)
            if behind is not None:  # the piece before: its halo of solved frames after it is ready now
                (ps, pe, plo, phi), pgoals = behind
                with phase("post-solve"):
                    if s == f:  # no piece after the last
                        before, now = now, tuple(x[:0] for x in now)
                    parts = zip(tail, before, now, strict=True)
                    rot, trans = (np.concatenate([t, b, x[: phi - pe]]) for t, b, x in parts)
                    rot, trans = self._post_solve(pgoals, clip.at(slice(plo, phi)), rot, trans)
                    rot, trans = rot[ps - plo : pe - plo], trans[ps - plo : pe - plo]
                    tail = tuple(b[max(0, len(b) - halo) :] for b in before)  # the next piece's, as solved
                    # signs continue from the last frame written
                    rot = quat_continuous(rot if last is None else np.concatenate([last, rot]))[last is not None :]
                    last = rot[-1:]
                    out_rot[ps:pe], out_trans[ps:pe] = rot, trans
                    violation[ps:pe] = self.solver.violation_deg(rot)
                    pos, w_rot = rig.target_rest.world_pose(trans, rot)
                    if recording:
                        tj = effs.target_joints
                        reached[ps:pe] = pos[:, tj] + quat_rotate(w_rot[:, tj], effs.offsets)
                with phase("report"):
                    tracks.add(clip.at(slice(ps, pe)), rot, pos)
            behind = ((s, stop, lo, hi), goals) if s < f else None
        seconds = time.perf_counter() - started
        contact, source_contact = contacts[0] if rig.config.retarget.contacts else np.zeros((f, e), bool), contacts[0]
        goals = Goals(kept["positions"], kept["rotations"], initial, kept["root_positions"], contact, source_contact,
                      *grounds)  # fmt: skip
        out = Animation(rig.target_rest, out_trans, out_rot, clip.time_codes, clip.time_codes_per_second)
        with phase("report"):
            outcome = SolveOutcome(pos_err, rot_err, passes, violation, copied, seconds, solve_seconds,
                                   solve_cpu_seconds, warm_up_seconds, resolved)  # fmt: skip
            report = build_report(rig, clip, out, tracks, goals, outcome)
        return Result(out, report, goals, clip if recording else None, rig.alignment, pos_err, rot_err, passes,
                      violation, reached, goals.ground, effs.names)  # fmt: skip

    def _solve(self, pos_skel, rot_skel, start, into, at: int, progress, total: int):
        """Solve the goals ``pos_skel`` ``(n, E, 3)``, ``rot_skel`` ``(n, E, 4)`` (skeleton space) in
        ``CHUNK_FRAMES`` calls from the pose ``start`` ``((J, 4), (J, 3))``, each call warm-started from the last,
        the clip's first frame (``at == 0``: these are frames ``at:at + n`` of the clip) with the first frame's
        budget. The rotations, translations, position and orientation errors and passes go into the ``n``-frame
        arrays ``into``; ``progress`` is told ``(at + done, total)``. Returns the last frame's pose as solved (the
        next frame's warm start)."""
        done, n = 0, len(pos_skel)
        while done < n:
            stop = min(n, done + CHUNK_FRAMES)
            solver = self.solver if at + done == 0 else self._warm_solver
            res = solver.solve_sequence(pos_skel[done:stop], rot_skel[done:stop], *start)
            parts = res.rotations, res.translations, res.position_error, res.orientation_error, res.passes
            for array, part in zip(into, parts, strict=True):
                array[done:stop] = part
            start = res.rotations[-1], res.translations[-1]
            done = stop
            if progress is not None:
                progress(at + done, total)
        return start

    def _post_solve(self, goals: Goals, clip: Animation, rotations, translations):
        """The post-solve steps of a human target (:mod:`retarget.post_solve`, the twist joints) on the solved local
        ``rotations`` ``(F, J, 4)`` and ``translations`` ``(F, J, 3)`` (skeleton space, metres) of ``clip``'s
        frames; returns the new ``(rotations, translations)`` (quaternion signs not yet made continuous)."""
        rig = self.rig
        if rig.config.retarget.contacts and rig.robot is None:  # a robot model's floor: retarget.robot_motion
            rotations, translations = reach_feet(rig, goals, rotations, translations, clip.fps,
                                                 self.solver.violation_deg)  # fmt: skip
            # the legs' exact reach is bent within the limits; rounding can still leave a hair outside them
            rotations = self.solver.rectify(rotations)
            translations = keep_feet_above_ground(rig, rotations, translations, goals.floor)
        rotations = copy_passive(rig, self.passive, clip, rotations)
        translations, rotations = ground_root_motion(rig, translations, rotations, clip, goals)
        return spread_twist(rig.target, rotations, self.twist_joints), translations

    def _warm_up(self, goal_positions, goal_rotations, rotations, translations) -> float:
        """Run every compiled kernel once on one frame, so that numba's compilation (tens of seconds the first
        time, a cache load after) is not counted as solving time. Returns the seconds it took."""
        from retarget.solver.precompile import shared_first_compile

        started = time.perf_counter()
        with shared_first_compile(self.solver):  # a first compile on two cores
            self.solver.solve_sequence(goal_positions[None], goal_rotations[None], rotations, translations)
            self.solver.solve(rotations, translations, goal_positions, goal_rotations, iterations=1)
        return time.perf_counter() - started

    def resolve_jumps(
        self, clip, pos_skel, rot_skel, rotations, translations, pos_err, rot_err, passes, before=None
    ) -> int:  # fmt: skip
        """Solve again, from the previous frame's pose with the first frame's budget, every frame where a joint
        turned more than ``JUMP_DEGREES`` beyond the source's own largest turn on that frame; keep the new
        solution when it turns less. Arrays are updated in place; returns how many frames were replaced.
        ``before``: the first frame's rotations ``(J, 4)`` as solved when ``rotations[0]`` holds them mended (a
        piece of a long clip, whose first frame is the last of the piece before): which frames jumped is judged
        on the solve's own output, as on the whole clip."""
        if clip.num_frames < 2:
            return 0
        src_step = np.degrees(quat_angle_between(clip.rotations[1:], clip.rotations[:-1]).max(axis=1))
        earlier = rotations[:-1] if before is None else np.concatenate([before[None], rotations[1:-1]])
        steps = np.degrees(quat_angle_between(rotations[1:], earlier).max(axis=1))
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


def _goal_frames(goals: Goals, frames: slice) -> Goals:
    """The goals of ``frames`` (a slice of their frames)."""
    pick = [v[frames] if isinstance(v, np.ndarray) else v for v in (getattr(goals, k.name) for k in fields(Goals))]
    return Goals(*pick)


def _covering_contacts(contact: np.ndarray, lo: int, hi: int, blend: int) -> tuple[int, int]:
    """Frames ``lo:hi`` widened to hold every contact (``contact`` ``(F, E)`` bool, the whole clip's) that reaches
    within ``blend`` frames of them, whole: a planted foot's goal is the median over its contact, blended in and
    out over ``blend`` frames (:func:`retarget.contacts.held_track`)."""
    f = len(contact)
    a, b = lo, hi
    for c in np.flatnonzero(contact[max(0, lo - blend) : lo].any(axis=0)):
        first = max(0, lo - blend) + int(np.argmax(contact[max(0, lo - blend) : lo, c]))
        free = np.flatnonzero(~contact[:first, c])
        a = min(a, int(free[-1]) + 1 if len(free) else 0)
    for c in np.flatnonzero(contact[hi : hi + blend].any(axis=0)):
        last = hi + int(np.flatnonzero(contact[hi : hi + blend, c])[-1])
        free = np.flatnonzero(~contact[last:, c])
        b = max(b, last + int(free[0]) if len(free) else f)
    return a, b


def joint_constraints(target: Skeleton, config: Config, labels=None) -> tuple[np.ndarray, np.ndarray]:
    """The solver's ``(kinds, params)`` for the target (in its reference pose, with its ``labels``): the
    preset's limits, overridden by ``[constraints.*]`` (constraints of the resolved config, keyed by joint path)."""
    from retarget.constraints import Constraint, pack_constraints

    limits: dict[int, Constraint] = {}
    if config.preset == "humanoid":
        from retarget.constraints.presets import humanoid_preset

        limits.update(humanoid_preset(target, labels))
    robot = getattr(target, "robot", None)
    if robot is not None:  # a robot's own joint ranges (retarget.io.mjcf); [constraints.*] tables still win
        limits.update(robot.limits)
    limits.update({target.index(joint): c for joint, c in config.constraints.items()})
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
    cache: Reuse | None = None,
    recording: bool = True,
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
        cache: keep the config, the target and the :class:`Retargeter` between calls (:class:`Reuse`).
        recording: keep what only a rerun recording draws (:meth:`Retargeter.run`; ``False``: a long clip's
            reached points, goals and source are not kept).

    Returns:
        A :class:`Result` with the target animation, its report and the target's meshes.
    """
    cache = cache or Reuse()
    with phase("read"):
        config = cache.config(config)
        clip = _load_source(source, source_skeleton or (config.source.skeleton if config else None), meters_per_unit)
        tgt, meshes = cache.target(target, target_skeleton or (config.target.skeleton if config else None))
    with phase("map and setup"):
        retargeter = cache.retargeter(clip, tgt, config, reference_frame, allow_partial, source, target)
    # the reference frame counts in the whole clip; then the frames asked for, resampled and retimed
    if frames is not None:
        try:
            clip, frames = clip.frames(*frames), None
        except InputError as exc:
            raise exc.in_file(source) if isinstance(source, str | Path) else exc from None
    if fps is not None:
        try:
            clip = clip.resample(fps)
        except InputError as exc:
            raise exc.in_file(source) if isinstance(source, str | Path) else exc from None
    if start_at_zero:
        clip = clip.starting_at(0.0)
    result = retargeter.run(clip, frames, progress, recording)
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
            mapping = auto_map(src_ref.skeleton, tgt_ref.skeleton, labels, clip)
        problem = mapping.problem()
        if problem is not None and (not allow_partial or not mapping.target_humanoid or not mapping.matches):
            # the file that lacks the part: the target when the source has it
            lacks = not mapping.target_humanoid or any(REQUIRED[m] in mapping.source_only for m in mapping.missing)
            where = target_name if lacks else source_name
            hint = "" if not mapping.target_humanoid else "; or pass --allow-partial"
            raise MappingError(f"{where if isinstance(where, str | Path) else 'input'}: {problem}{hint}")
        config = mapping_config(mapping, target) if robot else default_config(mapping, clip.skeleton, target)
        # a source whose legs end at the ankle gets virtual toes where the target has toes
        # (retarget.virtual_toes), then is mapped again with them
        toes = () if robot else automatic_toes(clip.skeleton, target, config, src_ref, tgt_ref, labels)
        if toes:
            found = make_retargeter(with_toes(clip, toes), target, None, reference_frame, allow_partial,
                                    source_name, target_name)  # fmt: skip
            found.virtual_toes = toes
            return found
    elif config.source.virtual_toes and not is_robot_skeleton(target):
        # the same toes from a config's `[source] virtual_toes` (what `retarget map` writes for such a source),
        # found with the effectors on the source's own joints; the config's effectors may then name them
        labels = label_skeleton(src_ref.skeleton), label_skeleton(tgt_ref.skeleton)
        own = replace(config, effectors=tuple(e for e in config.effectors if clip.skeleton.has_joint(e.source)))
        toes = automatic_toes(clip.skeleton, target, own, src_ref, tgt_ref, labels)
        if toes:
            clip = with_toes(clip, toes)
            src_ref, tgt_ref = references(clip, target, config, reference_frame)
            found = Retargeter(clip.skeleton, target, config, src_ref, tgt_ref)
            found.virtual_toes = toes
            return found
    return Retargeter(clip.skeleton, target, config, src_ref, tgt_ref)


def references(clip: Animation, target: Skeleton, config: Config | None, frame: int | None = None):
    """``(source, target)`` :class:`retarget.humanoid.Reference` poses: ``frame`` or the config's
    ``[source] reference`` for the source (searched in ``clip``), the config's ``[target] reference`` for the
    target (rest only)."""
    from retarget.errors import ConfigError

    src_choice = frame if frame is not None else (config.source.reference if config else "auto")
    tgt_choice = target_choice(target, config)
    try:
        source = reference_pose(clip.skeleton, clip, src_choice)
    except ConfigError as exc:  # named where the frame was given: the command line or the config file
        where = ("--reference-frame", "") if frame is not None else ("source.reference", config.path if config else "")
        raise ConfigError(exc.path or where[1] or None, where[0], exc.reason) from None
    return source, reference_pose(target, None, tgt_choice)


class Reuse:
    """What consecutive retargets onto one target may share (a batch worker's): each config file read once,
    each target file loaded once, and one :class:`Retargeter` per source skeleton (its joints and rest), target,
    config, reference frame and ``allow_partial`` (the first clip of a skeleton picks its reference pose). A new
    one shares nothing."""

    def __init__(self, keep: bool = False) -> None:
        """``keep``: remember (default: a one-off that loads and builds each time)."""
        self.keep = keep
        self._configs: dict = {}
        self._targets: dict = {}
        self._retargeters: dict = {}

    def config(self, config: Config | str | Path | None) -> Config | None:
        """A :class:`Config` as given, or read from its TOML path."""
        if not isinstance(config, str | Path):
            return config
        from retarget.config import load_config

        key = str(config)
        found = self._configs.get(key) or load_config(config)
        if self.keep:
            self._configs[key] = found
        return found

    def target(self, target: str | Path | Skeleton, skeleton: str | None) -> tuple[Skeleton, tuple]:
        """``(skeleton, meshes)`` of a target file (see :func:`_load_target`), or a :class:`Skeleton` as given."""
        key = (str(target), skeleton) if isinstance(target, str | Path) else None
        found = self._targets.get(key) if key else None
        if found is None:
            found = _load_target(target, skeleton)
            if self.keep and key:
                self._targets[key] = found
        return found

    def retargeter(
        self, clip: Animation, target: Skeleton, config: Config | None, reference_frame: int | None,
        allow_partial: bool, source_name: object, target_name: object,
    ) -> Retargeter:  # fmt: skip
        """The :class:`Retargeter` :func:`make_retargeter` makes for ``clip``'s skeleton, reused when kept."""
        skel = clip.skeleton
        key = (skel.joint_paths, skel.rest_translations.tobytes(), skel.rest_rotations.tobytes(), id(target),
               id(config), reference_frame, allow_partial)  # fmt: skip
        kept = self._retargeters.get(key)
        if kept is not None and kept[0] is target and kept[1] is config:  # the very objects, not a reused id
            return kept[2]
        found = make_retargeter(clip, target, config, reference_frame, allow_partial, source_name, target_name)
        if self.keep:
            self._retargeters[key] = (target, config, found)
        return found


def retarget_file(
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
    and, when given, a rerun recording ``rrd`` and the JSON ``report`` (:meth:`retarget.report.Report.to_json`).
    ``retarget run``, ``retarget demo`` and every clip of ``retarget batch`` (with a kept :class:`Reuse` as
    ``cache``) come here; ``kwargs`` are :func:`retarget`'s.

    The outputs are one :class:`retarget.outputs.OutputSet` (``outputs``, to share one with other work; by
    default a new one): all are checked before any work (an existing one is refused unless ``force``), and
    they appear together or not at all; no output is ever an input.
    """
    from retarget.io import composed_files, formats, save
    from retarget.io.usd import check_layer
    from retarget.outputs import OutputSet, write_json_atomic

    inputs = (source, target) + ((config,) if isinstance(config, str | Path) else ())
    with phase("read"):
        inputs += composed_files(source, target)
    own = outputs is None
    outs = OutputSet(inputs, force=force) if own else outputs
    outs.inputs = tuple(dict.fromkeys((*outs.inputs, *map(Path, inputs))))
    robot = isinstance(target, str | Path) and formats.is_a(target, robot=True)
    try:
        kinds = formats.extensions(writes=True, robot=robot)
        for path, extensions in ((out, kinds), (rrd, (".rrd",)), (report, ())):
            if own or path is None or Path(path) not in outs.paths:  # a shared set may hold them already
                outs.add(path, extensions)
        check_layer(Path(out), layer)
        result = retarget(source, target, config, recording=rrd is not None, **kwargs)
        with phase("write"):
            save(result, out, target=target, layer=layer, inputs=inputs, outputs=outs)
        if report is not None:
            with phase("report"):
                write_json_atomic(outs.staged(report), result.report.to_json())
        if rrd is not None:
            with phase("rrd"):
                from retarget.viz.record import record_result

                record_result(result, outs.staged(rrd), target_meshes=result.target_meshes, show_axes=show_axes)
    except BaseException:
        if own:
            outs.abort()
        raise
    if own:
        outs.commit()
    return result


retarget_files = retarget_file
"""The former name of :func:`retarget_file`."""


def _load_source(source, skeleton: str | None, meters_per_unit: float | None = None) -> Animation:
    if isinstance(source, Animation):
        return source
    from retarget.io import load

    asset = load(source, skeleton, meters_per_unit=meters_per_unit)
    if asset.animation is None:
        raise InputError(source, f"skeleton {asset.skeleton.prim_path} has no animation to retarget")
    return asset.animation


def _load_target(target, skeleton: str | None) -> tuple[Skeleton, tuple]:
    if isinstance(target, Skeleton):
        return target, ()
    from retarget.io import formats, load

    if formats.is_a(target, reads=True, target=False):
        kinds = " or ".join(dict.fromkeys(f.label for f in formats.FORMATS if f.target))
        raise InputError(target, f"a target must be a {kinds} file (convert it first with `retarget convert`)")
    asset = load(target, skeleton)
    return asset.skeleton, asset.meshes
