"""Quality and speed figures, shared by the CLI summary, the ``--report`` JSON and the rerun plots.

Every metric here is a plain function of arrays, so tests and benchmarks compute the same numbers as the
report (and tests can compute them independently of a report).
"""

from __future__ import annotations

import numpy as np

from retarget.rotations import quat_angle_between


def stats(values: np.ndarray, scale: float = 1.0, digits: int = 3) -> dict:
    """``{"mean", "max", "p95"}`` of ``values * scale`` (all frames and items), rounded."""
    v = np.asarray(values, dtype=np.float64).reshape(-1) * scale
    if v.size == 0:
        return {"mean": 0.0, "max": 0.0, "p95": 0.0}
    return {
        "mean": round(float(v.mean()), digits),
        "max": round(float(v.max()), digits),
        "p95": round(float(np.percentile(v, 95)), digits),
    }


def contact_speed(positions: np.ndarray, contact: np.ndarray, fps: float, leg_length: float) -> float:
    """Mean horizontal speed (leg lengths per second) of points while in contact.

    Args:
        positions: ``(F, K, 3)`` world positions of the feet (Y up).
        contact: ``(F, K)`` bool.
    """
    if len(positions) < 2:
        return 0.0
    v = np.linalg.norm(np.diff(positions[..., [0, 2]], axis=0), axis=-1) * fps  # (F-1, K)
    both = contact[1:] & contact[:-1]
    if not np.any(both):
        return 0.0
    return float(v[both].mean() / leg_length)


def jitter(positions: np.ndarray) -> float:
    """Mean norm of second differences of joint positions (metres per frame squared), ``(F, J, 3)``."""
    if len(positions) < 3:
        return 0.0
    return float(np.linalg.norm(np.diff(positions, n=2, axis=0), axis=-1).mean())


def max_rotation_step(rotations: np.ndarray) -> float:
    """Largest frame-to-frame change of any joint's local rotation, degrees (``(F, J, 4)``)."""
    if len(rotations) < 2:
        return 0.0
    return float(np.degrees(quat_angle_between(rotations[1:], rotations[:-1]).max()))


def lowest_height(positions: np.ndarray, ground: float = 0.0) -> float:
    """Lowest height of the given points above the ground, metres (negative: below)."""
    return float(positions[..., 1].min() - ground)


def foot_figures(retargeter, clip, tgt_pos: np.ndarray, source_contact: np.ndarray) -> list[dict]:
    """Per foot effector (issue 15): its source contact frames and, over those frames, the target's slide, float,
    penetration and hips-relative error beside the source's own figures.

    * ``slide``: mean horizontal speed of the joint on the source's contact frames, leg lengths per second;
    * ``float``: mean height above the joint's standing height (its height in the standing rest above the
      ground; the source's ground is found from its contacts) on those frames, leg lengths and mm;
    * ``penetration``: how far the joint goes below its standing height on any frame, leg lengths and mm;
    * ``hips_relative``: mean distance between ``(p - p_hips) / leg`` of target and source (heading-aligned), leg
      lengths and mm (times the target's leg).

    Args:
        tgt_pos: ``(F, J_target, 3)`` output joint positions, world.
        source_contact: ``(F, E)`` the source's contact state per effector.
    """
    from retarget.contacts import source_ground
    from retarget.rotations import quat_rotate

    r, a = retargeter, retargeter.alignment
    feet = r.feet
    if not feet:
        return []
    src_pos = quat_rotate(a.heading, clip.world_positions())
    s_rest, t_rest = r.source_standing.rest_positions(), r.target_standing.rest_positions()
    s_stand = source_ground(r, src_pos, source_contact) - s_rest[r.source_body, 1].min()
    t_stand = r.ground_height() - t_rest[r.target_body, 1].min() + a.target_sole
    s_hips, t_hips = r.source_joints[r.root_effector], r.target_joints[r.root_effector]
    out = []
    for k in feet:
        sj, tj, c = int(r.source_joints[k]), int(r.target_joints[k]), source_contact[:, k]
        side = {}
        for who, pos, j, stand, leg in (
            ("target", tgt_pos, tj, t_stand + t_rest[tj, 1], a.target_leg_length),
            ("source", src_pos, sj, s_stand + s_rest[sj, 1], a.source_leg_length),
        ):
            height = pos[:, j, 1] - stand
            side[who] = {
                "slide": contact_speed(pos[:, j : j + 1], c[:, None], clip.fps, leg),
                "float": float(height[c].mean() / leg) if c.any() else 0.0,
                "penetration": float(max(0.0, -height.min()) / leg) if len(height) else 0.0,
            }
        rel_t = (tgt_pos[:, tj] - tgt_pos[:, t_hips]) / a.target_leg_length
        rel_s = (src_pos[:, sj] - src_pos[:, s_hips]) / a.source_leg_length
        hips = float(np.linalg.norm(rel_t - rel_s, axis=-1).mean()) if len(rel_t) else 0.0
        t_leg, s_leg = a.target_leg_length, a.source_leg_length
        t, s = side["target"], side["source"]
        out.append({
            "name": r.effector_names[k],
            "contact_frames": int(c.sum()),
            "slide_leg_per_s": round(t["slide"], 4), "source_slide_leg_per_s": round(s["slide"], 4),
            "float_leg": round(t["float"], 4), "float_mm": round(1000 * t["float"] * t_leg, 1),
            "source_float_leg": round(s["float"], 4), "source_float_mm": round(1000 * s["float"] * s_leg, 1),
            "penetration_leg": round(t["penetration"], 4), "penetration_mm": round(1000 * t["penetration"] * t_leg, 1),
            "source_penetration_leg": round(s["penetration"], 4),
            "source_penetration_mm": round(1000 * s["penetration"] * s_leg, 1),
            "hips_relative_error_leg": round(hips, 4), "hips_relative_error_mm": round(1000 * hips * t_leg, 1),
        })  # fmt: skip
    return out


