"""The ``[identified]`` table of a parameter file: which fields were identified, and how well.

Written by ``viscoarm identify`` (:mod:`viscoarm.identification.preset`); the loader accepts it
and checks it, so that "identified" in a file always means what it says:

- a key ``"arm.FIELD"`` or ``"equipment.FIELD"`` (a real field) holds a table with ``value``
  (the same shape as the field, and equal to the value the file gives that field) and
  ``std_error`` (same shape, finite, >= 0) in the field's unit;
- ``method`` (a string), ``notes`` (a list of strings);
- ``voltage_level``: a table of the identification's scale-free quantities, each with a finite
  ``value`` and ``std_error`` (documented in :mod:`viscoarm.identification.regressor`).

Anything else is a one-line :class:`~viscoarm.errors.ParameterError`. The table describes the
numbers; it never changes them.
"""
from __future__ import annotations

import dataclasses
import math

from ..errors import ParameterError

_META = ("method", "notes", "voltage_level")


def _numbers(where: str, v, n: int | None):
    vals = v if isinstance(v, list) else [v]
    if n is not None and len(vals) != n or (n is None and isinstance(v, list)):
        shape = "a number" if n is None else f"a list of {n} numbers (joint 1, joint 2)"
        raise ParameterError(f"{where}: expected {shape}, got {v!r}")
    out = []
    for x in vals:
        ok = isinstance(x, (int, float)) and not isinstance(x, bool)
        try:
            ok = ok and math.isfinite(float(x))
        except OverflowError:
            ok = False
        if not ok:
            raise ParameterError(f"{where}: expected a finite number, got {x!r}")
        out.append(float(x))
    return out


def check_identified(table, params, origin: str) -> None:
    """Check an ``[identified]`` table against the parameter set ``params`` it came with
    (module docstring); raises :class:`ParameterError` naming the entry."""
    if not isinstance(table, dict):
        raise ParameterError(f"{origin}: [identified]: expected a table, got {table!r}")
    for key, entry in table.items():
        where = f"{origin}: identified.{key}"
        if key == "method":
            if not isinstance(entry, str):
                raise ParameterError(f"{where}: expected a string, got {entry!r}")
            continue
        if key == "notes":
            if not (isinstance(entry, list) and all(isinstance(x, str) for x in entry)):
                raise ParameterError(f"{where}: expected a list of strings, got {entry!r}")
            continue
        if key == "voltage_level":
            if not isinstance(entry, dict):
                raise ParameterError(f"{where}: expected a table of quantities, got {entry!r}")
            for q, d in entry.items():
                _value_entry(f"{where}.{q}", d, None)
            continue
        sec, _, name = key.partition(".")
        obj = getattr(params, sec, None) if sec in ("arm", "equipment") else None
        fields = {f.name: f for f in dataclasses.fields(obj)} if obj is not None else {}
        if name not in fields:
            raise ParameterError(f"{where}: expected a field 'arm.NAME' or 'equipment.NAME', or "
                                 f"one of {', '.join(_META)}, got unknown key {key!r}")
        current = getattr(obj, name)
        n = len(current) if isinstance(current, tuple) else None
        if isinstance(current, str):
            raise ParameterError(f"{where}: expected a numeric field, got the text field {key!r}")
        value, _ = _value_entry(where, entry, n)
        mine = list(current) if n is not None else [current]
        for a, b in zip(value, mine):
            if not math.isclose(a, float(b), rel_tol=1e-9, abs_tol=1e-300):
                raise ParameterError(f"{where}.value: expected the value the file gives {key} "
                                     f"({mine if n else mine[0]!r}), got {entry['value']!r}")


def _value_entry(where: str, entry, n):
    if not isinstance(entry, dict) or set(entry) != {"value", "std_error"}:
        raise ParameterError(f"{where}: expected a table with value and std_error, got "
                             f"{entry!r}")
    value = _numbers(f"{where}.value", entry["value"], n)
    se = _numbers(f"{where}.std_error", entry["std_error"], n)
    if any(x < 0 for x in se):
        raise ParameterError(f"{where}.std_error: expected numbers >= 0, got "
                             f"{entry['std_error']!r}")
    return value, se
