"""Writing an identification: the preset TOML ``--preset`` loads, and a Monte Carlo config.

The preset is ``base = "<preset>"`` plus the identified fields, and an ``[identified]`` table
(read by :func:`viscoarm.params.loader.load_identified`, checked by the loader) that marks each
of them with its standard error::

    base = "paper"
    name = "my_arm"
    [arm]
    m_e = 0.1594
    [equipment]
    deadzone_right = [0.151, 0.272]
    [identified]
    method = "viscoarm identify ..."
    notes = ["...", "..."]
    [identified."arm.m_e"]
    value = 0.1594
    std_error = 0.004
    [identified.voltage_level.A1]       # the scale-free estimates themselves
    value = 0.2827
    std_error = 0.0009

The Monte Carlo configuration draws every identified field around its value with its standard
error (``lognormal`` for positive fields, ``normal`` for the dead-zone breaks), each field
independently: the correlations between the estimates are not kept (the configuration format
has none), which overstates some spreads and understates others.
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from ..params.loader import load_params, load_params_text

#: What ``[identified].method`` says.
METHOD = ("viscoarm identify: voltage-level least squares with the same zero-phase low-pass on "
          "both sides, Newey-West standard errors, delta method to the fields "
          "(docs/IDENTIFICATION.md)")
_SIGNED = {"equipment.deadzone_right", "equipment.deadzone_left"}


def _toml_value(v) -> str:
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"TOML value: expected a finite number, got {v!r}")
        return repr(float(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"TOML value: unsupported {type(v).__name__}")


def _finite_or_zero(x):
    if isinstance(x, (list, tuple)):
        return [(_finite_or_zero(v)) for v in x]
    return float(x) if math.isfinite(x) else 0.0


def preset_text(ident, *, name: str, base_name: str = "paper", notes=()) -> str:
    """The TOML text of the identified preset (module docstring).

    Parameters
    ----------
    ident : Identification
        From :func:`~.identify.identify_records`.
    name : str
        The preset's ``name``.
    base_name : str
        The shipped preset written as ``base``; every field of the identified set that differs
        from it is written (the identified ones, and whatever the starting preset changed).
    notes : sequence of str
        Extra lines for ``[identified].notes``.
    """
    p = ident.params
    shipped = load_params(base_name)
    marked = {k: v for k, v in ident.fields.items()
              if _differs(_field(ident.base, k), _field(p, k))
              or np.any(np.asarray(v[1], float) > 0)}
    v = ident.validation
    lines = ["# Identified by `viscoarm identify` (docs/IDENTIFICATION.md).",
             f"# Logs: {', '.join(ident.sources)}",
             f"# Free-run validation on excitation the fit did not see: NRMSE link 1 "
             f"{100 * v.nrmse[0]:.1f} %, link 2 {100 * v.nrmse[1]:.1f} % "
             f"({v.n_windows} windows of {v.window:g} s).",
             "# The absolute scale of inertia and gain is not identifiable from voltages and",
             "# encoder counts: joint 1's chain gain Kt1 servo_gain1 buffer_gain1 is kept from the",
             "# starting preset and the inertias are scaled so that M / gain is the identified",
             "# one.",
             f"base = {_toml_value(base_name)}", f"name = {_toml_value(name)}",
             "description = " + _toml_value("identified by viscoarm identify from "
                                            + ", ".join(ident.sources)),
             ""]
    for sec in ("arm", "equipment"):
        lines.append(f"[{sec}]")
        obj, ref = getattr(p, sec), getattr(shipped, sec)
        for f in dataclasses.fields(obj):
            new, old = getattr(obj, f.name), getattr(ref, f.name)
            if isinstance(new, str) or f.name == "n_modes":
                if new != old:
                    lines.append(f"{f.name} = {_toml_value(new)}")
                continue
            if _differs(old, new):
                key = f"{sec}.{f.name}"
                why = "" if key in marked else "   # not identified (from the starting preset" + \
                    (", moves with servo_gain: the saturation voltage is kept)"
                     if f.name == "current_limit" else ")")
                lines.append(f"{f.name} = {_toml_value(_plain(new))}{why}")
        lines.append("")
    all_notes = [ident.mode.statement] + list(ident.noise.notes) + list(notes)
    lines += ["[identified]", f"method = {_toml_value(METHOD)}",
              f"notes = {_toml_value([str(n) for n in all_notes])}", ""]
    for key, (value, se) in sorted(marked.items()):
        lines += [f"[identified.{_toml_value(key)}]", f"value = {_toml_value(_plain(value))}",
                  f"std_error = {_toml_value(_finite_or_zero(_plain(se)))}", ""]
    for qname, d in ident.voltage_level().items():
        lines += [f"[identified.voltage_level.{qname}]", f"value = {_toml_value(d['value'])}",
                  f"std_error = {_toml_value(_finite_or_zero(d['std_error']))}", ""]
    text = "\n".join(lines)
    load_params_text(text, origin=name)          # the text must load back, else nothing is written
    return text


def _field(p, key: str):
    sec, f = key.split(".")
    return getattr(getattr(p, sec), f)


def _plain(v):
    if isinstance(v, tuple):
        return [float(x) if not isinstance(x, int) else x for x in v]
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


def _differs(a, b) -> bool:
    return not np.allclose(np.atleast_1d(np.asarray(a, float)), np.atleast_1d(np.asarray(b, float)),
                           rtol=1e-12, atol=0.0)


def montecarlo_text(ident, preset_path) -> str:
    """A Monte Carlo configuration (``viscoarm montecarlo --config``) whose plants are drawn
    around the identified preset at ``preset_path`` with the standard errors (module
    docstring)."""
    p = ident.params
    n_modes = p.arm.n_modes if ident.mode.identified else 0
    lines = ["# Monte Carlo configuration written by `viscoarm identify --montecarlo`:",
             "# each identified field is drawn around its identified value with its standard",
             "# error (lognormal for positive fields, normal for the dead-zone breaks), each",
             "# independently: the correlations between the estimates are not kept.",
             "", "[study]", f"preset = {_toml_value(str(Path(preset_path).resolve()))}",
             f"n_modes = {n_modes}"]
    if n_modes:
        lines.append('integrator = "ros2"   # the flexible arm: the implicit integrator')
    lines.append("")
    for key, (value, se) in sorted(ident.fields.items()):
        v = np.atleast_1d(np.asarray(value, float))
        s = np.nan_to_num(np.atleast_1d(np.asarray(se, float)), nan=0.0)
        if not np.any(s > 0):
            continue
        per_joint = isinstance(value, tuple)
        if key in _SIGNED:
            args = {"std": s}
            dist = "normal"
        else:
            if np.any(v <= 0):
                continue                    # a zero (e.g. no tip mass) has no lognormal spread
            args = {"sigma": s / v}
            dist = "lognormal"
        lines.append(f"[{key}]")
        lines.append(f'dist = "{dist}"')
        for k, a in args.items():
            val = [float(x) for x in a] if per_joint else float(a[0])
            lines.append(f"{k} = {_toml_value(val)}")
        lines.append("")
    return "\n".join(lines)

