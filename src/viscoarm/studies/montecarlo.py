"""Monte Carlo robustness: one controller, N simulated arms drawn around the nominal parameters.

The controller is designed once on the nominal parameters (its gains, its known chain, its
nominal model, its feedforward plan); the *plant* of each run is drawn from the distributions of
a TOML configuration (default :data:`DEFAULT_CONFIG`, format in that file's header): inertias,
friction, dead zone, amplifier gain, torque constants, sensor noise. Each run is a closed loop of
the fused compiled path (:func:`viscoarm.loop.fused.fast_run_many`, equal to the
reference runner run by run), and the study reports the RMSE distribution per link (paper eq. 60:
mean, std, percentiles) and the failures (state blow-up "nan", "diverged" beyond
``study.divergence`` rad, "fault": joint or speed limit exceeded).

Reproducible: sample i draws its parameters and its encoder-noise seed from its own generator
``default_rng(SeedSequence(seed, spawn_key=(i,)))``, so a study of N runs is the first N runs of
any larger one with the same seed, whatever the chunking and the number of workers.

Execution: chunks of runs are tasks; serial in this process (``workers=1``), in local processes
with joblib (``workers > 1``), or on a Dask cluster (``scheduler=`` address or
``distributed.Client``). Workers sample their own chunk (only the seed travels).
"""
from __future__ import annotations

import dataclasses
import math
import time
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import InputFileError, ParameterError
from ..params import ArmParams, EquipmentParams, Params, load_params
from ..params.loader import MAX_MODES, params_from_dict
from ..loop.fused import INTEGRATORS, OUTCOMES, ControllerPack, fast_run_many, pack_controller
from ..fileio import atomic_write_json, atomic_write_text

#: The shipped default configuration (a file inside the package).
DEFAULT_CONFIG = "montecarlo_default.toml"

DISTRIBUTIONS = ("normal", "lognormal", "uniform", "fixed")
_DIST_ARGS = {"normal": ({"std", "rel_std"}, {"mean"}), "lognormal": ({"sigma"}, set()),
              "uniform": ({"low", "high", "rel_low", "rel_high"}, set()), "fixed": ({"value"}, set())}
_SECTIONS = {"arm": ArmParams, "equipment": EquipmentParams}
FEEDBACKS = ("pd", "viscoelastic")
FEEDFORWARDS = ("mechanical", "svr")
PERCENTILES = (5, 25, 50, 75, 95)


# ------------------------------------------------------------------------------- configuration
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
class StudyConfig:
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
        ``"rk4"`` or ``"ros2"`` (None: the preset's ``equipment.integrator``).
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


def config_from_dict(data: dict, source: str = "<dict>") -> StudyConfig:
    """Build a :class:`StudyConfig` from a parsed TOML document, validating every entry."""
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
    from ..control.operators import STRUCTURES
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
    return StudyConfig(preset=preset, uncertainties=tuple(unc), n_modes=n_modes,
                       integrator=integrator, divergence=float(div), trajectory=traj,
                       controller=ctl, source=source)


def load_config(path=None) -> StudyConfig:
    """Read a Monte Carlo configuration file (default: the shipped :data:`DEFAULT_CONFIG`)."""
    if path is None:
        text = resources.files(__package__).joinpath("data", DEFAULT_CONFIG).read_text()
        source = DEFAULT_CONFIG
    else:
        p = Path(path)
        try:
            text = p.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise InputFileError(f"config {path}: expected a readable TOML file, got "
                                 f"{exc.__class__.__name__}: {exc}") from None
        source = p.name
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError) as exc:   # ValueError: int > 4300 digits
        raise InputFileError(f"config {source}: expected valid TOML, got a syntax error ({exc})") from None
    return config_from_dict(data, source)


