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
            v = V.z_up_cm(V.rename(V.ground_root(base), "ue5"))
            out["walk+root+ue5+z_up_cm"] = (V.write_usd(v, folder / "walk_root_ue5_z_up_cm.usda"), V.usd_roles(v))
        else:  # a ground root bone, UE5 names, Z up in centimetres
            v = V.z_up_cm(V.rename(V.ground_root(base), "ue5"))
            out["cmu+root+ue5+z_up_cm"] = (V.write_usd(v, folder / "cmu_root_ue5_z_up_cm.usda"), V.usd_roles(v))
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


@pytest.mark.parametrize(("target", "bound"), [("character", 0.015), ("robot", 0.02)])
def test_a_planted_toe_stands_still_on_the_whole_cmu_clip(sources, target, bound, tmp_path):
    """Issue 15 point 3 for the toes, as ``--report`` gives it: each toe's mean horizontal speed over all of its
    source contact frames, the whole CMU clip. The toe's direction from the held ankle is its held goal's, not the
    solved foot's: the foot turning about the vertical on a planted ankle slid the toe 0.063-0.076 leg/s (the ankle
    0.0001-0.003). Measured: 0.012 / 0.009 leg/s onto the character, 0.018 / 0.015 onto the robot (the source's own
    0.096 / 0.088); what is left is mostly heel-lift frames on which CMU's own toe moves 0.36-0.42 leg/s. The ankles
    stay as still as before, and a toe leaving its contact does not pop (the toe turned towards a goal that jumped
    back from its pivot's anchor once went 3.6 leg/s faster than the source's there)."""
    import json

    if "cmu" not in sources:
        pytest.skip("the CMU clip is not beside the project")
    out, report = tmp_path / "o.usdc", tmp_path / "o.json"
    target_file = V.SAMPLE_DATA / f"target_{target}.usda"
    res = CliRunner().invoke(cli, ["run", str(V.CMU_BVH), str(target_file), "-o", str(out), "--report", str(report)])
    assert res.exit_code == 0, res.output
    feet = {f["name"]: f for f in json.loads(report.read_text())["feet"]}
    toes = [f for name, f in feet.items() if "toe" in name]
    assert len(toes) == 2 and all(f["contact_frames"] > 1000 for f in toes), sorted(feet)
    for f in toes:
        assert f["slide_leg_per_s"] <= min(bound, f["source_slide_leg_per_s"]), f
        assert f["penetration_leg"] <= 0.01 and abs(f["float_leg"]) <= 0.01, f
    for f in feet.values():
        if f not in toes:
            assert f["slide_leg_per_s"] <= min(0.005, f["source_slide_leg_per_s"]), f
    # the releases (the benchmark's contacts): the toe's largest frame-to-frame speed within the source's + 0.5 leg/s
    path, s_roles = sources["cmu"]
    src, got = B.read_source(path, None), B.read_usd(out)
    labels = V.CHARACTER_LABELS if target == "character" else V.ROBOT_LABELS
    t_roles = V.roles_from_labels(tuple(labels), tuple(labels.values()))
    s_leg, t_leg = B.leg_length(src, s_roles), B.leg_length(B.read_usd(target_file), t_roles)
    n = min(len(src.world), len(got.world))
    for side in ("left", "right"):
        sp = src.positions[:n, src.index(s_roles[f"{side}_toe"])]
        op = got.positions[:n, got.index(t_roles[f"{side}_toe"])]
        speed = np.linalg.norm(np.gradient(sp[:, [0, 2]], 1 / src.fps, axis=0), axis=-1) / s_leg
        contact = (sp[:, 1] - sp[:, 1].min() < B.CONTACT_HEIGHT * s_leg) & (speed < B.CONTACT_SPEED)
        vs = np.linalg.norm(np.diff(sp, axis=0), axis=-1) * src.fps / s_leg
        vo = np.linalg.norm(np.diff(op, axis=0), axis=-1) * src.fps / t_leg
        ends = np.flatnonzero(np.diff(contact.astype(int)) == -1) + 1
        assert len(ends) >= 2, side
        for end in ends:
            window = slice(max(0, end - 4), min(n - 1, end + 4))
            assert vo[window].max() <= vs[window].max() + 0.5, (side, end)


ROBOT = V.SAMPLE_DATA / "target_robot.usda"


def _on(sources, name, target, labels, tmp_path):
    if name not in sources:
        pytest.skip("the CMU clip is not beside the project")
    path, roles = sources[name]
    out = tmp_path / f"{name}.{target.stem}.usda"
    result = retarget_file(path, target, out, frames=(0, FRAMES))
    t_roles = V.roles_from_labels(tuple(labels), tuple(labels.values()))
    return B.read_source(path, FRAMES), roles, B.read_usd(out), t_roles, B.read_usd(target), result


