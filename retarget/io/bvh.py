"""BVH reader: any channel order, 3-, 6- and 9-channel joints (scale channels), End Sites, into an
:class:`Animation`.

BVH has no units and no up axis. The world is taken as Y-up (what nearly every BVH exporter writes), unless the
rest skeleton stands along Z (its Z extent more than twice its Y extent: 3ds Max and other Z-up exporters), and
the unit is either given (``meters_per_unit``) or guessed: of the units BVH files are found in (millimetres,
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
from retarget.io.asset import AssetInfo, SkelAsset, bake_joint_scales, check_input_file
from retarget.rotations import euler_to_quat, quat_identity
from retarget.skeleton import Skeleton, up_axis_matrix

COMMON_UNITS = {"mm": 0.001, "cm": 0.01, "inch": 0.0254, "cmu": 0.0254 / 0.45, "m": 1.0}
"""Metres per BVH unit for the unit guess."""

_CHANNELS = {f"{axis}{kind}" for axis in "XYZ" for kind in ("position", "rotation", "scale")}
"""Channel names; a joint's scale channels (``Xscale``, a joint's local transform being translate, rotate,
scale) are read when uniform (see :func:`retarget.io.asset.bake_joint_scales`)."""


@dataclass
class _Joint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str]
    first_column: int


MIN_HEIGHT_M, MAX_HEIGHT_M = 1e-3, 1e4
"""The rest skeleton's size (largest extent, metres) a BVH may be read at: beyond, the unit is wrong."""
MAX_ABS_VALUE = 1e9
"""Largest magnitude a BVH offset or channel value may have (file units); beyond it, metres overflow."""
USD_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def usd_joint_name(name: str) -> str:
    """``name`` made a valid USD path element: every other character becomes ``_``, a leading digit gets one."""
    valid = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return valid if USD_NAME.fullmatch(valid) else f"_{valid}"


class _Parser:
    """The HIERARCHY section, read line by line from an open file (never the whole file at once)."""

    def __init__(self, path: Path, lines) -> None:
        self.path = path
        self.lines = lines
        self.line = 0
        self.pending: list[str] = []

    def fail(self, reason: str):
        raise InputError(self.path, f"line {max(self.line, 1)}: {reason}")

    def peek(self) -> str | None:
        while not self.pending:
            raw = next(self.lines, None)
            if raw is None:
                return None
            self.line += 1
            self.pending = raw.split()[::-1]
        return self.pending[-1]

    def next(self, what: str) -> str:
        if self.peek() is None:
            self.fail(f"unexpected end of file, expected {what}")
        return self.pending.pop()

    def expect(self, word: str) -> None:
        tok = self.next(repr(word))
        if tok != word:
            self.fail(f"expected {word!r}, found {tok!r}")

    def number(self, what: str) -> float:
        tok = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            self.fail(f"expected a number for {what}, found {tok!r}")
        if not np.isfinite(value):
            self.fail(f"{what} is not finite ({tok})")
        if abs(value) > MAX_ABS_VALUE:
            self.fail(f"{what} {tok} is beyond +-{MAX_ABS_VALUE:g}")
        return value

    def whole(self, what: str) -> int:
        tok = self.next(what)
        if not tok.isdigit():
            self.fail(f"expected {what}, found {tok!r}")
        return int(tok)

    def hierarchy(self) -> tuple[list[_Joint], int]:
        """Every joint, parents first; iterative, so any nesting depth reads."""
        self.expect("HIERARCHY")
        tok = self.next("ROOT")
        if tok != "ROOT":
            self.fail(f"expected ROOT, found {tok!r}")
        joints: list[_Joint] = []
        columns = self.joint(joints, -1, 0)
        stack = [len(joints) - 1]  # open joints
        while stack:
            tok = self.next("JOINT, End Site or '}'")
            if tok == "}":
                stack.pop()
            elif tok == "JOINT":
                columns = self.joint(joints, stack[-1], columns)
                stack.append(len(joints) - 1)
            elif tok == "End":
                self.expect("Site")
                self.expect("{")
                self.expect("OFFSET")
                for axis in "xyz":
                    self.number(f"End Site OFFSET {axis}")
                self.expect("}")
            else:
                self.fail(f"expected JOINT, End Site or '}}', found {tok!r}")
        if self.peek() == "ROOT":
            self.fail("several ROOT hierarchies are not supported")
        return joints, columns

    def joint(self, joints: list[_Joint], parent: int, columns: int) -> int:
        name = self.next("a joint name")
        if name in ("{", "}"):
            self.fail("a joint has no name")
        while self.pending and self.pending[-1] != "{":  # a name with spaces (3ds Max: ``Bip01 L Thigh``)
            name += " " + self.pending.pop()
        self.expect("{")
        self.expect("OFFSET")
        offset = np.array([self.number("OFFSET x"), self.number("OFFSET y"), self.number("OFFSET z")])
        self.expect("CHANNELS")
        count = self.whole("a channel count")
        if count > len(_CHANNELS):
            self.fail(f"joint {name!r} declares {count} channels; at most {len(_CHANNELS)} exist")
        channels = []
        for _ in range(count):
            ch = self.next("a channel name")
            if ch not in _CHANNELS:
                self.fail(f"joint {name!r} declares {count} channels but {ch!r} is not a channel name")
            channels.append(ch)
        if len(set(channels)) != len(channels):
            self.fail(f"joint {name!r} repeats a channel")
        if any(j.name == name for j in joints):
            self.fail(f"joint name {name!r} appears twice")
        joints.append(_Joint(name, parent, offset, channels, columns))
        return columns + count


