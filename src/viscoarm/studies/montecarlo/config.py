"""Monte Carlo configuration: the TOML file that says which parameters are uncertain and how
(:data:`DEFAULT_CONFIG`, format in that file's header), parsed into a :class:`MonteCarloConfig`."""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ...errors import InputFileError, ParameterError
from ...fileio import MAX_TOML_BYTES, read_input_text
from ...params import INTEGRATORS, ArmParams, EquipmentParams
from ...params.loader import MAX_MODES

#: The shipped default configuration (a file inside the package).
DEFAULT_CONFIG = "montecarlo_default.toml"

DISTRIBUTIONS = ("normal", "lognormal", "uniform", "fixed")
_DIST_ARGS = {"normal": ({"std", "rel_std"}, {"mean"}), "lognormal": ({"sigma"}, set()),
              "uniform": ({"low", "high", "rel_low", "rel_high"}, set()), "fixed": ({"value"}, set())}
_SECTIONS = {"arm": ArmParams, "equipment": EquipmentParams}
FEEDBACKS = ("pd", "viscoelastic", "lqr")
FEEDFORWARDS = ("mechanical", "svr")
PERCENTILES = (5, 25, 50, 75, 95)


@dataclass(frozen=True)
class Uncertainty:
    """Distribution of one plant parameter ``field`` (``"arm.m_e"``, ``"equipment.Kt"``).

    ``args`` hold the distribution's arguments, each a float or a per-joint pair.
    """

    field: str
    dist: str
    args: dict
    per_joint: bool

    @property
    def n_values(self) -> int:
        """Number of drawn numbers (2 for per-joint fields)."""
        return 2 if self.per_joint else 1

    def columns(self) -> list[str]:
        """Names of the drawn numbers (``"equipment.Kt[1]"``, ...)."""
        return [f"{self.field}[{j + 1}]" for j in range(2)] if self.per_joint else [self.field]

    def draw(self, rng: np.random.Generator, nominal) -> np.ndarray:
        """Draw the value(s) (n_values,) for the nominal value(s) ``nominal``."""
        nom = np.array(nominal, dtype=float, ndmin=1)
        a = self.args
        n = nom.shape[0]
        if self.dist == "normal":
            mean = np.asarray(a["mean"], float) if "mean" in a else nom
            std = (np.asarray(a["std"], float) if "std" in a
                   else np.asarray(a["rel_std"], float) * np.abs(nom))
            return mean + std * rng.standard_normal(n)
        if self.dist == "lognormal":
            return nom * np.exp(np.asarray(a["sigma"], float) * rng.standard_normal(n))
        if self.dist == "uniform":
            if "low" in a:
                lo, hi = np.asarray(a["low"], float), np.asarray(a["high"], float)
            else:
                lo = np.asarray(a["rel_low"], float) * nom
                hi = np.asarray(a["rel_high"], float) * nom
                lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)    # negative nominals
            return lo + (hi - lo) * rng.random(n)
        return np.broadcast_to(np.asarray(a["value"], float), (n,)).copy()


@dataclass(frozen=True)
class MonteCarloConfig:
    """A parsed Monte Carlo configuration (see :data:`DEFAULT_CONFIG` for the format).

    Attributes
    ----------
    preset : str
        Nominal parameters (preset name or TOML path).
    uncertainties : tuple of Uncertainty
        In file order (the order of the draws).
    n_modes : int or None
        Modes of the simulated arm (None: the preset's).
    integrator : str or None
        ``"rk4"``, ``"ros2"`` or ``"exp4"`` (None: the preset's ``equipment.integrator``).
    divergence : float
        Divergence threshold on max |e| [rad].
    trajectory : str
        ``"default"`` (the only one for now: the default reach).
    controller : dict
        ``k``, ``structure``, ``fc_diff`` for ``+operator`` controllers.
    source : str
        Where it came from.
    """

    preset: str = "paper"
    uncertainties: tuple = ()
    n_modes: int | None = 0
    integrator: str | None = None
    divergence: float = 0.5
    trajectory: str = "default"
    controller: dict = field(default_factory=lambda: {"k": 0.5, "structure": "coprime"})
    source: str = "<defaults>"

    def columns(self) -> list[str]:
        """Names of all drawn numbers, in order."""
        return [c for u in self.uncertainties for c in u.columns()]



