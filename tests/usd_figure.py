"""A public-style UsdSkel figure written with usd-core alone (not with the library's writer), for the tests of
time sampling, transforms, layers and packages.

The figure is the sample character's skeleton (22 joints, Z-up, centimetres) and its capsule skin, textured
through a UsdPreviewSurface material reading ``textures/skin.png``, under an animated Xform (``/World/Mover``,
translating and turning), with a transform on the Skeleton prim itself, and a SkelAnimation keyed at only a
few time codes of the stage's range (as glTF-derived assets are), so that UsdSkel interpolates between the keys.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from retarget.rotations import quat_from_axis_angle, quat_multiply, transform_from_parts
from retarget.samples import target_character

SKELETON = "/World/Mover/Figure/Skeleton"
ANIMATION = f"{SKELETON}/Anim"


def tiny_png(rgb: tuple[int, int, int] = (200, 150, 120)) -> bytes:
    """A valid 2x2 RGB PNG."""
    row = b"\x00" + bytes(rgb) * 2
    raw = zlib.compress(row * 2)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", 2, 2, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", raw)
        + chunk(b"IEND", b"")
    )


def write_figure(
    folder: Path,
    name: str = "figure",
    *,
    keys: tuple[float, ...] = (0.0, 40.0),
    time_range: tuple[float, float] | None = (0.0, 48.0),
    tcps: float = 24.0,
    mover_keys: tuple[float, ...] = (0.0, 48.0),
    usdz: bool = True,
    extra_assets: tuple[str, ...] = (),
) -> Path:
    """Write the figure into ``folder`` as ``NAME.usda`` with ``textures/skin.png`` beside it, and, with
    ``usdz``, package both as ``NAME.usdz`` (the loose files are then removed). ``extra_assets`` are asset
    paths authored verbatim on an extra attribute (to test what packaging does with foreign paths).
    Returns the file to open."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, UsdUtils, Vt

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "textures").mkdir(exist_ok=True)
    (folder / "textures" / "skin.png").write_bytes(tiny_png())
    skel_data, mesh = target_character()
    mpu = skel_data.meters_per_unit
    path = folder / f"{name}.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    stage.SetTimeCodesPerSecond(tcps)
    stage.SetFramesPerSecond(tcps)
    if time_range is not None:
        stage.SetStartTimeCode(time_range[0])
        stage.SetEndTimeCode(time_range[1])
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    mover = UsdGeom.Xform.Define(stage, "/World/Mover")
    move, turn = mover.AddTranslateOp(), mover.AddRotateZOp()
    for k, t in enumerate(mover_keys):
        move.Set(Gf.Vec3d(60.0 * k, 25.0 * k, 0.0), t)
        turn.Set(35.0 * k, t)
    root = UsdSkel.Root.Define(stage, "/World/Mover/Figure")
    skel = UsdSkel.Skeleton.Define(stage, SKELETON)
    skel.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 4.0))
    skel.AddRotateZOp().Set(20.0)
    skel.CreateJointsAttr(Vt.TokenArray(list(skel_data.joint_paths)))
    rest_local = transform_from_parts(skel_data.rest_translations / mpu, skel_data.rest_rotations)
    rest_world = skel_data.rest_transforms("skeleton")
    rest_world[:, :3, 3] /= mpu
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray.FromNumpy(np.swapaxes(rest_local, -1, -2).copy()))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray.FromNumpy(np.swapaxes(rest_world, -1, -2).copy()))
    anim = UsdSkel.Animation.Define(stage, ANIMATION)
    anim.CreateJointsAttr(Vt.TokenArray(list(skel_data.joint_paths)))
    rng = np.random.default_rng(11)
    ta, ra, sa = anim.CreateTranslationsAttr(), anim.CreateRotationsAttr(), anim.CreateScalesAttr()
    sa.Set(Vt.Vec3hArray.FromNumpy(np.ones((skel_data.num_joints, 3), dtype=np.float16)))  # UsdSkel needs all three
    for k, t in enumerate(keys):
        bend = quat_from_axis_angle(rng.normal(size=(skel_data.num_joints, 3)), np.full(skel_data.num_joints, 0.5 * k))
        rots = quat_multiply(skel_data.rest_rotations, bend)
        trans = skel_data.rest_translations / mpu
        trans = trans + np.where(np.arange(skel_data.num_joints)[:, None] == 0, [[8.0 * k, 0.0, 2.0 * k]], 0.0)
        ta.Set(Vt.Vec3fArray.FromNumpy(trans.astype(np.float32)), t)
        ra.Set(Vt.QuatfArray.FromNumpy(rots.astype(np.float32)), t)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])

    body = UsdGeom.Mesh.Define(stage, "/World/Mover/Figure/Body")
    pts = mesh.points / mpu
    body.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    body.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(mesh.face_vertex_counts.astype(np.int32)))
    body.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(mesh.face_vertex_indices.astype(np.int32)))
    body.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    body.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([pts.min(0), pts.max(0)]).astype(np.float32)))
    st = UsdGeom.PrimvarsAPI(body).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
    st.Set(Vt.Vec2fArray.FromNumpy((pts[:, :2] - pts[:, :2].min(0)).astype(np.float32) / np.ptp(pts[:, :2], 0)))
    binding = UsdSkel.BindingAPI.Apply(body.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    k = mesh.joint_indices.shape[1]
    binding.CreateJointIndicesPrimvar(False, k).Set(
        Vt.IntArray.FromNumpy(mesh.joint_indices.reshape(-1).astype(np.int32))
    )
    binding.CreateJointWeightsPrimvar(False, k).Set(
        Vt.FloatArray.FromNumpy(mesh.joint_weights.reshape(-1).astype(np.float32))
    )
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))

    material = UsdShade.Material.Define(stage, "/World/Looks/Skin")
    surface = UsdShade.Shader.Define(stage, "/World/Looks/Skin/Surface")
    surface.CreateIdAttr("UsdPreviewSurface")
    reader = UsdShade.Shader.Define(stage, "/World/Looks/Skin/StReader")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    texture = UsdShade.Shader.Define(stage, "/World/Looks/Skin/Texture")
    texture.CreateIdAttr("UsdUVTexture")
    texture.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath("./textures/skin.png"))
    texture.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
    texture.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(texture.ConnectableAPI(), "rgb")
    material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(body.GetPrim()).Bind(material)
    if extra_assets:
        attr = root.GetPrim().CreateAttribute("extra:assets", Sdf.ValueTypeNames.AssetArray)
        attr.Set(Sdf.AssetPathArray([Sdf.AssetPath(a) for a in extra_assets]))
    stage.GetRootLayer().Save()
    if not usdz:
        return path
    pkg = folder / f"{name}.usdz"
    assert UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(path)), str(pkg))
    path.unlink()
    (folder / "textures" / "skin.png").unlink()
    (folder / "textures").rmdir()
    return pkg


