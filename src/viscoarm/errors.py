"""Errors that reach the user.

Every error caused by user input is a :class:`ViscoarmError`. Its message is one line that
names the input, the expected and the received value; the CLI prints it as
``viscoarm: error: <message>`` and exits with :attr:`ViscoarmError.exit_code` (2 for bad
input), never with a traceback.
"""
from __future__ import annotations


class ViscoarmError(Exception):
    """Base class of user-facing errors (exit code 2: bad input)."""

    exit_code = 2

    def __init__(self, message: str):
        # keep messages on one line whatever the caller passed
        super().__init__(" ".join(str(message).split()))


class ParameterError(ViscoarmError, ValueError):
    """A parameter or preset file is malformed (missing field, wrong type, out of range)."""


class InputFileError(ViscoarmError, ValueError):
    """A data file (trajectory, dataset, log, model) is malformed."""


class OutputError(ViscoarmError, OSError):
    """An output cannot be written where it was asked to go: the path is a directory, a device
    node, a FIFO or a socket, the folder is busy (locked by another study) or not writable, the
    disk is full, a name is too long. Exit code 2; nothing that was there before is changed.

    A subclass of :class:`OSError` too, so that code catching the operating system's error of a
    failed write catches it."""


class SafetyFault(ViscoarmError, RuntimeError):
    """The safety supervisor latched a fault during a run (exit code 3)."""

    exit_code = 3


def expect(condition: bool, what: str, expected: str, received: object,
           error: type[ViscoarmError] = ViscoarmError) -> None:
    """Raise ``error`` with a one-line message unless ``condition`` holds.

    Parameters
    ----------
    condition : bool
        The check that must hold.
    what : str
        The input being checked, e.g. ``"arm.L1"`` or ``"trajectory.csv row 12 column theta1"``.
    expected : str
        Plain description of what was expected, e.g. ``"a positive number"``.
    received : object
        The value that was received (shown with ``repr``).
    """
    if not condition:
        raise error(f"{what}: expected {expected}, got {received!r}")
