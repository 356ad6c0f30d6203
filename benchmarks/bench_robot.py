"""The CMU clip onto Unitree G1 twice: with `retarget` (DMIK) and with the QP-IK method robotics tools use (mink).

    NUMBA_NUM_THREADS=1 python benchmarks/bench_robot.py [--frames N] [--iterations 4] [--repeats 3]

Both solvers get the same goals: the effector goals `retarget` builds (the human's mapped joints scaled onto the
robot, planted feet held, in MuJoCo's world) for the same bodies. The baseline is written the way GMR-style tools
do it: a mink ``FrameTask`` per mapped body (position costs in proportion to the position weights of
:func:`baseline_weights`, the heaviest ``--position-scale`` (100), since a metre of error weighs against a
radian, as in GMR's tables; orientation cost = its orientation weight), ``ConfigurationLimit`` for the joint
ranges, ``solve_ik`` with the daqp QP solver a few times per frame (``--iterations``), each frame warm-started
from the previous one.

Every figure is computed from the two qpos trajectories with mujoco in the same way:

* frames/s, on one core, the median of ``--repeats`` runs, the two solvers' runs taken in turn so that a change
  in the machine's load falls on both; ``cpu`` from this process's CPU time (steady on a shared machine), ``wall``
  from the clock. Three spans, each printed for both sides (none hidden):

  - ``solve``: from the goals to the solved poses. `retarget`: the report's solve (the compiled solve of every
    frame, the jump and self-collision passes; after the warm-up that loads the compiled kernels); mink: its
    ``solve_ik`` loop.
  - ``per-clip``: everything the command does for a clip except reading the robot model: the whole command's
    CPU less its ``robot model read`` phase (:mod:`retarget.timings`; the MJCF compiled with its meshes, the
    skeleton and the visual geoms made from it: what ``retarget batch`` does once per robot). That phase runs the
    same code on both sides (:func:`retarget.io.load` of the robot), so this row compares the methods' per-clip
    work: reading the BVH, map, goals, solve, and for `retarget` its qpos within the limits, its report and its
    files; for mink its qpos written.
  - ``run``: the whole command, from the files to the written trajectory. `retarget`: ``retarget_file`` as
    ``retarget run CLIP ROBOT -o motion.npz --report report.json`` runs it (read the BVH and the MJCF, map and
    set up, goals, solve with its jump and self-collision passes, qpos within the velocity limits and above the
    floor, the report with its self-collision count, write the npz and the JSON), in this process after a
    first run that loads the compiled kernels; mink: the same reading, map and goals (`retarget`'s readers and
    goals), its ``solve_ik`` loop and the qpos written with ``np.savez``. Each side reads the MuJoCo model once
    per run, as a command in a fresh process does: `retarget`'s in-memory models and MuJoCo's asset cache (its
    processed meshes, which make a second compile in a process 0.1 s instead of 0.8 s for G1) are emptied before
    each (``--keep-mesh-cache`` keeps MuJoCo's); the model comes from `retarget`'s cache of compiled models on
    disk (:mod:`retarget.robot_model_cache`, in a temporary folder the first read fills: what every command
    after the first on a machine sees), or with ``--no-model-cache`` is compiled from its files each time (a
    first run). Both sides read it through the same code.
* foot slide: mean horizontal speed of the foot bodies while the source foot is planted, mm/s;
* foot float: mean height of the soles (lowest foot collision point) above the floor while planted, mm;
  penetration: the deepest sole below the floor over the clip, mm;
* joint-limit violations: frames where a hinge is outside its range (and by how much, rad);
* velocity violations: frames where a hinge turns faster than the limit (``--velocity-limit``, rad/s);
* self-collision frames: frames where mujoco finds contact between collision geoms of non-adjacent bodies;
* first-frame flips: hinges that turn more than 1 rad over the first 5 frames (a solve that starts from a wrong
  branch and swings over), plus 1 if the pelvis starts upside down;
* end-effector error: mean distance of the hands and feet from their goals (the scaled human), mm.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

# one core for both solvers: numba, and the BLAS under numpy that mink's QP set-up uses
for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"


def baseline_weights() -> dict[str, tuple[float, float]]:
    """Role kind -> (position, orientation) weight of the baseline's tasks: the robot weights `retarget` used when
    this benchmark was first tuned (arm links turned as the human's at 0.1, the elbow's place at 0.3). `retarget`
    now gives the arm links no orientation goal and holds the elbow's place at 3 (retarget/robot_map.py); the same
    on mink's tasks makes its QP chatter (foot slide 2.3 m/s, 10 first-frame flips), so it keeps these. `retarget`'s
    head is now at its default weight (1); G1 maps no head, so on G1 that changes nothing for either side."""
    from retarget.automap import DEFAULT_WEIGHTS

    return {**DEFAULT_WEIGHTS, "hips": (10.0, 1.0), "head": (30.0, 1.0), "hand": (30.0, 1.0), "foot": (30.0, 1.0),
            "shin": (0.0, 0.5), "upper_arm": (0.0, 0.1), "forearm": (0.3, 0.1)}  # fmt: skip


def mink_run(bvh: Path, robot: Path, frames: int | None, config, out: Path, iterations: int, position_scale: float):
    """The baseline as a whole command: read the clip and the robot, map them, build the goals, compile the model,
    solve with :func:`mink_baseline` and write the qpos (``np.savez``). Returns ``(qpos, solve wall seconds, solve
    CPU seconds, goals)``."""
    from retarget.io import load
    from retarget.io.mjcf import compile_model
    from retarget.pipeline import make_retargeter
    from retarget.timings import phase

    with phase("read"):  # the robot's read is its own phase inside, as in retarget's run
        clip = load(bvh).animation
        robot_skel = load(robot).skeleton
    with phase("map and setup"):
        retargeter = make_retargeter(clip, robot_skel, config)
    if frames:
        clip = clip.frames(0, frames)
    with phase("goals"):
        goals = retargeter.goals(clip)
    model = compile_model(robot)  # compiled once by the reader above, as retarget's own run compiles it once
    with phase("solve"):
        qpos, wall, cpu = mink_baseline(model, retargeter, goals, iterations, clip.fps, position_scale)
    with phase("write"):
        np.savez(out, qpos=qpos, fps=clip.fps)
    return qpos, wall, cpu, goals


def mink_baseline(model, retargeter, goals, iterations: int, fps: float, position_scale: float):
    """``(qpos (F, nq), wall seconds, CPU seconds)``: per-frame QP IK with mink on the retargeter's goals (MuJoCo
    world), a task per effector weighted by :func:`baseline_weights`."""
    import mink

    from retarget.humanoid import role_kind
    from retarget.rotations import quat_normalize

    skel = retargeter.target
    pos, rot = retargeter.skeleton_space(goals)  # skeleton space is MuJoCo's world
    rot = quat_normalize(rot)
    configuration = mink.Configuration(model)
    tasks = []
    weights = [baseline_weights()[role_kind(name)] for name in retargeter.effector_names]
    heaviest = max(w[0] for w in weights)
    for (position, orientation), j in zip(weights, retargeter.target_joints, strict=True):
        tasks.append(mink.FrameTask(skel.names[j], "body", position_cost=position_scale * position / heaviest,
                                    orientation_cost=orientation, lm_damping=0.0))  # fmt: skip
    limits = [mink.ConfigurationLimit(model)]
    q = model.qpos0.copy()
    root = retargeter.robot.joints[0]
    q[root.qpos_address : root.qpos_address + 3] = pos[0, retargeter.root_effector]
    configuration.update(q)
    out = np.empty((len(pos), model.nq))
    dt = 1.0 / fps
    started, cpu_started = time.perf_counter(), time.process_time()
    for f in range(len(pos)):
        for task, p, r in zip(tasks, pos[f], rot[f], strict=True):
            wxyz = np.array([r[3], r[0], r[1], r[2]])
            task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3(wxyz), p))
        for _ in range(iterations):
            vel = mink.solve_ik(configuration, tasks, dt, solver="daqp", damping=1e-3, limits=limits)
            configuration.integrate_inplace(vel, dt)
        out[f] = configuration.q
    return out, time.perf_counter() - started, time.process_time() - cpu_started


def figures(model, robot, qpos, goals_world, effector_bodies, end_effectors, feet, contact, fps, velocity_limit):
    """The quality figures of one qpos trajectory (see the module docstring)."""
    import mujoco

    from retarget.io.mjcf import self_collisions

    data = mujoco.MjData(model)
    f = len(qpos)
    body_pos = np.empty((f, model.nbody, 3))
    sole = np.empty((f, len(feet)))
    foot_geoms = [[g for g in range(model.ngeom) if model.geom_bodyid[g] == b and
                   (model.geom_contype[g] or model.geom_conaffinity[g])] for b in feet]  # fmt: skip
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        body_pos[t] = data.xpos
        for k, geoms in enumerate(foot_geoms):
            aabb = model.geom_aabb[geoms]
            local = aabb[:, None, :3] + corners[None] * aabb[:, None, 3:]
            mats = data.geom_xmat[geoms].reshape(-1, 3, 3)
            world = data.geom_xpos[geoms, None] + np.einsum("gij,gkj->gki", mats, local)
            sole[t, k] = world[..., 2].min()
    cols, hinges = robot.hinge_columns()
    lo = np.array([j.range[0] if j.range else -np.inf for j in hinges])
    hi = np.array([j.range[1] if j.range else np.inf for j in hinges])
    hq = qpos[:, cols]
    outside = np.maximum(lo - hq, 0) + np.maximum(hq - hi, 0)
    speed = np.abs(np.diff(hq, axis=0)) * fps
    foot_xy = body_pos[:, feet, :2]
    foot_speed = np.linalg.norm(np.diff(foot_xy, axis=0), axis=-1) * fps  # (F-1, 2)
    held = contact[1:] & contact[:-1]
    planted = contact
    up = np.array([quat_up(q[3:7]) for q in qpos[:1]])
    flips = int((np.abs(hq[min(5, f - 1)] - hq[0]) > 1.0).sum()) + int(up[0] < 0)
    ee_err = np.linalg.norm(body_pos[:, effector_bodies[end_effectors]] - goals_world[:, end_effectors], axis=-1)
    return {
        "foot slide mm/s": 1000 * float(foot_speed[held].mean()) if held.any() else 0.0,
        "foot float mm": 1000 * float(np.maximum(sole[planted], 0).mean()) if planted.any() else 0.0,
        "penetration mm": 1000 * float(max(0.0, -sole.min())),
        "limit viol frames": int((outside > 1e-9).any(axis=1).sum()),
        "limit viol rad": float(outside.max()),
        "vel viol frames": int((speed > velocity_limit * (1 + 1e-9)).any(axis=1).sum()),
        "max speed rad/s": float(speed.max()),
        "self-coll frames": int(self_collisions(model, qpos).sum()),
        "first-frame flips": flips,
        "end-eff err mm": 1000 * float(ee_err.mean()),
    }


def quat_up(wxyz) -> float:
    """The z component of the body's up axis for a w-x-y-z quaternion."""
    w, x, y, z = wxyz
    return 1.0 - 2.0 * (x * x + y * y)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bvh", type=Path, default=DATA / "cmu_01_01.bvh")
    parser.add_argument("--robot", type=Path, default=DATA / "robots" / "unitree_g1" / "g1.xml")
    parser.add_argument("--frames", type=int, default=None, help="Only the first N frames.")
    parser.add_argument("--iterations", type=int, default=4, help="mink solve_ik calls per frame.")
    parser.add_argument(
        "--position-scale",
        type=float,
        default=100.0,
        help="mink position cost of the heaviest effector (metres vs radians); the others' in proportion.",
    )
    parser.add_argument("--repeats", type=int, default=3, help="Timed runs of each solver (median frames/s).")
    parser.add_argument("--velocity-limit", type=float, default=20.0, help="rad/s, every hinge.")
    parser.add_argument(
        "--no-model-cache",
        action="store_true",
        help="Compile the robot model from its files on every run, as a first run on a machine does (default: "
        "from retarget's cache of compiled models on disk, in a temporary folder the first read fills).",
    )
    parser.add_argument(
        "--keep-mesh-cache",
        action="store_true",
        help="Let MuJoCo keep its processed meshes between the timed runs (a command in a fresh process has none).",
    )
    args = parser.parse_args()

    import tempfile
    from dataclasses import replace

    import mujoco

    from retarget import robot_model_cache
    from retarget.automap import auto_config
    from retarget.config import RobotConfig
    from retarget.io import load
    from retarget.io.mjcf import _compiled
    from retarget.pipeline import make_retargeter, retarget_file
    from retarget.timings import Timings

    scratch = tempfile.TemporaryDirectory(prefix="bench_robot_")  # the written files, removed at the end
    work = Path(scratch.name)
    out, report, mink_out = work / "motion.npz", work / "report.json", work / "mink.npz"
    os.environ.pop(robot_model_cache.DISABLE_VARIABLE, None)
    if args.no_model_cache:
        os.environ[robot_model_cache.DISABLE_VARIABLE] = "1"
    else:  # both sides read the robot through the same cache (retarget.io.load), never the user's own
        os.environ[robot_model_cache.FOLDER_VARIABLE] = str(work / "models")
    clip = load(args.bvh).animation
    robot_skel = load(args.robot).skeleton
    config = replace(auto_config(clip.skeleton, robot_skel), robot=RobotConfig(args.velocity_limit))
    retargeter = make_retargeter(clip, robot_skel, config)  # as retarget_file makes it, on the whole clip
    if args.frames:
        clip = clip.frames(0, args.frames)
    model = mujoco.MjModel.from_xml_path(str(args.robot))
    frames = None if not args.frames else (0, args.frames)

    phases: list[dict[str, float]] = []  # CPU seconds per phase of each timed run of retarget (retarget.timings)
    mink_phases: list[dict[str, float]] = []  # and of mink's

    def command():  # `retarget run CLIP ROBOT -o motion.npz --report report.json`, in this process
        timings = Timings()
        with timings.activate():
            found = retarget_file(args.bvh, args.robot, out, config, report=report, frames=frames)
        phases.append(timings.cpu)
        return found

    def mink_command():
        timings = Timings()
        with timings.activate():
            found = mink_run(args.bvh, args.robot, args.frames, config, mink_out, args.iterations,
                             args.position_scale)  # fmt: skip
        mink_phases.append(timings.cpu)
        return found

    command()  # compile / load the compiled kernels
    phases.clear()
    runs, run_cpu, mink_cpu, timed = [], [], [], []

    def fresh_model() -> None:
        """Forget the compiled model (retarget's in-memory cache) and MuJoCo's processed meshes (its asset cache):
        the next run reads the model once, as a command does."""
        _compiled.cache_clear()
        if not args.keep_mesh_cache:
            mujoco.mj_clearCache(mujoco.mj_getCache())

    for _ in range(args.repeats):  # in turn, so that the machine's load falls on both
        fresh_model()
        cpu = time.process_time()
        runs.append(command())
        run_cpu.append(time.process_time() - cpu)
        fresh_model()
        cpu = time.process_time()
        timed.append(mink_command())
        mink_cpu.append(time.process_time() - cpu)
    scratch.cleanup()
    result = runs[0]
    robot = robot_skel.robot
    goals = result.goals
    goals_world, _ = retargeter.skeleton_space(goals)
    body_of = robot.body_ids[retargeter.target_joints]
    roles = retargeter.effector_names
    end_eff = np.array([k for k, r in enumerate(roles) if r.endswith(("_hand", "_foot"))])
    feet_e = [k for k, r in enumerate(roles) if r.endswith("_foot")]
    feet = [int(body_of[k]) for k in feet_e]
    contact = goals.source_contact[:, feet_e]
    fps = clip.fps

    rows = {}
    rows["retarget"] = figures(model, robot, result.qpos, goals_world, body_of, end_eff, feet, contact, fps,
                               args.velocity_limit)  # fmt: skip
    f = clip.num_frames
    rows["retarget"]["solve frames/s cpu"] = f / float(np.median([r.report["solve_cpu_seconds"] for r in runs]))
    rows["retarget"]["solve frames/s wall"] = float(np.median([r.report["frames_per_second"] for r in runs]))
    model_read = "robot model read"  # the phase of retarget.io.mjcf.read, the same code on both sides
    rows["retarget"]["per-clip frames/s cpu"] = f / float(
        np.median([c - p.get(model_read, 0.0) for c, p in zip(run_cpu, phases, strict=True)]))  # fmt: skip
    rows["retarget"]["run frames/s cpu"] = f / float(np.median(run_cpu))
    qpos = timed[0][0]
    rows["mink+daqp"] = figures(model, robot, qpos, goals_world, body_of, end_eff, feet, contact, fps,
                                args.velocity_limit)  # fmt: skip
    rows["mink+daqp"]["solve frames/s cpu"] = f / float(np.median([t[2] for t in timed]))
    rows["mink+daqp"]["solve frames/s wall"] = f / float(np.median([t[1] for t in timed]))
    rows["mink+daqp"]["per-clip frames/s cpu"] = f / float(
        np.median([c - p.get(model_read, 0.0) for c, p in zip(mink_cpu, mink_phases, strict=True)]))  # fmt: skip
    rows["mink+daqp"]["run frames/s cpu"] = f / float(np.median(mink_cpu))

    speeds = ["solve frames/s cpu", "solve frames/s wall", "per-clip frames/s cpu", "run frames/s cpu"]
    keys = [*speeds, *[k for k in rows["retarget"] if k not in speeds]]
    model_source = "compiled from its files every run" if args.no_model_cache else "from the compiled-model cache"
    print(f"{args.bvh.name} onto {args.robot.name}: {clip.num_frames} frames at {fps:g} fps; "
          f"mink: {args.iterations} solve_ik per frame, position costs up to {args.position_scale:g}; "
          f"velocity limit {args.velocity_limit:g} rad/s; robot model {model_source}")  # fmt: skip
    print(f"{'':20s}" + "".join(f"{name:>12s}" for name in rows))
    for k in keys:
        print(f"{k:20s}" + "".join(f"{_fmt(rows[name][k]):>12s}" for name in rows))
    for side, runs_phases in (("retarget", phases), ("mink+daqp", mink_phases)):
        names = dict.fromkeys(n for p in runs_phases for n in p)
        print(f"{side}'s run, CPU ms per phase (median): " + ", ".join(
            f"{n} {1000 * float(np.median([p.get(n, 0.0) for p in runs_phases])):.0f}" for n in names))  # fmt: skip
    ratio = [rows["retarget"][k] / rows["mink+daqp"][k] for k in speeds]
    print(f"retarget / mink+daqp frames per second of CPU time: solve {ratio[0]:.1f}x ({ratio[1]:.1f}x by the "
          f"clock); per-clip work, the robot model read left out of both (the same code on both sides) "
          f"{ratio[2]:.1f}x; the whole command (read the clip and the robot, goals, solve, qpos, report, write) "
          f"{ratio[3]:.1f}x")  # fmt: skip


def _fmt(v) -> str:
    if not isinstance(v, float):
        return str(v)
    return "0" if abs(v) < 1e-9 else f"{v:.0f}" if abs(v) >= 100 else f"{v:.3g}"


if __name__ == "__main__":
    main()
