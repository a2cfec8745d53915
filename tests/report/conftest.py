"""Shared fixtures of the report tests: one quick reproduce study per test session.

The quick study (``viscoarm reproduce --quick``, about 10-20 s on the 2-core machine) runs once
through the CLI into a session temporary folder; tests that change a folder work on a copy.
Tests that run a study are marked ``reproduce`` (``pytest -m "not reproduce"`` skips them).
"""
from __future__ import annotations

import json
import shutil
import time

import pytest


def pytest_configure(config):
    config.addinivalue_line("markers", "reproduce: runs (part of) the quick reproduce study "
                                       "(about 10-20 s each)")


@pytest.fixture(scope="session")
def quick_study(tmp_path_factory):
    """``(folder, results dict, wall time [s])`` of one cold quick study run through the CLI."""
    from viscoarm.cli.main import main

    out = tmp_path_factory.mktemp("quick") / "study"
    t0 = time.perf_counter()
    code = main(["reproduce", "--quick", "--out", str(out)])
    wall = time.perf_counter() - t0
    assert code == 0
    return out, json.loads((out / "results.json").read_text()), wall


@pytest.fixture
def study_copy(quick_study, tmp_path):
    """A private copy of the quick study folder (to corrupt, rerun, ...)."""
    src, res, _ = quick_study
    dst = tmp_path / "copy"
    shutil.copytree(src, dst)
    return dst, res
