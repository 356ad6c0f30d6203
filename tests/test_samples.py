"""The bundled sample data: the committed files are what the generator makes, and they hold what they promise."""

import numpy as np
import pytest
from conftest import SAMPLE_DATA

from retarget import samples
from retarget.io.usd import read_asset, validate
from retarget.rotations import quat_angle, quat_rotate, transform_points

NAMES = tuple(samples.SAMPLE_FILES)


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    return samples.make_samples(tmp_path_factory.mktemp("samples"))


@pytest.fixture(scope="module")
def committed():
    return {name: read_asset(SAMPLE_DATA / file) for name, file in samples.SAMPLE_FILES.items()}


@pytest.fixture(scope="module")
def walk(committed):
    return committed["source_walk"].animation


def _positions(walk, joint):
    return walk.world_positions()[:, walk.skeleton.index(joint)]


@pytest.mark.parametrize("name", NAMES)
def test_committed_files_are_what_the_generator_makes(generated, committed, name):
    new, old = read_asset(generated[name]), committed[name]
    assert new.skeleton.joint_paths == old.skeleton.joint_paths
    np.testing.assert_array_equal(new.skeleton.parents, old.skeleton.parents)
    np.testing.assert_allclose(new.skeleton.rest_positions(), old.skeleton.rest_positions(), atol=1e-6)
    np.testing.assert_allclose(new.skeleton.rest_transforms(), old.skeleton.rest_transforms(), atol=1e-6)
    assert (new.animation is None) == (old.animation is None)
    if new.animation is not None:
        np.testing.assert_array_equal(new.animation.time_codes, old.animation.time_codes)
        assert new.animation.time_codes_per_second == old.animation.time_codes_per_second
        np.testing.assert_allclose(new.animation.world_positions(), old.animation.world_positions(), atol=1e-5)
    assert len(new.meshes) == len(old.meshes)
    for a, b in zip(new.meshes, old.meshes, strict=True):
        np.testing.assert_allclose(a.points, b.points, atol=1e-6)
        np.testing.assert_array_equal(a.face_vertex_indices, b.face_vertex_indices)
        # what skinning uses: the weights, and the joints of the slots that carry weight
        np.testing.assert_allclose(a.joint_weights, b.joint_weights, atol=1e-6)
        carries = (a.joint_weights > 1e-6) | (b.joint_weights > 1e-6)
        np.testing.assert_array_equal(a.joint_indices[carries], b.joint_indices[carries])


@pytest.mark.parametrize("name", NAMES)
def test_the_generator_makes_the_committed_bytes(generated, name):
    """Numbers are rounded where they are written, so float noise of another numpy or BLAS build cannot reach
    the files."""
    assert generated[name].read_bytes() == (SAMPLE_DATA / samples.SAMPLE_FILES[name]).read_bytes()


def test_the_generator_is_deterministic(generated, tmp_path):
    again = samples.make_samples(tmp_path)
    for name in NAMES:
        assert again[name].read_bytes() == generated[name].read_bytes()


def test_sample_paths_are_the_committed_files():
    paths = samples.sample_paths()
    assert paths == {name: SAMPLE_DATA / file for name, file in samples.SAMPLE_FILES.items()}


def test_the_command_writes_into_a_folder(tmp_path, capsys):
    assert samples.main([str(tmp_path / "out")]) == 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(samples.SAMPLE_FILES.values())
    assert "source_walk.usda" in capsys.readouterr().out
    assert samples.main(["--help"]) == 2


@pytest.mark.parametrize("name", NAMES)
def test_samples_are_valid_small_usda(name):
    path = SAMPLE_DATA / samples.SAMPLE_FILES[name]
    assert path.read_text().startswith("#usda 1.0")
    assert path.stat().st_size < 1_000_000
    assert validate(path) == []


def test_units_up_axes_and_contents(committed):
    src, char, robot = (committed[n] for n in NAMES)
    assert (src.info.up_axis, src.info.meters_per_unit) == ("Y", 1.0)
    assert (char.info.up_axis, char.info.meters_per_unit) == ("Z", 0.01)
    assert (robot.info.up_axis, robot.info.meters_per_unit) == ("Y", 1.0)
    assert src.skeleton.names == samples.SOURCE_JOINTS and len(samples.SOURCE_JOINTS) == 21
    assert char.skeleton.names == samples.CHARACTER_JOINTS and len(samples.CHARACTER_JOINTS) == 22
    assert robot.skeleton.names == samples.ROBOT_JOINTS and len(samples.ROBOT_JOINTS) == 21
    assert src.animation is not None and char.animation is None and robot.animation is None
    assert src.meshes == () and len(char.meshes) == 1 and robot.meshes == ()


