"""Foot contacts and the ground (retargeting step 6), and the optional goal filter.

**Which effectors are feet.** Those whose source joint sits, at rest, in the lowest ``FOOT_BAND`` of the leg
length (ankles, heels, toes): no names needed.

**Contact on the source.** Per foot joint and frame, from its height above its own floor level (the joint's low
percentile height over the clip, so an ankle and a toe each have their own contacts: a heel lift ends the ankle's
while the toe's goes on) and its horizontal speed, both relative to the leg length, with hysteresis: contact
starts below the ``enter`` thresholds and lasts until a value passes the looser ``exit`` ones; contacts and gaps
shorter than ``MIN_FRAMES`` are dropped. ``[retarget] contacts = "speed"`` uses the speeds alone (sources whose
heights are noisy).

**The source's ground** is found from its contacts: each foot joint's height while in contact (a low percentile,
:func:`contact_levels`) less its standing clearance, averaged (:func:`source_ground`), so a rest that does not
stand on the ground, a clip whose floor is not at zero, or legs that end at the ankle all give the right foot
heights.

**On the target.** A foot goal's height is the target joint's standing height above the ground plus the source
joint's height above its own standing height on the source's ground, scaled (:func:`foot_heights`). While in
contact the goal stands still horizontally (where the source's foot is, in the median, over the contact) and at
the standing height, heights within ``FLAT_BAND`` of it flattening smoothly onto it (:func:`held_track`). The
hold is blended in and out over ``BLEND_SECONDS`` so the foot neither pops nor slides. Whatever the contact
state, a foot goal never goes below its standing height above the ground, and the pipeline lifts the root on a
frame where the solved foot still ends below it; it lowers the hips where the legs could not reach the feet
(:meth:`retarget.pipeline.Retargeter._hips_give_way`).
"""

from __future__ import annotations

import numpy as np

from retarget.alignment import FOOT_BAND
from retarget.rotations import quat_continuous, quat_normalize

ENTER_HEIGHT, EXIT_HEIGHT = 0.05, 0.08
"""Height above the joint's floor level, in leg lengths, to enter and to leave a contact."""
ENTER_SPEED, EXIT_SPEED = 0.35, 0.6
"""Horizontal speed, in leg lengths per second, to enter and to leave a contact."""
MIN_FRAMES = 3
SPEED_SMOOTHING = 0.02
"""Seconds: standard deviation of the Gaussian applied to foot tracks before measuring their speed."""
BLEND_SECONDS = 0.12
"""Seconds over which a foot goal blends into and out of a hold."""
FLAT_BAND = 0.03
"""Leg lengths: during a contact, a foot goal this close to its standing height is brought down onto it."""
LEVEL_PERCENTILE = 10
"""A foot joint's contact level is this percentile of its heights while in contact: where it stands, not where
a heel starting to lift takes it before the contact ends."""


def foot_effectors(retargeter) -> list[int]:
    """Indices of the effectors whose source joint is part of a foot (lowest band of the leg at rest)."""
    rest = retargeter.source_standing.rest_positions()
    floor = rest[retargeter.source_body, 1].min()
    leg = retargeter.alignment.source_leg_length
    height = rest[retargeter.source_joints, 1] - floor
    return [k for k, h in enumerate(height) if h < FOOT_BAND * leg]


def _runs(x: np.ndarray) -> np.ndarray:
    """``(N, 2)`` start and stop frames of the runs of True in a 1-D bool array."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], x.astype(np.int8), [0]])))
    return edges.reshape(-1, 2)


def _hysteresis(low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Contact state per frame: a run of ``high`` frames that holds at least one ``low`` frame (``(F, K)``)."""
    state = np.zeros(low.shape, dtype=bool)
    for col in range(low.shape[1]):
        for s, e in _runs(high[:, col]):
            state[s:e, col] = low[s:e, col].any()
    return state


def _drop_short(state: np.ndarray, min_frames: int) -> np.ndarray:
    """Fill gaps shorter than ``min_frames`` between contacts, then drop contacts shorter than that."""
    out = state.copy()
    f = len(out)
    for col in range(out.shape[1]):
        x = out[:, col]
        for s, e in _runs(~x):
            if s > 0 and e < f and e - s < min_frames:
                x[s:e] = True
        for s, e in _runs(x):
            if e - s < min_frames:
                x[s:e] = False
    return out


def detect_contacts(positions: np.ndarray, fps: float, leg_length: float, speed_only: bool = False) -> np.ndarray:
    """Contact state of foot joints.

    Args:
        positions: ``(F, K, 3)`` world positions (Y up) of foot joints.
        fps: frames per second.
        leg_length: metres.
        speed_only: ignore heights (a joint is planted when it moves slowly enough).

    Returns:
        ``(F, K)`` bool.
    """
    f = len(positions)
    if f < 2:
        return np.ones(positions.shape[:2], dtype=bool)
    floor = np.percentile(positions[..., 1], 2, axis=0)
    # capture noise would read as speed: differentiate a lightly smoothed track
    smooth = gaussian_filter(positions, SPEED_SMOOTHING * fps)
    height = (smooth[..., 1] - floor) / leg_length
    step = np.linalg.norm(np.diff(smooth[..., [0, 2]], axis=0), axis=-1) * fps / leg_length
    speed = np.concatenate([step[:1], 0.5 * (step[1:] + step[:-1]), step[-1:]], axis=0)
    if speed_only:
        height = np.zeros_like(height)
    low = (height < ENTER_HEIGHT) & (speed < ENTER_SPEED)
    high = (height < EXIT_HEIGHT) & (speed < EXIT_SPEED)
    return _drop_short(_hysteresis(low, high), MIN_FRAMES)


