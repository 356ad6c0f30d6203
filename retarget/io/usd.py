"""Reading and writing UsdSkel. The only module that imports ``pxr``.

USD stores row-vector matrices (``p' = p M``) in the file's own units and up axis. Everything that leaves this
module is column-vector, in metres, with ``Skeleton.skeleton_to_world`` carrying the prim transforms and the
up-axis change into the library's Y-up world (``Animation.skeleton_to_world``, per frame, when those prims are
animated); everything written goes back to the target file's units. Animations are read where and as UsdSkel
evaluates them (see :func:`sample_times`).
"""

from __future__ import annotations

import contextlib
import os
import sys
import warnings
from pathlib import Path

import numpy as np

from retarget.animation import Animation
from retarget.errors import InputError, OutputError, RetargetError
from retarget.io import composed_files as composed_files  # the format-neutral one, for this module's users
from retarget.io.asset import (
    AssetInfo,
    SkelAsset,
    UnitsWarning,
    bake_joint_scales,
    check_input_file,
    cumulative_scales,
)
from retarget.io.formats import extensions, is_a
from retarget.mesh import SkinnedMesh
from retarget.outputs import (
    OutputSet,
    check_output_path,
    final_name,
    owner,
    partial_folder,
    staging,
    write_bytes_atomic,
)
from retarget.rotations import matrix_to_quat, quat_normalize, transform_from_parts
from retarget.skeleton import Skeleton, up_axis_matrix

USD_EXTENSIONS = extensions(name="usd")


def is_package(path: str | os.PathLike) -> bool:
    """Whether ``path`` names a USD package (a ``.usdz``, by :mod:`retarget.io.formats`)."""
    return is_a(path, name="usd", package=True)


def _pxr():
    from retarget.timings import phase

    # the first USD call of the process imports usd-core (~0.15 s): an import, in --timings
    with phase("imports") if "pxr.UsdSkel" not in sys.modules else contextlib.nullcontext():
        from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdSkel, Vt

    return Gf, Sdf, Tf, Usd, UsdGeom, UsdSkel, Vt


MAX_METRES = 1e6
"""Largest distance (metres) a rest pose, an animation or a transform above a skeleton may hold."""
MAX_TIME_CODES_PER_SECOND = 1e6
WRITE_CHUNK = 4096
"""Frames of an animation converted to USD's float types at a time when it is written."""


def quiet_usd(fn):
    """Run ``fn`` with USD's own diagnostics (the ``Warning: in SdfPath at line ...`` lines USD prints on
    stderr) trapped and dropped: what matters reaches the user as this module's one-line errors. With
    ``RETARGET_DEBUG=1`` they are printed as usual."""
    import functools

    @functools.wraps(fn)
    def quiet(*args, **kwargs):
        if os.environ.get("RETARGET_DEBUG", "").strip() not in ("", "0"):
            return fn(*args, **kwargs)
        _, _, Tf, *_ = _pxr()
        with Tf.DiagnosticTrap() as trap:
            try:
                return fn(*args, **kwargs)
            finally:
                trap.ClearWarnings()
                trap.ClearStatuses()

    return quiet


_KEPT: list | None = None
"""The stages and layers read inside :func:`kept_layers`, held until it ends (``None`` outside one)."""


@contextlib.contextmanager
def kept_layers():
    """Within the block, every USD file read (:func:`open_stage`, :func:`layer_files`) stays open, so that
    reading it again finds its layers in usd-core's registry instead of parsing the file again: a command
    reads its target to check its outputs, to retarget onto it, to write over it and to validate the output
    (the bundled character: 20 ms of parsing each). For one command's span, when the files do not change
    (usd-core would not see it); nothing here edits a layer it reads. A block inside another is the outer one."""
    global _KEPT
    if _KEPT is not None:
        yield
        return
    _KEPT = []
    try:
        yield
    finally:
        _KEPT = None


@quiet_usd
def open_stage(path: str | os.PathLike):
    """Open a USD stage, turning every failure into an :class:`InputError` naming the file."""
    _, _, Tf, Usd, *_ = _pxr()
    p = Path(path)
    check_input_file(p, "USD")
    if p.suffix.lower() not in USD_EXTENSIONS:
        raise InputError(p, f"not a USD file (expected one of {', '.join(USD_EXTENSIONS)})")
    try:
        stage = Usd.Stage.Open(str(p), Usd.Stage.LoadAll)
    except Tf.ErrorException as exc:
        raise InputError(p, f"not a readable USD file ({_tf_reason(exc)})") from None
    if stage is None:
        raise InputError(p, "not a readable USD file")
    if _KEPT is not None:
        _KEPT.append(stage)
    return stage


def _tf_reason(exc: Exception) -> str:
    """The message of the most telling error in a Tf.ErrorException, without USD's source locations: the
    parser's (``file:line:column: invalid value for field ...``) when there is one, else the first."""
    import re

    messages = []
    for part in re.split(r"\n\s*Error in ", str(exc)):
        m = re.search(r" : '(.*)'\s*$", part, flags=re.S)
        if m:
            messages.append(" ".join(m.group(1).split()))
    if not messages:
        return " ".join(str(exc).split())[:200]
    located = [m for m in messages if re.search(r":\d+:\d+: ", m)]
    reason = (located or messages)[0]
    return re.sub(r"^.*?:(\d+):(\d+): ", r"line \1, column \2: ", reason)[:200]


def stage_info(stage) -> AssetInfo:
    _, _, _, _, UsdGeom, _, _ = _pxr()
    return AssetInfo(
        up_axis=str(UsdGeom.GetStageUpAxis(stage)),
        up_axis_authored=stage.HasAuthoredMetadata("upAxis"),
        meters_per_unit=float(UsdGeom.GetStageMetersPerUnit(stage)),
        meters_per_unit_authored=stage.HasAuthoredMetadata("metersPerUnit"),
        time_codes_per_second=float(stage.GetTimeCodesPerSecond()),
        time_codes_per_second_authored=stage.HasAuthoredMetadata("timeCodesPerSecond")
        or stage.HasAuthoredMetadata("framesPerSecond"),
        start_time_code=float(stage.GetStartTimeCode()),
        end_time_code=float(stage.GetEndTimeCode()),
    )


def find_skeletons(stage) -> list[str]:
    """Paths of every Skeleton prim on the stage, in traversal order."""
    _, _, _, Usd, _, UsdSkel, _ = _pxr()
    return [str(p.GetPath()) for p in stage.Traverse(Usd.TraverseInstanceProxies()) if p.IsA(UsdSkel.Skeleton)]


def _choose_skeleton(stage, path: Path, skeleton: str | None) -> str:
    found = find_skeletons(stage)
    if not found:
        raise InputError(path, "no UsdSkel Skeleton prim in this file")
    if skeleton is None:
        if len(found) > 1:
            raise InputError(path, f"{len(found)} skeletons, choose one of: {', '.join(found)} (with --source-"
                                   f"skeleton or --target-skeleton, or the config's skeleton = ...)")  # fmt: skip
        return found[0]
    if skeleton in found:
        return skeleton
    ends = [f for f in found if f.endswith("/" + skeleton.strip("/"))]
    if len(ends) == 1:
        return ends[0]
    if ends:
        raise InputError(path, f"skeleton {skeleton!r} could be any of {', '.join(ends)}: give its whole path")
    raise InputError(path, f"no skeleton {skeleton!r}; the file has: {', '.join(found)}")


