"""Foot contacts and the ground (retargeting step 6), and the optional goal filter.

**Which effectors are feet.** Those whose source joint sits, at rest, in the lowest ``FOOT_BAND`` of the leg
length (ankles, heels, toes): no names needed.

**Contact on the source.** Per foot joint and frame, from its height above its own floor level (the joint's low
percentile height over the clip, so an ankle and a toe each have their own) and its horizontal speed, both
relative to the leg length, with hysteresis: contact starts below the ``enter`` thresholds and lasts until a
value passes the looser ``exit`` ones; contacts and gaps shorter than ``MIN_FRAMES`` are dropped.

**On the target.** A foot goal's height is measured from the ground (:func:`foot_heights`). While in contact,
the goal's horizontal motion loses ``SLIDE_SPEED``: a planted foot that creeps stays where it planted, while a
foot that rolls over its heel or toe still follows the source (:func:`held_track`); its height always follows
the source. The hold is blended in and out over ``BLEND_SECONDS`` so the foot neither pops nor slides.
Whatever the contact state, a foot goal never goes below its rest height above the ground, and the pipeline
lifts the root on a frame where the solved foot still ends below it.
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
SLIDE_SPEED = 0.05
"""Leg lengths per second: horizontal foot motion during a contact slower than this is removed as sliding."""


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


def detect_contacts(positions: np.ndarray, fps: float, leg_length: float) -> np.ndarray:
    """Contact state of foot joints.

    Args:
        positions: ``(F, K, 3)`` world positions (Y up) of foot joints.
        fps: frames per second.
        leg_length: metres.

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
        out[:, feet] = detect_contacts(pos, fps, retargeter.alignment.source_leg_length)
    return out


def held_track(free: np.ndarray, contact: np.ndarray, blend: int, slide: float) -> np.ndarray:
    """A foot goal track ``(F, 3)`` with its horizontal slide removed during contacts.

    Inside a contact the goal moves by the free goal's horizontal step shrunk by ``slide`` (metres per frame):
    creep and capture noise slower than that are removed, a real roll of the foot is still followed. Around
    each contact the result blends into and out of the free track over ``blend`` frames (smoothstep). The
    height is always the free goal's.
    """
    f = len(free)
    out = free.copy()
    weight = np.zeros(f)
    held = free.copy()
    ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(1, blend + 1) / (blend + 1))  # 0 -> 1
    for s, e in _runs(contact):
        step = np.diff(free[s:e, [0, 2]], axis=0)
        size = np.linalg.norm(step, axis=-1, keepdims=True)
        shrunk = step * np.maximum(size - slide, 0.0) / np.maximum(size, 1e-12)
        held[s:e, [0, 2]] = free[s, [0, 2]] + np.concatenate([np.zeros((1, 2)), np.cumsum(shrunk, axis=0)])
        weight[s:e] = 1.0
        before = np.arange(max(0, s - blend), s)
        after = np.arange(e, min(f, e + blend))
        for frames, w, edge in ((before, ramp[len(ramp) - len(before) :], s), (after, ramp[::-1][: len(after)], e - 1)):
            take = w > weight[frames]
            weight[frames[take]] = w[take]
            held[frames[take], 0] = held[edge, 0]
            held[frames[take], 2] = held[edge, 2]
    w = weight[:, None]
    out[:, [0, 2]] = (1.0 - w) * free[:, [0, 2]] + w * held[:, [0, 2]]
    return out


def foot_heights(retargeter, src_pos: np.ndarray, pos_goal: np.ndarray, source_floor: float) -> np.ndarray:
    """Foot goals whose height is measured from the ground, not from the hips.

    A foot joint's goal height is the target joint's rest clearance above its ground plus the source joint's
    height above its own rest clearance (scaled): when the source foot stands on its floor, the target foot stands
    on the target's ground, whatever the two skeletons' ankle heights and foot lengths.
    """
    feet = retargeter.feet
    out = pos_goal.copy()
    if not feet:
        return out
    tgt_rest, src_rest = retargeter.target_standing.rest_positions(), retargeter.source_standing.rest_positions()
    tj, sj = retargeter.target_joints[feet], retargeter.source_joints[feet]
    tgt_clear = tgt_rest[tj, 1] - tgt_rest[retargeter.target_body, 1].min()
    src_clear = src_rest[sj, 1] - src_rest[retargeter.source_body, 1].min()
    lift = src_pos[:, sj, 1] - source_floor - src_clear
    out[:, feet, 1] = retargeter.ground_height() + tgt_clear + retargeter.alignment.scale * lift
    return out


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
    baseline = rest[retargeter.target_joints, 1] - rest[retargeter.target_body, 1].min()
    blend = max(1, int(round(BLEND_SECONDS * fps)))
    slide = SLIDE_SPEED * retargeter.alignment.target_leg_length / fps
    for k in feet:
        out[:, k] = held_track(out[:, k], contact[:, k], blend, slide)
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
