"""Monte Carlo robustness study: configuration, sampling, reproducibility, execution backends
(serial, joblib, Dask local cluster) and the CLI."""
from __future__ import annotations

import json

import numpy as np
import pytest

from viscoarm.cli.main import main
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.errors import InputFileError, ParameterError
from viscoarm.loop.reference import run_closed_loop
from viscoarm.loop.fused import fast_run
from viscoarm.studies.montecarlo import (MonteCarloConfig, Uncertainty, build_controller,
                                             config_from_dict, load_config, parse_controller,
                                             run_study, sample_plant)
from viscoarm.trajectories import default_trajectory
from viscoarm.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params("paper")


@pytest.fixture(scope="module")
def short(params):
    return default_trajectory(params, t_hold_before=0.2, t_move=0.5, t_hold_after=0.3)


@pytest.fixture(scope="module")
def config():
    return load_config()


def test_default_config(config):
    fields = [u.field for u in config.uncertainties]
    assert "arm.m_e" in fields and "equipment.deadzone_right" in fields
    assert "equipment.encoder_noise" in fields and "equipment.servo_gain" in fields
    assert config.n_modes == 0 and config.integrator is None and config.preset == "paper"
    assert len(config.columns()) == sum(u.n_values for u in config.uncertainties)


@pytest.mark.parametrize("data, match", [
    ({"arm": {"m_x": {"dist": "normal", "rel_std": 0.1}}}, "unknown parameter arm.m_x"),
    ({"arm": {"m_e": {"dist": "gamma", "k": 1}}}, "dist"),
    ({"arm": {"m_e": {"dist": "normal"}}}, "std or rel_std"),
    ({"arm": {"m_e": {"dist": "normal", "rel_std": -1}}}, ">= 0"),
    ({"arm": {"m_e": {"dist": "uniform", "low": 2, "high": 1}}}, "low <= high"),
    ({"arm": {"m_e": {"dist": "normal", "rel_std": [0.1, 0.2]}}}, "expected a number"),
    ({"arm": {"n_modes": {"dist": "fixed", "value": 2}}}, "real-valued"),
    ({"equipment": {"Kt": {"dist": "normal", "std": [1, 2, 3]}}}, "joint 1, joint 2"),
    ({"study": {"integrator": "euler"}}, "integrator"),
    ({"study": {"divergence": 0}}, "divergence"),
    ({"sweep": {}}, "unknown top-level"),
    ({"arm": {"m_e": {"dist": "normal", "rel_std": 0.1, "low": 1}}}, "unknown argument"),
])
def test_config_errors(data, match):
    with pytest.raises(InputFileError, match=match):
        config_from_dict(data, "test.toml")


def test_config_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[arm.m_e]\ndist = \n")
    with pytest.raises(InputFileError, match="bad.toml"):
        load_config(bad)
    with pytest.raises(InputFileError, match="readable"):
        load_config(tmp_path / "missing.toml")


def test_distributions_have_the_stated_moments():
    rng = np.random.default_rng(0)
    n = 20000

    def draws(dist, nominal, **args):
        u = Uncertainty("arm.x", dist, args, per_joint=np.ndim(nominal) > 0)
        return np.array([u.draw(rng, nominal) for _ in range(n)])

    x = draws("normal", 2.0, rel_std=0.1)[:, 0]
    assert abs(x.mean() - 2.0) < 4 * 0.2 / np.sqrt(n) and abs(x.std() / 0.2 - 1) < 0.03
    x = draws("uniform", (0.2, -0.2), rel_low=0.5, rel_high=1.5)
    assert x[:, 0].min() >= 0.1 and x[:, 0].max() <= 0.3
    assert x[:, 1].min() >= -0.3 and x[:, 1].max() <= -0.1          # negative nominal
    assert abs(x[:, 0].mean() - 0.2) < 0.003
    x = draws("lognormal", 1e-5, sigma=0.2)[:, 0]
    assert abs(np.median(x) / 1e-5 - 1) < 0.01 and abs(np.log(x / 1e-5).std() - 0.2) < 0.005
    x = draws("uniform", (1.0, 1.0), low=[0.0, 2.0], high=[1.0, 3.0])
    assert x[:, 0].max() <= 1.0 and x[:, 1].min() >= 2.0
    np.testing.assert_array_equal(draws("fixed", 3.0, value=0.5)[:5, 0], 0.5)


def test_sampling_is_per_index_and_validated(params, config):
    p3, s3, v3 = sample_plant(params, config, 7, 3)
    p3b, s3b, v3b = sample_plant(params, config, 7, 3)
    assert p3 == p3b and s3 == s3b and np.array_equal(v3, v3b)
    assert sample_plant(params, config, 8, 3)[1] != s3
    assert p3.arm.m_e == v3[config.columns().index("arm.m_e")]
    assert p3.equipment.Kt[1] == v3[config.columns().index("equipment.Kt[2]")]
    wide = config_from_dict({"arm": {"m_e": {"dist": "normal", "rel_std": 5.0}}})
    with pytest.raises(ParameterError, match="Monte Carlo sample .* arm.m_e"):
        for i in range(50):
            sample_plant(params, wide, 0, i)


