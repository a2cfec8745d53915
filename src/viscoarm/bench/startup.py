"""Benchmark: start-up cost, ``import viscoarm`` and ``viscoarm --help``, each in a fresh
Python process (medians over interleaved repetitions), and which heavy libraries the import
pulls in (none of numba, scikit-learn, matplotlib, MuJoCo should be).

Run ``viscoarm bench --only startup`` or ``python benchmarks/bench_startup.py``. Comparing two
source trees (e.g. before and after a change): ``python benchmarks/bench_startup.py --src
OTHER/src`` measures both side by side in one run.
"""
from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time

HEAVY = ("numba", "sklearn", "matplotlib", "mujoco", "scipy", "control", "gymnasium")

_IMPORT = "import viscoarm"
_HELP = "import sys; from viscoarm.cli.main import main; sys.exit(main(['--help']))"
_LOADED = ("import sys, json, viscoarm; print(json.dumps(sorted(m for m in %r "
           "if m in sys.modules)))" % (HEAVY,))


def _time(code: str, src: str | None) -> float:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def bench_startup(repeats: int = 7, *, sources=(None,)) -> dict:
    """Median wall time [s] of a fresh ``python -c 'import viscoarm'`` and of ``viscoarm
    --help`` for each source tree in ``sources`` (None: the installed package), interleaved;
    the baseline is a fresh ``python -c 'pass'``.

    Returns
    -------
    dict
        ``{"python_s", "trees": {label: {"import_s", "help_s", "import_over_python_s",
        "heavy_imported": [...]}}}``.
    """
    runs = {"python": []}
    labels = ["installed" if s is None else s for s in sources]
    for lab in labels:
        runs[lab + ":import"], runs[lab + ":help"] = [], []
    for _ in range(max(1, repeats)):
        runs["python"].append(_time("pass", None))
        for lab, src in zip(labels, sources):
            runs[lab + ":import"].append(_time(_IMPORT, src))
            runs[lab + ":help"].append(_time(_HELP, src))
    med = {k: statistics.median(v) for k, v in runs.items()}
    out = {"python_s": med["python"], "repeats": repeats, "trees": {}}
    for lab, src in zip(labels, sources):
        env = dict(os.environ)
        if src is not None:
            env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
        loaded = subprocess.run([sys.executable, "-c", _LOADED], env=env, check=True,
                                capture_output=True, text=True).stdout.strip()
        out["trees"][lab] = {"import_s": med[lab + ":import"], "help_s": med[lab + ":help"],
                             "import_over_python_s": med[lab + ":import"] - med["python"],
                             "heavy_imported": __import__("json").loads(loaded)}
    return out


def format_startup(res: dict) -> str:
    lines = [f"start-up (median of {res['repeats']}, fresh processes; python itself "
             f"{1e3 * res['python_s']:.0f} ms):"]
    for lab, r in res["trees"].items():
        lines.append(f"  {lab}: import viscoarm {1e3 * r['import_s']:.0f} ms "
                     f"(+{1e3 * r['import_over_python_s']:.0f} ms over python), viscoarm --help "
                     f"{1e3 * r['help_s']:.0f} ms; heavy libraries imported: "
                     f"{', '.join(r['heavy_imported']) or 'none'}")
    return "\n".join(lines)
