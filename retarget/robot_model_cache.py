"""MuJoCo's compiled robot models kept on disk, so that a command compiles a robot's meshes once per machine.

Compiling Unitree G1 takes about 0.75 s of CPU, nearly all of it MuJoCo processing its 35 STL meshes (convex
hulls, bounding-volume trees); loading the same model saved with ``mj_saveModel`` takes about 0.1 s. A model
compiled from its files is saved in :func:`folder` under a key (:func:`model_key`) that hashes everything the
compile reads: the model file's bytes, the bytes of every file it names (``file=`` and ``filename=``
attributes: includes, meshes, textures, height fields, skins, found as MuJoCo finds them, and every other place
:func:`candidates` could find them), the mujoco version and :data:`RECIPE`. An edited mesh or a new mujoco is a
new key, never a stale model; a model whose named files are not all there is never saved (its compile may
leave out missing meshes with a warning, which must appear every time).

The folder: ``RETARGET_MODEL_CACHE_DIR``, else ``$XDG_CACHE_HOME/retarget/models``, else
``~/.cache/retarget/models``. ``RETARGET_NO_MODEL_CACHE=1`` turns the cache off (``0``, ``false``, ``no``,
``off`` or empty leave it on, as ``RETARGET_DEBUG`` reads them). Writes are atomic (a
temporary sibling renamed over the name, :func:`retarget.outputs.staging`); the folder is kept under
:data:`MAX_BYTES`, the least recently used models removed first. G1's file is 75 MB. Nothing here ever fails a
command: an unreadable, truncated or unwritable cache is a compile from the files, as without it.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

DISABLE_VARIABLE = "RETARGET_NO_MODEL_CACHE"
FOLDER_VARIABLE = "RETARGET_MODEL_CACHE_DIR"
MAX_BYTES = 512 * 1024 * 1024
"""The folder's bound, bytes (six G1-sized models)."""
RECIPE = 1
"""Bumped when :func:`retarget.io.mjcf.compile_model` changes how it compiles a file (the saved models then
are other keys)."""
SUFFIX = ".mjb"

_NAMED = re.compile(rb"""\bfile(?:name)?\s*=\s*(?:"([^"]*)"|'([^']*)')""")


def folder() -> Path | None:
    """The cache folder (see the module docstring), ``None`` when the cache is off."""
    if os.environ.get(DISABLE_VARIABLE, "").strip().lower() not in ("", "0", "false", "no", "off"):
        return None
    given = os.environ.get(FOLDER_VARIABLE, "").strip()
    if given:
        return Path(given)
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "retarget" / "models"


def candidates(model_dir: Path, asset_dirs: list[Path], name: str) -> list[Path]:
    """The places a file named ``name`` in a model in ``model_dir`` may be read from: as given when absolute,
    else under each of ``asset_dirs`` (the model's mesh and texture folders) and the model's folder; a ROS
    ``package://NAME/rest`` also as ``rest`` under the model's folder and its parent."""
    if name.startswith("package://"):
        rest = name.split("://", 1)[1].split("/", 1)[-1]
        return [model_dir / rest, model_dir.parent / rest]
    if os.path.isabs(name):
        return [Path(name)]
    return [*(d / name for d in asset_dirs), model_dir / name]


