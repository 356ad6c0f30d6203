"""Tiny real input files for the hostile tests: a BVH writer with any names, depth and header values, and a
small UsdSkel clip (written with usd-core) whose text the tests edit."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from conftest import small_skeleton, wavy_animation

from retarget.io.usd import write_asset

NAMES = ["Hips", "Spine", "Head", "LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg"]
PARENTS = [-1, 0, 1, 0, 3, 0, 5]
OFFSETS = ["0 0 0", "0 10 0", "0 10 0", "8 -2 0", "0 -40 0", "-8 -2 0", "0 -40 0"]


def bvh_text(names=NAMES, parents=PARENTS, offsets=OFFSETS, frames: int = 3, frame_time: str = "0.0333333",
             frames_field: str | None = None, motion: list[str] | None = None) -> str:  # fmt: skip
    """A BVH of a tree (``parents`` before children), 6 channels on the root and 3 on every other joint."""
    kids: dict[int, list[int]] = {}
    for j, p in enumerate(parents):
        kids.setdefault(p, []).append(j)
    out = ["HIERARCHY"]
    stack: list[tuple[int, bool]] = [(kids[-1][0], False)]
    while stack:
        j, closing = stack.pop()
        pad = "  " * _depth(j, parents)
        if closing:
            out.append(f"{pad}}}")
            continue
        kind = "ROOT" if parents[j] < 0 else "JOINT"
        chans = "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" if parents[j] < 0 else (
            "3 Zrotation Xrotation Yrotation")  # fmt: skip
        out += [f"{pad}{kind} {names[j]}", f"{pad}{{", f"{pad}  OFFSET {offsets[j]}", f"{pad}  CHANNELS {chans}"]
        if j not in kids:
            out += [f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 5 0", f"{pad}  }}"]
        stack.append((j, True))
        for k in reversed(kids.get(j, [])):
            stack.append((k, False))
    columns = 6 + 3 * (len(names) - 1)
    if motion is None:
        motion = [" ".join(["0", "90", "0"] + [str(5 * f)] * (columns - 3)) for f in range(frames)]
    out += ["MOTION", f"Frames: {frames if frames_field is None else frames_field}", f"Frame Time: {frame_time}"]
    return "\n".join(out + motion) + "\n"


def _depth(j: int, parents) -> int:
    d = 0
    while parents[j] >= 0:
        j, d = parents[j], d + 1
    return d


def chain_bvh(depth: int, frames: int = 2) -> str:
    """A single chain ``depth`` joints deep."""
    names = ["Hips"] + [f"J{k}" for k in range(1, depth)]
    return bvh_text(names, list(range(-1, depth - 1)), ["0 0 0"] + ["0 1 0"] * (depth - 1), frames=frames)


def usd_clip(path: Path, frames: int = 3) -> Path:
    """A 7-joint humanoid-ish clip as ``.usda`` (metres, Y-up, 30 time codes per second)."""
    skel = small_skeleton()
    return write_asset(path, skel, wavy_animation(skel, frames=frames))


def edited(path: Path, out: Path, old: str, new: str) -> Path:
    text = path.read_text()
    assert old in text, old
    out.write_text(text.replace(old, new, 1))
    return out


def start_batch(tmp_path: Path, source: Path, target: Path, clips: int, *args: str, **popen) -> tuple[Path, object]:
    """``retarget batch`` of ``clips`` copies of ``source`` onto ``target`` started as a subprocess (the
    project's own interpreter, CI=1); returns the out-dir and the process."""
    lib = tmp_path / "lib"
    lib.mkdir()
    for k in range(clips):
        shutil.copy(source, lib / f"clip_{k}{source.suffix}")
    out = tmp_path / "out"
    root = Path(__file__).resolve().parents[1]
    cmd = [
        sys.executable,
        "-m",
        "retarget_cli",
        "batch",
        str(lib),
        "--target",
        str(target),
        "--out-dir",
        str(out),
        *args,
    ]
    return out, subprocess.Popen(cmd, env={**os.environ, "CI": "1"}, cwd=root, **popen)


def wrapper(path: Path, asset: Path, prim: str = "/Hero", *, up: str = "Y", mpu: float = 1.0,
            rotate_x: float = 0.0, scale: tuple[float, float, float] | None = None,
            instanceable: bool = False) -> Path:  # fmt: skip
    """A stage (written with usd-core) that brings ``asset`` in by a reference on ``prim``, as a scene
    assembly does: its own up axis and unit, a rotation about X and a scale on ``prim`` (an asset in
    centimetres placed in a metre scene under ``scale = 0.01``), optionally instanceable."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, up)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    p = stage.DefinePrim(prim)
    p.GetReferences().AddReference(os.path.relpath(asset, path.parent))
    xf = UsdGeom.Xformable(p)
    if rotate_x:
        xf.AddRotateXOp().Set(rotate_x)
    if scale is not None:
        xf.AddScaleOp().Set(scale)
    p.SetInstanceable(instanceable)
    stage.SetDefaultPrim(p)
    stage.GetRootLayer().Save()
    return path


def joint_world_metres(path: Path, time: float) -> np.ndarray:
    """``(J, 3)`` joint world positions of the one skeleton of ``path`` at ``time``, as UsdSkel computes them,
    in metres in a Y-up world (whatever the file's units and up axis)."""
    from pxr import Usd, UsdGeom, UsdSkel

    stage = Usd.Stage.Open(str(path))
    skel = next(p for p in stage.Traverse(Usd.TraverseInstanceProxies()) if p.IsA(UsdSkel.Skeleton))
    cache = UsdSkel.Cache()
    cache.Populate(UsdSkel.Root.Find(skel), Usd.TraverseInstanceProxies())
    query = cache.GetSkelQuery(UsdSkel.Skeleton(skel))
    xf = np.array(query.ComputeJointWorldTransforms(UsdGeom.XformCache(Usd.TimeCode(time)))).reshape(-1, 4, 4)
    pos = xf[:, 3, :3] * UsdGeom.GetStageMetersPerUnit(stage)
    if UsdGeom.GetStageUpAxis(stage) == "Z":
        pos = np.stack([pos[:, 0], pos[:, 2], -pos[:, 1]], axis=1)
    return pos


def under_scaled_root(source: Path, out: Path, scale: float = 0.01) -> Path:
    """``source`` (a one-skeleton UsdSkel clip) with a new root joint ``Armature`` whose rest transform scales
    by ``scale``, every length below it divided by ``scale`` (an FBX-derived rig: centimetres under a 0.01
    joint); UsdSkel shows it exactly as ``source``. Written with usd-core."""
    from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

    src = Usd.Stage.Open(str(source))
    sk = UsdSkel.Skeleton(next(p for p in src.Traverse() if p.IsA(UsdSkel.Skeleton)))
    an = UsdSkel.BindingAPI(sk.GetPrim()).GetAnimationSource()
    an = UsdSkel.Animation(src.GetPrimAtPath(an.GetPath()))
    joints = ["Armature"] + [f"Armature/{j}" for j in sk.GetJointsAttr().Get()]
    rest = [Gf.Matrix4d(1).SetScale(Gf.Vec3d(scale, scale, scale))]
    for m in sk.GetRestTransformsAttr().Get():
        m = Gf.Matrix4d(m)
        rest.append(m.SetTranslateOnly(m.ExtractTranslation() / scale))
    parents = list(UsdSkel.Topology(joints).GetParentIndices())
    world: list = []
    for i, m in enumerate(rest):
        world.append(m if parents[i] < 0 else m * world[parents[i]])
    stage = Usd.Stage.CreateNew(str(out))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.GetStageUpAxis(src))
    UsdGeom.SetStageMetersPerUnit(stage, UsdGeom.GetStageMetersPerUnit(src))
    stage.SetTimeCodesPerSecond(src.GetTimeCodesPerSecond())
    stage.SetStartTimeCode(src.GetStartTimeCode())
    stage.SetEndTimeCode(src.GetEndTimeCode())
    UsdSkel.Root.Define(stage, "/R")
    skel = UsdSkel.Skeleton.Define(stage, "/R/Skel")
    skel.CreateJointsAttr(joints)
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray(rest))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray(world))
    anim = UsdSkel.Animation.Define(stage, "/R/Anim")
    anim.CreateJointsAttr([f"Armature/{j}" for j in an.GetJointsAttr().Get()])
    for t in an.GetRotationsAttr().GetTimeSamples():
        anim.CreateRotationsAttr().Set(an.GetRotationsAttr().Get(t), t)
        anim.CreateTranslationsAttr().Set(Vt.Vec3fArray([v / scale for v in an.GetTranslationsAttr().Get(t)]), t)
        anim.CreateScalesAttr().Set(an.GetScalesAttr().Get(t), t)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    stage.GetRootLayer().Save()
    return out


