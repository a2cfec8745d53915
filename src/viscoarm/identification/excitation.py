"""Excitation design: joint-space multisines that make every identifiable parameter visible.

Each joint follows ``q_j(t) = q_center_j + w(t) sum_l A_jl sin(2 pi f_jl t + phi_jl)`` (a
Fourier-series excitation, Swevers et al. 1997) with

- frequencies spread from 0.1 to 2 Hz, different on the two joints (so the joint accelerations
  are not proportional) and different between the fit and the validation excitation (so the
  validation is on motion the fit never saw); the slow components sweep the elbow over a wide
  range of ``cos(theta2)``, on which the mass matrix depends;
- amplitudes ``A_jl`` proportional to ``f_jl ** -e_j`` (:data:`AMPLITUDE_EXPONENT`), phases
  drawn from the seed;
- a raised-cosine envelope ``w(t)`` (ramps of :data:`RAMP` s), so that the motion starts and ends
  at rest at ``q_center`` after a rest of :data:`REST` s at zero command (the encoder-noise
  estimate of :mod:`.noise` uses it);
- of :data:`CANDIDATES` phase draws, the one that keeps both joints moving fastest longest;
- one scale per joint chosen so that the angles stay inside the joint limits minus
  :data:`MARGIN`, the speeds below :data:`SPEED_FRACTION` of the speed limits, and the voltage
  the preset's model predicts (inertia, friction, dead zone) below :data:`VOLTAGE_FRACTION` of
  the voltage budget (the controller's clip, itself below the DA range and the amplifiers'
  current limits), leaving room for a model that is off.

The closed-loop tracking of this reference (a PD controller plus the preset's feedforward, and a
small pseudo-random dither) is in :mod:`viscoarm.studies.identification`; the arrays here are
pure numpy so the design can be checked alone.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..params import Params
from .regressor import VoltageModel, regressors

#: Frequencies of the fit excitation per joint [Hz] (assumed; see module docstring).
FIT_FREQUENCIES = ((0.10, 0.23, 0.41, 0.67, 1.03, 1.57), (0.13, 0.29, 0.47, 0.79, 1.21, 1.83))
#: Frequencies of the validation excitation per joint [Hz] (other than the fit's).
VALIDATION_FREQUENCIES = ((0.12, 0.31, 0.53, 0.89, 1.37), (0.17, 0.37, 0.61, 0.97, 1.49))
#: Centre posture of the excitation [rad] (assumed: the middle of the paper arm's workspace,
#: elbow bent, clear of the straight-arm singularity).
CENTER = (0.4, 1.3)
#: Largest excursion from the centre per joint [rad] (assumed: the elbow sweeps 0.4-2.2 rad).
RANGE = (0.7, 0.9)
#: Distance kept from the joint limits [rad] (assumed).
MARGIN = 0.15
#: Share of the speed limits the design may use [-] (assumed).
SPEED_FRACTION = 0.5
#: Share of the voltage budget the preset's model may predict [-] (assumed: a gain 25 % low
#: still fits in the budget).
VOLTAGE_FRACTION = 0.7
#: Component amplitudes go as ``f ** -AMPLITUDE_EXPONENT`` per joint [-] (assumed: joint 1,
#: limited by its range, gets the same speed from every component (1); joint 2, limited by
#: its voltage budget (the elbow's friction and small gain), gets more of its speed and its
#: range from the slow components (1.5), which a faster mix would spend on acceleration).
AMPLITUDE_EXPONENT = (1.0, 1.5)
#: Rest at zero command before the motion [s] (encoder-noise estimate).
REST = 1.0
#: Ramp of the envelope at each end [s].
RAMP = 2.0
#: Phase draws tried per design [-]; the one whose slower-moving joint spends the most time
#: faster than :data:`FAST` is kept (assumed: a bad draw's voltage peak can shrink the elbow's
#: motion threefold; 16 draws cost a quarter of a second).
CANDIDATES = 16
#: Speed that counts as "moving" for the choice of the draw [rad/s] (twice the speed below
#: which the fit leaves a sample out, :data:`~.estimate.MIN_FIT_SPEED`).
FAST = 0.4
#: Duration of the fit and of the validation excitation [s] (assumed: the fit's slowest
#: component passes 2.4 periods; validation 1.5).
FIT_DURATION = 24.0
VALIDATION_DURATION = 12.0


@dataclass(frozen=True)
class Excitation:
    """A designed excitation on the controller grid.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time [s], ``t[k] = k dt``.
    q, qd, qdd : ndarray, shape (n, 2)
        Reference angles [rad], velocities [rad/s], accelerations [rad/s^2].
    rest : ndarray of bool, shape (n,)
        Ticks of the initial rest (zero command).
    amplitudes : ndarray, shape (2, L)
        Component amplitudes [rad] after scaling.
    frequencies : tuple
        Component frequencies per joint [Hz].
    phases : ndarray, shape (2, L)
        Component phases [rad].
    predicted_volts : ndarray, shape (n, 2)
        The voltage the design model predicts for the reference [V].
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    rest: np.ndarray
    amplitudes: np.ndarray
    frequencies: tuple
    phases: np.ndarray
    predicted_volts: np.ndarray

    def describe(self) -> dict:
        """JSON-serialisable summary (logged with the run)."""
        dt = float(self.t[1] - self.t[0])
        return {"duration_s": float(self.t[-1]), "rest_s": float(self.rest.sum() * dt),
                "frequencies_hz": [list(f) for f in self.frequencies],
                "amplitudes_rad": self.amplitudes.tolist(), "phases_rad": self.phases.tolist(),
                "center_rad": self.q[0].tolist(),
                "q_range_rad": [self.q.min(0).tolist(), self.q.max(0).tolist()],
                "max_speed_rad_s": np.abs(self.qd).max(0).tolist(),
                "max_predicted_volts": np.abs(self.predicted_volts).max(0).tolist()}


