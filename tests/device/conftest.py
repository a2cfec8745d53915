"""Device tests: loopback addresses only (the arms are served by devicearms.py)."""
import pytest


@pytest.fixture(autouse=True)
def _loopback_only(monkeypatch):
    monkeypatch.setenv("VISCOARM_LOOPBACK_ONLY", "1")
