"""Model files of the SVR feedforward: arrays and JSON metadata, no pickle, with a checksum.

Format ``viscoarm-svr-model``, version 2 (reads 1 and 2)
--------------------------------------------------------
A NumPy ``.npz`` archive (as ``np.savez`` writes: an uncompressed ZIP of ``.npy`` arrays,
readable with ``np.load(path, allow_pickle=False)``; fixed member timestamps, so the same model
gives the same bytes) with members

========================  ============  =====================================================
member                    shape, dtype  content
========================  ============  =====================================================
``meta``                  (), unicode   JSON metadata (below)
``link{l}_support_vectors`` (S, F) f8   support vectors [standardised features]
``link{l}_dual_coef``     (1, S) f8     dual coefficients [V]
``link{l}_intercept``     (1,) f8       intercept [V]
``link{l}_support``       (S,) i4       training-row indices of the support vectors
``link{l}_n_support``     (2,) i4       libsvm's support-vector count
``link{l}_x_mean``        (F,) f8       feature means [feature units]
``link{l}_x_scale``       (F,) f8       feature scales [feature units]
``link{l}_gate_centres``  (G, F) f8     the gate's centres [standardised features]; version 2,
                                        G = 0 without a gate
``X_probe``, ``y_probe``  (m, 6), (m, 2) f8  check rows [rad, rad/s, rad/s^2] and the
                                        original model's predictions there [V]
========================  ============  =====================================================

for ``l`` = 1, 2. The metadata JSON holds ``format``, ``version``, ``estimator``,
``hyperparameters`` (``get_params()``; version 2 adds ``mechanical``, ``anchor``, ``gate``,
``gate_quantile``, ``gate_ratio``, ``gate_bandwidth``, ``gate_scope``), ``feature_codes``,
``feature_names``, ``resolved`` (per-link ``C``, ``epsilon``, ``gamma``), ``y_var`` [V^2],
``svr_state`` (libsvm fit status, iteration counts, training shape per link), ``gate``
(version 2: ``kind``, per-link ``bandwidth`` and ``levels`` (rho_lo, rho_hi), ``quantile``,
``ratio``, ``scope`` and ``reason``, the sentence :func:`gate_summary` prints), ``created_with``
(package versions) and ``meta`` (the caller's metadata: training dataset, sweep, ...).

A version 1 file (written before the gate existed) loads as a model without gate and anchor:
its predictions are those it was saved with.

Limits (checked before the arrays are used): a file of at most :data:`MAX_MODEL_BYTES` (refused
before it is read), at most :data:`MAX_SUPPORT_VECTORS` support vectors per link and
:data:`MAX_PROBE_ROWS` probe rows (a model of millions of support vectors would spend minutes in
every tick), and, when the caller gives the DA range (``load_model(path, max_volts=...)``, as
``viscoarm run`` and ``viscoarm montecarlo`` do), outputs within it on the model's own training
inputs: the probe rows and up to :data:`OUTPUT_CHECK_SAMPLES` of its support vectors (a model
whose dual coefficients were scaled up and re-signed would otherwise drive the arm into its
stops).

Integrity: the ZIP archive comment (the last 80 bytes of the file) is ``viscoarm-sha256:``
followed by the 64 hex digits of the SHA-256 of the whole file as it is without that comment
(the end-of-central-directory record's comment length set to 0). Any changed, missing or added
byte anywhere in the file is therefore detected. Loading never runs code: the arrays are read
with ``allow_pickle=False`` and the metadata is JSON.

A loaded model is a fitted :class:`~viscoarm.learning.svr.SVRFeedforward` whose scikit-learn
SVRs are rebuilt from the stored arrays; it is checked against the stored probe predictions
(to 1e-12 V) before it is returned.
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import zipfile
from pathlib import Path

import numpy as np
import sklearn
from sklearn.svm import SVR
from sklearn.utils.validation import check_is_fitted

from .. import __version__
from ..errors import InputFileError, ParameterError
from ..fileio import atomic_write_bytes, read_input_bytes
from .dataset import to_json
from .features import FEATURE_SETS, STATE_COLUMNS, feature_names
from .svr import SVRFeedforward

MODEL_FORMAT = "viscoarm-svr-model"
MODEL_VERSION = 2
#: Versions this viscoarm reads.
READABLE_VERSIONS = (1, 2)
_PREFIX = b"viscoarm-sha256:"
_TRAILER = len(_PREFIX) + 64          # bytes of the ZIP comment
_EOCD = b"PK\x05\x06"                 # end-of-central-directory signature (22-byte record)
_PROBE_ATOL = 1e-12                   # V
#: Largest model file read [bytes] (assumed: the study's models are under 1 MiB; a file at the
#: limit holds about 400000 support vectors of 9 features, far beyond MAX_SUPPORT_VECTORS).
MAX_MODEL_BYTES = 64 << 20
#: Most support vectors per link (assumed: about 20 times the study's largest fit, 8 minutes of
#: 100 Hz training data; evaluating 50000 support vectors costs ~3 ms per tick in the fast path).
MAX_SUPPORT_VECTORS = 50_000
#: Most probe rows of a model file (``save_model`` writes at most a few hundred).
MAX_PROBE_ROWS = 10_000
#: Support vectors (a deterministic evenly spaced sample) evaluated by the output check.
OUTPUT_CHECK_SAMPLES = 256
_LINK_ARRAYS = ("support_vectors", "dual_coef", "intercept", "support", "n_support",
                "x_mean", "x_scale")


def gate_summary(model: SVRFeedforward) -> str:
    """One sentence naming the gate of a fitted learner and its settings (printed by
    ``viscoarm train``, stored in the model file)."""
    if getattr(model, "gate", "none") == "none":
        return "no out-of-distribution gate (the learner's output is used everywhere)"
    bw = ", ".join(f"{b:.3g}" for b in model.gate_bandwidth_)
    return (f"out-of-distribution gate 'density' (viscoarm.learning.gate): full output where "
            f"the kernel density of the training inputs (bandwidth {bw}, "
            f"{model.gate_bandwidth!r}) is at least its {model.gate_quantile:g} quantile over "
            f"the training data, none where it is {model.gate_ratio:g} times lower, smooth in "
            f"between; applied per {model.gate_scope} (assumed levels: the correction is "
            f"trusted only where the data supports it)")


def _sign(body: bytes) -> bytes:
    """Append the checksum comment to a ZIP file that has none."""
    if body[-22:-18] != _EOCD or body[-2:] != b"\x00\x00":
        raise RuntimeError("ZIP output does not end with a comment-free end record")
    comment = _PREFIX + hashlib.sha256(body).hexdigest().encode("ascii")
    return body[:-2] + len(comment).to_bytes(2, "little") + comment


def _verify(data: bytes, where: str) -> None:
    """Refuse a file whose checksum comment is missing or does not match."""
    if len(data) < 22 + _TRAILER or data[:4] != b"PK\x03\x04":
        raise InputFileError(f"{where}: expected a {MODEL_FORMAT} file (a .npz archive), got "
                             f"{len(data)} bytes that are not one (truncated or another file)")
    tail, eocd = data[-_TRAILER:], data[-_TRAILER - 22:-_TRAILER]
    if (tail[:len(_PREFIX)] != _PREFIX or eocd[:4] != _EOCD
            or eocd[-2:] != _TRAILER.to_bytes(2, "little")):
        raise InputFileError(f"{where}: expected a {MODEL_FORMAT} file ending with its SHA-256 "
                             "checksum, got none (truncated, altered or not written by save_model)")
    body = data[:-_TRAILER - 2] + b"\x00\x00"
    if hashlib.sha256(body).hexdigest().encode("ascii") != tail[len(_PREFIX):]:
        raise InputFileError(f"{where}: expected content matching its SHA-256 checksum, got a "
                             "mismatch (file altered or truncated)")


def _pack(arrays: dict, meta: dict) -> bytes:
    """The signed model-file bytes of ``arrays`` and the JSON ``meta``.

    Written like ``np.savez`` (uncompressed ZIP, one ``.npy`` per array, ZIP64 entries) but with
    a fixed member order and timestamp, so that the same model always gives the same bytes.
    """
    buf = io.BytesIO()
    members = {"meta": np.array(to_json(meta, "model meta")), **arrays}
    with zipfile.ZipFile(buf, mode="w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, arr in members.items():
            info = zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(arr), allow_pickle=False)
    return _sign(buf.getvalue())


def _write_model_file(path, arrays: dict, meta: dict) -> Path:
    """Write ``arrays`` and the JSON ``meta`` as a signed model file, atomically."""
    return atomic_write_bytes(path, _pack(arrays, meta), make_parents=False)


def _gate_info(model: SVRFeedforward) -> dict:
    info = {"kind": model.gate, "quantile": model.gate_quantile, "ratio": model.gate_ratio,
            "scope": model.gate_scope, "reason": gate_summary(model)}
    if model.gate != "none":
        info.update(bandwidth=model.gate_bandwidth_.tolist(), levels=model.gate_levels_.tolist())
    return info


def _hyperparameters(model: SVRFeedforward) -> dict:
    out = {}
    for k, v in model.get_params().items():
        out[k] = (np.asarray(v, dtype=object).tolist() if isinstance(v, np.ndarray)
                  else list(v) if isinstance(v, (tuple, list)) else v)
    return out


def save_model(model: SVRFeedforward, path, meta: dict | None = None) -> Path:
    """Write a fitted learner to a model file (format in the module docstring), atomically.

    Parameters
    ----------
    model : SVRFeedforward
        Fitted.
    path : str or os.PathLike
        Destination (conventionally ``*.npz``); its folder must exist.
    meta : dict, optional
        JSON-serialisable metadata to keep (training dataset meta, C-sweep, notes).

    Returns
    -------
    pathlib.Path
    """
    return atomic_write_bytes(path, model_to_bytes(model, meta), make_parents=False)


def model_to_bytes(model: SVRFeedforward, meta: dict | None = None) -> bytes:
    """The model file of ``model`` as bytes (e.g. to ship to a Dask worker); see save_model."""
    if not isinstance(model, SVRFeedforward):
        raise ParameterError(f"model: expected a fitted SVRFeedforward, got {type(model).__name__}")
    check_is_fitted(model)
    arrays, state = {}, []
    for k, e in enumerate(model.estimators_):
        p = f"link{k + 1}_"
        arrays[p + "support_vectors"] = np.ascontiguousarray(e.support_vectors_, dtype=np.float64)
        arrays[p + "dual_coef"] = np.ascontiguousarray(e.dual_coef_, dtype=np.float64)
        arrays[p + "intercept"] = np.ascontiguousarray(e.intercept_, dtype=np.float64)
        arrays[p + "support"] = np.ascontiguousarray(e.support_, dtype=np.int32)
        arrays[p + "n_support"] = np.ascontiguousarray(e._n_support, dtype=np.int32)
        arrays[p + "x_mean"] = np.asarray(model.x_mean_[k], dtype=np.float64)
        arrays[p + "x_scale"] = np.asarray(model.x_scale_[k], dtype=np.float64)
        state.append({"fit_status": int(e.fit_status_), "n_iter": int(e.n_iter_),
                      "num_iter": np.asarray(e._num_iter).tolist(),
                      "shape_fit": list(e.shape_fit_)})
        arrays[p + "gate_centres"] = np.ascontiguousarray(model.gate_centres_[k], dtype=np.float64)
    arrays["X_probe"] = np.asarray(model.X_probe_, dtype=np.float64)
    arrays["y_probe"] = np.asarray(model.y_probe_, dtype=np.float64)
    info = {"format": MODEL_FORMAT, "version": MODEL_VERSION,
            "estimator": "viscoarm.learning.svr.SVRFeedforward",
            "hyperparameters": _hyperparameters(model),
            "feature_codes": [list(c) for c in model.feature_codes_],
            "feature_names": [list(n) for n in model.feature_names_],
            "resolved": {"C": model.C_.tolist(), "epsilon": model.epsilon_.tolist(),
                         "gamma": model.gamma_.tolist()},
            "y_var": np.asarray(model.y_var_).tolist(),
            "svr_state": state,
            "gate": _gate_info(model),
            "created_with": {"viscoarm": __version__, "scikit-learn": sklearn.__version__,
                             "numpy": np.__version__},
            "meta": dict(meta or {})}
    return _pack(arrays, info)


def _read_file(path) -> bytes:
    return read_input_bytes(path, what="model file", kind=MODEL_FORMAT,
                            max_bytes=MAX_MODEL_BYTES)


def _read(data: bytes, where: str) -> tuple[dict, dict]:
    """Verified (arrays, metadata) of model-file bytes."""
    _verify(data, where)
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:       # no member may inflate (zip bomb)
            infos = zf.infolist()
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise InputFileError(f"{where}: expected readable .npz arrays, got {exc}")
    packed = [i.filename for i in infos if i.compress_type != zipfile.ZIP_STORED
              or i.file_size > len(data)]
    _need(not packed, where, "members", "stored (uncompressed) .npy arrays, as save_model "
          "writes", f"{len(packed)} compressed or oversized, first {packed[:1]}")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except (ValueError, OSError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise InputFileError(f"{where}: expected readable .npz arrays, got {exc}")
    if "meta" not in arrays or arrays["meta"].shape != () or arrays["meta"].dtype.kind != "U":
        raise InputFileError(f"{where}: expected a JSON 'meta' member, got none")
    try:
        info = json.loads(str(arrays.pop("meta")))
    except ValueError as exc:       # JSONDecodeError, or an integer of > 4300 digits
        raise InputFileError(f"{where} meta: expected JSON, got {exc}")
    if not isinstance(info, dict) or info.get("format") != MODEL_FORMAT:
        got = info.get("format") if isinstance(info, dict) else type(info).__name__
        raise InputFileError(f"{where} format: expected {MODEL_FORMAT!r}, got {got!r}")
    if info.get("version") not in READABLE_VERSIONS:
        raise InputFileError(f"{where} version: expected one of {READABLE_VERSIONS} (this "
                             f"viscoarm reads {MODEL_FORMAT} versions "
                             f"{', '.join(map(str, READABLE_VERSIONS))}), "
                             f"got {info.get('version')!r}")
    return arrays, info


def read_model_meta(path) -> dict:
    """The verified metadata of a model file (the JSON described in the module docstring)."""
    return _read(_read_file(path), str(path))[1]


#: JSON type of each metadata entry that ``model_from_bytes`` reads.
_INFO_TYPES = {"hyperparameters": dict, "feature_codes": list, "resolved": dict,
               "svr_state": list, "y_var": list, "created_with": dict, "meta": dict,
               "gate": dict}


def _check_info_types(info: dict, where: str) -> None:
    """Refuse metadata entries of the wrong JSON type (a signed file can still be inconsistent)."""
    for key, typ in _INFO_TYPES.items():
        if key in info and not isinstance(info[key], typ):
            kind = "object" if typ is dict else "array"
            raise InputFileError(f"{where} {key}: expected a JSON {kind}, got "
                                 f"{type(info[key]).__name__}")
    codes = info.get("feature_codes", [])
    if not all(isinstance(c, list) and all(isinstance(i, int) and not isinstance(i, bool)
                                           for i in c) for c in codes):
        raise InputFileError(f"{where} feature_codes: expected lists of integers, got "
                             f"{codes!r:.80}")


def _need(cond: bool, where: str, what: str, expected: str, got) -> None:
    if not cond:
        raise InputFileError(f"{where} {what}: expected {expected}, got {got}")


def _rebuild_svr(hp: dict, C: float, eps: float, gamma: float, arr: dict, state: dict) -> SVR:
    """A fitted sklearn SVR whose state is the stored arrays (what ``SVR.fit`` would have set)."""
    svr = SVR(kernel="rbf", C=C, epsilon=eps, gamma=gamma, tol=hp["tol"], max_iter=hp["max_iter"],
              cache_size=hp["cache_size"])
    sv = np.ascontiguousarray(arr["support_vectors"], dtype=np.float64)
    svr._sparse = False
    svr.n_features_in_ = sv.shape[1]
    svr._gamma = float(gamma)
    svr.support_ = np.ascontiguousarray(arr["support"], dtype=np.int32)
    svr.support_vectors_ = sv
    svr._n_support = np.ascontiguousarray(arr["n_support"], dtype=np.int32)
    svr.dual_coef_ = np.ascontiguousarray(arr["dual_coef"], dtype=np.float64)
    svr._dual_coef_ = svr.dual_coef_
    svr.intercept_ = np.ascontiguousarray(arr["intercept"], dtype=np.float64)
    svr._intercept_ = svr.intercept_.copy()
    svr._probA = np.empty(0)
    svr._probB = np.empty(0)
    svr._effective_probability = False
    svr.fit_status_ = int(state["fit_status"])
    svr._num_iter = np.asarray(state["num_iter"], dtype=np.int32)
    svr.n_iter_ = int(state["n_iter"])
    svr.shape_fit_ = tuple(int(v) for v in state["shape_fit"])
    return svr


def load_model(path, *, max_volts: float | None = None) -> SVRFeedforward:
    """Read a model file into a fitted :class:`~viscoarm.learning.svr.SVRFeedforward`.

    The file's size, checksum, format name and version are verified first; the arrays' shapes
    and sizes are checked against the metadata and the limits (module docstring); the rebuilt
    model must reproduce the stored probe predictions to 1e-12 V. The caller's metadata is in the
    returned model's ``meta_`` attribute.

    Parameters
    ----------
    path : str or os.PathLike
    max_volts : float, optional
        The DA range [V] (``params.equipment.da_range``): refuse a model whose output on its own
        training inputs exceeds it (:func:`check_model_outputs`).

    Returns
    -------
    SVRFeedforward
        Fitted; ``predict`` equals the saved model's.

    Raises
    ------
    InputFileError
        Missing, truncated, altered (any byte), wrong-format, wrong-version or oversized file,
        or outputs beyond ``max_volts``.
    """
    model = model_from_bytes(_read_file(path), name=str(path))
    if max_volts is not None:
        check_model_outputs(model, max_volts, str(path))
    return model


def check_model_outputs(model: SVRFeedforward, max_volts: float, where: str) -> float:
    """Refuse a model whose output would saturate the DA on its own training inputs.

    Evaluated: the probe rows (training states the file stores with their predictions) and an
    evenly spaced sample of at most :data:`OUTPUT_CHECK_SAMPLES` support vectors per link (each a
    training input, in the link's standardised features). A model fitted to voltages the DA can
    output predicts within a few epsilon of them there; one whose coefficients were scaled up
    does not.

    Parameters
    ----------
    model : SVRFeedforward
        Fitted.
    max_volts : float
        DA range [V].
    where : str
        The model's name in the message.

    Returns
    -------
    float
        The largest output magnitude found [V].

    Raises
    ------
    InputFileError
        If an output is not finite or exceeds ``max_volts``.
    """
    worst = float(np.max(np.abs(model.y_probe_))) if np.size(model.y_probe_) else 0.0
    what = "probe rows"
    for k, est in enumerate(model.estimators_):
        sv = est.support_vectors_
        if sv.shape[0] == 0:
            continue
        idx = np.unique(np.linspace(0, sv.shape[0] - 1, min(OUTPUT_CHECK_SAMPLES, sv.shape[0]))
                        .astype(int))
        with np.errstate(over="ignore", invalid="ignore"):
            out = est.predict(sv[idx])
        m = float(np.max(np.abs(out))) if np.all(np.isfinite(out)) else math.inf
        if not m <= worst:
            worst, what = m, f"link {k + 1} support vectors"
    if not worst <= max_volts:
        raise InputFileError(f"{where}: expected feedforward outputs within the DA range "
                             f"+-{max_volts:g} V on the model's own training inputs, got "
                             f"{worst:.4g} V on its {what} (a scaled or foreign model)")
    return worst


def model_from_bytes(data: bytes, *, name: str = "<model bytes>") -> SVRFeedforward:
    """Rebuild a learner from model-file bytes (see :func:`load_model`); ``name`` for errors."""
    where = name
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise InputFileError(f"{where}: expected model-file bytes, got {type(data).__name__}")
    arrays, info = _read(bytes(data), where)
    _check_info_types(info, where)
    hp = dict(info.get("hyperparameters") or {})
    for k, v in hp.items():
        if isinstance(v, list):
            hp[k] = tuple(v)
    try:
        model = SVRFeedforward(**hp)
        model._validated()
    except (TypeError, ParameterError) as exc:
        raise InputFileError(f"{where} hyperparameters: expected valid SVRFeedforward "
                             f"hyperparameters, got {exc}")
    codes = tuple(tuple(c) for c in info.get("feature_codes", []))
    _need(codes == FEATURE_SETS[model.features], where, "feature_codes",
          f"those of the {model.features!r} feature set {FEATURE_SETS[model.features]}", codes)
    res, state = info.get("resolved", {}), info.get("svr_state", [])
    try:
        C, eps, gam = (np.asarray(res[k], dtype=float) for k in ("C", "epsilon", "gamma"))
    except (KeyError, TypeError, ValueError):
        raise InputFileError(
            f"{where} resolved: expected per-link C, epsilon, gamma, got {res!r:.80}")
    _need(C.shape == eps.shape == gam.shape == (2,) and len(state) == 2, where, "resolved",
          "two values of C, epsilon, gamma and two svr_state entries", f"{res!r:.80}")
    estimators, means, scales, centres = [], [], [], []
    for k in range(2):
        p = f"link{k + 1}_"
        arr = {}
        for name in _LINK_ARRAYS:
            _need(p + name in arrays, where, "arrays", f"a member {p + name}", "none")
            arr[name] = arrays[p + name]
        S, F = arr["support_vectors"].shape if arr["support_vectors"].ndim == 2 else (-1, -1)
        _need(S <= MAX_SUPPORT_VECTORS, where, f"link {k + 1} support vectors",
              f"at most {MAX_SUPPORT_VECTORS} (viscoarm.learning.modelfile.MAX_SUPPORT_VECTORS)",
              S)
        ok = (F == len(codes[k]) and arr["dual_coef"].shape == (1, S)
              and arr["intercept"].shape == (1,) and arr["support"].shape == (S,)
              and arr["x_mean"].shape == (F,) and arr["x_scale"].shape == (F,)
              and arr["n_support"].shape == (2,)
              and all(arr[n].dtype.kind in "iu" for n in ("support", "n_support"))
              and all(arr[n].dtype.kind == "f" for n in _LINK_ARRAYS
                      if n not in ("support", "n_support")))
        _need(ok, where, f"link {k + 1} arrays",
              f"consistent shapes and dtypes for {len(codes[k])} features",
              {n: f"{a.dtype}{a.shape}" for n, a in arr.items()})
        try:
            solver = {"tol": model.tol, "max_iter": model.max_iter, "cache_size": model.cache_size}
            estimators.append(_rebuild_svr(solver, float(C[k]), float(eps[k]), float(gam[k]),
                                           arr, state[k]))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputFileError(f"{where} svr_state: expected libsvm state per link, got {exc}")
        means.append(np.asarray(arr["x_mean"], dtype=float))
        scales.append(np.asarray(arr["x_scale"], dtype=float))
        gc = arrays.get(p + "gate_centres", np.zeros((0, len(codes[k]))))
        _need(gc.ndim == 2 and gc.shape[1] == len(codes[k]) and gc.dtype.kind == "f"
              and (gc.shape[0] > 0) == (model.gate != "none"), where,
              f"link {k + 1} gate centres", f"(G, {len(codes[k])}) floats, G > 0 exactly when "
              f"gate is not 'none' ({model.gate!r})", f"{gc.dtype}{gc.shape}")
        centres.append(np.ascontiguousarray(gc, dtype=float))
    Xp, yp = arrays.get("X_probe"), arrays.get("y_probe")
    _need(Xp is None or Xp.ndim < 1 or Xp.shape[0] <= MAX_PROBE_ROWS, where, "probe arrays",
          f"at most {MAX_PROBE_ROWS} rows", None if Xp is None else Xp.shape)
    _need(Xp is not None and yp is not None and Xp.ndim == 2 and Xp.shape[1] == len(STATE_COLUMNS)
          and yp.shape == (Xp.shape[0], 2), where, "probe arrays", "X_probe (m, 6), y_probe (m, 2)",
          None if Xp is None or yp is None else (Xp.shape, yp.shape))
    model.estimators_ = estimators
    model.mechanical_coef_ = model._mechanical_coef(codes)
    model.gate_centres_ = centres
    gate = info.get("gate", {}) if model.gate != "none" else {}
    try:
        model.gate_bandwidth_ = np.asarray(gate.get("bandwidth", [np.nan, np.nan]), dtype=float)
        model.gate_levels_ = np.asarray(gate.get("levels", np.full((2, 2), np.nan)), dtype=float)
    except (TypeError, ValueError):
        raise InputFileError(f"{where} gate: expected per-link bandwidth and levels, got "
                             f"{gate!r:.80}")
    _need(model.gate_bandwidth_.shape == (2,) and model.gate_levels_.shape == (2, 2)
          and (model.gate == "none" or (np.all(model.gate_bandwidth_ > 0)
                                        and np.all(model.gate_levels_[:, 0] > 0)
                                        and np.all(model.gate_levels_[:, 1]
                                                   > model.gate_levels_[:, 0]))),
          where, "gate", "per-link bandwidth > 0 and levels 0 < lo < hi", f"{gate!r:.80}")
    model.feature_codes_ = codes
    model.feature_names_ = tuple(feature_names(c) for c in codes)
    model.x_mean_, model.x_scale_ = means, scales
    model.gamma_, model.C_, model.epsilon_ = gam, C, eps
    try:
        model.y_var_ = np.asarray(info.get("y_var", [np.nan, np.nan]), dtype=float)
    except (TypeError, ValueError):
        raise InputFileError(f"{where} y_var: expected numbers [V^2], got {info.get('y_var')!r:.80}")
    model.n_support_ = np.array([e.support_vectors_.shape[0] for e in estimators])
    model.n_features_in_ = len(STATE_COLUMNS)
    model.X_probe_, model.y_probe_ = Xp, yp
    model.meta_ = info.get("meta", {})
    try:
        err = float(np.max(np.abs(model.predict(Xp) - yp)))
    except (ValueError, TypeError) as exc:
        raise InputFileError(f"{where}: expected a model scikit-learn "
                             f"{sklearn.__version__} can evaluate, got {exc}")
    _need(err <= _PROBE_ATOL, where, "probe predictions",
          f"the stored values within {_PROBE_ATOL} V (file written with scikit-learn "
          f"{info.get('created_with', {}).get('scikit-learn')!r}, running {sklearn.__version__})",
          f"a difference of {err!r} V")
    return model
