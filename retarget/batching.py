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
import json
import os
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path

from retarget.errors import InputFileError, RetargetError

CLIP_EXTENSIONS = (".usd", ".usda", ".usdc", ".usdz", ".bvh")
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


@dataclass(frozen=True)
class BatchResult:
    """All clips of a batch, in the order they were given."""

    clips: tuple[ClipResult, ...]
    seconds: float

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
            rows.append((Path(c.source).name, c.status, str(c.frames), f"{c.seconds:.2f}",
                         f"{c.position_error_mm_mean:.1f}", f"{c.position_error_mm_max:.1f}", c.error))  # fmt: skip
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
        return "\n".join("  ".join(v.ljust(w) for v, w in zip(r, widths, strict=False)) + "  " + r[-1] for r in rows)

    def to_json(self) -> dict:
        return {"seconds": round(self.seconds, 3), **self.counts(), "clips": [asdict(c) for c in self.clips]}

    def to_csv(self) -> str:
        buf = io.StringIO()
        fields = list(ClipResult.__dataclass_fields__)
        writer = csv.DictWriter(buf, fieldnames=fields)
        writer.writeheader()
        for c in self.clips:
            writer.writerow(asdict(c))
        return buf.getvalue()

    def write_summary(self, path: str | os.PathLike) -> tuple[Path, Path]:
        """Write ``path`` (JSON) and the same name with ``.csv``, each atomically."""
        from retarget.outputs import write_text_atomic

        path = Path(path)
        return (
            write_text_atomic(path, json.dumps(self.to_json(), indent=2) + "\n"),
            write_text_atomic(path.with_suffix(".csv"), self.to_csv()),
        )


def find_clips(sources: Iterable[str | os.PathLike]) -> list[Path]:
    """Expand files, folders (recursively) and glob patterns into clip files (USD and BVH), deduplicated."""
    out: list[Path] = []
    for s in sources:
        s = str(s)
        p = Path(s)
        if p.is_dir():
            hits = sorted(q for q in p.rglob("*") if q.suffix.lower() in CLIP_EXTENSIONS and q.is_file())
        elif any(ch in s for ch in "*?["):
            hits = sorted(Path(q) for q in glob.glob(s, recursive=True) if Path(q).suffix.lower() in CLIP_EXTENSIONS)
        else:
            if not p.exists():
                raise InputFileError(p, "no such file or folder")
            hits = [p]
        if not hits:
            raise InputFileError(s, "matches no .usd/.usda/.usdc/.usdz/.bvh files")
        out.extend(hits)
    seen, unique = set(), []
    for p in out:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def output_names(clips: list[Path], out_dir: Path, ext: str) -> list[Path]:
    """One output per clip, named after its file; clips of the same name get their folder names prefixed."""
    names = [[p.stem] for p in clips]
    parents = [list(p.resolve().parent.parts[::-1]) for p in clips]
    while True:
        joined = ["__".join(reversed(n)) for n in names]
        dupes = {j for j in joined if joined.count(j) > 1}
        if not dupes:
            break
        grew = False
        for k, j in enumerate(joined):
            if j in dupes and parents[k]:
                names[k].append(parents[k].pop(0))
                grew = True
        if not grew:
            joined = [f"{j}_{k}" if j in dupes else j for k, j in enumerate(joined)]
            break
    return [out_dir / f"{j}{ext}" for j in joined]


# --- the worker: module-level state so each process loads the target and config once -------------------------
_CACHE: dict = {}


def _setup(target: str, config: str | None) -> dict:
    key = (target, config)
    if _CACHE.get("key") != key:
        from retarget.config import load_config
        from retarget.io import load

        asset = load(target)
        _CACHE.clear()
        _CACHE.update(key=key, target=asset.skeleton, config=load_config(config) if config else None, retargeters={})
    return _CACHE


