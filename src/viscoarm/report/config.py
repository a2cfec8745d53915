"""What the reproduce study runs: :class:`StudyConfig` and :func:`make_config`.

The full study follows the paper (section 5) on the preset's arm; ``quick`` runs the same stages
on a reduced design for a smoke test (tests, CI):

==========================  ===============================  ==========================
setting                     full                             quick
==========================  ===============================  ==========================
noise seeds                 3 (``100 seed + 0, 1, 2``)       1 (``100 seed``)
C values (Table 3)          the paper's 7                    100, 1, 0.1, 0.01
k values (operator sweep)   0, 0.1, ..., 0.8                 0, 0.3, 0.6
inertia mismatch            x1.0, x0.7, x1.3                 x1.0, x1.3
assumed modes of link 2     the preset's ``arm.n_modes``     0 (rigid arm, for speed)
refinement iterations       3                                2
beyond-the-paper studies    their full design, first         their ``quick`` design
                            noise seed only
==========================  ===============================  ==========================

The beyond-the-paper studies (stage 7) compare learners and tuning methods with each other and
need many runs and fits (the automatic hyperparameter choice alone fits 360 SVRs and runs about
40 closed loops per noise seed), so they use the first noise seed only. They run on the same arm
as the paper's experiments (``beyond_n_modes`` = the preset's ``n_modes``; a field of its own so
that a study can move them to the rigid arm, about twenty times cheaper per run with one mode).

The controller's viscoelasticity and the target trajectory can be changed
(``--viscoelasticity NAME|FILE``, ``--trajectory FILE``): the entry (a shipped one or a user
TOML file, :func:`viscoarm.human.load_viscoelasticity`) is scaled to the robot with
:func:`viscoarm.human.scale_to_robot` exactly as :func:`viscoarm.human.default_gains` scales the
default entry, and its R, D are the feedback gains of every run (the PD baseline uses their
diagonals); the CSV trajectory (:func:`viscoarm.trajectories.load_trajectory_csv`)
replaces the default reach as the target of stages 1-6 and of the autotune and refinement
studies (7b, 7c); the generalisation study (7a) keeps its own training and test reaches. Both
go into :meth:`StudyConfig.design` with the SHA-256 of the file content, so they change the
cache keys.

On a device (``--device URL``, :class:`~viscoarm.loop.device.DeviceRunner`) every closed-loop
run of every stage is measured there: the preset is the controllers' model and the device the
plant (:mod:`viscoarm.loop.runner`); the runs are serial (one job, no scheduler), the URL is part
of every stage's settings (a simulated study's cache is never taken for a device's), and the
runs of a stage are kept one by one as they complete (:mod:`viscoarm.loop.journal`), so a study
killed mid-stage resumes from the next run.

Seeds: the study seed ``s`` gives the sensor-noise seeds ``100 s + i`` of the training runs;
the studies of :mod:`viscoarm.studies.paper_tables` then test on seed ``1000 + 100 s + i`` so a
test run never sees its training run's noise. Every random number of the study comes from these.
"""
from __future__ import annotations

import functools
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from ..errors import ParameterError, expect
from ..fileio import MAX_TOML_BYTES, is_existing_file, jsonable, read_input_bytes
from ..params import INTEGRATORS, Params, load_params

#: Bumped when the stage code changes what it stores (invalidates every cache entry).
REPORT_FORMAT_VERSION = 1

#: Reduced design of ``--quick`` (see the module docstring).
QUICK_CS = (100.0, 1.0, 0.1, 0.01)
QUICK_KS = (0.0, 0.3, 0.6)
QUICK_MISMATCHES = (1.0, 1.3)
#: Seeds of one study: ``SEED_STRIDE * seed + i``.
SEED_STRIDE = 100


