"""The hips placed for the target's legs (issue 15 point 2), measured from the written USD read back with usd-core
as ``benchmarks/bench_quality.py`` measures it: the feet from the hips joint, in each skeleton's legs (thigh +
shin), beside the bone directions they cost; and the same figure in the run's report.

The bounds are the figures measured with :func:`retarget.goals.hips_over_feet` (docs/quality.md, "Feet relative to
the hips") plus a margin: before it, from the hips joint the walk's feet were 10.4% of a leg off under the sample
robot's pelvis, CMU's 11.4%, CMU's 3.6% under the character's hips.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import variants as V

sys.path.insert(0, str(V.ROOT / "benchmarks"))
import bench_quality as B  # noqa: E402

from retarget.goals import hips_over_feet  # noqa: E402
from retarget.pipeline import make_retargeter, retarget_file  # noqa: E402

FRAMES = 300
TARGETS = {
    "robot": (V.SAMPLE_DATA / "target_robot.usda", V.ROBOT_LABELS),
    "character": (V.SAMPLE_DATA / "target_character.usda", V.CHARACTER_LABELS),
}
FEET = {  # % of a leg, the figure (measured: 5.7, 3.8, 3.3, 1.6) and the bone mean it costs (4.2, 4.5, 4.3)
    ("walk", "robot"): 6.2, ("cmu", "robot"): 4.3, ("cmu", "character"): 3.6, ("walk", "character"): 2.0,
}  # fmt: skip


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict:
    """name -> (source file, role table, variant): the originals and a variant of each (other rest, names,
    root bone, units)."""
    folder = tmp_path_factory.mktemp("hips")
    out = {}
    for base in V.load_sources(FRAMES):
        path = V.CMU_BVH if base.name == "cmu" else V.SAMPLE_DATA / "source_walk.usda"
        out[base.name] = (path, base.roles, base)
        v = V.z_up_cm(V.rename(V.ground_root(base), "ue5")) if base.name == "cmu" else V.rename(V.x_rest(base), "dot")
        out[f"{base.name}+variant"] = (V.write_usd(v, folder / f"{base.name}_variant.usda"), V.usd_roles(v), v)
    return out


def _measure(sources, name, target, tmp_path):
    if name not in sources:
        pytest.skip("the CMU clip is not beside the project")
    path, roles, _ = sources[name]
    tgt, labels = TARGETS[target]
    out = tmp_path / "out.usda"
    result = retarget_file(path, tgt, out, frames=(0, FRAMES))
    t_roles = V.roles_from_labels(tuple(labels), tuple(labels.values()))
    row = B.measure(B.read_source(path, FRAMES), roles, B.read_usd(out), t_roles, B.read_usd(tgt))
    return row, result


@pytest.mark.parametrize("pair", sorted(FEET))
@pytest.mark.parametrize("variant", [False, True])
def test_the_feet_hang_below_the_hips_joint_as_the_sources_do(sources, pair, variant, tmp_path):
    """The issue's figure from the hips joint within its bound, the bone directions within 5 degrees, and the
    report's per-foot ``hips_relative_error_leg`` (the same figure, the product's own) beside the benchmark's."""
    name, target = pair
    row, result = _measure(sources, name + ("+variant" if variant else ""), target, tmp_path)
    assert row["feet"] <= FEET[pair], row
    assert row["bone_mean"] <= 5.0, row
    feet = [f for f in result.report["feet"] if f["name"] in ("left_foot", "right_foot")]
    assert len(feet) == 2
    reported = 100 * np.mean([f["hips_relative_error_leg"] for f in feet])
    assert reported == pytest.approx(row["feet"], abs=0.5), (reported, row["feet"])


@pytest.mark.parametrize("name", ["walk", "cmu"])
def test_the_hips_come_down_only_over_other_legs(sources, name):
    """On the source's own skeleton the hips stay where the source's are (nothing to lower: the feet already hang
    from them as the source's); onto the robot, whose pelvis sits 18% of a leg above its hip joints, they come
    down (a few cm, never up)."""
    if name not in sources:
        pytest.skip("the CMU clip is not beside the project")
    from retarget.goals import build_goals
    from retarget.io import load

    clip = sources[name][2].animation
    robot = load(TARGETS["robot"][0]).skeleton
    drops = {}
    for who, target in (("self", clip.skeleton), ("robot", robot)):
        rig = make_retargeter(clip, target, None).rig
        seen = {}

        def spy(rig, root_goal, pos_goal, src_pos, seen=seen):
            seen["drop"] = hips_over_feet(rig, root_goal, pos_goal, src_pos)
            return seen["drop"]

        import retarget.goals as G

        saved, G.hips_over_feet = G.hips_over_feet, spy
        try:
            build_goals(rig, clip)
        finally:
            G.hips_over_feet = saved
        drops[who] = seen["drop"]
    assert np.abs(drops["self"]).max() < 1e-6, np.abs(drops["self"]).max()
    assert drops["robot"].min() >= 0.0 and 0.01 < drops["robot"].mean() < 0.1, drops["robot"].mean()
