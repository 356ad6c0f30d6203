"""A robot target refuses a partial map as a character does: each leg, each arm, the pelvis and (on a robot that
has one) the head must be mapped, else `run` exits 1 naming the missing part, unless the config maps it or
--allow-partial is given."""

import re
import warnings

import pytest
import variants as V
from click.testing import CliRunner
from conftest import SAMPLE_DATA
from conftest import test_robot_xml as robot_xml

from retarget_cli.main import cli

mujoco = pytest.importorskip("mujoco")

SOURCE = SAMPLE_DATA / "source_walk.usda"


def _source_without(tmp_path, parts: tuple[str, ...], name: str):
    """The sample walk with the joints labelled ``parts`` (and all below them) removed, written as USD."""
    walk = next(v for v in V.load_sources(frames=40) if v.name == "walk")
    return V.write_usd(V.remove_parts(walk, parts, f"-{name}"), tmp_path / f"{name}.usda")


def _robot_without_right_arm(tmp_path):
    text = robot_xml()
    start = text.index('<body name="r_arm_1"')
    depth, k = 0, start
    for m in re.finditer(r"<body\b|</body>", text[start:]):
        depth += 1 if m.group() != "</body>" else -1
        if depth == 0:
            k = start + m.end()
            break
    path = tmp_path / "one_arm.xml"
    path.write_text(text[:start] + text[k:])
    return path


def _run(*args):
    return CliRunner().invoke(cli, ["run", *map(str, args)])


def test_a_robot_without_an_arm_is_refused_naming_it(tmp_path):
    robot = _robot_without_right_arm(tmp_path)
    res = _run(SOURCE, robot, "-o", tmp_path / "m.npz")
    assert res.exit_code == 1, res.output
    line = res.output.strip().splitlines()[-1]
    assert "right arm" in line and "right_hand" in line and "--allow-partial" in line and str(robot) in line
    assert not (tmp_path / "m.npz").exists()
    res = _run(SOURCE, robot, "-o", tmp_path / "m.npz", "--allow-partial")
    assert res.exit_code == 0, res.output


def test_a_source_without_arms_onto_a_robot_and_a_config_that_maps_what_it_can(tmp_path, test_robot):
    src = _source_without(tmp_path, ("clavicle",), "armless")
    res = _run(src, test_robot, "-o", tmp_path / "m.npz")
    assert res.exit_code == 1 and "left arm, right arm" in res.output and str(src) in res.output, res.output
    assert str(test_robot) not in res.output  # the robot has its arms: the source is named
    assert _run(src, test_robot, "-o", tmp_path / "m.npz", "--allow-partial").exit_code == 0
    # a config maps what the user says: `retarget map` writes the partial map, `run -c` takes it
    cfg = tmp_path / "map.toml"
    res = CliRunner().invoke(cli, ["map", str(src), str(test_robot), "-o", str(cfg)])
    assert res.exit_code == 0 and "refuses this map without --allow-partial" in res.output, res.output
    res = _run(src, test_robot, "-o", tmp_path / "c.npz", "-c", cfg)
    assert res.exit_code == 0, res.output


def test_a_robot_without_a_head_needs_none(tmp_path, test_robot):
    # the test robot without its camera body: no head on the robot, so none is required
    headless = tmp_path / "headless.xml"
    headless.write_text(re.sub(r'<body name="cam"[^>]*>.*?</body>', "", test_robot.read_text()))
    assert 'name="cam"' not in headless.read_text()
    res = _run(SOURCE, headless, "-o", tmp_path / "m.npz")
    assert res.exit_code == 0, res.output


def test_g1_refuses_a_source_without_a_left_arm(tmp_path, g1_xml):
    src = _source_without(tmp_path, ("upper_arm",), "armless")
    res = _run(src, g1_xml, "-o", tmp_path / "m.npz")
    assert res.exit_code == 1, res.output
    assert "left arm" in res.output and "right arm" in res.output and str(src) in res.output
    assert "head" not in res.output  # G1 has no head body: none is required
    res = _run(src, g1_xml, "-o", tmp_path / "m.npz", "--allow-partial")
    assert res.exit_code == 0, res.output


def test_a_config_that_drives_only_a_hand_warns_that_the_body_floats(tmp_path, test_robot):
    """A user's config keeps one hand effector and no root joint: the root motion then follows the hand (the
    effector nearest the root), which the run does, with a warning naming it; the full map gives none."""
    cfg = tmp_path / "map.toml"
    assert CliRunner().invoke(cli, ["map", str(SOURCE), str(test_robot), "-o", str(cfg)]).exit_code == 0
    text = cfg.read_text()
    blocks = text.split("\n[[effector]]  #")
    hand = next(b for b in blocks[1:] if "left_hand" in b.splitlines()[0])
    hand = re.split(r"\n\[(?!\[)", hand)[0]  # the effector's own lines, not a table after it
    rest = re.search(r"\n\[(?!\[)", blocks[-1])
    head = re.sub(r"(?m)^root_joint = .*$", "", blocks[0])
    cfg.write_text(head + "\n[[effector]]  #" + hand + "\n" + (blocks[-1][rest.start() :] if rest else ""))
    with pytest.warns(UserWarning, match=r"map\.toml: the root motion follows effector 'left_hand'"):
        res = _run(SOURCE, test_robot, "-o", tmp_path / "m.npz", "-c", cfg, "--frames", "0:10")
    assert res.exit_code == 0, res.output
    full = tmp_path / "full.toml"
    assert CliRunner().invoke(cli, ["map", str(SOURCE), str(test_robot), "-o", str(full)]).exit_code == 0
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*root motion follows")
        res = _run(SOURCE, test_robot, "-o", tmp_path / "f.npz", "-c", full, "--frames", "0:10")
    assert res.exit_code == 0, res.output
