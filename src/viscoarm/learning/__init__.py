"""Learning: training datasets logged under PD control and the SVR feedforward learner.

Paper sections 2.2, 4.2, 5.2. Modules:

- :mod:`.dataset` -- :class:`Dataset` (CSV + JSON sidecar), :func:`rc_filter`,
  :func:`dataset_from_arrays` (the paper's processing), :func:`concat`, :func:`plot_dataset`.
- :mod:`.features` -- :data:`STATE_COLUMNS` and the ``paper`` / ``extended`` / ``mechanical``
  feature sets.
- :mod:`.svr` -- :class:`SVRFeedforward`, the scikit-learn estimator (one RBF SVR per link;
  optional anchor at rest and out-of-distribution gate).
- :mod:`.gate` -- the out-of-distribution gate (kernel density of the training inputs).
- :mod:`.smoothing` -- zero-phase derivatives of training runs (the residual learner's).
- :mod:`.fast` -- :class:`FastSVRPredictor`, the numba-compiled evaluator (gate included), and
  its numpy references :func:`rbf_reference`, :func:`reference_parts`.
- :mod:`.feedforward` -- :class:`SVRFeedforwardController`, the control system's adapter.
- :mod:`.residual` -- the mechanical model plus a learned correction, placed in the operator
  loop.
- :mod:`.planned` -- a learned plan computed once for a reference and replayed.
- :mod:`.modelfile` -- :func:`save_model`, :func:`load_model` (versioned, checksummed, no pickle).
- :mod:`.synthetic` -- synthetic data for tests and benchmarks.
"""
from .dataset import (CSV_COLUMNS, DEFAULT_FC, Dataset, concat, dataset_from_arrays,
                      load_dataset, plot_dataset, rc_filter, save_dataset)
from .fast import FastSVRPredictor, rbf_reference, reference_predict
from .features import FEATURE_SETS, STATE_COLUMNS, state_matrix
from .feedforward import SVRFeedforwardController
from .modelfile import (MODEL_FORMAT, MODEL_VERSION, load_model, model_from_bytes, model_to_bytes,
                        read_model_meta, save_model)
from .svr import SVRFeedforward, from_dataset

__all__ = ["CSV_COLUMNS", "DEFAULT_FC", "Dataset", "concat", "dataset_from_arrays",
           "load_dataset", "plot_dataset", "rc_filter", "save_dataset", "FastSVRPredictor",
           "rbf_reference", "reference_predict", "FEATURE_SETS", "STATE_COLUMNS", "state_matrix",
           "SVRFeedforwardController", "MODEL_FORMAT", "MODEL_VERSION", "load_model",
           "model_from_bytes", "model_to_bytes",
           "read_model_meta", "save_model", "SVRFeedforward", "from_dataset"]