def skel_query(stage, skeleton: str = SKELETON):
    """A ``UsdSkel.SkeletonQuery`` for ``skeleton``, from a cache populated under its SkelRoot (so that it sees
    the bound animation)."""
    from pxr import Usd, UsdSkel

    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(skeleton))
    cache = UsdSkel.Cache()
    cache.Populate(UsdSkel.Root.Find(skel.GetPrim()), Usd.TraverseInstanceProxies())
    return cache.GetSkelQuery(skel)


def usd_joint_world(path: Path, time: float, skeleton: str = SKELETON) -> np.ndarray:
    """``(J, 4, 4)`` column-vector joint world transforms in the file's units, as UsdSkel computes them."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))
    query = skel_query(stage, skeleton)
    xf = query.ComputeJointWorldTransforms(UsdGeom.XformCache(Usd.TimeCode(time)))
    return np.swapaxes(np.array(xf, dtype=np.float64).reshape(-1, 4, 4), -1, -2)


def usd_skinned_points(path: Path, time: float, mesh: str) -> np.ndarray:
    """``(V, 3)`` skinned points of ``mesh`` in world space (file units) at ``time``, as UsdSkel skins them."""
    from pxr import Usd, UsdGeom, UsdSkel

    stage = Usd.Stage.Open(str(path))
    cache = UsdSkel.Cache()
    prim = stage.GetPrimAtPath(mesh)
    root = UsdSkel.Root.Find(prim)
    cache.Populate(root, Usd.TraverseInstanceProxies())
    skinning = cache.GetSkinningQuery(prim)
    skel = UsdSkel.BindingAPI(prim).GetInheritedSkeleton()
    query = cache.GetSkelQuery(skel)
    t = Usd.TimeCode(time)
    xforms = query.ComputeSkinningTransforms(t)
    points = UsdGeom.Mesh(prim).GetPointsAttr().Get(t)
    ok = skinning.ComputeSkinnedPoints(xforms, points, t)
    assert ok, "UsdSkel could not skin the mesh"
    skel_to_world = UsdGeom.XformCache(t).GetLocalToWorldTransform(skel.GetPrim())
    return np.array([skel_to_world.Transform(p) for p in points], dtype=np.float64)
