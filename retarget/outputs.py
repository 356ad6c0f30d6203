"""Writing outputs safely: checked before any work, written under a temporary name, renamed when whole.

Every writer in the library (USD, rerun recordings, reports, configs, batch summaries) writes through
:func:`staging`, so a failure never leaves half a file. A command with several outputs gathers them in an
:class:`OutputSet`: each is checked before any work (folder, extension, name length, overwrite rule, no output
is an input or another output, through ``..``, symlinks, hard links or case), all are written to partial names
in their own folders, and they are renamed only once every one of them is whole; a failure anywhere (or Ctrl-C,
SIGTERM, SIGHUP) removes the partial files and leaves the inputs and any earlier files untouched.

Partial names are ``.STEM.partial-PID.EXT``, hidden, in the output's own folder; leftovers of a process that was
killed (SIGKILL) are removed the next time an output of the same name is checked.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from retarget.errors import OutputError

NAME_MAX = 255
"""Longest file name (bytes) on the file systems we write to."""
WRITER_HEADROOM = 48
"""Bytes of a name left free for a writer's own temporary names beside a partial file (USD adds about 20)."""
_STAGED: dict[Path, Path] = {}
"""Partial names an :class:`OutputSet` of this process has handed out (writers write them in place), and the
outputs they become."""
_OWNERS: dict[Path, OutputSet] = {}
"""The :class:`OutputSet` that handed out each partial name of :data:`_STAGED`."""

BEFORE_COMMIT: list[Callable[[], None]] = []
"""Called, in order, just before an output is renamed into place (:func:`staging`, :meth:`OutputSet.commit`):
one that raises stops the write, and nothing of it is left. The command registers its Ctrl-C check here, so that
a Ctrl-C a library swallowed never lets a command write its outputs."""


def final_name(path: str | os.PathLike) -> Path:
    """The output a partial name of an :class:`OutputSet` becomes (for messages); other paths as they are."""
    return _STAGED.get(Path(path), Path(path))


def owner(path: str | os.PathLike) -> OutputSet | None:
    """The :class:`OutputSet` a partial name belongs to (a writer adds the files an output needs beside it
    there, see :meth:`OutputSet.attach`); ``None`` for any other path."""
    return _OWNERS.get(Path(path))


def _same_bytes(a: Path, b: Path) -> bool:
    try:
        if a.stat().st_size != b.stat().st_size:
            return False
        return a.read_bytes() == b.read_bytes()
    except OSError:
        return False


def _name_max(folder: Path) -> int:
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return NAME_MAX


def _key(path: str | os.PathLike) -> str:
    """A path's identity for aliasing checks: ``..`` and symlinks resolved, case folded."""
    return os.path.realpath(path).casefold()


