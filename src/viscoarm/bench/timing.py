"""Side-by-side timing: callables measured in the same repetition, interleaved, medians reported."""
from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import numpy as np


def interleaved(fns: dict, repeats: int) -> dict:
    """Time every callable of ``fns`` once per repetition, in turn, ``repeats`` times.

    Parameters
    ----------
    fns : dict of str -> callable
        Zero-argument callables (warm them up before: compile, caches).
    repeats : int
        Repetitions (>= 1).

    Returns
    -------
    dict of str -> dict
        ``{"median_s", "min_s", "times_s"}`` per name [s]; interleaving makes machine load
        affect every method alike.
    """
    times = {k: [] for k in fns}
    for _ in range(max(1, int(repeats))):
        for k, f in fns.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    return {k: {"median_s": float(np.median(v)), "min_s": float(np.min(v)), "times_s": v}
            for k, v in times.items()}


def machine() -> dict:
    """The machine the numbers were measured on (quote them with it)."""
    import numba
    import numpy
    info = {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(), "python": platform.python_version(),
            "numpy": numpy.__version__, "numba": numba.__version__}
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        info["load_average_1min"] = os.getloadavg()[0]
    except (OSError, AttributeError):
        pass
    try:
        import mujoco
        info["mujoco"] = mujoco.__version__
    except ImportError:
        info["mujoco"] = None
    info["package_bytecode"] = package_bytecode()
    return info


def package_bytecode() -> bool:
    """Whether this package's modules have up-to-date compiled bytecode beside them: without it
    (an editable install under ``PYTHONDONTWRITEBYTECODE``, as in some sandboxes) every command
    compiles the modules it imports, about 0.1 s of each (measured: the warm study 0.43 s
    against 0.33 s); ``pip install .`` compiles them when it installs."""
    import importlib.util
    src = Path(__file__)
    pyc = Path(importlib.util.cache_from_source(str(src)))
    try:
        return pyc.stat().st_mtime >= src.stat().st_mtime
    except OSError:
        return False
