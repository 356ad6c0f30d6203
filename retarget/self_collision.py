"""Keeping a robot out of itself: goals pushed out of self-contacts, and the touched frames solved again.

A human's hands hang by the thighs; a robot's hips are wider and its links thicker, so the same pose puts a
wrist into a hip link. After the solve, MuJoCo's collision detection (:func:`retarget.io.mjcf.self_contacts`)
finds, per frame, contacts between non-adjacent bodies. For each contact between bodies ``a`` and ``b``, every
effector at or below ``a`` (its chain from the root passes through ``a``) but not below ``b`` is pushed along the
contact normal away from ``b`` by the penetration depth plus :data:`CLEARANCE`, and likewise for ``b``; when
one body is an ancestor of the other (a hand against the pelvis), the effectors below the deeper one move. Feet,
the root effector and the legs' effectors are never pushed (the feet are planted, the root carries the motion),
nor is an effector without a position goal.

The pushes ``(F, E, 3)`` are spread in time (a Gaussian of :data:`SPREAD_SECONDS`, never below the push of a
touching frame), so the arm moves out smoothly before the contact and back after it; the frames with a push are
solved again (those whose push grew by more than :data:`MIN_PUSH` and the touching ones), each run of them
warm-started from the frame before it, and the check repeats on those frames up to :data:`ROUNDS` times with
the pushes added up.
"""

from __future__ import annotations

import numpy as np

from retarget.contacts import gaussian_filter

CLEARANCE = 0.005
"""Metres of gap aimed for beyond the contact (on CMU onto G1, 10 mm moved the hands 0.4 mm further from their
goals on average for the same count of touching frames, 0)."""
SPREAD_SECONDS = 0.04
"""Standard deviation of the Gaussian that spreads a push over the neighbouring frames (on CMU onto G1, 0.08
solved 1174 frames again instead of 892 and left the hands 0.1 mm further from their goals, with the same
velocity limits held and no touching frame either way)."""
ROUNDS = 3
MIN_PUSH = 3e-3
"""Metres: frames whose spread push grows by less than this in a round are not solved again, unless they touch
(a touching frame's own push is at least :data:`CLEARANCE`). On CMU onto G1, 3 mm instead of 1 mm solved 200 of
the 764 frames solved again less, with the same touching frames (1), foot figures and velocity limits, and the
hands and feet 0.04 mm nearer their goals; 6 mm without the touching frames' rule left 53 frames touching."""
MAX_PUSH = 0.15
"""Metres: the largest push of one effector goal (added up over the rounds)."""


def pushable_effectors(rig) -> np.ndarray:
    """``(E,)`` bool: the effectors of ``rig`` (a :class:`retarget.rig.Rig`) a self-contact may push (see the
    module docstring)."""
    from retarget.goals import leg_effectors

    effs = rig.effectors
    legs = leg_effectors(rig.target, effs) | set(effs.feet)
    out = effs.position_weights > 0
    out[list(legs)] = False
    out[effs.root] = False
    return out


