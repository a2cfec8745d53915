"""Measure the identification on the hidden test arms (not a test: a script that prints).

    python tests/identification/measure_arms.py --seeds 0 1 2

For each arm of ``identification_arms.HIDDEN`` and seed: the time of ``identify_device`` (both
excitation runs in process plus the identification), the largest relative error of the
voltage-level mass matrix rows over elbow angles -2.5..2.5 rad, the largest dead-zone break
error [V], the viscous and Coulomb friction errors in voltage units, the free-run validation
NRMSE, the encoder noise and the mode verdict. The reference workload
(``/work/shared/tools/reference_workload.py``, 21 scikit-learn SVR fits) is timed in the same
run, before and after, so the absolute times can be compared across machines.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from identification_arms import KINDS, P, hidden_arm  # noqa: E402

from viscoarm.equipment.simulated import SimulatedArm  # noqa: E402
from viscoarm.identification.regressor import VoltageModel  # noqa: E402
from viscoarm.studies.identification import identify_device  # noqa: E402

REFERENCE = Path("/work/shared/tools/reference_workload.py")


def reference_workload() -> str:
    if not REFERENCE.exists():
        return "n/a"
    out = subprocess.run([sys.executable, str(REFERENCE)], capture_output=True, text=True)
    return out.stdout.strip() + " s"


def measure(kind: str, seed: int) -> str:
    H = hidden_arm(kind)
    folder = Path(tempfile.mkdtemp())
    t0 = time.perf_counter()
    ident, _ = identify_device(SimulatedArm(H, seed=1 + seed), P, log_prefix=folder / kind,
                               seed=seed)
    t = time.perf_counter() - t0
    est, true = VoltageModel.from_params(ident.params), VoltageModel.from_params(H)
    q2 = np.linspace(-2.5, 2.5, 11)
    Me, Mt = est.voltage_mass_matrix(q2), true.voltage_mass_matrix(q2)
    rows = (np.linalg.norm(Me - Mt, axis=-1) / np.linalg.norm(Mt, axis=-1)).max(axis=0)
    breaks = np.abs(est.breaks - true.breaks).max()
    visc = np.abs(est.viscous / true.viscous - 1)
    coul = np.abs(est.coulomb / true.coulomb - 1)
    m = ident.mode
    mode = (f"mode: clamped {m.clamped_hz:.3g} Hz, free {m.free_hz:.3g} Hz, zeta "
            f"{m.zeta_clamped:.3g}" if m.identified else "no mode (rigid for these data)")
    return (f"{kind:6s} seed {seed}  {t:5.1f} s  M/g rows {100 * rows[0]:.2f} / "
            f"{100 * rows[1]:.2f} %"
            f"  breaks {1e3 * breaks:.1f} mV  viscous {100 * visc[0]:.1f} / {100 * visc[1]:.1f} %"
            f"  Coulomb {100 * coul[0]:.1f} / {100 * coul[1]:.1f} %  NRMSE "
            f"{100 * ident.validation.nrmse[0]:.1f} / {100 * ident.validation.nrmse[1]:.1f} %"
            f"  noise {ident.noise.std[0]:.2f} / {ident.noise.std[1]:.2f} counts  {mode}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    a = ap.parse_args()
    print(f"reference workload before: {reference_workload()}")
    for seed in a.seeds:
        for kind in KINDS:
            print(measure(kind, seed), flush=True)
    print(f"reference workload after: {reference_workload()}")


if __name__ == "__main__":
    main()
