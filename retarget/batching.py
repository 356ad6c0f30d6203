"""Batch retargeting: many clips onto one target, in parallel worker processes or on a Dask cluster.

Each worker loads the target and the config once and keeps one :class:`~retarget.pipeline.Retargeter` per
source skeleton it meets, so a library of clips from one mocap database costs one setup per worker. A clip
that fails does not stop the others: its error is recorded in its :class:`ClipResult`. Outputs are written
atomically, so an interrupted batch leaves only whole files, and ``skip_existing`` resumes it.
"""

from __future__ import annotations

import csv
import glob
import io
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import ExitStack, contextmanager
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from retarget.errors import InputError, OutputError, RetargetError
from retarget.io import formats
from retarget.timings import Span, process_started, span

WORKER_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


@dataclass(frozen=True)
class ClipResult:
    """The outcome of one clip: ``status`` is ``"ok"``, ``"failed"`` or ``"skipped"`` (output existed)."""

    source: str
    output: str
    status: str
    error: str = ""
    frames: int = 0
    seconds: float = 0.0
    frames_per_second: float = 0.0
    position_error_mm_mean: float = 0.0
    position_error_mm_max: float = 0.0
    orientation_error_deg_mean: float = 0.0
    constraint_violation_deg_max: float = 0.0
    warnings: tuple[str, ...] = ()
    """What the clip's retarget warned about (a unit fallback, say), each once: caught in the worker, which has
    no terminal of its own, and said again by :func:`batch` in the batch's process."""


@dataclass(frozen=True)
class BatchResult:
    """All clips of a batch, in the order they were given."""

    clips: tuple[ClipResult, ...]
    seconds: float
    spans: tuple[Span, ...] = ()
    """What each process did when (:class:`retarget.timings.Span`: the batch's process, the fork server, each
    worker's warm-up and clips), for :func:`retarget.timings.timeline_lines`."""

    @property
    def failed(self) -> tuple[ClipResult, ...]:
        return tuple(c for c in self.clips if c.status == "failed")

    def counts(self) -> dict[str, int]:
        out = {"ok": 0, "failed": 0, "skipped": 0}
        for c in self.clips:
            out[c.status] += 1
        return out

    def table(self) -> str:
        """A plain-text table: one row per clip."""
        rows = [("clip", "status", "frames", "s", "mean mm", "max mm", "note")]
        for c in self.clips:
            rows.append((_one_line(Path(c.source).name), c.status, str(c.frames), f"{c.seconds:.2f}",
                         f"{c.position_error_mm_mean:.1f}", f"{c.position_error_mm_max:.1f}",
                         _one_line(c.error)))  # fmt: skip
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
        return "\n".join("  ".join(v.ljust(w) for v, w in zip(r, widths, strict=False)) + "  " + r[-1] for r in rows)

    def failure_lines(self) -> list[str]:
        """One line per failed clip: its error, which names its file (:func:`clip_error`), mostly; else the file
        first. A name holding a newline or a tab is one line too."""
        out = []
        for c in self.failed:
            source, error = _one_line(c.source), _one_line(c.error)
            out.append(error if error.startswith(source) else f"{source}: {error}")
        return out

    def to_json(self) -> dict:
        return {"seconds": round(self.seconds, 3), **self.counts(), "clips": [asdict(c) for c in self.clips]}

    def to_csv(self) -> str:
        buf = io.StringIO()
        fields = list(ClipResult.__dataclass_fields__)
        writer = csv.DictWriter(buf, fieldnames=fields)
        writer.writeheader()
        for c in self.clips:
            writer.writerow({**asdict(c), "warnings": "; ".join(c.warnings)})
        return buf.getvalue()

    def write_summary(
        self, path: str | os.PathLike, *, inputs: Iterable[str | os.PathLike] = (), force: bool = True
    ) -> tuple[Path, Path]:
        """Write ``path`` (JSON) and the same name with ``.csv``, both or neither; neither may be one of
        ``inputs`` (the clips, target and config), and an existing one is replaced only with ``force``."""
        from retarget.outputs import OutputSet, write_json_atomic, write_text_atomic

        path = Path(path)
        csv_path = path.with_suffix(".csv")
        with OutputSet(tuple(inputs), force=force) as outputs:
            outputs.add(path), outputs.add(csv_path)
            write_json_atomic(outputs.staged(path), self.to_json())
            write_text_atomic(outputs.staged(csv_path), self.to_csv())
        return path, csv_path


