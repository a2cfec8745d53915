"""Changing the reproduce study: ``--viscoelasticity NAME|FILE`` and ``--trajectory FILE``.

Each study here is the quick design restricted with ``only=`` to the stages that show the
effect (about 3-5 s each). The truth is computed independently: the gains by
``scale_to_robot(load_viscoelasticity(file), params)``, the target by ``load_trajectory_csv``,
and the Table 4 runs by executing their RunSpec again outside the study.
"""
from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from viscoarm.cli.main import main
from viscoarm.loop.run import Run
from viscoarm.control.system import DEFAULT_K
from viscoarm.studies.spec import RunSpec, execute
from viscoarm.trajectories import Q_START, load_trajectory_csv, reach
from viscoarm.human import load_viscoelasticity, scale_to_robot
from viscoarm.params import load_params
from viscoarm.report import reproduce
from viscoarm.report.config import make_config, stage_key
from viscoarm.report.schema import SCHEMA, validate
from viscoarm.report.stages import get_stage

SEGMENTS = """
[segments]
l1 = 0.33
l2 = 0.34
m1 = 1.93
m2 = 1.52
I1 = 0.0141
I2 = 0.0188
lc1 = 0.165
lc2 = 0.19
"""


def entry_toml(R, D, *, name="stiff_user", segments=True) -> str:
    """A user viscoelasticity file (library format) with matrices R [N m/rad], D [N m s/rad]."""
    return (f'name = "{name}"\nkind = "user"\ncitation = "test entry"\n\n'
            f'[posture]\nunit = "deg"\nq = [45.0, 90.0]\n\n'
            f'[R]\nunit = "N m/rad"\nmatrix = {R!r}\n\n'
            f'[D]\nunit = "N m s/rad"\nmatrix = {D!r}\n' + (SEGMENTS if segments else ""))


