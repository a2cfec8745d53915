"""A second, independent implementation of the arm's equations of motion, for the tests.

Nothing here imports :mod:`viscoarm.dynamics`. The kinetic energy is written from scratch from
the world positions of the mass elements (link 1 and link 2 integrated over their length, elbow
motor as a point mass at the end of link 1, rotors and stator as spinning inertias, tip point
mass), and Lagrange's equations are formed by sympy:

    M(q)   = d^2 T / (d qd d qd)
    c(q,qd)_i = sum_j d^2 T / (d qd_i d q_j) qd_j - dT/dq_i

The flexible link's deflection is w(x, t) = sum_j phi_j(x) delta_j(t) with Euler-Bernoulli
clamped(-mass) mode shapes computed here too (own root finding from the boundary conditions,
own quadrature with ``scipy.integrate.quad``), normalised to phi_j(L2) = 1.
"""
from __future__ import annotations

import functools

import numpy as np
import sympy as sp
from scipy.integrate import quad
from scipy.optimize import brentq


# -- mode shapes, derived from the boundary conditions ------------------------------------------
def _bc_det(bl: float, r: float) -> float:
    """Determinant of the tip boundary conditions of phi = a (cosh - cos) + b (sinh - sin),
    divided by cosh(bl)^2 to stay O(1).

    Tip conditions (from the variation of the Lagrangian with a tip point mass m, r = m/(mu L)):
    phi''(L) = 0 and phi'''(L) = -(m/mu) beta^4 phi(L) = -r bl beta^3 phi(L).
    Rows in units of beta^2 and beta^3.
    """
    c, s, ch, sh = np.cos(bl), np.sin(bl), np.cosh(bl), np.sinh(bl)
    row_m = (ch + c, sh + s)                                   # phi''/beta^2
    row_v = (sh - s + r * bl * (ch - c), ch + c + r * bl * (sh - s))  # phi'''/beta^3 + r bl phi
    return (row_m[0] * row_v[1] - row_m[1] * row_v[0]) / ch**2


def beam_roots(n: int, mass_ratio: float = 0.0) -> np.ndarray:
    """First n roots beta L of the clamped beam with tip mass ratio m_tip/(mu L)."""
    grid = np.linspace(0.05, np.pi * (n + 1), 2000 * (n + 1))
    f = np.array([_bc_det(g, mass_ratio) for g in grid])
    roots = []
    for i in range(len(grid) - 1):
        if f[i] * f[i + 1] < 0:
            roots.append(brentq(_bc_det, grid[i], grid[i + 1], args=(mass_ratio,), xtol=1e-15))
            if len(roots) == n:
                break
    return np.array(roots)


class Shapes:
    """phi_j(x), phi_j''(x) of link 2 normalised to phi_j(L) = 1."""

    def __init__(self, n: int, L: float, mass_ratio: float = 0.0):
        self.L = L
        self.bl = beam_roots(n, mass_ratio) if n else np.zeros(0)
        self.b = self.bl / L
        c, s, ch, sh = np.cos(self.bl), np.sin(self.bl), np.cosh(self.bl), np.sinh(self.bl)
        self.ratio = -(ch + c) / (sh + s)           # b/a from phi''(L) = 0
        self.tip = np.array([self._raw(L, j) for j in range(n)])

    def _raw(self, x, j):
        bx = self.b[j] * x
        return np.cosh(bx) - np.cos(bx) + self.ratio[j] * (np.sinh(bx) - np.sin(bx))

    def phi(self, x, j):
        return self._raw(x, j) / self.tip[j]

    def phi_dd(self, x, j):
        bx, b = self.b[j] * x, self.b[j]
        return b**2 * (np.cosh(bx) + np.cos(bx) + self.ratio[j] * (np.sinh(bx) + np.sin(bx))) \
            / self.tip[j]


def _integral(f, L):
    scale = max(abs(f(x)) for x in np.linspace(0.0, L, 11)) * L
    return quad(f, 0.0, L, epsabs=1e-14 * scale, epsrel=1e-13, limit=200)[0]


def modal_integrals(shapes: Shapes, mu: float, EI: float, m_tip: float) -> dict:
    """v_j = int mu phi_j + m_tip, w_j = int mu x phi_j + m_tip L, M_jk, K_jk (own quadrature)."""
    n, L = len(shapes.b), shapes.L
    v = np.array([mu * _integral(lambda x: shapes.phi(x, j), L) + m_tip for j in range(n)])
    w = np.array([mu * _integral(lambda x: x * shapes.phi(x, j), L) + m_tip * L for j in range(n)])
    M = np.array([[mu * _integral(lambda x: shapes.phi(x, j) * shapes.phi(x, k), L) + m_tip
                   for k in range(n)] for j in range(n)])
    K = np.array([[EI * _integral(lambda x: shapes.phi_dd(x, j) * shapes.phi_dd(x, k), L)
                   for k in range(n)] for j in range(n)])
    return {"v": v, "w": w, "M": M, "K": K}


