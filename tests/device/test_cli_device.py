"""The paper's workflow on an arm the client does not know, through ``--device``: PD data logged
on the device, the SVR fitted to it, the controllers run there; and what goes wrong on the way
(other counts per revolution, a device gone mid-study, a move that cannot finish)."""
import json
import threading
import time

import numpy as np
import pytest

from devicearms import device_sim, serve
from viscoarm.cli.main import main
from viscoarm.params import load_params


def _run(capfd, argv):
    code = main(argv)
    out, err = capfd.readouterr()
    return code, out, err


@pytest.mark.parametrize("arm", ["heavy_elbow", "soft_link"])
def test_train_on_the_device_then_svr_beats_no_feedforward_there(capfd, tmp_path, arm):
    with device_sim(arm) as (url, _):
        code, out, err = _run(capfd, ["train", "--device", url, "--out", str(tmp_path / "m.npz"),
                                      "--json"])
        assert code == 0, err
        meta = json.loads(out)
        assert meta["device"]["url"] == url and meta["device"]["hold"]
        assert meta["device"]["measured"] == len(meta["trajectories"])    # every PD run there
        rmse = {}
        for ff in (["--feedforward", "none"],
                   ["--feedforward", "svr", "--model", str(tmp_path / "m.npz")]):
            code, out, err = _run(capfd, ["run", "--device", url, *ff, "--json",
                                          "--log", str(tmp_path / f"{ff[1]}.ticks.jsonl")])
            assert code == 0, err
            res = json.loads(out)
            assert res["device"]["url"] == url and res["device"]["move"]["settled_s"] > 0
            assert res["faults"] == []
            rmse[ff[1]] = np.asarray(res["rmse"])
    assert np.all(rmse["svr"] < rmse["none"]), rmse          # both links


def test_counts_per_revolution_other_than_the_presets_fail_before_any_voltage(capfd,
                                                                              tmp_path):
    other = load_params("paper").replace(**{"equipment.encoder_counts": (8192, 4096)})
    with serve(other) as srv:
        for argv in (["run", "--device", srv.url],
                     ["train", "--device", srv.url, "--out", str(tmp_path / "m.npz")],
                     ["reproduce", "--device", srv.url, "--quick", "--out",
                      str(tmp_path / "study")]):
            code, out, err = _run(capfd, argv)
            lines = err.strip().splitlines()
            assert code == 2 and len(lines) == 1, err
            assert "counts per revolution" in lines[0] and "(8192, 4096)" in lines[0]
        assert len(srv.commands) == 0                     # no RESET, no WRITE reached it
        assert not (tmp_path / "m.npz").exists()
        assert not (tmp_path / "study" / "results.json").exists()


def test_a_device_gone_mid_study_is_exit_3_with_the_completed_runs_kept(capfd, tmp_path):
    out_dir = tmp_path / "study"
    with serve("heavy_elbow") as srv:
        def pull_the_plug():
            end = time.monotonic() + 300
            while time.monotonic() < end:
                if list(out_dir.glob("cache/journal/c_sweep-*/run-00002.done.json")):
                    srv.stop()
                    srv.close()
                    return
                time.sleep(0.01)
        th = threading.Thread(target=pull_the_plug, daemon=True)
        th.start()
        code, out, err = _run(capfd, ["reproduce", "--device", srv.url, "--quick", "--out",
                                      str(out_dir)])
        th.join(5)
    lines = [x for x in err.strip().splitlines() if x.startswith("viscoarm: error")]
    assert code == 3 and len(lines) == 1 and "safety fault (link)" in lines[0], err
    kept = sorted(out_dir.glob("cache/journal/c_sweep-*/run-*.done.json"))
    assert len(kept) >= 2                                 # the completed runs are kept
    assert list(out_dir.glob("cache/training-*/entry.json"))     # and the finished stage
    assert not (out_dir / "results.json").exists()


def test_a_move_that_cannot_finish_is_exit_3_with_the_outputs_zero(capfd, tmp_path):
    """A frozen shoulder encoder: the move to the start posture of the second run pushes and
    sees no motion; the supervisor faults, zeroes the outputs, the command ends with exit 3."""
    with serve("heavy_elbow", faults=["freeze:joint=1,at=0"]) as srv:
        _run(capfd, ["run", "--device", srv.url, "--log", str(tmp_path / "a.jsonl")])
        code, out, err = _run(capfd, ["run", "--device", srv.url, "--log",
                                      str(tmp_path / "b.jsonl")])
        lines = err.strip().splitlines()
        assert code == 3 and len(lines) == 1 and "safety fault (freeze)" in lines[0], err
        assert srv.commands[-1][1:] == (0.0, 0.0)