def _one_line(text: str) -> str:
    """``text`` with every run of whitespace (newlines in a file's name among them) one space."""
    return " ".join(str(text).split())


def find_clips(sources: Iterable[str | os.PathLike], exclude: str | os.PathLike | None = None) -> list[Path]:
    """Expand files, folders (recursively) and glob patterns into clip files (the formats that may hold a clip
    in :mod:`retarget.io.formats`: USD and BVH), deduplicated.

    Folders and patterns skip hidden files (partial files of interrupted writes among them) and everything
    inside ``exclude`` (a batch's own output folder, so a second run never retargets its own outputs)."""
    skip = None if exclude is None else os.path.realpath(exclude)

    def clip(q: Path) -> bool:
        return formats.is_a(q, reads=True, clips=True) and not q.name.startswith(".") and q.is_file()

    def wanted(q: Path) -> bool:
        return clip(q) and (skip is None or not Path(os.path.realpath(q)).is_relative_to(skip))

    out: list[Path] = []
    for s in sources:
        s = str(s)
        p = Path(s)
        if p.is_dir():
            hits = sorted(q for q in p.rglob("*") if wanted(q))
        elif any(ch in s for ch in "*?[") and not p.exists():  # a file named ``take [2].bvh`` is that file
            hits = sorted(q for q in map(Path, glob.glob(s, recursive=True)) if wanted(q))
        else:
            if not p.exists():
                raise InputError(p, "no such file or folder")
            hits = [p]
        if not hits:
            if p.is_dir() and any(clip(q) for q in p.rglob("*")):  # its clips are all in the output folder
                raise InputError(s, f"its clips are inside the output folder {exclude}, whose files a batch never "
                                    f"reads: give another --out-dir")  # fmt: skip
            raise InputError(s, f"matches no {'/'.join(formats.extensions(reads=True, clips=True))} files")
        out.extend(hits)
    seen, unique = set(), []
    for p in out:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def _safe_part(text: str) -> str:
    """A folder or file name usable inside an output name: no separators, never empty or hidden."""
    part = "".join(c if c.isalnum() or c in "-_." else "_" for c in text).strip(".")
    return part or "_"


def output_names(clips: list[Path], out_dir: Path, ext: str) -> list[Path]:
    """One output per clip inside ``out_dir``, named after its file. Clips of the same stem get their source
    extension added (``walk_usda``, ``walk_bvh``), then their folder names prefixed, then a number."""
    names = [_safe_part(p.stem) for p in clips]

    def dupes(joined: list[str]) -> set[str]:
        folded = [j.casefold() for j in joined]
        return {j for j, f in zip(joined, folded, strict=True) if folded.count(f) > 1}

    clash = dupes(names)
    kinds: dict[str, set[str]] = {}
    for n, p in zip(names, clips, strict=True):
        kinds.setdefault(n.casefold(), set()).add(p.suffix.lower())
    names = [f"{n}_{_safe_part(p.suffix[1:])}" if n in clash and len(kinds[n.casefold()]) > 1 else n
             for n, p in zip(names, clips, strict=True)]  # fmt: skip
    parents = [[_safe_part(q) for q in p.resolve().parent.parts[::-1] if q not in ("/", "\\")] for p in clips]
    while clash := dupes(names):
        grew = False
        for k, n in enumerate(names):
            if n in clash and parents[k]:
                names[k] = f"{parents[k].pop(0)}__{n}"
                grew = True
        if not grew:
            names = [f"{n}_{k}" if n in clash else n for k, n in enumerate(names)]
    return [out_dir / f"{n}{ext}" for n in names]


