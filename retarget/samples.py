"""The bundled sample data, made procedurally: a source clip and two targets to retarget it onto.

:func:`make_samples` writes, deterministically,

* ``source_walk.usda``: a humanoid 1.75 m tall (metres, Y-up, facing +Z, T-pose rest whose joint rotations
  are all identity) that starts from standing, walks four steps, stops, jumps forward, lands and turns round to
  its left on the spot; 151 frames at 30 fps (5 s). Footprints are planned on the ground from the body's path;
  each foot rolls heel to toe about fixed pivots (the heel on the ground, then the toe joint); the legs are
  solved analytically (two-bone IK) onto the feet, so a planted joint does not move. The hips bob (from the
  legs' reach) and sway over the standing foot, the pelvis and chest counter-rotate, the arms swing against
  the legs; the jump crouches, swings the arms, takes off, flies ballistically and lands toes first.
* ``target_character.usda``: a 1.6 m character with shorter legs and longer arms, Unreal-style joint names
  and bone axes (each joint's local X runs along its bone toward its child), an A-pose rest, Z-up in
  centimetres, facing -Y, skinned with the capsules of :func:`retarget.viz.preview_mesh.capsule_mesh`.
* ``target_robot.usda``: a 1.4 m humanoid robot in metres, Y-up, facing +Z, arms-down rest: pelvis, torso and
  head (no neck), three hip joints per leg, no fingers, no mesh.

``python -m retarget.samples [OUT_DIR]`` writes them into ``OUT_DIR`` (default ``sample_data/``).
"""

from __future__ import annotations

import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from retarget.animation import Animation
from retarget.mesh import SkinnedMesh
from retarget.rotations import (
    matrix_to_quat,
    quat_conjugate,
    quat_continuous,
    quat_from_axis_angle,
    quat_multiply,
    quat_rotate,
    quat_slerp,
)
from retarget.skeleton import Z_UP_TO_Y_UP, Skeleton

FPS = 30
NUM_FRAMES = 151
GRAVITY = 9.81
SOURCE_STATURE = 1.75
"""Top of the source's head above the ground, metres (its Head joint is 0.13 m lower)."""

_X, _Y, _Z = np.eye(3)


def _mirror(rows: list[tuple[str, str, tuple[float, float, float]]], pairs: tuple[tuple[str, str], ...]):
    """The right side of a table of (name, parent, position-or-offset) rows given for the left, x negated."""

    def swap(name: str) -> str:
        for left, right in pairs:
            name = name.replace(left, right)
        return name

    return [(swap(n), swap(p), (-x, y, z)) for n, p, (x, y, z) in rows]


def _from_rows(rows) -> tuple[list[str], list[int], np.ndarray]:
    names = [r[0] for r in rows]
    parents = [names.index(r[1]) if r[1] else -1 for r in rows]
    return names, parents, np.array([r[2] for r in rows], dtype=np.float64)


# --- the source: Y-up metres, facing +Z, the character's left on +X ----------------------------------------

_SOURCE_CENTRE = [
    ("Hips", "", (0.0, 0.98, 0.0)),
    ("Spine", "Hips", (0.0, 0.10, 0.0)),
    ("Chest", "Spine", (0.0, 0.17, 0.0)),
    ("Neck", "Chest", (0.0, 0.25, 0.0)),
    ("Head", "Neck", (0.0, 0.12, 0.0)),
]
_SOURCE_LEFT_LEG = [
    ("LeftUpLeg", "Hips", (0.09, -0.07, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.0, -0.42, 0.0)),
    ("LeftFoot", "LeftLeg", (0.0, -0.41, 0.0)),
    ("LeftToe", "LeftFoot", (0.0, -0.055, 0.14)),
]
_SOURCE_LEFT_ARM = [
    ("LeftShoulder", "Chest", (0.04, 0.19, 0.0)),
    ("LeftArm", "LeftShoulder", (0.14, 0.0, 0.0)),
    ("LeftForeArm", "LeftArm", (0.29, 0.0, 0.0)),
    ("LeftHand", "LeftForeArm", (0.25, 0.0, 0.0)),
]
_SOURCE_SIDES = (("Left", "Right"),)
_SOURCE_ROWS = (
    _SOURCE_CENTRE
    + _SOURCE_LEFT_LEG
    + _SOURCE_LEFT_ARM
    + _mirror(_SOURCE_LEFT_LEG, _SOURCE_SIDES)
    + _mirror(_SOURCE_LEFT_ARM, _SOURCE_SIDES)
)
SOURCE_JOINTS = tuple(r[0] for r in _SOURCE_ROWS)
SOURCE_HEEL = np.array([0.0, -0.08, -0.05])
"""The heel's ground contact point in the source foot's frame (from the ankle), metres."""


