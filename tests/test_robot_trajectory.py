"""Trajectories out: `retarget run SOURCE robot.xml -o motion.npz|.csv` writes MuJoCo qpos that plays the solve."""

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLE_DATA

from retarget.io import load
from retarget.pipeline import retarget_file
from retarget.robot_motion import limit_velocity
from retarget_cli.main import cli

mujoco = pytest.importorskip("mujoco")

SOURCE = SAMPLE_DATA / "source_walk.usda"


def play(model_path, qpos):
    """``(F, nbody, 3)`` body positions mujoco's forward kinematics gives for each qpos row."""
    model = mujoco.MjModel.from_xml_path(str(model_path))
    data = mujoco.MjData(model)
    out = []
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out.append(data.xpos.copy())
    return np.array(out)


def check_trajectory(result, path, model_path):
    """The written qpos plays the solved animation: every body where the solver put it, ranges held."""
    data = np.load(path)
    skel = result.animation.skeleton
    robot = skel.robot
    qpos = data["qpos"]
    assert qpos.shape == (result.animation.num_frames, robot.nq)
    assert list(data["joint_names"]) == list(robot.joint_names) and float(data["fps"]) == result.animation.fps
    np.testing.assert_array_equal(data["time_codes"], result.animation.time_codes)
    world = skel.forward_kinematics(result.animation.translations, result.animation.rotations, space="skeleton")
    solved = robot.body_positions(skel, world)
    played = play(model_path, qpos)[:, robot.body_ids[robot.body_ids >= 0]]
    assert np.abs(played - solved).max() < 1e-6
    # and in the library's Y-up world: the animation's joints are the bodies, turned Z-up to Y-up
    y_up = robot.body_positions(skel, result.animation.world_transforms())
    np.testing.assert_allclose(y_up[..., 1], played[..., 2], atol=1e-6)
    np.testing.assert_allclose(y_up[..., 2], -played[..., 1], atol=1e-6)
    for j in robot.joints:
        if j.range is not None and j.kind == "hinge":
            q = qpos[:, j.qpos_address]
            assert q.min() >= j.range[0] and q.max() <= j.range[1], j.name
        elif j.range is not None and j.kind == "ball":  # MuJoCo limits the ball's whole turn
            w = np.abs(qpos[:, j.qpos_address])
            assert 2 * np.arccos(np.minimum(w, 1.0)).max() <= j.range[1] + 1e-9, j.name
    for j in robot.joints:
        if j.kind == "free":
            np.testing.assert_allclose(np.linalg.norm(qpos[:, j.qpos_address + 3 : j.qpos_address + 7], axis=1), 1.0)
    return qpos


def test_run_writes_npz_that_plays_in_mujoco(tmp_path, test_robot):
    out = tmp_path / "walk.npz"
    result = retarget_file(SOURCE, test_robot, out)
    qpos = check_trajectory(result, out, test_robot)
    rep = result.report["robot"]
    assert rep["range_violation_rad"]["frames"] == 0 and rep["velocity_violation_frames"] == 0
    assert rep["max_joint_speed_rad_s"] <= 20.0 + 1e-9
    hinges, _ = result.animation.skeleton.robot.hinge_columns()
    speed = np.abs(np.diff(qpos[:, hinges], axis=0)).max() * result.animation.fps
    assert speed <= 20.0 + 1e-9
    # the robot walks: its root travels and its knees bend
    assert np.ptp(qpos[:, 0]) > 0.3 and np.ptp(qpos[:, 10]) > 0.3


def run_with_robot_table(tmp_path, robot, table: str, out):
    """`retarget run` with the config `retarget map` writes, its ``[robot]`` table replaced by ``table``."""
    cfg = tmp_path / "robot.toml"
    assert CliRunner().invoke(cli, ["map", str(SOURCE), str(robot), "-o", str(cfg)]).exit_code == 0
    text = cfg.read_text()
    start = text.index("\n[robot]")
    end = text.index("\n[", start + 1)
    cfg.write_text(text[:start] + text[end:] + "\n[robot]\n" + table)
    return CliRunner().invoke(cli, ["run", str(SOURCE), str(robot), "-o", str(out), "-c", str(cfg)])


