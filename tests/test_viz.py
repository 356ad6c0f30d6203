"""Rerun recordings, read back from the ``.rrd`` with ``rerun.chunk.RrdReader`` and checked against usd-core."""

from __future__ import annotations

import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import small_skeleton, wavy_animation

from retarget.errors import InputFileError, OutputError
from retarget.io import usd
from retarget.mesh import rigid_parts, skinned_vertices
from retarget.rotations import quat_from_axis_angle, quat_rotate
from retarget.viz.layout import lateral_axis
from retarget.viz.log import CONTACT_COLOR, PLANTED_STEP, preview_mesh
from retarget.viz.preview_mesh import capsule_mesh
from retarget.viz.record import reached_positions, record_files, record_result
from retarget.viz.viewer import rerun_executable

FRAMES = 12


# --- reading an .rrd back -------------------------------------------------------------------------------------


class Rrd:
    """The chunks of an ``.rrd`` by entity path, with helpers to pull one component out per frame."""

    def __init__(self, path: Path) -> None:
        from rerun.chunk import RrdReader

        self.path = path
        reader = RrdReader(str(path))
        self.recordings = reader.recordings()
        self.blueprints = reader.blueprints()
        self.chunks: dict[str, list] = defaultdict(list)
        for chunk in reader.stream().to_chunks():
            self.chunks[chunk.entity_path.lstrip("/")].append(chunk)

    @property
    def entities(self) -> set[str]:
        return set(self.chunks)

    def view_origins(self) -> set[str]:
        """The origin entity of every view of the recording's blueprint."""
        from rerun.chunk import RrdReader

        reader, out = RrdReader(str(self.path)), set()
        for store in reader.blueprints():
            for chunk in reader.stream(store=store).to_chunks():
                batch = chunk.to_record_batch()
                if "ViewBlueprint:space_origin" in batch.schema.names:
                    out.update(v[0] for v in batch.column("ViewBlueprint:space_origin").to_pylist() if v)
        return out

    def static(self, entity: str, component: str) -> np.ndarray:
        for chunk in self.chunks[entity]:
            batch = chunk.to_record_batch()
            if chunk.is_static and component in batch.schema.names:
                return _values(batch.column(component)[0])
        raise KeyError(f"{entity} has no static {component}")

    def temporal(self, entity: str, component: str, timeline: str = "frame") -> tuple[np.ndarray, list[np.ndarray]]:
        """Time values and one array per row, sorted by time."""
        times, rows = [], []
        for chunk in self.chunks[entity]:
            batch = chunk.to_record_batch()
            if chunk.is_static or component not in batch.schema.names:
                continue
            times.append(_time_values(batch.column(timeline)))
            rows.extend(_values(v) for v in batch.column(component))
        times = np.concatenate(times)
        order = np.argsort(times, kind="stable")
        return times[order], [rows[i] for i in order]


def _time_values(column) -> np.ndarray:
    """A ``frame`` column as integers, a ``time`` column (durations, nanoseconds) as seconds."""
    import pyarrow as pa

    values = np.asarray(column.cast(pa.int64()), dtype=np.float64)
    return values / 1e9 if pa.types.is_duration(column.type) else values


def _values(scalar) -> np.ndarray:
    values = scalar.values
    while hasattr(values, "flatten") and hasattr(values.type, "value_type"):
        values = values.flatten()
    return np.asarray(values)


# --- usd-core as the independent reference -----------------------------------------------------------------------