def retarget_clip(
    source: str, output: str, target: str, config: str | None, layer: str | None = None,
    meters_per_unit: float | None = None,
) -> ClipResult:  # fmt: skip
    """Retarget one clip file and write its output (runs in a worker). Never raises for bad input.
    ``layer`` and ``meters_per_unit`` are those of :func:`batch`."""
    started = time.perf_counter()
    try:
        from retarget.io import is_bvh, load
        from retarget.io.usd import check_output, write_retargeted
        from retarget.pipeline import Retargeter

        state = _setup(target, config)
        check_output(Path(output), (source, target))
        asset = load(source, meters_per_unit=meters_per_unit if is_bvh(source) else None)
        if asset.animation is None:
            raise InputFileError(source, "has no animation to retarget")
        skel = asset.skeleton
        sig = (skel.joint_paths, skel.rest_translations.tobytes(), skel.rest_rotations.tobytes())
        retargeter = state["retargeters"].get(sig)
        if retargeter is None:
            cfg = state["config"]
            if cfg is None:
                from retarget.automap import auto_config

                cfg = auto_config(skel, state["target"])
            retargeter = state["retargeters"][sig] = Retargeter(skel, state["target"], cfg)
        result = retargeter.run(asset.animation)
        write_retargeted(output, target, result.animation, inputs=(source,), layer=layer)
        rep = result.report
        return ClipResult(
            source, output, "ok", "", rep["frames"], round(time.perf_counter() - started, 3),
            rep["frames_per_second"], rep["position_error_mm"]["mean"], rep["position_error_mm"]["max"],
            rep["orientation_error_deg"]["mean"], rep["constraint_violation_deg"]["max"],
        )  # fmt: skip
    except (RetargetError, OSError, ValueError) as exc:
        return ClipResult(source, output, "failed", str(exc), seconds=round(time.perf_counter() - started, 3))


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
    ext: str = ".usdc",
    progress: Progress | None = None,
    scheduler: str | None = None,
    layer: str | None = None,
    meters_per_unit: float | None = None,
) -> BatchResult:
    """Retarget many clips onto one target.

    Args:
        sources: files, folders and glob patterns of USD and BVH clips.
        target: the target USD file.
        out_dir: where outputs go (created if needed), one file per clip named after it.
        config: a config TOML, or ``None`` to auto-map each source skeleton with the humanoid preset.
        jobs: worker processes (default: the number of cores); 1 runs in this process.
        skip_existing: leave clips whose output exists (resume an interrupted batch).
        ext: output format, ``.usdc`` (default), ``.usda`` or ``.usd``.
        progress: called after each clip.
        scheduler: address of a Dask distributed scheduler (``tcp://host:8786``) to run on instead of local
            processes (needs ``pip install retarget[dask]``).
        layer: ``"sublayer"`` or ``"reference"`` to write each output as a layer of the animation over the
            target (see :func:`retarget.io.usd.write_retargeted`) instead of a flattened copy.
        meters_per_unit: metres per unit of the BVH clips (default: guessed for each from its height).
    """
    started = time.perf_counter()
    clips = find_clips(sources)
    if scheduler is None and (jobs or os.cpu_count() or 1) > 1 and len(clips) > 1:
        _worker_context()
    target = str(Path(target))
    config = None if config is None else str(Path(config))
    if config is not None:
        from retarget.config import load_config

        load_config(config)  # fail before any work on a bad config
    from retarget.io import load

    load(target)  # and on a bad target
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not os.access(out, os.W_OK):
        raise RetargetError(f"{out}: folder is not writable")
    outputs = output_names(clips, out, ext)
    results: list[ClipResult | None] = [None] * len(clips)
    done = 0

    def finish(k: int, r: ClipResult) -> None:
        nonlocal done
        results[k] = r
        done += 1
        if progress is not None:
            progress(done, len(clips), r)

    todo = []
    for k, (src, dst) in enumerate(zip(clips, outputs, strict=True)):
        if skip_existing and dst.exists():
            finish(k, ClipResult(str(src), str(dst), "skipped"))
        else:
            todo.append(k)
    args = {k: (str(clips[k]), str(outputs[k]), target, config, layer, meters_per_unit) for k in todo}
    if scheduler is not None:
        _run_dask(scheduler, args, finish)
    elif (jobs or os.cpu_count() or 1) <= 1 or len(todo) <= 1:
        for k in todo:
            finish(k, retarget_clip(*args[k]))
    else:
        _run_processes(min(jobs or os.cpu_count() or 1, len(todo)), args, finish)
    return BatchResult(tuple(r for r in results if r is not None), time.perf_counter() - started)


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


def _worker_context():
    """The multiprocessing context of the workers, its server started (idempotent).

    Workers fork from a server process that has imported the heavy modules once (and started no threads),
    instead of each importing pxr, numpy and numba on its own. Starting it early lets its imports overlap the
    checks :func:`batch` makes before any work.
    """
    import multiprocessing
    from multiprocessing import forkserver

    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["retarget.batching", "retarget.pipeline", "retarget.solver.dmik", "retarget.io.usd",
                                "pxr.Usd", "pxr.UsdSkel"])  # fmt: skip
    with _one_thread_each():  # the server's environment is the workers'
        forkserver.ensure_running()
    return ctx


def _run_processes(jobs: int, args: dict, finish) -> None:
    with ProcessPoolExecutor(max_workers=jobs, mp_context=_worker_context()) as pool:
        pending: dict[Future, int] = {pool.submit(retarget_clip, *a): k for k, a in args.items()}
        try:
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    finish(pending.pop(fut), fut.result())
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise


def _run_dask(address: str, args: dict, finish) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise RetargetError("--scheduler needs Dask: pip install 'retarget[dask]'") from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise RetargetError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    with client:
        futures = {client.submit(retarget_clip, *a, pure=False): k for k, a in args.items()}
        for fut in as_completed(futures):
            finish(futures[fut], fut.result())