def _matrices(vt_array) -> np.ndarray:
    """Vt.Matrix4dArray (row-vector) -> (N, 4, 4) column-vector float64."""
    return np.swapaxes(np.array(vt_array, dtype=np.float64).reshape(-1, 4, 4), -1, -2)


def _metric(m: np.ndarray, mpu: float) -> np.ndarray:
    """Express 4x4 transforms given in file units in metres (S M S^-1 with S = mpu)."""
    out = np.array(m, dtype=np.float64)
    out[..., :3, 3] *= mpu
    return out


def _warn_unauthored(path: Path, info: AssetInfo) -> None:
    missing = [
        f"{name} (using {value})"
        for name, value, ok in (
            ("upAxis", info.up_axis, info.up_axis_authored),
            ("metersPerUnit", info.meters_per_unit, info.meters_per_unit_authored),
        )
        if not ok
    ]
    if missing:
        warnings.warn(f"{path}: no authored {', '.join(missing)}", UnitsWarning, stacklevel=3)


def _read_skeleton(stage, skel_prim, path: Path, info: AssetInfo, time: float):
    """``(skeleton, unscaled)``: the skeleton, and when its rest pose scales joints (a root joint of scale 0.01
    over centimetres, say), their rest translations before that scale was folded in (``(J, 3)``, metres) and
    the scales (``(J, 3)``) for :func:`_read_animation`; else ``None``."""
    _, _, _, Usd, UsdGeom, UsdSkel, _ = _pxr()
    skel = UsdSkel.Skeleton(skel_prim)
    joints = skel.GetJointsAttr().Get()
    if not joints:
        raise InputError(path, f"skeleton {skel_prim.GetPath()} has no joints")
    joints = [str(j) for j in joints]
    where = f"skeleton {skel_prim.GetPath()}"
    _check_joint_paths(path, where, joints)
    topo = UsdSkel.Topology([*joints])
    ok, why = topo.Validate()
    if not ok:
        raise InputError(path, f"skeleton {skel_prim.GetPath()} has a broken joint hierarchy: {why}")
    parents = np.array(topo.GetParentIndices(), dtype=np.int64)
    n = len(joints)
    rest = skel.GetRestTransformsAttr().Get()
    bind = skel.GetBindTransformsAttr().Get()
    if rest is not None and len(rest) == n:
        local = _matrices(rest)
    elif bind is not None and len(bind) == n:
        world = _matrices(bind)
        if not np.all(np.isfinite(world)):
            raise InputError(path, f"{where} bindTransforms hold NaN or infinite values")
        local = world.copy()
        has_parent = parents >= 0
        dets = np.linalg.det(world[:, :3, :3])
        if np.any(np.abs(dets) < 1e-12):
            raise InputError(path, f"{where} bindTransforms of joint {joints[int(np.argmin(np.abs(dets)))]} "
                                   f"is singular (scaled to nothing)")  # fmt: skip
        local[has_parent] = np.linalg.inv(world[parents[has_parent]]) @ world[has_parent]
    else:
        raise InputError(path, f"skeleton {skel_prim.GetPath()} has neither restTransforms nor "
                                   f"bindTransforms for its {n} joints")  # fmt: skip
    if not np.all(np.isfinite(local)):
        raise InputError(path, f"skeleton {skel_prim.GetPath()} rest pose holds NaN or infinite values")
    order = _topological_order(parents)
    if not np.array_equal(order, np.arange(n)):
        raise InputError(path, f"skeleton {skel_prim.GetPath()} lists a joint before its parent")
    xf = UsdGeom.Xformable(skel_prim).ComputeLocalToWorldTransform(Usd.TimeCode(time))
    to_world = up_axis_matrix(info.up_axis) @ _metric(_matrices([xf])[0], info.meters_per_unit)
    _check_placement(path, where, to_world)
    to_world, scale = _without_scale(path, where, to_world)
    mpu = info.meters_per_unit * scale  # a scale above the skeleton is a unit of its own
    local = _metric(local, mpu)
    if np.any(np.abs(local[:, :3, 3]) > MAX_METRES):
        raise InputError(path, f"{where} rest pose places a joint more than {MAX_METRES:g} m away")
    names = skel.GetJointNamesAttr().Get()
    names = tuple(str(x) for x in names) if names is not None and len(names) == n else None
    trans, unscaled = local[:, :3, 3], None
    scales = np.linalg.norm(local[:, :3, :3], axis=1)  # each column's length: the joint's scale on that axis
    if not np.allclose(scales, 1.0, rtol=0, atol=1e-6):  # UsdSkel applies them: their effect is kept
        if np.any(scales < 1e-9):
            raise InputError(path, f"{where} rest pose scales a joint to nothing")
        unscaled = (trans, scales)
        local[:, :3, :3] /= scales[:, None, :]
        trans = bake_joint_scales(path, f"{where} rest pose", names or joints, parents, trans[None], scales[None])[0]
    return Skeleton(
        joint_names=names,
        joint_paths=tuple(joints),
        parents=parents,
        rest_translations=trans,
        rest_rotations=matrix_to_quat(local[:, :3, :3]),
        skeleton_to_world=to_world,
        meters_per_unit=mpu,
        up_axis=info.up_axis,
        prim_path=str(skel_prim.GetPath()),
    ), unscaled


def _check_joint_paths(path: Path, where: str, joints: list[str]) -> None:
    """Every joint a valid, relative USD path (``Hips/Spine``: no spaces, ``:`` or empty parts), none twice."""
    _, Sdf, *_ = _pxr()
    for j in joints:
        if not j or j.startswith("/") or not Sdf.Path.IsValidPathString(j) or not Sdf.Path(j).IsPrimPath():
            raise InputError(path, f"{where} has a joint {j!r} that is not a valid USD joint path "
                                   f"(letters, digits and _ separated by /)")  # fmt: skip
    if len(set(joints)) != len(joints):
        twice = next(j for j in joints if joints.count(j) > 1)
        raise InputError(path, f"{where} lists joint {twice!r} twice")


def _check_placement(path: Path, where: str, to_world: np.ndarray) -> None:
    """The transform above a skeleton (prim transforms, units, up axis; ``(4, 4)``, or ``(F, 4, 4)`` when they
    are animated) must be finite, not degenerate, not a mirror (which would swap left and right), and keep it
    within :data:`MAX_METRES` at every frame."""
    m = np.reshape(to_world, (-1, 4, 4))
    if not np.all(np.isfinite(m)):
        raise InputError(path, f"the transforms above {where} hold NaN or infinite values")
    if np.any(np.abs(m) > MAX_METRES):
        raise InputError(path, f"the transforms above {where} move or scale it beyond {MAX_METRES:g} m")
    dets = np.linalg.det(m[:, :3, :3])
    det = float(dets[np.argmin(np.abs(dets))])
    if abs(det) < 1e-12:
        raise InputError(path, f"the transforms above {where} scale it to nothing (determinant {det:g})")
    if np.any(dets < 0):
        raise InputError(path, f"the transforms above {where} mirror it (a negative scale); mirrored "
                               f"skeletons are not supported: apply the mirror to the joints instead")  # fmt: skip
    if np.any(np.abs(m[:, :3, 3]) > MAX_METRES) or np.abs(dets).max() > MAX_METRES**3:
        raise InputError(path, f"the transforms above {where} move or scale it beyond {MAX_METRES:g} m")