@pytest.mark.parametrize("name", ["walk", "cmu"])
def test_the_feet_keep_their_place_under_the_hips(sources, name, tmp_path):
    """Hips-relative feet (the benchmark's ``feet%``) onto the character, whose hips sit lower above its thighs
    than either source's: its pelvis height scales by the legs' ratio, not below, and the hips give way only where
    its legs cannot reach (the standing hips' ratio alone left CMU's 5.7% of a leg off)."""
    src, s_roles, out, t_roles, tgt_rest, _ = _on(sources, name, CHARACTER, V.CHARACTER_LABELS, tmp_path)
    row = B.measure(src, s_roles, out, t_roles, tgt_rest)
    assert row["feet"] <= {"walk": 2.0, "cmu": 4.2}[name], row["feet"]
    assert row["bone_mean"] <= 5.0 and abs(row["float"]) <= 1.0 and row["pen"] <= 1.0, row


@pytest.mark.parametrize("name", ["walk", "cmu"])
def test_a_robots_planted_ankles_stay_put(sources, name, tmp_path):
    """The robot's split hip (yaw, roll, pitch) reaches a held ankle's goal off the leg's plane with its roll
    joint: the ankle is still during the source's contacts (it crept 0.011-0.016 leg/s in-plane only)."""
    src, s_roles, out, t_roles, tgt_rest, _ = _on(sources, name, ROBOT, V.ROBOT_LABELS, tmp_path)
    row = B.measure(src, s_roles, out, t_roles, tgt_rest)
    assert row["slide"] <= min(0.01, row["src_slide"]), (row["slide"], row["src_slide"])
    assert abs(row["float"]) <= 1.0 and row["pen"] <= 1.0 and row["bone_mean"] <= 9.0, row


def test_roll_onto_brings_the_legs_plane_onto_the_goal():
    from retarget.post_solve import roll_onto
    from retarget.rotations import quat_rotate

    rng = np.random.default_rng(3)
    f = 50
    pivot = rng.normal(size=(f, 3)) * 0.02
    hip = pivot + np.array([0.015, -0.02, 0.0])
    normal = np.tile([1.0, 0.0, 0.0], (f, 1))
    up = np.tile([0.0, 1.0, 0.0], (f, 1))
    goal = hip + np.column_stack([rng.uniform(-0.05, 0.05, f), rng.uniform(-0.6, -0.4, f), rng.uniform(-0.2, 0.2, f)])
    q = roll_onto(pivot, hip, normal, goal, up, np.ones(f))
    h, n = pivot + quat_rotate(q, hip - pivot), quat_rotate(q, normal)
    assert np.abs(np.sum((goal - h) * n, axis=-1)).max() < 1e-9  # the goal lies in the turned plane
    axis = np.cross(up, normal)
    assert np.abs(np.sum(quat_rotate(q, axis) * axis, axis=-1) - 1).max() < 1e-9  # a turn about the roll axis
    assert np.allclose(roll_onto(pivot, hip, normal, goal, up, np.zeros(f)), [0, 0, 0, 1])


def test_the_pivot_figure_sees_a_planted_toe_that_slides(sources):
    """The benchmark's pivots (issue 15 point 3): the toe joint's horizontal speed on the source's heel-lift frames
    (toe in contact, ankle not) and the heel point's on its heel-strike frames (ankle in contact, toe not). The walk
    against itself gives its own figures; the same walk with its toe dragged 0.1 leg/s gives that much more."""
    path, roles = sources["walk"]
    src = B.read_source(path, FRAMES)
    f, leg = len(src.world), B.leg_length(src, roles)
    same = B.pivots(src, roles, src, roles, f, leg, leg)
    assert same["pivot_toe"] == pytest.approx(same["src_pivot_toe"]) and same["src_pivot_toe"] > 0
    assert same["pivot_heel"] == pytest.approx(same["src_pivot_heel"]) and np.isfinite(same["src_pivot_heel"])
    dragged = src.world.copy()
    toe = src.index(roles["left_toe"])
    dragged[:, toe, 0, 3] += 0.1 * leg * np.arange(f) / src.fps  # the left toe slides along x
    moved = B.pivots(src, roles, B.Motion(src.names, src.parents, dragged, src.rest, src.fps), roles, f, leg, leg)
    assert moved["pivot_toe"] > same["pivot_toe"] + 0.02, (moved, same)
    assert moved["pivot_heel"] == pytest.approx(same["pivot_heel"])  # the heel point is the ankle's, not the toe's


HEEL_LIFT = 0.05
"""Leg lengths: a source ankle this far above its lowest, with its toe in contact, has lifted its heel."""