# ------------------------------------------------------------------------------- sampling
def sample_generator(seed: int, index: int) -> np.random.Generator:
    """The generator of sample ``index`` of a study with ``seed`` (independent of N)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def sample_plant(nominal: Params, config: StudyConfig, seed: int, index: int):
    """Draw sample ``index``: ``(params, noise_seed, values)``.

    ``values`` (n_columns,) are the drawn numbers in :meth:`StudyConfig.columns` order. Raises
    :class:`ParameterError` naming the sample, the field and the value when a draw is outside
    the field's valid range (e.g. a negative inertia from a wide normal: use ``lognormal``).
    """
    rng = sample_generator(seed, index)
    changes = {"arm": {}, "equipment": {}}
    values = []
    for u in config.uncertainties:
        sec, name = u.field.split(".")
        v = u.draw(rng, getattr(getattr(nominal, sec), name))
        values.extend(v.tolist())
        changes[sec][name] = [float(x) for x in v] if u.per_joint else float(v[0])
    noise_seed = int(rng.integers(0, 2**63 - 1))
    data = {"name": nominal.name, "sample_time": nominal.sample_time, **changes}
    try:
        p = params_from_dict(data, origin=f"Monte Carlo sample {index}", base=nominal)
    except ParameterError as exc:
        raise ParameterError(f"{exc} (config: narrow the distribution or use dist = "
                             f"'lognormal' for a positive quantity)") from None
    return p, noise_seed, np.asarray(values, float)


# ------------------------------------------------------------------------------- controllers
def parse_controller(name: str) -> dict:
    """``"viscoelastic+svr+operator"`` -> ``{"feedback", "feedforward", "operator"}``.

    Syntax: ``FEEDBACK[+FEEDFORWARD][+operator]`` with FEEDBACK in ``pd``, ``viscoelastic`` and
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


def build_controller(name: str, params: Params, traj, config: StudyConfig | None = None,
                     model=None):
    """The :class:`~viscoarm.control.system.ControlSystem` named ``name`` on the nominal
    ``params`` (:func:`parse_controller`); ``model`` is an SVR model file path or a fitted
    ``SVRFeedforward`` (needed by ``+svr``)."""
    from ..control.system import make_controller

    spec = parse_controller(name)
    config = config or StudyConfig()
    ff = spec["feedforward"]
    if ff == "svr":
        if model is None:
            raise ParameterError(f"--model: expected an SVR model file for controller {name!r}, "
                                 "got none")
        from ..learning.feedforward import SVRFeedforwardController
        if isinstance(model, (str, Path)):
            from ..learning.modelfile import load_model
            model = load_model(model)
        ff = SVRFeedforwardController(model)
    kw = {}
    if spec["operator"]:
        kw = {"k": float(config.controller["k"]), "structure": config.controller["structure"]}
        if "fc_diff" in config.controller:
            kw["fc_diff"] = config.controller["fc_diff"]
    cs = make_controller(params, traj, feedback=spec["feedback"], feedforward=ff, **kw)
    cs.label = name
    return cs


