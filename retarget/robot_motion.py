r"""A solved clip as a robot's joint trajectory: qpos per frame within the joint ranges and velocity limits.

After the solve, every frame's pose is read as the model's ``qpos`` (:meth:`RobotModel.qpos`: each hinge's angle
about its own axis, clipped to its range, which moves nothing the solver's exact hinge projection left inside).
Then every hinge whose speed ``|q[t+1] - q[t]| * fps`` exceeds its limit ``v`` is slowed down: a forward pass
:math:`q^f_t = \mathrm{clip}(q_t, q^f_{t-1} - d, q^f_{t-1} + d)` and a backward pass
:math:`q^b_t = \mathrm{clip}(q_t, q^b_{t+1} - d, q^b_{t+1} + d)` with :math:`d = v / \mathrm{fps}` each keep every
step within ``d``, the first lagging after a jump and the second leading before it; their mean keeps every step
within ``d`` too (the triangle inequality) and stays in the range (both do), and spreads a jump over the frames
on both sides of it instead of clipping it. The pose is then rebuilt from the limited qpos, so the animation, the
rerun recording and the written trajectory are the same motion.
"""

from __future__ import annotations

import difflib

import numpy as np

from retarget.config import RobotConfig
from retarget.errors import ConfigError
from retarget.io.mjcf import compile_model, self_collisions
from retarget.rotations import quat_conjugate, quat_multiply
from retarget.skeleton import Skeleton


def pinned_motion(world: np.ndarray, joint: int, rest: np.ndarray) -> np.ndarray:
    """Joint transforms ``(F, J, 4, 4)`` (any one space) of a motion moved rigidly, frame by frame, so that
    ``joint`` stays at ``rest`` ``(4, 4)``: the motion about that joint, for a robot bolted to the world (no free
    joint: its root cannot move or turn, so the source's hips are held where they stand and the rest of the body
    moves about them)."""
    carry = rest @ np.linalg.inv(world[:, joint])  # (F, 4, 4)
    return carry[:, None] @ world


def limit_moves(skeleton: Skeleton, rotations: np.ndarray, mapped, moved: np.ndarray) -> np.ndarray:
    """``(F, J)`` degrees by which a robot's joint limits move a copied pose (local ``rotations`` ``(F, J, 4)``,
    each mapped joint turned as its source joint turns), from ``moved``, the solver's measure (the angle to the
    nearest pose within the limits):

    * a hinge takes only the turn about its own axis; the rest of a human joint's turn is a direction the robot
      cannot turn, not a limit: a hinge's figure is how far that turn about its axis lies outside its range;
    * a mapped joint that carries the turn of a chain of several hinges and balls (a hip's yaw, roll and pitch
      bodies, a waist; the chain up to the nearest mapped joint above it) says nothing about what their limits
      do, so it is left out (0); as are joints with no limit;
    * a ball joint keeps the solver's measure of its cone: ``moved`` is read only there (a robot without ball
      joints may pass zeros, as the pipeline does, :meth:`retarget.io.mjcf.RobotModel.ball_joints`).
    """
    robot = skeleton.robot
    out = np.zeros_like(moved)
    turning = {j.skeleton_joint: j for j in robot.joints if j.kind in ("hinge", "ball") and j.skeleton_joint >= 0}
    mapped = {int(j) for j in mapped}
    rest = skeleton.rest_rotations
    for s in mapped:
        chain = []
        for k in skeleton.chain(s):
            if k != s and k in mapped:
                break
            chain.append(k)
        if s not in turning or sum(k in turning for k in chain) > 1:
            continue
        joint = turning[s]
        if joint.kind == "ball":
            out[:, s] = moved[:, s]
        elif joint.range is not None:
            r = quat_multiply(quat_conjugate(rest[s]), rotations[:, s])
            angle = 2.0 * np.arctan2(r[:, :3] @ np.asarray(joint.axis), r[:, 3])
            q = joint.qpos0[0] + (angle + np.pi) % (2.0 * np.pi) - np.pi
            out[:, s] = np.degrees(np.maximum(joint.range[0] - q, 0.0) + np.maximum(q - joint.range[1], 0.0))
    return out


def velocity_limits(skeleton: Skeleton, config: RobotConfig, path: str = "") -> np.ndarray:
    """``(H,)`` rad/s limit of each hinge joint (model order; ``inf`` for none) from the ``[robot]`` config.

    Raises:
        ConfigError: ``joint_velocity_limits`` names a joint the model does not have (with close matches).
    """
    _, hinges = skeleton.robot.hinge_columns()
    names = [j.name for j in hinges]
    for name in config.joint_velocity_limits:
        if name not in names:
            close = difflib.get_close_matches(name, names, n=3)
            hint = f"; close matches: {', '.join(close)}" if close else f"; hinge joints: {', '.join(names[:8])}..."
            raise ConfigError(path, f"robot.joint_velocity_limits.{name}", f"no hinge joint {name!r} in the model"
                              + hint)  # fmt: skip
    default = np.inf if config.velocity_limit is None else float(config.velocity_limit)
    return np.array([config.joint_velocity_limits.get(n, default) for n in names], dtype=np.float64)


