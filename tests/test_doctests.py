"""The Examples sections of the top-level API run as doctests."""
import doctest
import importlib

import pytest

MODULES = ["viscoarm", "viscoarm.params.loader", "viscoarm.trajectories",
           "viscoarm.equipment.simulated", "viscoarm.control.system", "viscoarm.loop.reference",
           "viscoarm.loop.engine", "viscoarm.loop.run", "viscoarm.report.reproduce",
           "viscoarm.analysis.linear", "viscoarm.analysis.loops", "viscoarm.analysis.summary",
           "viscoarm.analysis.lqr", "viscoarm.envs.reach"]


@pytest.mark.parametrize("name", MODULES)
def test_examples(name, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    mod = importlib.import_module(name)
    res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert res.attempted > 0, f"{name} has no examples"
    assert res.failed == 0, f"{res.failed} of {res.attempted} examples of {name} failed"