# ------------------------------------------------------------------------------- the study
@dataclass
class MonteCarloResult:
    """Per-run results and summary of a study.

    Attributes
    ----------
    n : int
    controller : str
    seed : int
    config : StudyConfig
    columns : list of str
        Names of the drawn parameters.
    values : ndarray (n, n_columns)
        Drawn parameter values (units of each field).
    noise_seeds : ndarray of int64 (n,)
    rmse : ndarray (n, 2)
        RMSE per link [rad] (NaN for blown-up runs).
    outcome : ndarray of int64 (n,)
        0 ok, 1 nan, 2 diverged, 3 fault (:data:`~viscoarm.loop.fused.OUTCOMES`).
    max_error : ndarray (n, 2)
        max |e| [rad].
    saturated : ndarray (n,)
        Fraction of ticks at a current or DA limit [-].
    nominal_rmse : ndarray (2,)
        RMSE of the same controller on the nominal plant (seed 0 noise) [rad].
    wall_time_s : float
    backend : str
    integrator : str
        The simulated arm's integrator actually used (the config's, else the preset's).
    """

    n: int
    controller: str
    seed: int
    config: StudyConfig
    columns: list
    values: np.ndarray
    noise_seeds: np.ndarray
    rmse: np.ndarray
    outcome: np.ndarray
    max_error: np.ndarray
    saturated: np.ndarray
    nominal_rmse: np.ndarray
    wall_time_s: float = 0.0
    backend: str = "serial"
    integrator: str = "rk4"

    def summary(self) -> dict:
        """RMSE statistics per link over the ok runs [rad], failure counts and rates."""
        ok = self.outcome == 0
        r = self.rmse[ok]
        stats = {}
        for j in range(2):
            x = r[:, j]
            if x.size:
                s = {"mean": float(np.mean(x)), "std": float(np.std(x, ddof=1)) if x.size > 1
                     else 0.0, "min": float(np.min(x))}
                s.update({f"p{p}": float(v) for p, v in zip(PERCENTILES,
                                                           np.percentile(x, PERCENTILES))})
                s["max"] = float(np.max(x))
            else:
                s = {k: None for k in ("mean", "std", "min", *[f"p{p}" for p in PERCENTILES], "max")}
            stats[f"link{j + 1}"] = s
        fails = {OUTCOMES[c]: int(np.sum(self.outcome == c)) for c in OUTCOMES if c != 0}
        return {"n": int(self.n), "n_ok": int(ok.sum()), "controller": self.controller,
                "seed": int(self.seed), "preset": self.config.preset,
                "n_modes": self.config.n_modes, "integrator": self.integrator,
                "config": self.config.source, "rmse_rad": stats,
                "nominal_rmse_rad": self.nominal_rmse.tolist(), "failures": fails,
                "failure_rate": float(1.0 - ok.mean()) if self.n else 0.0,
                "saturated_mean": float(np.mean(self.saturated)) if self.n else 0.0,
                "wall_time_s": float(self.wall_time_s),
                "runs_per_s": float(self.n / self.wall_time_s) if self.wall_time_s > 0 else None,
                "backend": self.backend}

    def runs(self) -> list[dict]:
        """One dict per run: index, noise seed, drawn values, RMSE, max error, outcome."""
        out = []
        for i in range(self.n):
            d = {"index": i, "noise_seed": int(self.noise_seeds[i])}
            d.update({c: float(v) for c, v in zip(self.columns, self.values[i])})
            d.update({"rmse1": float(self.rmse[i, 0]), "rmse2": float(self.rmse[i, 1]),
                      "max_error1": float(self.max_error[i, 0]),
                      "max_error2": float(self.max_error[i, 1]),
                      "saturated": float(self.saturated[i]),
                      "outcome": OUTCOMES[int(self.outcome[i])]})
            out.append(d)
        return out

    def save(self, path) -> Path:
        """Write the study atomically: ``.json`` (summary + runs) or ``.csv`` (one row per run,
        with a ``NAME.summary.json`` beside it)."""
        path = Path(path)
        if path.suffix == ".csv":
            rows = self.runs()
            keys = list(rows[0]) if rows else ["index"]
            lines = [",".join(keys)] + [",".join(str(r[k]) for k in keys) for r in rows]
            atomic_write_text(path, "\n".join(lines) + "\n")
            atomic_write_json(path.with_suffix(".summary.json"), self.summary())
        elif path.suffix == ".json":
            atomic_write_json(path, {"summary": self.summary(), "runs": self.runs()})
        else:
            raise ParameterError(f"--out: expected a .json or .csv file name, got {str(path)!r}")
        return path


@dataclass(frozen=True)
class _Chunk:
    nominal: Params
    config: StudyConfig
    seed: int
    start: int
    stop: int
    controller: ControllerPack
    traj: object


def _run_chunk(chunk: _Chunk):
    """Worker task: sample runs ``start..stop-1`` and run them in one compiled batch."""
    drawn = [sample_plant(chunk.nominal, chunk.config, chunk.seed, i)
             for i in range(chunk.start, chunk.stop)]
    plants = [d[0] for d in drawn]
    seeds = [d[1] for d in drawn]
    res = fast_run_many(plants, chunk.controller, chunk.traj, seeds, n_modes=chunk.config.n_modes,
                        integrator=chunk.config.integrator, divergence=chunk.config.divergence)
    values = (np.stack([d[2] for d in drawn]) if drawn
              else np.zeros((0, len(chunk.config.columns()))))
    return chunk.start, values, np.asarray(seeds, np.int64), res


def _chunks(n: int, workers: int, chunk_size: int | None) -> list[tuple[int, int]]:
    if chunk_size is None:
        chunk_size = max(1, min(250, math.ceil(n / max(1, 4 * workers))))
    return [(s, min(n, s + chunk_size)) for s in range(0, n, chunk_size)]