def usd_joints_and_skin(path: Path, frame: int) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """World joint positions (Y-up metres) by joint path, and skinned mesh points by mesh name, at the
    ``frame``-th time sample, computed by UsdSkel itself."""
    from pxr import Usd, UsdGeom, UsdSkel

    stage = Usd.Stage.Open(str(path))
    mpu = UsdGeom.GetStageMetersPerUnit(stage)
    to_y_up = (lambda p: p[..., [0, 2, 1]] * [1, 1, -1]) if UsdGeom.GetStageUpAxis(stage) == "Z" else (lambda p: p)
    cache = UsdSkel.Cache()
    root = next(p for p in stage.Traverse() if p.IsA(UsdSkel.Root))
    cache.Populate(UsdSkel.Root(root), Usd.TraverseInstanceProxies())
    skel = UsdSkel.Skeleton(next(p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)))
    query = cache.GetSkelQuery(skel)
    time = Usd.TimeCode(sorted(query.GetAnimQuery().GetJointTransformTimeSamples())[frame])
    xforms = np.array(query.ComputeJointSkelTransforms(time))
    joints = dict(zip(query.GetJointOrder(), to_y_up(xforms[:, 3, :3] * mpu), strict=True))
    skinned = {}
    for binding in cache.ComputeSkelBindings(UsdSkel.Root(root), Usd.TraverseInstanceProxies()):
        for target in binding.GetSkinningTargets():
            mesh = UsdGeom.Mesh(target.GetPrim())
            points = mesh.GetPointsAttr().Get()
            ok = target.ComputeSkinnedPoints(query.ComputeSkinningTransforms(time), points, time)
            assert ok
            skinned[target.GetPrim().GetName()] = to_y_up(np.array(points) * mpu)
    return joints, skinned


@pytest.fixture
def clips(tmp_path) -> tuple[Path, Path]:
    """``walker.usda``: Y-up metres, a blended capsule mesh; ``robot.usda``: Z-up centimetres, no mesh."""
    a = small_skeleton()
    walker = usd.write_asset(tmp_path / "walker.usda", a, wavy_animation(a, FRAMES), [capsule_mesh(a)])
    b = small_skeleton(up_axis="Z", mpu=0.01)
    robot = usd.write_asset(tmp_path / "robot.usda", b, wavy_animation(b, FRAMES, fps=24.0))
    return walker, robot


# --- record_files --------------------------------------------------------------------------------------------


def test_record_files_matches_usd_frame_by_frame(clips, tmp_path):
    walker, robot = clips
    out = record_files([walker, robot], tmp_path / "view.rrd")
    assert out == tmp_path / "view.rrd" and sorted(p.name for p in tmp_path.iterdir()) == [
        "robot.usda",
        "view.rrd",
        "walker.usda",
    ]
    rrd = Rrd(out)
    assert [r.application_id for r in rrd.recordings] == ["retarget"] and rrd.blueprints
    for name in ("walker", "robot"):
        assert {f"world/{name}/skeleton/joints", f"world/{name}/skeleton/bones"} <= rrd.entities
    assert {"world", "world/ground", "world/ground/grid", "world/walker/mesh/Body"} <= rrd.entities
    assert "world/walker/skeleton/axes" not in rrd.entities
    # the preview of the mesh-less robot is rigid: one static piece per joint, moved by a transform per frame
    robot_parts = sorted(e for e in rrd.entities if e.startswith("world/robot/mesh/Body/"))
    assert robot_parts and "world/robot/mesh/Body/Hips" in robot_parts

    skel_paths = usd.read_asset(walker).skeleton.joint_paths
    for name, path, fps in (("walker", walker, 30.0), ("robot", robot, 24.0)):
        frames, joints = rrd.temporal(f"world/{name}/skeleton/joints", "Points3D:positions")
        np.testing.assert_array_equal(frames, np.arange(FRAMES))
        seconds, _ = rrd.temporal(f"world/{name}/skeleton/joints", "Points3D:positions", "time")
        np.testing.assert_allclose(seconds, np.arange(FRAMES) / fps)
        _, bones = rrd.temporal(f"world/{name}/skeleton/bones", "LineStrips3D:strips")
        assert len(bones) == FRAMES and bones[0].size == 6 * 6  # 6 bones of 2 points
        for k in (0, 5, FRAMES - 1):
            reference, skinned = usd_joints_and_skin(path, k)
            expected = np.array([reference[p] for p in skel_paths])
            np.testing.assert_allclose(joints[k].reshape(-1, 3), expected, atol=1e-5)
            if name == "walker":
                _, vertices = rrd.temporal("world/walker/mesh/Body", "Mesh3D:vertex_positions")
                np.testing.assert_allclose(vertices[k].reshape(-1, 3), skinned["Body"], atol=1e-4)

    # the walker's mesh: triangles and colour static, positions and unit normals per frame
    triangles = rrd.static("world/walker/mesh/Body", "Mesh3D:triangle_indices").reshape(-1, 3)
    assert len(triangles) == len(capsule_mesh(small_skeleton()).triangles)
    _, normals = rrd.temporal("world/walker/mesh/Body", "Mesh3D:vertex_normals")
    np.testing.assert_allclose(np.linalg.norm(normals[3].reshape(-1, 3), axis=1), 1.0, atol=1e-5)