def read(
    path: str | os.PathLike, skeleton: str | None = None, *, meters_per_unit: float | None = None,
    warn_units: bool = True,
) -> SkelAsset:  # fmt: skip
    """The format table's reader (:mod:`retarget.io.formats`): the clip of :func:`read_bvh_units` as a
    :class:`SkelAsset` (no meshes; Y-up or Z-up as :func:`guess_up_axis` finds, the unit ``meters_per_unit`` or
    guessed). A BVH holds one skeleton, so ``skeleton`` is not used; ``info.meters_per_unit`` is the unit the
    file was read in, with ``meters_per_unit_authored`` true only when it was given (false: guessed).
    ``warn_units`` is not used (:mod:`retarget.io.bvh` says BVH has no unit)."""
    anim, mpu = read_bvh_units(path, meters_per_unit)
    info = AssetInfo(anim.skeleton.up_axis, False, mpu, meters_per_unit is not None, anim.time_codes_per_second,
                     True, float(anim.time_codes[0]), float(anim.time_codes[-1]))  # fmt: skip
    return SkelAsset(str(path), anim.skeleton, anim, (), info)


def read_bvh(
    path: str | os.PathLike, meters_per_unit: float | None = None, *, max_frames: int | None = None
) -> Animation:
    """Read a BVH file: the animation of :func:`read_bvh_units`."""
    return read_bvh_units(path, meters_per_unit, max_frames=max_frames)[0]