def _inode(path: str | os.PathLike) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether ``a`` and ``b`` name one file: the same path after ``..`` and symlinks, the same file (a hard
    link), or names differing only in case (one file on a case-insensitive file system)."""
    if _key(a) == _key(b):
        return True
    ia = _inode(a)
    return ia is not None and ia == _inode(b)


def check_output_path(
    path: str | os.PathLike,
    inputs: Sequence[str | os.PathLike] = (),
    extensions: Sequence[str] = (),
    *,
    force: bool = True,
) -> Path:
    """``path`` as a :class:`Path` if a file can be written there, else an :class:`OutputError` that says why:
    ``-`` (taken for standard output), a wrong extension (when ``extensions`` are given), one of ``inputs``
    (see :func:`same_file`), a folder or anything but a regular file, a missing or read-only parent folder, a
    name too long, or an existing file when ``force`` is false. Call it before long work."""
    out = Path(path)
    parent = out.parent if str(out.parent) else Path(".")
    if str(path) == "-":  # the shell's "standard output": a file named "-" would be a surprise
        raise OutputError("-: outputs are files; give a file name (writing to standard output is not supported)")
    if len(os.fsencode(out.name)) > _name_max(parent):
        raise OutputError(f"{out}: the file name is longer than {_name_max(parent)} bytes")
    if extensions and out.suffix.lower() not in extensions:
        allowed = extensions[0] if len(extensions) == 1 else f"one of {', '.join(extensions)}"
        raise OutputError(f"{out}: output must end in {allowed}")
    for src in inputs:
        if same_file(src, out):
            raise OutputError(f"{out}: refusing to overwrite an input file ({src})")
    if out.is_dir():
        raise OutputError(f"{out}: is a folder")
    if os.path.lexists(out) and not out.is_file():
        raise OutputError(f"{out}: exists and is not a regular file")
    if not parent.is_dir():
        if os.path.lexists(parent):  # ``clip.bvh/out.usda``
            raise OutputError(f"{out}: {parent} is a file, not a folder")
        raise OutputError(f"{out}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise OutputError(f"{out}: folder {parent} is not writable")
    if not force and os.path.lexists(out):
        raise OutputError(f"{out}: exists (use --force to overwrite)")
    return out


def partial_path(path: str | os.PathLike, suffix: str | None = None) -> Path:
    """The temporary sibling a file is written to before it is renamed over ``path`` (hidden, per process;
    ``suffix`` replaces the extension, for writers that choose a format from it). The stem is shortened when
    the name would be too long for its folder."""
    out = Path(path)
    ext = out.suffix if suffix is None else suffix
    tag = f".partial-{os.getpid()}{ext}"
    stem = out.stem
    limit = _name_max(out.parent if str(out.parent) else Path(".")) - len(os.fsencode(tag)) - 1 - WRITER_HEADROOM
    while len(os.fsencode(stem)) > limit:
        stem = stem[:-1]
    return out.with_name(f".{stem}{tag}")


def remove_leftovers(path: str | os.PathLike) -> list[Path]:
    """Remove the partial files of ``path`` left by processes that no longer run (killed with SIGKILL, or a
    power cut); those of running processes are left alone. Returns what was removed."""
    out = Path(path)
    folder = out.parent if str(out.parent) else Path(".")
    pattern = re.compile(r"\.(.*)\.partial-(\d+)(\.[^.]*)?$")
    removed = []
    try:
        names = os.listdir(folder)
    except OSError:
        return removed
    mine = partial_path(out).name
    stem = mine[1 : mine.rindex(".partial-")]
    for name in names:
        m = pattern.fullmatch(name)
        if not m or m.group(1) != stem or m.group(2) == str(os.getpid()) or _alive(int(m.group(2))):
            continue
        try:
            if (folder / name).is_dir() and not (folder / name).is_symlink():
                shutil.rmtree(folder / name)  # a writer's working folder (see partial_folder)
            else:
                (folder / name).unlink()
            removed.append(folder / name)
        except OSError:
            pass
    return removed


@contextmanager
def partial_folder(path: str | os.PathLike) -> Iterator[Path]:
    """A hidden working folder beside ``path`` (``.STEM.partial-PID.work``) for a writer that assembles a file
    from several (a ``.usdz`` package); removed when the block ends, and, left by a killed process, with the
    partial files of ``path`` (see :func:`remove_leftovers`)."""
    folder = partial_path(final_name(path), ".work")
    shutil.rmtree(folder, ignore_errors=True)
    try:
        folder.mkdir()
    except OSError as exc:
        raise OutputError(f"{final_name(path)}: could not write ({exc.strerror or exc})") from None
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


@contextmanager
def staging(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield the temporary path to write ``path`` to; when the block ends without error it is renamed over
    ``path``, otherwise removed. A partial name handed out by an :class:`OutputSet` is yielded as it is (the
    set renames it with the others). ``suffix`` replaces the temporary name's extension."""
    out = Path(path)
    if out in _STAGED:
        yield out
        return
    tmp = partial_path(out, suffix)
    try:
        yield tmp
        for check in BEFORE_COMMIT:
            check()
        os.replace(tmp, out)
    except OSError as exc:
        raise OutputError(f"{out}: could not write ({exc.strerror or exc})") from None
    finally:
        if tmp != out:
            tmp.unlink(missing_ok=True)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary sibling; on failure nothing is left behind."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary sibling; on failure nothing is left behind."""
    out = Path(path)
    try:
        with staging(out) as tmp:
            tmp.write_bytes(data)
    except OSError as exc:
        raise OutputError(f"{out}: could not write ({exc.strerror or exc})") from None
    return out


def json_default(o):
    """JSON for what ``json`` does not know: numpy scalars and arrays, paths."""
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, os.PathLike):
        return os.fspath(o)
    raise TypeError(type(o).__name__)


def write_json_atomic(path: str | os.PathLike, obj) -> Path:
    """Write ``obj`` as JSON (indented; numpy values and paths allowed) like :func:`write_text_atomic`; a NaN
    or infinite number in it is an :class:`OutputError` (JSON has no such numbers), never written."""
    try:
        text = json.dumps(obj, indent=2, default=json_default, allow_nan=False)
    except ValueError as exc:
        raise OutputError(f"{path}: would hold a NaN or infinite number ({exc}); nothing written") from None
    return write_text_atomic(path, text + "\n")