def test_study_runs_equal_fast_and_reference_runs(params, config, short):
    res = run_study(4, "viscoelastic+operator", config=config, seed=3, traj=short)
    cs = build_controller("viscoelastic+operator", params, short, config)
    for i in (0, 3):
        p, s, _ = sample_plant(params, config, 3, i)
        run = fast_run(p, cs, short, seed=s, n_modes=0, describe=False)
        np.testing.assert_allclose(res.rmse[i], run.rmse(), rtol=0, atol=1e-12)
    p, s, _ = sample_plant(params, config, 3, 1)
    ref = run_closed_loop(SimulatedArm(p, n_modes=0), cs, short, seed=s)
    np.testing.assert_allclose(res.rmse[1], ref.rmse(), rtol=0, atol=1e-9)
    assert res.noise_seeds.tolist() == [sample_plant(params, config, 3, i)[1] for i in range(4)]


def test_prefix_and_chunking_and_joblib_give_the_same_study(config, short):
    a = run_study(6, "pd", config=config, seed=1, traj=short)
    b = run_study(9, "pd", config=config, seed=1, traj=short, chunk_size=2)
    c = run_study(6, "pd", config=config, seed=1, traj=short, workers=2, chunk_size=3)
    np.testing.assert_array_equal(a.rmse, b.rmse[:6])
    np.testing.assert_array_equal(a.values, b.values[:6])
    np.testing.assert_array_equal(a.rmse, c.rmse)
    assert c.backend.startswith("local (2 processes")
    d = run_study(9, "pd", config=config, seed=1, traj=short, workers=3, chunk_size=1)
    np.testing.assert_array_equal(b.rmse, d.rmse)
    np.testing.assert_array_equal(b.values, d.values)
    np.testing.assert_array_equal(b.noise_seeds, d.noise_seeds)


def test_shared_tasks_shrink_towards_the_end_of_the_queue():
    """Local workers share one queue: the default tasks cover every run once, in order, and
    shrink (so that the last ones, which this process cannot take back from a helper, are
    small); a given chunk size and the serial default are one size."""
    from viscoarm.studies.montecarlo.study import CHUNK_MAX, CHUNK_MIN_SHARED, _chunks
    for n in (1, 7, 20, 21, 999, 2000, 10 ** 5):
        b = _chunks(n, 2, None, shrinking=True)
        assert b[0][0] == 0 and b[-1][1] == n
        assert all(b[i][1] == b[i + 1][0] for i in range(len(b) - 1))
        sizes = [stop - start for start, stop in b]
        assert sizes == sorted(sizes, reverse=True)
        assert max(sizes) <= CHUNK_MAX and all(s >= CHUNK_MIN_SHARED for s in sizes[:-1])
    sizes = [stop - start for start, stop in _chunks(2000, 2, None, shrinking=True)]
    assert sizes[0] == CHUNK_MAX and sizes[-2] == CHUNK_MIN_SHARED
    assert {stop - start for start, stop in _chunks(2000, 2, None)} == {125}
    assert {stop - start for start, stop in _chunks(2000, 2, 30, shrinking=True)[:-1]} == {30}


def test_shared_tasks_come_back_in_order():
    """This process and the helpers take tasks from one queue; every result lands in its task's
    place, every task runs once."""
    from viscoarm.studies.parallel import share_tasks
    seen = []
    out = share_tasks(abs, list(range(-20, 0)), 1, on_result=seen.append)
    assert out == [abs(i) for i in range(-20, 0)]
    assert sorted(seen) == sorted(out)


def test_dask_local_cluster(config, short):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, processes=False, threads_per_worker=1,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        seen = []
        d = run_study(8, "viscoelastic", config=config, seed=2, traj=short, scheduler=client,
                      chunk_size=3, progress=lambda done, n: seen.append(done))
    s = run_study(8, "viscoelastic", config=config, seed=2, traj=short)
    np.testing.assert_array_equal(d.rmse, s.rmse)
    assert d.backend == "dask" and seen[-1] == 8