# --- the worker: module-level state so each process loads the target and config once -------------------------
_CACHE: dict = {}


def _reuse(target: str, config: str | None):
    """This process's :class:`retarget.pipeline.Reuse` for ``(target, config)`` (a new one when they change)."""
    from retarget.pipeline import Reuse

    key = (target, config)
    if _CACHE.get("key") != key:
        _CACHE.clear()
        _CACHE.update(key=key, reuse=Reuse(keep=True))
    return _CACHE["reuse"]


def retarget_clip(
    source: str, output: str, target: str, config: str | None, force: bool = True, layer: str | None = None,
    meters_per_unit: float | None = None, allow_partial: bool = False,
) -> ClipResult:  # fmt: skip
    """Retarget one clip file and write its output (runs in a worker) with :func:`retarget.pipeline.retarget_file`,
    as ``retarget run`` does, the config, the target and one retargeter per source skeleton kept between clips.
    Never raises: a failure of any kind is the clip's ``error`` (a bug shows as ``internal error: TYPE:
    message``), and nothing is left written. ``layer``, ``meters_per_unit`` and ``allow_partial`` are those of
    :func:`batch`."""
    started = time.perf_counter()
    with _caught_warnings() as caught:
        try:
            from retarget.io.usd import kept_layers
            from retarget.pipeline import retarget_file

            with kept_layers():  # each USD file of the clip parsed once
                result = retarget_file(source, target, output, config, force=force, layer=layer,
                                       meters_per_unit=meters_per_unit if formats.is_a(source, units=True) else None,
                                       allow_partial=allow_partial, cache=_reuse(target, config))  # fmt: skip
            rep = result.report
            found = ClipResult(
                source, output, "ok", "", rep["frames"], round(time.perf_counter() - started, 3),
                rep["frames_per_second"], rep["position_error_mm"]["mean"], rep["position_error_mm"]["max"],
                rep["orientation_error_deg"]["mean"], rep["constraint_violation_deg"]["max"],
            )  # fmt: skip
        except Exception as exc:
            found = ClipResult(source, output, "failed", clip_error(source, exc),
                               seconds=round(time.perf_counter() - started, 3))  # fmt: skip
    return replace(found, warnings=tuple(caught))


_SPANS: list[Span] = []
"""This worker's :class:`~retarget.timings.Span` s not yet sent back to the batch (by :func:`traced_clip`)."""


def traced_clip(*args) -> tuple[ClipResult, tuple[Span, ...]]:
    """:func:`retarget_clip` in a worker, with what this worker did since its last clip came back (its start,
    warm-up and the fork server's preload, for its first clip; the clip itself)."""
    with span(f"worker {os.getpid()}", "clip", _SPANS, clips=1):
        result = retarget_clip(*args)
    preload = sys.modules.get("retarget.solver.preload")
    spans = (*_SPANS, *([preload.SPAN] if getattr(preload, "SPAN", None) is not None else ()))
    _SPANS.clear()
    return result, spans


@contextmanager
def _caught_warnings() -> Iterator[list[str]]:
    """Catch every warning of the block (each shown once, as by default): the list it gives holds their
    one-line messages, each once, when the block ends."""
    said: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        yield said
    said.extend(dict.fromkeys(" ".join(str(w.message).split()) for w in caught))


def clip_error(source: str, exc: BaseException) -> str:
    """One line for a clip's failure: the error's own message for bad input, else ``internal error: ...``."""
    text = " ".join(str(exc).split())
    if isinstance(exc, RetargetError):
        return text
    if isinstance(exc, OSError):
        return f"{exc.filename or source}: {exc.strerror or text}"
    if isinstance(exc, RecursionError):
        return f"{source}: nested too deeply to read"
    if isinstance(exc, MemoryError):
        return f"{source}: out of memory"
    return f"{source}: internal error: {type(exc).__name__}: {text}"


Progress = Callable[[int, int, ClipResult], None]
"""Called as ``progress(done, total, clip_result)`` after each clip."""