@dataclass(frozen=True)
class StudyConfig:
    """Everything that decides the numbers of one reproduce study.

    Attributes
    ----------
    preset : str
        Preset name or parameter file as given by the user.
    params : Params
        The parameters used (for ``quick``: with ``arm.n_modes = 0``).
    seed : int
        Study seed (>= 0).
    quick : bool
        Reduced design (module docstring).
    noise_seeds : tuple of int
        Sensor-noise seeds of the training runs, one dataset each.
    Cs : tuple of float
        SVR C values of the C-sweep (Table 3).
    ks : tuple of float
        Operator design parameters of the k sweep (0 = no operator loop).
    mismatches : tuple of float
        True / modelled inertia of the simulated arm in the operator study [-].
    refinement_iterations : int
        Iterations of the iterative refinement study.
    beyond_quick : bool
        Run the beyond-the-paper studies with their reduced design.
    beyond_n_modes : int
        Assumed modes of link 2 in the beyond-the-paper studies (module docstring).
    beyond_seeds : tuple of int
        Noise seeds of the beyond-the-paper studies (the first of ``noise_seeds``).
    n_jobs : int
        Local worker processes (not part of the results: the numbers do not depend on it).
    scheduler : str or None
        Dask scheduler address (not part of the results either).
    viscoelasticity : str or None
        Viscoelasticity entry name or TOML file as given by the user (None: the default entry,
        :data:`viscoarm.human.DEFAULT_ENTRY`, through ``default_gains``).
    viscoelasticity_sha256 : str
        SHA-256 of the entry's TOML text (shipped or user file).
    human : Viscoelasticity or None
        The loaded entry (None only for a config built by hand; :func:`make_config` sets it).
    R : tuple or None
        Robot feedback stiffness [N m/rad], 2x2 as nested tuples: the entry scaled to the robot.
    D : tuple or None
        Robot feedback viscosity [N m s/rad], 2x2 as nested tuples.
    trajectory_file : str or None
        Target trajectory CSV as given by the user (None: the default reach).
    trajectory_sha256 : str or None
        SHA-256 of that file's bytes.
    integrator_option : str or None
        ``--integrator`` as given (None: the preset's; the value used is
        ``params.equipment.integrator``, which the stage keys carry).
    traj : Trajectory or None
        The loaded target trajectory (None: the default reach, built on demand).
    device : str or None
        URL of the device every run is measured on (None: the simulated arm).
    """

    preset: str
    params: Params
    seed: int
    quick: bool
    noise_seeds: tuple
    Cs: tuple
    ks: tuple
    mismatches: tuple
    refinement_iterations: int
    beyond_quick: bool = False
    beyond_n_modes: int = 0
    beyond_seeds: tuple = (0,)
    n_jobs: int = 1
    scheduler: str | None = None
    viscoelasticity: str | None = None
    viscoelasticity_sha256: str = ""
    human: object = field(default=None, compare=False, repr=False)
    R: tuple | None = None
    D: tuple | None = None
    trajectory_file: str | None = None
    trajectory_sha256: str | None = None
    integrator_option: str | None = None
    traj: object = field(default=None, compare=False, repr=False)
    device: str | None = None

    def gains(self):
        """``(R, D)`` for the experiments: 2x2 arrays [N m/rad], [N m s/rad] when the user chose
        a viscoelasticity, else ``(None, None)`` (the building blocks then use
        :func:`viscoarm.human.default_gains`, the same numbers for the default entry)."""
        if self.viscoelasticity is None or self.R is None:
            return None, None
        import numpy as np
        return np.array(self.R, dtype=float), np.array(self.D, dtype=float)

    def target_trajectory(self):
        """The target trajectory of stages 1-6, 7b, 7c: the user's file or the default reach."""
        if self.traj is not None:
            return self.traj
        from ..trajectories import default_trajectory
        return default_trajectory(self.params)

    def inputs(self) -> dict:
        """The user-changeable inputs that decide the numbers: the viscoelasticity (entry,
        source, SHA-256 of its file, the scaled R, D) and the target trajectory file (path,
        SHA-256, or None for the default reach)."""
        human = self.human
        ve = {"entry": getattr(human, "name", None), "source": self.viscoelasticity,
              "default": self.viscoelasticity is None, "sha256": self.viscoelasticity_sha256,
              "R": None if self.R is None else [list(r) for r in self.R],
              "D": None if self.D is None else [list(r) for r in self.D]}
        tf = None
        if self.trajectory_file is not None:
            tf = {"path": self.trajectory_file, "sha256": self.trajectory_sha256,
                  "name": getattr(self.traj, "name", None)}
        out = {"viscoelasticity": ve, "trajectory_file": tf}
        if self.device is not None:          # the plant: a device, not the simulated arm
            out["device"] = {"url": self.device}
        return out

    @property
    def n_modes(self) -> int:
        """Assumed modes of link 2 in every simulated run [-]."""
        return int(self.params.arm.n_modes)

    def design(self) -> dict:
        """The settings that decide the numbers (JSON-serialisable; no n_jobs, no scheduler)."""
        return {"preset": self.preset, "seed": self.seed, "quick": self.quick,
                "noise_seeds": list(self.noise_seeds), "Cs": list(self.Cs), "ks": list(self.ks),
                "mismatches": list(self.mismatches),
                "refinement_iterations": self.refinement_iterations, "n_modes": self.n_modes,
                "integrator": self.params.equipment.integrator,
                "beyond_quick": self.beyond_quick, "beyond_n_modes": self.beyond_n_modes,
                "beyond_seeds": list(self.beyond_seeds), **self.inputs()}

    def to_dict(self) -> dict:
        """:meth:`design` plus the execution settings."""
        return {**self.design(), "n_jobs": self.n_jobs, "scheduler": self.scheduler}


