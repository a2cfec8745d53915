"""Load and validate parameter sets from presets or user TOML files.

A file has a ``[arm]`` and an ``[equipment]`` table and optional top-level ``sample_time`` and
``name``. With ``base = "paper"`` (or another preset name) at top level, fields not given are taken
from that preset; without ``base`` every field must be present. Unknown fields, wrong types and
out-of-range values are errors that name the field, the expected and the received value.

An optional ``[identified]`` table (written by ``viscoarm identify``) marks fields as identified
with their standard errors; it is checked against the fields it marks
(:mod:`.identified`) and read with :func:`load_identified`. It does not change the parameters.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
from importlib import resources
from pathlib import Path

from ..errors import ParameterError
from ..fileio import read_toml_source
from .identified import check_identified
from .model import ArmParams, EquipmentParams, Params

PRESETS = ("paper", "flexible")
#: Largest number of assumed modes of link 2 accepted (as ``viscoarm simulate --modes``): mode j
#: sits near ((j - 1/2) / 0.597)^2 times the first, so 8 modes already need a ~100 kHz
#: integration step; more would only exhaust memory or time (assumed limit).
MAX_MODES = 8
#: Accepted controller sample time [s] (as ``viscoarm simulate --dt``): below 1e-5 s a 6 s run
#: needs more than 6e5 ticks per trajectory array, above 1 s no reach is resolved (assumed).
SAMPLE_TIME_RANGE = (1e-5, 1.0)
#: Largest DA resolution accepted [bit]: real DA boards have at most 24 bits, and 2^bits must stay
#: a float (assumed limit).
MAX_DA_BITS = 32
#: Largest magnitude of any numeric parameter [its unit]: no physical value of a two-link arm in
#: SI units comes near it (the largest shipped is a density, 8030 kg/m^3); beyond it the
#: model's products (an inertia is mu L^3) overflow a float, so it is a typo, refused.
MAX_MAGNITUDE = 1e12
#: Smallest magnitude of a non-zero numeric parameter [its unit], for the same reason (the
#: smallest shipped non-zero value is 8.7e-9, an inertia; a link of 1e-300 m overflows its
#: modal analysis).
MIN_MAGNITUDE = 1e-12
_SECTIONS = {"arm": ArmParams, "equipment": EquipmentParams}


def list_presets() -> list[str]:
    """Names of the shipped presets."""
    return sorted(p.name[:-5] for p in resources.files(__package__).joinpath("presets").iterdir()
                  if p.name.endswith(".toml"))


def _check_value(where: str, f: dataclasses.Field, value):
    md = f.metadata
    check = md.get("check", "positive")
    is_tuple = isinstance(f.default, tuple)
    want_int = check.startswith("int")
    if f.type in ("str",) or isinstance(f.default, str):
        if not isinstance(value, str):
            raise ParameterError(f"{where}: expected a string, got {value!r}")
        if check == "choice" and value not in md["choices"]:
            raise ParameterError(f"{where}: expected one of {', '.join(md['choices'])}, got {value!r}")
        return value
    items = value if is_tuple else [value]
    if is_tuple:
        if not isinstance(value, (list, tuple)) or len(value) != len(f.default):
            raise ParameterError(
                f"{where}: expected a list of {len(f.default)} numbers (joint 1, joint 2), got {value!r}")
    out = []
    for v in items:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            kind = "an integer" if want_int else "a number"
            raise ParameterError(f"{where}: expected {kind} [{md.get('unit', '')}], got {v!r}")
        if want_int and not (isinstance(v, int) or float(v).is_integer()):
            raise ParameterError(f"{where}: expected an integer, got {v!r}")
        if want_int and abs(v) >= 2**31:     # counts and bits are 32-bit on the wire and in numpy
            raise ParameterError(f"{where}: expected an integer below 2^31, got {v!r}")
        try:
            float(v)
        except OverflowError:                 # a TOML integer of more than ~308 digits
            raise ParameterError(f"{where}: expected a finite number, got an integer of "
                                 f"{len(str(abs(v)))} digits") from None
        if not math.isfinite(v):
            raise ParameterError(f"{where}: expected a finite number, got {v!r}")
        if abs(v) > MAX_MAGNITUDE or 0 < abs(v) < MIN_MAGNITUDE:
            raise ParameterError(f"{where}: expected 0 or a number of magnitude in "
                                 f"[{MIN_MAGNITUDE:g}, {MAX_MAGNITUDE:g}] [{md.get('unit', '')}], "
                                 f"got {v!r}")
        if check == "positive" and not v > 0:
            raise ParameterError(f"{where}: expected a positive number [{md['unit']}], got {v!r}")
        if check == "nonnegative" and v < 0:
            raise ParameterError(f"{where}: expected a number >= 0 [{md['unit']}], got {v!r}")
        if check == "nonpositive" and v > 0:
            raise ParameterError(f"{where}: expected a number <= 0 [{md['unit']}], got {v!r}")
        if check.startswith("int>="):
            lo = int(check[5:])
            if v < lo:
                raise ParameterError(f"{where}: expected an integer >= {lo}, got {v!r}")
        out.append(int(v) if want_int else float(v))
    return tuple(out) if is_tuple else out[0]


def params_from_dict(data: dict, origin: str = "parameters", base: Params | None = None) -> Params:
    """Build a validated :class:`Params` from a nested dict (as read from TOML).

    Parameters
    ----------
    data : dict
        ``{"arm": {...}, "equipment": {...}, "sample_time": ..., "name": ...}``.
    origin : str
        Name of the source shown in error messages.
    base : Params, optional
        Fields missing from ``data`` are taken from ``base``; without it they are errors.
    """
    if not isinstance(data, dict):
        raise ParameterError(f"{origin}: expected a table of parameters, got {type(data).__name__}")
    allowed = {"arm", "equipment", "sample_time", "name", "base", "description", "identified"}
    for key in data:
        if key not in allowed:
            raise ParameterError(f"{origin}: {key}: expected a top-level key among "
                                 f"{', '.join(sorted(allowed))}, got unknown key {key!r}")
    sections = {}
    for sec, cls in _SECTIONS.items():
        given = data.get(sec)
        if given is None and base is None:
            raise ParameterError(f"{origin}: [{sec}]: expected a table of {cls.__name__} fields "
                                 f"(or a top-level base = \"paper\"), got no [{sec}] table")
        given = {} if given is None else given
        if not isinstance(given, dict):
            raise ParameterError(f"{origin}: [{sec}]: expected a table, got {given!r}")
        names = [f.name for f in dataclasses.fields(cls)]
        for key in given:
            if key not in names:
                close = difflib.get_close_matches(key, names, n=1)
                hint = f"a field of {cls.__name__}" + (f" (did you mean {close[0]!r}?)"
                                                       if close else "")
                raise ParameterError(f"{origin}: {sec}.{key}: expected {hint}, got unknown "
                                     f"field {key!r}")
        kwargs = {}
        for f in dataclasses.fields(cls):
            where = f"{origin}: {sec}.{f.name}"
            if f.name in given:
                kwargs[f.name] = _check_value(where, f, given[f.name])
            elif base is not None:
                kwargs[f.name] = getattr(getattr(base, sec), f.name)
            elif f.metadata.get("optional"):
                kwargs[f.name] = f.default
            else:
                raise ParameterError(f"{where}: expected a value [{f.metadata.get('unit', '')}] "
                                     f"(or a top-level base preset), got a missing field")
        sections[sec] = cls(**kwargs)
    st_field = next(f for f in dataclasses.fields(Params) if f.name == "sample_time")
    if "sample_time" in data:
        sample_time = _check_value(f"{origin}: sample_time", st_field, data["sample_time"])
    elif base is not None:
        sample_time = base.sample_time
    else:
        raise ParameterError(f"{origin}: sample_time: expected a value [s] (or a top-level "
                             f"base preset), got a missing field")
    name = data.get("name", origin)
    if not isinstance(name, str):
        raise ParameterError(f"{origin}: name: expected a string, got {name!r}")
    lo, hi = SAMPLE_TIME_RANGE
    if not lo <= sample_time <= hi:
        raise ParameterError(f"{origin}: sample_time: expected a time in [{lo:g}, {hi:g}] s, got "
                             f"{sample_time!r}")
    if sections["equipment"].da_bits > MAX_DA_BITS:
        raise ParameterError(f"{origin}: equipment.da_bits: expected an integer in [1, "
                             f"{MAX_DA_BITS}] [bit], got {sections['equipment'].da_bits!r}")
    if sections["arm"].n_modes > MAX_MODES:
        raise ParameterError(f"{origin}: arm.n_modes: expected an integer in [0, {MAX_MODES}], got "
                             f"{sections['arm'].n_modes!r}")
    p = Params(name=name, sample_time=sample_time, **sections)
    for j in range(2):
        if p.arm.q_min[j] >= p.arm.q_max[j]:
            raise ParameterError(f"{origin}: arm.q_min[{j}]: expected < q_max[{j}] = "
                                 f"{p.arm.q_max[j]}, got {p.arm.q_min[j]}")
    if p.arm.mode_shape == "clamped-mass" and p.arm.tip_mass <= 0 and p.arm.n_modes > 0:
        raise ParameterError(f"{origin}: arm.tip_mass: expected > 0 with mode_shape "
                             f"'clamped-mass', got {p.arm.tip_mass}")
    if "identified" in data:
        check_identified(data["identified"], p, origin)
    return p


def load_params(name_or_path: str | Path = "paper") -> Params:
    """Load a shipped preset (``"paper"``, ``"flexible"``) or a user TOML file, validated.

    Parameters
    ----------
    name_or_path : str or Path
        Preset name, or path of a ``.toml`` file.

    Raises
    ------
    ParameterError
        With a one-line message naming the field, the expected and the received value.

    Examples
    --------
    >>> from viscoarm.params import load_params
    >>> p = load_params("paper")
    >>> p.arm.EI2, p.sample_time                 # N m^2 (paper Table 2), s
    (359.0, 0.01)
    >>> load_params("paper").replace(**{"arm.EI2": 0.359}).arm.EI2
    0.359
    """
    text_name = str(name_or_path)
    data, origin, path = read_toml_source(text_name, package=__package__, folder="presets",
                                          what="preset", file_what="parameter file",
                                          error=ParameterError)
    if path is None:
        origin = text_name
    return _from_table(data, origin, text_name)


def load_params_text(text: str, origin: str = "parameters") -> Params:
    """Load a parameter set from TOML text, as :func:`load_params` loads a file (``base``
    presets, validation, the ``[identified]`` table); ``origin`` names it in messages."""
    import tomllib
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError) as exc:
        raise ParameterError(f"{origin}: expected valid TOML, got a syntax error ({exc})") from None
    return _from_table(data, origin, origin)


def load_identified(name_or_path) -> dict:
    """The ``[identified]`` table of a parameter file, checked against its fields (empty for
    a file without one): ``{"arm.m_e": {"value": ..., "std_error": ...}, ...}`` plus
    ``method``, ``notes`` and ``voltage_level`` when present."""
    text_name = str(name_or_path)
    data, origin, path = read_toml_source(text_name, package=__package__, folder="presets",
                                          what="preset", file_what="parameter file",
                                          error=ParameterError)
    _from_table(data, origin if path is not None else text_name, text_name)   # validates it
    return dict(data.get("identified", {}))


def _from_table(data: dict, origin: str, text_name: str) -> Params:
    base = None
    if "base" in data:
        b = data["base"]
        # only shipped presets can be bases: no search path questions, no cycles
        presets = list_presets()
        if not isinstance(b, str) or b not in presets or b == text_name:
            raise ParameterError(f"{origin}: base: expected a preset name "
                                 f"({', '.join(p for p in presets if p != text_name)}), "
                                 f"got {b!r}")
        base = load_params(b)
    params = params_from_dict(data, origin=origin, base=base)
    if "name" not in data:
        params = dataclasses.replace(params, name=origin if base is None else text_name)
    return params
