"""Linear analysis of the arm and the paper's loops with python-control (extra ``[control]``).

- :mod:`.linear`: :func:`linearize` (the arm and its drive chain about a posture, continuous or
  sampled with a zero-order hold), :func:`linear_equivalent` (the simulated arm it describes);
- :mod:`.loops`: :func:`viscoelastic_loop` (the feedback of eq. 51 with the velocity filter and
  the sampling, optionally inside the operator loop), :func:`operator_loop`, :func:`critical_k`;
- :mod:`.summary`: :func:`margins`, :func:`bandwidth`, :func:`analyze`;
- :mod:`.lqr`: :func:`lqr_feedback`, an LQR baseline as 2x2 R, D matrices;
- :mod:`.plots`: Bode and Nyquist figures.
"""
from .linear import linear_equivalent, linearize, small_signal_gain
from .loops import Loop, critical_k, operator_loop, velocity_filter, viscoelastic_loop
from .lqr import LQRFeedback, lqr_feedback
from .summary import analyze, bandwidth, margins

__all__ = ["linearize", "linear_equivalent", "small_signal_gain", "Loop", "viscoelastic_loop",
           "operator_loop", "critical_k", "velocity_filter", "margins", "bandwidth", "analyze",
           "LQRFeedback", "lqr_feedback"]
