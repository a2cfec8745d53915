"""Two-link arm with a flexible link 2 by assumed modes (paper eq. 48-50; REFERENCE.md section 2).

Generalised coordinates, written once: ``z = (theta1, theta2, delta_1, ..., delta_n)`` with the
joint angles [rad] and the modal tip deflections [m] of link 2 (shapes of
:mod:`viscoarm.dynamics.modes`, phi_j(L) = 1). Lagrange's equations give::

    B(z) zdd + c(z, zd) + K z + D zd = (tau1, tau2, 0, ..., 0)

Kinetic energy of a point x of link 2 in the link-2 frame (w = sum phi_j delta_j, W = th1d + th2d)::

    v = (L1 th1d sin th2 - W w,  L1 th1d cos th2 + W x + wdot)

integrated over the link (plus tip mass and the rotors turning with link 2) gives, with
``a = S2 cos th2 - (v . delta) sin th2`` and ``E = delta^T Mphi delta``::

    B11 = hub1 + J2a + m2 L1^2 + 2 L1 a + E     B12 = J2a + L1 a + E     B22 = J2a + E
    B1d = L1 cos(th2) v + w                    B2d = w                  Bdd = Mphi

and ``c = Bdot zd - 1/2 d(zd^T B zd)/dz`` (only th2 and the deltas appear in B). With n = 0 this is
exactly :mod:`viscoarm.dynamics.rigid`. K = blockdiag(0, 0, Kphi); D = blockdiag(0, 0, C1 Kphi).
Joint friction is the equipment's, not included here.
"""
from __future__ import annotations

import numpy as np

from ..params import ArmParams, Params
from .modes import ModalData, modal_data


