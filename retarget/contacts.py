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
(:func:`retarget.goals.hips_give_way`).

**Pivots.** Heel and toe are separate contacts: the ankle is the held point while it is down (in contact, near its
standing height and slow, :func:`toe_pivots`); where its toe is in contact and it is not (a heel lift, a landing
on the toe) the foot turns on its planted toe, the ankle carried about the held toe with the target's own foot
(:func:`retarget.post_solve.pivot_goals`).
"""

from __future__ import annotations

from dataclasses import dataclass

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
PIVOT_HEIGHT, PIVOT_SPEED = 0.03, 0.25
"""Leg lengths above its standing height, and leg lengths per second: a source ankle in contact higher or faster
than this has lifted its heel, and its foot turns on its planted toe (:func:`toe_pivots`; the quality benchmark's
contact rule)."""


@dataclass(frozen=True, eq=False)
class Feet:
    """The foot effectors as contacts and foot heights use them (built by :meth:`of`).

    Attributes:
        effectors: indices of the foot effectors among all ``num_effectors`` (:func:`foot_effectors`), in order.
        num_effectors: ``E``, all effectors.
        source_joints, target_joints: ``(K,)`` the foot effectors' joints.
        source_heights, target_heights: ``(K,)`` those joints' heights in each skeleton's standing rest, metres.
        source_lowest, target_lowest: each standing rest's lowest body joint's height, metres.
        source_leg, target_leg: leg lengths, metres (:class:`retarget.alignment.Alignment`).
        target_sole: metres the target's ground lies below its standing rest's lowest body joint: 0, except for a
            toeless target, which stands on its sole (:attr:`retarget.alignment.Alignment.target_sole`).
        source_ankle: ``(K,)`` bool, whether the foot joint is a source ankle mapped onto the target's ankle
            (:func:`retarget.rig.ankle_pairs`): the source's ground is found from those when any is in contact.
    """

    effectors: tuple[int, ...]
    num_effectors: int
    source_joints: np.ndarray
    target_joints: np.ndarray
    source_heights: np.ndarray
    target_heights: np.ndarray
    source_lowest: float
    target_lowest: float
    source_leg: float
    target_leg: float
    target_sole: float
    source_ankle: np.ndarray

    @classmethod
    def of(
        cls, source_joints: np.ndarray, target_joints: np.ndarray, feet: tuple[int, ...], source_rest: np.ndarray,
        target_rest: np.ndarray, source_body: np.ndarray, target_body: np.ndarray, source_leg: float,
        target_leg: float, target_sole: float = 0.0, source_ankles=(),
    ) -> Feet:  # fmt: skip
        """From every effector's ``(E,)`` source and target joints, the foot effectors ``feet``, the standing rests'
        joint positions ``(J_source, 3)``, ``(J_target, 3)`` (Y up, metres), their body joints and leg lengths,
        the target's sole (metres) and the source ankles mapped onto the target's (source joint indices)."""
        sj, tj = np.asarray(source_joints)[list(feet)], np.asarray(target_joints)[list(feet)]
        arrays = sj, tj, source_rest[sj, 1], target_rest[tj, 1]
        ankle = np.isin(sj, np.asarray(list(source_ankles), dtype=np.int64))
        for a in (*arrays, ankle):  # a frozen value: its arrays too
            a.setflags(write=False)
        return cls(tuple(int(k) for k in feet), len(source_joints), *arrays,
                   float(source_rest[source_body, 1].min()), float(target_rest[target_body, 1].min()),
                   float(source_leg), float(target_leg), float(target_sole), ankle)  # fmt: skip

    @property
    def source_clearance(self) -> np.ndarray:
        """``(K,)`` each source foot joint's height above its standing rest's lowest body joint, metres."""
        return self.source_heights - self.source_lowest

    @property
    def target_clearance(self) -> np.ndarray:
        """``(K,)`` each target foot joint's height above the ground it stands on in its standing rest (its lowest
        body joint, or below it by :attr:`target_sole`), metres."""
        return self.target_heights - self.target_lowest + self.target_sole


def foot_effectors(rest: np.ndarray, body: np.ndarray, source_joints: np.ndarray, leg: float) -> tuple[int, ...]:
    """Indices of the effectors whose source joint (``source_joints`` ``(E,)``) is part of a foot: lowest band
    (``FOOT_BAND``) of the leg length ``leg`` (metres) above the lowest ``body`` joint, in the source's standing
    rest ``rest`` ``(J_source, 3)`` (Y up, metres)."""
    floor = rest[body, 1].min()
    height = rest[source_joints, 1] - floor
    return tuple(k for k, h in enumerate(height) if h < FOOT_BAND * leg)


def runs(x: np.ndarray) -> np.ndarray:
    """``(N, 2)`` start and stop frames of the runs of True in a 1-D bool array."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], x.astype(np.int8), [0]])))
    return edges.reshape(-1, 2)


