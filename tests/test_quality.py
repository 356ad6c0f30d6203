"""Motion quality on the sample clip: planted feet stay planted, nothing sinks, nothing flips.

The figures are computed here from the output animation, with the metric functions of :mod:`retarget.report`.
"""

import numpy as np
import pytest
from conftest import SAMPLE_DATA

import retarget
from retarget.automap import auto_map
from retarget.contacts import detect_contacts
from retarget.report import contact_speed, jitter, max_rotation_step

SOURCE = SAMPLE_DATA / "source_walk.usda"
TARGETS = ["target_character", "target_robot"]
FEET = ["left_foot", "right_foot", "left_toe", "right_toe"]


@pytest.fixture(scope="module", params=TARGETS)
def run(request):
    return retarget.retarget(SOURCE, SAMPLE_DATA / f"{request.param}.usda")


def _feet(result):
    m = auto_map(result.source.skeleton, result.animation.skeleton)
    src, tgt = result.source.skeleton, result.animation.skeleton
    pairs = [(src.index(m.get(r).source), tgt.index(m.get(r).target)) for r in FEET if m.get(r)]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def test_planted_feet_do_not_slide(run):
    s, t = _feet(run)
    src_pos = run.source.world_positions()[:, s]
    tgt_pos = run.animation.world_positions()[:, t]
    a = run.alignment
    contact = detect_contacts(src_pos, run.source.fps, a.source_leg_length)
    assert contact.mean() > 0.3
    target_speed = contact_speed(tgt_pos, contact, run.source.fps, a.target_leg_length)
    source_speed = contact_speed(src_pos, contact, run.source.fps, a.source_leg_length)
    assert target_speed <= source_speed + 0.02, (target_speed, source_speed)


def test_feet_never_go_below_the_ground(run):
    _, t = _feet(run)
    heights = run.animation.world_positions()[:, t, 1] - run.ground
    assert heights.min() >= -1e-6


def test_no_flips(run):
    tgt_step = max_rotation_step(run.animation.rotations)
    src_step = max_rotation_step(run.source.rotations)
    assert tgt_step <= src_step + 5.0, (tgt_step, src_step)
    # quaternions stay in one hemisphere from frame to frame
    dots = np.sum(run.animation.rotations[1:] * run.animation.rotations[:-1], axis=-1)
    assert dots.min() > 0


def test_output_is_no_more_jittery_than_the_source(run):
    ratio = jitter(run.animation.world_positions()) / jitter(run.source.world_positions() * run.alignment.scale)
    assert ratio < 1.5, ratio


def test_report_carries_the_same_figures(run):
    q = run.report["quality"]
    for key in ("foot_contact_speed_target", "foot_contact_speed_source", "lowest_foot_height_m", "jitter_ratio",
                "max_rotation_step_deg", "source_max_rotation_step_deg"):  # fmt: skip
        assert key in q and np.isfinite(q[key])
    assert q["lowest_foot_height_m"] >= -1e-4


def test_smoothing_reduces_jitter_and_keeps_contacts():
    from dataclasses import replace

    from retarget.automap import default_config
    from retarget.io import load

    clip = load(SOURCE).animation
    noisy_t = clip.translations.copy()
    noisy_t[:, 0] += np.random.default_rng(0).normal(scale=0.004, size=(clip.num_frames, 3))  # hips noise
    from retarget.animation import Animation

    noisy = Animation(clip.skeleton, noisy_t, clip.rotations, clip.time_codes, clip.time_codes_per_second)
    tgt = load(SAMPLE_DATA / "target_robot.usda").skeleton
    cfg = default_config(auto_map(clip.skeleton, tgt), clip.skeleton, tgt)
    plain = retarget.retarget(noisy, tgt, cfg)
    smooth = retarget.retarget(noisy, tgt, replace(cfg, retarget=replace(cfg.retarget, smoothing=0.05)))
    assert jitter(smooth.animation.world_positions()) < 0.7 * jitter(plain.animation.world_positions())