def envelope(t, start: float, stop: float, ramp: float):
    """Raised-cosine envelope: 0 before ``start``, 1 between the ramps, 0 after ``stop``.

    Returns
    -------
    w, wd, wdd : ndarray
        The envelope and its first and second time derivatives [-, 1/s, 1/s^2].
    """
    t = np.asarray(t, float)
    w, wd, wdd = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
    up = (t >= start) & (t < start + ramp)
    down = (t > stop - ramp) & (t <= stop)
    mid = (t >= start + ramp) & (t <= stop - ramp)
    a = np.pi / ramp
    x = t[up] - start
    w[up], wd[up] = 0.5 - 0.5 * np.cos(a * x), 0.5 * a * np.sin(a * x)
    wdd[up] = 0.5 * a**2 * np.cos(a * x)
    x = stop - t[down]
    w[down], wd[down] = 0.5 - 0.5 * np.cos(a * x), -0.5 * a * np.sin(a * x)
    wdd[down] = 0.5 * a**2 * np.cos(a * x)
    w[mid] = 1.0
    return w, wd, wdd


def multisine(t, freqs, amps, phases):
    """``sum_l A_l sin(2 pi f_l t + phi_l)`` and its first two derivatives, each (n,)."""
    t = np.asarray(t, float)[:, None]
    om = 2 * np.pi * np.asarray(freqs, float)[None, :]
    A = np.asarray(amps, float)[None, :]
    ph = np.asarray(phases, float)[None, :]
    arg = om * t + ph
    return ((A * np.sin(arg)).sum(1), (A * om * np.cos(arg)).sum(1),
            (-A * om**2 * np.sin(arg)).sum(1))


def predicted_volts(q, qd, qdd, model: VoltageModel) -> np.ndarray:
    """DA voltage [V] (n, 2) that ``model`` needs for the motion: the row equations of
    :mod:`.regressor` plus the dead-zone break on the side of the motion."""
    Y1, Y2 = regressors(q, qd, qdd, np.sign(qd))
    out = np.column_stack([Y1 @ model.theta1, Y2 @ model.theta2])
    right, left = model.deadzone_right, model.deadzone_left
    return np.where(out > 0, out + right, np.where(out < 0, out + left, 0.0))


def _center_and_range(params: Params):
    lo = np.asarray(params.arm.q_min, float) + MARGIN
    hi = np.asarray(params.arm.q_max, float) - MARGIN
    rng = np.minimum(np.asarray(RANGE, float), (hi - lo) / 2)
    if np.any(rng <= 0.05):
        j = int(np.argmin(rng))
        raise ParameterError(f"arm.q_min/q_max of joint {j + 1}: expected a range wider than "
                             f"{2 * (MARGIN + 0.05):.2f} rad to excite the arm, got "
                             f"[{params.arm.q_min[j]}, {params.arm.q_max[j]}]")
    center = np.clip(np.asarray(CENTER, float), lo + rng, hi - rng)
    return center, rng