def default_jobs(quick: bool) -> int:
    """Local workers when ``--jobs`` is not given: 1 for ``quick`` (rigid runs of ~50 ms do not
    pay for starting worker processes), else 2 (or 1 on a one-core machine)."""
    if quick:
        return 1
    return max(1, min(2, os.cpu_count() or 1))


def _sha256_file(path: Path, what: str, max_bytes: int) -> str:
    """SHA-256 of a user input file, read through the bounded reader (a regular file of at most
    ``max_bytes``: the limit of the loader that reads it)."""
    return hashlib.sha256(read_input_bytes(path, what=what, kind="input", max_bytes=max_bytes,
                                           error=ParameterError)).hexdigest()


def load_gains(viscoelasticity, params: Params):
    """Load and scale a viscoelasticity entry for the study.

    Parameters
    ----------
    viscoelasticity : str or path or None
        Entry name (``viscoarm viscoelasticity list``) or user TOML file; None: the default.
    params : Params
        Robot parameters (the scaling's robot inertia).

    Returns
    -------
    human : Viscoelasticity
    R, D : tuple
        The entry scaled to the robot (:func:`viscoarm.human.scale_to_robot` at its default
        posture, as :func:`viscoarm.human.default_gains`), 2x2 nested tuples [N m/rad],
        [N m s/rad].
    sha256 : str
        SHA-256 of the entry's TOML text.

    Raises
    ------
    ParameterError
        Unknown entry, unreadable or malformed file, a matrix that is not symmetric positive
        definite, or an entry without the posture / segment data the scaling needs.
    """
    from importlib import resources

    from ..human import DEFAULT_ENTRY, load_viscoelasticity, scale_to_robot

    given = DEFAULT_ENTRY if viscoelasticity is None else str(viscoelasticity)
    expect(given.strip() != "", "--viscoelasticity",
           "an entry name (viscoarm viscoelasticity list) or a .toml file", given,
           ParameterError)
    human = load_viscoelasticity(given)          # validates (one-line ParameterError)
    path = Path(given)
    if is_existing_file(path):
        digest = _sha256_file(path, "--viscoelasticity", MAX_TOML_BYTES)
    else:
        res = resources.files("viscoarm.human").joinpath("data", f"{given}.toml")
        digest = hashlib.sha256(res.read_bytes()).hexdigest()
    sc = scale_to_robot(human, params)
    return human, tuple(map(tuple, sc.R.tolist())), tuple(map(tuple, sc.D.tolist())), digest


