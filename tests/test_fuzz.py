"""Fuzzing the two parsers of user text, the BVH reader and the config loader: whatever they are given, they
return a value or raise their one clear error, never anything else. Hypothesis, run briefly on every CI run."""

import os

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from retarget.config import load_config, parse_config
from retarget.errors import ConfigError, InputFileError
from retarget.io.bvh import read_bvh

VALID_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
  JOINT Leg
  {
    OFFSET 3 -10 0
    CHANNELS 3 Xrotation Yrotation Zrotation
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 90 0 1 2 3 4 5 6 7 8 9
1 91 0 1 2 3 4 5 6 7 8 9
2 92 0 1 2 3 4 5 6 7 8 9
"""
TOKENS = ["{", "}", "ROOT", "JOINT", "End", "Site", "OFFSET", "CHANNELS", "MOTION", "Frames:", "Frame", "Time:",
          "Xrotation", "Yposition", "nan", "inf", "-1e309", "3", "0", "-7.5", "\t", "\r\n", "\n", "x", ""]  # fmt: skip

FUZZ = settings(
    max_examples=int(os.environ.get("RETARGET_FUZZ_EXAMPLES", "150")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)


@st.composite
def mutated_bvh(draw):
    words = VALID_BVH.replace("\n", " \n ").split(" ")
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["delete", "insert", "replace", "truncate", "duplicate"]))
        k = draw(st.integers(0, len(words) - 1))
        if op == "delete":
            del words[k]
        elif op == "insert":
            words.insert(k, draw(st.sampled_from(TOKENS)))
        elif op == "replace":
            words[k] = draw(st.one_of(st.sampled_from(TOKENS), st.text(max_size=5)))
        elif op == "truncate":
            words = words[:k]
        else:
            words[k:k] = words[k : k + draw(st.integers(1, 8))]
        if not words:
            break
    return " ".join(words)


@FUZZ
@given(mutated_bvh())
def test_bvh_reader_never_crashes(tmp_path, text):
    path = tmp_path / "fuzz.bvh"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        anim = read_bvh(path, meters_per_unit=0.01)
    except InputFileError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)
    else:
        assert np.all(np.isfinite(anim.translations)) and np.all(np.isfinite(anim.rotations))


KEYS = ["version", "source", "target", "solver", "retarget", "effector", "constraints", "skeleton", "iterations",
        "first_frame_iterations", "tolerance", "dampening", "stabilize", "scale", "root_motion", "proportions",
        "contacts", "planting", "ground", "smoothing", "root_joint", "target", "position_weight", "orientation_weight",
        "depth_falloff", "offset", "name", "preset", "type", "axis", "min", "max", "cones", "direction", "angle",
        "twist", "bogus"]  # fmt: skip
scalars = st.one_of(st.integers(-5, 300), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
                    st.sampled_from(["auto", "scaled", "in_place", "chain", "humanoid", "hinge", "kusudama", "cone",
                                     "pelvis", "", "x"]))  # fmt: skip
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(KEYS), inner, max_size=5)),
    max_leaves=12,
)


@FUZZ
@given(st.dictionaries(st.sampled_from(KEYS), values, max_size=7))
def test_config_parser_never_crashes(data):
    try:
        parse_config({"version": 1, **data} if "version" not in data else data, "fuzz.toml")
    except ConfigError as exc:
        assert str(exc).startswith("fuzz.toml: ") and "\n" not in str(exc)


@FUZZ
@given(
    st.lists(st.sampled_from([*'[]{}=."\n #', "version", "= 1", "[[effector]]", "target", "\n[solver]\n"]), max_size=30)
)
def test_config_text_never_crashes(tmp_path, pieces):
    path = tmp_path / "fuzz.toml"
    path.write_text("".join(pieces))
    try:
        load_config(path)
    except ConfigError as exc:
        assert str(path) in str(exc)
