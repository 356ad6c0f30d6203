"""One configuration model: the config holds the solver's own settings, constraint objects that write themselves
back, and one TOML reader; every solver setting and every constraint kind survives parse -> dump -> parse."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import SAMPLE_DATA
from conftest import test_robot_xml as robot_xml  # not collected as a test

from retarget.config import Config, EffectorConfig, dump_config, load_config, loads_toml, parse_config, save_config
from retarget.constraints import Cone, Hinge, Kusudama, Twist
from retarget.errors import ConfigError
from retarget.solver.dmik import SolverSettings
from retarget.toml_table import toml_value

SOURCE = SAMPLE_DATA / "source_walk.usda"
TARGET = SAMPLE_DATA / "target_character.usda"


def parse(text: str, path: str = "cfg.toml") -> Config:
    return parse_config(loads_toml(text, path), path)


def other_value(f: dataclasses.Field):
    """A value of setting ``f`` that is allowed in a file and differs from its default."""
    m, default = f.metadata, f.default
    if m["kind"] == "boolean":
        return not default if default is not None else False
    if m["kind"] == "integer":
        if default is None:
            return m["low"] + 1
        return default + 1 if default < m["high"] else default - 1
    if default is None:
        return 0.125
    return default * 0.5 if default * 0.5 > m["low"] else default + 0.5


def test_every_solver_setting_is_a_key_of_the_solver_table():
    """Each SolverSettings field, set alone in [solver], reaches the config's settings; the others stay default."""
    names = [f.name for f in dataclasses.fields(SolverSettings)]
    assert {"iterations", "acceleration", "basis_length", "aggregate", "translate_root"} <= set(names)
    for f in dataclasses.fields(SolverSettings):
        value = other_value(f)
        config = parse(f"version = 1\n[solver]\n{f.name} = {toml_value(value)}\n")
        assert getattr(config.solver, f.name) == value, f.name
        assert config.solver == dataclasses.replace(SolverSettings(), **{f.name: value})
        assert isinstance(config.solver, SolverSettings)


def test_every_solver_setting_round_trips(tmp_path):
    """All settings changed at once: dump -> load gives equal settings, and the text names every setting."""
    settings = SolverSettings(**{f.name: other_value(f) for f in dataclasses.fields(SolverSettings)})
    config = Config(solver=settings)
    text = dump_config(config)
    for f in dataclasses.fields(SolverSettings):
        assert f"\n{f.name} = " in text, f.name
    assert load_config(save_config(config, tmp_path / "s.toml")).solver == settings
    # an unset (None) setting is written as a comment and read back as unset
    assert "# basis_length = (unset)" in dump_config(Config())
    assert parse(dump_config(Config())).solver == SolverSettings()


CONSTRAINTS = {
    "knee": Hinge((1.0, 0.0, 0.0), 0.0, 150.0),
    "tilted hinge": Hinge((0.3, -0.1, 0.9), -12.5, 97.25),
    "neck": Twist(-45.0, 45.0),
    "elbow/twist": Twist(-170.0, 10.0),
    "reach": Kusudama((Cone((0.0, -1.0, 0.0), 60.0),)),
    "reach twist": Kusudama((Cone((0.0, -1.0, 0.2), 33.3),), (-30.0, 30.0), (0.0, -1.0, 0.5)),
    "shoulder": Kusudama(
        (Cone((0.0, -1.0, 0.0), 60.0), Cone((0.0, 0.0, 1.0), 40.0), Cone((1.0, 0.0, 0.1), 25.0)), (-60.0, 60.0)
    ),
    "hip": Kusudama((Cone((0.0, -1.0, 0.0), 50.0), Cone((0.0, -0.7, 0.7), 30.0)), None, (0.0, -1.0, 0.0)),
}


def test_every_constraint_kind_round_trips(tmp_path):
    """Objects -> dump -> parse gives equal objects (hinge, twist-only, a lone cone with and without twist and
    twist axis, kusudamas of 2 and 3 cones); joint names that need quoting stay intact."""
    config = Config(constraints=CONSTRAINTS, preset="humanoid")
    back = load_config(save_config(config, tmp_path / "c.toml"))
    assert back.constraints == CONSTRAINTS and list(back.constraints) == list(CONSTRAINTS)
    assert all(type(back.constraints[j]) is type(c) for j, c in CONSTRAINTS.items())
    assert back == config and dump_config(back) == dump_config(config)
    text = dump_config(config)
    assert '[constraints."elbow/twist"]' in text and 'type = "cone"' in text and 'type = "kusudama"' in text


def test_a_table_is_parsed_once_into_its_object():
    text = (
        "version = 1\n[constraints.arm]\ntype = 'cone'\ndirection = [0, -1, 0]\nangle = 60\ntwist = [-30, 30]\n"
        "[constraints.leg]\ntype = 'twist'\nmin = -90\nmax = 90\n"
    )
    config = parse(text)
    assert config.constraints == {"arm": Kusudama((Cone((0, -1, 0), 60),), (-30, 30)), "leg": Twist(-90, 90)}
    # the object writes itself back as a table the reader takes (type = "twist" is written as "twist-only")
    assert config.constraints["leg"].to_table() == {"type": "twist-only", "min": -90.0, "max": 90.0}
    assert parse(dump_config(config)) == config


