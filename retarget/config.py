"""The TOML config, version 1: frozen dataclasses, strict loading, joint resolution, and writing it back.

A config says which source joint drives which target joint (``[[effector]]`` tables), how hard, and how the solver
and the retargeting steps behave. Every mistake is a :class:`~retarget.errors.ConfigError` naming the file, the key
and what is allowed::

    cfg.toml: solver.itertions: unknown key; allowed: iterations, first_frame_iterations, ...; did you mean iterations?
    cfg.toml: effector[3].source: no joint 'LeftWrst' in the source skeleton; close matches: LeftWrist

Effectors are counted from 1 in messages: ``effector[3]`` is the third ``[[effector]]`` table of the file.

Example::

    config = load_config("walk.toml").resolve(source_asset.skeleton, target_asset.skeleton)
    for eff in config.effectors:
        print(eff.label, eff.source, "->", eff.target)

A file without ``[[effector]]`` tables holds settings only; its effectors come from auto-mapping.

One model: ``[solver]`` is the solver's own :class:`~retarget.solver.dmik.SolverSettings`, ``[constraints.JOINT]``
tables become :class:`~retarget.constraints.Constraint` objects as the file is read (written back by their
``to_table()``), and every table is read with :class:`retarget.toml_table.Table`. :func:`solver_settings` and
:func:`solver_effectors` are the one way from a config to the solver's inputs.
"""

from __future__ import annotations

import difflib
import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from retarget.constraints import Constraint, constraint_from_table
from retarget.errors import ConfigError
from retarget.skeleton import Skeleton
from retarget.solver.dmik import Effector, SolverSettings
from retarget.toml_table import Table, Vec3, alternatives, loads_toml, show, toml_key, toml_value

VERSION = 1
ROOT_MOTIONS = ("scaled", "in_place", "fixed")
"""``scaled``: the root follows the source's path times the scale; ``in_place``: the horizontal path is removed
(height and turns kept); ``fixed``: the root stays at its first-frame position and heading."""
PROPORTIONS = ("chain", "uniform")
PLANTINGS = ("auto", "source", "still")
"""``[retarget] planting``, what a held foot does during a source contact: ``source``: it keeps the source's own
path (scaled), reached exactly, as low as the source's own feet go: the retarget adds no slide and removes none;
``still``: it stands still at its standing height, never below it (the source's own creep and wobble removed);
``auto``: ``source`` onto legs that are the source's own (:func:`retarget.goals.same_legs`: a clip onto its own
skeleton, or a re-expression of it, reproduces it), ``still`` onto any other legs."""
PRESETS = ("humanoid",)
REFERENCES = ("auto", "rest")


@dataclass(frozen=True)
class SourceConfig:
    """``[source]``: which Skeleton prim of the source file to read (``None``: the file's only skeleton), and
    its reference pose: ``"auto"`` (the rest pose when it stands, else a standing frame of the motion, see
    :func:`retarget.humanoid.reference_pose`), ``"rest"``, or a frame number. ``virtual_toes``: give each source
    ankle without a joint below it a virtual toe joint, named ``ANKLE_toe``, where the target has toes
    (:mod:`retarget.virtual_toes`), as a run without a config does; effectors may then name it as a source joint
    (``retarget map`` writes ``true`` and the toes' effectors for a toeless source)."""

    skeleton: str | None = None
    reference: str | int = "auto"
    virtual_toes: bool = False


@dataclass(frozen=True)
class TargetConfig:
    """``[target]``: which Skeleton prim of the target file to read (``None``: the file's only skeleton), and
    its reference pose: ``"auto"`` (builds a standing pose when the rest does not stand) or ``"rest"``, never a
    frame (a target's motion is never read)."""

    skeleton: str | None = None
    reference: str | int = "auto"


SolverConfig = SolverSettings
"""``[solver]``: the solver's own settings, :class:`retarget.solver.dmik.SolverSettings` (the DMIK budget, step
limits and options); each of its fields is a key of the table, read and written from the field's metadata, so a
new solver setting needs no edit here. :func:`solver_settings` gives the settings a run uses."""


