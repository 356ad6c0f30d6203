"""Foot contact detection, holding and the goal filter, on synthetic foot tracks."""

import numpy as np

from retarget.contacts import MIN_FRAMES, PIVOT_HEIGHT, Feet, detect_contacts, held_track, smooth_goals, toe_pivots
from retarget.rotations import quat_from_axis_angle


def step_track(fps=60, steps=4, stance=0.5, swing=0.4, stride=0.7, lift=0.12, noise=0.0):
    """A foot that plants (still, on the floor at 0.08 m) and swings (up and forward) in turn."""
    rng = np.random.default_rng(0)
    frames, truth, x = [], [], 0.0
    for _ in range(steps):
        n = int(stance * fps)
        frames += [[x, 0.08, 0.0]] * n
        truth += [True] * n
        m = int(swing * fps)
        s = np.linspace(0, 1, m + 2)[1:-1]
        frames += [[x + stride * u, 0.08 + lift * np.sin(np.pi * u), 0.0] for u in s]
        truth += [False] * m
        x += stride
    pos = np.array(frames)[:, None, :] + noise * rng.normal(size=(len(frames), 1, 3))
    return pos, np.array(truth)


def test_detects_stance_and_swing():
    pos, truth = step_track()
    contact = detect_contacts(pos, 60, leg_length=0.9)[:, 0]
    assert (contact == truth).mean() > 0.93
    # every stance phase is found, every swing phase is mostly free
    assert contact[truth].mean() > 0.93 and contact[~truth].mean() < 0.2


def test_hysteresis_keeps_noisy_contacts_whole():
    pos, truth = step_track(noise=0.004)
    contact = detect_contacts(pos, 60, leg_length=0.9)[:, 0]
    edges = np.flatnonzero(np.diff(contact.astype(int)))
    assert len(edges) <= 2 * 4  # one start and one end per step at most: no flicker
    assert contact[truth].mean() > 0.9


def test_held_track_holds_still_flattens_and_blends_without_a_pop():
    f = 60
    free = np.zeros((f, 3))
    free[:, 0] = 0.001 * np.arange(f)  # creeping 1 mm per frame
    free[50:, 0] += 0.2 + 0.02 * np.arange(10)  # then swinging away at 2 cm per frame
    free[:, 1] = 0.08 + 0.003 * np.sin(np.arange(f))  # capture noise around a standing height of 0.08
    free[50:, 1] += 0.01 * np.arange(10)  # lifting off
    contact = np.zeros(f, bool)
    contact[10:50] = True
    out = held_track(free, contact, blend=4, stand=0.08, band=0.03)
    np.testing.assert_allclose(out[10:50, [0, 2]], np.median(free[10:50, [0, 2]], axis=0)[None].repeat(40, 0))
    assert np.abs(out[10:50, 1] - 0.08).max() < 0.0004  # the noise flattened onto the standing height
    np.testing.assert_array_equal(out[:6], free[:6])  # free before the blend-in
    np.testing.assert_array_equal(out[54:], free[54:])  # and after the blend-out
    step = np.linalg.norm(np.diff(out, axis=0), axis=-1)
    free_step = np.linalg.norm(np.diff(free, axis=0), axis=-1)
    assert step.max() <= free_step.max() + 0.01  # no pop beyond the free track's own speed
    # a real lift inside a contact (a heel rising 5 cm) is still followed, smoothly
    lifted = free.copy()
    lifted[20:40, 1] += 0.05 * np.sin(np.linspace(0, np.pi, 20))
    out = held_track(lifted, contact, blend=4, stand=0.08, band=0.03)
    assert out[30, 1] - 0.08 > 0.02 and np.abs(np.diff(out[:, 1], n=2)).max() < 0.01


def test_smoothing_filters_noise_but_not_held_goals():
    f = 200
    rng = np.random.default_rng(1)
    pos = np.cumsum(rng.normal(size=(f, 2, 3)) * 0.01, axis=0)
    rot = quat_from_axis_angle(np.array([0, 1.0, 0]), np.linspace(0, 1, f))[:, None].repeat(2, 1)
    hold = np.zeros((f, 2), bool)
    hold[50:80, 1] = True
    p2, r2 = smooth_goals(pos, rot, 60, 0.05, hold)
    second = lambda x: np.abs(np.diff(x, n=2, axis=0)).mean()  # noqa: E731
    assert second(p2[:, 0]) < 0.3 * second(pos[:, 0])
    np.testing.assert_array_equal(p2[50:80, 1], pos[50:80, 1])
    np.testing.assert_allclose(np.linalg.norm(r2, axis=-1), 1)
    assert smooth_goals(pos, rot, 60, 0.0, hold)[0] is pos


def _foot(leg: float = 0.9) -> Feet:
    """A foot of two effectors, an ankle (0) standing 8 cm above the ground and its toe (1) 2 cm above it."""
    j = np.array([0, 1])
    h = np.array([0.08, 0.02])
    return Feet((0, 1), 2, j, j, h, h, 0.0, 0.0, leg, leg, 0.0, np.array([True, False]))


def test_the_toe_pivots_on_its_toe_where_the_ankle_is_up():
    """A heel lift (the ankle rising about the planted toe), a toe-only contact and a landing on the toe too short
    to be one: the toe is the planted point from the frame after the ankle's first frame up (one frame's margin),
    through the end of its contact."""
    fps, f = 60.0, 100
    pos = np.zeros((f, 2, 3))
    pos[:, 0] = [0.0, 0.08, 0.0]
    pos[:, 1] = [0.15, 0.02, 0.0]
    angle = np.radians(np.clip(np.arange(f) - 30, 0, 15) * 3.0)  # the heel lifts from frame 30, 3 deg a frame
    pos[:45, 0, 0] = 0.15 - 0.15 * np.cos(angle[:45])
    pos[:45, 0, 1] = 0.08 + 0.15 * np.sin(angle[:45])
    pos[45:70, 0, 1] = 0.3  # in the air, then the toe alone on the ground (frames 50-59)
    contact = np.zeros((f, 2), bool)
    contact[:40, 0] = True  # the ankle's contact outlasts the lift's first frames (its looser exit threshold)
    contact[:45, 1] = True
    contact[50:60, 1] = True
    contact[72:, 0] = contact[70:, 1] = True  # the toe lands two frames before the heel: together, no pivot
    pos[70:, 0, 1] = 0.08
    out = toe_pivots(_foot(), [(0, 1)], pos, contact, 0.0, fps)
    up = np.flatnonzero(pos[:, 0, 1] - 0.08 >= PIVOT_HEIGHT * 0.9)[0]  # the ankle's first frame up
    assert 30 < up < 40
    np.testing.assert_array_equal(np.flatnonzero(out[:45, 1]), np.arange(up + 1, 45))
    assert out[50:60, 1].all() and not out[45:50, 1].any() and not out[60:, 1].any()
    assert 72 - 70 - 1 < MIN_FRAMES  # the landing on the toe is shorter than a contact
    assert not out[:, 0].any()  # never on the ankle's effector
