"""Assumed-mode shapes of the flexible link 2 (Euler-Bernoulli beam clamped at the elbow hub).

Mode shapes (REFERENCE.md section 2; De Luca & Siciliano 1991)::

    phi_j(x) = [cosh(b x) - cos(b x) - s_j (sinh(b x) - sin(b x))] / phi_j_raw(L)
    s_j = (cosh(bL) + cos(bL)) / (sinh(bL) + sin(bL))

normalised to phi_j(L) = 1 so that the modal coordinate delta_j is the tip deflection [m].
The roots b_j L solve the characteristic equation

- clamped-free:  1 + cos(bL) cosh(bL) = 0                       (bL = 1.8751, 4.6941, ...)
- clamped-mass:  1 + cos cosh + r bL (cos sinh - sin cosh) = 0,  r = m_tip / (mu L)

(a tip point mass leaves the tip bending moment zero, so s_j keeps the same form).
Modal integrals are computed by Gauss-Legendre quadrature on [0, L].
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import ArmParams

_N_QUAD = 200


def characteristic(bl: float, mass_ratio: float = 0.0) -> float:
    """Characteristic function of the clamped(-mass) beam at bL [-]; zero at the mode roots."""
    c, ch, s, sh = np.cos(bl), np.cosh(bl), np.sin(bl), np.sinh(bl)
    return 1.0 + c * ch + mass_ratio * bl * (c * sh - s * ch)


def mode_roots(n_modes: int, mass_ratio: float = 0.0) -> np.ndarray:
    """First ``n_modes`` roots b_j L [-] of :func:`characteristic` (bracketed near (j - 1/2) pi).

    The function is scaled by 1/cosh to keep it O(1) for large roots.
    """
    from scipy.optimize import brentq     # here: a rigid arm (no modes) does not need SciPy

    roots = []
    f = lambda x: characteristic(x, mass_ratio) / np.cosh(x)  # noqa: E731
    grid = np.linspace(1e-3, (n_modes + 1) * np.pi, 4000 * (n_modes + 1))
    vals = f(grid)
    for i in range(len(grid) - 1):
        if vals[i] == 0.0 or vals[i] * vals[i + 1] < 0:
            roots.append(brentq(f, grid[i], grid[i + 1], xtol=1e-14))
            if len(roots) == n_modes:
                break
    return np.array(roots)


def _raw(x, b, s):
    bx = b * x
    return np.cosh(bx) - np.cos(bx) - s * (np.sinh(bx) - np.sin(bx))


def _raw_dd(x, b, s):
    bx = b * x
    return b**2 * (np.cosh(bx) + np.cos(bx) - s * (np.sinh(bx) + np.sin(bx)))


@dataclass(frozen=True)
class ModalData:
    """Modal quantities of link 2 for ``n`` assumed modes (shapes normalised to phi(L) = 1).

    Attributes
    ----------
    beta : ndarray (n,)
        Wave numbers b_j [1/m].
    s : ndarray (n,)
        Shape coefficients s_j [-].
    scale : ndarray (n,)
        Raw tip value used for normalisation [-].
    v : ndarray (n,)
        int mu2 phi_j dx + m_tip phi_j(L) [kg].
    w : ndarray (n,)
        int mu2 x phi_j dx + m_tip L phi_j(L) [kg m].
    M : ndarray (n, n)
        Modal mass int mu2 phi_j phi_k + m_tip phi_j(L) phi_k(L) [kg].
    K : ndarray (n, n)
        Modal stiffness EI int phi_j'' phi_k'' [N/m].
    D : ndarray (n, n)
        Modal damping C1 K (Kelvin-Voigt reading of the paper's C1, assumed) [N s/m].
    """

    beta: np.ndarray
    s: np.ndarray
    scale: np.ndarray
    v: np.ndarray
    w: np.ndarray
    M: np.ndarray
    K: np.ndarray
    D: np.ndarray
    L: float

    @property
    def n(self) -> int:
        return len(self.beta)

    def shape(self, x) -> np.ndarray:
        """phi_j(x) for x [m] of shape (m,) -> (m, n) [-]."""
        x = np.asarray(x, float)[:, None]
        return _raw(x, self.beta, self.s) / self.scale

    def clamped_frequencies(self) -> np.ndarray:
        """Natural frequencies of the link clamped at the hub [rad/s] (generalised eigenvalues)."""
        if self.n == 0:
            return np.zeros(0)
        from scipy.linalg import eigh
        return np.sqrt(np.abs(eigh(self.K, self.M, eigvals_only=True)))


def modal_data(arm: ArmParams, n_modes: int | None = None) -> ModalData:
    """Compute the modal data of link 2 for ``arm`` (``n_modes`` overrides ``arm.n_modes``)."""
    n = arm.n_modes if n_modes is None else int(n_modes)
    L, mu, mt = arm.L2, arm.mu2, arm.tip_mass
    if n == 0:
        z = np.zeros(0)
        return ModalData(z, z, z, z, z, np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0)), L)
    ratio = mt / (mu * L) if arm.mode_shape == "clamped-mass" else 0.0
    bl = mode_roots(n, ratio)
    b = bl / L
    s = (np.cosh(bl) + np.cos(bl)) / (np.sinh(bl) + np.sin(bl))
    scale = _raw(L, b, s)
    xg, wg = np.polynomial.legendre.leggauss(_N_QUAD)
    x = 0.5 * L * (xg + 1.0)
    wq = 0.5 * L * wg
    phi = _raw(x[:, None], b, s) / scale            # (m, n)
    phidd = _raw_dd(x[:, None], b, s) / scale
    v = mu * wq @ phi + mt * 1.0
    w = mu * (wq * x) @ phi + mt * L
    M = mu * (phi * wq[:, None]).T @ phi + mt * np.ones((n, n))
    K = arm.EI2 * (phidd * wq[:, None]).T @ phidd
    M = 0.5 * (M + M.T)
    K = 0.5 * (K + K.T)
    return ModalData(b, s, scale, v, w, M, K, arm.C1 * K, L)