@dataclass(frozen=True)
class RetargetConfig:
    """``[retarget]``: the retargeting steps around the solver.

    Attributes:
        scale: ``"auto"`` (target leg length over source leg length) or a positive factor applied to source lengths.
        root_motion: one of :data:`ROOT_MOTIONS`.
        proportions: how position goals follow the target's proportions, one of :data:`PROPORTIONS`:
            ``"chain"`` builds each goal from its parent effector's goal along the source's direction at the
            target's own segment length (reachable by construction; a long-armed target keeps its reach);
            ``"uniform"`` scales every goal's offset from the root by ``scale`` (the source's shape, scaled).
        contacts: hold a target foot while the source foot is planted (as ``planting`` says), and keep feet
            above the ground (``True``); ``"speed"``: the same, with contacts found from the feet's speed alone
            (noisy heights); ``False``: no hold.
        planting: what a held foot does, one of :data:`PLANTINGS`.
        ground: ground height in the target's world (metres, up axis), or ``None`` for the target's rest feet.
        smoothing: seconds; the standard deviation of a zero-phase Gaussian filter applied to every goal
            trajectory before solving. ``0`` (the default) leaves goals as they are.
        root_joint: the target joint whose effector carries root motion (name or path), or ``None`` for the
            effector closest to the target's root.
    """

    scale: str | float = "auto"
    root_motion: str = "scaled"
    proportions: str = "chain"
    contacts: bool | str = True
    ground: float | None = None
    smoothing: float = 0.0
    root_joint: str | None = None
    planting: str = "auto"


@dataclass(frozen=True)
class RobotConfig:
    """``[robot]``: how a robot target's joint trajectory is limited (ignored for other targets).

    Attributes:
        velocity_limit: rad/s, the largest speed of every hinge joint, or ``None`` for no limit (``0`` in a file).
        joint_velocity_limits: MuJoCo joint name -> rad/s, overriding ``velocity_limit`` for that joint.
    """

    velocity_limit: float | None = 20.0
    joint_velocity_limits: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class EffectorConfig:
    """One ``[[effector]]``: a target joint pulled towards where a source joint is, frame by frame.

    Several effectors may share a target joint (with different offsets, say) and one source joint may drive
    several effectors.

    Attributes:
        target: target joint, by name (when unique) or path.
        source: source joint, by name (when unique) or path.
        position_weight: weight of the position goal, ``>= 0``; ``0`` for orientation only.
        orientation_weight: weight of the orientation goal, ``>= 0``; one number for all three basis axes of the
            joint or three numbers, one per axis (``[1, 1, 0]`` leaves the twist about z free); ``0`` for
            position only.
        depth_falloff: in ``[0, 1]``; how much the effectors below this one still pull on the bones above it
            (``1``, the default: at full weight; ``0``: the chain above sees only this effector). Only matters
            for intermediary effectors (see :mod:`retarget.solver.dmik`).
        offset: ``(3,)`` metres, in the target joint's frame: the point of the joint that is pulled.
        name: a label for reports and messages; empty for the target joint's name.
    """

    target: str
    source: str
    position_weight: float = 1.0
    orientation_weight: float | Vec3 = 1.0
    depth_falloff: float = 1.0
    offset: Vec3 = (0.0, 0.0, 0.0)
    name: str = ""

    @property
    def label(self) -> str:
        return self.name or self.target.rsplit("/", 1)[-1]

    @property
    def orientation_weights(self) -> Vec3:
        """The orientation weight of each basis axis (x, y, z)."""
        w = self.orientation_weight
        return (float(w),) * 3 if isinstance(w, int | float) else tuple(float(v) for v in w)


