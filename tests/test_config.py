"""The TOML config: every kind of mistake is a ConfigError naming the file and the key; dump and load round-trip."""

from __future__ import annotations

import numpy as np
import pytest

from retarget.config import (
    Config,
    EffectorConfig,
    RetargetConfig,
    SolverConfig,
    SourceConfig,
    TargetConfig,
    dump_config,
    load_config,
    save_config,
)
from retarget.constraints import Hinge
from retarget.errors import ConfigError, InputFileError
from retarget.skeleton import Skeleton

EFFECTOR = '[[effector]]\ntarget = "hand"\nsource = "LeftWrist"\n'


def write(tmp_path, text: str, name: str = "cfg.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def error(tmp_path, text: str) -> tuple[str, ConfigError]:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    return str(path), info.value


def skeletons() -> tuple[Skeleton, Skeleton]:
    source = Skeleton.from_offsets(["Hips", "Spine", "LeftWrist", "RightWrist"], [-1, 0, 1, 1], np.ones((4, 3)))
    target = Skeleton.from_offsets(["pelvis", "arm_l", "hand", "arm_r", "hand"], [-1, 0, 1, 0, 3], np.ones((5, 3)))
    return source, target


@pytest.mark.parametrize(
    ("text", "key", "says"),
    [
        ("version = 1\nfoo = 1\n", "foo", "unknown key at the top level; allowed: version, source, target"),
        ("version = 1\n[effectors]\n", "effectors", "did you mean effector?"),
        ("version = 1\n[solver]\nitertions = 3\n", "solver.itertions", "did you mean iterations?"),
        ("version = 1\n[retarget]\nroot = 'pelvis'\n", "retarget.root", "allowed: scale, root_motion, proportions"),
        ("version = 1\n[source]\nprim = '/A'\n", "source.prim", "allowed: skeleton"),
        (f"version = 1\n{EFFECTOR}\n{EFFECTOR}weight = 2\n", "effector[2].weight", "allowed: target, source"),
    ],
)
def test_unknown_keys(tmp_path, text, key, says):
    path, exc = error(tmp_path, text)
    assert str(exc).startswith(f"{path}: {key}: ")
    assert says in str(exc)
    assert exc.key == key and exc.path == path


@pytest.mark.parametrize(
    ("text", "key", "says"),
    [
        ("version = 1\n[solver]\niterations = '20'\n", "solver.iterations", "expected an integer 1 to 100000"),
        ("version = 1\n[solver]\niterations = 2.5\n", "solver.iterations", "got a number 2.5"),
        ("version = 1\n[solver]\nstabilize = 1\n", "solver.stabilize", "expected true or false, got an integer 1"),
        ("version = 1\n[solver]\ntolerance = true\n", "solver.tolerance", "expected a number (metres)"),
        ("version = 1\n[retarget]\ncontacts = 'yes'\n", "retarget.contacts", 'expected true, false or "speed"'),
        ("version = 1\n[retarget]\nscale = 'big'\n", "retarget.scale", 'expected "auto" or a positive number'),
        ("version = 1\n[retarget]\nground = nan\n", "retarget.ground", "expected a number (metres)"),
        ("version = 1\nsolver = 3\n", "solver", "expected a table [solver], got an integer 3"),
        ("version = 1\n[[solver]]\n", "solver", "not an array of tables"),
        ("version = 1\n[effector]\ntarget = 'a'\n", "effector", "expected an array of tables [[effector]]"),
        (f"version = 1\n{EFFECTOR}offset = [0, 1]\n", "effector[1].offset", "expected three numbers [x, y, z]"),
        (f"version = 1\n{EFFECTOR}offset = 'up'\n", "effector[1].offset", "got a string"),
        ("version = 1\n[[effector]]\ntarget = 3\nsource = 'a'\n", "effector[1].target", "expected a non-empty"),
        (f"version = 1\n{EFFECTOR}orientation_weight = 'high'\n", "effector[1].orientation_weight", "three, one"),
        ("version = 1\n[[effector]]\ntarget = 'hand'\n", "effector[1].source", "missing"),
        ("version = 1\n[source]\nskeleton = ''\n", "source.skeleton", "expected a non-empty string"),
        # the solver's own settings, every one a [solver] key (tests/test_config_model.py)
        ("version = 1\n[solver]\nacceleration = 1.5\n", "solver.acceleration", "expected an integer 0 to 8"),
        ("version = 1\n[solver]\nbasis_length = 'long'\n", "solver.basis_length", "expected a number (metres)"),
        ("version = 1\n[solver]\naggregate = 'auto'\n", "solver.aggregate", "expected true or false"),
        ("version = 1\n[solver]\ntranslate_root = 1\n", "solver.translate_root", "expected true or false, got an"),
        ("version = 1\n[solver]\nstabilise = true\n", "solver.stabilise", "did you mean stabilize?"),
    ],
)
def test_wrong_types(tmp_path, text, key, says):
    path, exc = error(tmp_path, text)
    assert str(exc).startswith(f"{path}: {key}: ")
    assert says in str(exc)


@pytest.mark.parametrize(
    ("text", "key", "says"),
    [
        ("version = 1\n[solver]\niterations = 0\n", "solver.iterations", "0 is out of range; allowed: 1 to 100000"),
        ("version = 1\n[solver]\ndampening = 0\n", "solver.dampening", "allowed: more than 0 to 180 (degrees)"),
        ("version = 1\n[solver]\ndampening = 200.0\n", "solver.dampening", "200 is out of range"),
        ("version = 1\n[solver]\ntolerance = -1e-3\n", "solver.tolerance", "allowed: 0 to 1 (metres)"),
        ("version = 1\n[retarget]\nscale = -2\n", "retarget.scale", "positive number, got an integer -2"),
        ("version = 1\n[retarget]\nsmoothing = -0.1\n", "retarget.smoothing", "allowed: 0 to 60 (seconds)"),
        (f"version = 1\n{EFFECTOR}position_weight = -1\n", "effector[1].position_weight", "allowed: at least 0"),
        (f"version = 1\n{EFFECTOR}depth_falloff = 1.5\n", "effector[1].depth_falloff", "allowed: 0 to 1"),
        (f"version = 1\n{EFFECTOR}orientation_weight = [1, -1, 0]\n", "effector[1].orientation_weight", ">= 0"),
        (f"version = 1\n{EFFECTOR}position_weight = 0\norientation_weight = 0\n", "effector[1]", "both 0"),
        ("version = 1\n[solver]\nacceleration = 9\n", "solver.acceleration", "9 is out of range; allowed: 0 to 8"),
        ("version = 1\n[solver]\nbasis_length = 0\n", "solver.basis_length", "allowed: more than 0 (metres)"),
    ],
)
def test_out_of_range(tmp_path, text, key, says):
    path, exc = error(tmp_path, text)
    assert str(exc).startswith(f"{path}: {key}: ")
    assert says in str(exc)


def test_bad_root_motion_lists_the_allowed_values(tmp_path):
    path, exc = error(tmp_path, "version = 1\n[retarget]\nroot_motion = 'walk'\n")
    assert str(exc) == f'{path}: retarget.root_motion: expected one of scaled | in_place | fixed, got a string "walk"'


@pytest.mark.parametrize(
    ("text", "key", "says"),
    [
        ("[solver]\n", "version", "missing; the first line of a config is `version = 1`"),
        ("version = 2\n", "version", "unsupported version 2; this retarget reads version 1"),
        ("version = '1'\n", "version", "unsupported version '1'; this retarget reads version 1"),
    ],
)
def test_version(tmp_path, text, key, says):
    path, exc = error(tmp_path, text)
    assert str(exc) == f"{path}: {key}: {says}"


def test_toml_syntax_error_names_the_line(tmp_path):
    path, exc = error(tmp_path, "version = 1\n[solver]\niterations = \n")
    assert str(exc).startswith(f"{path}: line 3, column 14: invalid TOML: ")
    path, exc = error(tmp_path, "version = 1\n[solver\n")
    assert "line 2" in str(exc) and "invalid TOML" in str(exc)
    path, exc = error(tmp_path, "version = 1\nversion = 1\n")
    assert "line 2" in str(exc)


def test_not_utf8_and_missing_file(tmp_path):
    path = tmp_path / "bin.toml"
    path.write_bytes(b"version = 1\n\xff\xfe")
    with pytest.raises(ConfigError, match=r"bin.toml: byte 12: not UTF-8"):
        load_config(path)
    with pytest.raises(InputFileError, match="no such file"):
        load_config(tmp_path / "none.toml")


def test_constraints_preset_and_tables(tmp_path):
    text = ("version = 1\n[constraints]\npreset = 'humanoid'\n"
            "[constraints.arm_l]\ntype = 'hinge'\naxis = [1, 0, 0]\nmin = 0\nmax = 150\n"
            "[constraints.\"pelvis/arm_r\"]\ntype = 'kusudama'\ncones = [{ direction = [0, -1, 0], angle = 60 }]\n"
            "twist = [-60, 60]\n")  # fmt: skip
    config = load_config(write(tmp_path, text))
    assert config.preset == "humanoid"
    assert config.constraints["arm_l"] == Hinge((1.0, 0.0, 0.0), 0.0, 150.0)  # parsed once, into the constraint
    assert set(config.constraints) == {"arm_l", "pelvis/arm_r"}
    for bad, key, says in [
        ("[constraints]\npreset = 'robot'\n", "constraints.preset", "expected one of humanoid"),
        ("[constraints]\narm_l = 3\n", "constraints.arm_l", "expected a table [constraints.arm_l]"),
        ("[constraints.arm_l]\ntype = 'ball'\n", "constraints.arm_l.type", "unknown constraint type 'ball'"),
        ("[constraints.arm_l]\ntype = 'hinge'\naxis = [1, 0, 0]\nmin = 0\nmax = 500\n", "constraints.arm_l.max", ""),
        ("[constraints.arm_l]\ntype = 'hinge'\naxis = [1, 0, 0]\nmin = 0\nmax = 90\nlimit = 1\n",
         "constraints.arm_l.limit", "unknown key"),
    ]:  # fmt: skip
        path, exc = error(tmp_path, "version = 1\n" + bad)
        assert str(exc).startswith(f"{path}: {key}: ") and says in str(exc)


def test_resolve_unknown_joint_with_close_matches(tmp_path):
    source, target = skeletons()
    text = f'version = 1\n{EFFECTOR}\n[[effector]]\ntarget = "pelvis"\nsource = "LeftWrst"\n'
    config = load_config(write(tmp_path, text.replace('target = "hand"', 'target = "pelvis/arm_l/hand"')))
    with pytest.raises(ConfigError) as info:
        config.resolve(source, target)
    path = str(tmp_path / "cfg.toml")
    assert str(info.value) == (f"{path}: effector[2].source: no joint 'LeftWrst' in the source skeleton; "
                               f"close matches: LeftWrist")  # fmt: skip


def test_resolve_errors_name_the_key(tmp_path):
    source, target = skeletons()
    cases = [
        (f"version = 1\n{EFFECTOR}", "effector[1].target",
         "joint name 'hand' is ambiguous in the target skeleton; use its path, one of pelvis/arm_l/hand, "
         "pelvis/arm_r/hand"),
        (f"version = 1\n{EFFECTOR.replace('hand', 'Pelvis')}", "effector[1].target",
         "no joint 'Pelvis' in the target skeleton; close matches: pelvis"),
        (f"version = 1\n{EFFECTOR.replace('hand', 'pelvis/arm_x')}", "effector[1].target",
         "close matches: pelvis/arm_r, pelvis/arm_l"),
        ("version = 1\n[constraints.elbow]\ntype = 'twist-only'\nmin = -1\nmax = 1\n", "constraints.elbow",
         "no joint 'elbow' in the target skeleton; its joints are pelvis, arm_l, hand, arm_r, hand"),
        (f"version = 1\n[retarget]\nroot_joint = 'arm_l'\n{EFFECTOR.replace('hand', 'pelvis')}", "retarget.root_joint",
         "no [[effector]] has target 'arm_l'"),
        ("version = 1\n[retarget]\nroot_joint = 'root'\n", "retarget.root_joint", "no joint 'root'"),
    ]  # fmt: skip
    for text, key, says in cases:
        path = write(tmp_path, text)
        with pytest.raises(ConfigError) as info:
            load_config(path).resolve(source, target)
        assert str(info.value).startswith(f"{path}: {key}: ") and says in str(info.value), str(info.value)


def test_resolve_gives_full_paths(tmp_path):
    source, target = skeletons()
    text = ('version = 1\n[retarget]\nroot_joint = "pelvis"\n[[effector]]\ntarget = "pelvis"\nsource = "Hips"\n'
            '[[effector]]\ntarget = "pelvis/arm_l/hand"\nsource = "LeftWrist"\n'
            '[[effector]]\ntarget = "pelvis/arm_l/hand"\nsource = "LeftWrist"\noffset = [0.0, 0.1, 0.0]\n'
            '[constraints.arm_l]\ntype = "twist-only"\nmin = -10\nmax = 10\n')  # fmt: skip
    config = load_config(write(tmp_path, text)).resolve(source, target)
    assert [(e.target, e.source) for e in config.effectors] == [
        ("pelvis", "Hips"), ("pelvis/arm_l/hand", "Hips/Spine/LeftWrist"), ("pelvis/arm_l/hand", "Hips/Spine/LeftWrist")
    ]  # fmt: skip
    assert config.effectors[2].offset == (0.0, 0.1, 0.0) and config.effectors[1].label == "hand"
    assert list(config.constraints) == ["pelvis/arm_l"] and config.retarget.root_joint == "pelvis"


def test_defaults():
    config = load_config_text("version = 1\n")
    assert config == Config.default()
    assert config.solver == SolverConfig(None, 200, None, 5.0, True)
    assert config.retarget == RetargetConfig("auto", "scaled", "chain", True, None, 0.0, None)
    assert config.effectors == () and config.constraints == {} and config.preset is None
    e = EffectorConfig("a", "b")
    assert (e.position_weight, e.orientation_weights, e.depth_falloff, e.offset) == (1.0, (1, 1, 1), 1.0, (0, 0, 0))


def load_config_text(text: str) -> Config:
    from retarget.config import loads_toml, parse_config

    return parse_config(loads_toml(text))


def test_round_trip(tmp_path):
    config = Config(
        source=SourceConfig("/Root/Skeleton"),
        target=TargetConfig(None),
        solver=SolverConfig(iterations=7, first_frame_iterations=90, tolerance=2.5e-6, dampening=12.5, stabilize=False),
        retarget=RetargetConfig(scale=0.83, root_motion="in_place", contacts=False, ground=-0.02, smoothing=0.05,
                                root_joint="pelvis"),
        effectors=(
            EffectorConfig("pelvis", "Hips", 1.0, 1.0, 1.0, name="hips"),
            EffectorConfig("pelvis/arm_l/hand", "Left \"Wrist\"", 0.0, (1.0, 0.5, 0.0), 0.25, (0.01, -0.02, 0.3)),
            EffectorConfig("pelvis/arm_l/hand", "LeftWrist", 0.3, 0.0),
        ),
        constraints={
            "arm_l": {"type": "hinge", "axis": [1.0, 0.0, 0.0], "min": 0.0, "max": 150.0},
            "pelvis/arm_r": {"type": "kusudama", "cones": [{"direction": [0, -1, 0], "angle": 60}], "twist": [-60, 60]},
        },
        preset="humanoid",
    )  # fmt: skip
    path = save_config(config, tmp_path / "full.toml", header="made by a test\n  indented line")
    text = path.read_text()
    assert text.startswith("# made by a test\n#   indented line\n")
    assert load_config(path) == config
    assert load_config(save_config(Config.default(), tmp_path / "default.toml")) == Config.default()
    assert not list(tmp_path.glob(".*partial*"))
    assert dump_config(load_config(path)) == dump_config(config)
