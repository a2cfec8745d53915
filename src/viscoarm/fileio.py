"""Atomic file writing shared by every output of viscoarm (no half-written files).

A file is written to a temporary file in the destination folder, flushed and fsynced, then moved
over the destination with :func:`os.replace`: a reader never sees a half-written file, and an
interrupted write leaves the old file (or none) in place.
"""
from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

from .errors import InputFileError


def is_existing_file(path) -> bool:
    """``Path(path).is_file()``, False for a path the file system refuses (a name too long,
    a NUL byte) instead of raising."""
    try:
        return Path(path).is_file()
    except (OSError, ValueError):
        return False


def require_file(path, what: str, kind: str, error=InputFileError) -> Path:
    """``path`` as a Path if it is an existing file, else ``error`` with the one line
    "``what``: expected an existing ``kind`` file, got '<path>'" (a path the file system
    refuses, e.g. a name too long, counts as missing)."""
    path = Path(path)
    if not is_existing_file(path):
        raise error(f"{what}: expected an existing {kind} file, got {str(path)[:200]!r}")
    return path


def atomic_write_bytes(path, data: bytes, *, make_parents: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path.

    Parameters
    ----------
    path : str or os.PathLike
        Destination file.
    data : bytes
        The complete file content.
    make_parents : bool
        Create missing parent folders (otherwise the folder must exist).
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if make_parents:
        folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def atomic_write_text(path, text: str, *, make_parents: bool = True) -> Path:
    """UTF-8 text twin of :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode("utf-8"), make_parents=make_parents)


def atomic_write_json(path, obj) -> Path:
    """JSON (indent 2) written atomically; numpy arrays and scalars become lists and numbers."""
    return atomic_write_text(path, json.dumps(obj, indent=2, default=_jsonable) + "\n")


def finite(obj):
    """``obj`` with every non-finite float replaced by None (strict JSON); tuples and numpy
    arrays become lists, numpy scalars Python numbers, dict keys strings."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    import numpy as np
    if isinstance(obj, np.generic):
        return finite(obj.item())
    if isinstance(obj, np.ndarray):
        return finite(obj.tolist())
    return obj


def _jsonable(o):
    import numpy as np
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