def target_under_scaled_root(target: Path, out: Path, scale: float = 0.5) -> Path:
    """The skinned ``target`` asset with a new root joint ``Armature`` whose rest transform scales by
    ``scale``, every rest length below it divided by ``scale`` and the bind transforms scaled to match (the
    meshes keep their joints through ``skel:joints``): UsdSkel shows and skins it exactly as ``target``."""
    from pxr import Gf, Sdf, Usd, UsdSkel, Vt

    layer = Usd.Stage.Open(str(target)).Flatten()
    layer.Export(str(out))
    stage = Usd.Stage.Open(str(out))
    prim = next(p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    skel = UsdSkel.Skeleton(prim)
    old = [str(j) for j in skel.GetJointsAttr().Get()]
    joints = ["Armature"] + [f"Armature/{j}" for j in old]
    rest = [Gf.Matrix4d(1).SetScale(Gf.Vec3d(scale, scale, scale))]
    for m in skel.GetRestTransformsAttr().Get():
        m = Gf.Matrix4d(m)
        rest.append(m.SetTranslateOnly(m.ExtractTranslation() / scale))
    bind = [Gf.Matrix4d(rest[0])]
    for m in skel.GetBindTransformsAttr().Get():
        m = Gf.Matrix4d(m)
        t = m.ExtractTranslation()
        bind.append((Gf.Matrix4d(1).SetScale(Gf.Vec3d(scale, scale, scale)) * m).SetTranslateOnly(t))
    skel.GetJointsAttr().Set(Vt.TokenArray(joints))
    skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray(rest))
    skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray(bind))
    for mesh in stage.Traverse():
        binding = UsdSkel.BindingAPI(mesh)
        if mesh.HasAPI(UsdSkel.BindingAPI) and binding.GetJointIndicesPrimvar():
            named = binding.GetJointsAttr().Get()
            binding.CreateJointsAttr(Vt.TokenArray([f"Armature/{j}" for j in (named or old)]))
    stage.GetRootLayer().Save()
    assert Sdf.Layer.FindOrOpen(str(out))
    return out


def descendants(pid: int) -> set[int]:
    """The process ids below ``pid`` (children, theirs, ...), read from /proc."""
    kids: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                ppid = int(Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d))
    out, todo = set(), [pid]
    while todo:
        for k in kids.get(todo.pop(), []):
            out.add(k)
            todo.append(k)
    return out


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (exists and is not a zombie)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"
