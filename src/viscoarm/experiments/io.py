"""Atomic file writing for the experiments layer (see :mod:`viscoarm.fileio`)."""
from ..fileio import atomic_write_bytes, atomic_write_json, atomic_write_text

__all__ = ["atomic_write_bytes", "atomic_write_text", "atomic_write_json"]