class FlexibleModel:
    """Assumed-mode model of the arm; methods take unbatched arrays of length ``2 + n``.

    Parameters
    ----------
    params : Params or ArmParams
    n_modes : int, optional
        Overrides ``arm.n_modes`` (0 = rigid).
    """

    def __init__(self, params, n_modes: int | None = None):
        self.arm: ArmParams = params.arm if isinstance(params, Params) else params
        self.modes: ModalData = modal_data(self.arm, n_modes)
        self.n_modes = self.modes.n
        self.dof = 2 + self.n_modes

    # -- matrices --------------------------------------------------------------------------
    def mass_matrix(self, z) -> np.ndarray:
        """B(z) [mixed units: kg m^2, kg m, kg], shape (2+n, 2+n)."""
        a, md, n = self.arm, self.modes, self.n_modes
        z = np.asarray(z, float)
        th2, d = z[1], z[2:]
        c2, s2 = np.cos(th2), np.sin(th2)
        aa = a.S2 * c2 - (md.v @ d) * s2
        E = d @ md.M @ d
        J2a = a.J2_axis
        B = np.zeros((2 + n, 2 + n))
        B[0, 0] = a.hub1 + J2a + a.m2_total * a.L1**2 + 2 * a.L1 * aa + E
        B[0, 1] = B[1, 0] = J2a + a.L1 * aa + E
        B[1, 1] = J2a + E
        if n:
            B[0, 2:] = B[2:, 0] = a.L1 * c2 * md.v + md.w
            B[1, 2:] = B[2:, 1] = md.w
            B[2:, 2:] = md.M
        return B

    def mass_matrix_derivatives(self, z) -> list[np.ndarray]:
        """dB/dz_i for i = 0..1+n (dB/dtheta1 = 0), each (2+n, 2+n)."""
        a, md, n = self.arm, self.modes, self.n_modes
        z = np.asarray(z, float)
        th2, d = z[1], z[2:]
        c2, s2 = np.cos(th2), np.sin(th2)
        out = [np.zeros((2 + n, 2 + n))]
        dB = np.zeros((2 + n, 2 + n))
        da = -a.S2 * s2 - (md.v @ d) * c2
        dB[0, 0] = 2 * a.L1 * da
        dB[0, 1] = dB[1, 0] = a.L1 * da
        if n:
            dB[0, 2:] = dB[2:, 0] = -a.L1 * s2 * md.v
        out.append(dB)
        Md = md.M @ d
        for j in range(n):
            dB = np.zeros((2 + n, 2 + n))
            dB[0, 0] = -2 * a.L1 * md.v[j] * s2 + 2 * Md[j]
            dB[0, 1] = dB[1, 0] = -a.L1 * md.v[j] * s2 + 2 * Md[j]
            dB[1, 1] = 2 * Md[j]
            out.append(dB)
        return out

    def bias(self, z, zd) -> np.ndarray:
        """Coriolis and centrifugal terms c(z, zd) = Bdot zd - 1/2 d(zd^T B zd)/dz, shape (2+n,)."""
        zd = np.asarray(zd, float)
        dBs = self.mass_matrix_derivatives(z)
        Bdot = sum(dB * zd[i] for i, dB in enumerate(dBs))
        return Bdot @ zd - 0.5 * np.array([zd @ dB @ zd for dB in dBs])

    def stiffness(self) -> np.ndarray:
        """K = blockdiag(0, 0, Kphi), shape (2+n, 2+n) [N/m on the modal block]."""
        K = np.zeros((self.dof, self.dof))
        K[2:, 2:] = self.modes.K
        return K

    def damping(self) -> np.ndarray:
        """Structural damping blockdiag(0, 0, C1 Kphi) [N s/m on the modal block]."""
        D = np.zeros((self.dof, self.dof))
        D[2:, 2:] = self.modes.D
        return D

    # -- dynamics --------------------------------------------------------------------------
    def forward(self, z, zd, tau) -> np.ndarray:
        """zdd for joint torques ``tau`` (2,) [N m] (after friction), shape (2+n,)."""
        z, zd = np.asarray(z, float), np.asarray(zd, float)
        Q = np.zeros(self.dof)
        Q[:2] = tau
        rhs = Q - self.bias(z, zd) - self.stiffness() @ z - self.damping() @ zd
        return np.linalg.solve(self.mass_matrix(z), rhs)

    def inverse(self, z, zd, zdd) -> np.ndarray:
        """Generalised forces B zdd + c + K z + D zd, shape (2+n,) (last n must be 0 if feasible)."""
        z, zd, zdd = (np.asarray(v, float) for v in (z, zd, zdd))
        return (self.mass_matrix(z) @ zdd + self.bias(z, zd) + self.stiffness() @ z
                + self.damping() @ zd)

    def kinetic_energy(self, z, zd) -> float:
        """0.5 zd^T B(z) zd [J]."""
        zd = np.asarray(zd, float)
        return 0.5 * float(zd @ self.mass_matrix(z) @ zd)

    def elastic_energy(self, z) -> float:
        """0.5 delta^T Kphi delta [J]."""
        d = np.asarray(z, float)[2:]
        return 0.5 * float(d @ self.modes.K @ d)

    def highest_frequency(self, theta2: float | None = None) -> float:
        """Largest natural frequency [rad/s] of the linearised arm with free joints
        (generalised eigenvalues of (K, B(z)) at zero deflection); 0 for the rigid model.

        Parameters
        ----------
        theta2 : float, optional
            Elbow angle [rad]. By default the maximum over a grid of theta2 in [0, pi]
            (at zero deflection B depends on cos theta2 only; the extreme lies at theta2 = 0
            or pi, about 1.5 % above the pi/2 value for the paper arm), so that a step chosen
            from it holds in every posture.
        """
        if self.n_modes == 0:
            return 0.0
        from scipy.linalg import eigh
        grid = np.linspace(0.0, np.pi, 19) if theta2 is None else [theta2]
        best = 0.0
        for th2 in grid:
            z = np.zeros(self.dof)
            z[1] = th2
            lam = eigh(self.stiffness(), self.mass_matrix(z), eigvals_only=True)
            best = max(best, float(np.sqrt(max(lam.max(), 0.0))))
        return best

    def pack(self) -> np.ndarray:
        """Constants for the compiled kernel :func:`viscoarm.equipment.kernels.accel`.

        Layout: [n, hub1, J2a, m2 L1^2, L1, S2, v(n), w(n), M(n*n), K(n*n), D(n*n)].
        """
        a, md, n = self.arm, self.modes, self.n_modes
        head = [float(n), a.hub1, a.J2_axis, a.m2_total * a.L1**2, a.L1, a.S2]
        return np.concatenate([np.array(head), md.v, md.w, md.M.ravel(), md.K.ravel(),
                               md.D.ravel()]).astype(np.float64)