def read_bvh_units(
    path: str | os.PathLike, meters_per_unit: float | None = None, *, max_frames: int | None = None
) -> tuple[Animation, float]:
    """Read a BVH file, and say in which unit it was read.

    Args:
        path: the ``.bvh`` file (a regular file; UTF-8, a byte-order mark allowed, or UTF-16 with one).
        meters_per_unit: metres per BVH unit; ``None`` guesses it from the skeleton's height.
        max_frames: read at most this many frames.

    Returns:
        ``(animation, meters_per_unit)``: an :class:`Animation` in metres (its skeleton Y-up, or Z-up as
        :func:`guess_up_axis` finds, placed in the Y-up world by its ``skeleton_to_world``), time codes ``0..F-1`` at
        ``round(1 / Frame Time)`` per second (the exact rate when it is not close to a whole number), and the
        metres per unit it was read with (``meters_per_unit``, or the guess). End Sites are not joints. Joint
        names that are not valid USD path elements (``mixamorig:Hips``) get valid paths (``mixamorig_Hips``); the
        skeleton's ``names`` keep the originals.

    The file is read line by line and the motion turned into the animation a chunk of frames at a time: memory
    holds the animation (``(F, J, 7)`` float64) and :data:`MOTION_CHUNK` rows, never the text or its tokens. A clip
    of more than :data:`TABLE_FRAMES` frames (and no scale channels) is a :class:`MotionTable`: only the motion's
    ``(F, C)`` values are held, its poses decoded from them when asked.
    """
    p = Path(path)
    check_input_file(p, "BVH")
    if meters_per_unit is not None and not (np.isfinite(meters_per_unit) and meters_per_unit > 0):
        raise InputError(p, f"meters per unit must be a positive finite number, got {meters_per_unit}")
    try:
        with open(p, encoding=_encoding(p), errors="replace", newline=None) as f:
            lines = iter(f)
            parser = _Parser(p, lines)
            if parser.peek() != "HIERARCHY":
                raise InputError(p, "not a BVH file (it does not start with HIERARCHY)")
            joints, columns = parser.hierarchy()
            parser.expect("MOTION")
            parser.expect("Frames:")
            frames = parser.whole("a whole frame count")
            parser.expect("Frame")
            parser.expect("Time:")
            frame_time = parser.number("Frame Time")
            if not 1e-6 <= frame_time <= 3600:
                parser.fail(f"Frame Time must be positive, from 1e-06 to 3600 seconds, got {frame_time:g}")
            if frames == 0:
                raise InputError(p, "the MOTION section has 0 frames")
            if columns == 0:
                raise InputError(p, "no joint has channels: there is no motion to read")
            size = os.fstat(f.fileno()).st_size
            if frames * columns > size // 2 + 1:  # every value takes at least a digit and a separator
                raise InputError(p, f"truncated motion: {frames} frames of {columns} channels declared, the "
                                    f"file is only {size} bytes")  # fmt: skip
            keep = frames if max_frames is None else min(frames, max_frames)
            clip = _Clip(joints, keep, columns)
            _read_motion(p, parser, lines, frames, columns, keep, clip.fill)
    except OSError as exc:
        raise InputError(p, exc.strerror or str(exc)) from None
    return clip.finish(p, frame_time, meters_per_unit)


def _encoding(p: Path) -> str:
    """UTF-16 when the file starts with its byte-order mark (Windows tools write BVH so), else UTF-8 (a
    byte-order mark allowed)."""
    with open(p, "rb") as f:
        head = f.read(2)
    return "utf-16" if head in (b"\xff\xfe", b"\xfe\xff") else "utf-8-sig"


MOTION_CHUNK = 1024
"""Frames of motion rows held at once while reading."""


def _is_number(text: str) -> bool:
    """Whether numpy reads ``text`` as a float (the same test as the motion's ``np.array(..., float64)``)."""
    try:
        np.float64(text)
    except ValueError:
        return False
    return True


ROWS_AT_ONCE = 256
"""Whole-line frames converted to numbers in one call (their tokens held meanwhile: about 1.3 MB for a CMU
clip's 96 channels)."""


