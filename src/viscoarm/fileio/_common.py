"""What is at a path, and the pieces of the one-line messages (shared by inputs and outputs)."""
from __future__ import annotations

import stat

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


def os_text(exc: BaseException) -> str:
    """``"PermissionError: Permission denied"`` (one line) of an OS error."""
    detail = getattr(exc, "strerror", None) or str(exc) or "no detail"
    return f"{exc.__class__.__name__}: {detail}"


def short(path) -> str:
    """A path for a message: quoted, at most 200 characters."""
    return repr(str(path)[:200])


def size_text(n: int) -> str:
    """A byte count for a message (``"16 MiB"``)."""
    for unit, size in (("GiB", 1 << 30), ("MiB", 1 << 20), ("kiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.4g} {unit}"
    return f"{n} bytes"
