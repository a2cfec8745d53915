"""Checks that a parameter set describes an arm the models can be built from.

Every number of a parameter file can be valid on its own while together they describe an arm
no model can represent; :func:`check_arm` builds the models once and says so in one line. The
command line and the study run it on every preset they load (the parameters layer, below the
models, validates the numbers only).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..params import Params
from .flexible import FlexibleModel
from .rigid import mass_matrix


def check_arm(p: Params, origin: str | None = None) -> Params:
    """Each number of a user file can be valid while together they describe an arm no model can
    represent (a 1e10 m link, a 1e94 kg m^2 rotor): build the flexible model once and refuse the
    file, naming it, if that fails numerically (instead of a traceback later); returns ``p``.

    ``origin`` names the parameter set in the message (default ``p.name``).
    """
    origin = p.name if origin is None else origin
    try:
        with np.errstate(over="raise", invalid="raise"):
            model = FlexibleModel(p)
            model.pack()
            w = model.highest_frequency()
            M = mass_matrix(np.array([0.5, 1.5]), p)
            Minv = np.linalg.solve(M, np.eye(2))
        if not (math.isfinite(w) and np.all(np.isfinite(Minv))):
            raise FloatingPointError(f"highest modal frequency {w!r}, inverse inertia {Minv!r}")
    except ParameterError:
        raise
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        raise ParameterError(f"{origin}: [arm]: expected values of a physically possible arm, got "
                             f"values the arm models cannot be built from "
                             f"({exc.__class__.__name__}: {exc})") from None
    return p