def _without_scale(path: Path, where: str, to_world: np.ndarray, scale: float | None = None):
    """``(rigid, scale)``: the transform above a skeleton (``(4, 4)`` or ``(F, 4, 4)``, checked by
    :func:`_check_placement`) split into a rotation and translation and the uniform scale it holds (a character
    exported in centimetres under a ``scale = 0.01``, say), which the reader folds into the skeleton's unit, as
    the solver and the goals take the skeleton's placement as rigid. ``scale`` given: the scale every frame
    must hold (that of the skeleton's placement). A non-uniform scale or a shear (which would bend the bones'
    angles) and a scale that changes over time are refused."""
    m = np.array(to_world, dtype=np.float64)
    rot = m[..., :3, :3]
    sv = np.linalg.svd(rot.reshape(-1, 3, 3), compute_uv=False)
    if np.any(sv.max(axis=1) > sv.min(axis=1) * (1 + 1e-5)):
        k = int(np.argmax(sv.max(axis=1) / sv.min(axis=1)))
        raise InputError(path, f"the transforms above {where} scale it unevenly (by {sv[k].min():.6g} to "
                               f"{sv[k].max():.6g} along different axes) or shear it; only a uniform scale is "
                               f"supported")  # fmt: skip
    scales = sv.mean(axis=1)
    s = float(scales[0]) if scale is None else scale
    if np.any(np.abs(scales - s) > 1e-5 * s):
        raise InputError(path, f"the transforms above {where} change its scale over time (from {s:.6g} to "
                               f"{float(scales[np.argmax(np.abs(scales - s))]):.6g}); an animated scale is not "
                               f"supported")  # fmt: skip
    if abs(s - 1.0) < 1e-9:
        return m, 1.0
    m[..., :3, :3] /= s
    return m, s


def _check_stage(path: Path, info: AssetInfo) -> None:
    """Stage metadata in range: metersPerUnit positive and finite, timeCodesPerSecond positive and sane."""
    mpu, tcps = info.meters_per_unit, info.time_codes_per_second
    if not (np.isfinite(mpu) and 1e-9 <= mpu <= MAX_METRES):
        raise InputError(path, f"metersPerUnit must be a positive number from 1e-09 to {MAX_METRES:g}, got {mpu:g}")
    if not (np.isfinite(tcps) and 0 < tcps <= MAX_TIME_CODES_PER_SECOND):
        raise InputError(path, f"timeCodesPerSecond must be positive and at most {MAX_TIME_CODES_PER_SECOND:g}, "
                               f"got {tcps:g}")  # fmt: skip


def _topological_order(parents: np.ndarray) -> np.ndarray:
    return np.argsort(np.where(parents < np.arange(len(parents)), 0, 1), kind="stable")


def _read_animation(stage, skel_prim, skeleton: Skeleton, path: Path, info: AssetInfo, unscaled=None):
    """The SkelAnimation bound to ``skel_prim``, sampled at :func:`sample_times` with USD's own interpolation
    (``attr.Get(time)``: what ``UsdSkel.AnimQuery`` returns), and the per-frame transform above the skeleton
    when prims above it (or the skeleton prim itself) are animated."""
    _, _, _, _, _, UsdSkel, _ = _pxr()
    binding = UsdSkel.BindingAPI(skel_prim)
    anim_prim = binding.GetInheritedAnimationSource()
    if not anim_prim or not anim_prim.IsA(UsdSkel.Animation):
        return None, ""
    anim = UsdSkel.Animation(anim_prim)
    anim_joints = anim.GetJointsAttr().Get()
    if not anim_joints:
        return None, ""
    anim_joints = [str(j) for j in anim_joints]
    if len(set(anim_joints)) != len(anim_joints):
        twice = next(j for j in anim_joints if anim_joints.count(j) > 1)
        raise InputError(path, f"animation {anim_prim.GetPath()} lists joint {twice!r} twice")
    index = {p: i for i, p in enumerate(skeleton.joint_paths)}
    unknown = [j for j in anim_joints if j not in index]
    if unknown:
        raise InputError(path, f"animation {anim_prim.GetPath()} names joints not in the skeleton: "
                                   f"{', '.join(unknown[:5])}")  # fmt: skip
    cols = np.array([index[j] for j in anim_joints], dtype=np.int64)
    attrs = {
        "t": anim.GetTranslationsAttr(),
        "r": anim.GetRotationsAttr(),
        "s": anim.GetScalesAttr(),
    }
    keys: set[float] = set()
    for a in attrs.values():
        if a and a.HasAuthoredValue():
            keys.update(a.GetTimeSamples())
    missing = [name for name, a in zip(("translations", "rotations", "scales"), attrs.values(), strict=True)
               if not (a and a.HasAuthoredValue())]  # fmt: skip
    if missing and len(missing) < 3:
        warnings.warn(f"{path}: animation {anim_prim.GetPath()} authors no {' or '.join(missing)}, so UsdSkel "
                      f"(and viewers) show the skeleton at rest; read here with the rest {' and '.join(missing)}",
                      UnitsWarning, stacklevel=4)  # fmt: skip
    xform_keys = _xform_time_samples(skel_prim)
    time_codes = sample_times(stage, keys | xform_keys)
    f, j = len(time_codes), skeleton.num_joints
    rest_t, rest_s = unscaled if unscaled is not None else (skeleton.rest_translations, np.ones((j, 3)))
    trans = np.broadcast_to(rest_t, (f, j, 3)).copy()
    rots = np.broadcast_to(skeleton.rest_rotations, (f, j, 4)).copy()
    scales = np.broadcast_to(rest_s, (f, j, 3)).copy()  # an unanimated joint keeps its rest scale
    mpu = skeleton.meters_per_unit  # the stage's unit times any scale above the skeleton
    for key, attr in attrs.items():
        if not (attr and attr.HasAuthoredValue()):
            continue
        for k, t in enumerate(time_codes):
            value = attr.Get(float(t))
            if value is None:
                continue
            arr = np.array(value, dtype=np.float64)
            if len(arr) != len(cols):
                raise InputError(path, f"animation {anim_prim.GetPath()} has {len(arr)} values for "
                                           f"{len(cols)} joints at time {t:g}")  # fmt: skip
            if key == "t":
                trans[k, cols] = arr * mpu
            elif key == "r":
                rots[k, cols] = arr
            else:
                scales[k, cols] = arr
    for name, arr in (("translations", trans), ("rotations", rots), ("scales", scales)):
        if not np.all(np.isfinite(arr)):
            frame = int(np.flatnonzero(~np.isfinite(arr).all(axis=(1, 2)))[0])
            raise InputError(path, f"animation {anim_prim.GetPath()} {name} hold NaN or infinite "
                                       f"values (time {time_codes[frame]:g})")  # fmt: skip
    if np.any(np.abs(trans) > MAX_METRES):
        raise InputError(path, f"animation {anim_prim.GetPath()} moves a joint more than {MAX_METRES:g} m")
    if np.any(np.abs(scales) > MAX_METRES) or np.any(np.abs(rots) > 1e150):
        raise InputError(path, f"animation {anim_prim.GetPath()} holds scales or rotations out of range")
    norms = np.linalg.norm(rots, axis=-1)
    if np.any(norms < 1e-6):
        fk, jk = np.argwhere(norms < 1e-6)[0]
        raise InputError(path, f"animation {anim_prim.GetPath()} has a zero quaternion at time "
                                   f"{time_codes[fk]:g}, joint {skeleton.joint_paths[jk]}")  # fmt: skip
    if not np.allclose(scales, 1.0, rtol=0, atol=1e-6):  # UsdSkel applies them: their effect is kept
        trans = bake_joint_scales(path, f"animation {anim_prim.GetPath()}", skeleton.names, skeleton.parents, trans,
                                  scales)  # fmt: skip
    to_world = _skeleton_to_world(skel_prim, info, time_codes) if xform_keys else None
    if to_world is not None:
        _check_placement(path, f"skeleton {skel_prim.GetPath()}", to_world)
        to_world, _ = _without_scale(path, f"skeleton {skel_prim.GetPath()}", to_world,
                                     skeleton.meters_per_unit / info.meters_per_unit)  # fmt: skip
    anim = Animation(skeleton, trans, quat_normalize(rots), time_codes, info.time_codes_per_second, None, to_world)
    return anim, str(anim_prim.GetPath())