def test_blended_mesh_of_a_fast_clip_is_logged_at_mesh_fps(tmp_path):
    """A 120 Hz clip: the skeleton on every frame, the blended mesh on every 4th, each matching usd-core."""
    skel = small_skeleton()
    path = usd.write_asset(tmp_path / "fast.usda", skel, wavy_animation(skel, 13, fps=120.0), [capsule_mesh(skel)])
    rrd = Rrd(record_files([path], tmp_path / "fast.rrd"))
    frames, _ = rrd.temporal("world/fast/skeleton/joints", "Points3D:positions")
    np.testing.assert_array_equal(frames, np.arange(13))
    frames, vertices = rrd.temporal("world/fast/mesh/Body", "Mesh3D:vertex_positions")
    np.testing.assert_array_equal(frames, [0, 4, 8, 12])
    _, skinned = usd_joints_and_skin(path, 8)
    np.testing.assert_allclose(vertices[2].reshape(-1, 3), skinned["Body"], atol=1e-4)


def test_rigid_preview_transforms_put_the_capsules_on_the_joints(clips, tmp_path):
    _, robot = clips
    rrd = Rrd(record_files([robot], tmp_path / "robot.rrd"))
    asset = usd.read_asset(robot)
    skel, anim = asset.skeleton, asset.animation
    mesh = preview_mesh(skel)
    expected = skinned_vertices(skel, anim, mesh)  # (F, V, 3) world
    parts = rigid_parts(mesh)
    assert parts is not None and sum(len(ids) for _, ids, _ in parts) == len(mesh.points)
    for joint, ids, _ in parts:
        entity = f"world/robot/mesh/Body/{skel.names[joint]}"
        local = rrd.static(entity, "Mesh3D:vertex_positions").reshape(-1, 3)
        np.testing.assert_allclose(local, mesh.points[ids], atol=1e-6)
        _, translation = rrd.temporal(entity, "Transform3D:translation")
        _, quaternion = rrd.temporal(entity, "Transform3D:quaternion")
        for k in (0, FRAMES - 1):
            posed = quat_rotate(quaternion[k], local) + translation[k]
            np.testing.assert_allclose(posed, expected[k, ids], atol=1e-5)


def test_figures_stand_side_by_side_without_overlap(clips, tmp_path):
    walker, robot = clips
    rrd = Rrd(record_files([walker, robot], tmp_path / "view.rrd"))
    left = lateral_axis(small_skeleton())
    assert left[0] > 0.5 and left[1] == 0.0  # toward the left leg, on +X (the skeleton's rest is skewed)
    ranges = []
    for name in ("walker", "robot"):
        offset = rrd.static(f"world/{name}/skeleton", "Transform3D:translation")
        np.testing.assert_array_equal(offset, rrd.static(f"world/{name}/mesh/Body", "Transform3D:translation"))
        _, joints = rrd.temporal(f"world/{name}/skeleton/joints", "Points3D:positions")
        across = (np.concatenate(joints).reshape(-1, 3) + offset) @ left
        ranges.append((across.min(), across.max()))
    assert ranges[0][1] < ranges[1][0]  # the second file stands to the first one's left, clear of it


