"""Training data for the SVR feedforward, logged under PD control as the paper does (section 4.2).

``collect_training_data`` runs the PD baseline (no feedforward, no operator design) on a target
trajectory through the simulated equipment, logs the voltage applied to each motor driver and the
measured angles, and processes them like the paper (RC filter on link 2's velocity). Several
excitation trajectories can be logged the same way and joined (``learning.dataset.concat``).
"""
from __future__ import annotations


from ..errors import ParameterError
from ..learning.dataset import DEFAULT_FC, Dataset, concat, dataset_from_arrays
from ..loop.runner import closed_loop


#: How the states of a training run are estimated: ``"causal"`` (the paper's RC-filtered
#: backward differences, :func:`viscoarm.learning.dataset.dataset_from_arrays`) or
#: ``"zero-phase"`` (offline Savitzky-Golay, :mod:`viscoarm.learning.smoothing`; the residual
#: learner's).
DERIVATIVES = ("causal", "zero-phase")


def dataset_from_run(run, *, fc_link2: float | None = DEFAULT_FC, meta: dict | None = None,
                     derivatives: str = "causal", keep_every: int = 1) -> Dataset:
    """Turn a logged :class:`~viscoarm.loop.run.Run` into a training :class:`Dataset`.

    ``derivatives="causal"``: the velocity is the encoder backward difference (link 2's through
    the RC filter of cutoff ``fc_link2`` [Hz]); ``"zero-phase"``: Savitzky-Golay derivatives of
    the measured angles. Every ``keep_every``-th row of the processed run is kept. The output
    is the commanded voltage [V] of every tick.
    """
    m = {"source": "PD run", "trajectory": run.meta.get("trajectory"), "seed": run.meta.get("seed")}
    m.update(meta or {})
    if derivatives == "zero-phase":
        from ..learning.smoothing import zero_phase_dataset
        return zero_phase_dataset(run.t, run.q, run.volts, keep_every=keep_every, meta=m)
    if derivatives != "causal":
        raise ParameterError(f"derivatives: expected one of {', '.join(DERIVATIVES)}, got "
                             f"{derivatives!r}")
    ds = dataset_from_arrays(run.t, run.q, None, run.volts, fc_link2=fc_link2, meta=m)
    if keep_every == 1:
        return ds
    if not (isinstance(keep_every, int) and keep_every >= 1):
        raise ParameterError(f"keep_every: expected an integer >= 1, got {keep_every!r}")
    sel = slice(None, None, keep_every)       # processed at the tick rate, then thinned
    meta = {**ds.meta, "processing": {**ds.meta["processing"], "keep_every": keep_every}}
    return Dataset(t=ds.t[sel], q=ds.q[sel], qd=ds.qd[sel], qdd=ds.qdd[sel],
                   volts=ds.volts[sel], meta=meta)


def _pd_run_task(task):
    """Worker: one logged PD run and its dataset (picklable, module level)."""
    (params, traj, seed, fc_link2, feedforward, n_modes, R, D, engine, integrator,
     derivatives, keep_every, runner) = task
    from ..control.system import make_controller

    ctrl = make_controller(params, traj, feedback="pd", feedforward=feedforward, k=None,
                           R=R, D=D)
    run = closed_loop(runner, params, ctrl, traj, engine=engine, seed=seed, n_modes=n_modes,
                      integrator=integrator, label="PD (training)")
    return dataset_from_run(run, fc_link2=fc_link2,
                            meta={"params": params.name, "controller": "pd"},
                            derivatives=derivatives, keep_every=keep_every), run


