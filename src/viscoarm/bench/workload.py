"""The reference workload: a fixed amount of work that absolute times are divided by, so that
figures measured on different machines compare.

Definition (the project's ``shared/tools/reference_workload.py``, the same numbers):
21 scikit-learn ``SVR`` fits (RBF kernel, ``gamma="scale"``, ``epsilon=0.01``) on 600 samples of
4 standard-normal features ``X`` with target ``sum(sin(X)) + 0.1 N(0, 1)``, generator seed 0:
the paper's seven C values (100, 10, 7, 1, 0.1, 0.05, 0.01) three times. About 2.2 s on the
project's 2-core machine when idle; a study that costs "7.5 workloads" takes 7.5 times as long
as this on the same machine at the same moment.

``viscoarm bench`` measures it before the first benchmark and after each one, and gives every
absolute time beside it (``time / workload``).
"""
from __future__ import annotations

import time

#: The paper's C values (section 5.2), the C of the workload's fits.
WORKLOAD_CS = (100.0, 10.0, 7.0, 1.0, 0.1, 0.05, 0.01)
N_SAMPLES, N_FEATURES, N_ROUNDS = 600, 4, 3


def workload_data():
    """``(X (600, 4), y (600,))`` of the workload (seed 0)."""
    import numpy as np
    rng = np.random.default_rng(0)
    X = rng.normal(size=(N_SAMPLES, N_FEATURES))
    y = np.sin(X).sum(axis=1) + 0.1 * rng.normal(size=N_SAMPLES)
    return X, y


def reference_workload() -> float:
    """Wall time of one reference workload [s] (the 21 fits; the data drawn outside)."""
    from sklearn.svm import SVR
    X, y = workload_data()
    t0 = time.perf_counter()
    for _ in range(N_ROUNDS):
        for C in WORKLOAD_CS:
            SVR(C=C, epsilon=0.01, gamma="scale").fit(X, y)
    return time.perf_counter() - t0


class Workloads:
    """Reference workloads measured during a benchmark run: :meth:`measure` between
    benchmarks, :meth:`around` the workload of the span between two measurements."""

    def __init__(self):
        self.times_s: list = []

    def measure(self) -> float:
        self.times_s.append(reference_workload())
        return self.times_s[-1]

    def around(self, i: int) -> float:
        """The smaller of measurement ``i`` (before a benchmark) and ``i + 1`` (after it) [s]:
        the machine's speed then, not a moment when the VM was slowed (one of three workloads
        took 4.6 s against 2.4-2.5 s in one run, measured)."""
        t = self.times_s
        return min(t[i], t[min(i + 1, len(t) - 1)])

    def summary(self) -> dict:
        import numpy as np
        t = np.asarray(self.times_s)
        return {"times_s": t.tolist(), "median_s": float(np.median(t)), "min_s": float(t.min()),
                "max_s": float(t.max()),
                "definition": "21 sklearn SVR fits (RBF, gamma='scale', epsilon=0.01) on 600 "
                              "samples of 4 standard-normal features, seed 0: C = 100, 10, 7, "
                              "1, 0.1, 0.05, 0.01, three times"}