def source_skeleton() -> Skeleton:
    """The source's T-pose skeleton: 21 joints, metres, Y-up, facing +Z, identity rest rotations."""
    names, parents, offsets = _from_rows(_SOURCE_ROWS)
    return Skeleton.from_offsets(names, parents, offsets)


# --- the walk ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Stance:
    """One foot on the ground from frame ``start`` to ``end`` (both included).

    The footprint sits beside the body's path at frame ``anchor``, turned with the body's heading then. The
    stance begins on the heel (toe raised ``strike_deg``), on the toe (heel raised) or flat, rolling flat over
    ``strike_frames``; it ends raising the heel ``lift_deg`` about the toe joint over ``lift_frames``. The swing
    that follows lifts the foot ``swing_height`` metres, or is a flight when ``airborne``.
    """

    start: int
    end: int
    anchor: int
    strike: str = "heel"
    strike_deg: float = 15.0
    strike_frames: int = 4
    lift_deg: float = 40.0
    lift_frames: int = 8
    swing_height: float = 0.07
    airborne: bool = False


# Walk (4 steps, stop), jump (crouch 68-80, take off 86, land 98), turn left by 180 degrees (112-146).
_LEFT_STANCES = (
    _Stance(0, 8, 0, "flat", lift_deg=25, lift_frames=6),
    _Stance(20, 38, 29, lift_frames=9),
    _Stance(50, 86, 66, strike_deg=12, lift_deg=35, lift_frames=5, airborne=True),
    _Stance(98, 113, 106, "toe", 25, 4, lift_deg=15, lift_frames=4, swing_height=0.05),
    _Stance(121, 134, 129, strike_deg=5, strike_frames=3, lift_deg=15, lift_frames=4, swing_height=0.05),
    _Stance(142, 150, 150, strike_deg=4, strike_frames=3),
)
_RIGHT_STANCES = (
    _Stance(0, 23, 0, "flat", lift_deg=30, lift_frames=7),
    _Stance(35, 53, 44, lift_frames=9),
    _Stance(65, 86, 66, strike_deg=8, strike_frames=3, lift_deg=35, lift_frames=5, airborne=True),
    _Stance(98, 124, 106, "toe", 25, 4, lift_deg=15, lift_frames=4, swing_height=0.05),
    _Stance(132, 143, 132, strike_deg=5, strike_frames=3, lift_deg=12, lift_frames=3, swing_height=0.04),
    _Stance(149, 150, 150, "flat"),
)
_TAKE_OFF, _LANDING = 86, 98
_JUMP_WINDOW = (80, 104)
_SPEED = [(0, 0.0), (35, 1.2), (44, 1.2), (66, 0.0), (80, 0.0), (86, 1.1), (98, 1.1), (106, 0.0)]
"""Forward speed of the body, m/s."""
_HEADING = [(112, 0.0), (146, np.pi)]
"""Heading of the body about +Y, radians (positive turns left, toward +X)."""
_LEAN = [(0, 0.02), (30, 0.07), (50, 0.07), (66, 0.02), (70, 0.02), (80, 0.5), (86, 0.2), (92, -0.05),
         (98, 0.15), (103, 0.45), (114, 0.04), (150, 0.02)]  # fmt: skip
"""Forward pitch of the chest in the world, radians."""
_TILT = [(70, 0.0), (80, 0.3), (86, 0.0), (98, 0.05), (103, 0.3), (114, 0.0)]
"""Forward (anterior) tilt of the pelvis, radians."""
_SIT_BACK = [(68, 0.0), (80, -0.06), (86, 0.0), (98, 0.0), (103, -0.05), (114, 0.0)]
"""Hips moved along the heading in the crouches, metres."""
_JUMP_ARMS = [(68, 0.0), (77, -0.9), (86, 1.4), (91, 2.4), (96, 1.8), (100, 0.5), (106, 0.15), (114, 0.0)]
"""Both arms' forward swing through the jump, radians."""
_JUMP_WEIGHT = [(62, 0.0), (70, 1.0), (108, 1.0), (116, 0.0)]
_STAND_EXTENSION = 0.996
_MAX_EXTENSION = 0.9985
"""Hip-to-ankle distance over the leg's length, standing and at most."""
_FOOT_SPACING = 0.085
_TOE_OUT = 0.08
_CROUCH, _ABSORB = 0.25, 0.2