def _finite_number(x) -> bool:
    """A real number (not bool) that converts to a finite float (huge TOML integers do not)."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(float(x))
    except OverflowError:
        return False

def _field_info(section: str, name: str, where: str):
    cls = _SECTIONS.get(section)
    if cls is None:
        raise InputFileError(f"{where}: expected a table [arm.FIELD] or [equipment.FIELD], got "
                             f"[{section}.{name}]")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if name not in fields:
        raise InputFileError(f"{where}: unknown parameter {section}.{name}")
    f = fields[name]
    check = f.metadata.get("check", "positive")
    if isinstance(f.default, str) or check.startswith("int") or check == "choice":
        raise InputFileError(f"{where}: {section}.{name}: expected a real-valued parameter, got an "
                             f"integer or choice field")
    return f, isinstance(f.default, tuple)


def _parse_uncertainty(section: str, name: str, table, where: str) -> Uncertainty:
    _, per_joint = _field_info(section, name, where)
    full = f"{section}.{name}"
    if not isinstance(table, dict):
        raise InputFileError(f"{where}: [{full}] expected a table with dist = ..., got {table!r}")
    dist = table.get("dist")
    if dist not in DISTRIBUTIONS:
        raise InputFileError(f"{where}: {full}.dist: expected one of {', '.join(DISTRIBUTIONS)}, "
                             f"got {dist!r}")
    allowed, optional = _DIST_ARGS[dist]
    args = {k: v for k, v in table.items() if k != "dist"}
    unknown = set(args) - allowed - optional
    if unknown:
        raise InputFileError(f"{where}: {full}: unknown argument(s) {', '.join(sorted(unknown))} "
                             f"for dist {dist!r}; expected {', '.join(sorted(allowed | optional))}")
    need = {"normal": [("std",), ("rel_std",)], "lognormal": [("sigma",)],
            "uniform": [("low", "high"), ("rel_low", "rel_high")], "fixed": [("value",)]}[dist]
    given = set(args) - optional
    if not any(set(combo) == given for combo in need):
        opts = " or ".join("+".join(c) for c in need)
        raise InputFileError(f"{where}: {full}: expected arguments {opts} for dist {dist!r}, got "
                             f"{', '.join(sorted(given)) or 'none'}")
    out = {}
    for k, v in args.items():
        vals = v if isinstance(v, list) else [v]
        if (len(vals) not in ((1, 2) if per_joint else (1,))
                or not all(_finite_number(x) for x in vals)):
            kind = "a number or [joint 1, joint 2]" if per_joint else "a number"
            raise InputFileError(f"{where}: {full}.{k}: expected {kind}, got {v!r}")
        arr = np.asarray(vals, float)
        if k in ("std", "rel_std", "sigma") and np.any(arr < 0):
            raise InputFileError(f"{where}: {full}.{k}: expected a number >= 0, got {v!r}")
        out[k] = float(arr[0]) if len(vals) == 1 else (float(arr[0]), float(arr[1]))
    if dist == "uniform":
        lo, hi = ("low", "high") if "low" in out else ("rel_low", "rel_high")
        if np.any(np.asarray(out[lo]) > np.asarray(out[hi])):
            raise InputFileError(f"{where}: {full}: expected {lo} <= {hi}, got {out[lo]!r} > "
                                 f"{out[hi]!r}")
    return Uncertainty(field=full, dist=dist, args=out, per_joint=per_joint)


def config_from_dict(data: dict, source: str = "<dict>") -> MonteCarloConfig:
    """Build a :class:`MonteCarloConfig` from a parsed TOML document, validating every entry."""
    if not isinstance(data, dict):
        raise InputFileError(f"{source}: expected a TOML table, got {type(data).__name__}")
    allowed = {"study", "controller", "arm", "equipment"}
    for key in data:
        if key not in allowed:
            raise InputFileError(f"{source}: unknown top-level table [{key}]; expected one of "
                                 f"{', '.join(sorted(allowed))}")
    st = data.get("study", {})
    if not isinstance(st, dict):
        raise InputFileError(f"{source}: [study] expected a table, got {st!r}")
    known = {"preset", "n_modes", "integrator", "divergence", "trajectory"}
    for key in st:
        if key not in known:
            raise InputFileError(f"{source}: unknown key study.{key}; expected one of "
                                 f"{', '.join(sorted(known))}")
    preset = st.get("preset", "paper")
    if not isinstance(preset, str):
        raise InputFileError(f"{source}: study.preset: expected a preset name or path, got {preset!r}")
    n_modes = st.get("n_modes", 0)
    if n_modes is not None and (isinstance(n_modes, bool) or not isinstance(n_modes, int)
                                or not 0 <= n_modes <= MAX_MODES):
        raise InputFileError(f"{source}: study.n_modes: expected an integer in [0, {MAX_MODES}], "
                             f"got {n_modes!r}")
    integrator = st.get("integrator")
    if integrator is not None and integrator not in INTEGRATORS:
        raise InputFileError(f"{source}: study.integrator: expected one of "
                             f"{', '.join(INTEGRATORS)}, got {integrator!r}")
    div = st.get("divergence", 0.5)
    if isinstance(div, bool) or not isinstance(div, (int, float)) or not div > 0:
        raise InputFileError(f"{source}: study.divergence: expected a positive angle [rad], got {div!r}")
    traj = st.get("trajectory", "default")
    if traj != "default":
        raise InputFileError(f"{source}: study.trajectory: expected 'default', got {traj!r}")
    ctl = data.get("controller", {})
    if not isinstance(ctl, dict) or set(ctl) - {"k", "structure", "fc_diff"}:
        raise InputFileError(f"{source}: [controller] expected keys k, structure, fc_diff, got "
                             f"{ctl!r}")
    ctl = {"k": 0.5, "structure": "coprime", **ctl}
    from ...control.operators import STRUCTURES
    k = ctl["k"]
    if isinstance(k, bool) or not isinstance(k, (int, float)) or not 0.0 <= k < 1.0:
        raise InputFileError(f"{source}: controller.k: expected a number in [0, 1), got {k!r}")
    if ctl["structure"] not in STRUCTURES:
        raise InputFileError(f"{source}: controller.structure: expected one of "
                             f"{', '.join(STRUCTURES)}, got {ctl['structure']!r}")
    fc = ctl.get("fc_diff")
    if "fc_diff" in ctl and not (_finite_number(fc) and fc > 0):
        raise InputFileError(f"{source}: controller.fc_diff: expected a positive frequency [Hz], "
                             f"got {fc!r}")
    unc = []
    for sec in ("arm", "equipment"):
        tables = data.get(sec, {})
        if not isinstance(tables, dict):
            raise InputFileError(f"{source}: [{sec}] expected tables [{sec}.FIELD], got {tables!r}")
        for name, table in tables.items():
            unc.append(_parse_uncertainty(sec, name, table, source))
    return MonteCarloConfig(preset=preset, uncertainties=tuple(unc), n_modes=n_modes,
                       integrator=integrator, divergence=float(div), trajectory=traj,
                       controller=ctl, source=source)


def load_config(path=None) -> MonteCarloConfig:
    """Read a Monte Carlo configuration file (default: the shipped :data:`DEFAULT_CONFIG`)."""
    if path is None:
        text = resources.files(__package__).joinpath("data", DEFAULT_CONFIG).read_text()
        source = DEFAULT_CONFIG
    else:
        p = Path(path)
        text = read_input_text(p, what="config", kind="TOML", max_bytes=MAX_TOML_BYTES)
        source = p.name
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError) as exc:   # ValueError: int > 4300 digits
        raise InputFileError(f"config {source}: expected valid TOML, got a syntax error ({exc})") from None
    return config_from_dict(data, source)


def parse_controller(name: str) -> dict:
    """``"viscoelastic+svr+operator"`` -> ``{"feedback", "feedforward", "operator"}``.

    Syntax: ``FEEDBACK[+FEEDFORWARD][+operator]`` with FEEDBACK in ``pd``, ``viscoelastic``,
    ``lqr`` (designed on the linear model, :func:`viscoarm.analysis.lqr_feedback`) and
    FEEDFORWARD in ``mechanical``, ``svr``; ``full`` is ``viscoelastic+svr+operator``.
    """
    if not isinstance(name, str) or not name:
        raise ParameterError(f"--controller: expected e.g. 'pd' or 'viscoelastic+mechanical', "
                             f"got {name!r}")
    if name == "full":
        name = "viscoelastic+svr+operator"
    tokens = name.split("+")
    if tokens[0] not in FEEDBACKS:
        raise ParameterError(f"--controller: expected it to start with {' or '.join(FEEDBACKS)}, "
                             f"got {name!r}")
    spec = {"feedback": tokens[0], "feedforward": "none", "operator": False}
    for t in tokens[1:]:
        if t in FEEDFORWARDS and spec["feedforward"] == "none":
            spec["feedforward"] = t
        elif t == "operator" and not spec["operator"]:
            spec["operator"] = True
        else:
            raise ParameterError(f"--controller: expected FEEDBACK[+mechanical|+svr][+operator], "
                                 f"got {name!r} (token {t!r})")
    return spec