def test_several_skeletons_in_one_file_and_axes(clips, tmp_path):
    from pxr import Usd

    walker, _ = clips
    stage = Usd.Stage.Open(str(walker))
    stage.DefinePrim("/Other").GetReferences().AddReference(str(walker), "/Root")
    stage.GetRootLayer().Export(str(tmp_path / "two.usda"))
    rrd = Rrd(record_files([tmp_path / "two.usda"], tmp_path / "two.rrd", show_axes=True))
    assert {"world/two/Skeleton/skeleton/joints", "world/two/Skeleton_2/skeleton/joints"} <= rrd.entities
    _, vectors = rrd.temporal("world/two/Skeleton/skeleton/axes", "Arrows3D:vectors")
    assert len(vectors) == FRAMES and vectors[0].size == 7 * 3 * 3  # 3 axes per joint


def test_rerun_verifies_the_file(clips, tmp_path):
    out = record_files(list(clips), tmp_path / "view.rrd")
    done = subprocess.run([rerun_executable(), "rrd", "verify", str(out)], capture_output=True, text=True,
                          env={**os.environ, "CI": "1"}, timeout=60)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "verified without error" in done.stdout + done.stderr


def test_bad_inputs_leave_nothing_behind(clips, tmp_path):
    walker, _ = clips
    before = set(tmp_path.iterdir())
    with pytest.raises(InputFileError, match="no such file"):
        record_files([walker, tmp_path / "missing.usda"], tmp_path / "out.rrd")
    (tmp_path / "broken.usda").write_text("not usd")
    with pytest.raises(InputFileError, match="not a readable USD file"):
        record_files([tmp_path / "broken.usda"], tmp_path / "out.rrd")
    with pytest.raises(OutputError, match="must end in .rrd"):
        record_files([walker], tmp_path / "out.usda")
    with pytest.raises(OutputError, match="does not exist"):
        record_files([walker], tmp_path / "nowhere" / "out.rrd")
    assert set(tmp_path.iterdir()) == before | {tmp_path / "broken.usda"}


# --- record_result -------------------------------------------------------------------------------------------


def make_result(frames: int = FRAMES):
    """A hand-made :class:`retarget.pipeline.Result`: a Y-up source clip and a Z-up target clip."""
    from retarget.alignment import Alignment
    from retarget.pipeline import Goals, Result

    source_skel, target_skel = small_skeleton(), small_skeleton(up_axis="Z", mpu=0.01)
    source, target = wavy_animation(source_skel, frames), wavy_animation(target_skel, frames)
    names = ("Hips", "Head", "LeftLeg", "RightLeg")
    joints = [target_skel.index(n) for n in names]
    reached = target.world_positions()[:, joints]
    rng = np.random.default_rng(1)
    contact = np.zeros((frames, len(names)), dtype=bool)
    contact[: frames // 2, 2] = True
    heading = quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), np.pi / 2)
    goals = Goals(reached + 0.01, np.zeros((frames, len(names), 4)), target.rotations, reached[:, 0], contact)
    alignment = Alignment(heading, 90.0, target_skel.rest_rotations, 1.0, 1.0, 1.0)
    report = {"effectors": [{"name": n, "target": n, "source": n} for n in names]}
    return Result(target, report, goals, source, alignment, rng.random((frames, len(names))) * 0.02,
                  rng.random((frames, len(names))) * 5.0, np.arange(frames) % 4 + 1,
                  np.where(np.arange(target_skel.num_joints) == 4, 2.0, 0.0) * np.ones((frames, 1)), reached,
                  float(target_skel.rest_positions()[:, 1].min()), names)  # fmt: skip