def _keyed(keys, frames: np.ndarray) -> np.ndarray:
    """Cubic Hermite interpolation of ``(frame, value[, slope per second])`` keys, held before and after.

    A key without a slope has slope 0, so a curve of such keys eases in and out of every key.
    """
    k = np.array([key[0] for key in keys], dtype=np.float64)
    v = np.array([key[1] for key in keys], dtype=np.float64)
    m = np.array([key[2] if len(key) > 2 else 0.0 for key in keys], dtype=np.float64) / FPS
    f = np.clip(frames, k[0], k[-1])
    i = np.clip(np.searchsorted(k, f, side="right") - 1, 0, len(k) - 2)
    h = k[i + 1] - k[i]
    s = (f - k[i]) / h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * v[i] + h10 * h * m[i] + h01 * v[i + 1] + h11 * h * m[i + 1]


def _ease(s: np.ndarray) -> np.ndarray:
    """Quintic smootherstep on [0, 1]: zero velocity and acceleration at both ends."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (s * (6 * s - 15) + 10)


def _smooth(x: np.ndarray, sigma: float, mask: np.ndarray) -> np.ndarray:
    """Gaussian smoothing over frames, using and changing only the frames in ``mask``."""
    radius = int(np.ceil(3 * sigma))
    kernel = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    w = mask.astype(np.float64)
    num = np.convolve(np.pad(np.where(mask, x, 0.0), radius, mode="edge"), kernel, mode="valid")
    den = np.convolve(np.pad(w, radius, mode="edge"), kernel, mode="valid")
    return np.where(mask, num / np.maximum(den, 1e-12), x)


def _rot(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    return quat_from_axis_angle(axis, np.asarray(angle, dtype=np.float64))


def _frame(d: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Rotation matrices with columns ``d``, ``s`` made orthogonal to ``d``, and ``d x s``."""
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    s = s - np.sum(s * d, axis=-1, keepdims=True) * d
    s = s / np.linalg.norm(s, axis=-1, keepdims=True)
    return np.stack([d, s, np.cross(d, s)], axis=-1)


def _aim(d: np.ndarray, s: np.ndarray, d0: np.ndarray, s0: np.ndarray) -> np.ndarray:
    """The rotation taking direction ``d0`` to ``d`` and the plane of ``(d0, s0)`` to that of ``(d, s)``."""
    return matrix_to_quat(_frame(d, s) @ np.swapaxes(_frame(np.broadcast_to(d0, d.shape), s0), -1, -2))


@dataclass
class _FootTrack:
    """A foot planned on the ground: ankle position, heading, pitch (positive raises the heel), the toe's
    pitch against the foot, and which frames stand or fly."""

    ankle: np.ndarray
    heading: np.ndarray
    pitch: np.ndarray
    toe_pitch: np.ndarray
    standing: np.ndarray
    airborne: np.ndarray


