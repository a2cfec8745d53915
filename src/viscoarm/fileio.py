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


def read_toml_source(name_or_path, *, package: str, folder: str, what: str, file_what: str,
                     error=InputFileError) -> tuple[dict, str, Path | None]:
    """The TOML table of a shipped entry (``<package>/<folder>/<name>.toml``) or of a user file.

    A shipped name wins over a same-named file in the working directory; anything ending in
    ``.toml``, or naming an existing path that is not a shipped name, is a user file.

    Parameters
    ----------
    name_or_path : str or os.PathLike
    package, folder : str
        Where the shipped entries live (``importlib.resources``).
    what, file_what : str
        How the errors name a shipped entry and a user file (``"preset"``, ``"parameter file"``).
    error : type
        The exception raised (one line: what was expected, what was received).

    Returns
    -------
    (data, origin, path)
        The parsed table, its name for messages (``name.toml``), and the user file's path (None
        for a shipped entry).
    """
    import tomllib
    from importlib import resources

    shipped_dir = resources.files(package).joinpath(folder)
    names = sorted(p.name[:-5] for p in shipped_dir.iterdir() if p.name.endswith(".toml"))
    text_name = str(name_or_path)
    path = Path(text_name)
    try:
        is_file = text_name.endswith(".toml") or (text_name not in names and path.exists())
    except (OSError, ValueError) as exc:     # e.g. a name too long for the file system
        raise error(f"{what}: expected one of {', '.join(names)} or a .toml file path, got "
                    f"{text_name[:80]!r} ({exc.__class__.__name__})")
    if is_file:
        require_file(path, file_what, ".toml", error)
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise error(f"{file_what} {text_name}: expected a readable UTF-8 TOML file, got "
                        f"{exc.__class__.__name__}")
        origin = path.name
    else:
        if text_name not in names:
            raise error(f"{what}: expected one of {', '.join(names)} or a .toml file path, got "
                        f"{text_name!r}")
        text = shipped_dir.joinpath(f"{text_name}.toml").read_text()
        origin = f"{text_name}.toml"
        path = None
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError) as exc:   # ValueError: int > 4300 digits
        raise error(f"{origin}: expected a valid TOML file, got a syntax error ({exc})")
    return data, origin, path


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
    return atomic_write_text(path, json.dumps(obj, indent=2, default=jsonable) + "\n")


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


def jsonable(o):
    """The ``default`` of :func:`json.dumps` for viscoarm's values: numpy arrays become lists,
    numpy scalars Python numbers, paths strings, dataclasses dicts; anything else is a
    TypeError naming its type."""
    import dataclasses

    import numpy as np
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    if dataclasses.is_dataclass(o) and not isinstance(o, type):
        return dataclasses.asdict(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
