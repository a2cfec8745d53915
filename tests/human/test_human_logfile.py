"""Perturbation log CSV: round trip, atomic write, validation naming row and column."""
import os
import json

import numpy as np
import pytest

from viscoarm.errors import InputFileError
from viscoarm.human import (COLUMNS, PerturbationDesign, PerturbationLog, read_log,
                            simulate_perturbation)
from viscoarm.human.logfile import parse_inertia


@pytest.fixture(scope="module")
def log():
    return simulate_perturbation(seed=0, design=PerturbationDesign(duration=0.5))


def test_round_trip_and_no_temp_files(tmp_path, log):
    path = log.save(tmp_path / "sub" / "run.csv")
    assert sorted(p.name for p in path.parent.iterdir()) == ["run.csv", "run.json"]
    back = read_log(path)
    for a in ("t", "dq", "dqd", "dqdd", "dtau"):
        np.testing.assert_array_equal(getattr(back, a), getattr(log, a))
    np.testing.assert_allclose(back.inertia, log.inertia, rtol=1e-15)
    np.testing.assert_array_equal(back.posture, log.posture)
    assert back.meta["truth"] == log.meta["truth"]
    assert path.read_text().splitlines()[0] == ",".join(COLUMNS)


def write_csv(tmp_path, header, rows):
    p = tmp_path / "lab.csv"
    p.write_text("\n".join([",".join(header)] + [",".join(map(str, r)) for r in rows]) + "\n")
    return p


def good_rows(n=20):
    return [[0.01 * k] + [0.001 * k] * 8 for k in range(n)]


def test_lab_file_without_sidecar_any_column_order(tmp_path):
    header = list(reversed(COLUMNS)) + ["comment"]
    rows = [list(reversed(r)) + ["x"] for r in good_rows()]
    back = read_log(write_csv(tmp_path, header, rows))
    assert back.inertia is None and back.n_samples == 20
    np.testing.assert_allclose(back.t, 0.01 * np.arange(20))


def test_missing_column(tmp_path):
    header = [c for c in COLUMNS if c != "dqd2"]
    with pytest.raises(InputFileError, match="lab.csv: missing column 'dqd2'"):
        read_log(write_csv(tmp_path, header, [r[:4] + r[5:] for r in good_rows()]))


def test_nan_names_row_and_column(tmp_path):
    rows = good_rows()
    rows[6][3] = "nan"                                      # column dqd1 of data row 7
    with pytest.raises(InputFileError, match=r"lab.csv row 7 column dqd1: expected a finite number, got 'nan'"):
        read_log(write_csv(tmp_path, COLUMNS, rows))
    rows[6][3] = "abc"
    with pytest.raises(InputFileError, match=r"row 7 column dqd1: expected a number, got 'abc'"):
        read_log(write_csv(tmp_path, COLUMNS, rows))
    rows = good_rows()
    rows[4] = rows[4][:5]                                   # short row
    with pytest.raises(InputFileError, match="row 5 column dqdd1"):
        read_log(write_csv(tmp_path, COLUMNS, rows))


def test_non_monotonic_time(tmp_path):
    rows = good_rows()
    rows[9][0] = rows[8][0]                                 # repeated time at data row 10
    with pytest.raises(InputFileError, match=r"row 10 column t: expected time increasing"):
        read_log(write_csv(tmp_path, COLUMNS, rows))


def test_too_short_empty_and_missing(tmp_path):
    with pytest.raises(InputFileError, match="at least 10 data rows, got 3"):
        read_log(write_csv(tmp_path, COLUMNS, good_rows(3)))
    p = tmp_path / "empty.csv"
    p.write_text("")
    with pytest.raises(InputFileError, match="empty file"):
        read_log(p)
    with pytest.raises(InputFileError, match="existing CSV"):
        read_log(tmp_path / "nope.csv")


def test_bad_sidecar(tmp_path):
    p = write_csv(tmp_path, COLUMNS, good_rows())
    side = p.with_suffix(".json")
    side.write_text("{not json")
    with pytest.raises(InputFileError, match="lab.json: expected a JSON object"):
        read_log(p)
    side.write_text(json.dumps({"inertia": [[1.0, 2.0], [2.0, 1.0]]}))
    with pytest.raises(InputFileError, match="positive definite inertia"):
        read_log(p)
    side.write_text(json.dumps({"inertia": [[0.3, 0.07], [0.07, 0.07]], "posture": [0.8]}))
    with pytest.raises(InputFileError, match="posture"):
        read_log(p)


def test_parse_inertia():
    np.testing.assert_allclose(parse_inertia("0.3,0.07,0.07"), [[0.3, 0.07], [0.07, 0.07]])
    with pytest.raises(InputFileError, match="three numbers"):
        parse_inertia("0.3,0.07")


def test_save_is_atomic_on_failure(tmp_path, log, monkeypatch):
    path = tmp_path / "run.csv"
    path.write_text("old\n")

    def boom(src, dst):
        raise OSError("disk full")
    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        log.save(path)
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv"]


def test_perturbation_log_dataclass_defaults():
    log = PerturbationLog(t=np.arange(3.0), dq=np.zeros((3, 2)), dqd=np.zeros((3, 2)),
                          dqdd=np.zeros((3, 2)), dtau=np.zeros((3, 2)))
    assert log.sidecar() == {"format": "viscoarm-perturbation-log", "version": 1}


def test_excel_bom_header(tmp_path):
    p = write_csv(tmp_path, COLUMNS, good_rows())
    p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes())
    assert read_log(p).n_samples == 20
