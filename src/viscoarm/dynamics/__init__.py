"""Dynamics: rigid two-link arm, flexible link 2 by assumed modes, the paper's nominal model."""
from .nominal import NominalModel, nominal_inertias, nominal_model
from .rigid import (bias_forces, coriolis_matrix, forward_dynamics, forward_kinematics,
                    inverse_dynamics, inverse_kinematics, jacobian, kinetic_energy, mass_matrix)

__all__ = ["mass_matrix", "bias_forces", "coriolis_matrix", "forward_dynamics",
           "inverse_dynamics", "kinetic_energy", "forward_kinematics", "jacobian",
           "inverse_kinematics", "NominalModel", "nominal_model", "nominal_inertias"]
