"""Feet that stand on the floor and stay put (issue 15), measured on the written USD read back with usd-core, the
way the quality benchmark measures them: the sample walk, the CMU clip (when present) and a variant whose rest does
not stand and whose legs end at the ankle, each onto the character.

Per ankle, over the source's contact frames (the benchmark's: within 3% of a leg of the foot's lowest height and
slower than 0.25 leg/s): float (mean height above its standing rest height) and penetration (how far below it the
ankle ever goes) within 1% of a leg, slide no more than the source's and 0.01 leg/s; no pop at a release; no knee
snap.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import variants as V
from click.testing import CliRunner

sys.path.insert(0, str(V.ROOT / "benchmarks"))
import bench_quality as B  # noqa: E402

from retarget.pipeline import retarget_file  # noqa: E402
from retarget_cli.main import cli  # noqa: E402

FRAMES = 300
CHARACTER = V.SAMPLE_DATA / "target_character.usda"


def _no_toes_lying(base: V.Variant) -> V.Variant:
    return V.remove_parts(V.x_rest(base), ("toe",), "no_toes")


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict:
    """name -> (source file, role table)."""
    folder = tmp_path_factory.mktemp("feet")
    out = {}
    for base in V.load_sources(FRAMES):
        path = V.CMU_BVH if base.name == "cmu" else V.SAMPLE_DATA / "source_walk.usda"
        out[base.name] = (path, base.roles)
        if base.name == "walk":
            v = _no_toes_lying(base)
            out["walk+x_rest+no_toes"] = (V.write_usd(v, folder / "walk_lying_no_toes.usda"), V.usd_roles(v))
    return out


def _run(sources, name, tmp_path):
    if name not in sources:
        pytest.skip("the CMU clip is not beside the project")
    path, roles = sources[name]
    out = tmp_path / "out.usda"
    result = retarget_file(path, CHARACTER, out, frames=(0, FRAMES))
    t_roles = V.roles_from_labels(tuple(V.CHARACTER_LABELS), tuple(V.CHARACTER_LABELS.values()))
    return B.read_source(path, FRAMES), roles, B.read_usd(out), t_roles, B.read_usd(CHARACTER), result


def _contact(src: B.Motion, roles, side) -> np.ndarray:
    p = src.positions[:, src.index(roles[f"{side}_foot"])]
    leg = B.leg_length(src, roles)
    speed = np.linalg.norm(np.gradient(p[:, [0, 2]], 1 / src.fps, axis=0), axis=-1) / leg
    return (p[:, 1] - p[:, 1].min() < B.CONTACT_HEIGHT * leg) & (speed < B.CONTACT_SPEED)


def _knee_angles(m: B.Motion, roles, side) -> np.ndarray:
    hip, knee, ankle = (m.positions[:, m.index(roles[f"{side}_{r}"])] for r in ("thigh", "shin", "foot"))
    return B._angle(knee - hip, ankle - knee)


@pytest.mark.parametrize("name", ["walk", "cmu", "walk+x_rest+no_toes"])
def test_planted_feet_stand_on_the_ground_and_stay_put(sources, name, tmp_path):
    src, s_roles, out, t_roles, tgt_rest, _ = _run(sources, name, tmp_path)
    row = B.measure(src, s_roles, out, t_roles, tgt_rest)
    assert abs(row["float"]) <= 1.0, row["float"]  # % of a leg
    assert row["pen"] <= 1.0, row["pen"]
    assert row["slide"] <= min(row["src_slide"], 0.01), (row["slide"], row["src_slide"])
    s_leg, t_leg = B.leg_length(src, s_roles), B.leg_length(tgt_rest, t_roles)
    f = min(len(src.world), len(out.world))
    held = 0
    for side in ("left", "right"):
        contact = _contact(src, s_roles, side)[:f]
        held += contact.sum()
        # a release does not pop: the largest foot speed around the end of a contact
        sp = src.positions[:f, src.index(s_roles[f"{side}_foot"])]
        op = out.positions[:f, out.index(t_roles[f"{side}_foot"])]
        vs = np.linalg.norm(np.diff(sp, axis=0), axis=-1) * src.fps / s_leg
        vo = np.linalg.norm(np.diff(op, axis=0), axis=-1) * src.fps / t_leg
        for end in np.flatnonzero(np.diff(contact.astype(int)) == -1) + 1:
            window = slice(max(0, end - 4), min(f - 1, end + 4))
            assert vo[window].max() <= vs[window].max() + 0.5, (name, side, end)
        # no knee snap: the knee's largest frame-to-frame change within the source's plus 5 degrees
        ks, ko = _knee_angles(src, s_roles, side)[:f], _knee_angles(out, t_roles, side)[:f]
        assert np.abs(np.diff(ko)).max() <= np.abs(np.diff(ks)).max() + 5.0, (name, side)
    assert held > 0.1 * f, name  # the clip has contacts to judge


def test_the_same_feet_held_without_the_hold_slide_and_float(sources, tmp_path):
    """The figures above fail without the contacts: the same clip with ``contacts = false``."""
    path, roles = sources["walk"]
    cfg = tmp_path / "off.toml"
    runner = CliRunner()
    res = runner.invoke(cli, ["map", str(path), str(CHARACTER), "-o", str(cfg)])
    assert res.exit_code == 0, res.output
    text = cfg.read_text().replace("contacts = true", "contacts = false")
    assert "contacts = false" in text
    cfg.write_text(text)
    out = tmp_path / "off.usda"
    res = runner.invoke(cli, ["run", str(path), str(CHARACTER), "-c", str(cfg), "-o", str(out)])
    assert res.exit_code == 0, res.output
    t_roles = V.roles_from_labels(tuple(V.CHARACTER_LABELS), tuple(V.CHARACTER_LABELS.values()))
    row = B.measure(B.read_source(path, FRAMES), roles, B.read_usd(out), t_roles, B.read_usd(CHARACTER))
    assert row["slide"] > 0.01


def test_speed_only_contacts_hold_the_feet_too(sources, tmp_path):
    path, roles = sources["walk"]
    cfg = tmp_path / "speed.toml"
    runner = CliRunner()
    assert runner.invoke(cli, ["map", str(path), str(CHARACTER), "-o", str(cfg)]).exit_code == 0
    cfg.write_text(cfg.read_text().replace("contacts = true", 'contacts = "speed"'))
    out, report = tmp_path / "speed.usda", tmp_path / "speed.json"
    res = runner.invoke(
        cli, ["run", str(path), str(CHARACTER), "-c", str(cfg), "-o", str(out), "--report", str(report)]
    )
    assert res.exit_code == 0, res.output
    t_roles = V.roles_from_labels(tuple(V.CHARACTER_LABELS), tuple(V.CHARACTER_LABELS.values()))
    row = B.measure(B.read_source(path, FRAMES), roles, B.read_usd(out), t_roles, B.read_usd(CHARACTER))
    assert row["slide"] <= 0.01 and row["pen"] <= 1.0
    bad = tmp_path / "bad.toml"
    bad.write_text(cfg.read_text().replace('contacts = "speed"', 'contacts = "height"'))
    res = runner.invoke(cli, ["run", str(path), str(CHARACTER), "-c", str(bad), "-o", str(tmp_path / "b.usda")])
    assert res.exit_code == 1 and "retarget.contacts" in res.output and "Traceback" not in res.output


def test_summary_and_report_give_each_foot_beside_the_source(sources, tmp_path):
    import json

    path, _ = sources["walk"]
    out, report = tmp_path / "o.usda", tmp_path / "o.json"
    res = CliRunner().invoke(cli, ["run", str(path), str(CHARACTER), "-o", str(out), "--report", str(report)])
    assert res.exit_code == 0, res.output
    feet = json.loads(report.read_text())["feet"]
    names = {f["name"] for f in feet}
    assert {"left_foot", "right_foot"} <= names
    for f in feet:
        for key in ("slide_leg_per_s", "float_leg", "float_mm", "penetration_leg", "penetration_mm",
                    "hips_relative_error_leg", "hips_relative_error_mm", "source_slide_leg_per_s",
                    "source_float_mm", "source_penetration_mm"):  # fmt: skip
            assert np.isfinite(f[key]), key
        assert f["contact_frames"] > 20
        assert f"{f['name']}: {f['contact_frames']} contact frames" in res.output
    ankle = next(f for f in feet if f["name"] == "left_foot")
    # the report's figures are the file's: the planted ankle is still and on the ground
    assert ankle["slide_leg_per_s"] <= min(0.01, ankle["source_slide_leg_per_s"])
    assert abs(ankle["float_leg"]) <= 0.01 and ankle["penetration_leg"] <= 0.01