def _scaled(t, w, wd, wdd, freqs, amps, phases, center, span, qdmax, budget, model):
    """The design for one phase draw, scaled into the limits (module docstring):
    ``(q, qd, qdd, predicted volts, scale)``, or None if no scale fits the voltage budget."""
    n = t.size
    parts = [multisine(t, freqs[j], amps[j], phases[j]) for j in range(2)]
    scale = np.ones(2)
    for j in range(2):             # position and speed bounds, joint by joint
        s, sd, _ = parts[j]
        scale[j] = min(span[j] / np.abs(w * s).max(), qdmax[j] / np.abs(wd * s + w * sd).max())

    def build(sc):
        q, qd, qdd = (np.zeros((n, 2)) for _ in range(3))
        for j in range(2):
            s, sd, sdd = (sc[j] * a for a in parts[j])
            q[:, j] = center[j] + w * s
            qd[:, j] = wd * s + w * sd
            qdd[:, j] = wdd * s + 2 * wd * sd + w * sdd
        return q, qd, qdd

    for _ in range(60):            # voltage bound: shrink the joint that exceeds it
        q, qd, qdd = build(scale)
        v = predicted_volts(q, qd, qdd, model)
        ratio = np.abs(v).max(0) / (VOLTAGE_FRACTION * budget)
        if np.all(ratio <= 1.0):
            return q, qd, qdd, v, scale
        scale = scale * np.where(ratio > 1.0, 0.97 / ratio ** 0.5, 1.0)
    return None


def design_excitation(params: Params, *, seed: int = 0, validation: bool = False,
                      volt_budget=None, duration: float | None = None) -> Excitation:
    """The fit (or validation) excitation for an arm believed to be ``params``.

    Parameters
    ----------
    params : Params
        The preset the user believes in: joint and speed limits, sample time, and the model
        that predicts the voltage the motion needs.
    seed : int
        Seed of the phases (the validation excitation uses ``seed + 1``'s stream).
    validation : bool
        Design the validation excitation (other frequencies and phases).
    volt_budget : array_like (2,), optional
        Voltage budget per joint [V] (default: the DA range).
    duration : float, optional
        Length of the motion [s] (default :data:`FIT_DURATION` or :data:`VALIDATION_DURATION`).

    Returns
    -------
    Excitation
    """
    dt = params.sample_time
    duration = (VALIDATION_DURATION if validation else FIT_DURATION) if duration is None \
        else float(duration)
    if not (np.isfinite(duration) and duration >= 2 * RAMP + 1.0):
        raise ParameterError(f"excitation duration: expected at least {2 * RAMP + 1.0:g} s, got "
                             f"{duration!r}")
    budget = np.broadcast_to(np.asarray(params.equipment.da_range if volt_budget is None
                                        else volt_budget, float), (2,))
    freqs = VALIDATION_FREQUENCIES if validation else FIT_FREQUENCIES
    rng = np.random.default_rng([seed, 1 if validation else 0])
    center, span = _center_and_range(params)
    n = int(round((REST + duration) / dt)) + 1
    t = np.arange(n) * dt
    w, wd, wdd = envelope(t, REST, REST + duration, RAMP)
    model = VoltageModel.from_params(params)
    qdmax = SPEED_FRACTION * np.asarray(params.arm.qd_max, float)
    amps = np.array([np.asarray(f, float) ** -e for f, e in zip(freqs, AMPLITUDE_EXPONENT)])
    moving = (t > REST + RAMP) & (t < REST + duration - RAMP)
    best = None
    for _ in range(CANDIDATES):    # phase draws: keep the one that moves both joints most
        phases = np.array([rng.uniform(0, 2 * np.pi, len(f)) for f in freqs])
        design = _scaled(t, w, wd, wdd, freqs, amps, phases, center, span, qdmax, budget, model)
        if design is None:
            continue
        q, qd, qdd, v, scale = design
        score = float(np.min(np.mean(np.abs(qd[moving]) > FAST, axis=0)))
        if best is None or score > best[0]:
            best = (score, phases, design)
    if best is None:
        raise ParameterError(f"excitation: expected a motion within the voltage budget "
                             f"{budget.tolist()} V, got none after scaling")
    _, phases, (q, qd, qdd, v, scale) = best
    return Excitation(t=t, q=q, qd=qd, qdd=qdd, rest=t < REST - 1e-9,
                      amplitudes=amps * scale[:, None], frequencies=freqs, phases=phases,
                      predicted_volts=v)