def test_record_result_logs_source_target_goals_and_plots(tmp_path):
    result = make_result()
    out = record_result(result, tmp_path / "run.rrd")
    rrd = Rrd(out)
    expected = {
        "world/source/skeleton/joints",
        "world/target/skeleton/joints",
        "world/target/goals/points",
        "world/target/goals/errors",
        "world/ground",
        "plots/position_error_mm",
        "plots/orientation_error_deg",
        "plots/passes",
        "plots/violation_deg",
    }
    assert expected <= rrd.entities
    assert any(e.startswith("world/target/mesh/Body/") for e in rrd.entities)  # capsule preview
    # the source is turned by the heading and stands clear of the target
    np.testing.assert_allclose(rrd.static("world/source/skeleton", "Transform3D:quaternion"),
                               result.alignment.heading, atol=1e-6)  # fmt: skip
    np.testing.assert_allclose(rrd.static("world/target/skeleton", "Transform3D:translation"), 0.0)
    left = lateral_axis(result.animation.skeleton)
    source_offset = rrd.static("world/source/skeleton", "Transform3D:translation")
    src = quat_rotate(result.alignment.heading, result.source.world_positions()) + source_offset
    assert (src @ left).max() < (result.animation.world_positions() @ left).min()

    frames, goals = rrd.temporal("world/target/goals/points", "Points3D:positions")
    np.testing.assert_array_equal(frames, np.arange(FRAMES))
    _, colors = rrd.temporal("world/target/goals/points", "Points3D:colors")
    _, strips = rrd.temporal("world/target/goals/errors", "LineStrips3D:strips")
    reached = reached_positions(result)
    for k in (0, FRAMES - 1):
        np.testing.assert_allclose(goals[k].reshape(-1, 3), result.goals.positions[k], atol=1e-6)
        np.testing.assert_allclose(strips[k].reshape(-1, 2, 3)[:, 1], reached[k], atol=1e-6)
    contact_rgba = (np.array([*CONTACT_COLOR, 255], np.uint32) << np.array([24, 16, 8, 0])).sum()
    assert colors[0][2] == contact_rgba and colors[-1][2] != contact_rgba

    _, errors = rrd.temporal("plots/position_error_mm", "Scalars:scalars")
    np.testing.assert_allclose(errors[4], 1000.0 * result.position_error[4])
    _, passes = rrd.temporal("plots/passes", "Scalars:scalars")
    np.testing.assert_array_equal(np.concatenate(passes), result.passes)
    _, violation = rrd.temporal("plots/violation_deg", "Scalars:scalars")
    np.testing.assert_allclose(violation[0], [2.0, 2.0])  # the max, and the one violating joint
    names = rrd.static("plots/violation_deg", "SeriesLines:names")
    assert list(names) == ["max", result.animation.skeleton.names[4]]


def test_record_result_fails_without_leaving_a_file(tmp_path):
    from dataclasses import replace

    result = make_result()
    broken = replace(result, goals=replace(result.goals, contact=np.zeros((FRAMES, 3), dtype=bool)))
    with pytest.raises(ValueError):
        record_result(broken, tmp_path / "run.rrd")
    assert list(tmp_path.iterdir()) == []


# --- pieces ----------------------------------------------------------------------------------------------------


def test_lateral_axis_points_to_the_characters_left():
    from retarget.skeleton import Skeleton

    names = ["Hips", "Spine", "Head", "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg", "RightFoot",
             "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm", "RightHand"]  # fmt: skip
    parents = [-1, 0, 1, 0, 3, 4, 0, 6, 7, 1, 9, 10, 1, 12, 13]
    offsets = [[0, 1, 0], [0, 0.3, 0], [0, 0.3, 0], [0.1, 0, 0], [0, -0.45, 0], [0, -0.45, 0.05],
               [-0.1, 0, 0], [0, -0.45, 0], [0, -0.45, 0.05], [0.2, 0.2, 0], [0.3, 0, 0], [0.25, 0, 0],
               [-0.2, 0.2, 0], [-0.3, 0, 0], [-0.25, 0, 0]]  # fmt: skip
    skel = Skeleton.from_offsets(names, parents, np.array(offsets, dtype=float))
    np.testing.assert_allclose(lateral_axis(skel), [1, 0, 0], atol=1e-9)
    # the same character turned to face -X in the world: its left is then +Z
    turn = np.array([[0.0, 0, -1, 0], [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]])
    turned = Skeleton(skel.joint_paths, skel.parents, skel.rest_translations, skel.rest_rotations, turn)
    np.testing.assert_allclose(lateral_axis(turned), [0, 0, 1], atol=1e-9)


def test_rigid_parts_only_for_unblended_meshes():
    skel = small_skeleton()
    assert rigid_parts(capsule_mesh(skel)) is None
    parts = rigid_parts(capsule_mesh(skel, blend=0.0))
    assert parts is not None
    mesh = capsule_mesh(skel, blend=0.0)
    assert sum(len(tri) for _, _, tri in parts) == len(mesh.triangles)