MAX_SAMPLED_TIME_CODES = 1_000_000
"""Most time codes an animation is sampled at (about 11.5 hours at 24 per second)."""


def sample_times(stage, keys: set[float] | list[float]) -> np.ndarray:
    """The time codes at which UsdSkel (and a viewer playing the stage) evaluates an animation keyed at
    ``keys``: every time code of the stage's authored ``startTimeCode..endTimeCode`` (of the keys' span when
    the stage authors no range), or the keys within that span when they are denser than one per time code.
    ``[startTimeCode]`` when there are no keys (a pose authored as defaults). An :class:`InputError` when that
    would be more than :data:`MAX_SAMPLED_TIME_CODES` time codes (and more than the keys)."""
    keys = np.array(sorted(keys), dtype=np.float64)
    if stage.HasAuthoredTimeCodeRange() and stage.GetEndTimeCode() > stage.GetStartTimeCode():
        lo, hi = float(stage.GetStartTimeCode()), float(stage.GetEndTimeCode())
    elif len(keys):
        lo, hi = float(keys[0]), float(keys[-1])
    else:
        return np.array([float(stage.GetStartTimeCode())])
    if not (np.isfinite(hi - lo) and hi - lo < max(MAX_SAMPLED_TIME_CODES, len(keys))):
        raise InputError(f"the animation would be sampled at every time code from {lo:g} to {hi:g} (the stage's "
                         f"startTimeCode..endTimeCode); at most {MAX_SAMPLED_TIME_CODES} are read")  # fmt: skip
    grid = lo + np.arange(int(np.floor(hi - lo + 1e-9)) + 1)
    inside = keys[(keys >= lo) & (keys <= hi)]
    if len(inside) > len(grid):
        return np.union1d(inside, [lo, hi])
    return grid


def _xform_time_samples(prim) -> set[float]:
    """Time samples of the transform ops of ``prim`` and every prim above it whose transform varies in time
    (empty when nothing above the skeleton is animated)."""
    _, _, _, _, UsdGeom, _, _ = _pxr()
    out: set[float] = set()
    while prim and not prim.IsPseudoRoot():
        if prim.IsA(UsdGeom.Xformable) and UsdGeom.Xformable(prim).TransformMightBeTimeVarying():
            out.update(UsdGeom.Xformable(prim).GetTimeSamples())
        prim = prim.GetParent()
    return out


def _skeleton_to_world(skel_prim, info: AssetInfo, time_codes: np.ndarray) -> np.ndarray:
    """``(F, 4, 4)`` transform from the skeleton's space (metres) to the library's Y-up world at each time:
    the skeleton prim's local-to-world transform (what ``UsdSkel.SkeletonQuery.ComputeJointWorldTransforms``
    composes with an ``XformCache``), then the up-axis change."""
    _, _, _, Usd, UsdGeom, _, _ = _pxr()
    xf = UsdGeom.Xformable(skel_prim)
    m = _matrices([xf.ComputeLocalToWorldTransform(Usd.TimeCode(float(t))) for t in time_codes])
    return up_axis_matrix(info.up_axis) @ _metric(m, info.meters_per_unit)


def _read_meshes(stage, skel_prim, skeleton: Skeleton) -> tuple[list[SkinnedMesh], list[str]]:
    _, _, _, Usd, UsdGeom, UsdSkel, _ = _pxr()
    root = UsdSkel.Root.Find(skel_prim)
    if not root:
        return [], []
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.TraverseInstanceProxies())
    meshes, paths = [], []
    mpu = skeleton.meters_per_unit
    index = {p: i for i, p in enumerate(skeleton.joint_paths)}
    for binding in cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies()):
        if binding.GetSkeleton().GetPrim().GetPath() != skel_prim.GetPath():
            continue
        for skq in binding.GetSkinningTargets():
            prim = skq.GetPrim()
            if not prim.IsA(UsdGeom.Mesh):
                continue
            mesh = UsdGeom.Mesh(prim)
            pts = mesh.GetPointsAttr().Get()
            counts = mesh.GetFaceVertexCountsAttr().Get()
            idx = mesh.GetFaceVertexIndicesAttr().Get()
            if pts is None or counts is None or idx is None or len(pts) == 0:
                continue
            pts = np.array(pts, dtype=np.float64)
            gb = _matrices([skq.GetGeomBindTransform()])[0]
            pts = pts @ gb[:3, :3].T + gb[:3, 3]
            ji, jw = skq.ComputeJointInfluences()
            k = skq.GetNumInfluencesPerComponent()
            ji = np.array(ji, dtype=np.int64).reshape(-1, k)
            jw = np.array(jw, dtype=np.float64).reshape(-1, k)
            order = skq.GetJointOrder()
            if order:
                remap = np.array([index.get(str(j), 0) for j in order], dtype=np.int64)
                ji = remap[ji]
            if skq.IsRigidlyDeformed() or len(ji) == 1:
                ji = np.broadcast_to(ji[:1], (len(pts), k))
                jw = np.broadcast_to(jw[:1], (len(pts), k))
            jw = jw / np.maximum(jw.sum(axis=1, keepdims=True), 1e-12)
            meshes.append(SkinnedMesh(prim.GetName(), pts * mpu, np.array(counts), np.array(idx), ji, jw))
            paths.append(str(prim.GetPath()))
    return meshes, paths


