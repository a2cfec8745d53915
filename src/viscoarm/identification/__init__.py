"""System identification of the arm from voltage and encoder data (the estimation maths).

What a user's arm can tell through its voltages and encoder counts, and what it cannot:

- :mod:`.regressor`: the rigid arm's three base inertial parameters per joint over the chain
  gain (the voltage-level mass matrix), viscous and Coulomb friction in volts, the dead-zone
  breaks; one common scale of inertia and gain is not identifiable.
- :mod:`.signals`: logged records, zero-phase filtering of both sides of the equations.
- :mod:`.estimate`: separable nonlinear least squares, Newey-West standard errors, excitation
  checks.
- :mod:`.flexible`: what a soft link 2's first mode adds to the joint equations; identified
  when the data see it, reported plainly when they cannot (a mode above the Nyquist frequency
  is not observable).
- :mod:`.noise`: the encoder noise (maximum likelihood at rest).
- :mod:`.excitation`: the multisine excitation design within the limits.
- :mod:`.validation`: free-run simulation of the identified preset on unseen excitation.
- :mod:`.mapping`, :mod:`.preset`: back to preset fields (the preset's joint-1 chain gain sets
  the scale), the preset TOML and a Monte Carlo configuration.
- :mod:`.identify`: the whole chain from records, :func:`identify_records`.

The part that drives a device through the I/O protocol is
:mod:`viscoarm.studies.identification`; the command is ``viscoarm identify``. The method is
written up in ``docs/IDENTIFICATION.md``.
"""
from .identify import Identification, ModeResult, identify_records
from .regressor import VoltageModel
from .signals import Record

__all__ = ["Identification", "ModeResult", "identify_records", "VoltageModel", "Record"]
