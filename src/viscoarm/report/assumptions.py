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
    from ..analysis import lqr
    from ..loop import animation
    from . import stages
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
        ("lqr.weights", [lqr.LQR_ERROR_MAX, lqr.LQR_VELOCITY_ERROR_MAX, lqr.LQR_VOLT_MAX],
         "rad, rad/s, V", "viscoarm.analysis.lqr",
         "Bryson weights of the LQR baseline of the linear analysis (the paper has no LQR): "
         "this error, velocity error and command cost alike. Smaller errors make the loop "
         "amplify the encoder quantisation into commands at the DA limit."),
        ("animation.fps", stages.ANIMATION_FPS, "1/s", "viscoarm.report.stages.ANIMATION_FPS",
         "Frame rate of the report's animation of Figure 13's runs: low, to keep the GIF small "
         "(presentation only)."),
        ("animation.drawn_deflection", animation.DRAWN_DEFLECTION, "L2",
         "viscoarm.loop.animation.DRAWN_DEFLECTION",
         "Largest drawn tip deflection of link 2 when the animation scales it (the scale is "
         "printed on every frame; presentation only)."),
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
            for n, v, u, s, w in rows + _learning_constants()]


def _learning_constants() -> list[tuple]:
    """The assumptions of the learned feedforward's safety, the benchmarks and the search."""
    from ..learning import gate, smoothing
    from ..studies import benchmark, best_tracking, excitation, generalisation
    return [
        ("svr.gate", [gate.GATE_QUANTILE, gate.GATE_RATIO, gate.GATE_BANDWIDTH], "-",
         "viscoarm.learning.gate",
         "Out-of-distribution gate of every learned feedforward (quantile of the training "
         "data's own kernel density above which the output is trusted, density ratio at which "
         "it is off, bandwidth rule): a level set by the data; the correction fades out over a "
         "few bandwidths. Applied per movement in a plan."),
        ("svr.rest", [gate.REST_SPEED, gate.REST_ACCEL], "rad/s, rad/s^2",
         "viscoarm.learning.gate.REST_SPEED",
         "Below these reference speeds and accelerations the arm is at rest: a movement's "
         "gate is its smallest; the residual learner is anchored to no correction at rest."),
        ("training.zero_phase_window", smoothing.ZERO_PHASE_WINDOW, "s",
         "viscoarm.learning.smoothing.ZERO_PHASE_WINDOW",
         "Savitzky-Golay window of the residual learner's training derivatives: the paper's "
         "causal processing mismeasures the acceleration by more than the residual itself."),
        ("training.excitation", excitation.excitation_design(), "deg, m, s",
         "viscoarm.studies.excitation",
         "The excitation set of the learners that generalise: a star of reaches from three "
         "postures covering the sizes and speeds of normal reaches."),
        ("training.excitation_integrator", excitation.FLEXIBLE_INTEGRATOR, "-",
         "viscoarm.studies.excitation.FLEXIBLE_INTEGRATOR",
         "Integrator of the excitation runs on an arm with modes (within about 1 % of RK4 in "
         "closed-loop RMSE at a tenth of the cost)."),
        ("generalisation.default_learner", generalisation.DEFAULT_LEARNER, "-",
         "viscoarm.studies.generalisation.DEFAULT_LEARNER",
         "The learner of viscoarm train: the one that beats the mechanical model on the "
         "held-out benchmark."),
        ("heldout.arm", [benchmark.HELDOUT_N_MODES, list(benchmark.HELDOUT_SEEDS)],
         "modes, seeds", "viscoarm.studies.benchmark",
         "The held-out benchmark runs on the rigid arm (the first mode at 591.6 Hz changes the "
         "RMSE by under 2 %) with two noise seeds of its own."),
        ("best_tracking.seeds", {"search": list(best_tracking.SEARCH_SEEDS),
                                 "test": list(best_tracking.TEST_SEEDS)}, "-",
         "viscoarm.studies.best_tracking",
         "The search chooses on its own seeds and reports on others (held out), on the rigid "
         "arm."),
        ("best_tracking.grids", {"k": list(best_tracking.KS),
                                 "fc_velocity": list(best_tracking.FC_VELOCITY),
                                 "fc_diff": [v for v in best_tracking.FC_DIFF]}, "-, Hz, Hz",
         "viscoarm.studies.best_tracking",
         "Grids of the coordinate descent around the defaults (k below the critical 0.68, "
         "cut-offs below the Nyquist frequency)."),
    ]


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