@quiet_usd
def read_asset(path: str | os.PathLike, skeleton: str | None = None, *, warn_units: bool = True) -> SkelAsset:
    """Read one skeleton, its bound animation (if any) and the meshes skinned to it.

    Args:
        path: a ``.usd``, ``.usda``, ``.usdc`` or ``.usdz`` file.
        skeleton: the Skeleton prim's path (or a unique trailing part of it); needed when the file has several.
        warn_units: emit :class:`UnitsWarning` when ``upAxis`` or ``metersPerUnit`` is not authored.
    """
    p = Path(path)
    stage = open_stage(p)
    info = stage_info(stage)
    _check_stage(p, info)
    if warn_units:
        _warn_unauthored(p, info)
    skel_path = _choose_skeleton(stage, p, skeleton)
    prim = stage.GetPrimAtPath(skel_path)
    try:
        skel, unscaled = _read_skeleton(stage, prim, p, info, info.start_time_code)
        anim, anim_path = _read_animation(stage, prim, skel, p, info, unscaled)
    except InputError as exc:
        raise exc.in_file(p) from None
    except RetargetError as exc:
        raise InputError(p, str(exc)) from None
    meshes, mesh_paths = _read_meshes(stage, prim, skel)
    return SkelAsset(str(p), skel, anim, tuple(meshes), info, tuple(mesh_paths), anim_path)


def read_skeleton(path: str | os.PathLike, skeleton: str | None = None) -> Skeleton:
    """The skeleton (rest pose) of a UsdSkel file."""
    return read_asset(path, skeleton).skeleton


def read_animation(path: str | os.PathLike, skeleton: str | None = None) -> Animation:
    """The animation bound to a skeleton of a UsdSkel file; an error when it has none."""
    asset = read_asset(path, skeleton)
    if asset.animation is None:
        raise InputError(path, f"skeleton {asset.skeleton.prim_path} has no bound SkelAnimation")
    return asset.animation


def read(
    path: str | os.PathLike, skeleton: str | None = None, *, meters_per_unit: float | None = None,
    warn_units: bool = True,
) -> SkelAsset:  # fmt: skip
    """The format table's reader (:mod:`retarget.io.formats`): :func:`read_asset` (a USD file carries its own
    units: ``meters_per_unit`` is not used)."""
    return read_asset(path, skeleton, warn_units=warn_units)


def read_all(path: str | os.PathLike, *, meters_per_unit: float | None = None, warn_units: bool = True):
    """Every skeleton of a USD file, as one :class:`SkelAsset` each, in stage order; an error when it has none."""
    found = find_skeletons(open_stage(path))
    if not found:
        raise InputError(path, "no UsdSkel Skeleton prim in this file")
    return [read_asset(path, s, warn_units=warn_units) for s in found]


# --- writing -------------------------------------------------------------------------------------------------


def check_output(out: Path, inputs: tuple[str | os.PathLike, ...]) -> None:
    """Refuse an output that is not USD, would overwrite an input, or whose folder is missing or read-only."""
    check_output_path(out, inputs, USD_EXTENSIONS)


class PackagingWarning(UserWarning):
    """An asset path the output names is left as a reference, neither copied beside the output nor packaged
    into a ``.usdz``: it is not one of the target's own files (inside the target's folder or its own ``.usdz``)."""


@quiet_usd
def layer_files(path: str | os.PathLike) -> tuple[Path, ...]:
    """The files a USD file is made of: its own, and every layer it sublayers or references (transitively), as
    real paths; for a command's outputs, which must never replace any of them. Empty for a file usd-core cannot
    open (its own reader then says why)."""
    _, Sdf, *_ = _pxr()
    from pxr import UsdUtils

    try:
        layers, _, _ = UsdUtils.ComputeAllDependencies(Sdf.AssetPath(str(path)))
    except Exception:  # noqa: BLE001 - an unreadable file is refused by the reader, with its reason
        return ()
    if _KEPT is not None:
        _KEPT.extend(layers)
    found = []
    for layer in layers:
        real = getattr(layer, "realPath", "") or ""
        if real and "[" not in real:  # a layer inside a package (x.usdz[y.usdc]) is the package itself
            found.append(Path(real))
    return tuple(found)


def localize_assets(layer, target: Path, out: Path) -> dict[str, tuple[Path, str | None]]:
    """Rewrite the asset paths of ``layer`` (the flattened output) so that the output still resolves when its
    folder is moved, and return the files to put beside it: ``{path relative to the output's folder (or the
    package root, for a .usdz output): (file, member of that .usdz or None)}``. ``out`` is the output's final
    name (for its folder, its kind and messages).

    Packaging rule: only the target asset's own dependencies are taken: regular files inside the target's
    folder (or its subfolders), and members of the target itself when it is a ``.usdz``. For a
    ``.usda``/``.usdc``/``.usd`` output they go into ``TARGETNAME_assets/`` beside it (a file already inside the
    output's folder is referred to where it is); for a ``.usdz`` output into the package. Any other path
    (``/etc/passwd``, ``../secret.txt``, a symlink leading out, a URL, a member of another package) is left as
    it is, as a reference, never read or copied, and named in a :class:`PackagingWarning`.
    """
    from pxr import Ar, UsdUtils

    base = Path(os.path.realpath(target.parent))
    package = Path(os.path.realpath(target)) if is_package(target) else None
    out_dir = Path(os.path.realpath(out.parent))
    usdz = is_package(out)
    prefix = "" if usdz else f"{target.stem}_assets/"
    files: dict[str, tuple[Path, str | None]] = {}
    refused: list[str] = []

    def place(asset: str) -> str:
        if not asset:
            return asset
        member = None
        where = asset
        if Ar.IsPackageRelativePath(asset):
            where, member = Ar.SplitPackageRelativePathOuter(asset)
            if Ar.IsPackageRelativePath(member) or package is None:
                refused.append(asset)
                return asset
        path = Path(where) if os.path.isabs(where) else base / where
        real = Path(os.path.realpath(path))
        if member is not None:
            own = real == package and ".." not in Path(member).parts and not os.path.isabs(member)
            rel = Path(member).as_posix() if own else None
        else:
            own = real.is_relative_to(base) and real.is_file() and real != package
            if own and not usdz and real.is_relative_to(out_dir):
                return "./" + real.relative_to(out_dir).as_posix()
            rel = real.relative_to(base).as_posix() if own else None
        if rel is None:
            refused.append(asset)
            return asset
        key = prefix + rel
        files[key] = (real, member)
        return f"./{key}"

    UsdUtils.ModifyAssetPaths(layer, place)
    if refused:
        shown = ", ".join(sorted(set(refused))[:5])
        warnings.warn(f"{out}: {len(set(refused))} asset path(s) that are not the target's own files left as "
                      f"references, not {'packaged' if usdz else 'copied'}: {shown}", PackagingWarning,
                      stacklevel=4)  # fmt: skip
    return files


def _copy_asset(source: tuple[Path, str | None], dest: Path) -> None:
    """Write a localized asset (a file, or a member of a .usdz) to ``dest`` through
    :func:`retarget.outputs.staging` (in place when ``dest`` is a staged name of an :class:`OutputSet`)."""
    import shutil
    import zipfile

    path, member = source
    dest.parent.mkdir(parents=True, exist_ok=True)
    if member is None:
        with staging(dest) as tmp:
            shutil.copyfile(path, tmp)
        return
    with zipfile.ZipFile(path) as z:
        write_bytes_atomic(dest, z.read(member))