def load_target(trajectory, params: Params):
    """``(Trajectory, sha256)`` of a user trajectory CSV (``t, theta1, theta2`` in s, rad;
    :func:`viscoarm.trajectories.load_trajectory_csv`), or ``(None, None)``.

    Raises
    ------
    InputFileError, ParameterError
        Missing or unreadable file, bad header or cell, non-increasing time, angles or speeds
        outside the arm's limits (one line naming the row and column).
    """
    from ..errors import InputFileError
    from ..trajectories import MAX_CSV_BYTES, load_trajectory_csv

    if trajectory is None:
        return None, None
    path = Path(trajectory)
    expect(is_existing_file(path), "--trajectory", "an existing CSV file with columns t, theta1, "
           "theta2 (s, rad)", str(trajectory), InputFileError)
    traj = load_trajectory_csv(path, params)
    return traj, _sha256_file(path, "--trajectory", MAX_CSV_BYTES)


def check_options(*, seed, quick: bool, n_jobs, scheduler, integrator, device=None) -> int:
    """Check the options that need no file (seed, job count, scheduler address, integrator
    name, device URL and what a device excludes); returns the job count (``n_jobs`` or
    :func:`default_jobs`; 1 with a device).

    Raises
    ------
    ParameterError
        One line naming the option, what was expected and what came.
    """
    expect(isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0, "seed",
           "an integer >= 0", seed, ParameterError)
    if n_jobs is None:
        n_jobs = 1 if device is not None else default_jobs(quick)
    int_jobs = isinstance(n_jobs, int) and not isinstance(n_jobs, bool)
    max_jobs = 4 * max(1, os.cpu_count() or 1)     # beyond that: a typo, not a speed-up
    expect(int_jobs and (1 <= n_jobs <= max_jobs or n_jobs == -1), "jobs",
           f"an integer in [1, {max_jobs}] (4 per core; or -1 for all cores)", n_jobs,
           ParameterError)
    expect(scheduler is None or (isinstance(scheduler, str) and scheduler.strip() != ""),
           "scheduler", "a Dask scheduler address such as tcp://host:8786", scheduler,
           ParameterError)
    expect(integrator is None or integrator in INTEGRATORS, "integrator",
           f"one of {', '.join(INTEGRATORS)}", integrator, ParameterError)
    if device is not None:
        from ..equipment.udp import parse_device_url
        parse_device_url(device)
        expect(n_jobs == 1, "jobs", "1 with --device (one device runs one run at a time)",
               n_jobs, ParameterError)
        expect(scheduler is None, "scheduler", "none with --device (the runs are measured on "
               "the device, one after another)", scheduler, ParameterError)
        expect(integrator is None, "integrator", "none with --device (the device integrates "
               "itself)", integrator, ParameterError)
    return n_jobs