class OutputSet:
    """The outputs of one command (or one batch clip), written all or nothing.

    ``with OutputSet(inputs, force=force) as outputs:`` then :meth:`add` every output before any work (each is
    checked at once), write each to :meth:`staged` (writers using :func:`staging` write it in place); when the
    block ends without error every output is renamed to its name, else every partial file is removed.

    Overwrite rule: an output that exists is refused unless ``force``; without ``force`` the final rename
    refuses too when another process created the file meanwhile (two runs to one output: one wins, the other
    fails and leaves the winner's file).

    Files an output needs beside it, known only while writing (the target's textures copied next to a USD
    output), join the set through :meth:`attach`: written to partial names, renamed with the others, removed
    with them on failure.
    """

    def __init__(self, inputs: Sequence[str | os.PathLike] = (), *, force: bool = False) -> None:
        self.inputs = tuple(Path(p) for p in inputs)
        self.force = force
        self.paths: list[Path] = []
        self._staged: dict[Path, Path] = {}
        self._attached: set[Path] = set()
        self._made_dirs: list[Path] = []

    def add(self, path: str | os.PathLike | None, extensions: Sequence[str] = ()) -> Path | None:
        """Check ``path`` now and add it to the set (``None`` is ignored and returned)."""
        if path is None:
            return None
        out = check_output_path(path, self.inputs, extensions, force=self.force)
        for other in self.paths:
            if same_file(other, out):
                raise OutputError(f"{out}: given twice as an output (also as {other})")
        self._stage(out)
        return out

    def _stage(self, out: Path) -> Path:
        remove_leftovers(out)
        tmp = partial_path(out)
        self.paths.append(out)
        self._staged[out] = tmp
        _STAGED[tmp] = out
        _OWNERS[tmp] = self
        return tmp

    def attach(self, path: str | os.PathLike) -> Path:
        """Add ``path``, a file one of the outputs needs beside it (an asset copied next to a USD output), while
        writing, and return the partial name to write it to. Its folders are made (and removed again on
        failure). It is checked like an output but for the overwrite rule, applied when the set is renamed: an
        existing file with the same bytes is kept as it is (runs that copy the same texture share it); one
        with other bytes is replaced only with ``force``, else the whole set fails."""
        out = Path(path)
        if out in self._staged:
            return self._staged[out]
        missing = []
        folder = out.parent
        while not folder.exists():
            missing.append(folder)
            folder = folder.parent
        for made in reversed(missing):
            try:
                made.mkdir()
            except FileExistsError:
                if made.is_dir():
                    continue  # another run (a batch worker) made it meanwhile: theirs, not ours to remove
                raise OutputError(f"{out}: could not make folder {made} (a file is in the way)") from None
            except OSError as exc:
                raise OutputError(f"{out}: could not make folder {made} ({exc.strerror or exc})") from None
            self._made_dirs.append(made)
        out = check_output_path(out, self.inputs, force=True)
        for other in self.paths:
            if same_file(other, out):
                raise OutputError(f"{out}: given twice as an output (also as {other})")
        self._attached.add(out)
        return self._stage(out)

    def staged(self, path: str | os.PathLike) -> Path:
        """The partial name to write ``path`` (an added output) to."""
        return self._staged[Path(path)]

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is None:
            self.commit()
        else:
            self.abort()

    def abort(self) -> None:
        """Remove every partial file (and the folders :meth:`attach` made)."""
        self._release()
        for folder in reversed(self._made_dirs):
            try:
                folder.rmdir()
            except OSError:
                pass  # not empty: another run's files are in it
        self._made_dirs.clear()

    def _release(self) -> None:
        for tmp in self._staged.values():
            tmp.unlink(missing_ok=True)
            _STAGED.pop(tmp, None)
            _OWNERS.pop(tmp, None)

    def commit(self) -> list[Path]:
        """Rename every partial file to its output; if one is missing or cannot be renamed, remove the outputs
        renamed so far (those that did not exist before) and every partial file, and raise."""
        done: list[Path] = []
        try:
            for check in BEFORE_COMMIT:
                check()
            for out, tmp in self._staged.items():
                if not tmp.is_file():
                    raise OutputError(f"{out}: was not written")
                if out in self._attached and not self.force and os.path.lexists(out) and not _same_bytes(tmp, out):
                    raise OutputError(f"{out}: exists with other contents (use --force to overwrite)")
            for out, tmp in self._staged.items():
                if out in self._attached and _same_bytes(tmp, out):
                    continue  # the same file is there already: kept
                if self._rename(tmp, out, shared=out in self._attached):
                    done.append(out)
        except BaseException:
            for out in done:
                if not self.force:
                    out.unlink(missing_ok=True)
            self.abort()
            raise
        self._release()
        return list(self.paths)

    def _rename(self, tmp: Path, out: Path, shared: bool = False) -> bool:
        """Rename ``tmp`` to ``out``; false when ``out`` is ``shared`` (an attached file) and another run has
        just written it with the same bytes (then it is theirs: kept, and not removed if this set fails)."""
        try:
            if self.force:
                os.replace(tmp, out)
                return True
            try:
                os.link(tmp, out)  # fails if out exists: no run replaces another's output unasked
            except FileExistsError:
                if shared and _same_bytes(tmp, out):
                    tmp.unlink()
                    return False
                raise OutputError(f"{out}: exists (written meanwhile by another process? use --force)") from None
            except OSError:  # a file system without hard links
                if os.path.lexists(out):
                    raise OutputError(f"{out}: exists (use --force to overwrite)") from None
                os.replace(tmp, out)
                return True
            tmp.unlink()
            return True
        except OSError as exc:
            raise OutputError(f"{out}: could not write ({exc.strerror or exc})") from None