def _atomic_export(layer_or_stage_export, out: Path, files: dict | None = None) -> None:
    """Export through :func:`retarget.outputs.staging` (a temporary sibling renamed over ``out``). ``files``
    (from :func:`localize_assets`) go into the package for a ``.usdz`` (see :func:`_package_usdz`), else beside
    ``out``, in the same :class:`OutputSet` as ``out`` (renamed with it, removed with it on failure; a set of
    its own when ``out`` is not in one)."""
    out = Path(out)
    outputs = owner(out)
    if outputs is None and files and not is_package(out):
        with OutputSet(force=True) as own:
            own.add(out, USD_EXTENSIONS)
            _export_staged(layer_or_stage_export, own.staged(out), files, own)
        return
    _export_staged(layer_or_stage_export, out, files or {}, outputs)


def _export_staged(layer_or_stage_export, out: Path, files: dict, outputs: OutputSet | None) -> None:
    _, _, Tf, _, _, _, _ = _pxr()
    usdz = is_package(out)
    final = final_name(out)
    with staging(out) as tmp:
        try:
            with partial_folder(out) if usdz else contextlib.nullcontext() as work:
                layer_path = Path(work) / f"{final.stem}.usdc" if usdz else tmp
                try:
                    ok = layer_or_stage_export(str(layer_path))
                except Tf.ErrorException as exc:
                    raise OutputError(f"{final}: could not write ({_tf_reason(exc)})") from None
                if not ok or not layer_path.exists():
                    raise OutputError(f"{final}: could not write (disk full or not writable?)")
                for rel, source in files.items():
                    _copy_asset(source, Path(work) / rel if usdz else outputs.attach(final.parent / rel))
                if usdz:
                    _package_usdz(layer_path, tmp, final)
        except OSError as exc:
            raise OutputError(f"{final}: could not write ({exc.strerror or exc})") from None


def _package_usdz(root_layer: Path, pkg: Path, out: Path) -> None:
    """Package ``root_layer`` (named after the output ``out``) and the files beside it as the ``.usdz`` ``pkg``.

    ``UsdUtils.ComputeAllDependencies`` lists what the layer needs; when all of it lies in the layer's own
    folder (the usual case: :func:`localize_assets` put the target's files there) the package is made by
    ``UsdUtils.CreateNewUsdzPackage``. When the layer also names paths left as references (not the target's
    own files), only the files of the layer's folder are zipped (``Sdf.ZipFileWriter``, root layer first):
    those paths are never read, resolved or copied.
    """
    _, Sdf, _, _, _, _, _ = _pxr()
    from pxr import UsdUtils

    work = Path(os.path.realpath(root_layer.parent))
    layers, assets, unresolved = UsdUtils.ComputeAllDependencies(Sdf.AssetPath(str(root_layer)))
    names = [x.realPath or x.identifier for x in layers] + [str(x) for x in assets]
    needed = [Path(os.path.realpath(n)) for n in names]
    inside = [p for p in needed if p.is_relative_to(work)]
    if not unresolved and len(inside) == len(needed):
        if not UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(root_layer)), str(pkg), root_layer.name):
            raise OutputError(f"{out}: could not write the usdz package")
        return
    writer = Sdf.ZipFileWriter.CreateNew(str(pkg))
    writer.AddFile(str(root_layer), root_layer.name)
    for path in sorted(p for p in inside if p != Path(os.path.realpath(root_layer))):
        writer.AddFile(str(path), path.relative_to(work).as_posix())
    if not writer.Save() or not pkg.is_file():
        raise OutputError(f"{out}: could not write the usdz package")


def _set_stage_metadata(stage, up_axis: str, mpu: float, animation: Animation | None) -> None:
    _, _, _, _, UsdGeom, _, _ = _pxr()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up_axis == "Z" else UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    if animation is not None:
        stage.SetTimeCodesPerSecond(animation.time_codes_per_second)
        stage.SetFramesPerSecond(animation.time_codes_per_second)
        stage.SetStartTimeCode(float(animation.time_codes[0]))
        stage.SetEndTimeCode(float(animation.time_codes[-1]))


def _author_animation(stage, anim_path: str, animation: Animation, mpu: float, rest_scales=None):
    """The SkelAnimation of ``animation`` at ``anim_path``, lengths in units of ``mpu`` metres. ``rest_scales``
    (``(J, 3)``, the target's rest joint scales, which the reader folded into its lengths): written as the
    joints' scales, with the translations below them unfolded, so that skinning (against bind transforms that
    hold those scales) stays the size it was."""
    _, Sdf, _, _, _, UsdSkel, Vt = _pxr()
    anim = UsdSkel.Animation.Define(stage, anim_path)
    anim.CreateJointsAttr(Vt.TokenArray(list(animation.skeleton.joint_paths)))
    ta, ra, sa = anim.CreateTranslationsAttr(), anim.CreateRotationsAttr(), anim.CreateScalesAttr()
    # USD's floats and half floats, WRITE_CHUNK frames at a time: a long clip's whole float32 copies are never made,
    # and a clip whose scales do not change (none, or the target's rest scales) shares one array over all samples
    f, shape = animation.num_frames, animation.translations.shape[1:]
    below_scaled, folded = None, None
    if rest_scales is not None:
        parents = animation.skeleton.parents
        cumulative = cumulative_scales(parents, rest_scales.mean(axis=-1)[None])[0]
        below_scaled = np.flatnonzero(parents >= 0)
        folded = cumulative[parents[below_scaled]][:, None].astype(np.float32)
        constant = Vt.Vec3hArray.FromNumpy(np.ascontiguousarray(np.broadcast_to(rest_scales, shape), np.float16))
    elif animation.scales is None:
        constant = Vt.Vec3hArray.FromNumpy(np.ones(shape, np.float16))
    else:
        constant = None

    def chunks():
        for start in range(0, f, WRITE_CHUNK):
            part = slice(start, start + WRITE_CHUNK)
            trans = (animation.translations[part] / mpu).astype(np.float32)
            if below_scaled is not None:
                trans[:, below_scaled] /= folded
            rots = animation.rotations[part].astype(np.float32)
            scales = None if constant is not None else animation.scales[part].astype(np.float16)
            yield start, trans, rots, scales

    for _, *arrays in chunks():  # everything checked before anything is authored
        for name, arr in zip(("translations", "rotations", "scales"), arrays, strict=True):
            if arr is not None and not np.all(np.isfinite(arr)):
                raise OutputError(f"the animation's {name} would hold NaN or infinite values (out of range for USD's "
                                  f"floats); nothing written")  # fmt: skip
    with Sdf.ChangeBlock():
        for start, trans, rots, scales in chunks():
            for k, t in enumerate(animation.time_codes[start : start + len(trans)]):
                tc = float(t)
                ta.Set(Vt.Vec3fArray.FromNumpy(trans[k]), tc)
                ra.Set(Vt.QuatfArray.FromNumpy(rots[k]), tc)
                sa.Set(constant if scales is None else Vt.Vec3hArray.FromNumpy(scales[k]), tc)
    return anim


def _named(out: Path, fn, *args):
    """``fn(*args)``, its :class:`OutputError` prefixed with the output's name."""
    try:
        return fn(*args)
    except OutputError as exc:
        raise OutputError(f"{final_name(out)}: {exc}") from None


def _skeleton_space_rest(skeleton: Skeleton) -> np.ndarray:
    return skeleton.rest_transforms(space="skeleton")


