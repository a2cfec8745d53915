"""Simulated experimental equipment: the paper's arm behind the :mod:`.protocol` I/O protocol.

Signal chain per sample (section 3.2.3): the command voltage is held (zero-order hold) from one
``write`` to the next; DA quantisation and saturation, buffer amplifier, motor-driver dead zone,
servo amplifier current limit and torque constant (:mod:`.chain`) give a constant motor torque over
the sample; the joints feel viscous and smooth Coulomb friction; the assumed-mode dynamics are
integrated by the integrator of ``equipment.integrator`` (or ``integrator=``); encoders return
quantised counts with optional Gaussian edge noise. Every random number comes from one
``numpy.random.Generator`` seeded at ``reset``.

- ``"exp4"`` (the shipped presets' default): the adaptive exponential integrator of
  :mod:`.expint`, which solves the linearised modal subsystem exactly (one call per
  ``wait_until``, error per step ``exp_tolerance``, steps up to ``exp_max_step``, the first of
  each span ``1 / omega_max``); on the rigid arm ``"exp4"`` is RK4.
- ``"rk4"`` (the reference): classical RK4 at an internal step ``h`` that satisfies
  ``h <= max_step`` and ``omega_max h <= mode_step_factor`` for the stiffest retained mode with
  free joints (with one mode at EI = 359 N m^2 that mode is at up to 3.4 kHz, not the clamped
  591.6 Hz: the elbow rotor is nearly free).
- ``"ros2"``: the L-stable Rosenbrock-W method ROS2 at ``max_step``, which steps over the stiff
  mode (:mod:`.ros2`; its accuracy: :mod:`viscoarm.loop.fused`).

``backend="compiled"`` (default) integrates with the numba kernels of :mod:`.kernels` and runs
the drive chain of ``write`` as scalar Python arithmetic (about 2 us instead of 30 us);
``backend="reference"`` integrates :class:`viscoarm.dynamics.flexible.FlexibleModel` in plain
numpy and runs the chain through the numpy functions of :mod:`.chain`. Both follow the same RK4
(or ROS2, or EXP4: :mod:`.expint_reference`) rule and the same chain; they agree to round-off
with RK4, and to ~1e-9 with ROS2 and EXP4, whose finite-difference Jacobian columns differ at
that level (tests).
"""
from __future__ import annotations

import math

import numpy as np

from ..dynamics.flexible import FlexibleModel
from ..dynamics.validation import check_work
from ..errors import ParameterError
from ..params import INTEGRATORS, Params
from . import chain
from .expint import exp4_advance
from .kernels import rk4_advance
from .ros2 import ROS2_GAMMA, ros2_advance
from .protocol import STATUS_CURRENT_LIMIT, STATUS_DA_SATURATED, STATUS_OK, Reading, check_q0


def check_integrator(integrator, params: Params) -> str:
    """The integrator to use: ``integrator`` if given, else ``params.equipment.integrator``;
    a bad value is a one-line :class:`ParameterError` naming where it came from."""
    where = "equipment.integrator" if integrator is None else "integrator"
    value = params.equipment.integrator if integrator is None else integrator
    if value not in INTEGRATORS:
        raise ParameterError(f"{where}: expected one of {', '.join(INTEGRATORS)}, got {value!r}")
    return value


