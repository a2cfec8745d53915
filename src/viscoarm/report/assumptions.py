"""Every assumption of a study in one list: what the paper leaves open and what we chose.

:func:`collect_assumptions` joins the parameters whose source is "assumed"
(:func:`viscoarm.params.assumptions`) with the assumed constants of the other modules (operator
design parameter, SVR epsilon, RC cut-offs, trajectory, viscoelasticity scaling, noise seeds...).
Values are read from the modules at run time, so the list cannot drift from the code; the
"why" of each module constant is written here, next to where the report prints it.
"""
from __future__ import annotations

import inspect

import numpy as np

from ..params import Params, assumptions


def _module_constants(params: Params) -> list[dict]:
    from ..control import operators, system, velocity
    from .. import trajectories
    from ..studies import operator as operator_study
    from ..human import library, scaling
    from ..learning import dataset, train
    from ..dynamics import validation

    traj_defaults = {k: v.default for k, v in
                     inspect.signature(trajectories.default_trajectory).parameters.items()
                     if v.default is not inspect.Parameter.empty}
    traj_defaults.pop("dt", None)
    q0 = np.degrees(np.asarray(traj_defaults.pop("q_start"), float)).round(6).tolist()
    rows = [
        ("control.k", system.DEFAULT_K, "-", "viscoarm.control.system.DEFAULT_K",
         "Operator design parameter k (paper eq. 58-59); the paper gives no value. About half "
         "the critical k of the discrete Bezout loop; the k sweep shows the whole range."),
        ("svr.epsilon", train.DEFAULT_EPSILON, "V",
         "viscoarm.learning.train.DEFAULT_EPSILON",
         "Width of the SVR's insensitive tube; the paper tunes only C."),
        ("svr.standardize", True, "-", "viscoarm.learning.svr.SVRFeedforward",
         "SVR inputs standardised (training mean and std) before the RBF kernel of width "
         "sigma^2 = var(output) (paper eq. 45), so the kernel does not depend on input units."),
        ("training.fc_link2", dataset.DEFAULT_FC, "Hz", "viscoarm.learning.dataset.DEFAULT_FC",
         "Cut-off of the RC filter on link 2's velocity in the training data (paper section "
         "4.2 names the filter, not its cut-off)."),
        ("control.fc_velocity", velocity.FC_VELOCITY, "Hz",
         "viscoarm.control.velocity.FC_VELOCITY",
         "Cut-off of the controller's velocity filter (encoder difference through an RC "
         "filter)."),
        ("control.fc_diff", operators.FC_DIFF, "Hz", "viscoarm.control.operators.FC_DIFF",
         "Cut-off of the differentiation filter inside the operator S (Butterworth, order 2): "
         "S needs derivatives of the measured angle, which the paper does not say how it took."),
        ("control.pd_gains", "diag(R), diag(D)", "N m/rad, N m s/rad",
         "viscoarm.control.system.make_controller",
         "The PD controller that logs the training data has the same per-joint stiffness and "
         "damping as the viscoelastic feedback, without its cross terms (paper: 'PD control', "
         "no gains)."),
        ("trajectory.q_start", q0, "deg", "viscoarm.trajectories.default_trajectory",
         "Start posture; the paper uses the posture of its viscoelasticity measurement and "
         "prints neither."),
        ("trajectory.reach", [traj_defaults["dx"], traj_defaults["dy"]], "m",
         "viscoarm.trajectories.default_trajectory",
         "Hand displacement (dx, dy), straight line, minimum jerk (Flash & Hogan 1985); the "
         "paper's target trajectory is not printed."),
        ("trajectory.timing", [traj_defaults["t_hold_before"], traj_defaults["t_move"],
                               traj_defaults["t_hold_after"]], "s",
         "viscoarm.trajectories.default_trajectory",
         "Hold before, movement time, hold after (6 s in all)."),
        ("viscoelasticity.entry", library.DEFAULT_ENTRY, "-",
         "viscoarm.human.library.DEFAULT_ENTRY",
         "Published human joint stiffness and viscosity (Shadmehr & Mussa-Ivaldi 1994) in place "
         "of the paper's Figure 6, whose numbers are not in the text."),
        ("viscoelasticity.scaling", scaling.METHOD, "-", "viscoarm.human.scaling.METHOD",
         "Human-sized R, D would need tens of amperes on this arm; the paper does not say how "
         "it scaled them."),
        ("viscoelasticity.q_robot", np.degrees(scaling.DEFAULT_ROBOT_POSTURE).round(6).tolist(),
         "deg", "viscoarm.human.scaling.DEFAULT_ROBOT_POSTURE",
         "Robot posture at which the scaling keeps per-joint natural frequencies and damping "
         "ratios (the start posture of the trajectory)."),
        ("operator.unstable_rmse", operator_study.UNSTABLE_RMSE, "rad",
         "viscoarm.studies.operator.UNSTABLE_RMSE",
         "A run of the operator study counts as unstable above this RMSE, or when more than 5 % "
         "of its commands sit at the DA limit (analysis threshold, not a paper value)."),
        ("simulation.max_steps_per_second", validation.MAX_STEPS_PER_SECOND, "1/s",
         "viscoarm.dynamics.validation.MAX_STEPS_PER_SECOND",
         "Parameter sets whose integration needs more internal steps per simulated second are "
         "refused (a tiny max_step or mode_step_factor, or many stiff modes, would never "
         "finish); the shipped presets need 1e3 to 1.2e6."),
        ("study.test_seed", "1000 + training seed", "-", "viscoarm.studies.paper_tables",
         "Test runs use a sensor-noise seed different from their training run's; the paper's "
         "experiments each have their own measurement noise."),
    ]
    return [{"name": n, "value": v, "unit": u, "source": s, "why": w}
            for n, v, u, s, w in rows]


def collect_assumptions(params: Params) -> list[dict]:
    """All assumptions of a study with ``params``.

    Returns
    -------
    list of dict
        ``{"name", "value", "unit", "source", "why"}``; the parameter fields first
        (``source`` = ``"viscoarm.params (<preset>)"``), then the module constants.
        ``equipment.encoder_noise`` is the calibrated sensor noise (its ``why`` says how).
    """
    out = [{"name": a["name"], "value": a["value"], "unit": a["unit"],
            "source": f"viscoarm.params ({params.name})", "why": a["doc"]}
           for a in assumptions(params)]
    return out + _module_constants(params)