def test_a_table_given_in_code_is_parsed_with_its_key_path():
    config = Config(constraints={"arm": {"type": "hinge", "axis": [0, 0, 1], "min": -5, "max": 5}})
    assert config.constraints == {"arm": Hinge((0.0, 0.0, 1.0), -5.0, 5.0)}
    with pytest.raises(ConfigError) as err:
        Config(constraints={"pelvis/arm": {"type": "hinge", "axis": [0, 0, 1], "min": 5, "max": -5}}, path="x.toml")
    assert str(err.value).startswith('x.toml: constraints."pelvis/arm".min: range is inverted')


def test_both_readers_report_the_file_and_the_key_path(tmp_path):
    """The config keys and the constraint tables go through one reader: the same message shapes."""
    path = tmp_path / "robot.toml"
    cases = [
        ("[[effector]]\ntarget = 'a'\nsource = 'b'\n" * 3 + "position_weight = -1\n", "effector[3].position_weight",
         "-1 is out of range; allowed: at least 0 (a weight)"),
        ("[[effector]]\ntarget = 'a'\nsource = 'b'\noffset = [0, 'x', 0]\n", "effector[1].offset[1]",
         'expected a number, got a string "x"'),
        ("[constraints.arm]\ntype = 'hinge'\naxis = [0, 'x', 0]\nmin = 0\nmax = 1\n", "constraints.arm.axis[1]",
         'expected a number, got a string "x"'),
        ("[constraints.arm]\ntype = 'kusudama'\ncones = [{direction = [0, 1, 0], angel = 3}]\n",
         "constraints.arm.cones[0].angel", "unknown key in [constraints.arm.cones[0]]; allowed: direction, angle"
         "; did you mean angle?"),
        ("[constraints.arm]\ntype = 'hinge'\naxis = [0, 1, 0]\nmin = 0\nmax = inf\n", "constraints.arm.max",
         "expected a number, got a number inf, which is not finite"),
    ]  # fmt: skip
    for text, key, says in cases:
        path.write_text("version = 1\n" + text)
        with pytest.raises(ConfigError) as err:
            load_config(path)
        assert str(err.value) == f"{path}: {key}: {says}", str(err.value)


def test_pipeline_solves_with_the_configs_own_settings_and_constraints(tmp_path):
    """A Retargeter uses the [solver] settings as they are (every field) and the [constraints] objects."""
    from retarget.io import load
    from retarget.pipeline import Retargeter, joint_constraints

    source, target = load(SOURCE).skeleton, load(TARGET).skeleton
    knee = "calf_l"
    settings = SolverSettings(iterations=7, first_frame_iterations=30, acceleration=2, basis_length=0.3)
    effectors = (EffectorConfig("pelvis", "Hips"), EffectorConfig("foot_l", "LeftFoot", 1.0, 0.0))
    config = Config(solver=settings, effectors=effectors, constraints={knee: Hinge((1, 0, 0), 0, 120)})
    rt = Retargeter(source, target, load_config(save_config(config, tmp_path / "p.toml")))
    assert rt.settings == settings and rt.solver.settings == settings
    kinds, params = joint_constraints(rt.rig.target, rt.config, rt.rig.target_labels)
    assert kinds[target.index(knee)] == Hinge((1, 0, 0), 0, 120).pack(rt.rig.target, target.index(knee))[0]
    assert np.count_nonzero(kinds) == 1


def test_a_fixed_base_robot_does_not_translate_its_root(tmp_path):
    """solver_settings turns translate_root off for a robot without a free joint, whatever the file says."""
    from retarget.io import load
    from retarget.pipeline import Retargeter
    from retarget.robot_map import robot_config

    fixed = tmp_path / "fixed.xml"
    fixed.write_text(robot_xml().replace('<freejoint name="root"/>', ""))
    free = tmp_path / "free.xml"
    free.write_text(robot_xml())
    source = load(SOURCE).skeleton
    for path, moves in ((free, True), (fixed, False)):
        robot = load(path).skeleton
        rt = Retargeter(source, robot, robot_config(source, robot))
        assert rt.settings.translate_root is moves and rt.solver.settings.translate_root is moves
        assert dataclasses.replace(rt.settings, translate_root=True) == rt.config.solver


def test_solver_effectors_follow_the_file_order():
    from retarget.config import solver_effectors
    from retarget.skeleton import Skeleton

    target = Skeleton.from_offsets(["pelvis", "arm", "hand"], [-1, 0, 1], np.ones((3, 3)))
    config = Config(effectors=(EffectorConfig("pelvis/arm/hand", "x", 0.5, (1.0, 0.0, 2.0), 0.25, (0, 0.1, 0)),
                               EffectorConfig("pelvis", "y")))  # fmt: skip
    first, second = solver_effectors(config, target)
    assert (first.joint, first.position_weight, first.orientation_weight) == (2, 0.5, (1.0, 0.0, 2.0))
    assert (first.depth_falloff, first.offset) == (0.25, (0.0, 0.1, 0.0))
    assert (second.joint, second.orientation_weight) == (0, (1.0, 1.0, 1.0))
