"""Outputs: atomic writers that never replace what is not a regular file, exclusive creation,
numbered names and the folder lock (see :mod:`viscoarm.fileio`)."""
from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
import tempfile
import time
from pathlib import Path

from ..errors import OutputError
from ._common import describe_mode, os_text, short
from .values import jsonable

#: Name of the lock file :func:`folder_lock` keeps in a locked folder.
LOCK_NAME = ".viscoarm.lock"


def check_output_path(path, what: str = "output") -> Path:
    """The path to write for ``path``, or an :class:`OutputError` if writing there would destroy
    something viscoarm does not replace.

    Refused (one line naming ``what``, the path and what is there): an existing directory,
    device node, FIFO, socket or other non-regular file, also behind a symbolic link; a dangling
    symbolic link; a path under a regular file; a path the file system refuses (a name too long,
    a NUL byte). A missing file is fine (its missing folders are created by the writers); a
    symbolic link to a regular file is resolved to that file.

    Parameters
    ----------
    path : str or os.PathLike
    what : str
        How the message names the output (``"--out"``, ``"tick log"``).

    Returns
    -------
    pathlib.Path
        ``path``, or the regular file a symbolic link points to.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        raise OutputError(f"{what}: expected a path in a folder, got {short(p)} (a parent is a "
                          f"file)") from None
    except (OSError, ValueError) as exc:
        raise OutputError(f"{what}: expected a usable file path, got {short(p)} "
                          f"({os_text(exc)})") from None
    if st is None:
        try:
            if os.path.islink(p):
                raise OutputError(f"{what}: expected a regular file or a new file name, got "
                                  f"{short(p)} (a symbolic link to nothing)")
        except (OSError, ValueError):
            pass
        anc = p.parent
        while True:      # the nearest existing ancestor must be a folder
            try:
                ast = os.stat(anc)
            except FileNotFoundError:
                if anc == anc.parent:
                    break
                anc = anc.parent
                continue
            except (OSError, ValueError) as exc:
                raise OutputError(f"{what}: expected a usable file path, got {short(p)} "
                                  f"({os_text(exc)})") from None
            if not stat.S_ISDIR(ast.st_mode):
                raise OutputError(f"{what}: expected a path in a folder, got {short(p)} "
                                  f"({short(anc)} is {describe_mode(ast.st_mode)})")
            break
        return p
    if not stat.S_ISREG(st.st_mode):
        link = " (through a symbolic link)" if os.path.islink(p) else ""
        raise OutputError(f"{what}: expected a regular file or a new file name, got {short(p)}, "
                          f"which is {describe_mode(st.st_mode)}{link}; it is left untouched")
    if os.path.islink(p):
        return Path(os.path.realpath(p))
    return p


def atomic_write_bytes(path, data: bytes, *, make_parents: bool = True,
                       what: str = "output") -> Path:
    """Write ``data`` to ``path`` atomically; returns the path written.

    Parameters
    ----------
    path : str or os.PathLike
        Destination file (checked by :func:`check_output_path`).
    data : bytes
        The complete file content.
    make_parents : bool
        Create missing parent folders (otherwise the folder must exist).
    what : str
        How errors name the output.

    Raises
    ------
    OutputError
        The destination is refused (:func:`check_output_path`) or the operating system refused
        a step (folder creation, temporary file, write, fsync, rename); the destination is then
        unchanged and no temporary file is left.
    """
    path = check_output_path(path, what)
    fd, tmp = _temp_beside(path, what, make_parents)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError) and not isinstance(exc, OutputError):
            raise OutputError(f"{what}: expected {short(path)} written, got {os_text(exc)} "
                              f"(the previous file, if any, is unchanged)") from None
        raise
    return path


def atomic_write_text(path, text: str, *, make_parents: bool = True,
                      what: str = "output") -> Path:
    """UTF-8 text twin of :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode("utf-8"), make_parents=make_parents, what=what)


def atomic_write_json(path, obj, *, what: str = "output") -> Path:
    """JSON (indent 2) written atomically; numpy arrays and scalars become lists and numbers."""
    return atomic_write_text(path, json.dumps(obj, indent=2, default=jsonable) + "\n", what=what)


