"""Capsule preview meshes: where the vertices are, how they are weighted, and how they follow a pose."""

import numpy as np
import pytest
from conftest import small_skeleton
from hypothesis import given, settings
from hypothesis import strategies as st

from retarget.rotations import quat_from_axis_angle, quat_multiply, quat_normalize, transform_points
from retarget.samples import source_skeleton, target_character
from retarget.skeleton import Skeleton
from retarget.viz.preview_mesh import capsule_mesh


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(np.einsum("...i,...i->...", p - a, ab) / np.maximum(np.einsum("...i,...i->...", ab, ab), 1e-12), 0, 1)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def _owner_distance(skel: Skeleton, mesh) -> np.ndarray:
    """Distance of each vertex to the nearest bone its first joint drives (to the joint itself for a leaf)."""
    pos = skel.rest_positions(space="skeleton")
    owner = mesh.joint_indices[:, 0]
    dist = np.full(len(mesh.points), np.inf)
    for j in range(skel.num_joints):
        mine = owner == j
        ends = skel.children[j] or (j,)
        for c in ends:
            dist[mine] = np.minimum(dist[mine], _segment_distance(mesh.points[mine], pos[j], pos[c]))
    return dist


def test_vertices_lie_on_capsules_around_their_bones():
    skel = source_skeleton()
    mesh = capsule_mesh(skel, radius=0.04, leaf_length=0.0)
    dist = _owner_distance(skel, mesh)
    assert np.all(dist <= 0.04 + 1e-6)
    assert np.median(dist) == pytest.approx(0.04, abs=1e-6)


def test_one_capsule_per_bone_and_per_leaf_without_merged_vertices():
    skel = source_skeleton()
    capsules = int(np.sum(skel.parents >= 0)) + sum(1 for k in skel.children if not k)
    # 8 latitude steps: two poles and 8 rings of 12 (4 per hemisphere, the two equators apart by the bone)
    per_capsule = 2 + 8 * 12
    assert len(capsule_mesh(skel, blend=0.0, count=(8, 12)).points) == capsules * per_capsule
    # Blending adds four rings of 12 vertices along each cylinder, so the middle of a bone can stay rigid.
    mesh = capsule_mesh(skel, blend=0.25, count=(8, 12))
    assert len(mesh.points) == capsules * (per_capsule + 4 * 12)
    assert mesh.face_vertex_indices.max() == len(mesh.points) - 1
    assert np.all(mesh.face_vertex_counts == 3)


def test_automatic_radius_scales_with_the_skeleton():
    skel = source_skeleton()
    big = Skeleton.from_offsets(list(skel.names), list(skel.parents), 2.0 * skel.rest_translations)
    np.testing.assert_allclose(capsule_mesh(big).points, 2.0 * capsule_mesh(skel).points, atol=1e-9)
    mesh = capsule_mesh(skel)
    spine = _owner_distance(skel, mesh)[mesh.joint_indices[:, 0] == skel.index("Hips")].max()
    forearm = _owner_distance(skel, mesh)[mesh.joint_indices[:, 0] == skel.index("LeftForeArm")].max()
    assert spine > 1.3 * forearm
    assert 0.01 * skel.height() < forearm < 0.05 * skel.height()


def test_radius_overrides_by_joint_name():
    skel = source_skeleton()
    mesh = capsule_mesh(skel, radii={"Head": 0.09}, leaf_length=0.0)
    head = mesh.joint_indices[:, 0] == skel.index("Head")
    assert _owner_distance(skel, mesh)[head].max() == pytest.approx(0.09, abs=1e-6)
    with pytest.raises(ValueError, match="Nose"):
        capsule_mesh(skel, radii={"Nose": 0.1})
    with pytest.raises(ValueError, match="blend"):
        capsule_mesh(skel, blend=0.8)


@pytest.mark.parametrize("blend", [0.0, 0.25, 0.5])
def test_weights_are_convex_and_name_real_joints(blend):
    skel = source_skeleton()
    mesh = capsule_mesh(skel, blend=blend)
    assert mesh.joint_weights.shape == mesh.joint_indices.shape == (len(mesh.points), 1 if blend == 0 else 2)
    np.testing.assert_allclose(mesh.joint_weights.sum(axis=1), 1.0, atol=1e-12)
    assert mesh.joint_weights.min() >= 0 and mesh.joint_weights.max() <= 1
    assert mesh.joint_indices.min() >= 0 and mesh.joint_indices.max() < skel.num_joints
    if blend:
        # Vertices share weight only with a joint next to their own: its parent or a child.
        owner, other = mesh.joint_indices.T
        shared = mesh.joint_weights[:, 1] > 0
        adjacent = (skel.parents[other] == owner) | (skel.parents[owner] == other)
        assert np.all(adjacent[shared])
        assert mesh.joint_weights[:, 1].max() == pytest.approx(0.5)


