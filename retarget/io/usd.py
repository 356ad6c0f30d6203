"""Reading and writing UsdSkel. The only module that imports ``pxr``.

USD stores row-vector matrices (``p' = p M``) in the file's own units and up axis. Everything that leaves this
module is column-vector, in metres, with ``Skeleton.skeleton_to_world`` carrying the prim transforms and the
up-axis change into the library's Y-up world; everything written goes back to the target file's units.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from retarget.animation import Animation
from retarget.errors import InputError, OutputError, RetargetError
from retarget.mesh import SkinnedMesh
from retarget.outputs import check_output_path, final_name, partial_path, staging
from retarget.rotations import matrix_to_quat, quat_normalize, transform_from_parts
from retarget.skeleton import Skeleton, up_axis_matrix

USD_EXTENSIONS = (".usd", ".usda", ".usdc", ".usdz")


class UnitsWarning(UserWarning):
    """A stage does not author ``upAxis``, ``metersPerUnit`` or ``timeCodesPerSecond``; USD's fallback is used."""


@dataclass(frozen=True)
class StageInfo:
    """Stage-level metadata, with whether each value was authored or is USD's fallback."""

    up_axis: str
    up_axis_authored: bool
    meters_per_unit: float
    meters_per_unit_authored: bool
    time_codes_per_second: float
    time_codes_per_second_authored: bool
    start_time_code: float
    end_time_code: float


@dataclass(frozen=True, eq=False)
class SkelAsset:
    """One skeleton read from a file: the skeleton, its animation if bound, and the meshes skinned to it."""

    path: str
    skeleton: Skeleton
    animation: Animation | None
    meshes: tuple[SkinnedMesh, ...]
    info: StageInfo
    mesh_paths: tuple[str, ...] = field(default=())
    animation_path: str = ""


def _pxr():
    from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdSkel, Vt

    return Gf, Sdf, Tf, Usd, UsdGeom, UsdSkel, Vt


MAX_METRES = 1e6
"""Largest distance (metres) a rest pose, an animation or a transform above a skeleton may hold."""
MAX_TIME_CODES_PER_SECOND = 1e6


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


@quiet_usd
def open_stage(path: str | os.PathLike):
    """Open a USD stage, turning every failure into an :class:`InputError` naming the file."""
    _, _, Tf, Usd, *_ = _pxr()
    from retarget.io.bvh import check_input_file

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


