"""The Monte Carlo study: one controller, N drawn plants, the fused loop over chunks of runs."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import ParameterError
from ...fileio import atomic_write_json, atomic_write_text, check_output_path
from ...loop.fused import OUTCOMES, ControllerPack, fast_run_many, pack_controller
from ...dynamics.validation import check_arm
from ...params import Params, load_params
from .config import PERCENTILES, MonteCarloConfig, load_config, parse_controller  # noqa: F401
from .sampling import sample_plant

# ------------------------------------------------------------------------------- controllers
def build_controller(name: str, params: Params, traj, config: MonteCarloConfig | None = None,
                     model=None):
    """The :class:`~viscoarm.control.system.ControlSystem` named ``name`` on the nominal
    ``params`` (:func:`parse_controller`); ``model`` is an SVR model file path or a fitted
    ``SVRFeedforward`` (needed by ``+svr``)."""
    from ...control.system import make_controller

    spec = parse_controller(name)
    config = config or MonteCarloConfig()
    ff = spec["feedforward"]
    if ff == "svr":
        if model is None:
            raise ParameterError(f"--model: expected an SVR model file for controller {name!r}, "
                                 "got none")
        from ...learning.feedforward import SVRFeedforwardController
        if isinstance(model, (str, Path)):
            from ...learning.modelfile import load_model
            model = load_model(model, max_volts=params.equipment.da_range)
        ff = SVRFeedforwardController(model)
    kw = {}
    if spec["operator"]:
        kw = {"k": float(config.controller["k"]), "structure": config.controller["structure"]}
        if "fc_diff" in config.controller:
            kw["fc_diff"] = config.controller["fc_diff"]
    fb = spec["feedback"]
    if fb == "lqr":
        from ...analysis.lqr import lqr_feedback
        fb = lqr_feedback(params, traj.q[0])
    cs = make_controller(params, traj, feedback=fb, feedforward=ff, **kw)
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
    config : MonteCarloConfig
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
    config: MonteCarloConfig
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
    integrator: str = "exp4"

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
            for p in (path, path.with_suffix(".summary.json")):    # both refused, or both
                check_output_path(p, "--out")
            atomic_write_text(path, "\n".join(lines) + "\n", what="--out")
            atomic_write_json(path.with_suffix(".summary.json"), self.summary(), what="--out")
        elif path.suffix == ".json":
            atomic_write_json(path, {"summary": self.summary(), "runs": self.runs()},
                              what="--out")
        else:
            raise ParameterError(f"--out: expected a .json or .csv file name, got {str(path)!r}")
        return path


def _nominal(nominal, pack, traj, config):
    """The run on the nominal plant (seed 0), the study's reference point."""
    return fast_run_many([nominal], pack, traj, [0], n_modes=config.n_modes,
                         integrator=config.integrator, divergence=config.divergence)


@dataclass(frozen=True)
class _Chunk:
    nominal: Params
    config: MonteCarloConfig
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


def start_study_helpers(workers: int) -> None:
    """Start the ``workers - 1`` helper processes of a local study of ``workers`` now (the
    command line, before its own imports): each imports this module (the compiled loop's
    modules with it) while this process prepares; the compiled code itself loads with the
    first chunk, in parallel with this process's own. The same call again is a no-op."""
    from ..parallel import start_helpers
    start_helpers(int(workers) - 1, __name__)


#: largest default task [runs]; with local workers, the smallest default task of the shrinking
#: schedule [runs] (a task costs about 10 ms beside its runs, measured: 1000 rigid-arm runs in
#: tasks of 10 took 1.2x the time of tasks of 25 or 250)
CHUNK_MAX = 250
CHUNK_MIN_SHARED = 20