def batch(
    sources: Iterable[str | os.PathLike],
    target: str | os.PathLike,
    out_dir: str | os.PathLike,
    config: str | os.PathLike | None = None,
    *,
    jobs: int | None = None,
    skip_existing: bool = False,
    force: bool = False,
    ext: str = ".usdc",
    progress: Progress | None = None,
    scheduler: str | None = None,
    summary: str | os.PathLike | None = None,
    layer: str | None = None,
    meters_per_unit: float | None = None,
    allow_partial: bool = False,
) -> BatchResult:
    """Retarget many clips onto one target.

    Args:
        sources: files, folders and glob patterns of USD and BVH clips (files inside ``out_dir`` are skipped).
        target: the target USD file.
        out_dir: where outputs go (created if needed), one file per clip named after it.
        config: a config TOML, or ``None`` to auto-map each source skeleton with the humanoid preset.
        jobs: worker processes (default: the number of cores); 1 runs in this process.
        skip_existing: leave clips whose output exists (resume an interrupted batch).
        force: overwrite outputs that exist. With neither ``skip_existing`` nor ``force``, an existing output
            is refused before any work.
        ext: output format, ``.usdc`` (default), ``.usda`` or ``.usd``; ``.npz`` or ``.csv`` (joint trajectories)
            for a robot target (MJCF, URDF).
        progress: called after each clip.
        scheduler: address of a Dask distributed scheduler (``tcp://host:8786``) to run on instead of local
            processes (needs ``pip install retarget[dask]``).
        summary: also write the per-clip figures to this JSON file and the same name with ``.csv`` (checked
            before any work like every output; replaced when ``skip_existing`` or ``force``).
        layer: ``"sublayer"`` or ``"reference"`` to write each output as a layer of the animation over the
            target (see :func:`retarget.io.usd.write_retargeted`) instead of a flattened copy.
        meters_per_unit: metres per unit of the BVH clips (default: guessed for each from its height).
        allow_partial: retarget clips whose automatic map misses an arm, a leg or the head (default: such a clip
            fails with the missing part named, as ``retarget run`` refuses it).
    """
    from retarget.outputs import same_file

    started = time.perf_counter()
    trace: list[Span] = []
    wall, cpu = time.time(), time.process_time()
    out = Path(out_dir)
    if scheduler is not None:
        _dask()  # refuse at once without Dask
    if os.path.lexists(out) and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    clips = [c for c in find_clips(sources, exclude=out) if not same_file(c, target)]  # the target is no clip
    if not clips:
        raise InputError(f"no clips to retarget in {', '.join(map(str, sources))} besides the target")
    target = str(Path(target))
    config = None if config is None else str(Path(config))
    workers = 1 if scheduler is not None else min(jobs or os.cpu_count() or 1, len(clips))
    trace.append(Span("batch", "find the clips", wall, time.time(), time.process_time() - cpu))
    with ExitStack() as stack:
        if workers > 1:  # run after the pool has ended (LIFO), on the way out of a failed or interrupted batch
            stack.push(lambda kind, exc, tb: kind is not None and _remove_workers_leftovers(clips, out, ext))
        # the workers start now and warm up (imports, the target, the config, the compiled solver) while this
        # process checks the inputs and outputs
        with span("batch", "start the workers", trace):
            pool = stack.enter_context(_pool(workers, target, config)) if workers > 1 else None
        return _checked_batch(clips, target, out, config, pool, started, trace, skip_existing=skip_existing,
                              force=force, ext=ext, progress=progress, scheduler=scheduler, summary=summary,
                              layer=layer, meters_per_unit=meters_per_unit, allow_partial=allow_partial)  # fmt: skip


def _remove_workers_leftovers(clips: list[Path], out: Path, ext: str) -> bool:
    """Remove the partial files of the clips' outputs that workers left (ended by the batch mid-write, after a
    Ctrl-C or SIGTERM, or killed): the batch leaves only whole files. Those of running processes stay.
    False: the batch's exception goes on."""
    from retarget.outputs import remove_leftovers

    try:
        names = output_names(clips, out, ext)
    except Exception:  # noqa: BLE001 - the batch's own error says what is wrong with them
        return False
    for dst in names:
        remove_leftovers(dst)
    return False