def _toe_on_heel_lifts(src: B.Motion, s_roles, out: B.Motion, t_roles, tgt_rest: B.Motion) -> tuple[float, float]:
    """Mean horizontal toe speed (leg/s), output and source, on the frames where the source's toe is in contact (the
    benchmark's rule) and its ankle has risen more than ``HEEL_LIFT`` above its lowest: the heel lifts proper, not
    the benchmark's pivot frames whose ankle has only just left its contact."""
    f = min(len(src.world), len(out.world))
    s_leg, t_leg = B.leg_length(src, s_roles), B.leg_length(tgt_rest, t_roles)
    speed = lambda p, leg: np.linalg.norm(np.gradient(p[:, [0, 2]], 1 / src.fps, axis=0), axis=-1) / leg  # noqa: E731
    got, own = [], []
    for side in ("left", "right"):
        ankle = src.positions[:f, src.index(s_roles[f"{side}_foot"])]
        toe = src.positions[:f, src.index(s_roles[f"{side}_toe"])]
        planted = (toe[:, 1] - toe[:, 1].min() < B.CONTACT_HEIGHT * s_leg) & (speed(toe, s_leg) < B.CONTACT_SPEED)
        lifted = planted & (ankle[:, 1] - ankle[:, 1].min() > HEEL_LIFT * s_leg)
        got.append(speed(out.positions[:f, out.index(t_roles[f"{side}_toe"])], t_leg)[lifted])
        own.append(speed(toe, s_leg)[lifted])
    return float(np.concatenate(got).mean()), float(np.concatenate(own).mean())


@pytest.mark.parametrize(
    ("name", "target", "pivot", "lifted"),
    # measured: walk onto the character 0.060 / 0.086 leg/s (without the pivot 0.184 / 0.235), onto the robot
    # 0.085 / 0.102 (0.309 / 0.370), CMU 0.033 / 0.126 (0.035 / 0.180, its own 0.041 / 0.133)
    [("walk", "character", 0.09, 0.12), ("walk", "robot", 0.12, 0.15),
     ("walk+root+ue5+z_up_cm", "character", 0.09, 0.12), ("cmu", "character", None, None)],
)  # fmt: skip
def test_a_heel_lift_turns_the_foot_on_its_planted_toe(sources, name, target, pivot, lifted, tmp_path):
    """Issue 15 point 3: the toe stays planted while the heel lifts (the ankle's goal follows from the held toe and
    the foot's turn with the target's own foot); the benchmark's toe pivot and the toe's speed over the heel lifts
    proper, the source's own where no figure is given, and the planted ankle's slide no worse."""
    path, labels = (CHARACTER, V.CHARACTER_LABELS) if target == "character" else (ROBOT, V.ROBOT_LABELS)
    src, s_roles, out, t_roles, tgt_rest, _ = _on(sources, name, path, labels, tmp_path)
    row = B.measure(src, s_roles, out, t_roles, tgt_rest)
    got, own = _toe_on_heel_lifts(src, s_roles, out, t_roles, tgt_rest)
    assert row["pivot_toe"] <= (pivot or row["src_pivot_toe"]), (row["pivot_toe"], row["src_pivot_toe"])
    assert got <= (lifted or own), (got, own)
    assert row["slide"] <= min(0.01, row["src_slide"]), (row["slide"], row["src_slide"])


@pytest.mark.parametrize(("name", "target"), [("walk", "character"), ("cmu", "character"), ("cmu", "robot")])
def test_the_limits_are_asked_only_where_a_reach_moves_the_legs(sources, name, target, monkeypatch, tmp_path):
    """The legs' limit trials skip the frames a reach leaves within ``UNMOVED`` (the second reach, for the pivots,
    leaves 28% of CMU's so) and give exactly the legs that asking on every frame gives: the pose as solved, caught
    on its way into reach_feet, reached with the real solver's limits both ways."""
    import retarget.pipeline as P
    from retarget import post_solve

    if name not in sources:
        pytest.skip("the CMU clip is not beside the project")
    caught = []

    def catch(*args):
        caught.append(args)
        return post_solve.reach_feet(*args)

    monkeypatch.setattr(P, "reach_feet", catch)
    frames = None if name == "cmu" else (0, FRAMES)
    retarget_file(sources[name][0], V.SAMPLE_DATA / f"target_{target}.usda", tmp_path / "o.usda", frames=frames)
    rig, goals, rotations, translations, fps, violation = caught[0]
    assert goals.pivot is not None and goals.pivot.any()  # the second reach runs

    def reached(unmoved: float) -> tuple[np.ndarray, np.ndarray, list[int]]:
        asked = []

        def counted(rot):
            asked.append(len(rot))
            return violation(rot)

        monkeypatch.setattr(post_solve, "UNMOVED", unmoved)
        return (*post_solve.reach_feet(rig, goals, rotations, translations, fps, counted), asked)

    rot, trans, asked = reached(1e-9)
    every_rot, every_trans, every_asked = reached(-1.0)
    assert every_asked == [len(rotations)] * 10  # two reaches, each: before and four fractions
    assert np.array_equal(rot, every_rot) and np.array_equal(trans, every_trans)
    if name == "cmu":  # measured 1969 of 2752 onto the character
        assert len(asked) == 10 and asked[5] < 0.85 * len(rotations)
