"""After the solve: the legs reach the foot goals exactly, the feet stay above the ground, joints no effector
drives copy their source's turn, and a ground root bone follows the hips (retargeting step 6, on the solved pose).

Each is a function of the frozen :class:`retarget.rig.Rig` and of local rotations ``(F, J, 4)`` xyzw and
translations ``(F, J, 3)`` in the target's skeleton space (metres); ``violation`` is the solver's measure of
how far rotations lie outside the joint limits (:meth:`retarget.solver.DmikSolver.violation_deg`, ``(F, J, 4)``
-> ``(F, J)`` degrees).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from retarget.animation import Animation
from retarget.contacts import BLEND_SECONDS, gaussian_filter, runs
from retarget.goals import REACH_SMOOTHING, Goals, same_legs, soft_reach, spread_drop
from retarget.rig import Rig
from retarget.rotations import (
    matrix_to_quat,
    quat_between,
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    quat_rotate,
    quat_slerp,
    quat_to_matrix,
    quat_to_rotvec,
    swing_twist,
    yaw_between,
)

TOE_TURN = 20.0
"""Degrees: a held toe's foot turns about the vertical onto its goal's direction in full up to this, less beyond,
none from twice this (:func:`toe_heading`)."""
UNMOVED = 1e-9
"""Largest change of a leg joint's local quaternion components (xyzw) by a reach for which the joint limits are not
asked on that frame: every fraction of such a bend turns no joint by more than about ``4 * UNMOVED`` rad, far inside
the 1e-3 deg of added violation a bend may bring (:func:`_reach`)."""


def reach_feet(rig: Rig, goals: Goals, rotations: np.ndarray, translations: np.ndarray, fps: float, violation):
    """Local ``(rotations, translations)`` (``(F, J, 4)``, ``(F, J, 3)``) with each leg bent, after the solve,
    so its ankle lands exactly on its goal (an analytic two-bone IK: the knee stays in the plane it bends
    in, the foot keeps its solved world orientation; a free ankle's goal through :func:`soft_reach`). Where a
    held ankle's goal is still beyond its leg's reach from where the solve left the hips, the root first comes
    down by what it takes (spread in time, :func:`spread_drop`): the hips give way before the feet. The
    solver's residual on a planted foot (millimetres that change from frame to frame) would otherwise read as
    sliding and floating.

    Left alone: legs whose hip, knee and ankle are not parent and child in turn (through segment bones). A bend
    that would leave the joint limits is taken only as far as it stays inside them. A robot's hip split into
    single-axis joints bends at its pitch joint and the knee, in the leg's plane (:func:`leg_chains`), after its
    roll joint has turned that plane onto a held ankle's goal (:func:`roll_onto`): without the roll the ankle
    keeps the goal's offset from the plane, which creeps as the solve's residual changes (a robot's planted feet
    slid 0.011-0.016 leg/s).

    A held toe (smoothly around its contacts) turns the foot about the new ankle so the toe stands at its goal's
    height, in the horizontal direction of its goal from the ankle rather than the solved foot's
    (:func:`toe_heading`): with the ankle and the toe goal held still the toe stands still (the solved foot's turn
    about the vertical on a planted ankle slid CMU's toes 0.063-0.076 leg/s onto the character, 0.012 / 0.009
    now, the ankles as before). Each toe goal is first turned about the vertical through its ankle's goal by the
    mean over its contact of its direction's difference from the ankle's orientation goal's
    (:func:`retarget.goals.toe_turns`, :func:`toe_goals_turned`): the foot's turn there follows the ankle's
    orientation goal, only the toe goal's changes within the contact are taken out, so a source
    whose toes are virtual (their direction the target's own toe-out) gives the original's output.

    A heel lift turns the foot on its planted toe (:attr:`retarget.goals.Goals.pivot`): once the legs reach their
    goals, the toe stays where it stood on the frame before the lift and the ankle's goal becomes that point less
    the foot's own (the target's, as turned) toe offset, ``ankle = toe - R_foot(t) v`` (:func:`pivot_goals`); the
    legs reach again, the ankle blending back onto its own goal over ``BLEND_SECONDS`` after the toe leaves the
    ground."""
    legs = leg_chains(rig)
    if not legs:
        return rotations, translations
    pose = rig.target.world_pose(translations, rotations)
    goals = toe_goals_turned(rig, goals, pose, legs)
    rotations, translations = _reach(rig, goals, None, rotations, translations, fps, violation, legs, pose)
    if goals.pivot is None or not goals.pivot.any():
        return rotations, translations
    pose = rig.target.world_pose(translations, rotations)  # the legs as reached: one FK for the goals and the reach
    pivoted = pivot_goals(rig, goals, pose, fps, legs)
    return _reach(rig, *pivoted, rotations, translations, fps, violation, legs, pose)


def pivot_goals(rig: Rig, goals: Goals, pose: tuple[np.ndarray, np.ndarray], fps: float, legs):
    """The goals with each foot turning on its planted toe (``goals.pivot``, which has pivot frames), from the
    legs' pose as reached (``pose``: the target's world positions ``(F, J, 3)``, metres, and rotations ``(F, J, 4)``
    xyzw), with the ``(F, E)`` bool frames of the ankle goals it moved; ``legs`` as :func:`leg_chains`.

    On each run of pivot frames the toe's goal is where the toe point stands on the frame next to it with the
    ankle down: the frame before a heel lift, the frame after a landing on the toe, from the one to the other
    across a heel up within the contact; a toe-only contact's own held goal. The ankle's goal is its reached place
    moved by what keeps the toe there (the foot turned as solved); on a side of the run where the foot is in the
    air the move fades in or out over ``BLEND_SECONDS`` (smoothstep), and so does the toe's goal between the
    anchor and its own held one (the foot turns towards it: a jump would swing the foot). Those ankle goals are
    reached through the soft reach limit and never by lowering the hips: where the leg cannot reach (a jump's
    push-off) the toe gives way, not the body (lowering the hips for it moved the whole body by what the toes'
    contacts decide: a source without toe joints, whose virtual toes leave the ground a frame earlier there, came
    out 1.25 mm from the original's output on the robot, against 0.17)."""
    effs = rig.effectors
    pos, w_rot = pose
    positions, free = goals.positions.copy(), np.zeros(goals.contact.shape, dtype=bool)
    f = len(positions)
    blend = max(1, int(round(BLEND_SECONDS * fps)))
    fade = 0.5 + 0.5 * np.cos(np.pi * np.arange(1, blend + 1) / (blend + 1))  # 1 -> 0
    for _, _, ankle, k, toe, *_ in legs:
        if toe < 0 or not goals.pivot[:, toe].any():
            continue
        t_joint = int(effs.target_joints[toe])
        toe_at = pos[:, t_joint] + quat_rotate(w_rot[:, t_joint], effs.offsets[toe])
        ankle_at = pos[:, ankle] + quat_rotate(w_rot[:, ankle], effs.offsets[k])
        shift = np.zeros((f, 3))
        held = goals.contact[:, toe]
        for s, e in runs(goals.pivot[:, toe]):
            # the toe in contact with its ankle down just before the run (a heel lift) / just after (a landing)
            heel_lift, landing = s > 0 and held[s - 1], e < f and held[e]
            # where the toe stands with the ankle down: as the heel lifts, or where the heel comes down (from one
            # to the other when the heel is up within the contact); a toe-only contact's own held goal
            if heel_lift and landing:
                along = (np.arange(s, e) - s + 1)[:, None] / (e - s + 1)
                anchor = (1 - along) * toe_at[s - 1] + along * toe_at[e]
            else:
                anchor = toe_at[s - 1] if heel_lift else toe_at[e] if landing else goals.positions[s, toe]
                anchor = np.broadcast_to(anchor, (e - s, 3))
            shift[s:e] = anchor - toe_at[s:e]
            positions[s:e, toe] = anchor
            # in the air on the other side: the move fades in before the run, out after it
            before = np.arange(max(0, s - blend), s) if not heel_lift else np.arange(0)
            after = np.arange(e, min(f, e + blend)) if not landing else np.arange(0)
            shift[before] = shift[s] * fade[::-1][blend - len(before) :, None]
            shift[after] = shift[e - 1] * fade[: len(after), None]
            # and the toe's goal leaves the anchor as smoothly for its own: the held toe's direction follows it
            # (:func:`toe_heading`), a jump back onto the contact's own held spot would swing the foot
            positions[before, toe] += (anchor[0] - goals.positions[s, toe]) * fade[::-1][blend - len(before) :, None]
            positions[after, toe] += (anchor[-1] - goals.positions[e - 1, toe]) * fade[: len(after), None]
        moved = np.any(shift != 0, axis=1)
        positions[moved, k] = ankle_at[moved] + shift[moved]
        free[moved, k] = True
    return replace(goals, positions=positions), free


def toe_goals_turned(rig: Rig, goals: Goals, pose: tuple[np.ndarray, np.ndarray], legs) -> Goals:
    """The goals with each leg's toe goal ``(F, 3)`` turned about the vertical (Y up) through its ankle joint's goal
    by :attr:`retarget.goals.Goals.toe_turn` (radians, :func:`retarget.goals.toe_turns`; unchanged where that is
    ``None``); ``pose``: the solved world positions ``(F, J, 3)``, metres, and rotations ``(F, J, 4)`` xyzw, whose
    ankle rotation places the ankle joint's goal under its effector's (``legs`` as :func:`leg_chains`)."""
    if goals.toe_turn is None:
        return goals
    w_rot = pose[1]
    positions = goals.positions.copy()
    for _, _, ankle, k, toe, *_ in legs:
        if toe < 0 or not goals.toe_turn[:, toe].any():
            continue
        a_goal = goals.positions[:, k] - quat_rotate(w_rot[:, ankle], rig.effectors.offsets[k])
        turn = quat_from_rotvec(goals.toe_turn[:, toe, None] * np.array([0.0, 1.0, 0.0]))
        positions[:, toe] = a_goal + quat_rotate(turn, goals.positions[:, toe] - a_goal)
    return replace(goals, positions=positions)


def toe_heading(v: np.ndarray, to_goal: np.ndarray) -> np.ndarray:
    """``(F, 3)`` unit horizontal directions (Y up) from the ankle for a held toe: the solved foot's (``v``, ankle to
    toe, ``(F, 3)``) turned about the vertical onto the toe goal's (``to_goal``, ankle to toe goal): with the ankle
    and the toe goal held still the toe stands still, whatever the solved foot's turn about the vertical. The turn
    is taken in full up to ``TOE_TURN`` degrees and fades to none at twice that, so a goal the foot has left behind
    (an ankle carried past a toe's held spot as it blends out) never swings the foot round."""
    limit = np.radians(TOE_TURN)
    angle = np.where(np.linalg.norm(to_goal[:, [0, 2]], axis=-1) > 1e-9, yaw_between(v, to_goal), 0.0)
    angle = angle * np.clip((2 * limit - np.abs(angle)) / limit, 0.0, 1.0)
    flat = v * [1.0, 0.0, 1.0]
    flat = flat / np.maximum(np.linalg.norm(flat, axis=-1, keepdims=True), 1e-12)
    return quat_rotate(quat_from_rotvec(angle[:, None] * np.array([0.0, 1.0, 0.0])), flat)


def _reach(rig: Rig, goals: Goals, free, rotations, translations, fps: float, violation, legs, pose=None):
    """:func:`reach_feet`'s legs reaching ``goals`` once (``legs``: :func:`leg_chains`); ``free``: ``(F, E)`` bool
    or ``None``, ankle goals reached through the soft reach limit and never by lowering the hips, held or not;
    ``pose``: the world pose of ``(translations, rotations)`` when the caller has it (as :func:`pivot_goals`)."""
    tgt, offsets = rig.target, rig.effectors.offsets
    pos, w_rot = tgt.world_pose(translations, rotations) if pose is None else pose  # (F, J, 3), (F, J, 4) world
    blend = max(1.0, BLEND_SECONDS * fps)

    def held(e: int) -> np.ndarray:  # (F,) 0..1: how much effector e is held, smoothly
        return gaussian_filter(goals.contact[:, e].astype(np.float64), blend / 2)

    drops = []
    for hip, knee, ankle, k, *_ in legs:
        goal = goals.positions[:, k] - quat_rotate(w_rot[:, ankle], offsets[k])
        reach = (1 - 1e-3) * (np.linalg.norm(pos[:, knee] - pos[:, hip], axis=-1)
                              + np.linalg.norm(pos[:, ankle] - pos[:, knee], axis=-1))  # fmt: skip
        d = goal - pos[:, hip]
        flat = np.linalg.norm(d[:, [0, 2]], axis=-1)
        need = -d[:, 1] - np.sqrt(np.maximum(reach**2 - flat**2, 0.0))
        held_k = goals.contact[:, k] if free is None else goals.contact[:, k] & ~free[:, k]
        drops.append(np.where(held_k, np.maximum(need, 0.0), 0.0))
    drop = spread_drop(np.max(drops, axis=0), fps)
    if np.any(drop > 0):
        up_in_skeleton = np.linalg.inv(tgt.skeleton_to_world[:3, :3]) @ np.array([0.0, 1.0, 0.0])
        translations = translations.copy()
        translations[:, tgt.parents < 0] -= drop[:, None, None] * up_in_skeleton
        pos, w_rot = tgt.world_pose(translations, rotations)
    rest_rot = matrix_to_quat(tgt.rest_transforms()[:, :3, :3])
    out = rotations.copy()
    for hip, knee, ankle, k, toe, planar, roll in legs:
        h, kn, a = pos[:, hip], pos[:, knee], pos[:, ankle]
        w_top, w_thigh, w_shin = w_rot[:, int(tgt.parents[hip])], w_rot[:, hip], w_rot[:, knee]
        goal = goals.positions[:, k] - quat_rotate(w_rot[:, ankle], offsets[k])
        if planar:  # hip pitch and knee turn about one axis: the goal is met in the leg's plane
            normal = np.cross(kn - h, a - kn)
            size = np.linalg.norm(normal, axis=-1)
            good = size > 1e-8
            if not good.any():
                continue
            last = np.maximum.accumulate(np.where(good, np.arange(len(good)), -1))
            normal = (normal / np.maximum(size, 1e-12)[:, None])[np.where(last < 0, int(np.argmax(good)), last)]
            if roll >= 0:  # the hip's roll joint first turns the leg's plane onto a held ankle's goal
                r = pos[:, roll]
                turn = quat_multiply(w_rot[:, int(tgt.parents[roll])], quat_conjugate(rest_rot[int(tgt.parents[roll])]))
                q = roll_onto(r, h, normal, goal, quat_rotate(turn, np.array([0.0, 1.0, 0.0])), held(k))
                h, kn, a = (r + quat_rotate(q, x - r) for x in (h, kn, a))
                normal = quat_rotate(q, normal)
                w_top, w_thigh, w_shin = (quat_multiply(q, w) for w in (w_top, w_thigh, w_shin))
                out[:, roll] = quat_multiply(quat_conjugate(w_rot[:, int(tgt.parents[roll])]), w_top)
            goal = goal - np.sum((goal - h) * normal, axis=-1, keepdims=True) * normal
        l1 = np.linalg.norm(kn - h, axis=-1)
        l2 = np.linalg.norm(a - kn, axis=-1)
        to_goal = goal - h
        dist = np.linalg.norm(to_goal, axis=-1)
        u = to_goal / np.maximum(dist, 1e-12)[:, None]
        # a held ankle is met exactly (the hips came down for it); a free one through the soft reach limit,
        # so a goal running out of reach straightens the knee smoothly
        w = held(k) if free is None else np.where(free[:, k], 0.0, held(k))
        d = w * dist + (1.0 - w) * soft_reach(dist, float(np.median(l1 + l2)))
        d = np.clip(d, np.abs(l1 - l2) + 1e-6, (l1 + l2) * (1 - 1e-4))
        # the knee bends to the same side of the leg's plane as it does (normal thigh x shin): a goal moved past
        # the knee's line (an ankle carried forward as the foot turns on its toe) does not flip it backwards
        plane = np.cross(kn - h, a - kn)
        size = np.linalg.norm(plane, axis=-1, keepdims=True)
        ok = size[:, 0] > 1e-4 * np.median(l1 * l2)
        if not ok.any():
            continue
        # a straight leg has no bend plane of its own: it keeps the last one it had (the first, at the start)
        last = np.maximum.accumulate(np.where(ok, np.arange(len(ok)), -1))
        last = np.where(last < 0, int(np.argmax(ok)), last)
        bend = np.cross(u, (plane / np.maximum(size, 1e-12))[last])
        bend = bend - np.sum(bend * u, axis=-1, keepdims=True) * u
        bend = bend / np.maximum(np.linalg.norm(bend, axis=-1, keepdims=True), 1e-12)
        cos = np.clip((l1**2 + d**2 - l2**2) / np.maximum(2 * l1 * d, 1e-12), -1.0, 1.0)
        new_knee = h + l1[:, None] * (cos[:, None] * u + np.sqrt(1 - cos**2)[:, None] * bend)
        new_ankle = h + d[:, None] * u
        r1 = quat_between(kn - h, new_knee - h)
        r2 = quat_between(quat_rotate(r1, a - kn), new_ankle - new_knee)
        w_hip = quat_multiply(r1, w_thigh)
        w_knee = quat_multiply(r2, quat_multiply(r1, w_shin))
        w_ankle = w_rot[:, ankle]
        if toe >= 0:  # a held toe: the foot turns about the new ankle so the toe stands at its goal's height
            t_joint = int(rig.effectors.target_joints[toe])
            v = pos[:, t_joint] - pos[:, ankle]
            toe_goal = goals.positions[:, toe] - quat_rotate(w_rot[:, t_joint], offsets[toe])
            length = np.linalg.norm(v, axis=-1)
            rise = np.clip((toe_goal - new_ankle)[:, 1], -length, length)
            ahead = toe_heading(v, toe_goal - new_ankle)
            v_goal = ahead * np.sqrt(length**2 - rise**2)[:, None] + rise[:, None] * np.array([0.0, 1.0, 0.0])
            turn = quat_from_rotvec(quat_to_rotvec(quat_between(v, v_goal)) * held(toe)[:, None])
            w_ankle = quat_multiply(turn, w_ankle)
        parent = w_top

        def via(w, top, joint):  # the world turn of joint's parent: top's, then the segment bones' between
            for j in reversed(tgt.chain(int(tgt.parents[joint]), top)[:-1]):
                w = quat_multiply(w, rotations[:, j])
            return w

        local = (quat_multiply(quat_conjugate(parent), w_hip),
                 quat_multiply(quat_conjugate(via(w_hip, hip, knee)), w_knee),
                 quat_multiply(quat_conjugate(via(w_knee, knee, ankle)), w_ankle))  # fmt: skip
        for j, q in zip((hip, knee, ankle), local, strict=True):
            out[:, j] = q
    # a bend that would leave the joint limits is taken only as far as it stays inside them: per frame the
    # largest of a few fractions that adds no violation, then a running minimum and a Gaussian, so it
    # never pops. A frame whose legs the bend leaves within UNMOVED (quaternion components) of where they were fits
    # at every fraction without asking: its trials turn no joint by more than about 4e-9 rad (2e-7 deg), far
    # inside the 1e-3 deg a trial may add (a second reach leaves most frames away from the pivots so)
    bent = sorted({j for hip, knee, ankle, *_, roll in legs for j in (hip, knee, ankle, roll) if j >= 0})
    asked = np.flatnonzero(np.abs(out[:, bent] - rotations[:, bent]).max(axis=(1, 2)) > UNMOVED)
    share = np.ones((len(out), len(legs)))
    if len(asked):
        was, now = rotations[asked], out[asked]
        before = violation(was)
        tried = np.zeros((len(asked), len(legs)))
        trial = was.copy()  # the other joints as they are: violation is per joint, only the legs' are read
        for t in (0.25, 0.5, 0.75, 1.0):
            trial[:, bent] = quat_slerp(was[:, bent], now[:, bent], t)
            after = violation(trial)
            for i, (hip, knee, ankle, *_, roll) in enumerate(legs):
                joints = [hip, knee, ankle] + [roll] * (roll >= 0)
                fits = after[:, joints].max(axis=1) <= before[:, joints].max(axis=1) + 1e-3
                tried[fits & (tried[:, i] == t - 0.25), i] = t
        share[asked] = tried
    width = max(1, int(round(REACH_SMOOTHING * fps)))
    final = rotations.copy()
    for i, (hip, knee, ankle, *_, roll) in enumerate(legs):
        t = share[:, i]
        if len(t) > 1 and np.any(t < 1):
            padded = np.concatenate([np.repeat(t[:1], width), t, np.repeat(t[-1:], width)])
            t = gaussian_filter(np.lib.stride_tricks.sliding_window_view(padded, 2 * width + 1).min(axis=1),
                                width / 2)  # fmt: skip
        joints = [hip, knee, ankle] + [roll] * (roll >= 0)
        final[:, joints] = quat_slerp(rotations[:, joints], out[:, joints], t[:, None])
    out = final
    return out, translations


def roll_onto(pivot, hip, normal, goal, up, weight) -> np.ndarray:
    """``(F, 4)`` world turns (xyzw) about the hip's roll axis through ``pivot`` (the roll joint, ``(F, 3)``) that
    bring the plane a split hip's pitch and knee bend in (through ``hip``, normal ``normal``, ``(F, 3)``, metres,
    Y-up world) onto ``goal`` ``(F, 3)``, taken ``weight`` ``(F,)`` (0..1) of the way. The roll axis is normal to
    the pitch axis and to the yaw axis above it (``up``, ``(F, 3)``: the pelvis' up), as in a yaw-roll-pitch
    hip; no turn where the goal cannot lie in any such plane."""
    f = np.cross(up, normal)
    f = f / np.maximum(np.linalg.norm(f, axis=-1, keepdims=True), 1e-12)
    n = normal - np.sum(normal * f, axis=-1, keepdims=True) * f
    n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    m = np.cross(f, n)
    v = goal - pivot
    vn, vm = np.sum(v * n, axis=-1), np.sum(v * m, axis=-1)
    rho = np.hypot(vn, vm)
    d0 = np.sum((hip - pivot) * n, axis=-1)
    # the goal turned by -psi about f lands in the plane: vn cos(psi) + vm sin(psi) = d0
    beta = np.arctan2(vm, vn)
    c = np.clip(d0 / np.maximum(rho, 1e-12), -1.0, 1.0)
    a1, a2 = ((x + np.pi) % (2 * np.pi) - np.pi for x in (beta + np.arccos(c), beta - np.arccos(c)))
    psi = np.where(np.abs(a1) < np.abs(a2), a1, a2)
    psi = np.where(rho > np.abs(d0), psi, 0.0) * weight
    return quat_from_rotvec(f * psi[:, None])


def leg_chains(rig: Rig) -> list[tuple[int, int, int, int, int, bool, int]]:
    """``(thigh joint, knee, ankle, ankle effector, toe effector, planar, roll)`` of the legs :func:`reach_feet`
    bends: the joint the thigh bone hangs from (the knee's parent), the knee, the ankle (the knee's child; either
    through segment bones the preset holds, Rigify's ``thigh.L.001``), its effector, the effector of a joint below
    the ankle (-1 if none), whether the thigh joint is the pitch axis of a hip split by axis (a robot's), whose
    leg only bends in its own plane, and that hip's roll joint when it is the pitch joint's parent (-1 if not)."""
    roles, out = rig.target_labels.roles, []
    split = rig.target_labels.split
    segments = {j for chain in rig.target_labels.segments.values() for j in chain}  # held by the preset
    parents = rig.target.parents

    def parent(j: int) -> int:  # the parent, through segment bones (Rigify's .001)
        p = int(parents[j])
        while p in segments:
            p = int(parents[p])
        return p

    for side in ("left", "right"):
        knee, ankle = roles.get(f"{side}_shin"), roles.get(f"{side}_foot")
        if knee is None or ankle is None or parent(ankle) != knee or parent(knee) < 0:
            continue
        hip = parent(knee)
        hits = [k for k in rig.effectors.feet if int(rig.effectors.target_joints[k]) == ankle]
        toes = [k for k in rig.effectors.feet if int(rig.effectors.target_joints[k]) in rig.target.descendants[ankle]]
        planar = split.get(hip, ("", ""))[1] == "pitch"
        roll = int(parents[hip]) if planar and split.get(int(parents[hip]), ("", ""))[1] == "roll" else -1
        if roll >= 0 and parents[roll] < 0:
            roll = -1
        if hits and parents[hip] >= 0 and not set(split) & {knee, ankle} and (planar or hip not in split):
            out.append((hip, int(knee), int(ankle), hits[0], toes[0] if toes else -1, planar, roll))
    return out


def keep_feet_above_ground(rig: Rig, rotations: np.ndarray, translations: np.ndarray, floor: float) -> np.ndarray:
    """Lift the root on frames where a foot joint ended below ``floor`` (metres in the target world: the ground,
    or the source's own lowest feet, :attr:`retarget.goals.Goals.floor`; by the solver's residual)."""
    feet = rig.effectors.target_joints[list(rig.effectors.feet)]
    if not len(feet):
        return translations
    tgt = rig.target
    heights = tgt.world_pose(translations, rotations)[0][:, feet, 1]
    depth = np.maximum(floor - heights.min(axis=1), 0.0)  # (F,) metres
    if not np.any(depth > 0):
        return translations
    up_in_skeleton = np.linalg.inv(tgt.skeleton_to_world[:3, :3]) @ np.array([0.0, 1.0, 0.0])
    out = translations.copy()
    out[:, tgt.parents < 0] += depth[:, None, None] * up_in_skeleton
    return out


def copy_passive(rig: Rig, passive: list[tuple[int, int]], clip: Animation, rotations: np.ndarray) -> np.ndarray:
    """Local rotations ``(F, J, 4)`` with every passive joint (``passive``, :func:`retarget.automap.passive_pairs`)
    turned from the aligned reference pose as its source joint turns from the source's (world turns,
    heading-aligned)."""
    if not passive:
        return rotations
    tgt, a = rig.target, rig.alignment
    src_world = clip.world_pose()[1]  # (F, J_source, 4)
    src_ref = matrix_to_quat(rig.source.rest_transforms()[:, :3, :3])
    # from the aligned reference (mapped bones pointing like the source's): an arms-down rest's fingers hang
    ref = matrix_to_quat(tgt.forward_kinematics(tgt.rest_translations, a.reference_rotations)[:, :3, :3])
    out = rotations.copy()
    world = tgt.world_pose(tgt.rest_translations, rotations)[1]
    h = np.broadcast_to(a.heading, src_world.shape[:1] + (4,))
    for t, s in sorted(passive):  # parents first
        p = int(tgt.parents[t])
        turn = quat_multiply(quat_multiply(h, src_world[:, s]), quat_conjugate(quat_multiply(a.heading, src_ref[s])))
        goal = quat_multiply(turn, ref[t])
        out[:, t] = quat_multiply(quat_conjugate(world[:, p]), goal)
        world[:, t] = goal
        for c in sorted(tgt.descendants[t]):  # keep the world rotations below up to date
            world[:, c] = quat_multiply(world[:, int(tgt.parents[c])], out[:, c])
    return out


def ground_root_motion(
    rig: Rig, translations: np.ndarray, rotations: np.ndarray, clip: Animation, goals: Goals
) -> tuple[np.ndarray, np.ndarray]:
    """When the target's root is a ground bone above the hips (Unreal's ``root``), move it on the ground, keeping
    every other joint where it is, and return the new local ``(F, J, 3)`` translations and ``(F, J, 4)``
    rotations (target skeleton space).

    On legs that are the source's own (:func:`retarget.goals.same_legs`) with a ground bone in the source as well
    (``clip``, the source animation), the target's follows it (:func:`source_ground_bone`): the same turn from its
    reference pose, its horizontal motion from its rest place scaled by the alignment's scale, its height above
    the source's ground scaled, above the target's (``goals``: the clip's, :attr:`retarget.goals.Goals.ground`),
    so a clip whose root bone stays still comes back with a still root. Otherwise it goes under the hips with the
    hips' heading, on the ground: the ground bone carries the horizontal motion and the heading, the hips the
    height."""
    g, hips = rig.target_labels.ground_root, rig.target_labels.roles.get("hips")
    tgt = rig.target
    if g is None or hips is None or int(tgt.parents[hips]) != g:
        return translations, rotations
    world = tgt.forward_kinematics(translations, rotations)  # (F, J, 4, 4)
    ref = tgt.rest_transforms()
    new = np.broadcast_to(np.eye(4), world[:, g].shape).copy()
    followed = source_ground_bone(rig, clip, goals) if same_legs(rig) else None
    if followed is not None:
        pos, turn = followed
        new[:, :3, :3] = quat_to_matrix(quat_multiply(turn, matrix_to_quat(ref[g, :3, :3])))
        new[:, :3, 3] = pos
    else:
        up = np.array([0.0, 1.0, 0.0])
        turn = quat_multiply(matrix_to_quat(world[:, hips, :3, :3]), quat_conjugate(matrix_to_quat(ref[hips, :3, :3])))
        _, yaw = swing_twist(turn, up)
        new[:, :3, :3] = quat_to_matrix(quat_multiply(yaw, matrix_to_quat(ref[g, :3, :3])))
        offset = ref[hips, :3, 3] - ref[g, :3, 3]
        offset[1] = 0.0
        new[:, :3, 3] = world[:, hips, :3, 3] - quat_rotate(yaw, offset)
        new[:, 1, 3] = goals.ground
    trans, rots = translations.copy(), rotations.copy()
    local = np.linalg.inv(tgt.skeleton_to_world) @ new
    trans[:, g], rots[:, g] = local[:, :3, 3], matrix_to_quat(local[:, :3, :3])
    inv = np.linalg.inv(new)
    for c in tgt.children[g]:
        child = inv @ world[:, c]
        trans[:, c], rots[:, c] = child[:, :3, 3], matrix_to_quat(child[:, :3, :3])
    return trans, rots


def source_ground_bone(rig: Rig, clip: Animation, goals: Goals) -> tuple[np.ndarray, np.ndarray] | None:
    """Where the target's ground bone goes when it follows the source's (:func:`ground_root_motion`): world
    positions ``(F, 3)`` (metres, Y up) and world turns from the target's reference pose ``(F, 4)`` xyzw, in the
    heading-aligned world; ``None`` when the source has no ground bone at its root. A rest place is the bone's
    rest position, or the world origin horizontally for a reference pose that is not the rest (as the hips'
    goals, :func:`retarget.goals.build_goals`)."""
    s_g = rig.source_labels.ground_root
    if s_g is None or int(rig.source.parents[s_g]) >= 0:
        return None
    a, src = rig.alignment, rig.source
    s2w = src.skeleton_to_world
    pos = quat_rotate(a.heading, clip.translations[:, s_g] @ s2w[:3, :3].T + s2w[:3, 3])
    rot = quat_multiply(a.heading, quat_multiply(matrix_to_quat(s2w[:3, :3]), clip.rotations[:, s_g]))
    rest_rot = quat_multiply(a.heading, matrix_to_quat(src.rest_transforms()[s_g, :3, :3]))
    turn = quat_multiply(rot, quat_conjugate(rest_rot))
    s_rest = quat_rotate(a.heading, rig.source_rest.rest_positions()[s_g])
    t_rest = rig.target.rest_positions()[rig.target_labels.ground_root].copy()
    if rig.source_reference.kind != "rest":
        s_rest[[0, 2]] = 0.0
    if rig.target_reference.kind != "rest":
        t_rest[[0, 2]] = 0.0
    out = t_rest + a.scale * (pos - s_rest)
    out[:, 1] = goals.ground + a.scale * (pos[:, 1] - goals.source_ground)
    return out, turn
