"""Drawing the plants of a Monte Carlo study: sample i from its own generator, so a study of N
runs is the first N runs of any larger one with the same seed."""
from __future__ import annotations

import numpy as np

from ...errors import ParameterError
from ...params import Params
from ...params.loader import params_from_dict
from .config import MonteCarloConfig

def sample_generator(seed: int, index: int) -> np.random.Generator:
    """The generator of sample ``index`` of a study with ``seed`` (independent of N)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def sample_plant(nominal: Params, config: MonteCarloConfig, seed: int, index: int):
    """Draw sample ``index``: ``(params, noise_seed, values)``.

    ``values`` (n_columns,) are the drawn numbers in :meth:`MonteCarloConfig.columns` order. Raises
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
