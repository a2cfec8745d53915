"""Kalman filters for a random-walk parameter model, conventional and UD-factorised.

State model ``x_{k+1} = Phi x_k + G w_k`` (a random walk: ``Phi = G = I``,
``w_k ~ N(0, diag(q))``), scalar or vector measurements ``y = H x + v``, ``v ~ N(0, r)``.

* Conventional filter (Kalman 1960): ``K = P H^T (H P H^T + r)^-1``, ``x += K (y - H x)``,
  ``P = P - K H P`` (the short form, as usually programmed), ``P = Phi P Phi^T + G Q G^T``.
* UD filter (Bierman 1977; Thornton 1976; Grewal & Andrews, *Kalman Filtering*, ch. 6):
  ``P = U diag(d) U^T`` with ``U`` unit upper triangular. Measurements are processed one scalar
  at a time by Bierman's update, the time update is Thornton's, done here by modified weighted
  Gram-Schmidt orthogonalisation of ``[Phi U, G]`` with weights ``[d, q]``. Positive ``d`` (and
  so a symmetric positive definite P) is kept by construction, in any floating precision; the
  paper cites this for the Kalman estimate of human arm viscoelasticity (paper section 1).

Pure functions (:func:`ud_factorize`, :func:`bierman_update`, :func:`thornton_update`,
:func:`kalman_update`, :func:`kalman_predict`) sit beside two small classes that hold the state
(:class:`KalmanFilter`, :class:`UDKalmanFilter`). Arrays keep the dtype they are given (float64
or float32).
"""
from __future__ import annotations

import numpy as np


# ----------------------------------------------------------------------------- UD factors
def ud_factorize(P) -> tuple[np.ndarray, np.ndarray]:
    """Factor a symmetric positive definite ``P = U diag(d) U^T``, U unit upper triangular.

    Parameters
    ----------
    P : array_like, shape (n, n)

    Returns
    -------
    U : ndarray, shape (n, n)
    d : ndarray, shape (n,)
    """
    P = np.asarray(P)
    flip = P[::-1, ::-1]
    L = np.linalg.cholesky(flip)             # flip = L L^T  ->  P = (J L J)(J L J)^T
    Uc = L[::-1, ::-1]                        # upper triangular, P = Uc Uc^T
    diag = np.diag(Uc).copy()
    return Uc / diag, diag**2


def ud_to_cov(U, d) -> np.ndarray:
    """``U diag(d) U^T``, shape (n, n)."""
    U = np.asarray(U)
    return (U * d) @ U.T


def bierman_update(x, U, d, h, y, r):
    """Bierman's scalar measurement update of a UD-factorised covariance.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Prior state.
    U : ndarray, shape (n, n)
        Prior unit upper triangular factor.
    d : ndarray, shape (n,)
        Prior diagonal factor (> 0).
    h : ndarray, shape (n,)
        Measurement row, ``y = h x + v``.
    y : float
        Measurement.
    r : float
        Measurement noise variance (> 0).

    Returns
    -------
    x, U, d : ndarray
        Posterior (new arrays; inputs are not modified).
    innovation_var : float
        ``h P h^T + r`` of the prior.
    """
    dt = np.result_type(x, U, d)
    x = np.array(x, dtype=dt)
    U = np.array(U, dtype=dt)
    d = np.array(d, dtype=dt)
    h = np.asarray(h, dtype=dt)
    f = U.T @ h
    v = d * f
    n = len(x)
    k = np.zeros(n, dtype=dt)
    alpha = dt.type(r)
    for j in range(n):
        a_prev = alpha
        alpha = a_prev + f[j] * v[j]
        d[j] = d[j] * (a_prev / alpha)
        if j:
            lam = -f[j] / a_prev
            col = U[:j, j].copy()
            U[:j, j] = col + lam * k[:j]
            k[:j] = k[:j] + v[j] * col
        k[j] = v[j]
    innov = dt.type(y) - h @ x
    x = x + k * (innov / alpha)
    return x, U, d, alpha


def thornton_update(x, U, d, q, Phi=None, G=None):
    """Thornton's time update ``x = Phi x``, ``P = Phi P Phi^T + G diag(q) G^T`` in UD form.

    Implemented by modified weighted Gram-Schmidt on the rows of ``W = [Phi U, G]`` with weights
    ``[d, q]`` (Grewal & Andrews, Kalman Filtering, "Thornton's UD time update").

    Parameters
    ----------
    x : ndarray, shape (n,)
    U : ndarray, shape (n, n)
    d : ndarray, shape (n,)
    q : array_like, shape (m,) or float
        Process noise variances (diagonal of Q in the coordinates of G); a float means
        ``q * ones(n)``.
    Phi : ndarray, shape (n, n), optional
        State transition (identity if None: the random walk).
    G : ndarray, shape (n, m), optional
        Noise input matrix (identity if None).

    Returns
    -------
    x, U, d : ndarray
        Predicted state and factors (new arrays).
    """
    dt = np.result_type(x, U, d)
    n = len(x)
    x = np.array(x, dtype=dt)
    q = np.broadcast_to(np.asarray(q, dtype=dt), (n,) if G is None else (G.shape[1],))
    G = np.eye(n, dtype=dt) if G is None else np.asarray(G, dtype=dt)
    if Phi is not None:
        Phi = np.asarray(Phi, dtype=dt)
        x = Phi @ x
        PU = Phi @ U
    else:
        PU = np.array(U, dtype=dt)
    W = np.hstack([PU, G])
    w = np.concatenate([np.asarray(d, dtype=dt), q])
    Un = np.eye(n, dtype=dt)
    dn = np.zeros(n, dtype=dt)
    for j in range(n - 1, -1, -1):
        c = W[j] * w
        dn[j] = W[j] @ c
        if j:
            col = (W[:j] @ c) / dn[j]
            Un[:j, j] = col
            W[:j] -= np.outer(col, W[j])
    return x, Un, dn


