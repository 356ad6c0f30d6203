"""BVH reader: any channel order, 3- and 6-channel joints, End Sites, into an :class:`Animation`.

BVH has no units and no up axis. The world is taken as Y-up (what nearly every BVH exporter writes) and the
unit is either given (``meters_per_unit``) or guessed: of the units BVH files are found in (millimetres,
centimetres, inches, CMU units of inches / 0.45, metres) the one that makes the rest skeleton closest to
1.7 m tall.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retarget.animation import Animation
from retarget.errors import InputError
from retarget.rotations import euler_to_quat, quat_identity
from retarget.skeleton import Skeleton

COMMON_UNITS = {"mm": 0.001, "cm": 0.01, "inch": 0.0254, "cmu": 0.0254 / 0.45, "m": 1.0}
"""Metres per BVH unit for the unit guess."""

_CHANNELS = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"}


@dataclass
class _Joint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str]
    first_column: int


def _tokens(text: str):
    """Yield (line_number, token) for every whitespace-separated token (CRLF and tabs included)."""
    for number, line in enumerate(text.splitlines(), start=1):
        for tok in line.split():
            yield number, tok


class _Parser:
    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.toks = list(_tokens(text))
        self.pos = 0

    def fail(self, reason: str):
        line = self.toks[min(self.pos, len(self.toks) - 1)][0] if self.toks else 1
        raise InputError(self.path, f"line {line}: {reason}")

    def next(self, what: str) -> str:
        if self.pos >= len(self.toks):
            self.fail(f"unexpected end of file, expected {what}")
        tok = self.toks[self.pos][1]
        self.pos += 1
        return tok

    def expect(self, word: str) -> None:
        tok = self.next(repr(word))
        if tok != word:
            self.pos -= 1
            self.fail(f"expected {word!r}, found {tok!r}")

    def number(self, what: str) -> float:
        tok = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            self.pos -= 1
            self.fail(f"expected a number for {what}, found {tok!r}")
        if not np.isfinite(value):
            self.pos -= 1
            self.fail(f"{what} is not finite ({tok})")
        return value

    def whole(self, what: str) -> int:
        tok = self.next(what)
        if not tok.isdigit():
            self.pos -= 1
            self.fail(f"expected {what}, found {tok!r}")
        return int(tok)

    def hierarchy(self) -> tuple[list[_Joint], int]:
        self.expect("HIERARCHY")
        joints: list[_Joint] = []
        columns = 0
        tok = self.next("ROOT")
        if tok != "ROOT":
            self.pos -= 1
            self.fail(f"expected ROOT, found {tok!r}")
        columns = self.joint(joints, -1, columns)
        while self.pos < len(self.toks) and self.toks[self.pos][1] == "ROOT":
            self.fail("several ROOT hierarchies are not supported")
        return joints, columns

    def joint(self, joints: list[_Joint], parent: int, columns: int) -> int:
        name = self.next("a joint name")
        self.expect("{")
        self.expect("OFFSET")
        offset = np.array([self.number("OFFSET x"), self.number("OFFSET y"), self.number("OFFSET z")])
        self.expect("CHANNELS")
        count = self.whole("a channel count")
        channels = []
        for _ in range(count):
            ch = self.next("a channel name")
            if ch not in _CHANNELS:
                self.pos -= 1
                self.fail(f"joint {name!r} declares {count} channels but {ch!r} is not a channel name")
            channels.append(ch)
        if len(set(channels)) != len(channels):
            self.fail(f"joint {name!r} repeats a channel")
        if any(j.name == name for j in joints):
            self.fail(f"joint name {name!r} appears twice")
        index = len(joints)
        joints.append(_Joint(name, parent, offset, channels, columns))
        columns += count
        while True:
            tok = self.next("JOINT, End Site or '}'")
            if tok == "}":
                return columns
            if tok == "JOINT":
                columns = self.joint(joints, index, columns)
            elif tok == "End":
                self.expect("Site")
                self.expect("{")
                self.expect("OFFSET")
                for axis in "xyz":
                    self.number(f"End Site OFFSET {axis}")
                self.expect("}")
            else:
                self.pos -= 1
                self.fail(f"expected JOINT, End Site or '}}', found {tok!r}")


def read_bvh(
    path: str | os.PathLike, meters_per_unit: float | None = None, *, max_frames: int | None = None
) -> Animation:
    """Read a BVH file.

    Args:
        path: the ``.bvh`` file.
        meters_per_unit: metres per BVH unit; ``None`` guesses it from the skeleton's height.
        max_frames: read at most this many frames.

    Returns:
        An :class:`Animation` in metres, Y-up, time codes ``0..F-1`` at ``round(1 / Frame Time)`` per second
        (the exact rate when it is not close to a whole number). End Sites are not joints.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(p, "no such file")
    if p.is_dir():
        raise InputError(p, "is a folder, not a BVH file")
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise InputError(p, exc.strerror or str(exc)) from None
    parser = _Parser(p, text)
    if not parser.toks or parser.toks[0][1] != "HIERARCHY":
        raise InputError(p, "not a BVH file (it does not start with HIERARCHY)")
    joints, columns = parser.hierarchy()
    parser.expect("MOTION")
    parser.expect("Frames:")
    frames = parser.whole("a whole frame count")
    parser.expect("Frame")
    parser.expect("Time:")
    frame_time = parser.number("Frame Time")
    if frame_time <= 0:
        parser.fail(f"Frame Time must be positive, got {frame_time}")
    if frames == 0:
        raise InputError(p, "the MOTION section has 0 frames")
    values = [t for _, t in parser.toks[parser.pos :]]
    expected = frames * columns
    if len(values) < expected:
        got_frames = len(values) / max(columns, 1)
        raise InputError(p, f"truncated motion: {frames} frames of {columns} channels declared, "
                                f"found {got_frames:.4g} frames")  # fmt: skip
    if len(values) > expected:
        raise InputError(p, f"{len(values) - expected} values more than {frames} frames of {columns} "
                                f"channels: a joint's channel count does not match the motion")  # fmt: skip
    _check_line_widths(p, text, columns, frames, parser.toks[parser.pos][0] if values else 1)
    try:
        motion = np.array(values, dtype=np.float64).reshape(frames, columns)
    except ValueError:
        bad = next(v for v in values if not re.fullmatch(r"[-+0-9.eE]+|nan|inf", v, re.I))
        raise InputError(p, f"motion holds a value that is not a number: {bad!r}") from None
    if not np.all(np.isfinite(motion)):
        frame = int(np.flatnonzero(~np.isfinite(motion).all(axis=1))[0])
        raise InputError(p, f"motion frame {frame} holds NaN or infinite values")
    if max_frames is not None:
        motion = motion[:max_frames]
    return _animation(p, joints, motion, frame_time, meters_per_unit)


