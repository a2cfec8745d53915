"""A study that stops (a safety fault on the device, Ctrl-C) keeps the cache entries of the
stages that finished before: with the writer thread, their commits are made, not dropped; on a
device there is no writer thread (files written in turn, nothing competing with the device's
loop)."""
from __future__ import annotations

import threading
import time

import pytest

from viscoarm.errors import SafetyFault
from viscoarm.report import stages as S
from viscoarm.report.config import make_config
from viscoarm.report.reproduce import run_stages


def _slow_figure():
    time.sleep(0.5)                 # still drawing when the next stage stops the study
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots()
    ax.plot([0, 1])
    return fig


class _Runner:
    url = "udp://127.0.0.1:1"
    journal = None


def _stages(monkeypatch, exc, threads):
    def first(ctx):
        threads.append(threading.current_thread().name)
        ctx.save_figure("fig_a", lambda: (threads.append(threading.current_thread().name),
                                          _slow_figure())[1],
                        paper_figure=None, title="a", caption="a")
        return {}

    def second(ctx):
        raise exc

    monkeypatch.setattr(S, "STAGES", (
        S.Stage("viscoelasticity", "1", "A", (), lambda c: {"a": 1}, first, lambda c: 1),
        S.Stage("training", "2", "B", (), lambda c: {"b": 1}, second, lambda c: 1)))


@pytest.mark.parametrize("exc,device", [(KeyboardInterrupt(), False),
                                        (SafetyFault("the device stopped answering"), True)])
def test_the_stage_before_the_stop_is_committed(tmp_path, monkeypatch, exc, device):
    threads = []
    _stages(monkeypatch, exc, threads)
    cfg = make_config(quick=True, n_jobs=1)
    with pytest.raises(type(exc)):
        run_stages(cfg, tmp_path, runner=_Runner() if device else None)
    (entry,) = tmp_path.glob("cache/viscoelasticity-*/entry.json")
    assert (entry.parent / "figures" / "fig_a.png").is_file()
    assert not list(tmp_path.glob("cache/training-*/entry.json"))
    stage_thread, figure_thread = threads
    if device:          # no second thread while a device runs
        assert figure_thread == stage_thread
    else:
        assert figure_thread.startswith("viscoarm-writer")