def _read_motion(p: Path, parser: _Parser, lines, frames: int, columns: int, keep: int, fill) -> None:
    """Read the motion and pass it on as ``fill(rows, first_frame)``, ``rows`` ``(m, columns)`` for at most
    :data:`MOTION_CHUNK` frames at a time, for the first ``keep`` frames. A frame may wrap over several lines,
    but a line never holds values of two frames: that is a joint whose channel count does not match.

    Frames that are one line each (the usual layout) are converted :data:`ROWS_AT_ONCE` at a time; a problem
    among them is found again line by line, so that the error names the first bad line as a frame-by-frame
    read would."""
    motion = np.empty((min(keep, MOTION_CHUNK), columns))
    frame, filled = 0, 0
    pending = parser.pending[::-1]
    parser.pending = []
    number = parser.line
    held: list[list[str]] = []  # whole-line frames not yet converted, the last ending at ``frame``
    held_lines: list[int] = []

    def flush() -> None:
        if not held:
            return
        first = frame - len(held)
        try:
            block = np.array([v for values in held for v in values], dtype=np.float64).reshape(len(held), columns)
        except ValueError:
            block = None
        if block is None or not np.all(np.isfinite(block)) or np.any(np.abs(block) > MAX_ABS_VALUE):
            for k, (values, line) in enumerate(zip(held, held_lines, strict=True)):
                _motion_row(p, values, line, first + k)  # raises at the first bad line
        at = first % MOTION_CHUNK
        motion[at : at + len(held)] = block
        held.clear(), held_lines.clear()

    while True:
        if pending:
            values, pending = pending, []
        else:
            raw = next(lines, None)
            if raw is None:
                break
            number += 1
            values = raw.split()
            if not values:
                continue
        if frame >= frames:
            flush()
            raise InputError(p, f"line {number}: values after the {frames} frames declared: a joint's channel "
                                f"count does not match the motion")  # fmt: skip
        if filled + len(values) > columns:
            flush()
            raise InputError(p, f"line {number}: {filled + len(values) - columns} values more than the {columns} "
                                f"channels the hierarchy declares, in frame {frame}: a joint's channel count does "
                                f"not match the motion")  # fmt: skip
        if frame < keep:
            if filled == 0 and len(values) == columns:
                held.append(values), held_lines.append(number)
            else:
                flush()
                motion[frame % MOTION_CHUNK, filled : filled + len(values)] = _motion_row(p, values, number, frame)
        filled += len(values)
        if filled == columns:
            frame, filled = frame + 1, 0
            if len(held) == ROWS_AT_ONCE:
                flush()
            if frame <= keep and (frame % MOTION_CHUNK == 0 or frame == keep):
                flush()
                rows = (frame - 1) % MOTION_CHUNK + 1
                fill(motion[:rows], frame - rows)
    flush()
    if frame < frames:
        got = frame + filled / columns
        raise InputError(p, f"truncated motion: {frames} frames of {columns} channels declared, found "
                            f"{got:.4g} frames")  # fmt: skip


def _motion_row(p: Path, values: list[str], number: int, frame: int) -> np.ndarray:
    """The numbers of one line of motion (line ``number``, in frame ``frame``), or the error that says what is
    wrong with them."""
    try:
        row = np.array(values, dtype=np.float64)
    except ValueError:
        bad = next(v for v in values if not _is_number(v))
        raise InputError(p, f"line {number}: motion holds a value that is not a number: {bad!r}") from None
    if not np.all(np.isfinite(row)):
        raise InputError(p, f"line {number}: motion frame {frame} holds NaN or infinite values")
    if np.any(np.abs(row) > MAX_ABS_VALUE):
        raise InputError(p, f"line {number}: motion frame {frame} holds a value beyond +-{MAX_ABS_VALUE:g}")
    return row


def guess_meters_per_unit(height_units: float) -> float:
    """The common BVH unit that makes a skeleton of this height closest to 1.7 m."""
    if height_units <= 0:
        return 0.01
    return min(COMMON_UNITS.values(), key=lambda m: abs(np.log(height_units * m / 1.7)))


TABLE_FRAMES = 16_384
"""A BVH of more frames (and no scale channels) is held as its motion table (:class:`MotionTable`): ``C`` float64
values a frame (96 for a CMU clip's 31 joints: 768 bytes, where its ``(J, 7)`` poses take 1,736), the values as
read, so that every pose decoded from it is the one :func:`read_bvh_units` would hold."""