def _plan_foot(stances, side: float, body: np.ndarray, heading: np.ndarray, toe: np.ndarray) -> _FootTrack:
    """Footprints beside the body's path, heel-toe roll while standing, and swings between them.

    ``body`` is the (F, 3) path on the ground, ``side`` +1 for the left foot and -1 for the right, ``toe`` the
    toe joint's offset from the ankle. Flights are filled horizontally only; their height comes with the hips.
    """
    n = len(body)
    ankle_height = -SOURCE_HEEL[1]
    track = _FootTrack(np.zeros((n, 3)), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n, bool), np.zeros(n, bool))
    for st in stances:
        yaw = heading[st.anchor] + side * _TOE_OUT
        ground = body[st.anchor] + quat_rotate(_rot(_Y, heading[st.anchor]), side * _FOOT_SPACING * _X)
        flat = ground + ankle_height * _Y
        k = np.arange(st.start, st.end + 1)
        pitch = np.zeros(len(k))
        pivot_local = np.tile(toe, (len(k), 1))
        toe_pitch = np.zeros(len(k))
        if st.strike != "flat" and st.strike_frames > 0:
            u = (k - st.start) / st.strike_frames
            into = u < 1
            sign = -1.0 if st.strike == "heel" else 1.0
            pitch = np.where(into, sign * np.radians(st.strike_deg) * (1 - _ease(u)), pitch)
            if st.strike == "heel":
                pivot_local[into] = SOURCE_HEEL
            else:
                toe_pitch = np.where(into, -pitch, toe_pitch)
        if st.lift_frames > 0 and st.end < n - 1:
            u = (k - (st.end - st.lift_frames)) / st.lift_frames
            out = u > 0
            pitch = np.where(out, np.radians(st.lift_deg) * _ease(u), pitch)
            toe_pitch = np.where(out, -pitch, toe_pitch)
            pivot_local[out] = toe
        q = quat_multiply(_rot(_Y, np.full(len(k), yaw)), _rot(_X, pitch))
        pivot_world = flat + quat_rotate(_rot(_Y, yaw), pivot_local)
        track.ankle[k] = pivot_world - quat_rotate(q, pivot_local)
        track.heading[k], track.pitch[k], track.toe_pitch[k], track.standing[k] = yaw, pitch, toe_pitch, True

    for a, b in zip(stances[:-1], stances[1:], strict=True):
        k = np.arange(a.end + 1, b.start)
        s = (k - a.end) / (b.start - a.end)
        e = _ease(s)[:, None]
        track.ankle[k] = (1 - e) * track.ankle[a.end] + e * track.ankle[b.start]
        for arr in (track.heading, track.pitch):
            arr[k] = (1 - e[:, 0]) * arr[a.end] + e[:, 0] * arr[b.start]
        relax = _ease(2 * s)
        track.toe_pitch[k] = (1 - relax) * track.toe_pitch[a.end] + relax * track.toe_pitch[b.start]
        if a.airborne:
            track.airborne[k] = True
            continue
        track.ankle[k, 1] += a.swing_height * 16 * s**2 * (1 - s) ** 2
        # Keep the toe joint and the heel above the ground however the foot pitches on the way.
        q = quat_multiply(_rot(_Y, track.heading[k]), _rot(_X, track.pitch[k]))
        toe_y = track.ankle[k, 1] + quat_rotate(q, toe)[:, 1]
        heel_y = track.ankle[k, 1] + quat_rotate(q, SOURCE_HEEL)[:, 1]
        track.ankle[k, 1] += np.maximum(0.0, np.maximum((ankle_height + toe[1]) - toe_y, -heel_y))
    if not (track.standing[0] and track.standing[-1]):
        raise AssertionError("the stances must cover the first and the last frame")
    return track


def _two_bone(hip: np.ndarray, target: np.ndarray, upper: float, lower: float, pole: np.ndarray) -> np.ndarray:
    """The knee of a two-bone chain from ``hip`` reaching ``target``, bending toward ``pole`` (all (F, 3))."""
    reach = target - hip
    d = np.linalg.norm(reach, axis=-1, keepdims=True)
    u = reach / d
    d = np.clip(d, 1e-6, (upper + lower) * (1 - 1e-9))
    cos_a = np.clip((upper**2 + d**2 - lower**2) / (2 * upper * d), -1.0, 1.0)
    n = pole - np.sum(pole * u, axis=-1, keepdims=True) * u
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    return hip + upper * (cos_a * u + np.sqrt(1 - cos_a**2) * n)