def test_importing_the_viz_package_does_not_import_rerun():
    modules = "retarget.mesh, retarget.viz.log, retarget.viz.layout, retarget.viz.record, retarget.viz.viewer"
    code = f"import sys, {modules}; print('rerun' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.stdout.strip() == "False", done.stderr


def test_record_result_of_a_real_retarget(tmp_path):
    from conftest import SAMPLE_DATA

    from retarget.io import load
    from retarget.pipeline import retarget

    source, target = SAMPLE_DATA / "source_walk.usda", SAMPLE_DATA / "target_character.usda"
    if not (source.exists() and target.exists()):
        from retarget.samples import make_samples

        paths = make_samples(tmp_path / "samples")
        source, target = paths["source_walk"], paths["target_character"]
    result = retarget(source, target, frames=(0, 10))
    out = record_result(result, tmp_path / "run.rrd", target_meshes=load(target).meshes)
    rrd = Rrd(out)
    frames, goals = rrd.temporal("world/target/goals/points", "Points3D:positions")
    np.testing.assert_array_equal(frames, np.arange(10))
    np.testing.assert_allclose(goals[9].reshape(-1, 3), result.goals.positions[9], atol=1e-6)
    _, joints = rrd.temporal("world/target/skeleton/joints", "Points3D:positions")
    np.testing.assert_allclose(joints[9].reshape(-1, 3), result.animation.world_positions()[9], atol=1e-5)
    assert any(e.startswith("world/target/mesh/") for e in rrd.entities)
    _, errors = rrd.temporal("plots/position_error_mm", "Scalars:scalars")
    assert errors[0].shape == (len(result.effector_names),)


# --- foot contacts on the timeline ----------------------------------------------------------------------------


def planted_frames(trace: np.ndarray) -> np.ndarray:
    """A foot's contact trace read back: in its lane (a whole number) when lifted, ``PLANTED_STEP`` above it when
    planted."""
    return trace - np.floor(trace + 1e-9) > PLANTED_STEP / 2


