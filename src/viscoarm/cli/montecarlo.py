"""``viscoarm montecarlo``: robustness of a controller over parameter uncertainty.

Prints the RMSE distribution per link (mean, std, percentiles) over N simulated arms drawn from
the configuration's distributions, and the failures (state blow-up, divergence, joint/speed
limit). ``--json`` prints the summary as JSON on stdout; ``--out FILE`` (.json or .csv) writes
every run. Bad input (unknown controller, malformed config, missing model) -> exit code 2.
"""
from __future__ import annotations

import json
import os

import click

from .common import check_out_file
from .main import cli


@cli.command("montecarlo")
@click.option("--n", "n", type=click.IntRange(1, None), required=True, help="Number of runs.")
@click.option("--controller", default="viscoelastic", show_default=True,
              help="FEEDBACK[+FEEDFORWARD][+operator]: pd, viscoelastic, lqr (designed on the "
                   "linear model), viscoelastic+mechanical, viscoelastic+operator, "
                   "viscoelastic+svr (needs --model), full (= viscoelastic+svr+operator).")
@click.option("--config", "config_path", type=click.Path(dir_okay=False), default=None,
              help="TOML file of the distributions and study settings (default: the shipped "
                   "montecarlo_default.toml).")
@click.option("--seed", type=click.IntRange(0, None), default=0, show_default=True,
              help="Study seed (run i draws from SeedSequence(seed, spawn_key=(i,))).")
@click.option("--workers", type=click.IntRange(1, None), default=1, show_default=True,
              help="Processes running the study: this one and WORKERS - 1 more (local).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Dask scheduler address (tcp://host:8786): run the chunks on that cluster.")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
              help="SVR model file (for controllers with +svr).")
@click.option("--chunk-size", type=click.IntRange(1, None), default=None,
              help="Runs per task (default: about eight tasks per worker, at most 250; with "
                   "--workers > 1, tasks that shrink towards the end).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@click.option("--out", "out_path", type=click.Path(dir_okay=False), default=None,
              help="Write the study (summary and every run) to FILE.json or FILE.csv.")
def montecarlo(n, controller, config_path, seed, workers, scheduler, model_path, chunk_size,
               as_json, out_path) -> int:
    """Monte Carlo robustness study of a controller over parameter uncertainty."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from ..errors import ParameterError
    from ..studies.montecarlo.config import load_config, parse_controller

    if out_path is not None and not out_path.endswith((".json", ".csv")):
        raise ParameterError(f"--out: expected a .json or .csv file name, got {out_path!r}")
    check_out_file(out_path, derived=lambda p: (p, p.with_suffix(".summary.json"))
                   if p.suffix == ".csv" else (p,))      # before the study, not after it
    max_workers = 4 * max(1, os.cpu_count() or 1)
    if workers > max_workers:
        raise ParameterError(f"--workers: expected at most {max_workers} local processes (4 per "
                             f"core of this machine), got {workers}")
    spec = parse_controller(controller)                 # fail fast on a bad name
    if spec["feedforward"] == "svr" and model_path is None:
        raise ParameterError(f"--model: expected an SVR model file for controller {controller!r}, "
                             "got none")
    config = load_config(config_path)
    if scheduler is None and workers > 1 and spec["feedforward"] != "svr":
        # every input checked (the simulated arm of the configuration too): start the helper
        # processes now, so that their imports overlap with this process's
        from ..dynamics.validation import check_arm
        from ..params import load_params
        from ..studies.parallel import start_helpers
        p = load_params(config.preset)
        check_arm(p if config.n_modes is None else p.replace(**{"arm.n_modes": config.n_modes}))
        start_helpers(workers - 1, "viscoarm.studies.montecarlo.study")
    from ..studies.montecarlo.study import run_study

    err = Console(stderr=True)
    # redrawn at each finished chunk, without rich's refresh thread: the study forks its
    # helper processes while the bar is shown, and a fork must copy a process of one thread
    with Progress(TextColumn("montecarlo"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=err, transient=True, auto_refresh=False,
                  disable=not err.is_terminal) as bar:
        task = bar.add_task("runs", total=n)
        result = run_study(n, controller, config=config_path, seed=seed, workers=workers,
                           scheduler=scheduler, model=model_path, chunk_size=chunk_size,
                           progress=lambda done, total: bar.update(task, completed=done,
                                                                   refresh=True))
    summary = result.summary()
    if out_path is not None:
        result.save(out_path)
    if as_json:
        click.echo(json.dumps(summary, indent=1))
        return 0
    _print_summary(summary, out_path)
    return 0


def _print_summary(s: dict, out_path) -> None:
    from rich.console import Console
    from rich.table import Table

    con = Console()
    t = Table(title=f"Monte Carlo: {s['controller']}, {s['n']} runs ({s['n_ok']} ok), "
                    f"preset {s['preset']}, seed {s['seed']}")
    cols = ["mean", "std", "min", "p5", "p25", "p50", "p75", "p95", "max"]
    t.add_column("RMSE [mrad]")
    for c in cols:
        t.add_column(c, justify="right")
    for link in ("link1", "link2"):
        st = s["rmse_rad"][link]
        t.add_row(link, *["-" if st[c] is None else f"{1e3 * st[c]:.2f}" for c in cols])
    con.print(t)
    nom = s["nominal_rmse_rad"]
    f = s["failures"]
    con.print(f"nominal plant RMSE: {1e3 * nom[0]:.2f} / {1e3 * nom[1]:.2f} mrad; failures: "
              f"{f['nan']} nan, {f['diverged']} diverged, {f['fault']} fault "
              f"({100 * s['failure_rate']:.1f} %); saturated ticks {100 * s['saturated_mean']:.2f} %")
    rps = s["runs_per_s"]
    con.print(f"{s['wall_time_s']:.2f} s, {rps:.0f} runs/s, backend {s['backend']}, "
              f"config {s['config']}" + (f"; written {out_path}" if out_path else ""))