def _check_line_widths(path: Path, text: str, columns: int, frames: int, first_line: int) -> None:
    """Frames are one per line in every BVH writer; a line of another width means a wrong channel count.

    ``first_line`` is the (1-based) line of the first motion value."""
    lines = text.splitlines()
    body = [ln for ln in lines[first_line - 1 :] if ln.strip()]
    if len(body) != frames:
        return  # values wrapped over lines: counted already as a whole
    widths = np.fromiter((len(ln.split()) for ln in body), dtype=np.int64, count=len(body))
    bad = np.flatnonzero(widths != columns)
    if len(bad):
        raise InputError(path, f"motion line for frame {bad[0]} has {widths[bad[0]]} values, the "
                                   f"hierarchy declares {columns} channels")  # fmt: skip


def guess_meters_per_unit(height_units: float) -> float:
    """The common BVH unit that makes a skeleton of this height closest to 1.7 m."""
    if height_units <= 0:
        return 0.01
    return min(COMMON_UNITS.values(), key=lambda m: abs(np.log(height_units * m / 1.7)))


def _animation(path: Path, joints: list[_Joint], motion: np.ndarray, frame_time: float, mpu: float | None):
    n, f = len(joints), len(motion)
    parents = [j.parent for j in joints]
    offsets = np.stack([j.offset for j in joints])
    trans = np.broadcast_to(offsets, (f, n, 3)).copy()
    rots = quat_identity((f, n))
    for k, j in enumerate(joints):
        pos = [c for c in j.channels if c.endswith("position")]
        for c in pos:
            trans[:, k, "XYZ".index(c[0])] = motion[:, j.first_column + j.channels.index(c)]
        rot = [c for c in j.channels if c.endswith("rotation")]
        if rot:
            order = "".join(c[0] for c in rot)
            cols = [j.first_column + j.channels.index(c) for c in rot]
            angles = np.radians(motion[:, cols])
            if len(rot) < 3:
                order += "".join(a for a in "XYZ" if a not in order)[: 3 - len(rot)]
                angles = np.concatenate([angles, np.zeros((f, 3 - len(rot)))], axis=1)
            rots[:, k] = euler_to_quat(angles, order)
    skel_units = Skeleton.from_offsets([j.name for j in joints], parents, offsets)
    if mpu is None:
        mpu = guess_meters_per_unit(_height(skel_units))
    if not mpu > 0:
        raise InputError(path, f"meters per unit must be positive, got {mpu}")
    skeleton = Skeleton(skel_units.joint_paths, skel_units.parents, offsets * mpu, quat_identity((n,)),
                        meters_per_unit=1.0, up_axis="Y", prim_path="/Root/Skeleton")  # fmt: skip
    rate = 1.0 / frame_time
    tcps = float(round(rate)) if abs(rate - round(rate)) < 1e-3 * rate else rate
    return Animation(skeleton, trans * mpu, rots, np.arange(f, dtype=np.float64), tcps)


def _height(skeleton: Skeleton) -> float:
    """Rest height (largest extent, as BVH files may lie on their side), in file units."""
    pos = skeleton.rest_positions()
    return float(np.max(pos.max(axis=0) - pos.min(axis=0)))