def model_key(mujoco, path: str) -> str | None:
    """The hex key of the model file ``path`` (see the module docstring), ``None`` when the cache is off or a
    file the model names cannot be found (or read)."""
    if folder() is None:
        return None
    model = Path(path)
    try:
        spec = mujoco.MjSpec.from_file(str(model))  # a parse, no compile: the mesh and texture folders
        model_dir = model.parent
        dirs = list(dict.fromkeys(model_dir / d for d in (spec.meshdir or "", spec.texturedir or "")))
        digest = hashlib.sha256(f"{RECIPE} {mujoco.__version__} {model.suffix.lower()}".encode())
        seen: set[Path] = set()
        todo = [model]
        while todo:  # the model, the files it names, and what named XML files name in turn
            current = todo.pop()
            data = current.read_bytes()
            digest.update(b"\0%s\0%d\0" % (str(current).encode(), len(data)))
            digest.update(data)
            if current.suffix.lower() not in (".xml", ".urdf", ".mjcf", ""):
                continue
            for match in _NAMED.finditer(data):
                name = (match[1] if match[1] is not None else match[2]).decode("utf-8", "surrogateescape")
                if not name.strip():
                    continue
                found = [c for c in candidates(model_dir, dirs, name) if c.is_file()]
                if not found:
                    return None
                for c in found:
                    if c.resolve() not in seen:
                        seen.add(c.resolve())
                        todo.append(c)
    except Exception:  # noqa: BLE001 - a model the cache cannot key is compiled from its files, as without it
        return None
    return digest.hexdigest()


def load(mujoco, key: str | None):
    """The model saved under ``key``, or ``None`` (no such file, or one MuJoCo cannot load: it is removed). A
    file's name carries its size (:func:`store`): a file of another size (cut short by a full disk, or damaged)
    is removed unread, so MuJoCo never reads it (it would log a warning into a ``MUJOCO_LOG.TXT`` in the
    current folder)."""
    from retarget.io.mjcf import mujoco_warnings

    where = folder()
    if key is None or where is None:
        return None
    for path in where.glob(f"{key}-*{SUFFIX}"):
        size = path.name[len(key) + 1 : -len(SUFFIX)]
        try:
            whole = size.isdigit() and path.stat().st_size == int(size)
            with mujoco_warnings(mujoco):  # a damaged file of the right size: no MuJoCo warning, no MUJOCO_LOG.TXT
                model = mujoco.MjModel.from_binary_path(str(path)) if whole else None
        except Exception:  # noqa: BLE001 - a foreign file: compiled from the model's files instead
            model = None
        if model is None:
            try:
                path.unlink(missing_ok=True)
            except OSError:
                pass
            continue
        try:
            os.utime(path)  # used now: the last to be removed
        except OSError:
            pass
        return model
    return None


def store(mujoco, model, key: str | None) -> None:
    """Save ``model`` under ``key`` (atomically), then keep the folder under :data:`MAX_BYTES`."""
    from retarget.errors import RetargetError
    from retarget.io.mjcf import mujoco_warnings
    from retarget.outputs import remove_leftovers, staging

    where = folder()
    if key is None or where is None:
        return
    size = int(mujoco.mj_sizeModel(model))
    path = where / f"{key}-{size}{SUFFIX}"
    try:
        where.mkdir(parents=True, exist_ok=True)
        remove_leftovers(path)  # a killed writer's partial file of this model
        with staging(path) as tmp:  # MuJoCo writes a temporary sibling, renamed over the name when complete
            with mujoco_warnings(mujoco):  # a full disk: no MuJoCo warning, no MUJOCO_LOG.TXT in the current folder
                mujoco.mj_saveModel(model, str(tmp), None)
            if os.path.getsize(tmp) != size:  # cut short (a full disk): not kept
                raise OSError(f"{tmp}: {os.path.getsize(tmp)} bytes written of {size}")
        _bound(where, keep=path)
    except (OSError, ValueError, RetargetError, mujoco.FatalError):  # a full or read-only disk: not kept
        return


def _bound(where: Path, keep: Path) -> None:
    """Remove the least recently used models until the folder's models take at most :data:`MAX_BYTES`
    (``keep``, the one just saved, stays even when it alone is larger)."""
    files = []
    for p in where.glob("*" + SUFFIX):
        if p.name.startswith("."):  # another process's file being written (retarget.outputs.partial_path)
            continue
        try:
            st = p.stat()
        except OSError:
            continue
        files.append((st.st_mtime, st.st_size, p))
    total = sum(size for _, size, _ in files)
    for _, size, p in sorted(files):
        if total <= MAX_BYTES:
            break
        if p == keep:
            continue
        p.unlink(missing_ok=True)
        total -= size
