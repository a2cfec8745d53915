"""Inputs: bounded reads of regular files only, checked before parsing (see
:mod:`viscoarm.fileio`)."""
from __future__ import annotations

import os
import stat
from pathlib import Path

from ..errors import InputFileError
from ._common import describe_mode, os_text, short, size_text

#: Largest TOML input (presets, parameter files, viscoelasticity entries, Monte Carlo
#: configurations) [bytes]. Assumed: the shipped ones are under 4 kB.
MAX_TOML_BYTES = 1 << 20
#: Largest JSON sidecar or metadata input [bytes] (assumed; the largest written is ~50 kB).
MAX_JSON_BYTES = 16 << 20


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
        raise error(f"{what}: expected an existing {kind} file, got {short(path)}{there}")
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
        raise error(f"{what}: expected an existing, readable {kind} file, got {short(path)} "
                    f"({exc.__class__.__name__})") from None
    if not stat.S_ISREG(mode):
        raise error(f"{what}: expected an existing, readable {kind} file, got {short(path)}, "
                    f"which is {describe_mode(mode)} (refused without opening it)")
    limit = f"of at most {size_text(max_bytes)}"
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) \
        | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise error(f"{what} {path}: expected a readable {kind} file, got {os_text(exc)}") \
            from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):      # replaced between the two looks
            raise error(f"{what} {path}: expected a regular {kind} file, got "
                        f"{describe_mode(st.st_mode)}")
        if st.st_size > max_bytes:
            raise error(f"{what} {path}: expected a {kind} file {limit}, got "
                        f"{size_text(st.st_size)} (refused before reading)")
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
        raise error(f"{what} {path}: expected a readable {kind} file, got {os_text(exc)}") \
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
