"""Writing outputs safely: checked before any work, written under a temporary name, renamed when whole.

Every writer in the library (USD, rerun recordings, reports, configs, batch summaries) goes through these, so
a failure never leaves half a file and an input is never overwritten.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from retarget.errors import OutputError


def check_output_path(
    path: str | os.PathLike, inputs: Sequence[str | os.PathLike] = (), extensions: Sequence[str] = ()
) -> Path:
    """``path`` as a :class:`Path` if a file can be written there, else an :class:`OutputError` that says why:
    a wrong extension (when ``extensions`` are given), one of ``inputs``, a folder, a missing or read-only
    parent folder. Call it before long work."""
    out = Path(path)
    if extensions and out.suffix.lower() not in extensions:
        allowed = extensions[0] if len(extensions) == 1 else f"one of {', '.join(extensions)}"
        raise OutputError(f"{out}: output must end in {allowed}")
    for src in inputs:
        same = Path(src).exists() and out.exists() and os.path.samefile(src, out)
        if same or Path(src).resolve() == out.resolve():
            raise OutputError(f"{out}: refusing to overwrite an input file")
    if out.is_dir():
        raise OutputError(f"{out}: is a folder")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"{out}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise OutputError(f"{out}: folder {parent} is not writable")
    return out


def partial_path(path: str | os.PathLike, suffix: str | None = None) -> Path:
    """The temporary sibling a file is written to before it is renamed over ``path`` (hidden, per process;
    ``suffix`` replaces the extension, for writers that choose a format from it)."""
    out = Path(path)
    return out.with_name(f".{out.stem}.partial-{os.getpid()}{out.suffix if suffix is None else suffix}")


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary sibling; on failure nothing is left behind."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary sibling; on failure nothing is left behind."""
    out = Path(path)
    tmp = partial_path(out)
    try:
        tmp.write_bytes(data)
        os.replace(tmp, out)
    except OSError as exc:
        raise OutputError(f"{out}: could not write ({exc.strerror or exc})") from None
    finally:
        tmp.unlink(missing_ok=True)
    return out
