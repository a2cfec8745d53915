"""The whole identification from logged records: :func:`identify_records`.

1. The logs must match the preset where nothing can be estimated: counts per revolution and
   the controller's sample time (else a one-line error before anything else).
2. :mod:`.signals` conditions the fit records; :mod:`.estimate` fits the rigid voltage-level
   model (inertia, friction, dead zone).
3. Link 2's mode: :func:`~.estimate.screen_modes` asks whether a bending link would explain the
   data better (clamped first modes from :data:`SCREEN_FREQUENCIES`); if it lowers the cost by
   more than :data:`MODE_GAIN`, the fit is repeated with ``EI2`` and ``C1`` free, in two
   stages: first with the deflections the measured motion drives (:mod:`.flexible`; cheap,
   but the encoder noise near the clamped mode, where the elbow barely moves under torque,
   is amplified by the mode's resonance and biases the estimate), then, from there, with the
   deflections of free runs of the current estimate driven by the logged commands
   (:func:`~.validation.simulated_deflections`, no measurement noise in them). The mode is
   reported as identified only if it lowers the equation errors by :data:`MODE_GAIN` and its
   stiffness is known to :data:`MODE_MAX_SE` (relative). Otherwise the preset keeps its
   ``EI2`` and ``C1`` and the result says plainly why.
4. :mod:`.noise` estimates the encoder noise; :mod:`.mapping` turns the estimate into the
   preset's fields, with standard errors by the delta method through that mapping.
5. :mod:`.validation` free-runs the identified preset on the validation records.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from ..dynamics.flexible import FlexibleModel
from ..dynamics.modes import modal_data
from ..equipment.chain import da_convert
from ..errors import InputFileError
from ..params import Params
from .excitation import CENTER
from .estimate import Fit, Modes, check_data, fit_voltage_model, screen_modes
from .mapping import arm_from_model, params_from_model
from .noise import NoiseEstimate, estimate_encoder_noise
from .regressor import VoltageModel, chain_gains
from .signals import Record, condition
from .flexible import flexible_torque
from .validation import Validation, simulated_deflections, validate

#: Clamped first-mode frequencies tried by the screening [Hz] (assumed: from slow to well
#: above the 4 Hz identification band, 50 % apart; a link stiffer than the last is rigid for
#: these data).
SCREEN_FREQUENCIES = (1.0, 1.5, 2.2, 3.3, 5.0, 7.5, 11.0, 16.0)
#: Damping ratio of the screened modes [-] (assumed: wide enough that a mode between two grid
#: frequencies still shows; the fit then finds the damping).
SCREEN_ZETA = 0.2
#: Smallest relative drop of the fit's cost that counts as "the data see the link bend" [-]
#: (assumed: a rigid arm's cost changes by well under 1 % with any of the screened modes).
MODE_GAIN = 0.1
#: Largest standard error of log(EI2) for an identified mode [-] (assumed: 10 % on EI2, 5 %
#: on the frequency).
MODE_MAX_SE = 0.1
#: Relative step of the finite differences of the delta method [-].
_DELTA_STEP = 1e-6


@dataclass
class ModeResult:
    """What the data say about link 2's first mode.

    Attributes
    ----------
    identified : bool
    statement : str
        One plain sentence: what was found, or why not.
    EI2, C1 : float
        Identified flexural rigidity [N m^2] and attenuation [s] (NaN if not identified).
    se_log_EI2, se_log_C1 : float
        Standard errors of their logarithms [-].
    clamped_hz, free_hz : float
        The link's first clamped mode and the arm's free-joint mode (what the hub encoder
        sees under torque drive) at the centre posture [Hz].
    zeta_clamped : float
        Damping ratio of the clamped mode [-].
    cost_ratio : float
        Mean over the joints of the squared equation-error scale with the mode over the rigid
        fit's [-] (the screening's ratios are of the weighted costs).
    screen : list
        The screening's (frequency [Hz], EI2, cost ratio) triples.
    """

    identified: bool
    statement: str
    EI2: float = float("nan")
    C1: float = float("nan")
    se_log_EI2: float = float("nan")
    se_log_C1: float = float("nan")
    clamped_hz: float = float("nan")
    free_hz: float = float("nan")
    zeta_clamped: float = float("nan")
    cost_ratio: float = float("nan")
    screen: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """JSON-serialisable."""
        return {k: (v if not isinstance(v, float) or np.isfinite(v) else None)
                for k, v in self.__dict__.items()}


@dataclass
class Identification:
    """The result of :func:`identify_records`.

    Attributes
    ----------
    params : Params
        The identified parameter set (the base preset with the identified fields).
    base : Params
        The preset the identification started from (scale, geometry, everything not identified).
    fit : Fit
        The voltage-level estimate and its covariance.
    mode : ModeResult
    noise : NoiseEstimate
    validation : Validation
    fields : dict
        ``"section.field" -> (value, std_error)`` of every identified preset field (tuples per
        joint for per-joint fields).
    n_fit, n_validation : int
        Ticks in the fit and validation records.
    sources : list of str
        Where the records came from.
    """

    params: Params
    base: Params
    fit: Fit
    mode: ModeResult
    noise: NoiseEstimate
    validation: Validation
    fields: dict
    n_fit: int
    n_validation: int
    sources: list

    def voltage_level(self) -> dict:
        """The identifiable quantities with standard errors (JSON-serialisable)."""
        se = self.fit.std_errors
        return {name: {"value": float(self.fit.x[i]), "std_error": float(se[i])}
                for i, name in enumerate(self.fit.names)}

    def to_dict(self) -> dict:
        """JSON-serialisable summary."""
        return {"fields": {k: {"value": list(v) if isinstance(v, tuple) else v,
                               "std_error": list(s) if isinstance(s, tuple) else s}
                           for k, (v, s) in self.fields.items()},
                "voltage_level": self.voltage_level(),
                "sigma_v": self.fit.sigma.tolist(), "condition": self.fit.condition.tolist(),
                "mode": self.mode.to_dict(),
                "noise": {"std_counts": self.noise.std.tolist(),
                          "std_error_counts": [None if not np.isfinite(x) else float(x)
                                               for x in self.noise.std_error],
                          "method": self.noise.method, "notes": list(self.noise.notes)},
                "validation": self.validation.to_dict(), "n_fit_ticks": self.n_fit,
                "n_validation_ticks": self.n_validation, "sources": list(self.sources)}


def check_records(records: list[Record], base: Params, what: str) -> None:
    """Counts per revolution and tick of every record must be the preset's."""
    cpr = tuple(int(c) for c in base.equipment.encoder_counts)
    for r in records:
        got = tuple(int(c) for c in r.counts_per_rev)
        if got != cpr:
            raise InputFileError(f"{r.source}: counts per revolution: expected the preset's "
                                 f"{cpr} (equipment.encoder_counts), got {got}")
        if r.n < 3 or not abs(r.dt - base.sample_time) <= 1e-6 * base.sample_time:
            raise InputFileError(f"{r.source}: tick: expected the preset's sample time "
                                 f"{base.sample_time:g} s, got "
                                 f"{f'{r.dt:.6g} s' if r.n > 1 else 'one tick'}")
    if not records:
        raise InputFileError(f"{what}: expected at least one log, got none")