def run_study(n: int, controller: str = "viscoelastic", *, config: StudyConfig | str | None = None,
              seed: int = 0, workers: int = 1, scheduler=None, model=None,
              chunk_size: int | None = None, progress=None, traj=None) -> MonteCarloResult:
    """Run a Monte Carlo robustness study.

    Parameters
    ----------
    n : int
        Number of runs (>= 1).
    controller : str
        :func:`parse_controller` syntax (``pd``, ``viscoelastic``, ``viscoelastic+mechanical``,
        ``viscoelastic+operator``, ``viscoelastic+svr+operator`` = ``full``, ...).
    config : StudyConfig or path, optional
        Distributions and study settings (default: the shipped file).
    seed : int
        Study seed (>= 0).
    workers : int
        Local worker processes (joblib) when no scheduler is given; 1 = in this process.
    scheduler : str or distributed.Client, optional
        Dask scheduler address (``tcp://host:8786``) or client: chunks go to that cluster.
    model : path or SVRFeedforward, optional
        SVR model for ``+svr`` controllers.
    chunk_size : int, optional
        Runs per task (default: about four tasks per worker, at most 250).
    progress : callable, optional
        ``progress(done_runs, n)`` after each finished chunk.
    traj : Trajectory, optional
        Reference (default ``default_trajectory`` of the nominal parameters).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ParameterError(f"--n: expected a number of runs >= 1, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"--seed: expected an integer >= 0, got {seed!r}")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ParameterError(f"--workers: expected an integer >= 1, got {workers!r}")
    if chunk_size is not None and (not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1):
        raise ParameterError(f"chunk_size: expected an integer >= 1, got {chunk_size!r}")
    if not isinstance(config, StudyConfig):
        config = load_config(config)
    nominal = load_params(config.preset)
    if traj is None:
        from ..trajectories import default_trajectory
        traj = default_trajectory(nominal)
    cs = build_controller(controller, nominal, traj, config, model)
    pack = pack_controller(cs, traj, describe=False)
    t0 = time.perf_counter()
    bounds = _chunks(int(n), int(workers), chunk_size)
    tasks = [_Chunk(nominal, config, int(seed), a, b, pack, traj) for a, b in bounds]
    done = [0]

    def tick(k_runs):
        done[0] += k_runs
        if progress:
            progress(done[0], int(n))

    if scheduler is not None:
        from .parallel import run_tasks
        size = bounds[0][1] - bounds[0][0]

        def dask_progress(i):          # i tasks finished (in completion order)
            tick(min(int(n), i * size) - done[0])
        results = run_tasks(_run_chunk, tasks, scheduler=scheduler, progress=dask_progress)
        backend = "dask"
    elif workers == 1:
        results = []
        for t in tasks:
            results.append(_run_chunk(t))
            tick(t.stop - t.start)
        backend = "serial"
    else:
        from joblib import Parallel, delayed
        results = []
        for r in Parallel(n_jobs=int(workers), return_as="generator")(
                delayed(_run_chunk)(t) for t in tasks):
            results.append(r)
            tick(len(r[2]))
        backend = f"joblib ({workers} workers)"
    results.sort(key=lambda r: r[0])
    wall = time.perf_counter() - t0
    values = np.concatenate([r[1] for r in results])
    seeds = np.concatenate([r[2] for r in results])
    cat = lambda name: np.concatenate([getattr(r[3], name) for r in results])  # noqa: E731
    nom = fast_run_many([nominal], pack, traj, [0], n_modes=config.n_modes,
                        integrator=config.integrator, divergence=config.divergence)
    return MonteCarloResult(n=int(n), controller=controller, seed=int(seed), config=config,
                            columns=config.columns(), values=values, noise_seeds=seeds,
                            rmse=cat("rmse"), outcome=cat("outcome"), max_error=cat("max_error"),
                            saturated=cat("saturated"), nominal_rmse=nom.rmse[0],
                            wall_time_s=wall, backend=backend,
                            integrator=config.integrator or nominal.equipment.integrator)
