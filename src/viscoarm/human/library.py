"""Published joint viscoelasticity of the human arm (paper section 3.1, Figure 6).

Each entry is a TOML file in ``viscoarm/human/data/`` (or a user file of the same form) holding
the joint stiffness ``R`` [N m/rad] and viscosity ``D`` [N m s/rad] of the arm in the horizontal
plane, ``q = (shoulder, elbow)``, with the convention that the arm's restoring torque about its
posture is ``tau = -R dq - D dqd`` (paper eq. 51 uses the same matrices as the feedback
``C(e) = D e_dot + R e``). File form::

    name = "shadmehr1994"
    kind = "published"          # "published", "representative" (assumed) or "user"
    citation = "Shadmehr R, Mussa-Ivaldi FA (1994) ..."
    source = "where the numbers come from and how they were checked"   # optional
    notes = "..."                                                        # optional

    [posture]                   # the posture the values belong to
    unit = "deg"                # "deg" or "rad"
    q = [45.0, 90.0]            # shoulder, elbow

    [R]
    unit = "N m/rad"
    matrix = [[15.0, 6.0], [6.0, 16.0]]

    [D]
    unit = "N m s/rad"
    matrix = [[2.3, 0.9], [0.9, 2.4]]

    [segments]                  # optional; SI units (see viscoarm.human.segments)
    l1 = 0.33 ...

On load each matrix must be 2x2, finite, symmetric (to :data:`SYMMETRY_RTOL`) and positive
definite; otherwise :class:`~viscoarm.errors.ParameterError` names the matrix, the file and
(for definiteness) the eigenvalues.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import ParameterError
from ..fileio import read_toml_source
from .segments import ArmSegments

DEFAULT_ENTRY = "shadmehr1994"
#: Symmetry tolerance: |A - A^T| <= SYMMETRY_RTOL * max|A| (assumed; published matrices are
#: given symmetric to their printed digits, a lab estimate should be symmetrised first).
SYMMETRY_RTOL = 1e-6
UNITS = {"R": "N m/rad", "D": "N m s/rad", "posture": "rad"}
_UNIT_ALIASES = {"R": {"N m/rad", "Nm/rad", "N*m/rad", "N.m/rad"},
                 "D": {"N m s/rad", "Nms/rad", "N*m*s/rad", "N.m.s/rad"}}
_KINDS = ("published", "representative", "user")
_TOP_KEYS = {"name", "kind", "title", "citation", "source", "notes", "posture", "R", "D",
             "segments"}


def _readonly(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Viscoelasticity:
    """Joint stiffness and viscosity of a two-link arm at one posture.

    Attributes
    ----------
    name : str
        Entry name (file stem for shipped entries).
    R : ndarray, shape (2, 2)
        Joint stiffness [N m/rad], symmetric positive definite, read-only.
    D : ndarray, shape (2, 2)
        Joint viscosity [N m s/rad], symmetric positive definite, read-only.
    posture : ndarray, shape (2,) or None
        Posture (shoulder, elbow) the values belong to [rad]; None if not known.
    citation : str
        Where the values were published (or "user-supplied").
    segments : dict or None
        Segment data ``{"l1", "l2", "m1", "m2", "I1", "I2", "lc1", "lc2"}`` in SI units
        (see :mod:`viscoarm.human.segments`), None if not published.
    units : dict
        ``{"R": "N m/rad", "D": "N m s/rad", "posture": "rad"}``.
    kind : str
        ``"published"``, ``"representative"`` (assumed numbers) or ``"user"``.
    source : str
        How the numbers were obtained / checked.
    notes : str
    """

    name: str
    R: np.ndarray
    D: np.ndarray
    posture: np.ndarray | None
    citation: str
    segments: dict | None = None
    units: dict = field(default_factory=lambda: dict(UNITS))
    kind: str = "user"
    source: str = ""
    notes: str = ""

    def __post_init__(self):
        object.__setattr__(self, "R", _readonly(self.R))
        object.__setattr__(self, "D", _readonly(self.D))
        if self.posture is not None:
            object.__setattr__(self, "posture", _readonly(self.posture))

    @property
    def arm(self) -> ArmSegments | None:
        """The segment data as :class:`ArmSegments` (None without segments)."""
        return None if self.segments is None else ArmSegments(**self.segments)

    def to_dict(self) -> dict:
        """JSON-serialisable dict (matrices as nested lists, posture in rad)."""
        return {"name": self.name, "kind": self.kind, "citation": self.citation,
                "source": self.source, "notes": self.notes, "units": dict(self.units),
                "posture_rad": None if self.posture is None else self.posture.tolist(),
                "posture_deg": None if self.posture is None else np.degrees(self.posture).tolist(),
                "R": self.R.tolist(), "D": self.D.tolist(), "segments": self.segments}


def check_matrix(A, what: str, unit: str) -> np.ndarray:
    """Validate a 2x2 symmetric positive definite matrix.

    Parameters
    ----------
    A : array_like
        The matrix (nested lists or array).
    what : str
        Name shown in errors, e.g. ``"R in user.toml"``.
    unit : str
        Unit shown in errors, e.g. ``"N m/rad"``.

    Returns
    -------
    ndarray, shape (2, 2)
        ``A`` as float, symmetrised exactly (``(A + A^T)/2``).

    Raises
    ------
    ParameterError
        Not 2x2 or not numeric, not finite, not symmetric, not positive definite (the message
        gives the eigenvalues).
    """
    try:
        a = np.array(A, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"{what}: expected a 2x2 matrix of numbers [{unit}], got {A!r}")
    if a.shape != (2, 2):
        raise ParameterError(f"{what}: expected a 2x2 matrix [{unit}], got shape {a.shape}: "
                             f"{np.asarray(A, dtype=object).tolist()!r}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{what}: expected finite entries [{unit}], got {a.tolist()!r}")
    scale = max(float(np.max(np.abs(a))), np.finfo(float).tiny)
    if abs(a[0, 1] - a[1, 0]) > SYMMETRY_RTOL * scale:
        raise ParameterError(f"{what}: expected a symmetric matrix (A12 = A21 within "
                             f"{SYMMETRY_RTOL:g} relative) [{unit}], got A12 = {a[0, 1]:g}, "
                             f"A21 = {a[1, 0]:g}")
    a = 0.5 * (a + a.T)
    ev = np.linalg.eigvalsh(a)
    if not ev[0] > 0:
        raise ParameterError(f"{what}: expected a positive definite matrix [{unit}], got "
                             f"eigenvalues ({ev[0]:.6g}, {ev[1]:.6g}) of {a.tolist()!r}")
    return a


def _check_posture(q, what: str) -> np.ndarray:
    try:
        p = np.array(q, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"{what}: expected 2 numbers (shoulder, elbow), got {q!r}")
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise ParameterError(f"{what}: expected 2 finite numbers (shoulder, elbow) [rad], got {q!r}")
    return p


def viscoelasticity_from_matrices(R, D, name: str = "user", *, posture=None, segments=None,
                                  citation: str = "user-supplied", kind: str = "user",
                                  source: str = "", notes: str = "") -> Viscoelasticity:
    """A validated :class:`Viscoelasticity` from matrices given directly.

    Parameters
    ----------
    R : array_like, shape (2, 2)
        Joint stiffness [N m/rad], symmetric positive definite.
    D : array_like, shape (2, 2)
        Joint viscosity [N m s/rad], symmetric positive definite.
    name : str
    posture : array_like, shape (2,), optional
        Posture [rad] the values belong to (needed to scale human values to the robot).
    segments : dict or ArmSegments, optional
        Arm segment data in SI units (needed to scale human values to the robot).
    citation, kind, source, notes : str

    Raises
    ------
    ParameterError
        If a matrix is not 2x2, not finite, not symmetric or not positive definite.
    """
    if kind not in _KINDS:
        raise ParameterError(f"{name}: kind: expected one of {', '.join(_KINDS)}, got {kind!r}")
    Rm = check_matrix(R, f"R of {name}", UNITS["R"])
    Dm = check_matrix(D, f"D of {name}", UNITS["D"])
    q = None if posture is None else _check_posture(posture, f"posture of {name}")
    seg = None
    if segments is not None:
        seg = (segments if isinstance(segments, ArmSegments)
               else ArmSegments.from_mapping(dict(segments), f"segments of {name}")).to_dict()
    return Viscoelasticity(name=name, R=Rm, D=Dm, posture=q, citation=citation, segments=seg,
                           kind=kind, source=source, notes=notes)


def list_entries() -> list[str]:
    """Names of the shipped entries (file stems in ``viscoarm/human/data``)."""
    d = resources.files(__package__).joinpath("data")
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def _no_extra_keys(tab: dict, table: str, allowed: tuple, origin: str) -> None:
    """A misspelt key inside a table (``[R] matix = ...``) is an error, not silently ignored."""
    extra = sorted(set(tab) - set(allowed))
    if extra:
        raise ParameterError(f"{origin}: [{table}] unknown key {extra[0]!r}; expected only "
                             f"{', '.join(allowed)}")


def _matrix_table(data: dict, key: str, origin: str) -> np.ndarray:
    tab = data.get(key)
    if tab is None:
        raise ParameterError(f"{origin}: missing table [{key}] (expected unit = "
                             f"\"{UNITS[key]}\" and matrix = [[.., ..], [.., ..]])")
    if not isinstance(tab, dict) or "matrix" not in tab:
        raise ParameterError(f"{origin}: [{key}] expected a table with 'unit' and 'matrix', "
                             f"got {tab!r}")
    _no_extra_keys(tab, key, ("unit", "matrix"), origin)
    unit = tab.get("unit")
    if unit not in _UNIT_ALIASES[key]:
        raise ParameterError(f"{origin}: {key}.unit: expected \"{UNITS[key]}\", got {unit!r}")
    return check_matrix(tab["matrix"], f"{key} in {origin}", UNITS[key])


def viscoelasticity_from_dict(data: dict, origin: str = "entry") -> Viscoelasticity:
    """Build a validated :class:`Viscoelasticity` from a dict of the file form (module doc)."""
    if not isinstance(data, dict):
        raise ParameterError(f"{origin}: expected a table, got {type(data).__name__}")
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ParameterError(f"{origin}: unknown key {unknown[0]!r}; expected one of "
                             f"{', '.join(sorted(_TOP_KEYS))}")
    for key in ("name", "kind", "title", "citation", "source", "notes"):
        if key in data and not isinstance(data[key], str):
            raise ParameterError(f"{origin}: {key}: expected a string, got {data[key]!r}")
    if "citation" not in data:
        raise ParameterError(f"{origin}: missing key 'citation' (expected a string saying where "
                             "the values come from)")
    R = _matrix_table(data, "R", origin)
    D = _matrix_table(data, "D", origin)
    posture = None
    if "posture" in data:
        pt = data["posture"]
        if not isinstance(pt, dict) or "q" not in pt:
            raise ParameterError(f"{origin}: [posture] expected a table with 'unit' and 'q', got {pt!r}")
        _no_extra_keys(pt, "posture", ("unit", "q"), origin)
        unit = pt.get("unit")
        if unit not in ("deg", "rad"):
            raise ParameterError(f"{origin}: posture.unit: expected \"deg\" or \"rad\", got {unit!r}")
        q = _check_posture(pt["q"], f"{origin}: posture.q")
        posture = np.radians(q) if unit == "deg" else q
    seg = data.get("segments")
    try:
        segments = None if seg is None else ArmSegments.from_mapping(seg, f"{origin}: segments")
    except OverflowError:       # an integer too large for a float
        raise ParameterError(f"{origin}: segments: expected positive finite numbers, got an "
                             f"integer too large for a float") from None
    kind = data.get("kind", "user")
    if kind not in _KINDS:
        raise ParameterError(f"{origin}: kind: expected one of {', '.join(_KINDS)}, got {kind!r}")
    name = data.get("name", origin)
    return Viscoelasticity(name=name, R=R, D=D, posture=posture, citation=data["citation"],
                           segments=None if segments is None else segments.to_dict(), kind=kind,
                           source=data.get("source", ""), notes=data.get("notes", ""))


def load_viscoelasticity(name_or_path: str | Path = DEFAULT_ENTRY) -> Viscoelasticity:
    """Load a shipped entry (see :func:`list_entries`) or a user TOML file, validated.

    Parameters
    ----------
    name_or_path : str or Path
        Entry name (``"shadmehr1994"``) or path of a ``.toml`` file of the form in the module
        docstring.

    Raises
    ------
    ParameterError
        Unknown entry, unreadable file, TOML syntax error, missing table, wrong unit, or a
        matrix that is not 2x2 / finite / symmetric / positive definite (with eigenvalues).
    """
    data, origin, path = read_toml_source(name_or_path, package=__package__, folder="data",
                                          what="viscoelasticity entry",
                                          file_what="viscoelasticity file", error=ParameterError)
    ve = viscoelasticity_from_dict(data, origin)
    if "name" not in data:
        ve = Viscoelasticity(**{**ve.__dict__, "name": Path(origin).stem})
    return ve