def make_config(preset: str = "paper", *, seed: int = 0, quick: bool = False,
                n_jobs: int | None = None, scheduler: str | None = None,
                viscoelasticity=None, trajectory=None,
                integrator: str | None = None, device: str | None = None) -> StudyConfig:
    """Validate the user's choices and build the study configuration.

    Parameters
    ----------
    preset : str or path
        Preset name (``"paper"``, ``"flexible"``) or a parameter TOML file.
    seed : int
        Study seed, an integer >= 0.
    quick : bool
        Reduced design for a smoke test.
    n_jobs : int, optional
        Local worker processes (>= 1, or -1 for all cores); default :func:`default_jobs`.
    scheduler : str, optional
        Dask scheduler address; overrides ``n_jobs``.
    viscoelasticity : str or path, optional
        Viscoelasticity entry or user TOML file (default :data:`viscoarm.human.DEFAULT_ENTRY`;
        :func:`load_gains`).
    trajectory : str or path, optional
        Target trajectory CSV (default: the default reach; :func:`load_target`).
    integrator : {"exp4", "rk4", "ros2"}, optional
        Sets the preset's ``equipment.integrator`` (the simulated arm's integrator; default:
        the preset's, EXP4 in the shipped ones). ``"rk4"`` is the reference (each flexible-arm
        run about 8x dearer than EXP4; the full study on the paper preset 24 s -> 32 s on the
        development machine); ``"ros2"`` is about 30x cheaper than RK4 at the accuracy
        documented in :mod:`viscoarm.loop.fused`.
    device : str, optional
        ``udp://HOST:PORT`` of the device every run is measured on (module docstring); needs
        one job and no scheduler, and no ``integrator`` (the device integrates itself).

    Raises
    ------
    ParameterError, InputFileError
        One-line message for a bad seed, job count, preset (from ``load_params``),
        viscoelasticity entry or file, or trajectory file.
    """
    from ..dynamics.validation import check_arm
    from ..studies.operator import K_VALUES, MISMATCHES
    from ..studies.paper_tables import PAPER_CS
    from ..trajectories import default_trajectory

    n_jobs = check_options(seed=seed, quick=quick, n_jobs=n_jobs, scheduler=scheduler,
                           integrator=integrator, device=device)
    params = check_arm(load_params(preset))
    if integrator is not None:
        params = params.replace(**{"equipment.integrator": integrator})
    if quick:
        params = params.replace(**{"arm.n_modes": 0})
    default_trajectory(params)          # fail now, not in stage 2, if the arm cannot do the reach
    human, R, D, ve_digest = load_gains(viscoelasticity, params)
    traj, traj_digest = load_target(trajectory, params)
    n_seeds = 1 if quick else 3
    seeds = tuple(SEED_STRIDE * seed + i for i in range(n_seeds))
    return StudyConfig(
        preset=str(preset), params=params, seed=seed, quick=bool(quick),
        noise_seeds=seeds,
        Cs=QUICK_CS if quick else tuple(PAPER_CS),
        ks=QUICK_KS if quick else tuple(K_VALUES),
        mismatches=QUICK_MISMATCHES if quick else tuple(MISMATCHES),
        refinement_iterations=2 if quick else 3, beyond_quick=bool(quick),
        beyond_n_modes=int(params.arm.n_modes), beyond_seeds=seeds[:1], n_jobs=n_jobs,
        scheduler=scheduler,
        viscoelasticity=None if viscoelasticity is None else str(viscoelasticity),
        viscoelasticity_sha256=ve_digest, human=human, R=R, D=D,
        trajectory_file=None if trajectory is None else str(trajectory),
        trajectory_sha256=traj_digest, traj=traj, integrator_option=integrator,
        device=None if device is None else str(device))


def canonical_json(obj) -> str:
    """Deterministic JSON text (sorted keys, no spaces) used for cache keys."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=jsonable)


#: Source files that cannot change a stage's numbers or figures (command line, benchmarks,
#: hardware and Monte Carlo tools, the report's presentation, redone on every run): left out of
#: :func:`code_digest` so that editing them keeps the cache.
DIGEST_EXCLUDE = ("cli/", "bench/", "studies/montecarlo", "loop/realtime.py", "loop/preflight.py",
                  "loop/ticklog.py", "loop/device.py", "loop/positioning.py", "loop/journal.py", "equipment/udp.py", "equipment/device_server.py",
                  "equipment/mujoco_backend.py", "report/html.py", "report/terminal.py",
                  "report/reproduce.py", "report/publication.py", "report/results.py",
                  "report/compare.py", "report/schema.py")


@functools.lru_cache(maxsize=2)
def code_digest(exclude: tuple = DIGEST_EXCLUDE) -> str:
    """SHA-256 of the package's source and data files (``viscoarm/**/*.py``, ``*.toml``, less
    ``exclude``, by default :data:`DIGEST_EXCLUDE`), so that a changed model, controller or
    study invalidates the cache even without a version bump (a development checkout); computed
    once per process (~5 ms). ``exclude=()`` digests every file (the study memo of
    :mod:`viscoarm.report.warm`, which holds the report's own output)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for p in sorted(list(root.rglob("*.py")) + list(root.rglob("*.toml"))):
        rel = p.relative_to(root).as_posix()
        if "__pycache__" in p.parts or (exclude and rel.startswith(exclude)):
            continue
        h.update(rel.encode())
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def stage_key(stage_id: str, settings: dict, upstream: dict) -> str:
    """Cache key of a stage: SHA-256 of its settings, its upstream stages' keys, the package
    version, :func:`code_digest` and :data:`REPORT_FORMAT_VERSION` (hex, 64 digits)."""
    body = canonical_json({"stage": stage_id, "settings": settings, "upstream": upstream,
                           "version": __version__, "code": code_digest(),
                           "format": REPORT_FORMAT_VERSION})
    return hashlib.sha256(body.encode()).hexdigest()