def _hysteresis(low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Contact state per frame: a run of ``high`` frames that holds at least one ``low`` frame (``(F, K)``)."""
    state = np.zeros(low.shape, dtype=bool)
    for col in range(low.shape[1]):
        for s, e in runs(high[:, col]):
            state[s:e, col] = low[s:e, col].any()
    return state


def _drop_short(state: np.ndarray, min_frames: int) -> np.ndarray:
    """Fill gaps shorter than ``min_frames`` between contacts, then drop contacts shorter than that."""
    out = state.copy()
    f = len(out)
    for col in range(out.shape[1]):
        x = out[:, col]
        for s, e in runs(~x):
            if s > 0 and e < f and e - s < min_frames:
                x[s:e] = True
        for s, e in runs(x):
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
    speed = horizontal_speed(smooth, fps) / leg_length
    if speed_only:
        height = np.zeros_like(height)
    low = (height < ENTER_HEIGHT) & (speed < ENTER_SPEED)
    high = (height < EXIT_HEIGHT) & (speed < EXIT_SPEED)
    return _drop_short(_hysteresis(low, high), MIN_FRAMES)


def horizontal_speed(positions: np.ndarray, fps: float) -> np.ndarray:
    """``(F, K)`` horizontal speed (units of ``positions`` per second) of points ``(F, K, 3)`` (Y up): central
    differences, one-sided at the ends."""
    if len(positions) < 2:
        return np.zeros(positions.shape[:2])
    step = np.linalg.norm(np.diff(positions[..., [0, 2]], axis=0), axis=-1) * fps
    return np.concatenate([step[:1], 0.5 * (step[1:] + step[:-1]), step[-1:]], axis=0)


def toe_pivots(
    feet: Feet, pairs: list[tuple[int, int]], src_pos: np.ndarray, contact: np.ndarray, source_ground: float,
    fps: float,
) -> np.ndarray:  # fmt: skip
    """``(F, E)`` bool: the toe effectors on the frames where their toe is the foot's planted contact point: in each
    toe contact, the frames its ankle is not down: before it first comes down (a landing on the toe), after it
    was last down (a heel lift), between (the heel up a while), or all of it (a toe-only contact).

    An ankle is down while in contact, less than ``PIVOT_HEIGHT`` of a leg above its standing height on the
    source's ground and slower than ``PIVOT_SPEED`` (leg/s, horizontally, central differences): the quality
    benchmark's rule, whose slide figure is the ankle's speed on those frames. While the ankle is down, and one
    frame more each side, it is the held point; otherwise the foot turns on its toe
    (:func:`retarget.post_solve.reach_feet`). A landing on the toe or a heel up within a contact shorter than
    ``MIN_FRAMES`` is none (the heel and toe coming down together, a wobble).

    Args:
        feet: the foot effectors.
        pairs: ``(ankle effector, toe effector)`` of each foot (:func:`retarget.goals.foot_pairs`).
        src_pos: ``(F, J_source, 3)`` source joint positions, Y-up world, metres.
        contact: ``(F, E)`` source contact state (:func:`source_contacts`).
        source_ground: the source's ground height (:func:`source_ground`), metres.
        fps: frames per second of the clip.
    """
    out = np.zeros(contact.shape, dtype=bool)
    for ankle, toe in pairs:
        i = feet.effectors.index(ankle)
        track = src_pos[:, feet.source_joints[i]]
        lift = (track[:, 1] - source_ground - feet.source_clearance[i]) / feet.source_leg
        speed = np.zeros(len(track))
        if len(track) > 1:
            speed = np.linalg.norm(np.gradient(track[:, [0, 2]], axis=0), axis=-1) * fps / feet.source_leg
        down = contact[:, ankle] & (lift < PIVOT_HEIGHT) & (speed < PIVOT_SPEED)
        for s, e in runs(contact[:, toe]):
            for a, b in runs(~down[s:e]) + s:
                # a frame's margin each side of the ankle's frames down: its speed there (central differences)
                # must not see the foot turning
                lo, hi = a + (a > s), b - (b < e)
                # a heel lift (to the contact's end) whatever its length; a landing on the toe or the heel up
                # within the contact at least MIN_FRAMES (not the heel and toe coming down together)
                if hi - lo >= (1 if b == e else MIN_FRAMES):
                    out[lo:hi, toe] = True
    return out


def source_contacts(feet: Feet, positions: np.ndarray, fps: float, speed_only: bool = False) -> np.ndarray:
    """``(F, E)`` contact state of every effector (False for effectors that are not feet).

    Args:
        feet: the foot effectors.
        positions: ``(F, J_source, 3)`` source joint positions in a Y-up world (any turn about Y).
        fps: frames per second of the clip.
        speed_only: ignore heights (``[retarget] contacts = "speed"``).
    """
    out = np.zeros((len(positions), feet.num_effectors), dtype=bool)
    if feet.effectors:
        pos = positions[:, feet.source_joints]
        out[:, list(feet.effectors)] = detect_contacts(pos, fps, feet.source_leg, speed_only)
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
    for s, e in runs(contact):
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


def foot_heights(
    feet: Feet, src_pos: np.ndarray, pos_goal: np.ndarray, source_ground: float, ground: float, scale: float
) -> np.ndarray:
    """Foot goals whose height is measured from the ground, not from the hips.

    A foot joint's goal height is the target joint's standing height above its ground plus the source joint's
    height above its own standing height over the source's ground (found from its contacts,
    :func:`source_ground`), scaled: when the source foot stands on its ground, the target foot stands on the
    target's, whatever the two skeletons' ankle heights, foot lengths and floors.

    Args:
        feet: the foot effectors.
        src_pos: ``(F, J_source, 3)`` source joint positions, Y-up world.
        pos_goal: ``(F, E, 3)`` effector goals in the target world.
        source_ground: the source's ground height (:func:`source_ground`), metres.
        ground: the target's ground height, metres.
        scale: target size over source size.
    """
    out = pos_goal.copy()
    if not feet.effectors:
        return out
    lift = src_pos[:, feet.source_joints, 1] - source_ground - feet.source_clearance
    out[:, list(feet.effectors), 1] = ground + feet.target_clearance + scale * lift
    return out


def source_ground(feet: Feet, src_pos: np.ndarray, contact: np.ndarray, body: np.ndarray) -> float:
    """The source's ground height, metres: each foot joint's contact level (:func:`contact_levels`) less its
    standing clearance in the source's standing rest, averaged; the clip's floor (:func:`source_floor`, over the
    ``body`` joints) when no foot is ever in contact.

    Args:
        feet: the foot effectors.
        src_pos: ``(F, J_source, 3)`` source joint positions, Y-up world.
        contact: ``(F, E)`` source contact state (:func:`source_contacts`).
        body: the source's body joints (:attr:`retarget.humanoid.Labels.body`).
    """
    floor = source_floor(src_pos[:, body])
    held = [i for i, k in enumerate(feet.effectors) if contact[:, k].any()]
    # from the ankles when they are mapped (every humanoid target has them): the source's ground must not depend
    # on whether the target has toes to map the source's onto
    held = [i for i in held if feet.source_ankle[i]] or held
    if not held:
        return floor
    sj = feet.source_joints[held]
    clear = feet.source_clearance[held]
    level = contact_levels(src_pos[:, sj, 1], contact[:, [feet.effectors[i] for i in held]], floor + clear)
    return float(np.mean(level - clear))


def source_floor(positions: np.ndarray) -> float:
    """Floor height of a clip: a low percentile of the per-frame lowest joint (``(F, J, 3)``, Y up), metres.

    The lowest joint of a standing frame (a toe, a heel) is the same kind of joint that is lowest in a
    target's rest pose, so heights above this floor compare with heights above the target's ground.
    """
    return float(np.percentile(positions[..., 1].min(axis=1), 2))


def plant_feet(
    feet: Feet, contact: np.ndarray, pos_goal: np.ndarray, fps: float, ground: float, still: bool = True
) -> np.ndarray:
    """Hold foot goals during source contacts and keep them above the ground.

    Args:
        feet: the foot effectors.
        contact: ``(F, E)`` source contact state (:func:`source_contacts`).
        pos_goal: ``(F, E, 3)`` effector position goals in the target world.
        fps: frames per second of the clip.
        ground: the target's ground height, metres.
        still: hold each planted foot still at its standing height (:func:`held_track`; ``[retarget] planting =
            "still"``; the default); otherwise (``"source"``) the goal keeps the source's own path, which the
            post-solve reaches exactly (:func:`retarget.post_solve.reach_feet`): the retarget adds no slide and
            removes none, and the goal goes as low as the source's own foot does.

    Returns:
        The new ``(F, E, 3)`` goals; held still, never below a foot's standing height above ``ground``.
    """
    out = pos_goal.copy()
    blend = max(1, int(round(BLEND_SECONDS * fps)))
    band = FLAT_BAND * feet.target_leg
    for k, clear in zip(feet.effectors, feet.target_clearance, strict=True):
        if still:
            out[:, k] = held_track(out[:, k], contact[:, k], blend, ground + clear, band)
            out[:, k, 1] = np.maximum(out[:, k, 1], ground + clear)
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