def source_walk() -> Animation:
    """The source clip: walk, stop, jump, land, turn round (151 frames at 30 fps on :func:`source_skeleton`)."""
    skel = source_skeleton()
    idx = {name: i for i, name in enumerate(skel.names)}
    rest = skel.rest_translations
    frames = np.arange(NUM_FRAMES, dtype=np.float64)
    n = NUM_FRAMES

    # The body's path on the ground and its heading.
    heading = _keyed(_HEADING, frames)
    forward = quat_rotate(_rot(_Y, heading), _Z)
    speed = _keyed(_SPEED, frames)
    step = 0.5 * (speed[1:, None] * forward[1:] + speed[:-1, None] * forward[:-1]) / FPS
    body = np.concatenate([np.zeros((1, 3)), np.cumsum(step, axis=0)])

    toe = rest[idx["LeftToe"]]
    feet = {
        "Left": _plan_foot(_LEFT_STANCES, 1.0, body, heading, toe),
        "Right": _plan_foot(_RIGHT_STANCES, -1.0, body, heading, toe * [-1, 1, 1]),
    }

    # Pelvis turns with the leading leg; the hips sway over the standing foot and sit back in the crouches.
    ahead = {s: np.sum((t.ankle - body) * forward, axis=-1) for s, t in feet.items()}
    stride = ahead["Left"] - ahead["Right"]
    left = quat_rotate(_rot(_Y, heading), _X)
    standing = np.stack([feet[s].standing for s in feet], axis=-1).astype(np.float64)
    ankles = np.stack([feet[s].ankle for s in feet], axis=1)
    support = np.einsum("fs,fsi->fi", standing, ankles) / np.maximum(standing.sum(-1), 1)[:, None]
    support = np.where(standing.sum(-1)[:, None] > 0, support, body)
    always = np.ones(n, bool)
    sway = _smooth(0.3 * np.sum((support - body) * left, axis=-1), 3.0, always)
    hips_ground = body + sway[:, None] * left + _keyed(_SIT_BACK, frames)[:, None] * forward
    tilt = _keyed(_TILT, frames)
    pelvis_yaw = -0.16 * stride
    q_hips = quat_multiply(quat_multiply(_rot(_Y, heading + pelvis_yaw), _rot(_Z, 1.2 * sway)), _rot(_X, tilt))

    # Hip height: the wanted height, capped so that each leg reaches its foot, smoothed where the feet stand.
    upper, lower = float(np.linalg.norm(rest[idx["LeftLeg"]])), float(np.linalg.norm(rest[idx["LeftFoot"]]))
    leg = upper + lower
    hip_offsets = {s: quat_rotate(q_hips, rest[idx[f"{s}UpLeg"]]) for s in feet}
    cap = np.full(n, np.inf)
    for s, t in feet.items():
        dh = np.linalg.norm((hips_ground + hip_offsets[s] - t.ankle)[:, [0, 2]], axis=-1)
        if np.any(dh[~t.airborne] > _MAX_EXTENSION * leg):
            raise AssertionError(f"the {s} foot is planned out of the leg's reach")
        reach = t.ankle[:, 1] + np.sqrt(np.maximum((_MAX_EXTENSION * leg) ** 2 - dh**2, 0)) - hip_offsets[s][:, 1]
        cap = np.minimum(cap, np.where(t.airborne, np.inf, reach))
    stand = -SOURCE_HEEL[1] + _STAND_EXTENSION * leg - rest[idx["LeftUpLeg"], 1]
    flight = (_LANDING - _TAKE_OFF) / FPS
    h_off, h_land = cap[_TAKE_OFF], cap[_LANDING]
    v_off = (h_land - h_off) / flight + 0.5 * GRAVITY * flight
    v_land = v_off - GRAVITY * flight
    wanted = _keyed(
        [(0, stand), (68, stand), (80, stand - _CROUCH), (_TAKE_OFF, h_off, v_off), (_LANDING, h_land, v_land),
         (104, stand - _ABSORB), (114, stand), (n - 1, stand)],
        frames,
    )  # fmt: skip
    grounded = ~(feet["Left"].airborne & feet["Right"].airborne)
    # A smooth curve under the reach: the cap's minimum over +-w frames, averaged over at most +-w frames. The
    # push and the landing keep the raw reach, so the legs straighten at take-off and touch down straight.
    w = 3
    eroded = np.min(sliding_window_view(np.pad(cap, w, mode="edge"), 2 * w + 1), axis=-1)
    under = _smooth(eroded, w / 3, grounded)
    pushing = (frames >= _JUMP_WINDOW[0]) & (frames <= _JUMP_WINDOW[1])
    height = np.minimum(wanted, np.where(pushing, cap, under))
    hips = hips_ground + height[:, None] * _Y
    for t in feet.values():
        k = np.flatnonzero(t.airborne)
        if len(k):
            a, b = k[0] - 1, k[-1] + 1
            s = (k - a) / (b - a)
            rel = (1 - s) * (t.ankle[a, 1] - hips[a, 1]) + s * (t.ankle[b, 1] - hips[b, 1])
            t.ankle[k, 1] = hips[k, 1] + rel + 0.12 * 16 * s**2 * (1 - s) ** 2

    # World rotations of every joint.
    world = np.zeros((n, skel.num_joints, 4))
    world[:, idx["Hips"]] = q_hips
    lean = _keyed(_LEAN, frames)
    world[:, idx["Spine"]] = quat_multiply(_rot(_Y, heading + 0.2 * pelvis_yaw), _rot(_X, 0.5 * (tilt + lean)))
    world[:, idx["Chest"]] = quat_multiply(_rot(_Y, heading - 0.5 * pelvis_yaw), _rot(_X, lean))
    look = np.interp(np.minimum(frames + 6, n - 1), frames, heading)
    world[:, idx["Head"]] = quat_multiply(_rot(_Y, look), _rot(_X, 0.25 * lean))
    world[:, idx["Neck"]] = quat_slerp(world[:, idx["Chest"]], world[:, idx["Head"]], 0.5)

    chest = world[:, idx["Chest"]]
    jump = _keyed(_JUMP_WEIGHT, frames)
    for s, sign in (("Left", 1.0), ("Right", -1.0)):
        other = "Right" if s == "Left" else "Left"
        swing = (1 - jump) * 0.55 * (ahead[other] - ahead[s]) + jump * _keyed(_JUMP_ARMS, frames)
        flex = _rot(_X, -swing)
        down = quat_rotate(flex, np.array([sign * np.sin(0.15), -np.cos(0.15), 0.0]))
        bend_dir = quat_rotate(flex, _Z)
        elbow = (0.25 + 0.4 * np.clip(swing, 0.0, 0.8))[:, None]
        forearm = np.cos(elbow) * down + np.sin(elbow) * bend_dir
        forearm_bend = -np.sin(elbow) * down + np.cos(elbow) * bend_dir
        rest_dir = sign * _X
        raise_ = 0.2 * _ease((swing - 0.8) / 1.2)
        world[:, idx[f"{s}Shoulder"]] = quat_multiply(chest, _rot(_Z, sign * raise_))
        world[:, idx[f"{s}Arm"]] = quat_multiply(chest, _aim(down, bend_dir, rest_dir, _Z))
        world[:, idx[f"{s}ForeArm"]] = quat_multiply(chest, _aim(forearm, forearm_bend, rest_dir, _Z))
        world[:, idx[f"{s}Hand"]] = world[:, idx[f"{s}ForeArm"]]

    for s, t in feet.items():
        hip = hips + hip_offsets[s]
        if np.any(np.linalg.norm(t.ankle - hip, axis=-1) > _MAX_EXTENSION * leg + 1e-9):
            raise AssertionError(f"the {s} leg cannot reach its foot")
        knee_heading = 0.5 * (t.heading + heading + pelvis_yaw)
        pole = quat_rotate(_rot(_Y, knee_heading), _Z)
        knee = _two_bone(hip, t.ankle, upper, lower, pole)
        world[:, idx[f"{s}UpLeg"]] = _aim(knee - hip, pole, -_Y, _Z)
        world[:, idx[f"{s}Leg"]] = _aim(t.ankle - knee, pole, -_Y, _Z)
        world[:, idx[f"{s}Foot"]] = quat_multiply(_rot(_Y, t.heading), _rot(_X, t.pitch))
        world[:, idx[f"{s}Toe"]] = quat_multiply(world[:, idx[f"{s}Foot"]], _rot(_X, t.toe_pitch))

    local = world.copy()
    has_parent = skel.parents >= 0
    local[:, has_parent] = quat_multiply(quat_conjugate(world[:, skel.parents[has_parent]]), world[:, has_parent])
    local = quat_continuous(local, axis=0)
    translations = np.broadcast_to(rest, (n, skel.num_joints, 3)).copy()
    translations[:, idx["Hips"]] = hips
    return Animation(skel, translations, local, frames, float(FPS))


