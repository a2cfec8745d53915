"""The progress display starts its refresh thread with the first stage, not when entered: the
study forks its helper processes in between, and a fork must copy a process of one thread."""
from __future__ import annotations

import io
import threading
from types import SimpleNamespace

from rich.console import Console

from viscoarm.report.terminal import RichReporter


def test_the_display_starts_no_thread_before_the_first_stage():
    console = Console(file=io.StringIO(), force_terminal=True, width=80)
    before = set(threading.enumerate())
    stage = SimpleNamespace(id="viscoelasticity", number="1")
    with RichReporter(console) as rep:
        assert set(threading.enumerate()) == before          # entered: no refresh thread yet
        rep.stage_start(stage, 2)
        started = set(threading.enumerate()) - before
        assert started                                       # the display runs now
        rep.stage_progress(stage, 1)
        rep.stage_end(stage, {"status": "computed", "wall_s": 0.5, "error": None})
    for t in started:                                        # and stops with the block
        t.join(timeout=10)
        assert not t.is_alive()
    assert "viscoelasticity" in console.file.getvalue()
