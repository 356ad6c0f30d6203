"""Writing a robot's joint trajectory: ``.npz`` for programs, ``.csv`` for people and spreadsheets.

Both hold, per frame, the model's own ``qpos`` vector in MuJoCo's convention (root position in metres and root
quaternion w-x-y-z for a free joint, hinge angles in radians, ball quaternions w-x-y-z, in the model's joint
order), so that ``data.qpos[:] = qpos[t]`` followed by ``mujoco.mj_kinematics`` plays frame ``t``.

``.npz`` arrays: ``qpos`` ``(F, nq)`` float64, ``time_codes`` ``(F,)`` (the source's), ``fps`` (scalar),
``joint_names`` ``(joints,)`` (MuJoCo's joint order), ``qpos_names`` ``(nq,)`` (one per qpos column), ``model``
(the model file it was made for). ``.csv``: a ``time_code`` column then one column per qpos entry, headed by
``qpos_names``; the fps and the model in a ``#`` comment on the first line.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from retarget.errors import OutputError
from retarget.io.formats import extensions, format_of
from retarget.outputs import final_name, write_bytes_atomic, write_text_atomic

TRAJECTORY_EXTENSIONS = extensions(robot=True, writes=True)


def write_trajectory(
    path: str | os.PathLike, qpos: np.ndarray, time_codes: np.ndarray, fps: float, joint_names, qpos_names,
    model: str = "",
) -> Path:  # fmt: skip
    """Write ``qpos`` ``(F, nq)`` with its time codes ``(F,)`` and fps to ``path`` (``.npz`` or ``.csv``),
    through a temporary sibling renamed over it (:mod:`retarget.outputs`)."""
    out = Path(path)
    qpos = np.asarray(qpos, dtype=np.float64)
    time_codes = np.asarray(time_codes, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != len(qpos_names) or len(time_codes) != len(qpos):
        raise ValueError(f"qpos {qpos.shape} does not match {len(qpos_names)} names and {len(time_codes)} frames")
    if out.suffix.lower() not in TRAJECTORY_EXTENSIONS:
        raise OutputError(f"{out}: a joint trajectory ends in {' or '.join(TRAJECTORY_EXTENSIONS)}")
    if format_of(out).name == "npz":
        buf = io.BytesIO()
        np.savez(buf, qpos=qpos, time_codes=time_codes, fps=np.float64(fps), joint_names=np.array(joint_names),
                 qpos_names=np.array(qpos_names), model=np.array(str(model)))  # fmt: skip
        return write_bytes_atomic(out, buf.getvalue())
    text = io.StringIO()
    text.write(f"# fps={fps:.10g} model={model}\n")
    text.write(",".join(["time_code", *qpos_names]) + "\n")
    np.savetxt(text, np.column_stack([time_codes, qpos]), delimiter=",", fmt="%.12g")
    return write_text_atomic(out, text.getvalue())


def write_result_trajectory(path: str | os.PathLike, result, model: str | os.PathLike = "") -> Path:
    """Write a robot target's :class:`~retarget.pipeline.Result` (its ``qpos``) with the source's time codes."""
    robot = result.animation.skeleton.robot
    anim = result.animation
    return write_trajectory(path, result.qpos, anim.time_codes, anim.fps, robot.joint_names, robot.qpos_names,
                            str(model or robot.path))  # fmt: skip


def write(
    data, path: str | os.PathLike, *, target: str | os.PathLike | None = None, layer: str | None = None,
    inputs: tuple[str | os.PathLike, ...] = (),
) -> Path:  # fmt: skip
    """The format table's writer (:mod:`retarget.io.formats`): a robot target's result ``data`` as its joint
    trajectory (:func:`write_result_trajectory`; ``target``, the model file, is recorded in it, default the
    robot's own path). Anything else, or a ``layer``, is refused naming the file."""
    if getattr(data, "qpos", None) is None:
        raise OutputError(f"{final_name(path)}: a joint trajectory is written for a robot target's result")
    if layer is not None:
        raise OutputError(f"{final_name(path)}: --layer writes a USD layer over a USD target; this output is not USD")
    return write_result_trajectory(path, data, target or "")
