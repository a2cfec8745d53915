"""Human arm viscoelasticity: published data, scaling to the robot, hand space, estimation.

Paper sections 3.1 and 4.1, Figures 6 and 7 (``C(e) = D e_dot + R e``, eq. 51-52).

- :mod:`.library`: shipped entries (``list_entries``, ``load_viscoelasticity``,
  ``viscoelasticity_from_matrices``), validated symmetric positive definite.
- :mod:`.segments`: human arm segment data on the robot's two-link formulas.
- :mod:`.scaling`: ``scale_to_robot`` (keeps per-joint natural frequencies and damping
  ratios), ``default_gains`` (the control system's R, D), ``feedback_effort``.
- :mod:`.handspace`: ``hand_stiffness``, ``hand_viscosity``, ``ellipse``.
- :mod:`.plots`: ``plot_stiffness_ellipses`` (Figure 7), ``plot_viscoelasticity`` (Figure 6).
- :mod:`.perturbation`, :mod:`.logfile`: simulated perturbation experiment, log CSV format.
- :mod:`.estimation`, :mod:`.kalman`: least squares, conventional and UD Kalman filters.
"""
from .estimation import (Estimate, estimate, estimate_kalman, estimate_ls, regressors)
from .handspace import ellipse, ellipses_along_path, hand_stiffness, hand_viscosity
from .kalman import (KalmanFilter, UDKalmanFilter, bierman_update, kalman_predict,
                     kalman_update, thornton_update, ud_factorize, ud_to_cov)
from .library import (DEFAULT_ENTRY, Viscoelasticity, check_matrix, list_entries,
                      load_viscoelasticity, viscoelasticity_from_matrices)
from .logfile import COLUMNS, PerturbationLog, read_log
from .perturbation import PerturbationDesign, SensorNoise, simulate_perturbation
from .plots import plot_stiffness_ellipses, plot_viscoelasticity
from .scaling import (DEFAULT_ROBOT_POSTURE, FeedbackEffort, LoopModes, ScaledViscoelasticity,
                      default_gains, feedback_effort, loop_modes, scale_to_robot)
from .segments import ArmSegments, human_mass_matrix

__all__ = [
    "DEFAULT_ENTRY", "Viscoelasticity", "check_matrix", "list_entries", "load_viscoelasticity",
    "viscoelasticity_from_matrices", "ArmSegments", "human_mass_matrix",
    "DEFAULT_ROBOT_POSTURE", "LoopModes", "ScaledViscoelasticity", "FeedbackEffort",
    "loop_modes", "scale_to_robot", "default_gains", "feedback_effort",
    "hand_stiffness", "hand_viscosity", "ellipse", "ellipses_along_path",
    "plot_stiffness_ellipses", "plot_viscoelasticity",
    "COLUMNS", "PerturbationLog", "read_log", "PerturbationDesign", "SensorNoise",
    "simulate_perturbation",
    "Estimate", "estimate", "estimate_ls", "estimate_kalman", "regressors",
    "KalmanFilter", "UDKalmanFilter", "bierman_update", "thornton_update", "kalman_update",
    "kalman_predict", "ud_factorize", "ud_to_cov",
]