def test_cli_run_with_velocity_limits_csv(tmp_path, test_robot):
    out = tmp_path / "walk.csv"
    limits = "velocity_limit = 4.0\njoint_velocity_limits = { l_j4 = 2.5 }"
    result = run_with_robot_table(tmp_path, test_robot, limits, out)
    assert result.exit_code == 0, result.output
    lines = out.read_text().splitlines()
    assert lines[0].startswith("# fps=30")
    header = lines[1].split(",")
    assert header[:5] == ["time_code", "root_x", "root_y", "root_z", "root_qw"] and "l_j4" in header
    table = np.loadtxt(out, delimiter=",", comments="#", skiprows=2)
    assert table.shape == (151, 33)
    speed = np.abs(np.diff(table[:, 1:], axis=0)) * 30.0
    knee = header.index("l_j4") - 1
    assert speed[:, knee].max() <= 2.5 + 1e-6
    hinges, _ = load(test_robot).skeleton.robot.hinge_columns()
    assert speed[:, hinges].max() <= 4.0 + 1e-6


def test_unknown_joint_in_velocity_limits_is_one_line(tmp_path, test_robot):
    out = tmp_path / "walk.npz"
    result = run_with_robot_table(tmp_path, test_robot, "joint_velocity_limits = { l_j44 = 2.5 }", out)
    assert result.exit_code == 1 and "l_j44" in result.output and "l_j4" in result.output
    assert not out.exists()


def test_robot_target_refuses_a_usd_output(tmp_path, test_robot):
    result = CliRunner().invoke(cli, ["run", str(SOURCE), str(test_robot), "-o", str(tmp_path / "x.usda")])
    assert result.exit_code == 1 and ".npz" in result.output


def test_velocity_limit_spreads_a_jump_over_both_sides():
    q = np.zeros((40, 2))
    q[20:, 0] = 1.0  # a step of 1 rad in one frame
    q[:, 1] = np.linspace(0, 0.1, 40)  # slow: untouched
    out = limit_velocity(q, np.array([0.1, 0.1]))
    assert np.abs(np.diff(out, axis=0)).max() <= 0.1 + 1e-12
    np.testing.assert_array_equal(out[:, 1], q[:, 1])
    # not a clip (which would only lag behind): the motion starts before the jump and ends after it
    assert out[19, 0] > 0.2 and out[20, 0] < 0.8 and out[0, 0] == 0 and out[-1, 0] == 1
    assert out[:, 0] == pytest.approx(1 - out[::-1, 0])  # centred on the jump


def test_batch_onto_a_robot_writes_trajectories(tmp_path, test_robot):
    result = CliRunner().invoke(cli, ["batch", str(SOURCE), "--target", str(test_robot), "-o", str(tmp_path / "o"),
                                      "-j", "1", "-q"])  # fmt: skip
    assert result.exit_code == 0, result.output
    data = np.load(tmp_path / "o" / "source_walk.npz")
    assert data["qpos"].shape == (151, 32)


def test_batch_onto_g1_writes_what_run_writes(tmp_path, g1_xml):
    """A batch clip is made as `run` makes it (G1's reference pose is its rest, so the trajectory is its qpos)."""
    result = CliRunner().invoke(cli, ["batch", str(SOURCE), "--target", str(g1_xml), "-o", str(tmp_path / "o"),
                                      "-j", "1", "-q"])  # fmt: skip
    assert result.exit_code == 0, result.output
    single = CliRunner().invoke(cli, ["run", str(SOURCE), str(g1_xml), "-o", str(tmp_path / "run.npz"), "-q"])
    assert single.exit_code == 0, single.output
    batch_q, run_q = np.load(tmp_path / "o" / "source_walk.npz")["qpos"], np.load(tmp_path / "run.npz")["qpos"]
    np.testing.assert_allclose(batch_q, run_q, atol=1e-9)


def test_cmu_onto_g1_plays_in_mujoco(tmp_path, g1_xml, cmu_bvh):
    out = tmp_path / "cmu.npz"
    result = retarget_file(cmu_bvh, g1_xml, out, frames=(0, 240))
    qpos = check_trajectory(result, out, g1_xml)
    rep = result.report["robot"]
    assert rep["velocity_violation_frames"] == 0 and rep["self_collision_frames"] == 0
    # no first-frame flip: upright from the first frame, and no joint swings over in the first frames
    w, x, y, z = qpos[0, 3:7]
    assert 1 - 2 * (x * x + y * y) > 0.9
    hinges, _ = result.animation.skeleton.robot.hinge_columns()
    assert np.abs(qpos[5, hinges] - qpos[0, hinges]).max() < 1.0  # bench_robot.py counts this as a flip
    # on the floor: the soles' lowest point never below MuJoCo's z = 0, and standing on it at the start
    skel = result.animation.skeleton
    lowest = skel.robot.lowest_points(result.animation.world_transforms())
    assert lowest.min() > -1e-9 and lowest[0] < 0.02


