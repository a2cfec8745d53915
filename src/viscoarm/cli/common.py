"""Option parsing helpers shared by the subcommands (one-line errors, exit code 2)."""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import click

from ..errors import ParameterError
from ..fileio import check_output_path, finite


def parse_pair(text: str, what: str, *, positive: bool = False) -> tuple[float, float]:
    """``"0.1"`` -> (0.1, 0.1); ``"0.1,1"`` -> (0.1, 1.0)."""
    try:
        vals = [float(s) for s in str(text).split(",")]
    except ValueError:
        vals = []
    if len(vals) == 1:
        vals = vals * 2
    if len(vals) != 2 or not all(math.isfinite(v) for v in vals) or (
            positive and not all(v > 0 for v in vals)):
        kind = "a positive number" if positive else "a number"
        raise ParameterError(f"{what}: expected {kind} or two 'link1,link2', got {text!r}")
    return vals[0], vals[1]


def load_preset(preset):
    """``--preset``: a shipped preset or a TOML file, its numbers validated
    (:func:`viscoarm.params.load_params`) and its models buildable
    (:func:`viscoarm.dynamics.validation.check_arm`); a one-line error otherwise."""
    from ..dynamics.validation import check_arm
    from ..params import load_params
    return check_arm(load_params(preset))


def load_trajectory(path, params):
    """The default reach, or a validated trajectory CSV (columns t, theta1, theta2)."""
    from ..trajectories import default_trajectory, load_trajectory_csv
    if path is None:
        return default_trajectory(params)
    return load_trajectory_csv(path, params)


def check_out_file(path: str | None, what: str = "--out", derived=None) -> Path | None:
    """Check an output path before any work is done: it must not be an existing folder, its
    nearest existing folder must be writable, and neither it nor the files derived from it
    (``derived(path)``, e.g. :meth:`viscoarm.loop.run.Run.paths` for a run stem) may be a
    device node, a FIFO, a
    socket or another non-regular file (:func:`viscoarm.fileio.check_output_path`); one line,
    exit code 2, otherwise."""
    if path is None:
        return None
    p = Path(path)
    try:
        if p.is_dir():
            raise ParameterError(f"{what}: expected a file path, got the folder {str(p)!r}")
        # the nearest existing ancestor must be a folder (a file there makes mkdir fail later)
        anc = p.parent
        while not anc.exists() and anc != anc.parent:
            anc = anc.parent
        if anc.exists() and not anc.is_dir():
            raise ParameterError(f"{what}: expected a path in a folder, got {str(p)!r} "
                                 f"({str(anc)!r} is a file)")
        if anc.is_dir() and not os.access(anc, os.W_OK | os.X_OK):
            raise ParameterError(f"{what}: expected a path in a writable folder, got {str(p)!r} "
                                 f"({str(anc)!r} is not writable)")
    except OSError as exc:     # e.g. a name too long for the file system
        raise ParameterError(f"{what}: expected a usable file path, got {str(p)[:200]!r} "
                             f"({exc.strerror or exc.__class__.__name__})") from None
    for q in (derived(p) if derived is not None else (p,)):
        check_output_path(q, what)
    return p


def echo_json(obj) -> None:
    """Print ``obj`` as strict JSON (NaN and inf become null) on stdout."""
    click.echo(json.dumps(finite(obj), indent=2, allow_nan=False, default=str))