def limit_velocity(q: np.ndarray, max_step: np.ndarray) -> np.ndarray:
    """``(F, H)`` angles whose every frame-to-frame step is within ``max_step`` ``(H,)`` (radians per frame),
    a jump spread over the frames before and after it (see the module docstring)."""
    q = np.asarray(q, dtype=np.float64)
    if len(q) < 2 or not np.any(np.abs(np.diff(q, axis=0)) > max_step):
        return q.copy()
    return 0.5 * (_rate_limited(q, max_step) + _rate_limited(q[::-1], max_step)[::-1])


def _rate_limited(q: np.ndarray, max_step: np.ndarray) -> np.ndarray:
    """The forward pass ``out[t] = clip(q[t], out[t-1] - max_step, out[t-1] + max_step)`` of ``q`` ``(F, H)``,
    stepped only where it differs from ``q``: from each step that is too large until it has caught up again."""
    out = q.copy()
    too_fast = np.flatnonzero(np.any(np.abs(np.diff(q, axis=0)) > max_step, axis=1)) + 1
    done = 0
    for start in too_fast:
        if start < done:
            continue
        t = start
        while t < len(q):
            out[t] = np.clip(q[t], out[t - 1] - max_step, out[t - 1] + max_step)
            if np.array_equal(out[t], q[t]):
                break
            t += 1
        done = t + 1
    return out


def robot_trajectory(
    skeleton: Skeleton, translations: np.ndarray, rotations: np.ndarray, fps: float, config: RobotConfig,
    path: str = "", floor: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """``(qpos (F, nq), translations (F, J, 3), rotations (F, J, 4))``: the solved pose as qpos within the
    ranges and velocity limits, and the pose that qpos gives (see the module docstring). With a ``floor``
    (height in the library's Y-up world, metres), a frame whose lowest collision point (a sole corner, a knee)
    is below it has its free root lifted by the difference."""
    robot = skeleton.robot
    qpos = robot.qpos(skeleton, translations, rotations)
    cols, _ = robot.hinge_columns()
    if len(cols) and fps > 0:
        qpos[:, cols] = limit_velocity(qpos[:, cols], velocity_limits(skeleton, config, path) / fps)
    trans, rots = robot.pose(skeleton, qpos)
    if floor is not None and robot.free_root is not None:
        depth = np.maximum(floor - robot.lowest_points_of_pose(*skeleton.world_pose(trans, rots)), 0.0)
        up = np.linalg.inv(skeleton.skeleton_to_world[:3, :3]) @ np.array([0.0, 1.0, 0.0])
        a, root = robot.free_root.qpos_address, robot.free_root.skeleton_joint
        qpos[:, a : a + 3] += depth[:, None] * up
        trans[:, root] = qpos[:, a : a + 3]  # the lift moves the root only: the rest of the pose stands
    return qpos, trans, rots


def robot_figures(
    skeleton: Skeleton, qpos: np.ndarray, fps: float, config: RobotConfig, memo: dict | None = None
) -> dict:
    """The report's ``robot`` section: joint range and speed figures of a trajectory ``(F, nq)`` (``memo``: the
    solve's :func:`retarget.io.mjcf.self_contacts` memo, for frames the self-collision count has seen)."""
    robot = skeleton.robot
    cols, hinges = robot.hinge_columns()
    q = qpos[:, cols]
    lo = np.array([j.range[0] if j.range else -np.inf for j in hinges])
    hi = np.array([j.range[1] if j.range else np.inf for j in hinges])
    outside = np.maximum(lo - q, 0.0) + np.maximum(q - hi, 0.0)
    speed = np.abs(np.diff(q, axis=0)) * fps if len(q) > 1 else np.zeros((0, len(cols)))
    limits = velocity_limits(skeleton, config)
    over = speed > limits * (1 + 1e-9)
    fastest = int(np.argmax(speed.max(axis=0))) if speed.size else 0
    return {
        "nq": robot.nq,
        # no free joint: the root stays where the model puts it (give the model one to let it move)
        "fixed_base": robot.fixed_base,
        "hinge_joints": len(cols),
        "range_violation_rad": {
            "max": float(outside.max()) if outside.size else 0.0,
            "frames": int(np.any(outside > 0, axis=1).sum()),
        },  # fmt: skip
        "velocity_limit_rad_s": None if config.velocity_limit is None else float(config.velocity_limit),
        "max_joint_speed_rad_s": round(float(speed.max()), 4) if speed.size else 0.0,
        "fastest_joint": hinges[fastest].name if speed.size else None,
        "velocity_violation_frames": int(np.any(over, axis=1).sum()),
        "self_collision_frames": int(self_collisions(compile_model(robot.path), qpos, memo).sum())
        if robot.path
        else None,
    }