#: Stiffer than Shadmehr & Mussa-Ivaldi (R [[15, 6], [6, 16]]): scaled R11 about 1.32 N m/rad
#: against the default 0.49.
STIFF_R = [[40.0, 4.0], [4.0, 30.0]]
STIFF_D = [[3.0, 0.3], [0.3, 2.2]]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A user viscoelasticity TOML and a trajectory CSV (a 135 deg reach, 4 s, 401 rows)."""
    d = tmp_path_factory.mktemp("options")
    ve = d / "stiff.toml"
    ve.write_text(entry_toml(STIFF_R, STIFF_D))
    p = load_params("paper")
    a, n = np.radians(135.0), 0.06 * np.sqrt(2.0)
    tr = reach(p, Q_START, (n * np.cos(a), n * np.sin(a)), 1.2, t_hold_before=0.5,
               t_hold_after=2.3)
    csv = d / "reach135.csv"
    csv.write_text("t,theta1,theta2\n" + "".join(f"{t:.4f},{q[0]:.10f},{q[1]:.10f}\n"
                                                 for t, q in zip(tr.t, tr.q)))
    return {"dir": d, "ve": ve, "csv": csv}


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _table4(res, kind):
    return next(r["rmse"] for r in res["table4"] if r["feedforward"] == kind)


# ----------------------------------------------------------------------------- no study runs
def test_default_config_keeps_the_default_gains_and_reach():
    from viscoarm.human import default_gains
    cfg = make_config("paper", quick=True)
    assert cfg.gains() == (None, None)          # building blocks fall back to default_gains
    R, D = default_gains(cfg.params)
    np.testing.assert_array_equal(np.array(cfg.R), R)
    np.testing.assert_array_equal(np.array(cfg.D), D)
    inp = cfg.inputs()
    assert inp["viscoelasticity"]["default"] is True
    assert inp["viscoelasticity"]["entry"] == "shadmehr1994"
    assert inp["trajectory_file"] is None
    assert cfg.target_trajectory().name == "default"


def test_file_content_changes_the_cache_keys(files, tmp_path):
    """Same paths, other contents: other keys. 7a keeps its own trajectories, so only the
    viscoelasticity changes its key."""
    ve, csv = tmp_path / "v.toml", tmp_path / "t.csv"

    def keys():
        cfg = make_config("paper", quick=True, viscoelasticity=ve, trajectory=csv)
        return {s: stage_key(s, get_stage(s).settings(cfg), {}) for s in
                ("viscoelasticity", "training", "operator", "generalisation", "refinement")}

    ve.write_text(files["ve"].read_text())
    csv.write_text(files["csv"].read_text())
    k0 = keys()
    ve.write_text(entry_toml([[41.0, 4.0], [4.0, 30.0]], STIFF_D))
    k1 = keys()
    assert all(k0[s] != k1[s] for s in k0)
    rows = files["csv"].read_text().splitlines()
    rows[200] = rows[200][:-1] + ("1" if rows[200][-1] != "1" else "2")   # one digit of one angle
    csv.write_text("\n".join(rows) + "\n")
    k2 = keys()
    assert k2["generalisation"] == k1["generalisation"]
    assert all(k2[s] != k1[s] for s in ("viscoelasticity", "training", "operator",
                                        "refinement"))


# ----------------------------------------------------------------------------- studies
@pytest.mark.reproduce
def test_custom_viscoelasticity_sets_the_gains_of_every_run(files, tmp_path):
    ve = files["ve"]
    res = reproduce(tmp_path / "out", quick=True, viscoelasticity=str(ve),
                    only=["viscoelasticity", "feedforward", "generalisation"])
    assert validate(res, SCHEMA) == []
    p = make_config("paper", quick=True).params
    sc = scale_to_robot(load_viscoelasticity(ve), p)        # independent truth
    st = res["study"]["viscoelasticity"]
    assert st["default"] is False and st["entry"] == "stiff_user"
    assert st["sha256"] == _sha(ve)
    np.testing.assert_allclose(st["R"], sc.R, rtol=1e-12)
    np.testing.assert_allclose(st["D"], sc.D, rtol=1e-12)
    assert sc.R[0, 0] > 2.0 * 0.49                            # really not the default gains
    # stage 1 shows the chosen entry, human and scaled
    v = res["viscoelasticity"]
    assert v["chosen"] is True and v["entry"]["name"] == "stiff_user"
    np.testing.assert_allclose(v["entry"]["R"], STIFF_R)
    np.testing.assert_allclose(v["scaled"]["R"], sc.R, rtol=1e-12)
    cap = next(f["caption"] for f in res["figures"] if f["id"] == "fig06_viscoelasticity")
    assert "stiff_user" in cap and "--viscoelasticity" in cap
    html = (tmp_path / "out" / "report.html").read_text()
    assert "stiff_user" in html and "--viscoelasticity" in html
    va = next(a for a in res["assumptions"] if a["name"] == "viscoelasticity.entry")
    assert va["source"] == "--viscoelasticity"
    # every run used them: PD training (diagonals), Table 4, generalisation
    out = tmp_path / "out"
    pd = json.loads((out / "runs/training/pd_training_seed0.json").read_text())
    np.testing.assert_allclose(pd["controller"]["feedback"]["Kp"], np.diag(sc.R), rtol=1e-12)
    np.testing.assert_allclose(pd["controller"]["feedback"]["Kd"], np.diag(sc.D), rtol=1e-12)
    names = [r["name"] for r in res["runs"] if r["stage"] in ("feedforward", "generalisation")]
    assert len(names) >= 3 + 9
    for r in res["runs"]:
        if r["stage"] in ("feedforward", "generalisation"):
            meta = json.loads((out / (r["file"] + ".json")).read_text())
            np.testing.assert_allclose(meta["feedback"]["R"], sc.R, rtol=1e-12)
            np.testing.assert_allclose(meta["feedback"]["D"], sc.D, rtol=1e-12)
            assert meta["gains_source"] == "user"
    gen = res["beyond"]["generalisation"]
    assert gen["target_trajectory"] == "default"              # 7a keeps its own reaches
    # the numbers: Table 4 "none" is the run with these gains, not the default one
    cfg = make_config("paper", quick=True)
    spec = RunSpec(params=cfg.params, traj=cfg.target_trajectory(), feedforward="none",
                   k=DEFAULT_K, seed=1000 + cfg.noise_seeds[0])
    mine = execute(spec.replace(R=sc.R, D=sc.D)).rmse()
    default = execute(spec).rmse()
    np.testing.assert_allclose(_table4(res, "none"), mine, rtol=1e-9)
    assert np.all(np.abs(np.asarray(_table4(res, "none")) - default) > 0.05 * default)


@pytest.mark.reproduce
def test_custom_trajectory_is_the_target_of_table4_and_refinement(files, tmp_path):
    csv = files["csv"]
    res = reproduce(tmp_path / "out", quick=True, trajectory=str(csv),
                    only=["feedforward", "refinement"])
    assert validate(res, SCHEMA) == []
    p = make_config("paper", quick=True).params
    target = load_trajectory_csv(csv, p)                       # independent truth
    tf = res["study"]["trajectory_file"]
    assert tf == {"path": str(csv), "sha256": _sha(csv), "name": "reach135"}
    assert res["study"]["trajectory"]["n_steps"] == target.n_steps == 401
    assert res["study"]["viscoelasticity"]["default"] is True
    assert res["training"]["rows"][0]["n_samples"] == 401
    assert any(a["name"] == "trajectory.file" for a in res["assumptions"])
    assert not any(a["name"] == "trajectory.reach" for a in res["assumptions"])
    out = tmp_path / "out"
    ff_runs = [r for r in res["runs"] if r["stage"] == "feedforward"]
    assert sorted(r["name"] for r in ff_runs) == ["ff_mechanical", "ff_none", "ff_svr"]
    for r in ff_runs + [r for r in res["runs"] if r["stage"] == "refinement"]:
        run = Run.load(out / r["file"])
        assert run.meta["trajectory"] == "reach135"
        np.testing.assert_allclose(run.ref, target.q, atol=1e-9)
    cfg = make_config("paper", quick=True)
    spec = RunSpec(params=cfg.params, traj=target, feedforward="mechanical", k=DEFAULT_K,
                   seed=1000 + cfg.noise_seeds[0])
    np.testing.assert_allclose(_table4(res, "mechanical"), execute(spec).rmse(), rtol=1e-9)
    html = (out / "report.html").read_text()
    assert "--trajectory" in html and "reach135" in html


# ----------------------------------------------------------------------------- bad input
def _fails(args, capsys, tmp_path, *, contains):
    out = tmp_path / "o"
    code = main(["reproduce", "--quick", "--out", str(out), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1, err
    assert err[0].startswith("viscoarm: error: ")
    assert contains in err[0], err[0]
    assert not out.exists()                                   # before any stage ran
    return err[0]


def test_unknown_entry_name(tmp_path, capsys):
    line = _fails(["--viscoelasticity", "nosuchentry"], capsys, tmp_path,
                  contains="nosuchentry")
    assert "shadmehr1994" in line                             # says what is expected


def test_missing_entry_file(tmp_path, capsys):
    _fails(["--viscoelasticity", str(tmp_path / "missing.toml")], capsys, tmp_path,
           contains="missing.toml")


def test_empty_entry(tmp_path, capsys):
    _fails(["--viscoelasticity", ""], capsys, tmp_path, contains="viscoelasticity")


def test_not_positive_definite_matrix(tmp_path, capsys):
    f = tmp_path / "indef.toml"
    f.write_text(entry_toml([[10.0, 20.0], [20.0, 10.0]], STIFF_D))
    _fails(["--viscoelasticity", str(f)], capsys, tmp_path, contains="positive definite")


def test_malformed_entry_file(tmp_path, capsys):
    f = tmp_path / "broken.toml"
    f.write_text("name = \n[R\n")
    _fails(["--viscoelasticity", str(f)], capsys, tmp_path, contains="TOML")


def test_entry_that_cannot_be_scaled(tmp_path, capsys):
    f = tmp_path / "noseg.toml"
    f.write_text(entry_toml(STIFF_R, STIFF_D, segments=False))
    _fails(["--viscoelasticity", str(f)], capsys, tmp_path, contains="segment")


def test_missing_trajectory_file(tmp_path, capsys):
    _fails(["--trajectory", str(tmp_path / "nope.csv")], capsys, tmp_path,
           contains="nope.csv")


@pytest.mark.parametrize("text,contains", [
    ("time,a,b\n0,0.5,1.5\n", "header"),
    ("t,theta1,theta2\n0,0.5,1.5\n0.01,abc,1.5\n", "abc"),
    ("t,theta1,theta2\n" + "".join(f"{t},0.5,1.5\n" for t in (0, 0.02, 0.01, 0.03, 0.04, 0.05)),
     "row 3 column t"),
    ("t,theta1,theta2\n" + "".join(f"{0.01 * i},0.5,9.0\n" for i in range(6)), "theta2"),
])
def test_bad_trajectory_csv(tmp_path, capsys, text, contains):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    _fails(["--trajectory", str(f)], capsys, tmp_path, contains=contains)


def test_help_lists_the_new_options(capsys):
    assert main(["reproduce", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--viscoelasticity" in out and "--trajectory" in out