def test_self_collision_is_counted_and_avoided(tmp_path):
    from conftest import test_robot_xml

    from retarget.io.mjcf import compile_model, self_collisions

    # boxes hung from the pelvis where the hands swing: a naive solve puts the hands inside them
    holsters = '<geom type="box" pos="0 0.26 -0.07" size="0.08 0.03 0.08"/>'
    holsters += holsters.replace("0.26", "-0.26")
    base = '<geom type="box" size="0.07 0.12 0.06"/>'
    path = tmp_path / "holsters.xml"
    path.write_text(test_robot_xml().replace(base, base + holsters))
    out = tmp_path / "walk.npz"
    result = retarget_file(SOURCE, path, out)
    rep = result.report["robot"]
    counted = int(self_collisions(compile_model(path), np.load(out)["qpos"]).sum())
    assert rep["self_collision_frames"] == counted
    assert rep["self_collision_frames_before_avoidance"] > 60
    assert counted < 0.3 * rep["self_collision_frames_before_avoidance"]


def test_robot_table_round_trips_and_zero_means_no_limit(tmp_path):
    from retarget.config import RobotConfig, dump_config, load_config, parse_config

    config = parse_config({"version": 1, "robot": {"velocity_limit": 0, "joint_velocity_limits": {"knee": 3.0}}})
    assert config.robot == RobotConfig(None, {"knee": 3.0})
    path = tmp_path / "c.toml"
    path.write_text(dump_config(config))
    assert load_config(path).robot == config.robot
    assert "[robot]" in dump_config(parse_config({"version": 1}))


def test_a_free_prop_beside_the_robot_stays_put(tmp_path):
    from conftest import test_robot_xml

    crate = '<body name="crate" pos="2 0 0.2"><freejoint name="crate_free"/><geom type="box" size="0.2 0.2 0.2"/>'
    crate += "</body>"
    text = test_robot_xml().replace('<body name="base"', crate + '\n    <body name="base"', 1)
    path = tmp_path / "with_crate.xml"
    path.write_text(text)
    out = tmp_path / "walk.npz"
    result = retarget_file(SOURCE, path, out)
    assert result.animation.skeleton.names[0] == "base"
    qpos = check_trajectory(result, out, path)
    model = mujoco.MjModel.from_xml_path(str(path))
    a = model.jnt_qposadr[model.joint("crate_free").id]
    np.testing.assert_array_equal(qpos[:, a : a + 7], np.broadcast_to(model.qpos0[a : a + 7], (len(qpos), 7)))


def test_a_fixed_base_robot_keeps_its_base(tmp_path):
    from conftest import test_robot_xml

    path = tmp_path / "bolted.xml"
    path.write_text(test_robot_xml().replace('<freejoint name="root"/>', ""))
    out = tmp_path / "walk.npz"
    result = retarget_file(SOURCE, path, out)
    check_trajectory(result, out, path)
    base = result.animation.world_transforms()[:, 0]
    np.testing.assert_allclose(base, np.broadcast_to(base[0], base.shape), atol=1e-9)
    assert np.ptp(np.load(out)["qpos"][:, 3]) > 0.1  # the legs still move (l_j4, the left knee)


def test_qpos_and_lowest_points_from_the_composed_pose(tmp_path, test_robot):
    """The robot's qpos of a pose (every hinge at once, an unlimited one unwrapped over frames) plays it back,
    and the lowest collision point read from the composed world pose is the one the transforms give."""
    text = test_robot.read_text().replace('name="l_j7" axis="0 1 0" range="-10 140"',
                                          'name="l_j7" axis="0 1 0" limited="false"')  # fmt: skip
    path = tmp_path / "free_elbow.xml"
    path.write_text(text)
    skel = load(path).skeleton
    robot = skel.robot
    cols, hinges = robot.hinge_columns()
    f = 60
    qpos = np.broadcast_to(robot.qpos0, (f, robot.nq)).copy()
    rng = np.random.default_rng(5)
    for c, j in zip(cols, hinges, strict=True):
        lo, hi = j.range if j.range is not None else (-1.0, 1.0)
        qpos[:, c] = lo + (hi - lo) * rng.uniform(0.05, 0.95, size=f)
    elbow = next(k for k, j in enumerate(hinges) if j.name == "l_j7")
    qpos[:, cols[elbow]] = np.linspace(0.0, 3 * np.pi, f)  # turns on past a half turn: unwrapped, not wrapped
    trans, rots = robot.pose(skel, qpos)
    again = robot.qpos(skel, trans, rots)
    np.testing.assert_allclose(again[:, cols], qpos[:, cols], atol=1e-9)
    pos, rot = skel.world_pose(trans, rots)
    np.testing.assert_allclose(robot.lowest_points_of_pose(pos, rot),
                               robot.lowest_points(skel.forward_kinematics(trans, rots)), atol=1e-12)  # fmt: skip
