"""The identifications of the hidden test arms (identification_arms.py), made once."""
from __future__ import annotations

import pytest

from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.studies.identification import identify_device

from identification_arms import P, hidden_arm


@pytest.fixture(scope="session")
def identified(tmp_path_factory):
    """kind -> (hidden Params, Identification, [fit log, validation log]), identified once."""
    cache = {}

    def get(kind):
        if kind not in cache:
            H = hidden_arm(kind)
            folder = tmp_path_factory.mktemp(f"ident-{kind}")
            ident, logs = identify_device(SimulatedArm(H, seed=1), P, log_prefix=folder / kind,
                                          seed=0, name=f"identified-{kind}")
            cache[kind] = (H, ident, logs)
        return cache[kind]
    return get