# ----------------------------------------------------------------------------- conventional
def kalman_update(x, P, H, y, Rm):
    """Conventional measurement update (short form ``P = P - K H P``).

    Parameters
    ----------
    x : ndarray, shape (n,)
    P : ndarray, shape (n, n)
    H : ndarray, shape (m, n)
    y : ndarray, shape (m,)
    Rm : ndarray, shape (m, m)
        Measurement noise covariance.

    Returns
    -------
    x, P : ndarray
    """
    dt = np.result_type(x, P)
    H = np.asarray(H, dtype=dt)
    PHt = P @ H.T
    S = H @ PHt + np.asarray(Rm, dtype=dt)
    K = np.linalg.solve(S.T, PHt.T).T          # P H^T S^-1
    x = x + K @ (np.asarray(y, dtype=dt) - H @ x)
    P = P - K @ (H @ P)
    return x, P


def kalman_predict(x, P, Q, Phi=None):
    """Conventional time update ``x = Phi x``, ``P = Phi P Phi^T + Q`` (Phi = I if None)."""
    if Phi is None:
        return x, P + Q
    return Phi @ x, Phi @ P @ Phi.T + Q


class KalmanFilter:
    """Conventional Kalman filter for a random-walk state.

    Parameters
    ----------
    x0 : array_like, shape (n,)
        Initial state.
    P0 : array_like, shape (n, n)
        Initial covariance.
    q : float or array_like, shape (n,)
        Random-walk variance per step (diagonal of Q).
    dtype : numpy dtype
        Arithmetic precision (float64; float32 to show digit loss).
    """

    def __init__(self, x0, P0, q, dtype=np.float64):
        self.dtype = np.dtype(dtype)
        self.x = np.array(x0, dtype=self.dtype)
        self.P = np.array(P0, dtype=self.dtype)
        self.Q = np.diag(np.broadcast_to(np.asarray(q, dtype=self.dtype), self.x.shape))

    def predict(self) -> None:
        """Random-walk time update."""
        self.x, self.P = kalman_predict(self.x, self.P, self.Q)

    def update(self, H, y, r) -> None:
        """Measurement update with ``H (m, n)``, ``y (m,)``, noise variances ``r (m,)``."""
        H = np.atleast_2d(H)
        self.x, self.P = kalman_update(self.x, self.P, H, np.atleast_1d(y),
                                       np.diag(np.atleast_1d(np.asarray(r, dtype=self.dtype))))

    @property
    def cov(self) -> np.ndarray:
        """Covariance P, shape (n, n)."""
        return self.P


class UDKalmanFilter:
    """UD-factorised Kalman filter for a random-walk state (Bierman / Thornton).

    Parameters
    ----------
    x0 : array_like, shape (n,)
    P0 : array_like, shape (n, n)
        Initial covariance (factored with :func:`ud_factorize`).
    q : float or array_like, shape (n,)
        Random-walk variance per step.
    dtype : numpy dtype
    """

    def __init__(self, x0, P0, q, dtype=np.float64):
        self.dtype = np.dtype(dtype)
        self.x = np.array(x0, dtype=self.dtype)
        U, d = ud_factorize(np.asarray(P0, dtype=np.float64))
        self.U = U.astype(self.dtype)
        self.d = d.astype(self.dtype)
        self.q = np.broadcast_to(np.asarray(q, dtype=self.dtype), self.x.shape).copy()

    def predict(self) -> None:
        """Thornton time update of the random walk."""
        self.x, self.U, self.d = thornton_update(self.x, self.U, self.d, self.q)

    def update(self, H, y, r) -> None:
        """Measurement update, one Bierman step per row of ``H (m, n)`` (r: variances (m,))."""
        H = np.atleast_2d(np.asarray(H, dtype=self.dtype))
        y = np.atleast_1d(y)
        r = np.broadcast_to(np.atleast_1d(r), y.shape)
        for i in range(len(y)):
            self.x, self.U, self.d, _ = bierman_update(self.x, self.U, self.d, H[i], y[i], r[i])

    @property
    def cov(self) -> np.ndarray:
        """Covariance ``U diag(d) U^T``, shape (n, n)."""
        return ud_to_cov(self.U, self.d)