def _changes(state: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Frames where a 1-D contact state changes (frame 0 when it starts planted) and ``down``/``up`` there."""
    frames = np.flatnonzero(np.diff(state.astype(int), prepend=0))
    return frames, ["down" if state[f] else "up" for f in frames]


def test_record_result_shows_contact_phases_on_the_timeline(tmp_path):
    """Every planted foot gets a 0/1 series and down/up events on the timeline, a strip in the blueprint, and its
    held goal drawn as a planted point in the 3D view on exactly the frames it is held."""
    from dataclasses import replace

    result = make_result()
    phases = np.zeros((FRAMES, 4), dtype=bool)
    phases[2:7, 2] = True  # LeftLeg down on 2, up on 7
    phases[:4, 3] = phases[9:, 3] = True  # RightLeg planted from the start, lifted, planted again
    result = replace(result, goals=replace(result.goals, source_contact=phases))
    held = result.goals.contact
    rrd = Rrd(record_result(result, tmp_path / "run.rrd"))

    assert {"contacts/LeftLeg", "contacts/RightLeg"} <= rrd.entities
    assert not {"contacts/Hips", "contacts/Head"} & rrd.entities  # never planted: no strip
    for k, lane, name in ((2, 1, "LeftLeg"), (3, 0, "RightLeg")):  # the first foot in the top lane
        frames, values = rrd.temporal(f"contacts/{name}", "Scalars:scalars")
        np.testing.assert_array_equal(frames, np.arange(FRAMES))
        np.testing.assert_allclose(np.concatenate(values), lane + PLANTED_STEP * phases[:, k])
        at, text = rrd.temporal(f"contacts/{name}", "TextLog:text")
        expected_at, words = _changes(phases[:, k])
        np.testing.assert_array_equal(at, expected_at)
        assert [str(t[0]) for t in text] == [f"{name} {w}" for w in words]
    assert "/contacts" in rrd.view_origins()

    # the planted points: the reached positions of the held foot effectors, nothing on the other frames
    frames, planted = rrd.temporal("world/target/contacts", "Points3D:positions")
    np.testing.assert_array_equal(frames, np.arange(FRAMES))
    feet = [2, 3]
    for f in range(FRAMES):
        want = result.reached_positions[f, feet][held[f, feet]]
        np.testing.assert_allclose(planted[f].reshape(-1, 3), want, atol=1e-6)
    assert sum(len(p) for p in planted) > 0
    rgba = (np.array([*CONTACT_COLOR, 255], np.uint32) << np.array([24, 16, 8, 0])).sum()
    np.testing.assert_array_equal(rrd.static("world/target/contacts", "Points3D:colors")[:1], [rgba])


def test_a_result_without_contacts_has_no_contact_strip(tmp_path):
    from dataclasses import replace

    result = make_result()
    none = np.zeros((FRAMES, 4), dtype=bool)
    result = replace(result, goals=replace(result.goals, contact=none, source_contact=none))
    rrd = Rrd(record_result(result, tmp_path / "run.rrd"))
    assert not any(e.startswith("contacts") or e.endswith("/contacts") for e in rrd.entities)
    assert not any(o.startswith("/contacts") for o in rrd.view_origins())


@pytest.fixture(
    scope="module", params=["walk lying, no toes, Z-up cm, Mixamo (USD)", "CMU under a ground root, UE5 (BVH)"]
)
def retargeted_clip(request, tmp_path_factory):
    """A variant of a real clip retargeted onto the character as ``retarget run --rrd --report`` does it (through
    the same ``retarget_file``): the sample walk with its rest lying along +x, Mixamo names, no toes, in Z-up
    centimetres; the CMU clip (when beside the project) under an animated ground root bone with UE5 names, as a
    BVH file."""
    import json

    import variants as V

    from retarget.pipeline import retarget_file

    folder = tmp_path_factory.mktemp("contacts")
    if request.param.startswith("walk"):
        base = V.load_sources(90)[0]
        v = V.z_up_cm(V.rename(V.remove_parts(V.x_rest(base), ("toe",), "no_toes"), "mixamo"))
        source, roles = V.write_usd(v, folder / "retargeted_clip.usda"), V.usd_roles(v)
    else:
        if not V.CMU_BVH.exists():
            pytest.skip("the CMU clip is not beside the project")
        base = V.load_sources(150)[1]
        v = V.rename(V.ground_root(base), "ue5")
        source, roles = V.write_bvh(v, folder / "cmu_ue5.bvh"), v.roles
    rrd, report = folder / "run.rrd", folder / "run.json"
    result = retarget_file(source, V.SAMPLE_DATA / "target_character.usda", folder / "out.usda", rrd=rrd,
                            report=report)  # fmt: skip
    return source, roles, result, Rrd(rrd), json.loads(report.read_text())


def test_run_rrd_contacts_match_the_reported_contact_frames(retargeted_clip):
    _, _, result, rrd, report = retargeted_clip
    assert report["feet"], "the walk has feet"
    planted = [foot for foot in report["feet"] if foot["contact_frames"]]
    assert planted, "the walk plants its feet"
    names = list(result.effector_names)
    for foot in report["feet"]:
        entity = f"contacts/{foot['name']}"
        if not foot["contact_frames"]:
            assert entity not in rrd.entities
            continue
        _, values = rrd.temporal(entity, "Scalars:scalars")
        shown = planted_frames(np.concatenate(values))
        assert int(shown.sum()) == foot["contact_frames"]
        np.testing.assert_array_equal(shown, result.goals.source_contact[:, names.index(foot["name"])])
    assert "/contacts" in rrd.view_origins()
    env = {**os.environ, "CI": "1"}
    done = subprocess.run([rerun_executable(), "rrd", "verify", str(rrd.path)], capture_output=True, text=True,
                          env=env, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr


def test_view_finds_the_same_contacts_from_the_motion(retargeted_clip, tmp_path):
    """``retarget view`` of the source file alone (no result) detects each ankle's contacts from its motion: the
    same frames the retarget found for the effectors on those ankles."""
    from retarget.io import load
    from retarget_cli.main import cli

    source, roles, result, _, report = retargeted_clip
    out = tmp_path / "view.rrd"
    done = CliRunner().invoke(cli, ["view", str(source), "--rrd", str(out)])
    assert done.exit_code == 0, done.output
    rrd = Rrd(out)
    stem = source.stem
    sources = {e["name"]: e["source"].rsplit("/", 1)[-1] for e in report["effectors"]}  # joint paths
    names = list(result.effector_names)
    checked, shown, joints = 0, [], []
    for role in ("left_foot", "left_toe", "right_foot", "right_toe"):  # ankles and toes, in the order logged
        if role not in roles:
            continue
        joint = roles[role]
        entity = f"contacts/{stem}/{joint}"
        assert entity in rrd.entities
        _, values = rrd.temporal(entity, "Scalars:scalars")
        shown.append(planted_frames(np.concatenate(values)))
        joints.append(joint)
        for name, source_joint in sources.items():
            if source_joint == joint and role.endswith("foot"):
                np.testing.assert_array_equal(shown[-1], result.goals.source_contact[:, names.index(name)])
                checked += 1
    assert checked >= 2
    assert "/contacts" in rrd.view_origins()
    # the planted joints drawn on the source's own skeleton (whose entity places it), where they are
    anim = load(source).animation
    world = anim.world_positions()[:, [anim.skeleton.index(j) for j in joints]]
    state = np.stack(shown, axis=1)
    frames, planted = rrd.temporal(f"world/{stem}/skeleton/contacts", "Points3D:positions")
    np.testing.assert_array_equal(frames, np.arange(len(state)))
    for f in range(len(state)):
        np.testing.assert_allclose(planted[f].reshape(-1, 3), world[f][state[f]], atol=1e-5)


def test_view_of_a_still_or_non_humanoid_file_has_no_contacts(tmp_path):
    from retarget.animation import Animation
    from retarget.skeleton import Skeleton

    still = usd.write_asset(tmp_path / "still.usda", small_skeleton(), None)  # a humanoid in its rest pose
    chain = Skeleton.from_offsets(
        ["a", "b", "c"], [-1, 0, 1], np.array([[0.0, 0.05, 0.0], [0.3, 0.0, 0.0], [0.3, 0, 0]])
    )
    moving = Animation.rest(chain, FRAMES, 24.0)
    snake = usd.write_asset(tmp_path / "snake.usda", chain, moving)  # on the ground, still: but no feet
    rrd = Rrd(record_files([still, snake], tmp_path / "view.rrd"))
    assert not any(e.startswith("contacts") or e.endswith("/contacts") for e in rrd.entities)
    assert not any(o.startswith("/contacts") for o in rrd.view_origins())


def test_several_files_share_one_contact_plot_in_lanes_of_their_own(tmp_path):
    """Two animated humanoids side by side: every foot of both in its own lane of the one contact plot, and the
    same clip twice shows the same phases."""
    import variants as V

    walk = V.SAMPLE_DATA / "source_walk.usda"
    if not walk.exists():
        pytest.skip("the sample data is not in the checkout")
    copy = tmp_path / "walk_copy.usda"
    copy.write_bytes(walk.read_bytes())
    rrd = Rrd(record_files([walk, copy], tmp_path / "view.rrd"))
    first = sorted(e for e in rrd.entities if e.startswith("contacts/source_walk/"))
    second = sorted(e for e in rrd.entities if e.startswith("contacts/walk_copy/"))
    assert len(first) == len(second) == 4  # ankles and toes
    lanes = []
    for a, b in zip(first, second, strict=True):
        ta, tb = (np.concatenate(rrd.temporal(e, "Scalars:scalars")[1]) for e in (a, b))
        np.testing.assert_array_equal(planted_frames(ta), planted_frames(tb))
        assert planted_frames(ta).any() and not planted_frames(ta).all()
        lanes += [int(np.floor(ta.min() + 1e-9)), int(np.floor(tb.min() + 1e-9))]
    assert sorted(lanes) == list(range(8))
    assert min(int(np.floor(np.concatenate(rrd.temporal(e, "Scalars:scalars")[1]).min())) for e in first) == 4