# --- the target character: Z-up, centimetres, facing -Y, Unreal-style names and axes -------------------------

_CHARACTER_CENTRE = [  # positions in the skeleton's space, metres; the character's left is +X
    ("pelvis", "", (0.0, 0.0, 0.77)),
    ("spine_01", "pelvis", (0.0, 0.005, 0.87)),
    ("spine_02", "spine_01", (0.0, 0.0, 0.99)),
    ("spine_03", "spine_02", (0.0, -0.01, 1.12)),
]
_CHARACTER_HEAD = [("neck_01", "spine_03", (0.0, 0.0, 1.36)), ("head", "neck_01", (0.0, -0.015, 1.47))]
_A_POSE = np.radians(45.0)
_ELBOW_BEND = np.radians(12.0)
_UPPERARM = np.array([0.17, 0.0, 1.32])
_ELBOW = _UPPERARM + 0.30 * np.array([np.sin(_A_POSE), 0.0, -np.cos(_A_POSE)])
_FOREARM_DIR = np.cos(_ELBOW_BEND) * np.array([np.sin(_A_POSE), 0.0, -np.cos(_A_POSE)]) - np.sin(_ELBOW_BEND) * _Y
_CHARACTER_LEFT_ARM = [
    ("clavicle_l", "spine_03", (0.03, -0.02, 1.32)),
    ("upperarm_l", "clavicle_l", tuple(_UPPERARM)),
    ("lowerarm_l", "upperarm_l", tuple(_ELBOW)),
    ("hand_l", "lowerarm_l", tuple(_ELBOW + 0.28 * _FOREARM_DIR)),
]
_CHARACTER_LEFT_LEG = [
    ("thigh_l", "pelvis", (0.10, 0.0, 0.72)),
    ("calf_l", "thigh_l", (0.10, -0.012, 0.39)),
    ("foot_l", "calf_l", (0.10, 0.0, 0.075)),
    ("ball_l", "foot_l", (0.11, -0.13, 0.04)),
]
_CHARACTER_SIDES = (("_l", "_r"),)
_CHARACTER_ROWS = (
    _CHARACTER_CENTRE
    + _CHARACTER_LEFT_ARM
    + _mirror(_CHARACTER_LEFT_ARM, _CHARACTER_SIDES)
    + _CHARACTER_HEAD
    + _CHARACTER_LEFT_LEG
    + _mirror(_CHARACTER_LEFT_LEG, _CHARACTER_SIDES)
)
CHARACTER_JOINTS = tuple(r[0] for r in _CHARACTER_ROWS)
_CHARACTER_PRIMARY_CHILD = {"pelvis": "spine_01", "spine_03": "neck_01"}
_CHARACTER_RADII = {"pelvis": 0.085, "spine_01": 0.09, "spine_02": 0.1, "neck_01": 0.045, "head": 0.085,
                    "hand_l": 0.035, "hand_r": 0.035, "foot_l": 0.03, "foot_r": 0.03, "ball_l": 0.022,
                    "ball_r": 0.022}  # fmt: skip