def test_joint_names():
    assert samples.SOURCE_JOINTS[:13] == ("Hips", "Spine", "Chest", "Neck", "Head", "LeftUpLeg", "LeftLeg",
                                          "LeftFoot", "LeftToe", "LeftShoulder", "LeftArm", "LeftForeArm",
                                          "LeftHand")  # fmt: skip
    assert samples.SOURCE_JOINTS[13:] == tuple(n.replace("Left", "Right") for n in samples.SOURCE_JOINTS[5:13])
    for side in "lr":
        for part in ("thigh", "calf", "foot", "ball", "clavicle", "upperarm", "lowerarm", "hand"):
            assert f"{part}_{side}" in samples.CHARACTER_JOINTS
    assert {"pelvis", "spine_01", "spine_02", "spine_03", "neck_01", "head"} <= set(samples.CHARACTER_JOINTS)
    for side in ("left", "right"):
        for part in ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle", "toe", "shoulder", "elbow", "wrist"):
            assert f"{side}_{part}" in samples.ROBOT_JOINTS
    assert not any("neck" in n or "finger" in n for n in samples.ROBOT_JOINTS)


def test_source_rest_is_a_t_pose_facing_z_with_identity_rotations(committed):
    skel = committed["source_walk"].skeleton
    np.testing.assert_allclose(quat_angle(skel.rest_rotations), 0.0, atol=1e-6)
    pos = skel.rest_positions()
    p = {n: pos[skel.index(n)] for n in skel.names}
    for side, sign in (("Left", 1), ("Right", -1)):
        arm = p[f"{side}Hand"] - p[f"{side}Arm"]
        np.testing.assert_allclose(arm / np.linalg.norm(arm), [sign, 0, 0], atol=1e-6)
        toe = p[f"{side}Toe"] - p[f"{side}Foot"]
        assert toe[2] > 0.1 and abs(toe[0]) < 1e-6
    assert p["Head"][1] + 0.13 == pytest.approx(samples.SOURCE_STATURE, abs=0.01)
    assert pos[:, 1].min() == pytest.approx(0.025)


def test_character_is_an_a_pose_with_bone_axes_along_x_and_other_proportions(committed):
    char, src = committed["target_character"].skeleton, committed["source_walk"].skeleton
    leaves = np.array([not k for k in char.children])
    assert np.all(quat_angle(char.rest_rotations[~leaves]) > 1e-3)
    np.testing.assert_allclose(quat_angle(char.rest_rotations[leaves]), 0.0, atol=1e-6)
    world = char.rest_transforms()
    pos = world[:, :3, 3]
    primary = {"pelvis": "spine_01", "spine_03": "neck_01"}
    for j, name in enumerate(char.names):
        kids = [char.index(primary[name])] if name in primary else list(char.children[j])
        if len(kids) == 1:
            bone = pos[kids[0]] - pos[j]
            np.testing.assert_allclose(world[j, :3, 0], bone / np.linalg.norm(bone), atol=1e-6)
    for side in "lr":
        arm = pos[char.index(f"lowerarm_{side}")] - pos[char.index(f"upperarm_{side}")]
        down = np.degrees(np.arcsin(-arm[1] / np.linalg.norm(arm)))
        assert 40 < down < 50
    # Facing -Y in its Z-up file is facing +Z in the library's world, like the source.
    assert (pos[char.index("ball_l")] - pos[char.index("foot_l")])[2] > 0.1

    def ratio(skel, a, b):
        p = skel.rest_positions()
        return np.linalg.norm(p[skel.index(a)] - p[skel.index(b)]) / p[:, 1].max()

    assert ratio(char, "thigh_l", "foot_l") < 0.9 * ratio(src, "LeftUpLeg", "LeftFoot")
    assert ratio(char, "upperarm_l", "hand_l") > 1.1 * ratio(src, "LeftArm", "LeftHand")
    top = char.to_world(committed["target_character"].meshes[0].points)[:, 1]
    assert top.max() == pytest.approx(1.6, abs=0.03) and top.min() > -0.005