def _checked_batch(
    clips: list[Path], target: str, out: Path, config: str | None, pool: ProcessPoolExecutor | None, started: float,
    trace: list[Span], *, skip_existing: bool, force: bool, ext: str, progress: Progress | None, scheduler: str | None,
    summary: str | os.PathLike | None, layer: str | None, meters_per_unit: float | None, allow_partial: bool,
) -> BatchResult:  # fmt: skip
    """:func:`batch` once its clips are found (and its workers, ``pool``, started): check everything, then
    retarget the clips that are to be, longest first, in ``pool`` (or on ``scheduler``, or here); what each
    process did when is added to ``trace``."""
    from retarget.outputs import check_output_path, same_file

    wall, cpu = time.time(), time.process_time()

    # fail before any work on a bad config or target: read here, or by a worker (which keeps them) while this
    # process checks the outputs, so that it imports neither numba nor usd-core
    problem = None if pool is None else pool.submit(input_problem, target, config)
    if pool is None:
        _read_inputs(target, config)
    inputs = [*clips, Path(target), *([Path(config)] if config else [])]
    outputs = output_names(clips, out, ext)
    summaries = [] if summary is None else [Path(summary), Path(summary).with_suffix(".csv")]
    for path in summaries:
        for other in outputs:
            if same_file(path, other):
                raise OutputError(f"{path}: is also the output of a clip ({other})")
        if out.is_dir() or Path(os.path.realpath(path.parent)) != Path(os.path.realpath(out)):
            check_output_path(path, inputs, force=force or skip_existing)  # (in a new out-dir: after mkdir)
    if summary is not None and Path(summary).suffix.lower() == ".csv":
        raise OutputError(f"{summary}: the summary is JSON (a .csv of the same name is written beside it)")
    if layer is not None:  # (without a layer there is nothing to check, and no need of usd-core's module here)
        from retarget.io.usd import check_layer

        for dst in outputs:
            check_layer(dst, layer)
    for dst in outputs:
        if not (skip_existing or force) and os.path.lexists(dst):
            raise OutputError(f"{dst}: exists (use --skip-existing to keep it or --force to overwrite)")
        for src in inputs:
            if same_file(src, dst):
                raise OutputError(f"{dst}: refusing to overwrite an input file ({src})")
    if problem is not None:
        found, said = problem.result()
        for line in said:  # what reading the target and config warned about, said here as a serial batch does
            warnings.warn(line, UserWarning, stacklevel=2)
        _raise_problem(found)
    client = None if scheduler is None else _dask_client(scheduler)  # connected before anything is written
    out.mkdir(parents=True, exist_ok=True)
    if not os.access(out, os.W_OK):
        raise OutputError(f"{out}: folder is not writable")
    for path in summaries:
        check_output_path(path, inputs, force=force or skip_existing)
    trace.append(Span("batch", "check the inputs and outputs", wall, time.time(), time.process_time() - cpu))
    results: list[ClipResult | None] = [None] * len(clips)
    done = 0

    def finish(k: int, r: ClipResult) -> None:
        nonlocal done
        results[k] = r
        done += 1
        for line in r.warnings:
            warnings.warn(line, UserWarning, stacklevel=2)
        if progress is not None:
            progress(done, len(clips), r)

    todo = []
    for k, (src, dst) in enumerate(zip(clips, outputs, strict=True)):
        if skip_existing and dst.is_file():  # a folder of the output's name is no output: the clip's write says so
            finish(k, ClipResult(str(src), str(dst), "skipped"))
        else:
            todo.append(k)
    todo.sort(key=lambda k: -_size(clips[k]))  # longest first: no long clip left alone at the end
    args = {k: (str(clips[k]), str(outputs[k]), target, config, force, layer, meters_per_unit, allow_partial)
            for k in todo}  # fmt: skip
    if client is not None:
        _run_dask(client, args, finish, trace)
    elif pool is None:
        for k in todo:
            with span("batch", "clip", trace, clips=1):
                r = retarget_clip(*args[k])
            finish(k, r)
    else:
        _run_processes(pool, args, finish, trace)
    result = BatchResult(tuple(r for r in results if r is not None), time.perf_counter() - started,
                         tuple(dict.fromkeys(trace)))  # fmt: skip
    if summary is not None:
        result.write_summary(summary, inputs=inputs, force=True)
    return result