@quiet_usd
def write_asset(
    out: str | os.PathLike,
    skeleton: Skeleton,
    animation: Animation | None = None,
    meshes: tuple[SkinnedMesh, ...] | list[SkinnedMesh] = (),
    *,
    root_name: str = "Root",
    inputs: tuple[str | os.PathLike, ...] = (),
) -> Path:
    """Write a new UsdSkel asset: a SkelRoot with the skeleton, optional animation and skinned meshes.

    The file uses the skeleton's ``meters_per_unit`` and ``up_axis``; ``skeleton_to_world`` is assumed to be
    the pure up-axis change (prim transforms are not written). Written atomically.
    """
    _, Sdf, _, Usd, UsdGeom, UsdSkel, Vt = _pxr()
    out = Path(out)
    check_output(out, inputs)
    mpu = skeleton.meters_per_unit
    stage = Usd.Stage.CreateInMemory()
    _set_stage_metadata(stage, skeleton.up_axis, mpu, animation)
    root = UsdSkel.Root.Define(stage, f"/{root_name}")
    stage.SetDefaultPrim(root.GetPrim())
    skel_path = f"/{root_name}/Skeleton"
    skel = UsdSkel.Skeleton.Define(stage, skel_path)
    skel.CreateJointsAttr(Vt.TokenArray(list(skeleton.joint_paths)))
    skel.CreateJointNamesAttr(Vt.TokenArray(list(skeleton.names)))
    rest_local = transform_from_parts(skeleton.rest_translations / mpu, skeleton.rest_rotations)
    rest_world = _skeleton_space_rest(skeleton)
    rest_world[:, :3, 3] /= mpu
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray.FromNumpy(np.swapaxes(rest_local, -1, -2).copy()))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray.FromNumpy(np.swapaxes(rest_world, -1, -2).copy()))
    binding = UsdSkel.BindingAPI.Apply(skel.GetPrim())
    if animation is not None:
        anim = _named(out, _author_animation, stage, f"{skel_path}/Animation", animation, mpu)
        binding.CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    for mesh in meshes:
        _author_mesh(stage, f"/{root_name}/{mesh.name}", mesh, skel.GetPath(), mpu)
    _atomic_export(stage.GetRootLayer().Export, out)
    return out


def _author_mesh(stage, path: str, mesh: SkinnedMesh, skel_path, mpu: float) -> None:
    _, _, _, _, UsdGeom, UsdSkel, Vt = _pxr()
    m = UsdGeom.Mesh.Define(stage, path)
    pts = mesh.points / mpu
    m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    m.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(mesh.face_vertex_counts.astype(np.int32)))
    m.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(mesh.face_vertex_indices.astype(np.int32)))
    m.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    m.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([lo, hi]).astype(np.float32)))
    b = UsdSkel.BindingAPI.Apply(m.GetPrim())
    b.CreateSkeletonRel().SetTargets([skel_path])
    k = mesh.joint_indices.shape[1]
    b.CreateJointIndicesPrimvar(constant=False, elementSize=k).Set(
        Vt.IntArray.FromNumpy(mesh.joint_indices.reshape(-1).astype(np.int32))
    )
    b.CreateJointWeightsPrimvar(constant=False, elementSize=k).Set(
        Vt.FloatArray.FromNumpy(mesh.joint_weights.reshape(-1).astype(np.float32))
    )
    from pxr import Gf

    b.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))


LAYER_MODES = ("sublayer", "reference")
"""How a ``--layer`` output brings in the target: as a sublayer (every prim of the target, paths unchanged) or
as a reference to the target's root prim holding the skeleton (that prim only, under the same name)."""


def check_layer(out: str | os.PathLike, layer: str | None) -> None:
    """Refuse, before any work, a ``layer`` mode that is not one of :data:`LAYER_MODES` (``None``: a flattened
    output), a layer written as anything but USD, or as ``.usdz`` (a layer refers to the target outside the
    file)."""
    final = final_name(out)
    if layer is not None and not is_a(final, name="usd"):  # a robot's trajectory, say
        raise OutputError(f"{final}: --layer writes a USD layer over a USD target; this output is not USD")
    if layer is not None and layer not in LAYER_MODES:
        raise OutputError(f"{final}: layer mode must be one of {', '.join(LAYER_MODES)}, got {layer!r}")
    if layer is not None and is_package(final):
        raise OutputError(f"{final}: a layer over the target refers to it outside the file; write .usda, .usdc or "
                          f".usd (or leave out --layer for a self-contained .usdz)")  # fmt: skip


@quiet_usd
def write_retargeted(
    out: str | os.PathLike,
    target_path: str | os.PathLike,
    animation: Animation,
    *,
    inputs: tuple[str | os.PathLike, ...] = (),
    anim_name: str = "RetargetedAnimation",
    layer: str | None = None,
) -> Path:
    """Write ``animation`` (metres, on the target's own skeleton) bound to the target asset's skeleton.

    Without ``layer``: the target flattened (its SkelRoot, skeleton, meshes, materials and skin bindings)
    with the animation added as a new SkelAnimation bound through ``skel:animationSource``; the target's
    files it names (textures, also those inside a ``.usdz`` target) are copied beside the output (see
    :func:`localize_assets`) or, for a ``.usdz`` output, into the package.

    With ``layer`` (one of :data:`LAYER_MODES`): a small layer holding only the SkelAnimation, an ``over`` on
    the target's skeleton setting ``skel:animationSource``, and the stage metadata, bringing in the target by
    its path relative to the output's folder; opened, it shows the target animated exactly as the flattened
    output does. Keep the two files' relative places when moving them.

    Either way the animation is written in the target's units and up axis, and the stage takes the
    animation's time codes and timeCodesPerSecond. Written atomically; an input is never overwritten.
    """
    _, Sdf, _, Usd, _, UsdSkel, _ = _pxr()
    out = Path(out)
    check_output(out, (target_path, *inputs))
    check_layer(out, layer)
    final = final_name(out)
    target = open_stage(target_path)
    skel_path = animation.skeleton.prim_path
    if not skel_path or not target.GetPrimAtPath(skel_path).IsA(UsdSkel.Skeleton):
        raise OutputError(f"{final}: the animation's skeleton {skel_path!r} is not in {target_path}")
    info = stage_info(target)
    if _xform_time_samples(target.GetPrimAtPath(skel_path)):
        warnings.warn(f"{target_path}: the transforms above skeleton {skel_path} are animated; the motion was "
                      f"solved against their placement at the first time code and they keep animating in {final}",
                      UserWarning, stacklevel=2)  # fmt: skip
    stage = Usd.Stage.CreateInMemory() if layer else Usd.Stage.Open(_flattened(target, animation))
    _set_stage_metadata(stage, info.up_axis, info.meters_per_unit, animation)
    parent = Sdf.Path(skel_path)
    anim_path = parent.AppendChild(anim_name)
    if layer is None and stage.GetPrimAtPath(anim_path):
        stage.RemovePrim(anim_path)
    _uninstance(target, stage, parent, target_path, final)
    skel_prim = stage.GetPrimAtPath(skel_path) if layer is None else stage.OverridePrim(skel_path)
    unit = animation.skeleton.meters_per_unit  # the stage's, times any scale above the skeleton (as read)
    _, unscaled = _read_skeleton(target, target.GetPrimAtPath(skel_path), Path(target_path), info, 0.0)
    rest_scales = None if unscaled is None else unscaled[1]
    anim = _named(out, _author_animation, stage, str(anim_path), animation, unit, rest_scales)
    UsdSkel.BindingAPI.Apply(skel_prim).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    if layer is None:
        written, files = stage.GetRootLayer(), localize_assets(stage.GetRootLayer(), Path(target_path), final)
    else:
        root = parent.GetPrefixes()[0]
        written, files = _layer_over(stage.GetRootLayer(), out, Path(target_path), root, layer), {}
        if layer == "sublayer" and target.GetRootLayer().defaultPrim:
            written.defaultPrim = target.GetRootLayer().defaultPrim  # the target's own, as sublayering keeps it
    _atomic_export(written.Export, out, files=files)
    return out


