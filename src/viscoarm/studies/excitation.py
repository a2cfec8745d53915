"""The excitation set: training reaches that cover the workspace a user's reach lives in.

A learned feedforward can only be trusted where its training data lies (the gate of
:mod:`viscoarm.learning.gate` switches it off elsewhere), so the training set is a design, not an
accident. The default set is a *star* of minimum-jerk reaches from three postures: twelve
directions 30 deg apart from each, cycling through four (distance, duration) pairs that span the
sizes and speeds of normal reaches (peak hand speed 0.05-0.31 m/s, peak acceleration
0.1-1.6 m/s^2, as the held-out benchmark's 2-10 cm in 0.6-2 s), with short rests between
movements. The postures put the elbow at 60, 90 and 120 deg: with the ``mechanical`` features
(:mod:`viscoarm.learning.features`) the posture enters only through the model's voltage, and
three elbow angles give the learner the inertia range of the workspace.

None of these reaches is a benchmark trajectory: the default reach (45 deg, 8.5 cm, 1.5 s),
the generalisation test set and the held-out benchmark (:mod:`viscoarm.studies.heldout`) go in
other directions, distances or durations, or start elsewhere.
"""
from __future__ import annotations

import math

from ..errors import ParameterError
from ..trajectories import reach

#: Start postures (theta1, theta2) [deg] of the star (assumed: the default start posture and
#: two with the elbow 30 deg more bent and more stretched).
POSTURES_DEG = ((30.0, 90.0), (10.0, 60.0), (50.0, 120.0))
#: Directions of the hand movement from each posture [deg] (every 30 deg).
DIRECTIONS_DEG = tuple(range(0, 360, 30))
#: (distance [m], duration [s]) pairs cycled over the reaches (assumed, see the module docstring).
SIZES = ((0.06, 0.8), (0.04, 1.4), (0.10, 0.6), (0.08, 1.0))
#: Rest before and after each reach [s] (assumed: short, the rests carry no information on the
#: voltage a movement needs).
HOLD = (0.2, 0.6)
#: Every n-th row of the processed runs is kept for fitting (the SVR's cost grows about with
#: the square of the rows; consecutive ticks of a smoothed run say nearly the same). Assumed:
#: 4 (every 0.04 s, six rows per smoothing window); on the tuning set of the generalisation
#: study 3, 4 and 5 give the same tracking within 2 %, 4 fits in 60 % of the time of 3.
KEEP_EVERY = 4
#: Integrator of the excitation runs on an arm with modes (assumed: ROS2, the fused loop's fast
#: path for the flexible arm, within about 1 % of RK4 in closed-loop RMSE
#: (:mod:`viscoarm.loop.fused`) at a tenth of the cost; the rigid arm uses RK4).
FLEXIBLE_INTEGRATOR = "ros2"


def excitation_integrator(params, n_modes=None) -> str:
    """The integrator of the excitation runs: :data:`FLEXIBLE_INTEGRATOR` with modes, else
    RK4."""
    nm = params.arm.n_modes if n_modes is None else n_modes
    return FLEXIBLE_INTEGRATOR if nm >= 1 else "rk4"
#: Shrink factors tried when a reach leaves the workspace.
_SHRINK = (1.0, 0.75, 0.5)


def excitation_trajectories(params, *, quick: bool = False) -> list:
    """The excitation set (module docstring): 36 reaches, quick: the 12 of the first posture.

    A reach that would leave the workspace or cross the straight-arm singularity is shortened
    (to 75 %, then 50 % of its distance).

    Parameters
    ----------
    params : Params
    quick : bool

    Returns
    -------
    list of Trajectory
        Named ``excite-<elbow deg>-<direction deg>``.
    """
    postures = POSTURES_DEG[:1] if quick else POSTURES_DEG
    out, i = [], 0
    for th1, th2 in postures:
        q0 = (math.radians(th1), math.radians(th2))
        for a in DIRECTIONS_DEG:
            dist, dur = SIZES[i % len(SIZES)]
            i += 1
            for f in _SHRINK:
                d = dist * f
                try:
                    out.append(reach(params, q0, (d * math.cos(math.radians(a)),
                                                  d * math.sin(math.radians(a))), dur,
                                     t_hold_before=HOLD[0], t_hold_after=HOLD[1],
                                     name=f"excite-{th2:.0f}-{a}deg"))
                    break
                except ParameterError:
                    continue
    if not out:
        raise ParameterError("excitation set: expected reaches within the arm's workspace, got "
                             "none (check the preset's link lengths and joint limits)")
    return out


def excitation_design() -> dict:
    """The design as JSON (for results and model files)."""
    return {"postures_deg": [list(p) for p in POSTURES_DEG],
            "directions_deg": list(DIRECTIONS_DEG),
            "sizes_m_s": [list(s) for s in SIZES], "hold_s": list(HOLD),
            "keep_every": KEEP_EVERY, "profile": "minimum-jerk straight reaches"}

