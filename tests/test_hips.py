"""The hips placed for the target's legs (issue 15 point 2), measured from the written USD read back with usd-core
as ``benchmarks/bench_quality.py`` measures it: the feet from the hips joint, in each skeleton's legs (thigh +
shin), beside the bone directions; and the same figure in the run's report.

The bounds are the figures measured (docs/quality.md, "Feet relative to the hips") plus a margin. Horizontally the
feet are where the source's are from the hips joint (CMU's were 10.3% of a leg off under the robot's pelvis while
the hips carried the hip joints over the source's, 11.4% in all); what is left is vertical, the build: the robot's
pelvis sits 18% of a leg above its hip joints, the walk's Hips 8%, and the pelvis height follows the standing hip
heights' ratio (issue 15 point 2), so straight source legs give straight target legs. Onto the character, whose
hips joint sits lower above its hip joints than CMU's, the legs may be up to 4.5% of a leg straighter than the
source's before the hips give way (:data:`retarget.goals.OWN_MARGIN`; 3.3% off with 2%).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import variants as V

sys.path.insert(0, str(V.ROOT / "benchmarks"))
import bench_quality as B  # noqa: E402

from retarget.pipeline import retarget_file  # noqa: E402

FRAMES = 300
TARGETS = {
    "robot": (V.SAMPLE_DATA / "target_robot.usda", V.ROBOT_LABELS),
    "character": (V.SAMPLE_DATA / "target_character.usda", V.CHARACTER_LABELS),
}
FEET = {  # % of a leg, the figure (measured: 10.4, 5.3, 2.8, 1.6): the 3% where only the build is left
    ("walk", "robot"): 10.9, ("cmu", "robot"): 5.8, ("cmu", "character"): 3.0, ("walk", "character"): 2.0,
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
    src, output = B.read_source(path, FRAMES), B.read_usd(out)
    row = B.measure(src, roles, output, t_roles, B.read_usd(tgt))
    # the horizontal part of the feet-from-the-hips-joint figure, % of a leg (the benchmark's heading and legs)
    s = {r: src.positions[:, src.index(roles[r])] for r in ("hips", "left_foot", "right_foot")}
    o = {r: output.positions[:, output.index(t_roles[r])] for r in ("hips", "left_foot", "right_foot")}
    s_leg, t_leg, turn = B.leg_length(src, roles), B.leg_length(B.read_usd(tgt), t_roles), B._yaw(row["heading"])
    flat = [
        ((s[f] - s["hips"]) / s_leg @ turn.T - (o[f] - o["hips"]) / t_leg)[:, [0, 2]]
        for f in ("left_foot", "right_foot")
    ]
    row["feet_flat"] = 100 * float(np.mean([np.linalg.norm(d, axis=-1).mean() for d in flat]))
    return row, result


@pytest.mark.parametrize("pair", sorted(FEET))
@pytest.mark.parametrize("variant", [False, True])
def test_the_feet_hang_below_the_hips_joint_as_the_sources_do(sources, pair, variant, tmp_path):
    """The issue's figure from the hips joint within its bound, its horizontal part within 3.5% of a leg, the bone
    directions within 5 degrees, and the report's per-foot ``hips_relative_error_leg`` (the same figure, the
    product's own) beside the benchmark's."""
    name, target = pair
    row, result = _measure(sources, name + ("+variant" if variant else ""), target, tmp_path)
    assert row["feet"] <= FEET[pair], row
    assert row["feet_flat"] <= 3.5, row  # measured 1.2-3.0; CMU onto the robot 10.3 with the hip joints' shift
    assert row["bone_mean"] <= 5.0, row
    feet = [f for f in result.report["feet"] if f["name"] in ("left_foot", "right_foot")]
    assert len(feet) == 2
    reported = 100 * np.mean([f["hips_relative_error_leg"] for f in feet])
    assert reported == pytest.approx(row["feet"], abs=0.5), (reported, row["feet"])
