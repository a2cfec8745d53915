"""Atomic file writes for the learning layer (datasets, model files): the destination folder
must exist (see :mod:`viscoarm.fileio`)."""
from __future__ import annotations

from functools import partial

from ..fileio import atomic_write_bytes as _bytes, atomic_write_text as _text

atomic_write_bytes = partial(_bytes, make_parents=False)
atomic_write_text = partial(_text, make_parents=False)
