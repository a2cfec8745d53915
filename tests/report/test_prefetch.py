"""The study's background import of a late stage's module (report.reproduce.prefetch_import)."""
from __future__ import annotations

import sys

import importlib


def test_prefetch_imports_the_module_and_ignores_a_missing_one():
    R = importlib.import_module("viscoarm.report.reproduce")
    sys.modules.pop("colorsys", None)                       # a small stdlib module, unimported
    R.prefetch_import("colorsys").join(timeout=60)
    assert "colorsys" in sys.modules
    t = R.prefetch_import("viscoarm_no_such_module_for_the_test")
    t.join(timeout=60)
    assert not t.is_alive() and "viscoarm_no_such_module_for_the_test" not in sys.modules
    assert R.PREFETCH_MODULE == "control"        # the linear-analysis stage's python-control
