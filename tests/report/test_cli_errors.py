"""``viscoarm reproduce`` with bad arguments: one line on stderr, exit code 2, nothing run."""
from __future__ import annotations

import pytest

from viscoarm.cli.main import main


def _fails(args, capsys, *, contains):
    code = main(["reproduce", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1, err
    assert err[0].startswith("viscoarm: error: ")
    assert contains in err[0], err[0]
    return err[0]


def test_missing_preset_file(tmp_path, capsys):
    line = _fails(["--preset", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")],
                  capsys, contains="missing.toml")
    assert "expected an existing .toml file" in line
    assert not (tmp_path / "o").exists()


def test_trajectory_name_too_long_for_the_file_system(tmp_path, capsys):
    """Found by the fuzz module: a 300-character --trajectory made Path.is_file raise."""
    _fails(["--trajectory", "x" * 300, "--out", str(tmp_path / "o")], capsys,
           contains="--trajectory: expected an existing CSV file")
    assert not (tmp_path / "o").exists()


def test_unknown_preset_name(tmp_path, capsys):
    _fails(["--preset", "nosuchpreset", "--out", str(tmp_path / "o")], capsys,
           contains="nosuchpreset")


def test_malformed_preset_file(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text('base = "paper"\n[arm]\nL1 = -0.2\n')
    _fails(["--preset", str(f), "--out", str(tmp_path / "o")], capsys, contains="arm.L1")


@pytest.mark.parametrize("seed", ["-1", "abc", "1.5"])
def test_bad_seed(tmp_path, capsys, seed):
    _fails(["--seed", seed, "--out", str(tmp_path / "o")], capsys, contains="--seed")


def test_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "results.txt"
    f.write_text("not a folder")
    _fails(["--out", str(f), "--quick"], capsys, contains="--out")
    assert f.read_text() == "not a folder"


def test_out_below_a_file(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    _fails(["--out", str(f / "sub"), "--quick"], capsys, contains="--out")


@pytest.mark.parametrize("jobs", ["0", "-2"])
def test_bad_jobs(tmp_path, capsys, jobs):
    _fails(["--jobs", jobs, "--out", str(tmp_path / "o"), "--quick"], capsys, contains="jobs")


def test_help_lists_options(capsys):
    assert main(["reproduce", "--help"]) == 0
    out = capsys.readouterr().out
    for opt in ("--out", "--preset", "--seed", "--quick", "--jobs", "--scheduler"):
        assert opt in out


def test_unreachable_scheduler(tmp_path, capsys):
    pytest.importorskip("distributed")
    _fails(["--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "o"), "--quick"],
           capsys, contains="--scheduler")
    assert not (tmp_path / "o").exists()
