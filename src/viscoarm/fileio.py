"""File input and output shared by every layer of viscoarm: nothing lost, nothing unbounded.

Outputs
-------
Every file viscoarm writes goes through :func:`atomic_write_bytes` (or its text and JSON twins):
the content is written to a temporary file in the destination folder, flushed and fsynced, then
moved over the destination with :func:`os.replace`, so a reader never sees a half-written file
and an interrupted write leaves the old file (or none) in place. Before anything is written,
:func:`check_output_path` refuses a destination that exists and is not a regular file (a
directory, a device node such as ``/dev/full``, a FIFO, a socket, a symbolic link to one of
those or to nothing): such a path is never replaced. A symbolic link to a regular file is
followed (the file it points to is replaced). Every operating-system error on the way
(permission, read-only file system, disk full, name too long) becomes an
:class:`~viscoarm.errors.OutputError`: one line, exit code 2, the previous file intact.
:func:`create_new_file` makes a file that must not replace anything (tick logs),
:func:`free_name` finds a numbered name beside a taken one, :func:`folder_lock` keeps a second
study out of a busy output folder.

Inputs
------
Every loader reads its file through :func:`read_input_bytes` / :func:`read_input_text`: the path
must name a regular file (checked with ``stat`` before opening, so a FIFO or ``/dev/zero`` is
refused at once instead of blocking or growing), its size and line count must be within the
loader's documented limits (checked before any parsing), and the read itself stops one byte
past the limit (a file that grows while read is refused too).
"""
from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import stat
import tempfile
import time
from pathlib import Path

from .errors import InputFileError, OutputError

#: Largest TOML input (presets, parameter files, viscoelasticity entries, Monte Carlo
#: configurations) [bytes]. Assumed: the shipped ones are under 4 kB.
MAX_TOML_BYTES = 1 << 20
#: Largest JSON sidecar or metadata input [bytes] (assumed; the largest written is ~50 kB).
MAX_JSON_BYTES = 16 << 20
#: Name of the lock file :func:`folder_lock` keeps in a locked folder.
LOCK_NAME = ".viscoarm.lock"


# ------------------------------------------------------------------------------ what is there
_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"),
          (stat.S_ISSOCK, "a socket"), (stat.S_ISLNK, "a symbolic link"),
          (stat.S_ISREG, "a regular file"))


def describe_mode(mode: int) -> str:
    """What a ``st_mode`` is, for messages: ``"a directory"``, ``"a FIFO"``, ..."""
    for test, text in _KINDS:
        if test(mode):
            return text
    return "a special file"


def _os_text(exc: BaseException) -> str:
    """``"PermissionError: Permission denied"`` (one line) of an OS error."""
    detail = getattr(exc, "strerror", None) or str(exc) or "no detail"
    return f"{exc.__class__.__name__}: {detail}"


def _short(path) -> str:
    return repr(str(path)[:200])