@contextmanager
def _one_thread_each():
    """Worker processes each run one thread of BLAS and numba: one process per core, no oversubscription."""
    saved = {k: os.environ.get(k) for k in WORKER_THREAD_VARIABLES}
    os.environ.update({k: "1" for k in WORKER_THREAD_VARIABLES})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def start_fork_server(jobs: int | None = None, scheduler: str | None = None) -> None:
    """Start the fork server batch workers come from, now, when a batch of ``jobs`` (default: one per core)
    would have workers (no ``scheduler``): a command calls it first, so that the server's imports overlap the
    command's own. Idempotent; :func:`batch` starts it anyway."""
    if scheduler is None and (jobs or os.cpu_count() or 1) > 1:
        _worker_context()


def stop_fork_server() -> None:
    """End the fork server (its workers have ended with their batch) and wait for it, so that its CPU time and
    its workers' count as this process's children's: a command calls it when its batch is done (a later batch
    of the same process would start a new one). Nothing when none runs or this Python has no such call."""
    import signal
    import threading
    from multiprocessing import forkserver

    server = getattr(forkserver, "_forkserver", None)
    stop = getattr(server, "_stop", None)
    if stop is None:
        return

    def end() -> None:
        try:
            stop()
        except OSError:  # gone already
            pass

    pid = getattr(server, "_forkserver_pid", None)
    with signals_held():
        ending = threading.Thread(target=end, name="stop-fork-server", daemon=True)
        ending.start()
        ending.join(STOP_SECONDS)
        if ending.is_alive() and pid is not None:  # a worker left running holds it: end both (PR_SET_PDEATHSIG)
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
            ending.join()


STOP_SECONDS = 5.0
"""How long :func:`stop_fork_server` waits for the server to end by itself (at once, once its workers have:
they hold it open) before it kills it, and its workers with it."""


STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")
"""The signals that stop a command (Ctrl-C, ``kill``, a closed terminal), by name."""


@contextmanager
def signals_held(names: tuple[str, ...] = STOP_SIGNALS) -> Iterator[None]:
    """Block the signals ``names`` in this thread for the block (POSIX, main thread; elsewhere nothing); one
    that came meanwhile takes effect right after it.

    Around the ending of the workers and of their fork server (all of :data:`STOP_SIGNALS`): it runs to its end.
    Interrupted half-way, the fork server would wait for this process to let it go while this process waits for
    it to end, and neither would. Around starting the fork server and its resource tracker
    (:func:`_worker_context`): a signal mask outlives ``exec`` and ``fork``, so they and every worker start
    with those signals blocked."""
    import signal
    import threading

    held = {getattr(signal, n) for n in names if hasattr(signal, n)}
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield
        return
    before = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def _worker_context():
    """The multiprocessing context of the workers, its server started (idempotent).

    Workers fork from a server process that has imported the heavy modules and loaded the compiled solver once
    (:mod:`retarget.solver.preload`; it starts no threads), instead of each importing pxr, numpy and numba and
    loading the kernels on its own. Starting it early lets its imports overlap the checks :func:`batch` makes
    before any work.
    """
    import multiprocessing
    from multiprocessing import forkserver, resource_tracker

    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["retarget.batching", "retarget.pipeline", "retarget.solver.kernels", "retarget.io.usd",
                                "retarget.io.bvh", "retarget.robot_map", "pxr.Usd", "pxr.UsdSkel", "pxr.UsdGeom",
                                "pxr.UsdUtils", "retarget.solver.preload"])  # fmt: skip
    # The fork server, its resource tracker and so every worker never take a Ctrl-C or a hangup: both reach the
    # whole process group, and the fork server, still importing its preload modules, printed a KeyboardInterrupt
    # traceback; the resource tracker, killed by a SIGHUP, was started again by this process to unregister its
    # semaphores, and printed a KeyError traceback for each. This process ends them itself (_pool,
    # stop_fork_server) and removes the partial files of the workers it ended (batch). They start with the
    # signals blocked (signals_held); this process's handlers are left as they are: set to ignore, a Ctrl-C that
    # the kernel handed to one of its other threads (BLAS, USD's thread pool, which do not block it) was dropped,
    # and the batch ran on. Starting the resource tracker unblocks SIGINT and SIGTERM (which it then ignores), so
    # it runs before the server's block.
    with _one_thread_each():  # the server's environment is the workers'
        with signals_held(("SIGHUP",)):
            resource_tracker.ensure_running()
        with signals_held(("SIGINT", "SIGHUP")):
            forkserver.ensure_running()
    return ctx


