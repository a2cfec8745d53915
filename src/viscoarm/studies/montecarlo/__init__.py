"""Monte Carlo robustness: one controller, N simulated arms drawn around the nominal parameters.

The controller is designed once on the nominal parameters (its gains, its known chain, its
nominal model, its feedforward plan); the *plant* of each run is drawn from the distributions of
a TOML configuration (default :data:`~.config.DEFAULT_CONFIG`, format in that file's header): inertias,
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
from .config import (DEFAULT_CONFIG, DISTRIBUTIONS, MonteCarloConfig, Uncertainty, config_from_dict,
                     load_config, parse_controller)
from .sampling import sample_generator, sample_plant

__all__ = ["DEFAULT_CONFIG", "DISTRIBUTIONS", "MonteCarloConfig", "Uncertainty",
           "config_from_dict", "load_config", "sample_generator", "sample_plant",
           "MonteCarloResult", "build_controller", "parse_controller", "run_study"]


def __getattr__(name):
    # the study itself imports the compiled loop (numba): loaded when asked for, so that
    # reading and checking a configuration stays light (the command line checks first)
    if name in ("MonteCarloResult", "build_controller", "run_study"):
        from . import study
        return getattr(study, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
