"""Operator-based robust right coprime factorisation (paper section 4.3, eq. 53-59).

Deng, Inoue & Ishikawa (IEEE TAC 51(4):645, 2006): a plant ``P = N D^-1`` with stable ``N, D``
is right coprime if stable ``A, B`` (``B`` invertible) give ``A N + B D = M`` unimodular; the loop
``u = B^-1 (r - A(y))`` is then stable, and robustly so for ``P + dP = (N + dN) D^-1`` if
``||[A(N + dN) - A N] M^-1||_Lip < 1`` (:mod:`viscoarm.control.lipschitz`).

What is implemented (discrete time at the controller sample time dt, zero-order hold)
------------------------------------------------------------------------------------------
All operators act per joint, in torque [N m] and angle [rad]. Signals are deviations from rest
at k = 0 (zero before the first sample), so ``y`` is ``q - q0``.

- ``P_hat = N_hat`` (eq. 53, 55): ``m_hat y'' + B y' = w`` discretised *exactly* for a
  zero-order-held input: ``N_hat(z) = (b1 z^-1 + b2 z^-2) / ((1 - z^-1)(1 - alpha z^-1))``,
  ``alpha = exp(-B dt / m_hat)``. ``D_hat^-1 = D_hat = I`` (eq. 56).
- ``S`` (``S P_hat = I``, eq. 54), the inverse of P_hat realised with filtered differentiation::

      S(y) = F(z) (1 - z^-1)(1 - alpha z^-1) / (b1 + b2) y

  i.e. the exact inverse with its sampling zero (near z = -1, which would ring at the Nyquist
  frequency) replaced by its DC gain. For B -> 0 it is ``m_hat (y_k - 2 y_k-1 + y_k-2) / dt^2``,
  the backward second difference. ``F`` is an optional low-pass (Butterworth, unit DC gain,
  cut-off ``fc_diff``, assumed) against encoder quantisation noise. Exactly::

      S P_hat = F Delta,   Delta(z) = (b1 z^-1 + b2 z^-2) / (b1 + b2),

  the best a causal operator can do: a unit-DC-gain delay of about 1.5 samples. So
  ``S P_hat = I`` holds on signals slow compared with dt and 1 / fc_diff; tests check both the
  exact identity and the approximation.
- ``R = I`` (eq. 54).
- ``A = k S`` so ``A N_hat = k F Delta`` (eq. 58, ``= k I`` up to the same delay),
  ``B = (1 - k) I`` (eq. 59). Bezout: ``A N_hat + B D_hat = M = (1 - k) I + k F Delta``, which is
  ``I`` at low frequency and unimodular (stable with a stable inverse) only for
  ``k < k_crit`` (:meth:`CoprimeFactorisation.critical_k`; 2/3 without filter: the root of
  ``(1 - k) + k (z^-1 + z^-2)/2`` reaches the unit circle at 1/3 of the sampling frequency).

How eq. 54 is read
------------------
Line 1 of eq. 54, ``u* - S(y) + S N_hat D_hat^-1 (u) = R(u)``, with ``R = I`` solved for the
plant input gives ``u = u* - [S(y) - S P_hat(u)]``: the bracket is a disturbance observer
(``d_hat``, the extra torque the nominal plant would need to produce the measured y, seen through
F Delta) cancelled through R. In continuous time, with ``S P_hat = I``, the equation is an
identity and u cannot be solved for; in discrete time ``S P_hat = F Delta`` is strictly causal,
so the line is an explicit recursion: we implement it literally, with ``S P_hat(u)`` computed by
an internal nominal model driven by the applied u. On the nominal plant ``S(y) = S P_hat(u)``
exactly, so ``u = u*`` and ``y = P_hat(u*)`` (lines 2-3 of eq. 54): transparent, to rounding.

The stabilising loop of Figure 9b, ``u* = B^-1 (r - A(y)) = (r - k S(y)) / (1 - k)``, can be used
with or without that inner loop (``structure``):

- ``"coprime"`` (default): Figure 9b around the measured plant, ``u = (r - k S(y)) / (1 - k)``.
  On a plant ``m y'' + B y' + d = u`` it behaves as ``((1 - k) m + k m_hat) y'' + B y' +
  (1 - k) d = r``: inertia mismatch and disturbances (dead zone, Coulomb friction, coupling)
  shrink by (1 - k); noise through S grows by k / (1 - k). Algebraically it is a disturbance
  observer with static gain Q = k whose internal model is u itself (no delay):
  ``u = r - k (S(y) - u)``.
- ``"observer"``: eq. 54 alone, ``u = r - [S(y) - S P_hat(u)]``; cancels low-frequency
  disturbances fully (Q = F), noise through S with gain 1; stable on the nominal plant for any
  F, and for inertia mismatch while ``|(m_hat/m - 1) F Delta| < 1``.
- ``"both"``: Figure 5 as drawn, the eq. 54 inner loop inside the Figure 9b loop.

Block diagram as implemented (r = tau_C + tau_F from the 2-DOF controller, in N m; the
S blocks are one operator, evaluated once per tick)::

           "coprime" / "both" (Fig. 9b)        "observer" / "both" (eq. 54, R = I)

  r -->(+)--[ B^-1 = 1/(1-k) ]-- u* -->(+)-------------------+---> u --[ P ]--+--> y
        ^ -                             ^ - d_hat            |                |
        |                               |                    |                |
        |                              (+)<-- - [ S P_hat ]<-+                |
        |                               ^ +                                   |
        |                               +-------------[ S ]<------------------+
        |                                                                     |
        +--------------------------[ A = k S ]<-------------------------------+

    d_hat = S(y) - S P_hat(u); without "coprime": u* = r; without "observer": u = u*.

Numbers (paper preset, dt = 0.01 s; ``critical_k`` and white quantisation noise of one count,
std q/sqrt(12), pushed through S; reproduce with ``CoprimeFactorisation.critical_k`` and
``S.apply``)::

    F                      k_crit   S-noise joint 1   S-noise joint 2   [V through the chain]
    none                   0.667    0.84              2.46
    Butterworth 2, 20 Hz   0.604    0.19              0.57
    Butterworth 2, 10 Hz   0.683    0.061             0.18     <- default (assumed)
    Butterworth 2,  5 Hz   0.782    0.018             0.053

The noise reaches u with gain k/(1-k) ("coprime"), 1 ("observer") or 1/(1-k) ("both"). The
elbow (m22_hat = 5.4e-4 kg m^2, 1.5e-3 rad per count, 2.34e-3 N m/V) is the noisy joint.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..dynamics.nominal import NominalModel, nominal_model, zoh_phi
from ..errors import ParameterError, expect
from ..params import Params

#: Default cut-off of the differentiation filter F [Hz]; assumed, the same 10 Hz as the velocity
#: RC filter (see "Numbers" in the module docstring). ``None`` disables the filter.
FC_DIFF = 10.0

STRUCTURES = ("coprime", "observer", "both")


# --------------------------------------------------------------------------- LTI operators
class LTIOperator:
    """Two independent SISO discrete transfer functions ``b_j(z^-1) / a_j(z^-1)``, j = 1, 2.

    Works on whole signals (:meth:`apply`, zero initial state) and tick by tick (:meth:`step`,
    direct form II transposed, the same numbers).

    Parameters
    ----------
    b, a : array_like, shape (2, nb), (2, na)
        Numerator and denominator coefficients in powers of z^-1, per joint; ``a[:, 0] != 0``.
    name : str
    """

    def __init__(self, b, a, name: str = "operator"):
        b = np.atleast_2d(np.asarray(b, float))
        a = np.atleast_2d(np.asarray(a, float))
        if b.shape[0] == 1:
            b = np.repeat(b, 2, 0)
        if a.shape[0] == 1:
            a = np.repeat(a, 2, 0)
        expect(b.shape[0] == 2 and a.shape[0] == 2, f"{name} coefficients",
               "2 rows (one per joint)", (b.shape, a.shape), ParameterError)
        expect(np.all(a[:, 0] != 0), f"{name} denominator", "a non-zero leading coefficient",
               a[:, 0].tolist(), ParameterError)
        n = max(b.shape[1], a.shape[1])
        self.b = np.pad(b, ((0, 0), (0, n - b.shape[1]))) / a[:, :1]
        self.a = np.pad(a, ((0, 0), (0, n - a.shape[1]))) / a[:, :1]
        self.name = name
        self.reset()

    # ---- algebra (exact, by polynomial arithmetic) ----
    def __matmul__(self, other: "LTIOperator") -> "LTIOperator":
        """Composition ``self @ other`` = self(other(x))."""
        b = [np.convolve(self.b[j], other.b[j]) for j in range(2)]
        a = [np.convolve(self.a[j], other.a[j]) for j in range(2)]
        return LTIOperator(b, a, f"{self.name}.{other.name}")

    def __add__(self, other: "LTIOperator") -> "LTIOperator":
        b = [_padd(np.convolve(self.b[j], other.a[j]), np.convolve(other.b[j], self.a[j]))
             for j in range(2)]
        a = [np.convolve(self.a[j], other.a[j]) for j in range(2)]
        return LTIOperator(b, a, f"({self.name}+{other.name})")

    def scaled(self, c) -> "LTIOperator":
        """``c * self`` with ``c`` a scalar or (2,) per joint."""
        c = np.broadcast_to(np.asarray(c, float), (2,))
        return LTIOperator(self.b * c[:, None], self.a, f"{self.name}")

    def inverse(self) -> "LTIOperator":
        """The inverse operator (requires a non-zero leading numerator coefficient)."""
        expect(np.all(np.abs(self.b[:, 0]) > 0), f"{self.name} inverse",
               "a biproper operator (b0 != 0)", self.b[:, 0].tolist(), ParameterError)
        return LTIOperator(self.a, self.b, f"{self.name}^-1")

    def poles(self) -> list[np.ndarray]:
        """Poles per joint (roots of the denominator in z)."""
        return [np.roots(np.trim_zeros(self.a[j], "b")) for j in range(2)]

    def dc_gain(self) -> np.ndarray:
        """b(1) / a(1) per joint (inf for a pole at z = 1)."""
        with np.errstate(divide="ignore"):
            return self.b.sum(1) / self.a.sum(1)

    @property
    def strictly_causal(self) -> bool:
        """True if the output at k does not depend on the input at k (b0 = 0)."""
        return bool(np.all(self.b[:, 0] == 0))

    # ---- signals ----
    def apply(self, x) -> np.ndarray:
        """Output for a whole input ``x`` of shape (n, 2), zero initial state."""
        from scipy.signal import lfilter
        x = np.asarray(x, float)
        return np.stack([lfilter(self.b[j], self.a[j], x[:, j]) for j in range(2)], -1)

    def reset(self) -> None:
        """Zero state (rest)."""
        self._z = np.zeros((2, self.b.shape[1] - 1))

    def peek(self) -> np.ndarray:
        """Output at the current tick of a strictly causal operator, before its input is known."""
        expect(self.strictly_causal, f"{self.name}.peek", "a strictly causal operator (b0 = 0)",
               self.b[:, 0].tolist(), ParameterError)
        return self._z[:, 0].copy() if self._z.shape[1] else np.zeros(2)

    def step(self, x) -> np.ndarray:
        """Feed one input sample (2,), return the output sample (2,)."""
        x = np.asarray(x, float)
        z = self._z
        if z.shape[1] == 0:
            return self.b[:, 0] * x
        y = self.b[:, 0] * x + z[:, 0]
        znew = np.empty_like(z)
        znew[:, :-1] = z[:, 1:]
        znew[:, -1] = 0.0
        znew += self.b[:, 1:] * x[:, None] - self.a[:, 1:] * y[:, None]
        self._z = znew
        return y


def _padd(p, q) -> np.ndarray:
    n = max(len(p), len(q))
    return np.pad(p, (0, n - len(p))) + np.pad(q, (0, n - len(q)))


def identity() -> LTIOperator:
    """The identity map I."""
    return LTIOperator([[1.0], [1.0]], [[1.0], [1.0]], "I")


def gain(c) -> LTIOperator:
    """Static gain ``c`` (scalar or per joint)."""
    return identity().scaled(c)


# --------------------------------------------------------------------------- the nominal plant
def nominal_plant_operator(model: NominalModel, dt: float) -> LTIOperator:
    """``P_hat = N_hat`` (eq. 53, 55) discretised exactly for a zero-order-held torque.

    ``y_k = (b1 u_k-1 + b2 u_k-2) - a1 y_k-1 - a2 y_k-2`` with ``a = (1, -(1 + alpha), alpha)``,
    ``b1 = phi2 / m``, ``b2 = (phi1^2 - alpha phi2) / m``. Input torque [N m], output angle
    deviation [rad].
    """
    m = np.asarray(model.m_hat, float)
    Bv = np.asarray(model.B, float)
    alpha = np.exp(-Bv / m * dt)
    phi1, phi2 = zoh_phi(Bv / m, dt)
    b = np.stack([np.zeros(2), phi2 / m, (phi1**2 - alpha * phi2) / m], -1)
    a = np.stack([np.ones(2), -(1 + alpha), alpha], -1)
    return LTIOperator(b, a, "N_hat")


def diff_filter(dt: float, fc: float | None, order: int = 2) -> LTIOperator:
    """Low-pass F of the filtered differentiation: Butterworth, unit DC gain (bilinear).

    Parameters
    ----------
    dt : float
        Sample time [s].
    fc : float or None
        Cut-off [Hz] below the Nyquist frequency; ``None`` gives F = I.
    order : int
        Filter order (>= 1).
    """
    if fc is None:
        return identity()
    fny = 0.5 / dt
    expect(0 < fc < fny, "fc_diff", f"a cut-off in (0, {fny}) Hz or None", fc, ParameterError)
    expect(int(order) == order and order >= 1, "order", "an integer >= 1", order, ParameterError)
    from scipy.signal import butter
    b, a = butter(int(order), fc, fs=1.0 / dt)
    return LTIOperator([b, b], [a, a], "F")


@dataclass
class CoprimeFactorisation:
    """The operators of section 4.3 for one nominal model, sample time, k and filter.

    Parameters
    ----------
    nominal : NominalModel
        ``m_hat`` [kg m^2], ``B`` [N m s/rad] (eq. 53, 57).
    dt : float
        Sample time [s].
    k : float
        Design parameter of eq. 58, 59, in [0, 1).
    fc_diff : float or None
        Cut-off of the differentiation filter F [Hz] (assumed; ``None`` = no filter).
    order : int
        Order of F.

    Attributes
    ----------
    N_hat, D_hat, D_hat_inv, S, R, A, B, F, Delta, SP, M : LTIOperator
        ``SP = S P_hat = F Delta`` and ``M = A N_hat + B D_hat`` built analytically (the
        integrator of N_hat cancelled exactly); tests compare them with the numerical
        compositions.
    """

    nominal: NominalModel
    dt: float
    k: float = 0.5
    fc_diff: float | None = FC_DIFF
    order: int = 2

    def __post_init__(self):
        expect(math.isfinite(self.k) and 0.0 <= self.k < 1.0, "k",
               "a design parameter in [0, 1) (eq. 58, 59)", self.k, ParameterError)
        expect(self.dt > 0, "dt", "a positive sample time [s]", self.dt, ParameterError)
        self.N_hat = nominal_plant_operator(self.nominal, self.dt)
        self.D_hat = identity()
        self.D_hat_inv = identity()
        self.R = identity()
        self.F = diff_filter(self.dt, self.fc_diff, self.order)
        bsum = self.N_hat.b.sum(1)
        inv_fir = LTIOperator(self.N_hat.a / bsum[:, None], [[1.0], [1.0]], "P_hat^-1")
        self.S = self.F @ inv_fir
        self.S.name = "S"
        self.Delta = LTIOperator(self.N_hat.b / bsum[:, None], [[1.0], [1.0]], "Delta")
        self.SP = self.F @ self.Delta
        self.SP.name = "S.P_hat"
        self.A = self.S.scaled(self.k)
        self.A.name = "A"
        self.B = gain(1.0 - self.k)
        self.B.name = "B"
        self.M = gain(1.0 - self.k) + self.SP.scaled(self.k)
        self.M.name = "M"

    # ---- identities, numerically on signals ----
    def bezout(self, omega) -> np.ndarray:
        """``A(N_hat(omega)) + B(D_hat(omega))`` applied operator by operator, shape (n, 2)."""
        return self.A.apply(self.N_hat.apply(omega)) + self.B.apply(self.D_hat.apply(omega))

    def unimodular(self) -> bool:
        """True if M and M^-1 are stable (all poles and zeros of M strictly inside |z| = 1)."""
        return bool(self.spectral_radius() < 1.0)

    def spectral_radius(self) -> float:
        """Largest |root| over poles of M and of M^-1."""
        r = [np.abs(p).max(initial=0.0) for p in self.M.poles() + self.M.inverse().poles()]
        return float(max(r))

    @staticmethod
    def critical_k(nominal: NominalModel, dt: float, fc_diff=FC_DIFF, order: int = 2,
                   tol: float = 1e-6) -> float:
        """Largest k in [0, 1) with M unimodular (bisection on the root radius); a pure
        function of its arguments' values, so remembered per process (a bisection builds
        about twenty factorisations)."""
        return _critical_k(tuple(float(x) for x in nominal.m_hat),
                           tuple(float(x) for x in nominal.B), float(dt),
                           None if fc_diff is None else float(fc_diff), int(order), float(tol))


@functools.lru_cache(maxsize=64)
def _critical_k(m_hat: tuple, B: tuple, dt: float, fc_diff, order: int, tol: float) -> float:
    nominal = NominalModel(m_hat=np.array(m_hat), B=np.array(B))

    def ok(k):
        return CoprimeFactorisation(nominal, dt, k, fc_diff, order).unimodular()
    lo, hi = 0.0, 1.0 - 1e-9
    if ok(hi):
        return hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


# --------------------------------------------------------------------------- the loop
class OperatorCompensator:
    """The operator loop between the 2-DOF controller and the plant, stepped tick by tick.

    Takes the controller's torque command ``r = tau_C + tau_F`` [N m] and the measured angle
    ``q`` [rad]; returns the torque to apply ``u`` [N m] (see the module docstring for the
    structures and the block diagram).

    Parameters
    ----------
    params : Params
        Gives the nominal model (eq. 53, 57) and the sample time.
    k : float
        Design parameter in [0, 1) (eq. 58, 59). Used by ``"coprime"`` and ``"both"``.
    structure : {"coprime", "observer", "both"}
        Figure 9b loop, eq. 54 inner loop, or both (Figure 5).
    fc_diff : float or None
        Cut-off of the differentiation filter F [Hz]; assumed, default :data:`FC_DIFF`.
    order : int
        Order of F.
    nominal : NominalModel, optional
        Model used by the operators (default ``nominal_model(params)``; pass
        ``nominal_model(params).scaled(0.7)`` for a mismatch study).
    u_limit : array_like (2,), optional
        Applied torque is clipped to +-u_limit [N m]; the internal model sees the clipped value.
    """

    def __init__(self, params: Params, k: float = 0.5, *, structure: str = "coprime",
                 fc_diff: float | None = FC_DIFF, order: int = 2,
                 nominal: NominalModel | None = None, u_limit=None):
        expect(structure in STRUCTURES, "structure", " or ".join(STRUCTURES), structure,
               ParameterError)
        self.params = params
        self.structure = structure
        self.nominal = nominal_model(params) if nominal is None else nominal
        self.ops = CoprimeFactorisation(self.nominal, params.sample_time, float(k), fc_diff, order)
        self.k = float(k)
        self.u_limit = None if u_limit is None else np.asarray(u_limit, float)
        self.reset(np.zeros(2))

    def reset(self, q0) -> None:
        """Rest at posture ``q0`` [rad]: all operator states zero, y measured from q0."""
        self._q0 = np.array(q0, dtype=float)
        self._S = LTIOperator(self.ops.S.b, self.ops.S.a, "S")
        self._SP = LTIOperator(self.ops.SP.b, self.ops.SP.a, "S.P_hat")
        self.last = {}

    def step(self, r, q) -> np.ndarray:
        """One tick: torque command ``r`` [N m] (2,), measured angle ``q`` [rad] (2,) -> u [N m]."""
        r = np.asarray(r, float)
        s_y = self._S.step(np.asarray(q, float) - self._q0)      # S(y)_k
        if self.structure in ("coprime", "both"):
            u_star = (r - self.k * s_y) / (1.0 - self.k)          # B^-1 (r - A(y))
        else:
            u_star = r
        if self.structure in ("observer", "both"):
            d_hat = s_y - self._SP.peek()                         # S(y) - S P_hat(u)
            u = u_star - d_hat                                    # eq. 54 with R = I
        else:
            d_hat = np.zeros(2)
            u = u_star
        if self.u_limit is not None:
            u = np.clip(u, -self.u_limit, self.u_limit)
        self._SP.step(u)
        self.last = {"S_y": s_y, "u_star": u_star, "d_hat": d_hat}
        return u

    def feedforward_share(self, d) -> np.ndarray:
        """The part of a plant-input disturbance ``d`` that this loop leaves to the feedforward.

        A torque ``d`` lost at the plant input (the dead zone, friction: ``w = u - d`` reaches
        the plant) is partly cancelled by the loop itself. With ``y = N_hat(w)``,
        ``S(y) = F Delta (w)`` and ``S P_hat(u) = F Delta (u)``:

        - ``"coprime"``: ``(1 - k) u + k F Delta (w) = r``, so ``w`` is unchanged by ``d`` when
          ``r`` holds ``(1 - k) d``;
        - ``"observer"``: ``d_hat = -F Delta (d)``, ``w = u* - (1 - F Delta)(d)``: it needs
          ``(1 - F Delta)(d)``, the part of ``d`` the filtered observer misses;
        - ``"both"``: ``(1 - k)(1 - F Delta)(d)``.

        In each case adding ``G(d)`` to the torque command makes the nominal loop's output
        exactly what it is without ``d`` (tested tick by tick); without the loop ``G(d) = d``.
        A correction learned on the bare plant (PD data) is such a ``d`` in volts, so the
        residual feedforward passes it through here (:mod:`viscoarm.learning.residual`).

        Parameters
        ----------
        d : array_like, shape (n, 2)
            Disturbance along a reference, from rest (tick 0) [any unit, e.g. V].

        Returns
        -------
        ndarray, shape (n, 2)
            ``G(d)`` in the unit of ``d`` (the LTI operators applied from zero state).
        """
        d = np.asarray(d, float)
        if self.structure == "coprime":
            return (1.0 - self.k) * d
        high = d - self.ops.SP.apply(d)                      # (1 - F Delta)(d)
        return high if self.structure == "observer" else (1.0 - self.k) * high

    def static_feedforward_share(self) -> float | None:
        """``G`` as a number when it is a static gain (``"coprime"``: 1 - k), else None."""
        return 1.0 - self.k if self.structure == "coprime" else None

    def feedforward_share_text(self) -> str:
        """``G`` in words (for descriptions)."""
        return {"coprime": f"1 - k = {1.0 - self.k:g} (coprime)",
                "observer": "1 - F Delta (observer: high-pass)",
                "both": f"(1 - k)(1 - F Delta) = {1.0 - self.k:g} (1 - F Delta) (both)"
                }[self.structure]

    def describe(self) -> dict:
        """JSON-serialisable description."""
        return {"structure": self.structure, "k": self.k, "fc_diff": self.ops.fc_diff,
                "order": self.ops.order, "m_hat": self.nominal.m_hat.tolist(),
                "B": self.nominal.B.tolist(),
                "k_crit": CoprimeFactorisation.critical_k(self.nominal, self.ops.dt,
                                                          self.ops.fc_diff, self.ops.order)}