def build_report(
    retargeter, clip, out, tgt_pos, goals, pos_err, rot_err, passes, violation, seconds, solve_seconds
) -> dict:
    """The report of one retarget (see :class:`retarget.pipeline.Result`); ``tgt_pos`` is ``(F, J, 3)``, the
    output's joint positions in the world."""
    tgt = retargeter.target
    height = tgt.height()
    per = height if height > 1e-6 else 1.0  # a skeleton with no height (one joint): per metre
    f = clip.num_frames
    effs = retargeter.config.effectors
    effectors = []
    for k, e in enumerate(effs):
        effectors.append(
            {
                "name": retargeter.effector_names[k],
                "target": e.target,
                "source": e.source,
                "position_error_mm": stats(pos_err[:, k], 1000.0, 2),
                "orientation_error_deg": stats(rot_err[:, k], 1.0, 3),
                "contact_frames": int(goals.contact[:, k].sum()),
            }
        )
    # an effector is judged only on what it asks for: an orientation-only effector has no position error
    positional = np.array([e.position_weight > 0 for e in effs])
    oriented = np.array([max(e.orientation_weights) > 0 for e in effs])
    leaf = [k for k, j in enumerate(retargeter.target_joints)
            if positional[k] and not set(retargeter.target_joints.tolist()) & tgt.descendants[j]]  # fmt: skip
    src_pos = clip.world_positions()
    feet = retargeter.feet
    quality = {}
    if feet:
        a = retargeter.alignment
        tj = retargeter.target_joints[feet]
        sj = retargeter.source_joints[feet]
        src_contact = goals.source_contact[:, feet]
        ground = retargeter.ground_height()
        tgt_speed = contact_speed(tgt_pos[:, tj], src_contact, clip.fps, a.target_leg_length)
        src_speed = contact_speed(src_pos[:, sj], src_contact, clip.fps, a.source_leg_length)
        quality = {
            "foot_contact_speed_target": round(tgt_speed, 4),
            "foot_contact_speed_source": round(src_speed, 4),
            "lowest_foot_height_m": round(lowest_height(tgt_pos[:, tj], ground), 4),
            "source_lowest_foot_height_m": round(lowest_height(src_pos[:, sj], 0.0), 4),
            "contact_fraction": round(float(src_contact.mean()), 3),
        }
    src_jitter = jitter(src_pos * retargeter.alignment.scale)
    quality.update(
        {
            "jitter_ratio": round(jitter(tgt_pos) / src_jitter, 3) if src_jitter > 0 else 0.0,
            "max_rotation_step_deg": round(max_rotation_step(out.rotations), 2),
            "source_max_rotation_step_deg": round(max_rotation_step(clip.rotations), 2),
        }
    )
    return {
        "frames": f,
        "fps": round(clip.fps, 3),
        "seconds": round(seconds, 3),
        "solve_seconds": round(solve_seconds, 3),
        "frames_per_second": round(f / max(solve_seconds, 1e-9), 1),
        "target_height_m": round(height, 4),
        "scale": round(retargeter.alignment.scale, 4),
        "heading_deg": round(retargeter.alignment.heading_deg, 2),
        "position_error_mm": stats(pos_err[:, positional], 1000.0, 2),
        "position_error_pct_height": stats(pos_err[:, positional], 100.0 / per, 3),
        "end_effector_error_mm": stats(pos_err[:, leaf], 1000.0, 2),
        "orientation_error_deg": stats(rot_err[:, oriented], 1.0, 3),
        "passes": {"mean": round(float(passes.mean()), 2), "max": int(passes.max())},
        "constraint_violation_deg": stats(violation, 1.0, 4),
        "quality": quality,
        "feet": foot_figures(retargeter, clip, tgt_pos, goals.source_contact),
        "effectors": effectors,
    }