def _size(path: Path) -> int:
    """Bytes of a clip file: how long it is, near enough to order the work (0 when it cannot be read)."""
    try:
        return path.stat().st_size
    except OSError:
        return 0


@contextmanager
def _pool(workers: int, target: str, config: str | None) -> Iterator[ProcessPoolExecutor]:
    """``workers`` worker processes, started at once (forked from the warm fork server, then each warming up,
    :func:`_start_worker`), ended with the block: left at once, whatever was not done is cancelled and the
    workers are ended (a worker must not write after the batch stopped)."""
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=_worker_context(), initializer=_start_worker,
                               initargs=(os.getpid(), target, config))  # fmt: skip
    try:
        for _ in range(workers):  # each submission starts a process while none is idle
            pool.submit(os.getpid)
        yield pool
    except BaseException:
        _kill_workers(pool)
        raise
    finally:
        with signals_held():
            pool.shutdown(wait=True, cancel_futures=True)


def _start_worker(parent: int, target: str, config: str | None) -> None:
    """Worker initializer: end with the batch's process (:func:`_die_with_parent`), then :func:`warm_up`."""
    me = f"worker {os.getpid()}"
    _SPANS.append(Span(me, "forked", process_started(), time.time(), time.process_time()))
    _die_with_parent(parent)
    with span(me, "warm-up: the target, the config", _SPANS):
        warm_up(target, config)


def warm_up(target: str, config: str | None) -> None:
    """Make this process ready for its first clip of a batch onto ``target`` with ``config``: read both into
    the worker's :class:`retarget.pipeline.Reuse` and load the compiled solver from numba's cache
    (:func:`retarget.solver.cache_load.load_kernels`). Never raises: a bad target or config is the batch's to
    refuse (and each clip's to report), and anything not done here is done by the first clip. What reading
    them warns about is kept (:data:`_WARM_UP_WARNINGS`) for :func:`input_problem` to send to the batch's
    process, never printed here: a worker has no terminal of its own."""
    global _WARM_UP_WARNINGS
    with _caught_warnings() as caught:
        try:
            from retarget.solver.cache_load import load_kernels

            _read_inputs(target, config)
            load_kernels()
        except Exception:  # noqa: BLE001, S110 - see above: the first clip meets the same problem and reports it
            pass
    _WARM_UP_WARNINGS = tuple(caught)


_WARM_UP_WARNINGS: tuple[str, ...] = ()
"""What this worker's :func:`warm_up` warned about (one line each), for :func:`input_problem`."""


def _read_inputs(target: str, config: str | None) -> None:
    """Read the batch's config and target into this process's :class:`retarget.pipeline.Reuse` (for its
    clips); a bad one raises the error ``retarget run`` would."""
    reuse = _reuse(target, config)
    found = reuse.config(config)
    reuse.target(target, found.target.skeleton if found is not None else None)