def _bytes(n: int) -> str:
    for unit, size in (("GiB", 1 << 30), ("MiB", 1 << 20), ("kiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.4g} {unit}"
    return f"{n} bytes"


# ------------------------------------------------------------------------------ outputs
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
        raise OutputError(f"{what}: expected a path in a folder, got {_short(p)} (a parent is a "
                          f"file)") from None
    except (OSError, ValueError) as exc:
        raise OutputError(f"{what}: expected a usable file path, got {_short(p)} "
                          f"({_os_text(exc)})") from None
    if st is None:
        try:
            if os.path.islink(p):
                raise OutputError(f"{what}: expected a regular file or a new file name, got "
                                  f"{_short(p)} (a symbolic link to nothing)")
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
                raise OutputError(f"{what}: expected a usable file path, got {_short(p)} "
                                  f"({_os_text(exc)})") from None
            if not stat.S_ISDIR(ast.st_mode):
                raise OutputError(f"{what}: expected a path in a folder, got {_short(p)} "
                                  f"({_short(anc)} is {describe_mode(ast.st_mode)})")
            break
        return p
    if not stat.S_ISREG(st.st_mode):
        link = " (through a symbolic link)" if os.path.islink(p) else ""
        raise OutputError(f"{what}: expected a regular file or a new file name, got {_short(p)}, "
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
    folder = path.parent if str(path.parent) else Path(".")
    try:
        if make_parents:
            folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.name[:200]}.", suffix=".tmp")
    except (OSError, ValueError) as exc:
        raise OutputError(f"{what}: expected a writable folder for {_short(path)}, got "
                          f"{_os_text(exc)}") from None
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
            raise OutputError(f"{what}: expected {_short(path)} written, got {_os_text(exc)} "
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
                        f"replaced), got the existing {_short(path)}")
    if os.path.lexists(path):
        raise taken
    folder = path.parent if str(path.parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.name[:200]}.", suffix=".tmp")
    except (OSError, ValueError) as exc:
        raise OutputError(f"{what}: expected a writable folder for {_short(path)}, got "
                          f"{_os_text(exc)}") from None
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
        raise OutputError(f"{what}: expected {_short(path)} created, got {_os_text(exc)}") from None
    finally:
        try:
            os.unlink(tmp)
        except OSError:
            pass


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
    raise OutputError(f"output: expected a free numbered name beside {_short(path)}, got "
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
                          f"{_short(folder)} ({_os_text(exc)})") from None
    try:
        try:
            _lock_fd(fd)
        except BlockingIOError:
            try:
                holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "unknown"
            except OSError:
                holder = "unknown"
            raise OutputError(f"{what}: expected a folder no other study is writing, got "
                              f"{_short(folder)} in use ({holder}); wait for it or choose "
                              f"another folder") from None
        except OSError as exc:
            raise OutputError(f"{what}: expected a lockable folder, got {_short(folder)} "
                              f"({_os_text(exc)})") from None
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
def is_existing_file(path) -> bool:
    """True if ``path`` names a regular file (through symbolic links); False for anything else,
    including a path the file system refuses (a name too long, a NUL byte)."""
    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except (OSError, ValueError):
        return False


def require_file(path, what: str, kind: str, error=InputFileError) -> Path:
    """``path`` as a Path if it is an existing regular file, else ``error`` with the one line
    "``what``: expected an existing ``kind`` file, got '<path>'" (plus what is there when it is
    a directory, a device, a FIFO or a socket; a path the file system refuses counts as
    missing)."""
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        mode = None
    if mode is None or not stat.S_ISREG(mode):
        there = "" if mode is None else f" ({describe_mode(mode)})"
        raise error(f"{what}: expected an existing {kind} file, got {_short(path)}{there}")
    return path


def read_input_bytes(path, *, what: str, kind: str, max_bytes: int,
                     error=InputFileError) -> bytes:
    """The bytes of the regular file ``path``, at most ``max_bytes`` of them.

    ``path`` is checked with ``stat`` before it is opened (a directory, device node, FIFO or
    socket is refused at once, without blocking), opened non-blocking, checked again on the
    open descriptor, and read up to ``max_bytes + 1`` bytes: a larger file, or one that grows
    while read, is refused without being read further.

    Parameters
    ----------
    path : str or os.PathLike
    what, kind : str
        How the message names the input and the kind of file expected (``"trajectory file"``,
        ``"CSV"``).
    max_bytes : int
        The loader's documented size limit [bytes].
    error : type
        The exception raised (one line).
    """
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError) as exc:
        raise error(f"{what}: expected an existing, readable {kind} file, got {_short(path)} "
                    f"({exc.__class__.__name__})") from None
    if not stat.S_ISREG(mode):
        raise error(f"{what}: expected an existing, readable {kind} file, got {_short(path)}, "
                    f"which is {describe_mode(mode)} (refused without opening it)")
    limit = f"of at most {_bytes(max_bytes)}"
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) \
        | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise error(f"{what} {path}: expected a readable {kind} file, got {_os_text(exc)}") \
            from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):      # replaced between the two looks
            raise error(f"{what} {path}: expected a regular {kind} file, got "
                        f"{describe_mode(st.st_mode)}")
        if st.st_size > max_bytes:
            raise error(f"{what} {path}: expected a {kind} file {limit}, got "
                        f"{_bytes(st.st_size)} (refused before reading)")
        chunks, n = [], 0
        while n <= max_bytes:
            block = os.read(fd, min(1 << 20, max_bytes + 1 - n))
            if not block:
                break
            chunks.append(block)
            n += len(block)
        if n > max_bytes:
            raise error(f"{what} {path}: expected a {kind} file {limit}, got a larger one "
                        f"(it grew while read)")
        return b"".join(chunks)
    except OSError as exc:
        raise error(f"{what} {path}: expected a readable {kind} file, got {_os_text(exc)}") \
            from None
    finally:
        os.close(fd)


def read_input_text(path, *, what: str, kind: str, max_bytes: int, max_lines: int | None = None,
                    encoding: str = "utf-8", error=InputFileError) -> str:
    """:func:`read_input_bytes` decoded, with at most ``max_lines`` lines (counted as newline
    characters before decoding, so a file of ten million rows is refused without parsing any).

    Raises ``error`` naming the byte offset of undecodable text."""
    data = read_input_bytes(path, what=what, kind=kind, max_bytes=max_bytes, error=error)
    if max_lines is not None:
        n = data.count(b"\n")
        if n > max_lines:
            raise error(f"{what} {path}: expected a {kind} file of at most {max_lines} lines, "
                        f"got {n} (refused before parsing)")
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise error(f"{what} {path}: expected a UTF-8 text {kind} file, got undecodable bytes "
                    f"at byte {exc.start}") from None


def read_toml_source(name_or_path, *, package: str, folder: str, what: str, file_what: str,
                     error=InputFileError) -> tuple[dict, str, Path | None]:
    """The TOML table of a shipped entry (``<package>/<folder>/<name>.toml``) or of a user file
    (read through :func:`read_input_text`, at most :data:`MAX_TOML_BYTES`).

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
        text = read_input_text(path, what=file_what, kind="TOML", max_bytes=MAX_TOML_BYTES,
                               error=error)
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