@dataclass(frozen=True)
class Config:
    """A whole config file.

    Attributes:
        source, target: which skeletons to read.
        solver, retarget: settings.
        robot: joint velocity limits of a robot target.
        effectors: the effectors, in file order; empty when they are to be auto-mapped.
        constraints: target joint -> :class:`~retarget.constraints.Constraint`, parsed once from its
            ``[constraints.JOINT]`` table (a table given in code, ``{"type": "hinge", "axis": [...], ...}``, is
            parsed when the config is made) and written back by its ``to_table()``.
        preset: ``"humanoid"`` to fill anatomical limits for joints recognised by name, or ``None``; a table in
            ``constraints`` takes precedence over the preset for its joint.
        path: the file it was read from (for messages), ``""`` when made in code.
    """

    source: SourceConfig = field(default_factory=SourceConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    solver: SolverSettings = field(default_factory=SolverSettings)
    retarget: RetargetConfig = field(default_factory=RetargetConfig)
    effectors: tuple[EffectorConfig, ...] = ()
    constraints: dict[str, Constraint] = field(default_factory=dict)
    preset: str | None = None
    path: str = field(default="", compare=False)
    robot: RobotConfig = field(default_factory=RobotConfig)

    def __post_init__(self) -> None:
        if any(isinstance(c, Mapping) for c in self.constraints.values()):
            parsed = {joint: constraint_from_table(c, f"constraints.{toml_key(joint)}", self.path)
                      if isinstance(c, Mapping) else c for joint, c in self.constraints.items()}  # fmt: skip
            object.__setattr__(self, "constraints", parsed)

    @staticmethod
    def default() -> Config:
        """Default settings, no effectors (to be auto-mapped), no constraints and no preset."""
        return Config()

    def resolve(self, source: Skeleton, target: Skeleton) -> Config:
        """This config with every joint reference checked and replaced by the joint's full path.

        Raises:
            ConfigError: a joint is not in its skeleton (with close matches) or its name is ambiguous.
        """
        effectors = tuple(
            replace(e, target=_joint(self.path, f"effector[{k}].target", e.target, target, "target"),
                    source=_joint(self.path, f"effector[{k}].source", e.source, source, "source"))
            for k, e in enumerate(self.effectors, start=1)
        )  # fmt: skip
        seen: dict[tuple, int] = {}
        for k, e in enumerate(effectors, start=1):
            # two effectors may share a target joint at different points (heel and toe); at the same point from
            # the same source joint one only doubles the other, and from two source joints they pull one point
            # two ways (a goal halfway between)
            point = (e.target, tuple(float(v) for v in e.offset))
            other = seen.get(point)
            if other is not None and effectors[other - 1].source == e.source:
                raise ConfigError(self.path, f"effector[{k}]",
                                  f"repeats effector[{other}] ({e.source!r} -> {e.target!r} at offset "
                                  f"{list(point[1])}); remove one")  # fmt: skip
            if other is not None:
                warnings.warn(f"{self.path or 'config'}: effector[{k}] and effector[{other}] pull the same point of "
                              f"{e.target!r} toward two source joints ({effectors[other - 1].source!r}, "
                              f"{e.source!r}): it settles between them", UserWarning, stacklevel=2)  # fmt: skip
            seen.setdefault(point, k)
        constraints = {}
        for joint, constraint in self.constraints.items():
            constraints[_joint(self.path, f"constraints.{toml_key(joint)}", joint, target, "target")] = constraint
        root = self.retarget.root_joint
        if root is not None:
            root = _joint(self.path, "retarget.root_joint", root, target, "target")
            if effectors and not any(e.target == root for e in effectors):
                raise ConfigError(self.path, "retarget.root_joint",
                                  f"no [[effector]] has target {self.retarget.root_joint!r}; "
                                  f"root motion needs an effector on that joint")  # fmt: skip
        return replace(self, effectors=effectors, constraints=constraints,
                       retarget=replace(self.retarget, root_joint=root))  # fmt: skip


# --- reading -------------------------------------------------------------------------------------------------


def load_config(path: str | os.PathLike) -> Config:
    """Read and validate a config file.

    Raises:
        InputFileError: the file is missing or unreadable.
        ConfigError: the file is not TOML (with the line), or it breaks a rule of version 1.
    """
    from retarget.io.bvh import check_input_file

    p = Path(path)
    check_input_file(p, "config")
    try:
        text = p.read_bytes().decode("utf-8-sig")  # a byte-order mark is allowed
    except UnicodeDecodeError as exc:
        raise ConfigError(p, f"byte {exc.start}", "not UTF-8 text; a config is a UTF-8 TOML file") from None
    return parse_config(loads_toml(text, p), p)


def parse_config(data: dict, path: str | os.PathLike = "") -> Config:
    """Validate a parsed TOML document (a ``dict``) into a :class:`Config`; ``path`` is named in messages."""
    path = str(path)
    top = Table(data, "", path)
    version = top.get("version", None)
    if version is None:
        raise ConfigError(path, "version", f"missing; the first line of a config is `version = {VERSION}`")
    if type(version) is not int or version != VERSION:
        raise ConfigError(path, "version", f"unsupported version {version!r}; this retarget reads version {VERSION}")
    source = top.table("source")
    target = top.table("target")
    solver = top.table("solver")
    retarget = top.table("retarget")
    effectors = top.array_of_tables("effector")
    constraints = top.table("constraints")
    robot = top.table("robot")
    top.finish(["version", "source", "target", "solver", "retarget", "effector", "constraints", "robot"])

    config = Config(
        source=SourceConfig(source.string("skeleton", None), _reference(source), source.boolean("virtual_toes", False)),
        target=TargetConfig(target.string("skeleton", None), _reference(target, frames=False)),
        solver=_solver(solver),
        retarget=_retarget(retarget),
        effectors=tuple(_effector(t) for t in effectors),
        path=path,
        robot=_robot(robot),
    )
    source.finish(["skeleton", "reference", "virtual_toes"])
    target.finish(["skeleton", "reference"])
    preset, tables = _constraints(constraints)
    return replace(config, constraints=tables, preset=preset)


def _solver(t: Table) -> SolverSettings:
    """``[solver]``: every field of :class:`SolverSettings`, checked as its metadata says."""
    values = {}
    for f in fields(SolverSettings):
        m = f.metadata
        if m["kind"] == "integer":
            values[f.name] = t.integer(f.name, f.default, m["low"], m["high"])
        elif m["kind"] == "number":
            values[f.name] = t.number(f.name, f.default, m["low"], m["high"], m["unit"], m["low_open"])
        else:
            values[f.name] = t.boolean(f.name, f.default)
    t.finish([f.name for f in fields(SolverSettings)])
    return SolverSettings(**values)


def solver_settings(config: Config, fixed_root: bool = False) -> SolverSettings:
    """The solver's settings for a run of ``config``: its ``[solver]`` table, with ``translate_root`` off when
    the target cannot move its root (``fixed_root``: a robot without a free joint)."""
    return replace(config.solver, translate_root=False) if fixed_root else config.solver


def solver_effectors(config: Config, target: Skeleton) -> list[Effector]:
    """The solver's effectors of a resolved ``config`` (:meth:`Config.resolve`), in file order: each
    ``[[effector]]`` on its target joint's index in ``target``, with its weights, falloff and offset."""
    return [
        Effector(joint=target.index(e.target), position_weight=e.position_weight,
                 orientation_weight=e.orientation_weights, depth_falloff=e.depth_falloff, offset=e.offset)
        for e in config.effectors
    ]  # fmt: skip


def _contacts(t: Table, default: bool | str) -> bool | str:
    """``contacts``: true, false or "speed"."""
    value = t.data.get("contacts", default)
    if value != "speed" and not isinstance(value, bool):
        raise ConfigError(t.path, t.key("contacts"), f'expected true, false or "speed", got {show(value)}')
    return value


def _retarget(t: Table) -> RetargetConfig:
    d = RetargetConfig()
    scale = t.get("scale", d.scale)
    if scale != "auto":
        if isinstance(scale, bool) or not isinstance(scale, int | float) or not (1e-4 <= scale <= 1e4):
            raise ConfigError(t.path, t.key("scale"), f'expected "auto" or a positive number, got {show(scale)} '
                                                      f"(from 0.0001 to 10000)")  # fmt: skip
        scale = float(scale)
    out = RetargetConfig(
        scale=scale,
        root_motion=t.choice("root_motion", d.root_motion, ROOT_MOTIONS),
        proportions=t.choice("proportions", d.proportions, PROPORTIONS),
        contacts=_contacts(t, d.contacts),
        planting=t.choice("planting", d.planting, PLANTINGS),
        ground=t.number("ground", None, -1e4, 1e4, "metres"),
        smoothing=t.number("smoothing", d.smoothing, 0.0, 60.0, "seconds"),
        root_joint=t.string("root_joint", None),
    )
    t.finish(["scale", "root_motion", "proportions", "contacts", "planting", "ground", "smoothing", "root_joint"])
    return out


def _robot(t: Table) -> RobotConfig:
    d = RobotConfig()
    limit = t.number("velocity_limit", d.velocity_limit, 0.0, 1e6, "rad/s; 0: no limit")
    joints = t.table("joint_velocity_limits")
    per_joint = {name: joints.number(name, None, 0.0, 1e6, "rad/s", low_open=True) for name in joints.data}
    t.finish(["velocity_limit", "joint_velocity_limits"])
    return RobotConfig(limit or None, per_joint)


def _effector(t: Table) -> EffectorConfig:
    d = EffectorConfig("", "")
    target = t.string("target", None)
    source = t.string("source", None)
    for key, value in (("target", target), ("source", source)):
        if value is None:
            raise ConfigError(t.path, t.key(key), f"missing; every [[effector]] names its {key} joint")
    ow = t.get("orientation_weight", d.orientation_weight)
    if isinstance(ow, list):
        ow = t.vector("orientation_weight", None, low=0.0)
    else:
        ow = t.number("orientation_weight", d.orientation_weight, 0.0, 1e6,
                      "a weight (or three, one per basis axis)")  # fmt: skip
    out = EffectorConfig(
        target=target,
        source=source,
        position_weight=t.number("position_weight", d.position_weight, 0.0, 1e6, "a weight"),
        orientation_weight=ow,
        depth_falloff=t.number("depth_falloff", d.depth_falloff, 0.0, 1.0, "a fraction"),
        offset=t.vector("offset", d.offset, -100.0, 100.0),
        name=t.string("name", d.name, allow_empty=True),
    )
    if out.position_weight == 0 and max(out.orientation_weights) == 0:
        raise ConfigError(t.path, t.where, "position_weight and orientation_weight are both 0; "
                          "an effector needs a weight > 0 on one of them")  # fmt: skip
    t.finish(["target", "source", "position_weight", "orientation_weight", "depth_falloff", "offset", "name"])
    return out


def _constraints(t: Table) -> tuple[str | None, dict[str, Constraint]]:
    preset = t.choice("preset", None, PRESETS)
    tables: dict[str, Constraint] = {}
    for joint, value in t.data.items():
        if joint == "preset":
            continue
        key = t.key(joint)
        if not isinstance(value, dict):
            raise ConfigError(t.path, key, f"expected a table [constraints.{toml_key(joint)}] for a target joint, "
                              f"or the key `preset` (one of {alternatives(PRESETS)}); got {show(value)}")  # fmt: skip
        tables[joint] = constraint_from_table(value, key, t.path)
    return preset, tables


def _reference(t: Table, frames: bool = True) -> str | int:
    """``reference``: ``"auto"``, ``"rest"`` or (``frames``: the source's) a frame number (negative: from the
    end, ``-1`` the last, as ``--reference-frame`` takes it and ``map`` writes it). A target's reference is never a
    frame: a target's motion is never read."""
    value = t.get("reference", "auto")
    if value in REFERENCES or (frames and type(value) is int):
        return value
    if type(value) is int and value >= 0:
        reason = (
            f"expected {alternatives(REFERENCES)}, got the frame {value}: a target's pose is its rest, never a frame"
        )
        raise ConfigError(t.path, t.key("reference"), reason)
    raise ConfigError(
        t.path, t.key("reference"), f"expected {alternatives(REFERENCES)} or a frame number, got {show(value)}"
    )


def _joint(path: str, key: str, joint: str, skeleton: Skeleton, which: str) -> str:
    """The full path of ``joint`` (a name or a path) in ``skeleton``, or a ConfigError naming ``key``."""
    if joint in skeleton.joint_paths:
        return joint
    hits = [p for p, n in zip(skeleton.joint_paths, skeleton.names, strict=True) if n == joint]
    if len(hits) == 1:
        return hits[0]
    if hits:
        raise ConfigError(path, key, f"joint name {joint!r} is ambiguous in the {which} skeleton; "
                          f"use its path, one of {', '.join(hits)}")  # fmt: skip
    return _unknown_joint(path, key, joint, skeleton, which)


def _unknown_joint(path: str, key: str, joint: str, skeleton: Skeleton, which: str):
    candidates = skeleton.joint_paths if "/" in joint else skeleton.names
    lower = {c.lower(): c for c in candidates}
    close = [lower[c] for c in difflib.get_close_matches(joint.lower(), list(lower), n=3, cutoff=0.6)]
    hint = f"close matches: {', '.join(close)}" if close else f"its joints are {_first(skeleton.names)}"
    raise ConfigError(path, key, f"no joint {joint!r} in the {which} skeleton; {hint}")


def _first(names: tuple[str, ...], n: int = 8) -> str:
    return ", ".join(names[:n]) + (f", ... ({len(names)} in all)" if len(names) > n else "")


# --- writing -------------------------------------------------------------------------------------------------


def dump_config(config: Config, header: str = "") -> str:
    """The config as commented TOML text that :func:`load_config` reads back to an equal :class:`Config`.

    ``header`` (several lines allowed) goes at the top as comments, e.g. what the config was generated from.
    """
    s, r = config.solver, config.retarget
    out = [f"# {line}".rstrip() for line in header.splitlines()] + (["#"] if header else [])
    out += [
        "# retarget config. Lengths in metres, angles in degrees; unknown keys are errors.",
        f"version = {VERSION}",
        "",
        "[source]",
        _line("skeleton", config.source.skeleton, "Skeleton prim to read; unset: the file's only skeleton"),
        _line("reference", config.source.reference, '"auto" | "rest" | a frame: the standing pose to map from'),
        _line("virtual_toes", config.source.virtual_toes, "a toe joint ANKLE_toe below each ankle without one"),
        "",
        "[target]",
        _line("skeleton", config.target.skeleton, "Skeleton prim to read; unset: the file's only skeleton"),
        _line("reference", config.target.reference, '"auto" | "rest": the standing pose to map onto'),
        "",
        "[solver]",
        *(_line(f.name, getattr(s, f.name), _unit(f.metadata["unit"]) + f.metadata["note"]) for f in fields(s)),
        "",
        "[retarget]",
        _line("scale", r.scale, '"auto" (target leg length / source leg length) or a factor'),
        _line("root_motion", r.root_motion, " | ".join(ROOT_MOTIONS)),
        _line("proportions", r.proportions, "chain: target segment lengths | uniform: the source's shape scaled"),
        _line("contacts", r.contacts, 'hold planted feet (planting), on the ground; "speed": found from speed'),
        _line("planting", r.planting, "auto | source: keep the source's own foot path | still: stand still"),
        _line("ground", r.ground, "metres, target up axis; unset: the target's rest feet"),
        _line("smoothing", r.smoothing, "seconds: Gaussian filter width on the goals; 0 = off"),
        _line("root_joint", r.root_joint, "target joint carrying root motion; unset: the effector nearest the root"),
    ]
    if not config.effectors:
        out += ["", "# No [[effector]] tables: the effectors are auto-mapped from the joint names and topology."]
    for k, e in enumerate(config.effectors, start=1):
        ow = e.orientation_weight
        notes = _EFFECTOR_NOTES if k == 1 else {}  # the first effector explains its keys, the others stay short
        out += ["", f"[[effector]]  # {k}" + (f": {e.name}" if e.name else "")]
        out += [_line("name", e.name, notes.get("name", ""))] if e.name else []
        values = {"target": e.target, "source": e.source, "position_weight": e.position_weight,
                  "orientation_weight": list(ow) if isinstance(ow, tuple) else ow,
                  "depth_falloff": e.depth_falloff, "offset": list(e.offset)}  # fmt: skip
        out += [_line(key, value, notes.get(key, "")) for key, value in values.items()]
    limit = config.robot.velocity_limit
    limit = 0.0 if limit is None else limit
    out += ["", "[robot]  # robot targets (MJCF, URDF) only",
            _line("velocity_limit", limit, "rad/s, every hinge joint; 0: no limit")]  # fmt: skip
    if config.robot.joint_velocity_limits:
        out.append(_line("joint_velocity_limits", config.robot.joint_velocity_limits, "rad/s, per MuJoCo joint"))
    out += ["", "[constraints]"]
    out.append(
        _line("preset", config.preset, f"{alternatives(PRESETS)}: anatomical limits for joints recognised by name")
    )
    for joint, constraint in config.constraints.items():
        out += ["", f"[constraints.{toml_key(joint)}]"]
        out += [f"{toml_key(k)} = {toml_value(v)}" for k, v in constraint.to_table().items()]
    return "\n".join(out) + "\n"


def save_config(config: Config, path: str | os.PathLike, header: str = "") -> Path:
    """Write :func:`dump_config` text to ``path`` atomically (a temporary sibling renamed over it)."""
    from retarget.outputs import check_output_path, write_text_atomic

    return write_text_atomic(check_output_path(path), dump_config(config, header))


_EFFECTOR_NOTES = {
    "name": "label in reports",
    "target": "target joint (name or path)",
    "source": "source joint (name or path)",
    "position_weight": "0: orientation only",
    "orientation_weight": "0: position only; or [x, y, z], one weight per axis of the joint",
    "depth_falloff": "0..1: how much effectors below still pull the bones above",
    "offset": "metres, in the target joint's frame",
}


def _unit(unit: str) -> str:
    return f"{unit}: " if unit else ""


def _line(key: str, value: Any, comment: str) -> str:
    text = f"# {key} = (unset)" if value is None else f"{key} = {toml_value(value)}"
    return f"{text:<40}# {comment}" if comment else text