def _arm_for(base: Params):
    def arm_for(p, EI2, C1):
        arm, _ = arm_from_model(base, VoltageModel(p=np.asarray(p, float), breaks=np.zeros(4)),
                                EI2=EI2, C1=C1, n_modes=1)
        return arm
    return arm_for


def _simulated_correction(params: Params, raw: list[Record], prob) -> np.ndarray:
    """The modal correction [N m / g1] on the used samples with the deflections of free runs
    of ``params`` driven by the logged commands (:func:`~.validation.simulated_deflections`),
    filtered and differentiated like the angles."""
    g1 = float(chain_gains(params)[0])
    parts = []
    for rec, c, idx in zip(raw, prob.records, prob.idx):
        d = c.filt(simulated_deflections(params, rec, c))
        dt = c.dt
        delta = d[1:-1]
        deltad = (d[2:] - d[:-2]) / (2 * dt)
        deltadd = (d[2:] - 2 * d[1:-1] + d[:-2]) / dt**2
        z = np.zeros_like(delta)
        tau = (flexible_torque(params.arm, c.q, c.qd, c.qdd, delta, deltad, deltadd)
               - flexible_torque(params.arm, c.q, c.qd, c.qdd, z, z, z))
        parts.append(tau[idx] / g1)
    return np.vstack(parts)


