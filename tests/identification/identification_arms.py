"""Test arms the identification is not told about.

Each hidden arm is the paper preset perturbed the way a user's arm differs from ours: other
masses and tip load, friction doubled, an asymmetric dead zone, amplifier gains off by up to
20 %, and one with a second link soft enough to put its first mode (2.55 Hz clamped) inside
the control band. The identification starts from the ``paper`` preset and sees only what a
device returns: encoder counts for the voltages it writes.
"""
from __future__ import annotations

import numpy as np

from viscoarm.params import load_params

P = load_params("paper")

HIDDEN = {
    # heavier elbow motor, a tip load, +20 % / -15 % amplifier gains; the paper's stiff link
    "heavy": {"arm.m_e": 0.17, "arm.tip_mass": 0.015, "equipment.servo_gain": (0.12, 0.085),
              "equipment.deadzone_right": (0.26, 0.14), "equipment.deadzone_left": (-0.13, -0.29),
              "equipment.integrator": "ros2"},
    # a soft link 2 with a tip load: clamped first mode 2.55 Hz, free-joint mode 20 Hz;
    # -20 % / +20 % gains
    "soft": {"arm.m_e": 0.11, "arm.tip_mass": 0.02, "arm.EI2": 0.02, "arm.C1": 1.25e-3,
             "equipment.servo_gain": (0.08, 0.12), "equipment.deadzone_right": (0.15, 0.27),
             "equipment.deadzone_left": (-0.28, -0.12)},
    # a lighter elbow and link 2, +20 % gains on both joints, rigid
    "light": {"arm.m_e": 0.09, "arm.rho2": 6000.0, "arm.n_modes": 0,
              "equipment.servo_gain": (0.12, 0.12), "equipment.deadzone_right": (0.22, 0.18),
              "equipment.deadzone_left": (-0.30, -0.16)},
}
KINDS = tuple(HIDDEN)


def hidden_arm(kind: str):
    """The hidden arm ``kind``: friction doubled (viscous and Coulomb) plus its changes."""
    ch = {"arm.B1": 2 * P.arm.B1, "arm.B2": 2 * P.arm.B2,
          "equipment.coulomb": tuple(2 * np.asarray(P.equipment.coulomb)), "name": f"hidden-{kind}"}
    ch.update(HIDDEN[kind])
    return P.replace(**ch)