class SimulatedArm:
    """The simulated two-link arm and its drive chain (implements ``Equipment``).

    Parameters
    ----------
    params : Params
        Arm and equipment parameters.
    seed : int
        Seed of the sensor noise (used by ``reset`` unless it is given a seed).
    n_modes : int, optional
        Overrides ``params.arm.n_modes`` (0 = rigid arm).
    backend : {"compiled", "reference"}
        Integrator implementation (see module docstring).
    integrator : {"rk4", "ros2", "exp4"}, optional
        Overrides ``params.equipment.integrator``.

    Examples
    --------
    >>> import numpy as np
    >>> from viscoarm.equipment.simulated import SimulatedArm
    >>> from viscoarm.params import load_params
    >>> arm = SimulatedArm(load_params("paper"), seed=0, n_modes=0)
    >>> arm.reset(q0=(0.5, 1.5)).counts.tolist()           # 16384 and 4096 counts/rev
    [1304, 978]
    >>> arm.write(np.array([2.0, 1.0]))                      # V, held (zero-order hold)
    >>> arm.wait_until(0.1)                                  # s of device time
    >>> r = arm.read()                # joint 2 is pulled back by joint 1's acceleration
    >>> r.t, r.counts.tolist()
    (0.1, [1391, 967])
    """

    def __init__(self, params: Params, *, seed: int = 0, n_modes: int | None = None,
                 backend: str = "compiled", integrator: str | None = None):
        if backend not in ("compiled", "reference"):
            raise ParameterError(f"backend: expected 'compiled' or 'reference', got {backend!r}")
        integrator = check_integrator(integrator, params)
        self.integrator = integrator
        self.params = params
        self.backend = backend
        self.model = FlexibleModel(params, n_modes)
        self.dof = self.model.dof
        self.counts_per_rev = tuple(int(c) for c in params.equipment.encoder_counts)
        eq, a = params.equipment, params.arm
        self._consts = self.model.pack()
        self._fric = np.array([a.B1, a.B2, eq.coulomb[0], eq.coulomb[1], eq.coulomb_velocity])
        self._fric_j = self._fric.copy()        # ROS2's Jacobian: viscous friction only
        self._fric_j[2:4] = 0.0
        try:
            w = self.model.highest_frequency()
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:   # as check_arm
            raise ParameterError(f"{params.name}: [arm]: expected values of a physically possible "
                                 "arm, got values the arm models cannot be built from "
                                 f"({exc.__class__.__name__}: {exc})") from None
        self.omega_max = w              # [rad/s], free-joint modes; 0 for the rigid arm
        # the step rule (h <= max_step, w h <= mode_step_factor for RK4; ROS2 at max_step),
        # refused with one line naming the fields when it would need absurdly many steps
        h = check_work(params, n_modes=n_modes, integrator=integrator, w=w)
        # the step in use: that rule (also exp4 on the rigid arm, which is RK4), or exp4's first
        # step of a span (1 / omega_max, then adaptive)
        self.exp4 = integrator == "exp4" and self.dof > 2
        self.h_target = min(1.0 / w, eq.exp_max_step) if self.exp4 else h
        # per-joint constants of the drive chain as plain floats for the scalar fast path of
        # write() (the numpy functions of .chain are the reference; a test compares the two)
        self._lsb = 2.0 * eq.da_range / 2**eq.da_bits
        self._da_range = float(eq.da_range)
        self._code_lo, self._code_hi = -(2 ** (eq.da_bits - 1)), 2 ** (eq.da_bits - 1) - 1
        self._joint_consts = tuple(
            tuple(float(x[j]) for x in (eq.buffer_gain, eq.deadzone_right, eq.deadzone_left,
                                        eq.deadzone_slope_right, eq.deadzone_slope_left,
                                        eq.servo_gain, eq.current_limit, eq.Kt))
            for j in range(2))
        self._noise_std = np.asarray(eq.encoder_noise, float)
        self._cpr = np.asarray(eq.encoder_counts, float)
        self._seed = seed
        self.reset(seed=seed)

    # -- protocol ----------------------------------------------------------------------------
    def reset(self, *, q0=None, seed: int | None = None) -> Reading:
        """Place the arm at rest at ``q0`` [rad] (default (0, 0)), modes undeflected, t = 0."""
        q0 = check_q0(q0)
        self._seed = self._seed if seed is None else seed
        self.rng = np.random.default_rng(self._seed)
        self.x = np.zeros(2 * self.dof)
        self.x[:2] = q0
        self.t = 0.0
        self.volts = np.zeros(2)
        self.v_da = np.zeros(2)
        self.tau_m = np.zeros(2)
        self.status = STATUS_OK
        return self.read()

    def rearm(self, *, seed: int | None = None) -> Reading:
        """Zero the outputs, clear the status, restart the time at t = 0 and reseed the noise,
        leaving the arm where it is (posture, velocities and deflections kept): a hardware
        RESET of an arm whose counters are already homed (``viscoarm device-sim --reset hold``).
        """
        self._seed = self._seed if seed is None else seed
        self.rng = np.random.default_rng(self._seed)
        self.t = 0.0
        self.volts = np.zeros(2)
        self.v_da = np.zeros(2)
        self.tau_m = np.zeros(2)
        self.status = STATUS_OK
        return self.read()

    def write(self, volts) -> None:
        """Command voltages [V] (2,), held until the next write.

        Sets ``STATUS_DA_SATURATED`` when a command is not finite (the DA then outputs 0 V) or
        beyond +-da_range (the output is clipped to -da_range or da_range - LSB; a command
        within LSB/2 below +da_range is clipped by the top code without the flag), and
        ``STATUS_CURRENT_LIMIT`` when a servo amplifier is at its current limit.
        """
        v = np.array(volts, dtype=float).reshape(2)
        self.volts = v
        if self.backend == "reference":
            self.v_da, self.tau_m, limited = chain.motor_torque(v, self.params.equipment)
            self.status = chain.write_status(v, limited, self.params.equipment)
            return
        status = STATUS_OK
        out_da, out_tau = [0.0, 0.0], [0.0, 0.0]
        lsb, lo, hi, vmax = self._lsb, self._code_lo, self._code_hi, self._da_range
        for j in range(2):
            gain, right, left, sr, sl, servo, lim, kt = self._joint_consts[j]
            vj = float(v[j])
            if math.isfinite(vj):
                if abs(vj) > vmax:
                    status |= STATUS_DA_SATURATED
                x = vj / lsb
                # half to even, as np.rint in chain.da_convert (bounded first: round(inf) fails)
                code = hi if x > hi + 1 else (lo if x < lo - 1 else round(x))
                code = lo if code < lo else (hi if code > hi else code)
            else:
                status |= STATUS_DA_SATURATED
                code = 0
            v_da = code * lsb
            vb = gain * v_da
            if vb >= right:
                vd = sr * (vb - right)
            elif vb <= left:
                vd = sl * (vb - left)
            else:
                vd = 0.0
            i = servo * vd
            if abs(i) >= lim:
                status |= STATUS_CURRENT_LIMIT
                i = lim if i > 0 else -lim
            out_da[j] = v_da
            out_tau[j] = kt * i
        self.v_da = np.array(out_da)
        self.tau_m = np.array(out_tau)
        self.status = status

    def wait_until(self, t: float) -> None:
        """Integrate the arm from the current time to ``t`` [s] under the held command."""
        span = t - self.t
        if span <= 1e-12:
            return
        if self.exp4:
            eq = self.params.equipment
            args = (self.tau_m, span, eq.exp_tolerance, eq.exp_max_step, self.h_target)
            if self.backend == "compiled":
                x, ok, _, _ = exp4_advance(self.x, args[0], self._fric, self._consts, *args[1:])
            else:           # the numpy twin (scipy.linalg: imported only when used)
                from .expint_reference import exp4_reference
                x, ok, _, _ = exp4_reference(self.model, self.params, self.x, *args)
            # a step the controller cannot make ends the run as a blow-up would (NaN state)
            self.x = x if ok else np.full_like(x, np.nan)
            self.t = t
            return
        nsub = max(1, math.ceil(span / self.h_target - 1e-9))
        h = span / nsub
        if self.integrator == "ros2":
            if self.backend == "compiled":
                self.x = ros2_advance(self.x, self.tau_m, self._fric, self._fric_j,
                                      self._consts, h, nsub)
            else:
                self.x = self._ros2_reference(self.x, h, nsub)
        elif self.backend == "compiled":
            self.x = rk4_advance(self.x, self.tau_m, self._fric, self._consts, h, nsub)
        else:
            self.x = self._rk4_reference(self.x, h, nsub)
        self.t = t

    def read(self) -> Reading:
        """Encoder counts (with edge noise) and time; ``info`` holds the true state and torque."""
        q = self.x[:2]
        noise = self.rng.standard_normal(2) * self._noise_std
        if self.backend == "reference":
            counts = chain.encoder_counts(q, self.params.equipment, noise)
        else:   # the same operations as chain.encoder_counts without its conversions
            counts = np.rint(q * self._cpr / (2 * np.pi) + noise).astype(np.int64)
        info = {"q_true": q.copy(), "qd_true": self.x[self.dof:self.dof + 2].copy(),
                "tau": self.tau_m.copy(), "v_da": self.v_da.copy(),
                "modes": self.x[2:self.dof].copy()}
        return Reading(t=self.t, counts=counts, status=self.status, info=info)

    def close(self) -> None:
        """Zero the outputs, as a real device does when its host lets go (nothing to release)."""
        self.write(np.zeros(2))

    # -- reference integrator -----------------------------------------------------------------
    def _deriv_reference(self, x, coulomb: bool = True):
        dof = self.dof
        z, zd = x[:dof], x[dof:]
        if coulomb:
            tau = self.tau_m - chain.friction(zd[:2], self.params)
        else:
            tau = self.tau_m - np.array([self.params.arm.B1, self.params.arm.B2]) * zd[:2]
        return np.concatenate([zd, self.model.forward(z, zd, tau)])

    def _ros2_reference(self, x, h, nsub):
        """ROS2 in plain numpy (the slow reference of :func:`.ros2.ros2_advance`): Jacobian by
        forward differences once per call (viscous friction only), ``np.linalg.solve``."""
        m = x.size
        f0 = self._deriv_reference(x, coulomb=False)
        J = np.empty((m, m))
        for j in range(m):
            d = 1e-7 * (1.0 + abs(x[j]))
            xp = x.copy()
            xp[j] += d
            J[:, j] = (self._deriv_reference(xp, coulomb=False) - f0) / d
        W = np.eye(m) - ROS2_GAMMA * h * J
        y = x.copy()
        for _ in range(nsub):
            k1 = np.linalg.solve(W, self._deriv_reference(y))
            k2 = np.linalg.solve(W, self._deriv_reference(y + h * k1) - 2.0 * k1)
            y = y + 1.5 * h * k1 + 0.5 * h * k2
        return y

    def _rk4_reference(self, x, h, nsub):
        y = x.copy()
        for _ in range(nsub):
            k1 = self._deriv_reference(y)
            k2 = self._deriv_reference(y + 0.5 * h * k1)
            k3 = self._deriv_reference(y + 0.5 * h * k2)
            k4 = self._deriv_reference(y + h * k3)
            y = y + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        return y

    # -- diagnostics ---------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """True state (z, zd) [rad, m, rad/s, m/s], copy."""
        return self.x.copy()

    def energy(self) -> float:
        """Kinetic plus elastic energy [J] of the true state."""
        z, zd = self.x[:self.dof], self.x[self.dof:]
        return self.model.kinetic_energy(z, zd) + self.model.elastic_energy(z)