def stage_info(stage) -> StageInfo:
    _, _, _, _, UsdGeom, _, _ = _pxr()
    return StageInfo(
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
            raise InputError(path, f"{len(found)} skeletons, choose one of: {', '.join(found)}")
        return found[0]
    if skeleton in found:
        return skeleton
    ends = [f for f in found if f.endswith("/" + skeleton.strip("/"))]
    if len(ends) == 1:
        return ends[0]
    raise InputError(path, f"no skeleton {skeleton!r}; the file has: {', '.join(found)}")


def _matrices(vt_array) -> np.ndarray:
    """Vt.Matrix4dArray (row-vector) -> (N, 4, 4) column-vector float64."""
    return np.swapaxes(np.array(vt_array, dtype=np.float64).reshape(-1, 4, 4), -1, -2)


def _metric(m: np.ndarray, mpu: float) -> np.ndarray:
    """Express 4x4 transforms given in file units in metres (S M S^-1 with S = mpu)."""
    out = np.array(m, dtype=np.float64)
    out[..., :3, 3] *= mpu
    return out


def _warn_unauthored(path: Path, info: StageInfo) -> None:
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


def _read_skeleton(stage, skel_prim, path: Path, info: StageInfo, time: float) -> Skeleton:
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
    mpu = info.meters_per_unit
    local = _metric(local, mpu)
    if np.any(np.abs(local[:, :3, 3]) > MAX_METRES):
        raise InputError(path, f"{where} rest pose places a joint more than {MAX_METRES:g} m away")
    xf = UsdGeom.Xformable(skel_prim).ComputeLocalToWorldTransform(Usd.TimeCode(time))
    to_world = up_axis_matrix(info.up_axis) @ _metric(_matrices([xf])[0], mpu)
    _check_placement(path, where, to_world)
    names = skel.GetJointNamesAttr().Get()
    return Skeleton(
        joint_names=tuple(str(x) for x in names) if names is not None and len(names) == n else None,
        joint_paths=tuple(joints),
        parents=parents,
        rest_translations=local[:, :3, 3],
        rest_rotations=matrix_to_quat(local[:, :3, :3]),
        skeleton_to_world=to_world,
        meters_per_unit=mpu,
        up_axis=info.up_axis,
        prim_path=str(skel_prim.GetPath()),
    )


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
    """The transform above a skeleton (prim transforms, units, up axis) must be finite, not degenerate, not a
    mirror (which would swap left and right), and keep it within :data:`MAX_METRES`."""
    if not np.all(np.isfinite(to_world)):
        raise InputError(path, f"the transforms above {where} hold NaN or infinite values")
    if np.any(np.abs(to_world) > MAX_METRES):
        raise InputError(path, f"the transforms above {where} move or scale it beyond {MAX_METRES:g} m")
    det = float(np.linalg.det(to_world[:3, :3]))
    if abs(det) < 1e-12:
        raise InputError(path, f"the transforms above {where} scale it to nothing (determinant {det:g})")
    if det < 0:
        raise InputError(path, f"the transforms above {where} mirror it (a negative scale); mirrored "
                               f"skeletons are not supported: apply the mirror to the joints instead")  # fmt: skip
    if np.any(np.abs(to_world[:3, 3]) > MAX_METRES) or abs(det) > MAX_METRES**3:
        raise InputError(path, f"the transforms above {where} move or scale it beyond {MAX_METRES:g} m")


def _check_stage(path: Path, info: StageInfo) -> None:
    """Stage metadata in range: metersPerUnit positive and finite, timeCodesPerSecond positive and sane."""
    mpu, tcps = info.meters_per_unit, info.time_codes_per_second
    if not (np.isfinite(mpu) and 1e-9 <= mpu <= MAX_METRES):
        raise InputError(path, f"metersPerUnit must be a positive number from 1e-09 to {MAX_METRES:g}, got {mpu:g}")
    if not (np.isfinite(tcps) and 0 < tcps <= MAX_TIME_CODES_PER_SECOND):
        raise InputError(path, f"timeCodesPerSecond must be positive and at most {MAX_TIME_CODES_PER_SECOND:g}, "
                               f"got {tcps:g}")  # fmt: skip


def _topological_order(parents: np.ndarray) -> np.ndarray:
    return np.argsort(np.where(parents < np.arange(len(parents)), 0, 1), kind="stable")


def _read_animation(stage, skel_prim, skeleton: Skeleton, path: Path, info: StageInfo):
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
    times: set[float] = set()
    for a in attrs.values():
        if a and a.HasAuthoredValue():
            times.update(a.GetTimeSamples())
    time_codes = np.array(sorted(times), dtype=np.float64)
    default_only = len(time_codes) == 0
    if default_only:
        time_codes = np.array([info.start_time_code])
    f, j = len(time_codes), skeleton.num_joints
    trans = np.broadcast_to(skeleton.rest_translations, (f, j, 3)).copy()
    rots = np.broadcast_to(skeleton.rest_rotations, (f, j, 4)).copy()
    scales = np.ones((f, j, 3))
    mpu = info.meters_per_unit
    for key, attr in attrs.items():
        if not (attr and attr.HasAuthoredValue()):
            continue
        for k, t in enumerate(time_codes):
            value = attr.Get() if default_only else attr.Get(float(t))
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
    has_scale = not np.allclose(scales, 1.0)
    return (
        Animation(
            skeleton, trans, quat_normalize(rots), time_codes, info.time_codes_per_second, scales if has_scale else None
        ),  # fmt: skip
        str(anim_prim.GetPath()),
    )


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
        skel = _read_skeleton(stage, prim, p, info, info.start_time_code)
        anim, anim_path = _read_animation(stage, prim, skel, p, info)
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


# --- writing -------------------------------------------------------------------------------------------------


def check_output(out: Path, inputs: tuple[str | os.PathLike, ...]) -> None:
    """Refuse an output that is not USD, would overwrite an input, or whose folder is missing or read-only."""
    check_output_path(out, inputs, USD_EXTENSIONS)


def _atomic_export(layer_or_stage_export, out: Path, dependencies_root: Path | None = None) -> None:
    """Export through :func:`retarget.outputs.staging` (a temporary sibling renamed over ``out``). A ``.usdz``
    is exported as ``.usdc`` first and packaged (see :func:`_package_usdz`)."""
    _, _, Tf, _, _, _, _ = _pxr()
    suffix = out.suffix.lower()
    out, final = Path(out), final_name(out)
    with staging(out) as tmp:
        layer_path = partial_path(tmp, ".usdc") if suffix == ".usdz" else tmp
        try:
            try:
                ok = layer_or_stage_export(str(layer_path))
            except Tf.ErrorException as exc:
                raise OutputError(f"{final}: could not write ({_tf_reason(exc)})") from None
            if not ok or not layer_path.exists():
                raise OutputError(f"{final}: could not write (disk full or not writable?)")
            if suffix == ".usdz":
                _package_usdz(layer_path, tmp, final, dependencies_root)
        except OSError as exc:
            raise OutputError(f"{final}: could not write ({exc.strerror or exc})") from None
        finally:
            if layer_path != tmp:
                layer_path.unlink(missing_ok=True)


class PackagingWarning(UserWarning):
    """An asset the output names is not packaged into a ``.usdz`` (it is outside the target's folder)."""


def _package_usdz(layer_path: Path, pkg: Path, out: Path, root: Path | None) -> None:
    """Package the exported layer ``layer_path`` as the ``.usdz`` ``pkg`` (named ``out`` for messages).

    Only the target asset's own dependencies are copied into the package: regular files inside the target's
    folder ``root`` (or its subfolders), whose asset paths are rewritten to their place in the package. Any
    other asset path (an absolute path elsewhere, ``../``, a symlink leading out, a URL) is left as it is, as
    a reference, and named in a :class:`PackagingWarning`; it is never read or copied.
    """
    _, Sdf, _, _, _, _, _ = _pxr()
    from pxr import UsdUtils

    layer = Sdf.Layer.FindOrOpen(str(layer_path))
    base = Path(os.path.realpath(root)) if root is not None else None
    packed: dict[str, Path] = {}
    refused: list[str] = []

    def place(asset: str) -> str:
        if not asset:
            return asset
        real = Path(os.path.realpath(asset)) if os.path.isabs(asset) else None
        inside = base is not None and real is not None and real.is_relative_to(base) and real.is_file()
        if not inside:
            refused.append(asset)
            return asset
        rel = real.relative_to(base).as_posix()
        packed[rel] = real
        return rel

    UsdUtils.ModifyAssetPaths(layer, place)
    if not layer.Save():
        raise OutputError(f"{out}: could not write the usdz package")
    writer = Sdf.ZipFileWriter.CreateNew(str(pkg))
    writer.AddFile(str(layer_path), f"{out.stem}.usdc")
    for rel, real in sorted(packed.items()):
        writer.AddFile(str(real), rel)
    if not writer.Save() or not pkg.is_file():
        raise OutputError(f"{out}: could not write the usdz package")
    if refused:
        shown = ", ".join(sorted(set(refused))[:5])
        warnings.warn(f"{out}: {len(set(refused))} asset path(s) outside the target's folder left as references, "
                      f"not packaged: {shown}", PackagingWarning, stacklevel=4)  # fmt: skip


def _set_stage_metadata(stage, up_axis: str, mpu: float, animation: Animation | None) -> None:
    _, _, _, _, UsdGeom, _, _ = _pxr()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up_axis == "Z" else UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    if animation is not None:
        stage.SetTimeCodesPerSecond(animation.time_codes_per_second)
        stage.SetFramesPerSecond(animation.time_codes_per_second)
        stage.SetStartTimeCode(float(animation.time_codes[0]))
        stage.SetEndTimeCode(float(animation.time_codes[-1]))


def _author_animation(stage, anim_path: str, animation: Animation, mpu: float):
    _, Sdf, _, _, _, UsdSkel, Vt = _pxr()
    anim = UsdSkel.Animation.Define(stage, anim_path)
    anim.CreateJointsAttr(Vt.TokenArray(list(animation.skeleton.joint_paths)))
    ta, ra, sa = anim.CreateTranslationsAttr(), anim.CreateRotationsAttr(), anim.CreateScalesAttr()
    trans = (animation.translations / mpu).astype(np.float32)
    rots = animation.rotations.astype(np.float32)
    scales = np.ones_like(animation.translations) if animation.scales is None else animation.scales
    scales = scales.astype(np.float16)
    for name, arr in (("translations", trans), ("rotations", rots), ("scales", scales)):
        if not np.all(np.isfinite(arr)):
            raise OutputError(f"the animation's {name} would hold NaN or infinite values (out of range for USD's "
                              f"floats); nothing written")  # fmt: skip
    with Sdf.ChangeBlock():
        for k, t in enumerate(animation.time_codes):
            tc = float(t)
            ta.Set(Vt.Vec3fArray.FromNumpy(trans[k]), tc)
            ra.Set(Vt.QuatfArray.FromNumpy(rots[k]), tc)
            sa.Set(Vt.Vec3hArray.FromNumpy(scales[k]), tc)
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


@quiet_usd
def write_retargeted(
    out: str | os.PathLike,
    target_path: str | os.PathLike,
    animation: Animation,
    *,
    inputs: tuple[str | os.PathLike, ...] = (),
    anim_name: str = "RetargetedAnimation",
) -> Path:
    """Write the target asset (flattened: its SkelRoot, skeleton, meshes and skin bindings) with
    ``animation`` authored as a new SkelAnimation bound through ``skel:animationSource``.

    The animation is in metres on the target's own skeleton; it is written in the target's units, and the
    stage takes the animation's time codes and timeCodesPerSecond. Written atomically; an input is never
    overwritten.
    """
    _, Sdf, _, Usd, _, UsdSkel, _ = _pxr()
    out = Path(out)
    check_output(out, (target_path, *inputs))
    target = open_stage(target_path)
    skel_path = animation.skeleton.prim_path
    if not skel_path or not target.GetPrimAtPath(skel_path).IsA(UsdSkel.Skeleton):
        raise OutputError(f"{out}: the animation's skeleton {skel_path!r} is not in {target_path}")
    flat = target.Flatten()
    stage = Usd.Stage.Open(flat)
    info = stage_info(target)
    _set_stage_metadata(stage, info.up_axis, info.meters_per_unit, animation)
    parent = Sdf.Path(skel_path)
    anim_path = parent.AppendChild(anim_name)
    if stage.GetPrimAtPath(anim_path):
        stage.RemovePrim(anim_path)
    anim = _named(out, _author_animation, stage, str(anim_path), animation, info.meters_per_unit)
    UsdSkel.BindingAPI.Apply(stage.GetPrimAtPath(skel_path)).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    _atomic_export(stage.GetRootLayer().Export, out, Path(target_path).parent)
    return out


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
