"""The pipeline's parts called on their own, with small hand-made values (no Retargeter, no files):

* contacts (:mod:`retarget.contacts`) on a synthetic foot track;
* goals (:mod:`retarget.goals`) for a two-chain skeleton built into a :class:`retarget.rig.Rig`;
* the report (:class:`retarget.report.Report`) from a hand-built rig, clip and solve outcome.

Expected values are computed here from the inputs (forward kinematics by hand, the track's own frames).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from retarget.animation import Animation
from retarget.config import Config, EffectorConfig, RetargetConfig
from retarget.contacts import Feet, foot_effectors, foot_heights, plant_feet, source_contacts, source_ground
from retarget.goals import SOFT_REACH, Goals, build_goals, copy_rotations, leg_effectors, soft_reach
from retarget.report import Report, SolveOutcome, build_report
from retarget.rig import build_rig, effector_map
from retarget.rotations import matrix_to_quat, quat_angle_between, quat_from_rotvec
from retarget.skeleton import Skeleton

FPS = 30.0


# --- contacts on a synthetic foot track ------------------------------------------------------------------------
def _feet(leg: float = 1.0) -> Feet:
    """Effector 0 a hand (no foot), effector 1 a foot on source joint 1 / target joint 2; both rests stand with
    the foot joint 0.1 m above the lowest body joint (0)."""
    source_rest = np.array([[0.0, 1.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.0]])
    target_rest = np.array([[0.0, 2.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.1, 0.0]])
    return Feet.of(np.array([0, 1]), np.array([1, 2]), (1,), source_rest, target_rest, np.arange(3), np.arange(3),
                   leg, 2 * leg)  # fmt: skip


def _step_track(frames: int = 90) -> tuple[np.ndarray, slice, slice]:
    """``(F, 3, 3)`` source joint positions: joint 1 (the foot) stands at ``z = 0`` for the first third, swings
    forward 0.6 m lifted by up to 0.2 m, then stands at ``z = 0.6``; its floor is 0.05 m up (a clip whose floor is
    not at zero), the foot joint 0.1 m above it when standing."""
    pos = np.zeros((frames, 3, 3))
    third = frames // 3
    s = np.linspace(0.0, 1.0, third)
    foot = np.zeros((frames, 3))
    foot[third : 2 * third, 2] = 0.6 * s
    foot[2 * third :, 2] = 0.6
    foot[third : 2 * third, 1] = 0.2 * np.sin(np.pi * s)
    foot[:, 1] += 0.05 + 0.1
    pos[:, 1] = foot
    pos[:, 0] = foot + [0.0, 0.85, 0.0]  # the hips above it
    pos[:, 2] = foot - [0.0, 0.1, 0.0]  # a toe-like lowest point
    return pos, slice(0, third), slice(2 * third, frames)


def test_foot_effectors_are_the_joints_low_in_the_standing_rest():
    rest = np.array([[0.0, 1.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.05, 0.0], [0.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    body = np.arange(4)  # joint 4 is a helper below the floor: not body
    assert foot_effectors(rest, body, np.array([0, 1, 2, 3]), 1.0) == (2, 3)
    assert foot_effectors(rest, np.arange(5), np.array([0, 1, 2, 3]), 1.0) == ()  # the helper is the floor


def test_contacts_on_a_synthetic_step():
    feet, (pos, first, last) = _feet(), _step_track()
    contact = source_contacts(feet, pos, FPS)
    assert contact.shape == (90, 2) and not contact[:, 0].any()  # the hand is no foot
    assert contact[first, 1][3:-3].all() and contact[last, 1][3:-3].all()
    assert not contact[40:50, 1].any()  # mid-swing: high and fast
    # the ground: the foot's level while standing less its standing clearance
    assert source_ground(feet, pos, contact, np.arange(3)) == pytest.approx(0.05, abs=1e-9)
    # a foot that never touches: the clip's floor (its lowest joint, the toe, 0.05 m up)
    assert source_ground(feet, pos, np.zeros_like(contact), np.arange(3)) == pytest.approx(0.05, abs=1e-9)
    # speed alone: the lifted but slow start of a swing still counts; the fast middle does not
    speed = source_contacts(feet, pos, FPS, speed_only=True)
    assert speed[first, 1][3:-3].all() and not speed[40:50, 1].any()


def test_foot_heights_and_planting_on_the_target():
    feet, (pos, first, last) = _feet(), _step_track()
    contact = source_contacts(feet, pos, FPS)
    goals = np.zeros((90, 2, 3))
    goals[:, 1] = 2.0 * pos[:, 1] + [0.01, 0.0, 0.0]  # the foot's goal, scaled, with a small drift
    goals[:, 1, 0] += np.linspace(0.0, 0.05, 90)  # sliding while standing
    ground = 0.3
    heights = foot_heights(feet, pos, goals, 0.05, ground, 2.0)
    # standing on the source's ground: the target's foot joint at its own clearance above the target's ground
    assert np.allclose(heights[first, 1, 1], ground + 0.1) and np.allclose(heights[last, 1, 1], ground + 0.1)
    assert heights[45, 1, 1] == pytest.approx(ground + 0.1 + 2.0 * 0.2, abs=0.02)  # the lift, scaled
    assert np.array_equal(heights[:, 0], goals[:, 0])  # the hand is left alone
    held = plant_feet(feet, contact, heights, FPS, ground)
    inside = np.flatnonzero(contact[:, 1])
    run = inside[inside < 30]
    assert np.ptp(held[run, 1, 0]) < 1e-9 and np.ptp(held[run, 1, 2]) < 1e-9  # held still while standing
    assert np.ptp(heights[run, 1, 0]) > 0.01  # where the free goal slid
    assert held[:, 1, 1].min() >= ground + 0.1 - 1e-12  # never below its standing height


def test_the_source_ground_from_its_mapped_ankles_and_a_toeless_target_on_its_sole():
    """An ankle (source joint 1) and a toe (joint 2) whose track stands 3 cm lower than its rest clearance says:
    the source's ground comes from the ankle when it is a source ankle mapped onto the target's, else from both;
    a target's sole (metres below its lowest joint) raises every foot's standing height above the ground."""
    pos, first, last = _step_track()
    pos[:, 2, 1] -= 0.03
    source_rest = np.array([[0.0, 1.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.0]])
    target_rest = np.array([[0.0, 2.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.0]])

    def feet(sole=0.0, ankles=()):
        return Feet.of(np.array([1, 2]), np.array([1, 2]), (0, 1), source_rest, target_rest, np.arange(3),
                       np.arange(3), 1.0, 2.0, sole, ankles)  # fmt: skip

    contact = source_contacts(feet(), pos, FPS)
    assert contact[first].all() and contact[last].all()
    assert source_ground(feet(ankles=(1,)), pos, contact, np.arange(3)) == pytest.approx(0.05, abs=1e-9)
    assert source_ground(feet(), pos, contact, np.arange(3)) == pytest.approx(0.035, abs=1e-9)  # both levels
    assert source_ground(feet(ankles=(2,)), pos, contact, np.arange(3)) == pytest.approx(0.02, abs=1e-9)
    soled = feet(0.04, (1,))
    assert np.allclose(soled.target_clearance, [0.24, 0.04])
    heights = foot_heights(soled, pos, np.zeros((90, 2, 3)), 0.05, 0.3, 2.0)
    assert np.allclose(heights[first, 0, 1], 0.3 + 0.24)  # the ankle stands its clearance and the sole up
    held = plant_feet(soled, contact, heights, FPS, 0.3)
    assert held[:, 1, 1].min() >= 0.3 + 0.04 - 1e-12


# --- goals for a two-chain skeleton -----------------------------------------------------------------------------
PATHS = ("root", "root/a1", "root/a1/a2", "root/b1", "root/b1/b2")


def _two_chains(size: float = 1.0) -> Skeleton:
    """A root 1 m up (times ``size``) with two chains of two 0.5 m bones hanging from it, standing on y = 0."""
    t = size * np.array([[0.0, 1.0, 0.0], [0.1, -0.5, 0.0], [0.0, -0.5, 0.0], [-0.1, -0.5, 0.0], [0.0, -0.5, 0.0]])
    return Skeleton(PATHS, np.array([-1, 0, 1, 0, 3]), t, np.tile([0.0, 0.0, 0.0, 1.0], (5, 1)))


def _clip(skel: Skeleton, frames: int = 12) -> Animation:
    """The root walks 5 cm along +z (slowly: the feet stay planted) while turning about y; each chain twists
    about its own vertical bone, so no joint changes height."""
    rot = np.tile(skel.rest_rotations, (frames, 1, 1))
    turn = np.linspace(0.0, 0.6, frames)
    rot[:, 0] = quat_from_rotvec(np.outer(turn, [0.0, 1.0, 0.0]))
    rot[:, 1] = quat_from_rotvec(np.outer(-turn, [0.0, 1.0, 0.0]))
    rot[:, 3] = quat_from_rotvec(np.outer(0.5 * turn, [0.0, 1.0, 0.0]))
    trans = np.tile(skel.rest_translations, (frames, 1, 1))
    trans[:, 0, 2] = np.linspace(0.0, 0.05, frames)
    return Animation(skel, trans, rot, np.arange(frames, dtype=np.float64), FPS)


def _config(**retarget) -> Config:
    effectors = tuple(EffectorConfig(p.rsplit("/", 1)[-1], p.rsplit("/", 1)[-1]) for p in PATHS)
    return Config(effectors=effectors, retarget=RetargetConfig(**retarget))


def test_goals_of_a_two_chain_skeleton_onto_itself_are_the_source_pose():
    skel = _two_chains()
    clip = _clip(skel)
    rig = build_rig(skel, skel, _config())
    assert rig.effectors.feet == (2, 4) and rig.effectors.root == 0 and rig.ground == 0.0
    assert rig.alignment.scale == pytest.approx(1.0)
    goals = build_goals(rig, clip)
    assert isinstance(goals, Goals)
    world = clip.world_transforms()
    pos = world[..., :3, 3]
    assert np.allclose(goals.positions[:, [0, 1, 3]], pos[:, [0, 1, 3]], atol=1e-9)
    assert np.allclose(goals.positions[:, [2, 4], 1], 0.0, atol=1e-9)  # the feet on the ground
    assert np.allclose(goals.root_positions, world[:, 0, :3, 3], atol=1e-9)
    assert np.degrees(quat_angle_between(goals.rotations, matrix_to_quat(world[..., :3, :3]))).max() < 1e-6
    # every joint mapped: the copied start is the clip's own local rotations
    assert np.degrees(quat_angle_between(goals.initial_rotations, clip.rotations)).max() < 1e-4
    # the slow feet are planted: their goals stand still where the source's foot is in the median
    assert goals.contact[:, [2, 4]].all() and not goals.contact[:, [0, 1, 3]].any()
    assert np.ptp(goals.positions[:, [2, 4]], axis=0).max() < 1e-12
    assert np.allclose(goals.positions[0][[2, 4]][:, [0, 2]], np.median(pos[:, [2, 4]], axis=0)[:, [0, 2]])


def test_goals_onto_a_two_chain_skeleton_twice_the_size():
    src, tgt = _two_chains(), _two_chains(2.0)
    clip = _clip(src)
    rig = build_rig(src, tgt, _config(contacts=False))
    assert rig.alignment.scale == pytest.approx(2.0)
    goals = build_goals(rig, clip)
    world = clip.world_positions()
    # the root goes twice as far, at its own height; the feet stay on the ground
    assert np.allclose(goals.root_positions[:, 2], 2.0 * world[:, 0, 2], atol=1e-9)
    assert np.allclose(goals.root_positions[:, 1], 2.0, atol=1e-9)
    assert np.allclose(goals.positions[:, [2, 4], 1], 0.0, atol=1e-9)
    assert np.allclose(goals.positions, 2.0 * world, atol=1e-9)
    assert not goals.contact.any()  # contacts off: nothing is held
    # the legs (from the root effector's joint down to the feet) are the chains' joints
    assert leg_effectors(rig.target, rig.effectors) == {1, 2, 3, 4}


def test_copy_rotations_turns_only_the_mapped_joints():
    skel = _two_chains()
    f = 3
    goal = quat_from_rotvec(np.tile([[0.0, 0.0, 0.4]], (f, 1)))[:, None]  # (F, 1, 4): b1's world rotation
    local = copy_rotations(skel, skel.rest_rotations, np.array([3]), goal)
    world = matrix_to_quat(skel.forward_kinematics(skel.rest_translations, local)[..., :3, :3])
    assert np.degrees(quat_angle_between(world[:, 3], goal[:, 0])).max() < 1e-9
    rest = np.tile(skel.rest_rotations, (f, 1, 1))
    assert np.allclose(local[:, [0, 1, 2, 4]], rest[:, [0, 1, 2, 4]])  # b2 follows b1 in the world


def test_soft_reach_is_continuous_and_never_reaches_the_leg():
    d = np.linspace(0.0, 1.5, 1501)  # farther, the gap to the leg is below float precision
    out = soft_reach(d, 1.0)
    assert np.all(out < 1.0) and np.all(np.diff(out) >= 0) and np.abs(np.diff(out)).max() < 2e-3
    assert np.array_equal(out[d <= SOFT_REACH], d[d <= SOFT_REACH])


def test_an_effector_map_without_effectors_names_the_config():
    from retarget.errors import ConfigError

    skel = _two_chains()
    with pytest.raises(ConfigError, match="no effectors"):
        effector_map(skel, skel, Config(path="mine.toml"))


# --- the report from hand-built inputs --------------------------------------------------------------------------
def test_report_keys_and_values_from_hand_built_inputs():
    skel = _two_chains()
    clip = _clip(skel, frames=6)
    rig = build_rig(skel, skel, _config())
    goals = build_goals(rig, clip)
    f, e = clip.num_frames, len(rig.effectors)
    pos_err = np.tile(np.array([0.001, 0.002, 0.003, 0.004, 0.005]), (f, 1))
    rot_err = np.full((f, e), 0.5)
    passes = np.array([3, 4, 5, 3, 4, 5])
    violation = np.zeros((f, skel.num_joints))
    copied = np.zeros((f, skel.num_joints))
    copied[2, 3] = 7.0  # one joint of the copied pose 7 degrees outside its limits on one frame
    outcome = SolveOutcome(pos_err, rot_err, passes, violation, copied, seconds=2.0, solve_seconds=1.5,
                           solve_cpu_seconds=1.25, warm_up_seconds=0.5, jumps_solved_again=1)  # fmt: skip
    # the output is the clip itself: no slide beyond the source's, no jitter beyond it
    report = build_report(rig, clip, clip, clip.world_positions(), goals, outcome)
    assert isinstance(report, Report)
    data = report.to_json()
    assert list(data) == [
        "frames", "fps", "seconds", "solve_seconds", "frames_per_second", "target_height_m", "scale", "heading_deg",
        "position_error_mm", "position_error_pct_height", "end_effector_error_mm", "orientation_error_deg", "passes",
        "constraint_violation_deg", "quality", "feet", "effectors", "jumps_solved_again", "reference", "limits",
        "warm_up_seconds", "solve_cpu_seconds",
    ]  # fmt: skip
    assert data["frames"] == 6 and data["fps"] == 30.0 and data["frames_per_second"] == 4.0
    assert data["seconds"] == 2.0 and data["solve_cpu_seconds"] == 1.25 and data["jumps_solved_again"] == 1
    assert data["position_error_mm"] == {"mean": 3.0, "max": 5.0, "p95": 5.0}
    assert data["end_effector_error_mm"]["mean"] == 4.0  # the leaves only: a2 (3 mm) and b2 (5 mm)
    assert data["passes"] == {"mean": 4.0, "max": 5}
    assert data["limits"] == {"frames_percent": round(100 / 6, 2), "mean_deg": 7.0, "max_deg": 7.0,
                              "max_joint": "b1"}  # fmt: skip
    quality = data["quality"]
    assert quality["jitter_ratio"] == 1.0 and quality["contact_fraction"] == round(
        goals.source_contact[:, [2, 4]].mean(), 3
    )
    assert quality["foot_contact_speed_target"] == quality["foot_contact_speed_source"] > 0
    assert [x["name"] for x in data["effectors"]] == ["root", "a1", "a2", "b1", "b2"]
    assert [x["name"] for x in data["feet"]] == ["a2", "b2"]
    assert data["effectors"][4]["position_error_mm"]["mean"] == 5.0
    assert data["reference"] == {"source": "its rest pose", "target": "its rest pose"}
    assert "robot" not in data and "robot" not in report and report["frames"] == 6
    json.dumps(data, allow_nan=False)  # plain JSON
    data["frames"] = 0  # a copy: the report is unchanged
    assert report["frames"] == 6 and report.to_json()["frames"] == 6


# --- one retarget_file for run, demo and batch ------------------------------------------------------------------
def test_run_and_a_batch_clip_write_the_same_file_through_one_retarget_file(tmp_path):
    from conftest import SAMPLE_DATA

    from retarget.batching import batch
    from retarget.pipeline import Reuse, retarget_file

    source, target = SAMPLE_DATA / "source_walk.usda", SAMPLE_DATA / "target_character.usda"
    clips = tmp_path / "clips"
    clips.mkdir()
    for name in ("a", "b"):  # two clips of one skeleton: the batch worker builds one retargeter for both
        (clips / f"{name}.usda").write_bytes(source.read_bytes())
    run_out, report = tmp_path / "run.usda", tmp_path / "run.json"
    retarget_file(source, target, run_out, report=report)
    result = batch([clips], target, tmp_path / "out", jobs=1, ext=".usda")
    assert [c.status for c in result.clips] == ["ok", "ok"]
    for name in ("a", "b"):
        assert (tmp_path / "out" / f"{name}.usda").read_bytes() == run_out.read_bytes()
    written = json.loads(report.read_text())
    assert result.clips[0].position_error_mm_mean == written["position_error_mm"]["mean"]
    # a kept Reuse loads the target once and reuses the retargeter; a new one shares nothing
    keep = Reuse(keep=True)
    first = keep.retargeter(*_clip_and_target(keep, source, target))
    assert keep.retargeter(*_clip_and_target(keep, source, target)) is first
    fresh = Reuse()
    assert fresh.retargeter(*_clip_and_target(fresh, source, target)) is not first


def _clip_and_target(reuse, source, target):
    from retarget.pipeline import _load_source

    tgt, _ = reuse.target(target, None)
    return _load_source(source, None), tgt, None, None, False, source, target
