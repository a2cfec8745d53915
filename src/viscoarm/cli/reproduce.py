"""``viscoarm reproduce``: the paper's whole study in one command.

Writes DIR (default ``./viscoarm-results``): results.json, report.html, figures/, runs/,
datasets/, models/ and the stage cache (see :mod:`viscoarm.report.reproduce`). Run again with
the same arguments on the same folder, it reuses every finished stage. ``--viscoelasticity`` and
``--trajectory`` change the feedback gains and the target (:mod:`viscoarm.report.config`). Bad
input (missing preset file, negative seed, --out naming a file, a bad viscoelasticity entry or
trajectory file) -> one line ``viscoarm: error: ...``, exit code 2; a
stage that fails -> the report is still written, marked incomplete, exit code 1.
"""
from __future__ import annotations

import click

from ..params import INTEGRATORS
from .main import cli


@cli.command("reproduce")
@click.option("--out", "out_dir", default="viscoarm-results", show_default=True,
              metavar="DIR", help="Output folder (created; reused with its cache if it exists).")
@click.option("--preset", default="paper", show_default=True, metavar="NAME|FILE",
              help="Parameter preset (paper, flexible) or a TOML parameter file.")
@click.option("--seed", type=click.IntRange(0, None), default=0, show_default=True,
              help="Study seed (integer >= 0); noise seeds 100*seed + i.")
@click.option("--quick", is_flag=True,
              help="Reduced study for a smoke test (1 noise seed, fewer C and k values, rigid "
                   "arm).")
@click.option("--jobs", "n_jobs", type=int, default=None, metavar="N",
              help="Local worker processes (default 1 with --quick, else 2; -1 = all cores).")
@click.option("--scheduler", default=None, metavar="ADDR",
              help="Dask scheduler address (tcp://host:8786): run the sweeps on that cluster.")
@click.option("--viscoelasticity", default=None, metavar="NAME|FILE",
              help="Human viscoelasticity for the feedback gains: an entry of `viscoarm "
                   "viscoelasticity list` or a TOML file, scaled to the robot (default "
                   "shadmehr1994).")
@click.option("--trajectory", default=None, metavar="FILE",
              help="Target trajectory CSV (columns t, theta1, theta2 in s, rad) in place of "
                   "the default reach.")
@click.option("--integrator", type=click.Choice(list(INTEGRATORS)), default=None,
              help="Integrator of the simulated arm (default: the preset's, exp4, which "
                   "solves the stiff flexible mode exactly: each flexible run ~8x cheaper than "
                   "rk4 at the reference's accuracy); rk4 is the reference (the full paper "
                   "study 24 s -> 32 s on the development machine); ros2 steps over the mode "
                   "(~30x cheaper than rk4, less accurate). "
                   "Flexible arms only: on the rigid arm (--quick) exp4 is RK4 and ros2 is "
                   "slower and less accurate.")
@click.option("--device", default=None, metavar="URL",
              help="udp://HOST:PORT: measure every run of the study on that device (--preset "
                   "is the controllers' model); one run at a time, each started by a supervised "
                   "move to its start posture; a study killed and run again keeps its runs.")
@click.option("--key", "key_path", type=click.Path(dir_okay=False), default=None,
              help="Shared key file of a device that authenticates (with --device).")
def reproduce(out_dir, preset, seed, quick, n_jobs, scheduler, viscoelasticity,
              trajectory, integrator, device, key_path) -> int:
    """Run the paper's study (section 5) on the simulated arm, or measured on a device, and
    write the report."""
    import time

    from rich.console import Console

    from ..report.reproduce import reproduce as run
    from ..report.terminal import RichReporter, print_summary

    from ..errors import ParameterError
    if key_path is not None and device is None:
        raise ParameterError("--key: expected only with --device, got it without")
    key = None
    if key_path is not None:
        from ..equipment.packets import load_key
        key = load_key(key_path)
    t0 = time.perf_counter()
    err = Console(stderr=True)
    with RichReporter(err) as rep:
        res = run(out_dir, preset=preset, seed=seed, quick=quick, n_jobs=n_jobs,
                  scheduler=scheduler, reporter=rep, viscoelasticity=viscoelasticity,
                  trajectory=trajectory, integrator=integrator, device=device, key=key)
    print_summary(res, Console(), out_dir)
    click.echo(f"total {time.perf_counter() - t0:.1f} s")
    return 0 if res["complete"] else 1
