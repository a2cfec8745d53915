"""The numbers do not depend on where the runs execute: serial vs a Dask cluster (--scheduler)."""
from __future__ import annotations

import pytest

from viscoarm.report import run_stages
from viscoarm.report.config import make_config

pytestmark = pytest.mark.reproduce


def test_operator_stage_on_dask_equals_serial(tmp_path):
    distributed = pytest.importorskip("distributed")
    serial, _ = run_stages(make_config("paper", quick=True, n_jobs=1), tmp_path / "serial",
                           only=["operator"])
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        cfg = make_config("paper", quick=True, scheduler=cluster.scheduler_address)
        dask, recs = run_stages(cfg, tmp_path / "dask", only=["operator"])
    assert [r["status"] for r in recs] == ["computed"]
    assert dask["operator"].key == serial["operator"].key     # the scheduler is not in the key
    a, b = serial["operator"].data, dask["operator"].data
    assert a["k_sweep"] == b["k_sweep"] and a["ablation"] == b["ablation"]
