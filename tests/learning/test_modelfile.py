"""Model files: exact round trip, no pickle, every altered byte, truncation and versions refused."""
from __future__ import annotations

import io
import os
import zipfile

import numpy as np
import pytest
from sklearn.utils.validation import check_is_fitted

import viscoarm.fileio.outputs as io_mod
from viscoarm.errors import InputFileError, ViscoarmError
from viscoarm.learning import modelfile
from viscoarm.learning.modelfile import (load_model, model_from_bytes, model_to_bytes,
                                         read_model_meta, save_model)
from viscoarm.learning.svr import SVRFeedforward, from_dataset
from viscoarm.learning.synthetic import synthetic_dataset


@pytest.fixture(scope="module")
def tiny_model():
    ds = synthetic_dataset(24, seed=8)
    return SVRFeedforward(features="extended", C=(0.5, 3.0), gamma="scale").fit(*from_dataset(ds))


def test_round_trip_predicts_identically(fitted_models, random_states, tmp_path):
    for i, m in enumerate(fitted_models):
        p = save_model(m, tmp_path / f"m{i}.npz", meta={"dataset": {"seed": 3}, "note": "test"})
        back = load_model(p)
        assert isinstance(back, SVRFeedforward)
        check_is_fitted(back)
        assert back.get_params() == m.get_params()
        np.testing.assert_allclose(back.predict(random_states), m.predict(random_states),
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(back.fast_predictor().predict(random_states),
                                   m.predict(random_states), rtol=0, atol=1e-9)
        np.testing.assert_array_equal(back.gamma_, m.gamma_)
        assert back.feature_names_ == m.feature_names_
        assert back.meta_ == {"dataset": {"seed": 3}, "note": "test"}
    assert sorted(os.listdir(tmp_path)) == [f"m{i}.npz" for i in range(len(fitted_models))]


def test_same_model_same_bytes(tiny_model):
    ds = synthetic_dataset(24, seed=8)
    again = SVRFeedforward(features="extended", C=(0.5, 3.0), gamma="scale").fit(*from_dataset(ds))
    assert model_to_bytes(tiny_model) == model_to_bytes(again)
    assert model_to_bytes(tiny_model) != model_to_bytes(tiny_model, meta={"run": 2})


def test_file_is_plain_npz_without_pickle(tiny_model, tmp_path):
    p = save_model(tiny_model, tmp_path / "m.npz")
    with np.load(p, allow_pickle=False) as npz:                    # inspectable with numpy
        assert "meta" in npz.files and "link1_support_vectors" in npz.files
        assert all(npz[k].dtype != object for k in npz.files)
    with zipfile.ZipFile(p) as z:
        assert z.comment.startswith(b"viscoarm-sha256:") and len(z.comment) == 80
        assert z.testzip() is None
    info = read_model_meta(p)
    assert info["format"] == "viscoarm-svr-model" and info["version"] == modelfile.MODEL_VERSION
    assert info["hyperparameters"]["C"] == [0.5, 3.0]
    assert info["feature_names"][0][0] == "cos_theta2"


def test_every_flipped_byte_is_refused(tiny_model, tmp_path):
    data = model_to_bytes(tiny_model)
    assert model_from_bytes(data).get_params() == tiny_model.get_params()
    accepted = []
    for i in range(len(data)):
        b = bytearray(data)
        b[i] ^= 0x10
        try:
            model_from_bytes(bytes(b))
            accepted.append(i)
        except InputFileError as exc:
            assert "\n" not in str(exc)
    assert accepted == [], f"{len(accepted)} of {len(data)} altered files were accepted"
    # and through files, at a few places (zip header, array data, metadata, checksum)
    p = save_model(tiny_model, tmp_path / "m.npz")
    assert p.read_bytes() == data
    for i in (10, len(data) // 3, data.find(b"hyperparameters"), len(data) - 5):
        b = bytearray(data)
        b[i] ^= 0x01
        p.write_bytes(bytes(b))
        with pytest.raises(InputFileError, match="m.npz"):
            load_model(p)


@pytest.mark.parametrize("cut", [0, 3, 100, 0.5, -1, -40, -81])
def test_truncated_or_extended_file_is_refused(tiny_model, tmp_path, cut):
    p = save_model(tiny_model, tmp_path / "m.npz")
    data = p.read_bytes()
    n = int(len(data) * cut) if isinstance(cut, float) else (cut if cut >= 0 else len(data) + cut)
    p.write_bytes(data[:n])
    with pytest.raises(InputFileError) as exc:
        load_model(p)
    assert exc.value.exit_code == 2 and "\n" not in str(exc.value)
    p.write_bytes(data + b"\x00")
    with pytest.raises(InputFileError):
        load_model(p)


def _forge(tiny_model, path, **changes):
    """A correctly signed file with changed metadata or arrays (what another writer could do)."""
    save_model(tiny_model, path)
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    import json
    meta = json.loads(str(arrays.pop("meta")))
    meta.update(changes.pop("meta", {}))
    arrays.update(changes)
    modelfile._write_model_file(path, arrays, meta)
    return path


@pytest.mark.parametrize("changes, match", [
    (dict(meta={"version": 3}), r"version: expected one of \(1, 2\) .*got 3"),
    (dict(meta={"version": "1"}), "version"),
    (dict(meta={"format": "other"}), "format: expected 'viscoarm-svr-model'"),
    (dict(meta={"hyperparameters": {"C": -1.0}}), "hyperparameters"),
    (dict(meta={"feature_codes": [[0, 2], [1, 3]]}), "feature_codes"),
    (dict(link2_dual_coef=np.zeros((1, 3))), "link 2 arrays"),
    (dict(y_probe=np.zeros((3, 2))), "probe"),
])
def test_signed_but_inconsistent_files_are_refused(tiny_model, tmp_path, changes, match):
    p = _forge(tiny_model, tmp_path / "forged.npz", **changes)
    with pytest.raises(InputFileError, match=match) as exc:
        load_model(p)
    assert "\n" not in str(exc.value)


def test_changed_prediction_arrays_are_detected_by_the_probe(tiny_model, tmp_path):
    dc = tiny_model.estimators_[0].dual_coef_.copy()
    dc[0, 0] += 1e-3
    p = _forge(tiny_model, tmp_path / "forged.npz", link1_dual_coef=dc)
    with pytest.raises(InputFileError, match="probe predictions"):
        load_model(p)


def test_pickled_member_is_refused(tiny_model, tmp_path):
    """An object array needs pickle: refused without running it."""
    save_model(tiny_model, tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz", allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["link1_x_mean"] = np.array([object()] * 6, dtype=object)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    (tmp_path / "p.npz").write_bytes(modelfile._sign(buf.getvalue()))
    with pytest.raises(InputFileError, match="npz"):
        load_model(tmp_path / "p.npz")


def test_other_errors(tiny_model, tmp_path):
    with pytest.raises(InputFileError, match="existing"):
        load_model(tmp_path / "missing.npz")
    (tmp_path / "x.npz").write_bytes(b"not a model at all" * 10)
    with pytest.raises(InputFileError):
        load_model(tmp_path / "x.npz")
    with pytest.raises(ViscoarmError, match="JSON"):
        save_model(tiny_model, tmp_path / "m.npz", meta={"bad": object()})


def test_interrupted_save_keeps_old_file(tiny_model, tmp_path, monkeypatch):
    p = save_model(tiny_model, tmp_path / "m.npz")
    before = p.read_bytes()

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(io_mod.os, "replace", boom)
    with pytest.raises(OSError):
        save_model(tiny_model, p, meta={"new": True})
    assert p.read_bytes() == before and os.listdir(tmp_path) == ["m.npz"]


# ---- version 2: the gate, the anchor, the mechanical features; version 1 still read
DATA = __import__("pathlib").Path(__file__).parent / "data"


@pytest.mark.parametrize("feats", ["paper", "extended"])
def test_version_1_files_load_as_ungated_models_with_their_predictions(feats):
    m = load_model(DATA / f"model_v1_{feats}.npz")
    assert m.gate == "none" and m.anchor is False and m.features == feats
    X = np.load(DATA / "model_v1_X.npy")
    np.testing.assert_allclose(m.predict(X), np.load(DATA / f"model_v1_{feats}_pred.npy"),
                               atol=1e-12, rtol=0)
    np.testing.assert_allclose(m.fast_predictor().predict(X), m.predict(X), atol=1e-9)


def _gated(small):
    from viscoarm.learning.features import mechanical_coefficients
    from viscoarm.params import load_params
    mech = tuple(mechanical_coefficients(load_params("paper")).tolist())
    X, y = from_dataset(small)
    return SVRFeedforward(features="mechanical", mechanical=mech, anchor=True,
                          gate="density", C=0.5).fit(X, y)


def test_gated_model_round_trips_with_its_gate(tmp_path):
    m = _gated(synthetic_dataset(80, seed=2))
    p = save_model(m, tmp_path / "g.npz", meta={"target": "residual"})
    r = load_model(p)
    assert (r.gate, r.anchor, r.gate_scope) == ("density", True, "movement")
    np.testing.assert_array_equal(r.gate_levels_, m.gate_levels_)
    X = np.random.default_rng(0).normal(size=(50, 6)) * 2
    for a, b in zip(r.predict_parts(X), m.predict_parts(X)):
        np.testing.assert_allclose(a, b, atol=1e-12, rtol=0)
    info = read_model_meta(p)
    assert info["gate"]["kind"] == "density" and "gate" in info["gate"]["reason"]


def test_changed_gate_arrays_or_levels_are_refused(tmp_path):
    m = _gated(synthetic_dataset(80, seed=2))
    c = m.gate_centres_[0].copy()
    c[:, 0] += 3.0
    p = _forge(m, tmp_path / "f1.npz", link1_gate_centres=c)
    with pytest.raises(InputFileError, match="probe"):
        load_model(p)
    p = _forge(m, tmp_path / "f2.npz", link1_gate_centres=np.zeros((0, 2)))
    with pytest.raises(InputFileError, match="gate centres"):
        load_model(p)
    p = _forge(m, tmp_path / "f3.npz", meta={"gate": {"kind": "density", "levels": [[1, 0.5],
                                                                                    [1, 2]],
                                                      "bandwidth": [0.3, 0.3]}})
    with pytest.raises(InputFileError, match="gate"):
        load_model(p)