def _mode(records, fit: Fit, base: Params, raw: list[Record]) -> tuple[Fit, ModeResult]:
    """Screen for a bending link, fit its mode (two stages, module docstring), decide."""
    g1 = float(chain_gains(base)[0])
    modes = Modes(arm_for=_arm_for(base), g1=g1, EI2=1.0, C1=1e-3)
    nyq = 0.5 / base.sample_time
    screen = screen_modes(records, fit, modes, SCREEN_FREQUENCIES, zeta=SCREEN_ZETA)
    best = min(screen, key=lambda s: s[2])
    top = screen[-1]              # the stiffest link screened
    f_free_top = FlexibleModel(modes.arm_for(fit.model.p, top[1], 1e-3)).highest_frequency(
        CENTER[1]) / (2 * np.pi)
    rigid_says = (f"no flexible mode seen: a bending link 2 with a clamped first mode between "
                  f"{SCREEN_FREQUENCIES[0]:g} and {top[0]:g} Hz would not explain the data "
                  f"better (best cost ratio {best[2]:.3f}), so the preset keeps EI2 = "
                  f"{base.arm.EI2:g} N m^2 and C1 = {base.arm.C1:g} s. A stiffer link does not "
                  f"change the motion inside this identification's band, and its free-joint mode "
                  f"(what the elbow encoder would show under torque drive) is above "
                  f"{f_free_top:.0f} Hz" + (f", beyond the Nyquist frequency ({nyq:g} Hz at "
                                            f"{base.sample_time:g} s): not observable from the "
                                            f"encoders at all" if f_free_top >= nyq else
                                            f" (the Nyquist frequency is {nyq:g} Hz)"))
    if best[2] > 1.0 - MODE_GAIN:
        return fit, ModeResult(identified=False, statement=rigid_says, screen=screen)
    w0 = 2 * np.pi * best[0]
    modes = Modes(arm_for=modes.arm_for, g1=g1, EI2=best[1], C1=2 * SCREEN_ZETA / w0)
    # stage 1: deflections driven by the measured motion (cheap, biased by encoder noise near
    # the clamped mode); stage 2 from there: deflections of free runs driven by the commands
    flex = fit_voltage_model(records, VoltageModel.from_params(base), modes=modes)

    def provider(x, EI2, C1):
        p = params_from_model(base, VoltageModel(p=x[:8], breaks=x[8:12]), EI2=EI2, C1=C1,
                              n_modes=1)
        return _simulated_correction(p, raw, records)

    modes2 = Modes(arm_for=modes.arm_for, g1=g1, EI2=flex.modal["EI2"], C1=flex.modal["C1"],
                   provider=provider)
    flex = fit_voltage_model(records, VoltageModel.from_params(base), modes=modes2,
                             start=flex.x[:12])
    ratio = float(np.mean((flex.sigma / fit.sigma) ** 2))
    EI2, C1 = flex.modal["EI2"], flex.modal["C1"]
    se_ei, se_c1 = flex.std_error("log_EI2"), flex.std_error("log_C1")
    arm = modes.arm_for(flex.model.p, EI2, C1)
    md = modal_data(arm)
    wc = float(md.clamped_frequencies()[0])
    wf = FlexibleModel(arm).highest_frequency(CENTER[1])   # at the excitation's centre
    res = dict(EI2=EI2, C1=C1, se_log_EI2=se_ei, se_log_C1=se_c1, clamped_hz=wc / (2 * np.pi),
               free_hz=wf / (2 * np.pi), zeta_clamped=C1 * wc / 2, cost_ratio=ratio,
               screen=screen)
    if ratio > 1.0 - MODE_GAIN or not (se_ei < MODE_MAX_SE):
        why = (f"the fitted mode (clamped {wc / (2 * np.pi):.3g} Hz) lowers the equation errors "
               f"only to {ratio:.3f} of the rigid fit's" if ratio > 1.0 - MODE_GAIN else
               f"its stiffness is not resolved (standard error of log EI2 {se_ei:.2g})")
        return fit, ModeResult(identified=False, statement=(
            f"link 2 may bend inside the band but {why}; the preset keeps EI2 = "
            f"{base.arm.EI2:g} N m^2 and C1 = {base.arm.C1:g} s"), **res)
    free_txt = (f"free-joint mode {wf / (2 * np.pi):.3g} Hz (below the Nyquist frequency "
                f"{nyq:g} Hz)" if wf / (2 * np.pi) < nyq else
                f"free-joint mode {wf / (2 * np.pi):.3g} Hz (above the Nyquist frequency "
                f"{nyq:g} Hz: the model's, not seen in the data)")
    statement = (f"link 2 bends inside the band: clamped first mode {wc / (2 * np.pi):.3g} Hz "
                 f"(EI2 = {EI2:.4g} N m^2 +- {100 * se_ei:.1f} %), {free_txt}; damping ratio "
                 f"{C1 * wc / 2:.3g} (C1 = {C1:.3g} s +- {100 * se_c1:.0f} %, the fit's error "
                 f"only: the least certain number here, off by up to a factor 3 on test arms)")
    return flex, ModeResult(identified=True, statement=statement, **res)