def collect_training_data(params, trajs, *, seed: int = 0, fc_link2: float | None = DEFAULT_FC,
                          feedforward="none", n_modes: int | None = None,
                          return_runs: bool = False, R=None, D=None,
                          derivatives: str = "causal", keep_every: int = 1,
                          n_jobs: int = 1, scheduler=None, engine: str = "auto",
                          integrator: str | None = None, runner=None):
    """Log PD-control runs on ``trajs`` (one Trajectory or a list) and return a Dataset.

    Parameters
    ----------
    params : Params
    trajs : Trajectory or list of Trajectory
        Excitation trajectories (the paper uses the target trajectory itself).
    seed : int
        Seed of the first run's sensor noise (run i uses ``seed + i``).
    fc_link2 : float or None
        RC cutoff of link 2's velocity [Hz] (assumed 10 Hz; paper section 4.2).
    feedforward : str or object
        Feedforward active while logging ("none" for the paper's PD data; a learned one for
        iterative refinement).
    return_runs : bool
        Also return the list of runs.
    R, D : array_like, shape (2, 2), optional
        Viscoelastic gains [N m/rad], [N m s/rad] whose diagonals are the PD gains (default
        :func:`viscoarm.human.default_gains`, through ``make_controller``).
    derivatives : {"causal", "zero-phase"}
        State estimation of each run (:func:`dataset_from_run`).
    keep_every : int
        Row decimation of the zero-phase datasets.
    n_jobs, scheduler
        Where the runs go, one task per trajectory (:func:`~.parallel.run_tasks`; each run
        has its own seed, so the dataset does not depend on it).
    engine : {"auto", "fused", "reference"}
        :func:`viscoarm.loop.engine.simulate`'s engine: ``"auto"`` runs the fused compiled
        loop (it supports the PD baseline and the learned feedforwards), equal to the
        reference engine to 1e-9 rad (tested); the dataset, built from the encoder-quantised
        angles and the commanded voltages, is then the same to the bit in practice (tested on
        the study's reach).
    integrator : {"rk4", "ros2"}, optional
        The simulated arm's integrator (default ``params.equipment.integrator``).
    runner : DeviceRunner, optional
        Log the PD runs on that device instead of the simulated arm of ``params`` (which is
        then the controller's model only; :func:`viscoarm.loop.runner.closed_loop`).
    """
    ((ds, runs),) = collect_groups(params, [(trajs, seed)], fc_link2=fc_link2,
                                   feedforward=feedforward, n_modes=n_modes, R=R, D=D,
                                   derivatives=derivatives, keep_every=keep_every,
                                   n_jobs=n_jobs, scheduler=scheduler, engine=engine,
                                   integrator=integrator, runner=runner)
    return (ds, runs) if return_runs else ds


def collect_groups(params, groups, *, fc_link2: float | None = DEFAULT_FC, feedforward="none",
                   n_modes: int | None = None, R=None, D=None, derivatives: str = "causal",
                   keep_every: int = 1, n_jobs: int = 1, scheduler=None, engine: str = "auto",
                   integrator: str | None = None, runner=None) -> list:
    """Several :func:`collect_training_data` calls whose runs go out as one set of tasks.

    ``groups`` is a list of ``(trajs, seed)``; returns ``[(Dataset, [Run]), ...]``, group by
    group, each what ``collect_training_data(params, trajs, seed=seed, return_runs=True, ...)``
    returns (the runs are independent: each has its own seed). With a device ``runner`` the
    runs are serial, in this process (the one that owns the device).
    """
    from .parallel import run_tasks

    if derivatives not in DERIVATIVES:
        raise ParameterError(f"derivatives: expected one of {', '.join(DERIVATIVES)}, got "
                             f"{derivatives!r}")
    if not (isinstance(keep_every, int) and not isinstance(keep_every, bool) and keep_every >= 1):
        raise ParameterError(f"keep_every: expected an integer >= 1, got {keep_every!r}")
    tasks, sizes = [], []
    for trajs, seed in groups:
        trajs = list(trajs) if isinstance(trajs, (list, tuple)) else [trajs]
        tasks += [(params, traj, seed + i, fc_link2, feedforward, n_modes, R, D, engine,
                   integrator, derivatives, keep_every, runner) for i, traj in enumerate(trajs)]
        sizes.append(len(trajs))
    if runner is not None:
        n_jobs, scheduler = 1, None
    done = iter(run_tasks(_pd_run_task, tasks, n_jobs=n_jobs, scheduler=scheduler))
    out = []
    for n in sizes:
        part = [next(done) for _ in range(n)]
        datasets, runs = [d for d, _ in part], [r for _, r in part]
        out.append((datasets[0] if n == 1 else concat(datasets), runs))
    return out


def collect_per_seed(params, traj, seeds, *, R=None, D=None, n_jobs: int = 1,
                     scheduler=None, runner=None) -> list:
    """``[collect_training_data(params, traj, seed=s, return_runs=True, R=R, D=D) for s in
    seeds]`` as one set of tasks: ``[(Dataset, [Run]), ...]``."""
    return collect_groups(params, [(traj, s) for s in seeds], R=R, D=D, n_jobs=n_jobs,
                          scheduler=scheduler, runner=runner)