def _poses(joints: list[_Joint], motion: np.ndarray, trans: np.ndarray, rots: np.ndarray, scales) -> None:
    """The local poses of the motion rows ``motion`` ``(m, C)`` (degrees and file units) into ``trans``
    ``(m, J, 3)`` (holding the joints' offsets: the position channels replace theirs), ``rots`` ``(m, J, 4)`` and,
    when not ``None``, ``scales`` ``(m, J, 3)``."""
    f = len(motion)
    for k, j in enumerate(joints):
        for c in (c for c in j.channels if c.endswith("position")):
            trans[:, k, "XYZ".index(c[0])] = motion[:, j.first_column + j.channels.index(c)]
        for c in (c for c in j.channels if c.endswith("scale")):
            scales[:, k, "XYZ".index(c[0])] = motion[:, j.first_column + j.channels.index(c)]
        rot = [c for c in j.channels if c.endswith("rotation")]
        if rot:
            order = "".join(c[0] for c in rot)
            angles = np.radians(motion[:, [j.first_column + j.channels.index(c) for c in rot]])
            if len(rot) < 3:
                order += "".join(a for a in "XYZ" if a not in order)[: 3 - len(rot)]
                angles = np.concatenate([angles, np.zeros((f, 3 - len(rot)))], axis=1)
            rots[:, k] = euler_to_quat(angles, order)


class _Clip:
    """The animation being filled from the motion, a chunk of frames at a time: ``(F, J, 3)`` translations
    (file units until :meth:`finish`) and ``(F, J, 4)`` rotations, never the whole motion table; or, for more than
    :data:`TABLE_FRAMES` frames without scale channels, the motion table ``(F, C)`` alone."""

    def __init__(self, joints: list[_Joint], frames: int, columns: int) -> None:
        self.joints, self.frames = joints, frames
        scaled = any(c.endswith("scale") for j in joints for c in j.channels)
        self.table = np.empty((frames, columns)) if frames > TABLE_FRAMES and not scaled else None
        if self.table is None:
            offsets = np.stack([j.offset for j in joints])
            self.trans = np.broadcast_to(offsets, (frames, len(joints), 3)).copy()
            self.rots = quat_identity((frames, len(joints)))
        self.scales = np.ones((frames, len(joints), 3)) if scaled else None

    def fill(self, motion: np.ndarray, start: int) -> None:
        """Frames ``start .. start + len(motion)`` from their motion rows ``(m, C)``, degrees and file units."""
        part = slice(start, start + len(motion))
        if self.table is not None:
            self.table[part] = motion
            return
        _poses(
            self.joints, motion, self.trans[part], self.rots[part], None if self.scales is None else self.scales[part]
        )

    def finish(self, path: Path, frame_time: float, mpu: float | None) -> tuple[Animation, float]:
        joints = self.joints
        n, f = len(joints), self.frames
        parents = [j.parent for j in joints]
        offsets = np.stack([j.offset for j in joints])
        names = [j.name for j in joints]
        valid = [usd_joint_name(nm) for nm in names]
        skel_units = Skeleton.from_offsets(_unique_siblings(valid, parents), parents, offsets)
        if mpu is None:
            mpu = guess_meters_per_unit(_height(skel_units))
        if not (np.isfinite(mpu) and mpu > 0):
            raise InputError(path, f"meters per unit must be a positive finite number, got {mpu}")
        tall = _height(skel_units) * mpu
        if tall > 0 and not MIN_HEIGHT_M <= tall <= MAX_HEIGHT_M:
            raise InputError(path, f"at {mpu:g} metres per unit the skeleton is {tall:.3g} m tall; give a --meters-"
                                   f"per-unit that makes it {MIN_HEIGHT_M:g} to {MAX_HEIGHT_M:g} m")  # fmt: skip
        up = guess_up_axis(skel_units)
        skeleton = Skeleton(skel_units.joint_paths, skel_units.parents, offsets * mpu, quat_identity((n,)),
                            skeleton_to_world=up_axis_matrix(up), meters_per_unit=1.0, up_axis=up,
                            prim_path="/Root/Skeleton", joint_names=tuple(names))  # fmt: skip
        rate = 1.0 / frame_time
        tcps = float(round(rate)) if abs(rate - round(rate)) < 1e-3 * rate else rate
        time_codes = np.arange(f, dtype=np.float64)
        if self.table is not None:
            return MotionTable(skeleton, joints, self.table, float(mpu), time_codes, tcps), float(mpu)
        self.trans *= mpu
        if self.scales is not None and not np.allclose(self.scales, 1.0, rtol=0, atol=1e-6):
            self.trans = bake_joint_scales(path, "the motion", names, skeleton.parents, self.trans, self.scales)
        return Animation(skeleton, self.trans, self.rots, time_codes, tcps), float(mpu)