def _field_values(base: Params, x: np.ndarray, noise, modal: bool) -> dict:
    model = VoltageModel(p=x[:8], breaks=x[8:12])
    kw = {}
    if modal:
        kw = dict(EI2=float(np.exp(x[12])), C1=float(np.exp(x[13])), n_modes=1)
    p = params_from_model(base, model, encoder_noise=noise, **kw)
    return p


#: The preset fields an identification sets (``n_modes`` only with an identified mode).
FIELDS = ("arm.m_e", "arm.rho2", "arm.tip_mass", "arm.J_m", "arm.B1", "arm.B2",
          "equipment.servo_gain", "equipment.coulomb", "equipment.deadzone_right",
          "equipment.deadzone_left")
MODE_FIELDS = ("arm.EI2", "arm.C1")


def _get(p: Params, name: str):
    sec, f = name.split(".")
    return getattr(getattr(p, sec), f)


def _field_errors(base: Params, fit: Fit, noise: NoiseEstimate, modal: bool) -> dict:
    """Values and delta-method standard errors of the preset fields."""
    names = FIELDS + (MODE_FIELDS if modal else ())
    x0 = fit.x
    p0 = _field_values(base, x0, noise.std, modal)
    vals = {n: np.atleast_1d(np.asarray(_get(p0, n), float)) for n in names}
    J = {n: np.zeros((v.size, x0.size)) for n, v in vals.items()}
    for i in range(x0.size):
        h = _DELTA_STEP * max(abs(x0[i]), 1e-3)
        xp, xm = x0.copy(), x0.copy()
        xp[i] += h
        xm[i] -= h
        pp = _field_values(base, xp, noise.std, modal)
        pm = _field_values(base, xm, noise.std, modal)
        for n in names:
            J[n][:, i] = (np.atleast_1d(np.asarray(_get(pp, n), float))
                          - np.atleast_1d(np.asarray(_get(pm, n), float))) / (2 * h)
    out = {}
    for n in names:
        se = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", J[n], fit.cov, J[n]), 0.0))
        v = vals[n]
        out[n] = ((tuple(v.tolist()), tuple(se.tolist())) if v.size > 1
                  else (float(v[0]), float(se[0])))
    out["equipment.encoder_noise"] = (tuple(float(s) for s in noise.std),
                                      tuple(float(s) for s in noise.std_error))
    return p0, out


def identify_records(fit_records: list[Record], validation_records: list[Record], base: Params,
                     *, name: str | None = None) -> Identification:
    """Identify the arm behind the logs (module docstring).

    Parameters
    ----------
    fit_records : list of Record
        Logs the estimate is fitted to.
    validation_records : list of Record
        Logs it is validated on (never fitted).
    base : Params
        The preset: the absolute scale (joint 1's chain gain), the geometry the inertias are
        written into, the DA board, and every field that is not identified.
    name : str, optional
        Name of the identified parameter set.

    Returns
    -------
    Identification

    Raises
    ------
    InputFileError
        Logs that do not match the preset (counts per revolution, tick), too short, or without
        excitation: one line naming what is wrong or missing.
    """
    check_records(fit_records, base, "fit logs")
    check_records(validation_records, base, "validation logs")
    # small matrices: one BLAS thread is faster, and far faster on a loaded machine
    with threadpool_limits(limits=1, user_api="blas"):
        return _identify(fit_records, validation_records, base, name)


def _identify(fit_records, validation_records, base, name) -> Identification:
    def da(v):
        return da_convert(v, base.equipment)
    cond = [condition(r, da) for r in fit_records]
    what = ", ".join(r.source for r in fit_records)
    prob = check_data(cond, what)            # a log too short or without excitation fails here
    rigid = fit_voltage_model(prob, VoltageModel.from_params(base), what=what)
    fit, mode = _mode(prob, rigid, base, fit_records)
    noise = estimate_encoder_noise(fit_records + validation_records)
    params, fields = _field_errors(base, fit, noise, mode.identified)
    params = params.replace(name=name or f"identified from {what}"[:200])
    validation = validate(params, validation_records)
    return Identification(params=params, base=base, fit=fit, mode=mode, noise=noise,
                          validation=validation, fields=fields,
                          n_fit=sum(r.n for r in fit_records),
                          n_validation=sum(r.n for r in validation_records),
                          sources=[r.source for r in fit_records + validation_records])
