"""Checks that a parameter set describes an arm the models can be built from.

Every number of a parameter file can be valid on its own while together they describe an arm
no model can represent; :func:`check_arm` builds the models once and says so in one line. The
command line and the study run it on every preset they load (the parameters layer, below the
models, validates the numbers only).
"""
from __future__ import annotations

import math

#: Most integration steps per simulated second a parameter set may need (assumed: at 5 to 10 us
#: per RK4 step, 1e7 steps are one to two minutes of computation for every second of the arm's
#: motion; the shipped presets need 1e3 (rigid) to 1.2e6 (the paper preset with 8 modes)).
MAX_STEPS_PER_SECOND = 1e7

import numpy as np

from ..errors import ParameterError
from ..params import Params
from .flexible import FlexibleModel
from .rigid import mass_matrix


def integration_step(p: Params, n_modes: int | None = None, integrator: str | None = None,
                     w: float | None = None) -> float:
    """The simulated arm's internal step [s]: RK4 at ``min(max_step, mode_step_factor / w)``
    (``w`` the highest natural frequency with free joints [rad/s]), ROS2 at ``max_step``, EXP4
    (adaptive) at most ``exp_max_step`` with modes and RK4's rule on the rigid arm, where it is
    RK4 (:class:`viscoarm.equipment.simulated.SimulatedArm`'s rule)."""
    return _step_rule(p, n_modes, integrator, w)[0]


def _step_rule(p: Params, n_modes, integrator, w) -> tuple[float, str]:
    """:func:`integration_step` and the field that sets it (``"max_step"``,
    ``"exp_max_step"`` or ``"mode_step_factor"``), with ``w`` [rad/s] as there."""
    eq = p.equipment
    integrator = integrator or eq.integrator or "exp4"
    if integrator == "ros2":
        return float(eq.max_step), "max_step"
    if w is None:
        w = FlexibleModel(p, n_modes).highest_frequency()
    if w > 0 and integrator == "exp4":
        return float(eq.exp_max_step), "exp_max_step"
    if w > 0 and eq.mode_step_factor / w < eq.max_step:
        return float(eq.mode_step_factor / w), "mode_step_factor"
    return float(eq.max_step), "max_step"


def check_work(p: Params, origin: str | None = None, *, n_modes: int | None = None,
               integrator: str | None = None, w: float | None = None) -> float:
    """Refuse a parameter set whose integration would take absurdly long: more than
    :data:`MAX_STEPS_PER_SECOND` internal steps per simulated second, naming the fields that
    make the step small; returns the step [s].

    Raises
    ------
    ParameterError
        One line: the fields, the steps needed and the limit.
    """
    origin = p.name if origin is None else origin
    eq = p.equipment
    h, field = _step_rule(p, n_modes, integrator, w)
    steps = 1.0 / h if h > 0 else math.inf
    if steps <= MAX_STEPS_PER_SECOND:
        return h
    modes = p.arm.n_modes if n_modes is None else n_modes
    if field != "mode_step_factor":
        fields = f"equipment.{field} = {getattr(eq, field):g} s"
    else:
        fields = (f"equipment.mode_step_factor = {eq.mode_step_factor:g} with arm.n_modes = "
                  f"{modes} and arm.EI2 = {p.arm.EI2:g} N m^2 (highest mode "
                  f"{eq.mode_step_factor / h:.3g} rad/s)")
    raise ParameterError(f"{origin}: {fields}: expected an integration step of at least "
                         f"{1 / MAX_STEPS_PER_SECOND:g} s (at most {MAX_STEPS_PER_SECOND:.0e} "
                         f"steps per simulated second, an assumed bound on a run's cost), got "
                         f"{h:.3g} s ({steps:.3g} steps per second of motion)")


def check_arm(p: Params, origin: str | None = None) -> Params:
    """Each number of a user file can be valid while together they describe an arm no model can
    represent (a 1e10 m link, a 1e94 kg m^2 rotor), or one whose integration would never finish
    (``max_step = 1e-9``, ``mode_step_factor = 1e-12``): build the flexible model once and refuse
    the file, naming it and the fields, if that fails numerically (instead of a traceback later)
    or needs more than :data:`MAX_STEPS_PER_SECOND` (:func:`check_work`); returns ``p``.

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
        check_work(p, origin, w=w)
    except ParameterError:
        raise
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        raise ParameterError(f"{origin}: [arm]: expected values of a physically possible arm, got "
                             f"values the arm models cannot be built from "
                             f"({exc.__class__.__name__}: {exc})") from None
    return p