def test_robot_stands_arms_down_with_three_hip_joints(committed):
    robot = committed["target_robot"].skeleton
    pos = robot.rest_positions()
    for side in ("left", "right"):
        chain = [robot.names[j] for j in robot.chain(robot.index(f"{side}_ankle"))]
        assert chain == [f"{side}_{n}" for n in ("ankle", "knee", "hip_pitch", "hip_roll", "hip_yaw")] + ["pelvis"]
        arm = pos[robot.index(f"{side}_wrist")] - pos[robot.index(f"{side}_shoulder")]
        np.testing.assert_allclose(arm / np.linalg.norm(arm), [0, -1, 0], atol=1e-6)
    assert robot.chain(robot.index("head")) == [robot.index(n) for n in ("head", "torso", "pelvis")]
    assert 1.2 < robot.height() < 1.35 and pos[:, 1].min() > 0


def test_walk_is_five_seconds_at_30_fps(walk):
    assert walk.num_frames == samples.NUM_FRAMES == 151
    assert walk.fps == 30 and walk.time_codes_per_second == 30
    assert walk.seconds[-1] == pytest.approx(5.0)


def _ground_points(walk):
    """Per foot, the heel's contact point and the toe joint, with the height at which each touches the ground."""
    transforms = walk.world_transforms()
    rest = walk.skeleton.rest_positions()
    out = {}
    for side in ("Left", "Right"):
        foot, toe = walk.skeleton.index(f"{side}Foot"), walk.skeleton.index(f"{side}Toe")
        heel = samples.SOURCE_HEEL * ([1, 1, 1] if side == "Left" else [-1, 1, 1])
        out[f"{side} heel"] = (transform_points(transforms[:, foot], heel), 0.0)
        out[f"{side} toe"] = (transforms[:, toe, :3, 3], rest[toe, 1])
    return out


def test_planted_feet_do_not_slide(walk):
    for name, (points, ground) in _ground_points(walk).items():
        down = points[:, 1] < ground + 0.002
        planted = down[1:] & down[:-1]
        speed = np.linalg.norm(np.diff(points[:, [0, 2]], axis=0), axis=1) * walk.fps
        assert planted.sum() > 0.4 * walk.num_frames, name
        assert speed[planted].max() < 0.01, f"{name} slides at {speed[planted].max():.3f} m/s"


def test_feet_never_go_below_the_ground(walk):
    for name, (points, ground) in _ground_points(walk).items():
        assert points[:, 1].min() > ground - 1e-4, name
    rest = walk.skeleton.rest_positions()[:, 1]
    assert np.all(walk.world_positions()[..., 1] > rest.min() - 1e-4)


def test_walk_then_jump_then_turn(walk):
    hips = _positions(walk, "Hips")
    stand = hips[0, 1]
    walking = slice(10, 60)
    assert hips[66, 2] - hips[0, 2] > 1.2
    assert 0.02 < np.ptp(hips[walking, 1]) < 0.1
    assert hips[70:86, 1].min() < stand - 0.15
    assert hips[86:98, 1].max() > stand + 0.15
    toes = np.minimum(_positions(walk, "LeftToe")[:, 1], _positions(walk, "RightToe")[:, 1])
    assert toes[88:97].min() > 0.1
    assert hips[-1, 2] - hips[66, 2] > 0.4
    across = _positions(walk, "LeftUpLeg") - _positions(walk, "RightUpLeg")
    cos = np.sum(across[0] * across[-1]) / np.linalg.norm(across[0]) / np.linalg.norm(across[-1])
    assert cos < -0.95


def test_arms_swing_against_the_legs_and_the_chest_against_the_pelvis(walk):
    walking = slice(15, 60)
    legs = _positions(walk, "LeftFoot")[walking, 2] - _positions(walk, "RightFoot")[walking, 2]
    arms = _positions(walk, "LeftHand")[walking, 2] - _positions(walk, "RightHand")[walking, 2]
    assert np.corrcoef(legs, arms)[0, 1] < -0.7
    assert np.ptp(arms) > 0.2
    rot = walk.world_transforms()[walking][:, :, :3, :3]
    lateral = {j: rot[:, walk.skeleton.index(j), :, 0] for j in ("Hips", "Chest")}
    yaw = {j: np.arctan2(-v[:, 2], v[:, 0]) for j, v in lateral.items()}
    assert np.corrcoef(yaw["Hips"], yaw["Chest"])[0, 1] < -0.7


def test_source_quaternions_are_continuous(walk):
    dots = np.abs(np.sum(walk.rotations[1:] * walk.rotations[:-1], axis=-1))
    assert np.all(np.sum(walk.rotations[1:] * walk.rotations[:-1], axis=-1) > 0)
    assert np.degrees(2 * np.arccos(np.clip(dots.min(), -1, 1))) < 45
    assert quat_rotate(walk.rotations[0, 0], [0, 0, 1])[2] > 0.99
