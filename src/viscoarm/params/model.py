"""Parameter dataclasses of the arm and of the experimental equipment (SI units).

Every field carries metadata: ``unit``, ``source`` (``"paper ..."``, ``"literature ..."`` or
``"assumed"``) and ``doc``. The class docstrings are generated from that metadata so that
``help(ArmParams)`` shows unit and source of every value, and :func:`assumptions` lists every
value the paper leaves open (the report prints that list).

The numbers are the paper's Table 2 and section 3.2 (see ``shared/REFERENCE.md`` section 1);
values the paper does not give are marked "assumed" with the reason.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ..errors import ParameterError

PAPER = "paper"
ASSUMED = "assumed"

#: integrators of the simulated arm (``EquipmentParams.integrator``)
INTEGRATORS = ("rk4", "ros2", "exp4")


def _f(default, unit: str, source: str, doc: str, check: str = "positive", choices=None,
       optional: bool = False):
    """A parameter field; ``optional``: a file without ``base`` may leave it out (its default is
    used): for simulation settings added after files were written."""
    return field(default=default, metadata=dict(unit=unit, source=source, doc=doc,
                                                check=check, choices=choices, optional=optional))


@dataclass(frozen=True)
class ArmParams:
    """Mechanical parameters of the horizontal two-link direct-drive arm (paper Table 2)."""

    rho1: float = _f(8030.0, "kg/m^3", "paper Table 2", "Link 1 density.")
    rho2: float = _f(8030.0, "kg/m^3", "paper Table 2", "Link 2 density.")
    L1: float = _f(0.2, "m", "paper Table 2", "Link 1 length (shoulder to elbow axis).")
    L2: float = _f(0.2, "m", "paper Table 2", "Link 2 length (elbow axis to tip).")
    A1: float = _f(127.5e-6, "m^2", "paper Table 2", "Link 1 cross-sectional area.")
    A2: float = _f(25e-6, "m^2", "paper Table 2", "Link 2 cross-sectional area.")
    I_s: float = _f(7.33e-6, "kg m^2", "paper Table 2",
                    "Shoulder motor rotor inertia (Table 1 writes kg/m^2; it means kg m^2).")
    J_m: float = _f(1.08e-6, "kg m^2", "paper Table 2",
                    "Elbow motor rotor inertia; turns with link 2 (the paper's I_me).")
    J_L: float = _f(8.71e-9, "kg m^2", "paper Table 2",
                    "Set-collar inertia; clamps link 2 to the elbow shaft, turns with link 2.")
    m_e: float = _f(0.13, "kg", ASSUMED,
                    "Elbow motor (maxon RE25 118752) mass carried at the end of link 1; not given "
                    "by the paper, taken from the motor's catalogue class. m_e*L1^2 dominates m11.")
    I_e: float = _f(1.0e-5, "kg m^2", ASSUMED,
                    "Elbow motor stator inertia about its own axis; not given by the paper.")
    EI2: float = _f(359.0, "N m^2", "paper Table 2",
                    "Flexural rigidity of link 2 (359 gives a first mode at 591.6 Hz; the "
                    "'flexible' preset uses 0.359, first mode 18.7 Hz).")
    C1: float = _f(1.88e-5, "s", "paper Table 2",
                   "Attenuation coefficient, read as Kelvin-Voigt damping: zeta_j = C1*omega_j/2 "
                   "(assumed reading; the paper gives no unit).", check="nonnegative")
    B1: float = _f(2.1e-3, "N m s/rad", "paper Table 2",
                   "Viscous friction of joint 1 (Table 2 writes N s/m; rotational joint).",
                   check="nonnegative")
    B2: float = _f(2.1e-3, "N m s/rad", "paper Table 2", "Viscous friction of joint 2.",
                   check="nonnegative")
    tip_mass: float = _f(0.0, "kg", ASSUMED,
                         "Point mass at the tip of link 2 (none in the paper); changes the mode "
                         "shapes to the clamped-mass ones when mode_shape='clamped-mass'.",
                         check="nonnegative")
    n_modes: int = _f(1, "-", ASSUMED,
                      "Number of assumed modes of link 2 (0 = rigid). One mode keeps the stiffest "
                      "retained frequency at 591.6 Hz for the paper preset.", check="int>=0")
    mode_shape: str = _f("clamped-free", "-", ASSUMED,
                         "Assumed-mode shapes: 'clamped-free' or 'clamped-mass' (tip mass).",
                         check="choice", choices=("clamped-free", "clamped-mass"))
    q_min: tuple = _f((-3.14159, -2.6), "rad", ASSUMED,
                      "Lower joint limits (theta1, theta2); the paper gives none.", check="any")
    q_max: tuple = _f((3.14159, 2.6), "rad", ASSUMED,
                      "Upper joint limits (theta1, theta2).", check="any")
    qd_max: tuple = _f((10.0, 10.0), "rad/s", ASSUMED,
                       "Joint speed limits used to validate trajectories.")

    # ---- derived quantities (paper eq. 50, 57; REFERENCE.md section 1-2) ----
    @property
    def mu1(self) -> float:
        """Mass per length of link 1 [kg/m]."""
        return self.rho1 * self.A1

    @property
    def mu2(self) -> float:
        """Mass per length of link 2 [kg/m]."""
        return self.rho2 * self.A2

    @property
    def m1(self) -> float:
        """Link 1 mass [kg]."""
        return self.mu1 * self.L1

    @property
    def m2(self) -> float:
        """Link 2 mass [kg] (without tip mass)."""
        return self.mu2 * self.L2

    @property
    def J1(self) -> float:
        """int_0^L1 mu1 x^2 dx, link 1 inertia about the shoulder [kg m^2]."""
        return self.mu1 * self.L1**3 / 3.0

    @property
    def S2(self) -> float:
        """int_0^L2 mu2 x dx + m_tip L2, first moment of link 2 about the elbow [kg m]."""
        return self.mu2 * self.L2**2 / 2.0 + self.tip_mass * self.L2

    @property
    def J2(self) -> float:
        """int_0^L2 mu2 x^2 dx + m_tip L2^2, link 2 inertia about the elbow [kg m^2]."""
        return self.mu2 * self.L2**3 / 3.0 + self.tip_mass * self.L2**2

    @property
    def J2_axis(self) -> float:
        """Everything turning with link 2 about the elbow axis: J2 + J_m + J_L [kg m^2]."""
        return self.J2 + self.J_m + self.J_L

    @property
    def m2_total(self) -> float:
        """Link 2 mass plus tip mass [kg]."""
        return self.m2 + self.tip_mass

    @property
    def hub1(self) -> float:
        """Inertia turning with link 1 only: I_s + I_e + m_e L1^2 + J1 [kg m^2]."""
        return self.I_s + self.I_e + self.m_e * self.L1**2 + self.J1


@dataclass(frozen=True)
class EquipmentParams:
    """Drive and sensing chain (paper section 3.2.3): DA board, buffer amplifier, servo
    amplifier with dead zone, motors, encoders. Per-joint values are (joint 1, joint 2)."""

    Kt: tuple = _f((0.38, 0.0234), "N m/A", "paper Table 2", "Motor torque constants.")
    da_bits: int = _f(12, "bit", ASSUMED, "DA board (PCI-3521) resolution.", check="int>=1")
    da_range: float = _f(10.0, "V", ASSUMED,
                         "DA output range is +-da_range (LSB = 2*da_range/2^bits = 4.88 mV).")
    buffer_gain: tuple = _f((1.0, 1.0), "V/V", ASSUMED,
                            "Buffer-circuit voltage gain between DA and servo amplifier; its "
                            "effect is lumped with servo_gain.")
    servo_gain: tuple = _f((0.1, 0.1), "A/V", ASSUMED,
                           "Servo amplifier transconductance; chosen so the default reach needs "
                           "a few volts (REFERENCE.md section 7).")
    current_limit: tuple = _f((1.0, 0.5), "A", ASSUMED,
                              "Servo amplifier current limit (saturation).")
    deadzone_right: tuple = _f((0.2, 0.2), "V", ASSUMED,
                               "Dead-zone right break b_r of the motor driver (Tao & Kokotovic "
                               "1994): out = m_r (v - b_r) for v >= b_r.", check="nonnegative")
    deadzone_left: tuple = _f((-0.2, -0.2), "V", ASSUMED,
                              "Dead-zone left break b_l: out = m_l (v - b_l) for v <= b_l.",
                              check="nonpositive")
    deadzone_slope_right: tuple = _f((1.0, 1.0), "V/V", ASSUMED, "Dead-zone slope m_r.")
    deadzone_slope_left: tuple = _f((1.0, 1.0), "V/V", ASSUMED, "Dead-zone slope m_l.")
    coulomb: tuple = _f((2e-3, 2e-4), "N m", ASSUMED,
                        "Coulomb friction torque per joint (on top of the paper's viscous B).",
                        check="nonnegative")
    coulomb_velocity: float = _f(1e-3, "rad/s", ASSUMED,
                                 "Velocity scale of the smooth Coulomb model "
                                 "tau_c = F_c tanh(qd / v_c); keeps the ODE Lipschitz.")
    encoder_counts: tuple = _f((16384, 4096), "counts/rev", "paper section 3.2.3",
                               "Quadrature counts per revolution (4096 and 1024 pulses/rev, x4).",
                               check="int>=1")
    encoder_noise: tuple = _f((0.5, 0.5), "counts", ASSUMED,
                              "Std of Gaussian noise added to the angle (in counts) before "
                              "quantisation: edge jitter from link vibration and electrical "
                              "noise. Calibrated, not measured: the paper says link 2's velocity "
                              "was 'greatly affected by the measurement noise' and its C-sweep "
                              "shows large C fitting that noise; 0.5 counts reproduces that shape "
                              "(0.1 gives a sweep where large C does not overshoot; the report "
                              "shows the sensitivity).", check="nonnegative")
    max_step: float = _f(1e-3, "s", ASSUMED,
                         "Largest internal integration step of the simulated arm.")
    mode_step_factor: float = _f(0.5, "rad", ASSUMED,
                                 "Internal step h satisfies omega_max*h <= this (RK4 is stable "
                                 "below 2.8 and accurate to ~1e-3 phase per step at 0.5).")
    integrator: str = _f("exp4", "-", ASSUMED,
                         "Integrator of the simulated arm (a simulation setting, not a property "
                         "of the arm): 'exp4' (the default), the adaptive exponential "
                         "Runge-Kutta method of viscoarm.equipment.expint, which solves the "
                         "linearised modal subsystem exactly and controls its error per step "
                         "(exp_tolerance, exp_max_step); 'rk4', classical RK4 at the step rule of "
                         "max_step and mode_step_factor (the reference; about 430 substeps per "
                         "10 ms tick with one mode at EI2 = 359 N m^2, whose free-joint mode is at "
                         "3.3 kHz); or 'ros2', the L-stable Rosenbrock-W method ROS2 at max_step, "
                         "which steps over the stiff mode instead of resolving it (fast; max "
                         "joint-angle error 6e-5 / 3e-4 rad on the full-controller 6 s reach). "
                         "Measured on that reach (viscoarm bench, benchmark 1): exp4 max "
                         "joint-angle error 3.7e-8 / 3.6e-8 rad against the tight reference "
                         "(RK4: 9.8e-9 / 1.6e-7) at 0.12-0.13x the fused RK4 loop's time; over the "
                         "36 runs of benchmark 9 (controllers of the study's kinds on its five "
                         "trajectories) at most 1.35e-7 / 5.8e-8, three of them above 1e-7 on "
                         "link 1 (traced on the worst runs: a velocity error of link 1 kept "
                         "while it moves out of its friction band). Assumed "
                         "default: exp4 meets the accuracy aim of issue 17 (1e-7 / 1e-6 rad) on "
                         "benchmark 1's run and within 1.4x on every run measured, not its 0.1x "
                         "time aim; it is the default because the "
                         "study's flexible runs are most of its work (the full study 32 s -> 24 s "
                         "on the development machine). 'rk4' stays the reference (--integrator "
                         "rk4). On the rigid arm (n_modes = 0) 'exp4' is RK4 and 'ros2' is less "
                         "accurate and not faster.",
                         check="choice", choices=INTEGRATORS, optional=True)
    exp_tolerance: float = _f(3e-8, "rad/s", ASSUMED,
                              "Largest local joint-velocity error of one step of the 'exp4' "
                              "integrator (its defect estimate; a simulation setting). Measured on "
                              "the 6 s default reach, four controllers, two noise seeds, before "
                              "the friction-band guard: max joint-angle error against the tight "
                              "reference 2.7-4.3e-8 / 0.8-27e-8 rad (links 1 / 2) at 3e-8, and "
                              "about the same at 1e-8 with 20 % more steps. Over benchmark 9's 36 runs (viscoarm bench "
                              "--only accuracy): at 3e-8 at most 1.35e-7 / 5.8e-8, three runs "
                              "above 1e-7 on link 1; at 1.5e-8 at most 8.3e-8 / 3.6e-8, none, "
                              "with 15 % more step attempts (1.13x the time). Assumed: 3e-8, the "
                              "faster of the two (the largest error is 2800x below an encoder "
                              "count, 3.8e-4 rad).",
                              optional=True)
    exp_max_step: float = _f(5e-3, "s", ASSUMED,
                             "Largest step of the 'exp4' integrator (it steps over the stiff "
                             "mode, so this bounds only the slow motion's step; 2-10 ms give "
                             "the same number of steps on the default reach, measured).",
                             optional=True)


@dataclass(frozen=True)
class Params:
    """All parameters of a study: arm, equipment and the controller sampling time."""

    name: str = _f("paper", "-", "-", "Preset name or file path this set came from.", check="any")
    sample_time: float = _f(0.01, "s", "paper section 5.1", "Controller sampling time.")
    arm: ArmParams = field(default_factory=ArmParams, metadata=dict(check="section"))
    equipment: EquipmentParams = field(default_factory=EquipmentParams,
                                       metadata=dict(check="section"))

    def replace(self, **changes) -> "Params":
        """Return a copy with changes; ``"arm.EI2": 0.359`` style keys reach into sections."""
        top, arm, eq = {}, {}, {}
        for k, v in changes.items():
            if k.startswith("arm."):
                arm[k[4:]] = v
            elif k.startswith("equipment."):
                eq[k[10:]] = v
            else:
                top[k] = v
        for sec, ch in (("arm", arm), ("equipment", eq)):      # choice fields: checked here
            fields = {f.name: f for f in dataclasses.fields(getattr(self, sec))}
            for k, v in ch.items():
                f = fields.get(k)
                if f is not None and f.metadata.get("check") == "choice" \
                        and v not in f.metadata["choices"]:
                    raise ParameterError(f"{sec}.{k}: expected one of "
                                         f"{', '.join(f.metadata['choices'])}, got {v!r}")
        p = self
        if arm:
            p = dataclasses.replace(p, arm=dataclasses.replace(p.arm, **arm))
        if eq:
            p = dataclasses.replace(p, equipment=dataclasses.replace(p.equipment, **eq))
        return dataclasses.replace(p, **top) if top else p

    def to_dict(self) -> dict:
        """Plain nested dict (JSON/TOML serialisable)."""
        def conv(v):
            return list(v) if isinstance(v, tuple) else v
        out = {"name": self.name, "sample_time": self.sample_time}
        for sec in ("arm", "equipment"):
            obj = getattr(self, sec)
            out[sec] = {f.name: conv(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
        return out


def _document(cls) -> None:
    lines = [cls.__doc__ or "", "", "Attributes", "----------"]
    for f in dataclasses.fields(cls):
        md = f.metadata
        if "unit" not in md:
            lines.append(f"{f.name} : section")
            continue
        lines.append(f"{f.name} : {f.type}, default {f.default!r} [{md['unit']}]")
        lines.append(f"    {md['doc']} Source: {md['source']}.")
    cls.__doc__ = "\n".join(lines)


for _cls in (ArmParams, EquipmentParams, Params):
    _document(_cls)


def assumptions(params: Params) -> list[dict]:
    """List every parameter whose source is 'assumed', with its value, unit and reason.

    Returns
    -------
    list of dict
        ``{"name": "equipment.servo_gain", "value": ..., "unit": ..., "doc": ...}``.
    """
    out = []
    for sec in ("arm", "equipment"):
        obj = getattr(params, sec)
        for f in dataclasses.fields(obj):
            if f.metadata.get("source") == ASSUMED:
                v = getattr(obj, f.name)
                out.append({"name": f"{sec}.{f.name}", "value": list(v) if isinstance(v, tuple) else v,
                            "unit": f.metadata["unit"], "doc": f.metadata["doc"]})
    return out


def per_joint(value):
    """(joint 1, joint 2) tuple as a float ndarray of shape (2,)."""
    import numpy as np      # here, not at the top: reading parameters needs no numpy
    return np.asarray(value, dtype=float)