def _bone_axis_rest(names: list[str], parents: list[int], positions: np.ndarray, primary: dict[str, str]):
    """Local rest translations and rotations for joints whose X axis runs along the bone to their (primary)
    child and whose Y axis leans toward the character's front (-Y); a childless joint keeps its parent's axes.
    """
    n = len(names)
    front = -_Y
    world = np.zeros((n, 3, 3))
    for j in range(n):
        kids = [names.index(primary[names[j]])] if names[j] in primary else [c for c in range(n) if parents[c] == j]
        if kids:
            world[j] = _frame(positions[kids[0]] - positions[j], front)
        else:
            world[j] = world[parents[j]]
    local_rot = world.copy()
    local_t = positions.copy()
    for j in range(n):
        p = parents[j]
        if p >= 0:
            local_rot[j] = world[p].T @ world[j]
            local_t[j] = world[p].T @ (positions[j] - positions[p])
    return local_t, matrix_to_quat(local_rot)


def target_character() -> tuple[Skeleton, SkinnedMesh]:
    """The target character's A-pose skeleton (22 joints, Z-up, centimetres) and its capsule skin."""
    from retarget.viz.preview_mesh import capsule_mesh

    names, parents, positions = _from_rows(_CHARACTER_ROWS)
    translations, rotations = _bone_axis_rest(names, parents, positions, _CHARACTER_PRIMARY_CHILD)
    shape = Skeleton.from_offsets(names, parents, translations, rotations)
    skel = Skeleton(shape.joint_paths, shape.parents, translations, rotations, Z_UP_TO_Y_UP, 0.01, "Z")
    return skel, capsule_mesh(skel, radii=_CHARACTER_RADII)


# --- the target robot: Y-up, metres, facing +Z, arms down ---------------------------------------------------

