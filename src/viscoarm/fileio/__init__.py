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

from ._common import describe_mode
from .inputs import (MAX_JSON_BYTES, MAX_TOML_BYTES, is_existing_file, read_input_bytes,
                     read_input_text, read_toml_source, require_file)
from .outputs import (LOCK_NAME, atomic_write_bytes, atomic_write_json, atomic_write_text,
                      check_output_path, create_new_file, folder_lock, free_name)
from .values import finite, jsonable

__all__ = ["MAX_JSON_BYTES", "MAX_TOML_BYTES", "LOCK_NAME", "describe_mode", "is_existing_file",
           "require_file", "read_input_bytes", "read_input_text", "read_toml_source",
           "check_output_path", "atomic_write_bytes", "atomic_write_text", "atomic_write_json",
           "create_new_file", "free_name", "folder_lock", "finite", "jsonable"]
