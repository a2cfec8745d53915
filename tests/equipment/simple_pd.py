"""A small PD controller for the equipment tests (the tests' own: the bridge, the supervisor and
the fault injection must not care what drives them). Importable through pytest's pythonpath."""
import numpy as np

from viscoarm.control.feedback import torque_to_volts
from viscoarm.control.velocity import VelocityEstimator
from viscoarm.params import load_params

P = load_params("paper")


class PD:
    """Diagonal PD on the trajectory's samples: gains 0.5, 0.1 N m/rad and 0.05, 0.01 N m s/rad."""

    def __init__(self, traj):
        self.traj, self.vel = traj, VelocityEstimator(traj.dt)

    def reset(self, q0):
        self.vel.reset(q0)

    def step(self, k, q):
        qd = self.vel.update(q)
        u = torque_to_volts(np.array([0.5, 0.1]) * (self.traj.q[k] - q)
                            + np.array([0.05, 0.01]) * (self.traj.qd[k] - qd), P)
        return u, {"feedback": u, "qd_est": qd}