_ROBOT_CENTRE = [
    ("pelvis", "", (0.0, 0.80, 0.0)),
    ("torso", "pelvis", (0.0, 0.22, 0.0)),
    ("head", "torso", (0.0, 0.27, 0.0)),
]
_ROBOT_LEFT_ARM = [
    ("left_shoulder", "torso", (0.19, 0.18, 0.0)),
    ("left_elbow", "left_shoulder", (0.0, -0.24, 0.0)),
    ("left_wrist", "left_elbow", (0.0, -0.22, 0.0)),
]
_ROBOT_LEFT_LEG = [
    ("left_hip_yaw", "pelvis", (0.085, -0.04, 0.0)),
    ("left_hip_roll", "left_hip_yaw", (0.0, -0.05, 0.0)),
    ("left_hip_pitch", "left_hip_roll", (0.015, -0.02, 0.0)),
    ("left_knee", "left_hip_pitch", (0.0, -0.30, 0.0)),
    ("left_ankle", "left_knee", (0.0, -0.30, 0.0)),
    ("left_toe", "left_ankle", (0.0, -0.06, 0.11)),
]
_ROBOT_SIDES = (("left_", "right_"),)
_ROBOT_ROWS = (
    _ROBOT_CENTRE
    + _ROBOT_LEFT_ARM
    + _mirror(_ROBOT_LEFT_ARM, _ROBOT_SIDES)
    + _ROBOT_LEFT_LEG
    + _mirror(_ROBOT_LEFT_LEG, _ROBOT_SIDES)
)
ROBOT_JOINTS = tuple(r[0] for r in _ROBOT_ROWS)


def target_robot() -> Skeleton:
    """The robot's arms-down skeleton: 21 joints, metres, Y-up, facing +Z, identity rest rotations."""
    names, parents, offsets = _from_rows(_ROBOT_ROWS)
    return Skeleton.from_offsets(names, parents, offsets)


# --- files ---------------------------------------------------------------------------------------------------

SAMPLE_FILES = {
    "source_walk": "source_walk.usda",
    "target_character": "target_character.usda",
    "target_robot": "target_robot.usda",
}
BUNDLED = Path(__file__).resolve().parents[1] / "sample_data"
"""The committed ``sample_data/`` folder of a source checkout (absent from an installed wheel)."""


def make_samples(out_dir: str | Path = "sample_data") -> dict[str, Path]:
    """Write the three sample files into ``out_dir`` (created if missing); returns their paths by name."""
    from retarget.io.usd import write_asset

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    walk = _rounded_animation(source_walk())
    character, skin = target_character()
    character, skin = _rounded_skeleton(character), _rounded_mesh(skin)
    return {
        "source_walk": write_asset(out / SAMPLE_FILES["source_walk"], walk.skeleton, walk, root_name="Walker"),
        "target_character": write_asset(
            out / SAMPLE_FILES["target_character"], character, meshes=[skin], root_name="Character"
        ),
        "target_robot": write_asset(
            out / SAMPLE_FILES["target_robot"], _rounded_skeleton(target_robot()), root_name="Robot"
        ),
    }


# The files hold numbers rounded well below what matters (0.1 um, 1e-7 of a quaternion), so that the last bits
# of float summation, which differ between numpy and BLAS builds, never reach them: the same bytes everywhere.
_DIGITS = 7


def _rounded_skeleton(skeleton: Skeleton) -> Skeleton:
    return replace(
        skeleton,
        rest_translations=np.round(skeleton.rest_translations, _DIGITS),
        rest_rotations=np.round(skeleton.rest_rotations, _DIGITS),
    )


def _rounded_animation(animation: Animation) -> Animation:
    skeleton = _rounded_skeleton(animation.skeleton)
    return replace(
        animation,
        skeleton=skeleton,
        translations=np.round(animation.translations, _DIGITS),
        rotations=np.round(animation.rotations, _DIGITS),
    )


def _rounded_mesh(mesh: SkinnedMesh) -> SkinnedMesh:
    return replace(mesh, points=np.round(mesh.points, _DIGITS))


def sample_paths() -> dict[str, Path]:
    """The bundled sample files by name; made once into a temporary folder if this installation lacks them."""
    made = Path(tempfile.gettempdir()) / "retarget-samples"
    for folder in (BUNDLED, made):
        paths = {name: folder / file for name, file in SAMPLE_FILES.items()}
        if all(p.is_file() for p in paths.values()):
            return paths
    return make_samples(made)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) > 1 or any(a.startswith("-") for a in args):
        print("usage: python -m retarget.samples [OUT_DIR]", file=sys.stderr)
        return 2
    for path in make_samples(args[0] if args else "sample_data").values():
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
