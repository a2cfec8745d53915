"""Control: viscoelastic feedback, feedforward, operator-based robust design, control system.

- :mod:`.feedback`: ``ViscoelasticFeedback(R, D)`` (eq. 51, 52), ``PDFeedback``,
  ``torque_to_volts`` / ``volts_to_torque`` (the known chain).
- :mod:`.velocity`: ``VelocityEstimator(dt, fc)`` (backward difference + RC filter).
- :mod:`.feedforward`: ``NoFeedforward``, ``MechanicalFeedforward(params, nominal=None)``.
- :mod:`.operators`: ``CoprimeFactorisation``, ``OperatorCompensator`` (section 4.3,
  eq. 53-59; block diagram and the reading of eq. 54 in its docstring).
- :mod:`.lipschitz`: ``lipschitz_estimate`` (robust-stability condition).
- :mod:`.system`: ``ControlSystem``, ``make_controller``.
"""
from .feedback import PDFeedback, ViscoelasticFeedback, torque_to_volts, volts_to_torque
from .feedforward import MechanicalFeedforward, NoFeedforward
from .lipschitz import lipschitz_estimate
from .operators import CoprimeFactorisation, LTIOperator, OperatorCompensator
from .system import ControlSystem, make_controller
from .velocity import VelocityEstimator

__all__ = ["PDFeedback", "ViscoelasticFeedback", "torque_to_volts", "volts_to_torque",
           "MechanicalFeedforward", "NoFeedforward", "lipschitz_estimate",
           "CoprimeFactorisation", "LTIOperator", "OperatorCompensator", "ControlSystem",
           "make_controller", "VelocityEstimator"]