def test_skinning_the_rest_pose_gives_the_rest_points():
    for skel in (source_skeleton(), small_skeleton(up_axis="Z", mpu=0.01), target_character()[0]):
        mesh = capsule_mesh(skel)
        bind = skel.rest_transforms("skeleton")
        np.testing.assert_allclose(mesh.skin(bind, bind), mesh.points, atol=1e-9)


def test_points_are_in_skeleton_space_for_a_z_up_skeleton():
    skel, mesh = target_character()
    assert skel.up_axis == "Z"
    height = mesh.points[:, 2]
    assert -0.005 < height.min() < 0.03 and 1.55 < height.max() < 1.65
    world = skel.to_world(mesh.points)
    assert world[:, 1].max() == pytest.approx(height.max())


def test_a_bent_knee_carries_the_shin_and_foot_and_nothing_above():
    skel = source_skeleton()
    mesh = capsule_mesh(skel)
    bind = skel.rest_transforms("skeleton")
    rot = np.array(skel.rest_rotations)
    knee = skel.index("LeftLeg")
    rot[knee] = quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), np.pi / 2)
    posed = skel.forward_kinematics(skel.rest_translations, rot, space="skeleton")
    moved = mesh.skin(bind, posed)
    below = {knee, skel.index("LeftFoot"), skel.index("LeftToe")}
    influenced = np.isin(mesh.joint_indices, list(below)) & (mesh.joint_weights > 0)
    untouched = ~influenced.any(axis=1)
    np.testing.assert_allclose(moved[untouched], mesh.points[untouched], atol=1e-12)
    rigid = (mesh.joint_indices[:, 0] == knee) & (mesh.joint_weights[:, 0] == 1.0)
    expected = transform_points(posed[knee] @ np.linalg.inv(bind[knee]), mesh.points[rigid])
    np.testing.assert_allclose(moved[rigid], expected, atol=1e-12)
    # The shin swung backward: its vertices moved, and stay as far from the knee as at rest.
    knee_pos = bind[knee, :3, 3]
    assert moved[rigid, 2].mean() < mesh.points[rigid, 2].mean() - 0.15
    np.testing.assert_allclose(np.linalg.norm(moved[rigid] - knee_pos, axis=1),
                               np.linalg.norm(mesh.points[rigid] - knee_pos, axis=1), atol=1e-12)  # fmt: skip
    assert np.linalg.norm(moved[rigid] - mesh.points[rigid], axis=1).max() > 0.3


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_rigid_vertices_keep_their_distance_to_their_joint_in_any_pose(seed):
    skel = small_skeleton()
    mesh = capsule_mesh(skel, blend=0.0)
    rng = np.random.default_rng(seed)
    rot = quat_multiply(skel.rest_rotations, quat_normalize(rng.normal(size=(skel.num_joints, 4))))
    posed = skel.forward_kinematics(skel.rest_translations, rot, space="skeleton")
    bind = skel.rest_transforms("skeleton")
    moved = mesh.skin(bind, posed)
    j = mesh.joint_indices[:, 0]
    np.testing.assert_allclose(np.linalg.norm(moved - posed[j, :3, 3], axis=1),
                               np.linalg.norm(mesh.points - bind[j, :3, 3], axis=1), atol=1e-9)  # fmt: skip


def test_rest_normals_point_out_of_a_sphere():
    from retarget.mesh import SkinnedMesh, rest_normals
    from retarget.viz.preview_mesh import _capsule

    points, triangles = _capsule(0.0, 2.0, (), (16, 24))
    mesh = SkinnedMesh("ball", points, np.full(len(triangles), 3), triangles.reshape(-1), np.zeros(len(points)),
                       np.ones(len(points)))  # fmt: skip
    normals = rest_normals(mesh)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
    radial = points / np.linalg.norm(points, axis=1, keepdims=True)
    assert np.min(np.sum(normals * radial, axis=1)) > 0.99