def _uninstance(target, stage, skel_path, target_path, final: Path) -> None:
    """Make the instances above the skeleton ``skel_path`` (an ``Sdf.Path``) of ``target`` not instanceable
    in ``stage`` (the flattened target, or the layer over it), with a warning: a skeleton inside an instance is
    the shared prototype's, which can be neither edited nor given an animation of its own (USD refuses to
    author below an instance, and ignores a layer's opinions there)."""
    instances = [p for p in skel_path.GetPrefixes()[:-1] if target.GetPrimAtPath(p).IsInstance()]
    for p in instances:
        prim = stage.GetPrimAtPath(p)
        (prim if prim and prim.IsInstance() else stage.OverridePrim(p)).SetInstanceable(False)
    if instances:
        warnings.warn(
            f"{target_path}: skeleton {skel_path} is inside the instance {instances[0]}, which {final} "
            f"makes not instanceable so that it can hold its own animation",
            UserWarning,
            stacklevel=3,
        )


def write(
    data, path: str | os.PathLike, *, target: str | os.PathLike | None = None, layer: str | None = None,
    inputs: tuple[str | os.PathLike, ...] = (),
) -> Path:  # fmt: skip
    """The format table's writer (:mod:`retarget.io.formats`): ``data`` (a :class:`~retarget.pipeline.Result`
    or an :class:`Animation`) to the USD file ``path``. With the USD ``target`` it came from, the target asset
    with the animation (:func:`write_retargeted`, or with ``layer`` a layer over it); without, a new asset of
    the animation's skeleton and the result's target meshes (:func:`write_asset`)."""
    animation = data if isinstance(data, Animation) else data.animation
    if target is None and layer is not None:
        raise OutputError(f"{final_name(path)}: a layer is written over the target file; none was given")
    if target is None:
        meshes = () if isinstance(data, Animation) else data.target_meshes
        return write_asset(path, animation.skeleton, animation, meshes, inputs=inputs)
    return write_retargeted(path, target, animation, inputs=inputs, layer=layer)


def _flattened(target, animation: Animation):
    """The target stage flattened, its own time samples (an animated transform, say) retimed as USD retimes a
    sublayer whose timeCodesPerSecond differs from the stage's, when the animation's rate is not the target's
    (so that the flattened output and a layer over the target show the same thing)."""
    _, Sdf, _, Usd, _, _, _ = _pxr()
    tcps = animation.time_codes_per_second
    if abs(target.GetTimeCodesPerSecond() - tcps) < 1e-9:
        return target.Flatten()
    root = Sdf.Layer.CreateAnonymous(".usda")
    root.timeCodesPerSecond = root.framesPerSecond = tcps
    root.subLayerPaths.append(target.GetRootLayer().identifier)
    flat = Usd.Stage.Open(root, Usd.Stage.LoadAll).Flatten()
    flat.defaultPrim = target.GetRootLayer().defaultPrim
    return flat


def _prim_specs(layer) -> list:
    """Every prim spec of an Sdf layer, parents first."""
    out, todo = [], list(layer.rootPrims)
    while todo:
        spec = todo.pop(0)
        out.append(spec)
        todo.extend(spec.nameChildren)
    return out


def _layer_over(authored, out: Path, target: Path, root: object, mode: str):
    """An anonymous copy of ``authored`` (the animation and the ``over``) that brings in ``target`` by its
    path relative to ``out``'s folder: as a sublayer, or as a reference on the root prim ``root`` (the prim
    that holds the skeleton, under the same name so that every path stays as in the target). Built with Sdf
    alone, so that the target is never composed (and never resolved) from the wrong folder while writing."""
    _, Sdf, *_ = _pxr()
    rel = os.path.relpath(os.path.abspath(target), os.path.abspath(out.parent or Path("."))).replace(os.sep, "/")
    rel = rel if rel.startswith("../") else f"./{rel}"
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.TransferContent(authored)
    animations = {p.path for p in _prim_specs(layer) if p.typeName == "SkelAnimation"}
    for spec in _prim_specs(layer):  # the target's prims are only overridden, never redefined
        if spec.path not in animations:
            spec.specifier = Sdf.SpecifierOver
    if mode == "sublayer":
        layer.subLayerPaths.append(rel)
    else:
        spec = layer.GetPrimAtPath(root)
        spec.specifier = Sdf.SpecifierDef
        spec.referenceList.Prepend(Sdf.Reference(rel, root))
    layer.defaultPrim = root.name
    return layer


def validate_output(out: str | os.PathLike, target: str | os.PathLike) -> tuple[list[str], list[str]]:
    """The :func:`validate` errors of an output split into those retargeting caused and those the target
    asset already has (the same validator, message and prim in both)."""
    inherited = {_unnamed(e, target) for e in validate(target)}
    found = validate(out)
    caused = [e for e in found if _unnamed(e, out) not in inherited]
    return caused, [e for e in found if e not in caused]


def _unnamed(message: str, path: str | os.PathLike) -> str:
    """A validation message with the file's own path taken out (``Stage with root layer <PATH> has no
    defaultPrim``), so that an output's message and its target's compare equal."""
    for name in sorted({os.path.realpath(path), os.path.abspath(path), str(path)}, key=len, reverse=True):
        message = message.replace(name, "<file>")
    return message


def validation_lines(out: str | os.PathLike, target: str | os.PathLike) -> list[str]:
    """What a command says about validating its output: nothing when it is clean, else one line for the
    issues retargeting caused and one for those that come from the target."""
    caused, inherited = validate_output(out, target)
    lines = []
    if caused:
        lines.append(f"{len(caused)} validation issue(s) in {out}: {caused[0]}")
    if inherited:
        lines.append(f"{len(inherited)} validation issue(s) from the target {target} (not from retargeting): "
                     f"{inherited[0]}")  # fmt: skip
    return lines


@quiet_usd
def validate(path: str | os.PathLike) -> list[str]:
    """Errors reported by every registered ``UsdValidation`` validator (empty when the file is clean)."""
    from pxr import UsdValidation

    stage = open_stage(path)
    reg = UsdValidation.ValidationRegistry()
    ctx = UsdValidation.ValidationContext(reg.GetOrLoadAllValidators())
    out = []
    for err in ctx.Validate(stage):
        if err.GetType() == UsdValidation.ValidationErrorType.Error:
            out.append(f"{err.GetName()}: {err.GetMessage()}")
    return out