def contact_pushes(rig, contacts, pushable: np.ndarray) -> np.ndarray:
    """``(F, E, 3)`` goal displacements (skeleton space, metres) that move the touching limbs apart."""
    tgt, robot, joints = rig.target, rig.robot, rig.effectors.target_joints
    # the contacts as rows (frame, its order on the frame, body1, body2, normal, distance)
    count = np.array([len(found) for found in contacts], dtype=np.int64)
    pushes = np.zeros((len(contacts), len(joints), 3))
    if not count.sum():
        return pushes
    flat = [c for found in contacts for c in found]
    frames = np.repeat(np.arange(len(contacts)), count)
    orders = np.arange(len(flat)) - np.repeat(np.cumsum(count) - count, count)
    body1 = np.array([c[0] for c in flat], dtype=np.int64)
    body2 = np.array([c[1] for c in flat], dtype=np.int64)
    normals = np.array([c[2] for c in flat], dtype=np.float64).reshape(-1, 3)
    dists = np.array([c[3] for c in flat], dtype=np.float64)
    # per pair of touching bodies, each effector's side: +1 it moves with the first body, -1 with the second, 0 not
    # at all: every pushable effector at or below one body (its chain from the root passes through it) but not
    # below the other, or below the deeper one when one body is an ancestor of the other
    width = int(max(body1.max(), body2.max())) + 1
    keys, pair_of = np.unique(body1 * width + body2, return_inverse=True)
    body_joint = {int(b): j for j, b in enumerate(robot.body_ids) if b >= 0}
    chains = [set(tgt.chain(int(j))) for j in joints]
    side = np.zeros((len(keys), len(joints)), dtype=np.int8)
    for i, (a, b) in enumerate(zip((keys // width).tolist(), (keys % width).tolist(), strict=True)):
        ja, jb = body_joint.get(a), body_joint.get(b)
        if ja is None or jb is None:
            continue
        for e, chain in enumerate(chains):
            if not pushable[e]:
                continue
            if ja in chain and (jb not in chain or tgt.depth[ja] > tgt.depth[jb]):
                side[i, e] = 1
            elif jb in chain and (ja not in chain or tgt.depth[jb] > tgt.depth[ja]):
                side[i, e] = -1
    moved = side[pair_of.reshape(-1)]  # (C, E)
    row, effectors = np.nonzero(moved)
    if not len(row):
        return pushes
    step = normals[row] * (CLEARANCE - dists[row])[:, None]
    steps = np.where((moved[row, effectors] > 0)[:, None], -step, step)  # body1 moves against the normal
    frames, orders = frames[row], orders[row]
    pushed = np.zeros(pushes.shape[:2], dtype=bool)
    for k in range(int(orders.max()) + 1):  # a frame's contacts in turn; (frame, effector) is unique within one
        at = orders == k
        t, e, step = frames[at], effectors[at], steps[at]
        push = pushes[t, e]
        # the first contact: the whole step; then the deepest contact sets the push along its normal
        along = np.einsum("ij,ij->i", push, step) / np.maximum(np.einsum("ij,ij->i", step, step), 1e-12)
        grown = push + (1.0 - np.maximum(along, 0.0))[:, None] * step
        pushes[t, e] = np.where(~pushed[t, e][:, None], step, np.where((along < 1.0)[:, None], grown, push))
        pushed[t, e] = True
    return pushes


def spread(pushes: np.ndarray, fps: float) -> np.ndarray:
    """Pushes ``(F, E, 3)`` spread over neighbouring frames, never smaller than a frame's own push (the
    effectors that are never pushed stay at zero, unfiltered)."""
    out = pushes.copy()
    pushed = np.any(pushes != 0.0, axis=2)  # (F, E)
    some = np.flatnonzero(pushed.any(axis=0))
    if not len(some):
        return out
    sigma = SPREAD_SECONDS * fps
    reach = int(np.ceil(3 * sigma)) if sigma > 0 and len(pushes) > 1 else 0  # gaussian_filter's radius
    # only frames within the filter's reach of a push change: each run of them filtered from its own inputs (the
    # ends padded as on the whole clip, :func:`retarget.contacts.gaussian_filter`), which is the same
    near = np.convolve(pushed.any(axis=1), np.ones(2 * reach + 1), mode="same") > 0
    for a, b in _runs(np.flatnonzero(near)):
        lo, hi = max(0, a - reach), min(len(pushes), b + reach)
        part = pushes[lo:hi, some]
        smooth = gaussian_filter(part, sigma)[a - lo : b - lo]
        part = part[a - lo : b - lo]
        own = np.linalg.norm(part, axis=-1, keepdims=True)
        out[a:b, some] = np.where(own >= np.linalg.norm(smooth, axis=-1, keepdims=True), part, smooth)
    return out


def avoid_self_collision(
    rig, solvers, pos_skel, rot_skel, rotations, translations, errors, fps: float, memo: dict | None = None
) -> int:
    """Push goals out of self-contacts and solve the touched frames again (see the module docstring).

    ``rig``: the :class:`retarget.rig.Rig` (a robot target); ``solvers``: the
    :class:`retarget.solver.DmikSolver` for a run from the first frame and the one for a warm-started run.
    ``rotations`` ``(F, J, 4)``, ``translations`` ``(F, J, 3)`` and ``errors`` (position error, orientation error,
    passes, each ``(F, ...)``) are updated in place; ``pos_skel``, ``rot_skel`` are the goals in skeleton space.
    ``memo``: :func:`retarget.io.mjcf.self_contacts`'s, for the report's count to reuse. Returns how many frames
    touched before."""
    from retarget.io.mjcf import compile_model, self_contacts

    model = compile_model(rig.robot.path)
    pushable = pushable_effectors(rig)
    if not pushable.any():
        return 0
    total = np.zeros_like(pos_skel)
    check = np.arange(len(pos_skel))  # frames whose pose may touch: all at first, then the ones solved again
    touched_before = 0
    for _ in range(ROUNDS):
        qpos = rig.robot.qpos(rig.target, translations[check], rotations[check])
        contacts = [[] for _ in range(len(pos_skel))]
        for t, found in zip(check, self_contacts(model, qpos, memo), strict=True):
            contacts[t] = found
        touched = sum(bool(c) for c in contacts)
        touched_before = touched_before or touched
        if not touched:
            break
        step = spread(contact_pushes(rig, contacts, pushable), fps)
        total += step
        norm = np.linalg.norm(total, axis=-1, keepdims=True)
        total *= np.minimum(1.0, MAX_PUSH / np.maximum(norm, 1e-12))
        grown = np.linalg.norm(step, axis=-1).max(axis=1)
        touching = np.array([bool(c) for c in contacts])
        check = np.flatnonzero((grown > MIN_PUSH) | (touching & (grown > 0.0)))
        for start, stop in _runs(check):
            solver = solvers[0] if start == 0 else solvers[1]
            r0 = rotations[start - 1] if start else rotations[0]
            t0 = translations[start - 1] if start else translations[0]
            res = solver.solve_sequence(pos_skel[start:stop] + total[start:stop], rot_skel[start:stop], r0, t0)
            rotations[start:stop], translations[start:stop] = res.rotations, res.translations
            for dst, src in zip(errors, (res.position_error, res.orientation_error, res.passes), strict=True):
                dst[start:stop] = src
    return touched_before


def _runs(frames: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` of each run of consecutive frame indices."""
    if not len(frames):
        return []
    breaks = np.flatnonzero(np.diff(frames) > 1)
    starts = np.concatenate([[frames[0]], frames[breaks + 1]])
    stops = np.concatenate([frames[breaks] + 1, [frames[-1] + 1]])
    return list(zip(starts.tolist(), stops.tolist(), strict=True))