def _chunks(n: int, workers: int, chunk_size: int | None, *,
            shrinking: bool = False) -> list[tuple[int, int]]:
    """Run ranges ``(start, stop)`` of the tasks, in order. ``chunk_size`` given: all of that
    size. Otherwise ``min(CHUNK_MAX, ceil(n / (8 workers)))`` each, or with ``shrinking`` (local
    processes sharing one queue, :func:`~viscoarm.studies.parallel.share_tasks`) a guided
    schedule: each task a quarter of the remaining runs' share per worker, between
    ``CHUNK_MIN_SHARED`` and ``CHUNK_MAX``, so that the tasks left when the queue runs dry are
    small. (With tasks of one size, a helper still held two of them when this process had
    finished: measured at N = 2000 on two processes, 1.0 s of a 6.1 s study with one process
    idle.) The runs, and so the study, do not depend on the chunking."""
    if chunk_size is None and shrinking:
        out, s = [], 0
        while s < n:
            size = min(CHUNK_MAX, max(CHUNK_MIN_SHARED, math.ceil((n - s) / (4 * workers))))
            out.append((s, min(n, s + size)))
            s += size
        return out
    size = chunk_size or max(1, min(CHUNK_MAX, math.ceil(n / max(1, 8 * workers))))
    return [(s, min(n, s + size)) for s in range(0, n, size)]


def run_study(n: int, controller: str = "viscoelastic", *, config: MonteCarloConfig | str | None = None,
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
    config : MonteCarloConfig or path, optional
        Distributions and study settings (default: the shipped file).
    seed : int
        Study seed (>= 0).
    workers : int
        Processes running the chunks when no scheduler is given: this one and
        ``workers - 1`` helper processes (:func:`viscoarm.studies.parallel.share_tasks`);
        1 = this process alone.
    scheduler : str or distributed.Client, optional
        Dask scheduler address (``tcp://host:8786``) or client: chunks go to that cluster.
    model : path or SVRFeedforward, optional
        SVR model for ``+svr`` controllers.
    chunk_size : int, optional
        Runs per task (default: about eight tasks per worker, at most 250; with local
        workers, tasks that shrink towards the end of the queue: :func:`_chunks`).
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
    if not isinstance(config, MonteCarloConfig):
        config = load_config(config)
    spec = parse_controller(controller)
    nominal = load_params(config.preset)
    # the models of the arm that is simulated (no modes: no modal analysis to check)
    check_arm(nominal if config.n_modes is None
              else nominal.replace(**{"arm.n_modes": config.n_modes}))
    if spec["feedforward"] == "svr":                  # checked before any worker starts
        if model is None:
            raise ParameterError(f"--model: expected an SVR model file for controller "
                                 f"{controller!r}, got none")
        if isinstance(model, (str, Path)):
            from ...learning.modelfile import load_model
            model = load_model(model)
    if scheduler is None and workers > 1:
        # helper processes import and load the compiled loop while this process builds the
        # controller (a no-op if the command line started them already)
        start_study_helpers(int(workers))
    if traj is None:
        from ...trajectories import default_trajectory
        traj = default_trajectory(nominal)
    cs = build_controller(controller, nominal, traj, config, model)
    pack = pack_controller(cs, traj, describe=False)
    t0 = time.perf_counter()
    bounds = _chunks(int(n), int(workers), chunk_size,
                     shrinking=scheduler is None and int(workers) > 1)
    tasks = [_Chunk(nominal, config, int(seed), a, b, pack, traj) for a, b in bounds]
    done = [0]

    def tick(k_runs):
        done[0] += k_runs
        if progress:
            progress(done[0], int(n))

    if scheduler is not None:
        from ..parallel import run_tasks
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
        from ..parallel import share_tasks
        nom = _nominal(nominal, pack, traj, config)   # loads the compiled loop here first
        results = share_tasks(_run_chunk, tasks, int(workers) - 1,
                              on_result=lambda r: tick(len(r[2])))
        backend = f"local ({workers} processes: this one and {int(workers) - 1} more)"
    results.sort(key=lambda r: r[0])
    wall = time.perf_counter() - t0
    values = np.concatenate([r[1] for r in results])
    seeds = np.concatenate([r[2] for r in results])
    cat = lambda name: np.concatenate([getattr(r[3], name) for r in results])  # noqa: E731
    if scheduler is not None or workers == 1:
        nom = _nominal(nominal, pack, traj, config)
    return MonteCarloResult(n=int(n), controller=controller, seed=int(seed), config=config,
                            columns=config.columns(), values=values, noise_seeds=seeds,
                            rmse=cat("rmse"), outcome=cat("outcome"), max_error=cat("max_error"),
                            saturated=cat("saturated"), nominal_rmse=nom.rmse[0],
                            wall_time_s=wall, backend=backend,
                            integrator=config.integrator or nominal.equipment.integrator)