def input_problem(target: str, config: str | None) -> tuple[tuple[str, str] | None, tuple[str, ...]]:
    """:func:`_read_inputs` in a worker: ``(problem, warnings)``. ``problem`` is ``None`` when both are good,
    else the error's class name (of :mod:`retarget.errors`) and its one-line message, which
    :func:`_raise_problem` raises again in the batch's process (the classes' own arguments do not survive
    pickling); ``warnings`` what reading them warned about, in this call or in the worker's :func:`warm_up`
    (which kept them read), one line each. Any other exception goes back as itself."""
    with _caught_warnings() as caught:
        try:
            _read_inputs(target, config)
            problem = None
        except RetargetError as exc:
            problem = type(exc).__name__, str(exc)
    return problem, tuple(dict.fromkeys((*_WARM_UP_WARNINGS, *caught)))


def _raise_problem(problem: tuple[str, str] | None) -> None:
    """Raise the error :func:`input_problem` found, as its own class with its message (nothing when none)."""
    if problem is None:
        return
    from retarget import errors

    name, message = problem
    cls = getattr(errors, name, RetargetError)
    if not (isinstance(cls, type) and issubclass(cls, RetargetError)):
        cls = RetargetError
    err = cls.__new__(cls)
    Exception.__init__(err, message)
    raise err


def _run_processes(pool: ProcessPoolExecutor, args: dict, finish, trace: list[Span]) -> None:
    pending: dict[Future, int] = {pool.submit(traced_clip, *a): k for k, a in args.items()}
    try:
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                k = pending.pop(fut)
                try:
                    r, spans = fut.result()
                    trace.extend(spans)
                except Exception as exc:  # the worker died (killed, out of memory): this clip failed
                    r = ClipResult(args[k][0], args[k][1], "failed", clip_error(args[k][0], exc))
                finish(k, r)
    except BaseException:
        for fut in pending:
            fut.cancel()
        raise


PARENT_POLL_SECONDS = 0.5


def _die_with_parent(parent: int) -> None:
    """Worker initializer: the worker ends when the batch's process does, whatever killed it (SIGKILL too).

    The kernel sends SIGKILL when the worker's own parent (the fork server) dies (``PR_SET_PDEATHSIG``, Linux),
    and a daemon thread ends the worker within :data:`PARENT_POLL_SECONDS` of the batch's process going away,
    before it writes anything more; with it go the fork server and its resource tracker, which end once no
    process holds them.
    """
    import signal
    import threading

    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass

    def watch() -> None:
        while True:
            try:
                os.kill(parent, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:
                pass
            time.sleep(PARENT_POLL_SECONDS)

    threading.Thread(target=watch, name="watch-parent", daemon=True).start()


def _kill_workers(pool: ProcessPoolExecutor) -> None:
    """End the pool's workers now (Ctrl-C, SIGTERM): a worker must not write after the batch stopped."""
    for proc in list(getattr(pool, "_processes", {}).values()):
        try:
            proc.terminate()
        except (OSError, AttributeError):
            pass


def _dask():
    """The Dask client module, or a :class:`RetargetError` saying how to install it."""
    try:
        import distributed
    except ImportError:
        raise RetargetError("--scheduler needs Dask: pip install 'retarget[dask]'") from None
    return distributed


def _dask_client(address: str):
    """A Dask client connected to the scheduler at ``address``, or a :class:`RetargetError` saying why not."""
    distributed = _dask()
    try:
        return distributed.Client(address, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise RetargetError(f"cannot reach the Dask scheduler at {address}: {exc}") from None


def _run_dask(client, args: dict, finish, trace: list[Span]) -> None:
    distributed = _dask()
    with client:
        # in the order given (longest first): a higher priority runs earlier
        futures = {client.submit(traced_clip, *a, pure=False, priority=len(args) - rank): k
                   for rank, (k, a) in enumerate(args.items())}  # fmt: skip
        for fut in distributed.as_completed(futures):
            k = futures[fut]
            try:
                r, spans = fut.result()
                trace.extend(spans)
            except Exception as exc:
                r = ClipResult(args[k][0], args[k][1], "failed", clip_error(args[k][0], exc))
            finish(k, r)