def test_cli_scheduler_address(capsys):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, processes=False, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        assert main(["montecarlo", "--n", "4", "--controller", "pd", "--chunk-size", "2",
                     "--scheduler", cluster.scheduler_address, "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["backend"] == "dask" and s["n"] == 4


def test_summary_and_failures(config, short):
    base = run_study(10, "pd", config=config, seed=0, traj=short)
    worst = base.max_error.max(axis=1)
    limit = float(np.median(worst))                     # about half the runs "diverge"
    cfg = MonteCarloConfig(**{**config.__dict__, "divergence": limit})
    r = run_study(10, "pd", config=cfg, seed=0, traj=short)
    s = r.summary()
    ok = r.outcome == 0
    assert s["n"] == 10 and s["n_ok"] == ok.sum()
    assert s["failures"]["diverged"] == np.sum(worst > limit) and 0 < np.sum(worst > limit) < 10
    assert s["rmse_rad"]["link1"]["p50"] == pytest.approx(np.percentile(r.rmse[ok, 0], 50))
    assert s["rmse_rad"]["link2"]["mean"] == pytest.approx(np.mean(r.rmse[ok, 1]))
    assert s["failure_rate"] == pytest.approx(1 - ok.mean())
    assert len(r.runs()) == 10 and r.runs()[0]["outcome"] in ("ok", "diverged")
    # the integrator used is named, also when the config leaves it to the preset
    assert s["integrator"] == (config.integrator or "exp4")
    s2 = run_study(2, "pd", config=MonteCarloConfig(**{**config.__dict__, "integrator": None}),
                   seed=0, traj=short).summary()
    assert s2["integrator"] == "exp4"


def test_parse_controller():
    assert parse_controller("pd") == {"feedback": "pd", "feedforward": "none", "operator": False}
    assert parse_controller("full") == {"feedback": "viscoelastic", "feedforward": "svr",
                                        "operator": True}
    assert parse_controller("viscoelastic+mechanical+operator")["operator"]
    for bad in ("", "foo", "pd+svr+mechanical", "viscoelastic+operator+operator", "pd+x"):
        with pytest.raises(ParameterError, match="--controller"):
            parse_controller(bad)
    with pytest.raises(ParameterError, match="--model"):
        build_controller("viscoelastic+svr", load_params("paper"), None)


def test_bad_study_arguments(config):
    for kw, match in (({"n": 0}, "--n"), ({"n": 2, "seed": -1}, "--seed"),
                      ({"n": 2, "workers": 0}, "--workers")):
        with pytest.raises(ParameterError, match=match):
            run_study(config=config, **kw)


def test_cli_json_and_out(tmp_path, capsys):
    out = tmp_path / "mc.json"
    assert main(["montecarlo", "--n", "5", "--controller", "pd", "--json", "--out", str(out)]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["n"] == 5 and s["controller"] == "pd" and set(s["rmse_rad"]) == {"link1", "link2"}
    saved = json.loads(out.read_text())
    assert saved["summary"]["n"] == 5 and len(saved["runs"]) == 5
    csv = tmp_path / "mc.csv"
    assert main(["montecarlo", "--n", "3", "--out", str(csv)]) == 0
    text = capsys.readouterr().out
    assert "RMSE" in text and "runs/s" in text
    rows = csv.read_text().strip().splitlines()
    assert len(rows) == 4 and rows[0].startswith("index,noise_seed,arm.m_e")
    assert (tmp_path / "mc.summary.json").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_cli_full_controller_with_model_file(tmp_path, capsys):
    from viscoarm.learning.modelfile import save_model
    from viscoarm.learning.svr import SVRFeedforward, from_dataset
    from viscoarm.learning.synthetic import synthetic_dataset

    X, y = from_dataset(synthetic_dataset(200, seed=0))
    path = save_model(SVRFeedforward(C=0.1).fit(X, y), tmp_path / "ff.svr")
    assert main(["montecarlo", "--n", "3", "--controller", "full", "--model", str(path),
                 "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["controller"] == "full" and s["n_ok"] + sum(s["failures"].values()) == 3


@pytest.mark.parametrize("argv, match", [
    (["--n", "0"], "--n"),
    (["--n", "2", "--controller", "foo"], "--controller"),
    (["--n", "2", "--controller", "full"], "--model"),
    (["--n", "2", "--out", "x.txt"], "--out"),
    (["--n", "2", "--config", "/nonexistent/mc.toml"], "config"),
    (["--n", "2", "--controller", "viscoelastic+svr", "--model", "/nonexistent/m.svr"], "m.svr"),
])
def test_cli_bad_input_exit_2(argv, match, capsys):
    assert main(["montecarlo", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("viscoarm: error:") and match in err and "Traceback" not in err


def test_exp4_integrator_in_the_config(config, short):
    """integrator = "exp4" in a Monte Carlo config: on the config's rigid arm it is RK4 (the same
    study bit for bit); on the flexible arm the study runs it and names it."""
    rk = run_study(4, "pd", config=MonteCarloConfig(**{**config.__dict__, "integrator": "rk4"}),
                   seed=0, traj=short)
    ex = run_study(4, "pd", config=MonteCarloConfig(**{**config.__dict__, "integrator": "exp4"}),
                   seed=0, traj=short)
    np.testing.assert_array_equal(rk.rmse, ex.rmse)
    flex = MonteCarloConfig(**{**config.__dict__, "integrator": "exp4", "n_modes": 1})
    s = run_study(3, "pd", config=flex, seed=0, traj=short).summary()
    assert s["integrator"] == "exp4" and s["n_ok"] == 3