class MotionTable(Animation):
    """A long BVH clip (:data:`TABLE_FRAMES`) held as its file's motion table: ``table`` ``(F, C)`` float64, the
    channel values as read (degrees and file units), and ``meters_per_unit``. :meth:`at` (a piece of the clip) and
    :meth:`in_memory` (all of it) decode the frames asked for into an :class:`Animation` that holds them, the same
    values :func:`read_bvh_units` gives a short clip; ``translations`` and ``rotations`` decode the whole clip on
    each use (kept by no one: call :meth:`in_memory` to keep them), and world poses are computed piece by piece
    (:func:`retarget.skeleton.pose_in_chunks`)."""

    def __init__(self, skeleton: Skeleton, joints: list[_Joint], table: np.ndarray, meters_per_unit: float,
                 time_codes: np.ndarray, time_codes_per_second: float) -> None:  # fmt: skip
        for name, value in (("skeleton", skeleton), ("_joints", joints), ("table", table),
                            ("meters_per_unit", meters_per_unit), ("time_codes", time_codes),
                            ("time_codes_per_second", float(time_codes_per_second))):  # fmt: skip
            object.__setattr__(self, name, value)

    def __repr__(self) -> str:
        return f"MotionTable({self.num_frames} frames of {self.skeleton.num_joints} joints)"

    translations = property(lambda self: self._decode(slice(None))[0], doc="``(F, J, 3)`` metres, decoded.")
    rotations = property(lambda self: self._decode(slice(None))[1], doc="``(F, J, 4)`` xyzw, decoded.")
    num_frames = property(lambda self: len(self.table))

    def _decode(self, frames: slice | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(translations (n, J, 3) metres, rotations (n, J, 4))`` of the frames picked."""
        rows = self.table[frames]
        offsets = np.stack([j.offset for j in self._joints])
        trans = np.broadcast_to(offsets, (len(rows), len(offsets), 3)).copy()
        rots = quat_identity((len(rows), len(offsets)))
        _poses(self._joints, rows, trans, rots, None)
        trans *= self.meters_per_unit
        return trans, rots

    def at(self, frames: slice | np.ndarray) -> Animation:
        """The frames picked by a slice or an index array, decoded (see :meth:`Animation.at`)."""
        return Animation(self.skeleton, *self._decode(frames), self.time_codes[frames], self.time_codes_per_second)

    def in_memory(self) -> Animation:
        """The whole clip decoded, as an :class:`Animation` that holds its poses."""
        return self.at(slice(None))

    def _chunked(self, space: str) -> bool:
        return True

    def _world(self, space: str) -> tuple[np.ndarray, bool]:
        return self.in_memory()._world(space)[0], False


def _unique_siblings(names: list[str], parents: list[int]) -> list[str]:
    """``names`` with a number added where two children of one joint would get the same path."""
    seen: set[tuple[int, str]] = set()
    out = []
    for nm, p in zip(names, parents, strict=True):
        unique, k = nm, 2
        while (p, unique) in seen:
            unique, k = f"{nm}_{k}", k + 1
        seen.add((p, unique))
        out.append(unique)
    return out


def guess_up_axis(skeleton: Skeleton) -> str:
    """``"Z"`` when the rest skeleton stands along Z (its Z extent more than twice its Y extent: a Z-up
    exporter's biped), else ``"Y"`` (a Y-up biped, and a Y-up quadruped, longer along Z than tall but not
    twice as long)."""
    pos = skeleton.rest_positions()
    extent = pos.max(axis=0) - pos.min(axis=0)
    return "Z" if extent[2] > 2.0 * extent[1] else "Y"


def _height(skeleton: Skeleton) -> float:
    """Rest height (largest extent, as BVH files may lie on their side), in file units."""
    pos = skeleton.rest_positions()
    return float(np.max(pos.max(axis=0) - pos.min(axis=0)))