def create_new_file(path, data: bytes, *, what: str = "output") -> int:
    """Create ``path`` holding ``data`` (fsynced) without ever replacing an existing file, and
    return a write descriptor on it opened with ``O_APPEND``.

    The content goes to a temporary file first, which is then hard-linked to ``path`` (the link
    fails if the name is taken, whatever races); on a file system without hard links the file is
    created with ``O_EXCL`` and written in one call. Either way, once ``path`` exists it holds
    all of ``data``.

    Raises
    ------
    OutputError
        ``path`` exists (it is left as it is), or the operating system refused a step.
    """
    path = check_output_path(path, what)
    taken = OutputError(f"{what}: expected a new file name (an existing file is never "
                        f"replaced), got the existing {short(path)}")
    if os.path.lexists(path):
        raise taken
    fd, tmp = _temp_beside(path, what, True)
    try:
        try:
            _write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        try:
            os.link(tmp, path)
        except FileExistsError:
            raise taken from None
        except OSError as exc:          # no hard links here: exclusive creation instead
            if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EXDEV,
                                 errno.EMLINK):
                raise
            try:
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:
                raise taken from None
            try:
                _write_all(fd, data)
                os.fsync(fd)
            finally:
                os.close(fd)
        return os.open(path, os.O_WRONLY | os.O_APPEND)
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"{what}: expected {short(path)} created, got {os_text(exc)}") from None
    finally:
        try:
            os.unlink(tmp)
        except OSError:
            pass


def _temp_beside(path: Path, what: str, make_parents: bool):
    """``(fd, name)`` of a new hidden temporary file in ``path``'s folder (made first with
    ``make_parents``), or a one-line :class:`OutputError`."""
    folder = path.parent if str(path.parent) else Path(".")
    try:
        if make_parents:
            folder.mkdir(parents=True, exist_ok=True)
        return tempfile.mkstemp(dir=folder, prefix=f".{path.name[:200]}.", suffix=".tmp")
    except (OSError, ValueError) as exc:
        raise OutputError(f"{what}: expected a writable folder for {short(path)}, got "
                          f"{os_text(exc)}") from None


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def free_name(path) -> Path:
    """``path`` if nothing is there, else the first free numbered name beside it: the number goes
    before the first dot of the name (``run.ticks.jsonl`` -> ``run-2.ticks.jsonl``,
    ``run-3.ticks.jsonl``, ...)."""
    path = Path(path)
    if not os.path.lexists(path):
        return path
    name = path.name
    i = name.find(".", 1)
    stem, ext = (name, "") if i < 0 else (name[:i], name[i:])
    for n in range(2, 100000):
        cand = path.with_name(f"{stem}-{n}{ext}")
        if not os.path.lexists(cand):
            return cand
    raise OutputError(f"output: expected a free numbered name beside {short(path)}, got "
                      f"99999 taken")


@contextlib.contextmanager
def folder_lock(folder, what: str = "--out"):
    """Hold an exclusive lock on ``folder`` (an advisory ``flock`` on ``folder/.viscoarm.lock``)
    while the block runs; the operating system drops it when the process ends, however it ends.

    Raises
    ------
    OutputError
        Another process holds the lock (the message says which, from the lock file), or the
        folder cannot be created or written. Nothing in the folder is changed then.
    """
    folder = Path(folder)
    lock = folder / LOCK_NAME
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o666)
    except (OSError, ValueError) as exc:
        raise OutputError(f"{what}: expected a folder that can be created and written, got "
                          f"{short(folder)} ({os_text(exc)})") from None
    try:
        try:
            _lock_fd(fd)
        except BlockingIOError:
            try:
                holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "unknown"
            except OSError:
                holder = "unknown"
            raise OutputError(f"{what}: expected a folder no other study is writing, got "
                              f"{short(folder)} in use ({holder}); wait for it or choose "
                              f"another folder") from None
        except OSError as exc:
            raise OutputError(f"{what}: expected a lockable folder, got {short(folder)} "
                              f"({os_text(exc)})") from None
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"process {os.getpid()} since "
                          f"{time.strftime('%Y-%m-%dT%H:%M:%S%z')}\n".encode(), 0)
        except OSError:
            pass
        yield lock
    finally:
        os.close(fd)          # closing the descriptor releases the lock


def _lock_fd(fd: int) -> None:
    try:
        import fcntl
    except ImportError:        # Windows
        import msvcrt
        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        except OSError:
            raise BlockingIOError("locked") from None
        return
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)


# ------------------------------------------------------------------------------ inputs