def source_contacts(retargeter, positions: np.ndarray, fps: float) -> np.ndarray:
    """``(F, E)`` contact state of every effector (False for effectors that are not feet).

    Args:
        positions: ``(F, J_source, 3)`` source joint positions in a Y-up world (any turn about Y).
        fps: frames per second of the clip.
    """
    feet = retargeter.feet
    out = np.zeros((len(positions), len(retargeter.source_joints)), dtype=bool)
    if feet:
        pos = positions[:, retargeter.source_joints[feet]]
        speed_only = retargeter.config.retarget.contacts == "speed"
        out[:, feet] = detect_contacts(pos, fps, retargeter.alignment.source_leg_length, speed_only)
    return out


def contact_levels(heights: np.ndarray, contact: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Each foot joint's ground level on the source: a low percentile (``LEVEL_PERCENTILE``) of its heights while
    in contact, metres ``(K,)``.

    Args:
        heights: ``(F, K)`` heights of the foot joints (Y up).
        contact: ``(F, K)`` their contact state.
        fallback: ``(K,)`` the level of a joint that is never in contact.
    """
    out = np.asarray(fallback, dtype=np.float64).copy()
    for k in range(heights.shape[1]):
        if contact[:, k].any():
            out[k] = float(np.percentile(heights[contact[:, k], k], LEVEL_PERCENTILE))
    return out


def held_track(free: np.ndarray, contact: np.ndarray, blend: int, stand: float, band: float) -> np.ndarray:
    """A foot goal track ``(F, 3)`` held still during contacts.

    Inside a contact the goal stands where the free goal is in the median over the contact, horizontally, and
    its height comes onto ``stand`` (metres): a free height ``level + l``, ``level`` the free goal's median
    height over the contact, becomes ``stand + l^2 / (l + band)`` (one below ``level`` becomes ``stand``), so
    heights within ``band`` of the contact's own level flatten onto the standing height while a real lift (a heel
    rising) is still followed, smoothly. Around each contact the result blends into and out of the free track
    over ``blend`` frames (smoothstep), so neither the foot's position nor its speed jumps.
    """
    f = len(free)
    total = np.zeros(f)  # the sum of every contact's weight on each frame
    held = np.zeros((f, 3))  # the weighted sum of their held positions
    ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(1, blend + 1) / (blend + 1))  # 0 -> 1
    band = max(band, 1e-12)
    for s, e in _runs(contact):
        spot = np.median(free[s:e, [0, 2]], axis=0)
        level = min(float(np.median(free[s:e, 1])), stand + band)  # a contact high above standing is no contact
        before = np.arange(max(0, s - blend), s)
        after = np.arange(e, min(f, e + blend))
        frames = np.concatenate([before, np.arange(s, e), after])
        w = np.concatenate([ramp[len(ramp) - len(before) :], np.ones(e - s), ramp[::-1][: len(after)]])
        keep = (frames >= s) & (frames < e) | ~contact[frames]  # another contact's frames are its own alone
        frames, w = frames[keep], w[keep]
        lift = np.maximum(free[frames, 1] - level, 0.0)
        total[frames] += w
        held[frames, 0] += w * spot[0]
        held[frames, 2] += w * spot[1]
        held[frames, 1] += w * (stand + lift * lift / (lift + band))
    # where two holds' blends overlap (a short gap between contacts) the foot moves from one spot to the next
    # over both blends, not in the frames between them
    inside = total > 0
    held[inside] /= total[inside, None]
    w = np.minimum(total, 1.0)[:, None]
    return np.where(inside[:, None], (1.0 - w) * free + w * held, free)


def foot_heights(retargeter, src_pos: np.ndarray, pos_goal: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """Foot goals whose height is measured from the ground, not from the hips.

    A foot joint's goal height is the target joint's standing height above its ground plus the source joint's
    height above its own standing height over the source's ground (found from its contacts,
    :func:`source_ground`), scaled: when the source foot stands on its ground, the target foot stands on the
    target's, whatever the two skeletons' ankle heights, foot lengths and floors.

    Args:
        src_pos: ``(F, J_source, 3)`` source joint positions, Y-up world.
        pos_goal: ``(F, E, 3)`` effector goals in the target world.
        contact: ``(F, E)`` source contact state (:func:`source_contacts`).
    """
    feet = retargeter.feet
    out = pos_goal.copy()
    if not feet:
        return out
    tgt_rest, src_rest = retargeter.target_standing.rest_positions(), retargeter.source_standing.rest_positions()
    tj, sj = retargeter.target_joints[feet], retargeter.source_joints[feet]
    tgt_clear = tgt_rest[tj, 1] - tgt_rest[retargeter.target_body, 1].min() + retargeter.alignment.target_sole
    src_clear = src_rest[sj, 1] - src_rest[retargeter.source_body, 1].min()
    lift = src_pos[:, sj, 1] - source_ground(retargeter, src_pos, contact) - src_clear
    out[:, feet, 1] = retargeter.ground_height() + tgt_clear + retargeter.alignment.scale * lift
    return out


def source_ground(retargeter, src_pos: np.ndarray, contact: np.ndarray) -> float:
    """The source's ground height, metres: each foot joint's contact level (:func:`contact_levels`) less its
    standing clearance in the source's standing rest, averaged; the clip's floor (:func:`source_floor`) when no
    foot is ever in contact.

    Args:
        src_pos: ``(F, J_source, 3)`` source joint positions, Y-up world.
        contact: ``(F, E)`` source contact state (:func:`source_contacts`).
    """
    floor = source_floor(src_pos[:, retargeter.source_body])
    feet = [k for k in retargeter.feet if contact[:, k].any()]
    # from the ankles when they are mapped (every humanoid target has them): the source's ground must not depend
    # on whether the target has toes to map the source's onto
    ankles = {s for s, _ in retargeter._ankles()}
    feet = [k for k in feet if int(retargeter.source_joints[k]) in ankles] or feet
    if not feet:
        return floor
    rest = retargeter.source_standing.rest_positions()
    sj = retargeter.source_joints[feet]
    clear = rest[sj, 1] - rest[retargeter.source_body, 1].min()
    level = contact_levels(src_pos[:, sj, 1], contact[:, feet], floor + clear)
    return float(np.mean(level - clear))


def source_floor(positions: np.ndarray) -> float:
    """Floor height of a clip: a low percentile of the per-frame lowest joint (``(F, J, 3)``, Y up), metres.

    The lowest joint of a standing frame (a toe, a heel) is the same kind of joint that is lowest in a
    target's rest pose, so heights above this floor compare with heights above the target's ground.
    """
    return float(np.percentile(positions[..., 1].min(axis=1), 2))


def plant_feet(retargeter, contact: np.ndarray, pos_goal: np.ndarray, fps: float) -> np.ndarray:
    """Hold foot goals still during source contacts and keep them above the ground.

    Args:
        retargeter: the :class:`retarget.pipeline.Retargeter` (its skeletons, effectors, alignment).
        contact: ``(F, E)`` source contact state (:func:`source_contacts`).
        pos_goal: ``(F, E, 3)`` effector position goals in the target world.
        fps: frames per second of the clip.

    Returns:
        The new ``(F, E, 3)`` goals.
    """
    feet = retargeter.feet
    out = pos_goal.copy()
    if not feet:
        return out
    ground = retargeter.ground_height()
    rest = retargeter.target_standing.rest_positions()
    baseline = (
        rest[retargeter.target_joints, 1] - rest[retargeter.target_body, 1].min() + retargeter.alignment.target_sole
    )
    blend = max(1, int(round(BLEND_SECONDS * fps)))
    band = FLAT_BAND * retargeter.alignment.target_leg_length
    for k in feet:
        out[:, k] = held_track(out[:, k], contact[:, k], blend, ground + baseline[k], band)
        out[:, k, 1] = np.maximum(out[:, k, 1], ground + baseline[k])
    return out


def gaussian_filter(x: np.ndarray, sigma: float) -> np.ndarray:
    """Zero-phase Gaussian filter along axis 0 (frames), ``sigma`` in frames, ends padded by repetition."""
    if sigma <= 0 or len(x) < 2:
        return x
    radius = int(np.ceil(3 * sigma))
    taps = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    taps /= taps.sum()
    padded = np.concatenate([np.repeat(x[:1], radius, 0), x, np.repeat(x[-1:], radius, 0)], axis=0)
    windows = np.lib.stride_tricks.sliding_window_view(padded, len(taps), axis=0)
    return windows @ taps


def smooth_goals(
    positions: np.ndarray, rotations: np.ndarray, fps: float, sigma_seconds: float, hold: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Zero-phase Gaussian filter of goal trajectories (``(F, E, 3)`` and ``(F, E, 4)``).

    Goals held by a contact (``hold``, ``(F, E)``) are left as they are, so filtering never makes a planted foot
    slide. Quaternions are made continuous in time, filtered component-wise and renormalised (accurate for the
    small angular spread inside one filter window).
    """
    sigma = sigma_seconds * fps
    if sigma <= 0 or len(positions) < 3:
        return positions, rotations
    pos = gaussian_filter(positions, sigma)
    rot = quat_normalize(gaussian_filter(quat_continuous(rotations, axis=0), sigma))
    pos = np.where(hold[..., None], positions, pos)
    return pos, rot