# -- Lagrangian ---------------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def _symbolic(n: int):
    """Symbolic M(q) and c(q, qd) for n modes; returns (q, qd, consts, M, c)."""
    q = sp.symbols(f"q0:{2 + n}")
    qd = sp.symbols(f"qd0:{2 + n}")
    th1, th2 = q[0], q[1]
    d = q[2:]
    names = "L1 mu1 Is Ie me Jm JL mt m2 S2 J2"
    L1, mu1, Is, Ie, me, Jm, JL, mt, m2, S2, J2 = sp.symbols(names)
    V = sp.symbols(f"V0:{n}")
    W = sp.symbols(f"W0:{n}")
    Mm = [[sp.Symbol(f"M{min(j, k)}{max(j, k)}") for k in range(n)] for j in range(n)]
    x, s = sp.symbols("x s")
    P = sp.symbols(f"P0:{n}")           # phi_j(x) placeholders inside the link integral

    def tdiff(expr):
        return sum(sp.diff(expr, qi) * qdi for qi, qdi in zip(q, qd))

    def speed2(pos):
        vx, vy = tdiff(pos[0]), tdiff(pos[1])
        return sp.expand(vx**2 + vy**2)

    th12 = th1 + th2
    elbow = (L1 * sp.cos(th1), L1 * sp.sin(th1))
    # link 1: element at distance s from the shoulder
    p1 = (s * sp.cos(th1), s * sp.sin(th1))
    T = sp.Rational(1, 2) * sp.integrate(mu1 * speed2(p1), (s, 0, L1))
    # shoulder rotor, elbow stator (turn with link 1); elbow motor mass at the elbow
    T += sp.Rational(1, 2) * (Is + Ie) * qd[0]**2 + sp.Rational(1, 2) * me * speed2(elbow)
    # elbow rotor and set collar turn with link 2
    T += sp.Rational(1, 2) * (Jm + JL) * (qd[0] + qd[1])**2
    # link 2 element at x with lateral deflection w = sum P_j delta_j
    wdef = sum(Pj * dj for Pj, dj in zip(P, d))
    p2 = (elbow[0] + x * sp.cos(th12) - wdef * sp.sin(th12),
          elbow[1] + x * sp.sin(th12) + wdef * sp.cos(th12))
    integrand = sp.Poly(speed2(p2), x, *P)
    T2 = 0
    for monom, coeff in integrand.terms():
        a, b = monom[0], monom[1:]
        deg_p = sum(b)
        idx = [j for j, e in enumerate(b) for _ in range(e)]
        if deg_p == 0:
            val = {0: m2, 1: S2, 2: J2}[a]
        elif deg_p == 1:
            val = {0: V[idx[0]], 1: W[idx[0]]}[a]
        else:
            if a != 0:
                raise AssertionError("unexpected monomial")
            val = Mm[idx[0]][idx[1]]
        T2 += coeff * val
    T += sp.Rational(1, 2) * T2
    # (the tip point mass is folded into m2, S2, J2, V, W, M: its integrand is the same
    # polynomial evaluated at x = L2, P = phi(L2) = 1, so its monomials are m_t, m_t L2, ...)
    T = sp.expand(T)
    Msym = sp.hessian(T, qd)
    dTdqd = [sp.diff(T, v) for v in qd]
    c = [sum(sp.diff(dTdqd[i], q[j]) * qd[j] for j in range(2 + n)) - sp.diff(T, q[i])
         for i in range(2 + n)]
    consts = (L1, mu1, Is, Ie, me, Jm, JL, m2, S2, J2) + V + W + tuple(
        Mm[j][k] for j in range(n) for k in range(j, n))
    return q, qd, consts, Msym, sp.Matrix(c)


class SympyArm:
    """Lambdified M(q), c(q, qd) and modal K of the arm with ``n`` modes of link 2.

    Parameters are given by value (SI), not through viscoarm.params, except that an ArmParams-like
    object with the same field names can be passed for convenience.
    """

    def __init__(self, arm, n: int, mode_shape: str = "clamped-free"):
        self.n = n
        mu2, L2, mt = arm.rho2 * arm.A2, arm.L2, arm.tip_mass
        ratio = mt / (mu2 * L2) if mode_shape == "clamped-mass" else 0.0
        self.shapes = Shapes(n, L2, ratio)
        ints = modal_integrals(self.shapes, mu2, arm.EI2, mt)
        self.integrals = ints
        values = dict(L1=arm.L1, mu1=arm.rho1 * arm.A1, Is=arm.I_s, Ie=arm.I_e, me=arm.m_e,
                      Jm=arm.J_m, JL=arm.J_L,
                      m2=mu2 * L2 + mt, S2=mu2 * L2**2 / 2 + mt * L2,
                      J2=mu2 * L2**3 / 3 + mt * L2**2)
        q, qd, consts, Msym, csym = _symbolic(n)
        subs = {}
        for sym in consts:
            nm = sym.name
            if nm in values:
                subs[sym] = values[nm]
            elif nm[0] == "V":
                subs[sym] = ints["v"][int(nm[1:])]
            elif nm[0] == "W":
                subs[sym] = ints["w"][int(nm[1:])]
            else:
                subs[sym] = ints["M"][int(nm[1]), int(nm[2])]
        self._M = sp.lambdify([q], Msym.subs(subs), "numpy")
        self._c = sp.lambdify([q, qd], csym.subs(subs), "numpy")
        self.K = ints["K"]

    def mass_matrix(self, z) -> np.ndarray:
        return np.array(self._M(tuple(z)), dtype=float)

    def bias(self, z, zd) -> np.ndarray:
        return np.array(self._c(tuple(z), tuple(zd)), dtype=float).reshape(-1)
