"""The Gymnasium environments: registration, check_env in every action mode, the paper's
controller against zero volts, equality with the fused loop, and the native vector
environment equal to N single environments."""
import subprocess
import sys

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import viscoarm  # noqa: F401  (registers the environments)
from gymnasium.utils.env_checker import check_env

from viscoarm.control.system import make_controller
from viscoarm.envs.reaches import straight_reaches
from viscoarm.errors import ParameterError
from viscoarm.loop.fused import fast_run
from viscoarm.params import load_params
from viscoarm.trajectories import Q_START, reach

MODES = ("volts", "residual", "impedance")


def _import_order(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_import_viscoarm_imports_no_heavy_package():
    mods = ("numba", "sklearn", "matplotlib", "mujoco", "control", "gymnasium")
    out = _import_order("import sys, viscoarm; "
                        f"print([m for m in {mods!r} if m in sys.modules])")
    assert out == "[]"


@pytest.mark.parametrize("code", [
    "import viscoarm, gymnasium; print('viscoarm/Reach-v0' in gymnasium.registry)",
    "import gymnasium, viscoarm; print('viscoarm/Reach-v0' in gymnasium.registry)",
    "import gymnasium; print(gymnasium.make('viscoarm:viscoarm/ReachFlexible-v0') is not None)",
])
def test_registered_whatever_the_import_order(code):
    assert _import_order(code) == "True"


def test_registration_entry_point_is_declared():
    from importlib.metadata import entry_points
    eps = {e.name: e.value for e in entry_points(group="gymnasium.envs")}
    assert eps.get("viscoarm") == "viscoarm.envs.registration:register_envs"


@pytest.mark.parametrize("mode", MODES)
def test_check_env_passes_in_every_mode(mode):
    env = gym.make("viscoarm/Reach-v0", mode=mode)
    check_env(env.unwrapped, skip_render_check=True)


def test_check_env_passes_for_the_flexible_variant():
    env = gym.make("viscoarm/ReachFlexible-v0")
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.task.batch.dof == 4          # two modes of link 2


def _episode_return(mode, seed=3):
    env = gym.make("viscoarm/Reach-v0", mode=mode)
    env.reset(seed=seed)
    total, n = 0.0, 0
    while True:
        _, r, term, trunc, _ = env.step(np.zeros(2, np.float32))
        total += r
        n += 1
        if term or trunc:
            return total, n, term


def test_the_paper_controller_scores_higher_than_zero_volts():
    paper, n1, t1 = _episode_return("residual")
    zero, n2, _ = _episode_return("volts")
    assert n1 == n2 == 201 and not t1
    assert paper > zero
    assert paper > 10 * zero          # what it is: about -300 against -50 000 or less


def test_a_zero_residual_episode_is_the_fused_loop_run():
    """With a zero residual the environment runs the paper's controller: the same commands and
    encoder angles as viscoarm's fused loop on the same reach and noise seed, to 1e-12."""
    env = gym.make("viscoarm/Reach-v0", mode="residual").unwrapped
    d = (0.03, -0.05)
    obs, info = env.reset(seed=0, options={"target": d, "noise_seed": 7})
    p = load_params("paper")
    tr = reach(p, Q_START, d, 1.0, t_hold_before=0.2, t_hold_after=0.8)
    run = fast_run(p, make_controller(p, tr, feedforward="mechanical", k=0.3), tr, seed=7,
                   n_modes=0)
    q, v = [obs[:2]], []
    for _ in range(len(tr.t)):
        obs, _, term, trunc, info = env.step(np.zeros(2, np.float32))
        q.append(obs[:2])
        v.append(info["volts"])
    assert trunc and not term
    assert np.abs(np.array(v) - run.volts).max() <= 1e-12
    assert np.abs(np.array(q)[:-1] - run.q).max() <= 1e-12


def test_impedance_actions_scale_the_gains():
    """An impedance action of 0 is the paper's controller; a stiffer feedback changes the
    commands (and both differ from a residual of 1)."""
    runs = {}
    for mode, a in (("residual", 0.0), ("impedance", 0.0), ("impedance", 0.5)):
        env = gym.make("viscoarm/Reach-v0", mode=mode)
        env.reset(seed=1, options={"target": (0.05, 0.0), "noise_seed": 1})
        runs[(mode, a)] = np.array([env.step(np.full(2, a, np.float32))[4]["volts"]
                                    for _ in range(100)])
    assert np.array_equal(runs[("residual", 0.0)], runs[("impedance", 0.0)])
    assert not np.allclose(runs[("impedance", 0.5)], runs[("impedance", 0.0)])


@pytest.mark.parametrize("mode,randomize", [("residual", False), ("volts", False),
                                            ("impedance", False), ("residual", True)])
def test_vector_env_equals_n_single_envs(mode, randomize):
    """make_vec (one compiled call per step) against N make() environments seeded seed + i,
    over 450 steps (two autoresets), random actions: equal to 1e-12."""
    N = 4
    kw = {"mode": mode, "randomize_plant": randomize}
    venv = gym.make_vec("viscoarm/Reach-v0", num_envs=N, **kw)
    envs = [gym.make("viscoarm/Reach-v0", **kw) for _ in range(N)]
    obs, _ = venv.reset(seed=10)
    single = [e.reset(seed=10 + i)[0] for i, e in enumerate(envs)]
    worst = np.abs(obs - np.array(single)).max()
    rng = np.random.default_rng(0)
    done = np.zeros(N, bool)
    ends = 0
    scale = 0.05 if mode == "volts" else 0.5
    for _ in range(450):
        a = (scale * rng.uniform(-1, 1, (N, 2))).astype(np.float32)
        obs, rew, term, trunc, _ = venv.step(a)
        for i, e in enumerate(envs):
            if done[i]:
                o, r, te, tr = e.reset()[0], 0.0, False, False
            else:
                o, r, te, tr, _ = e.step(a[i])
            done[i] = te or tr
            ends += done[i]
            worst = max(worst, np.abs(o - obs[i]).max(), abs(r - rew[i]))
            assert (te, tr) == (term[i], trunc[i])
    assert ends >= N            # every arm finished an episode at least once
    assert worst <= 1e-12


def test_domain_randomisation_draws_a_new_plant_per_episode():
    env = gym.make("viscoarm/Reach-v0").unwrapped
    consts = []
    for seed in (0, 1):
        env.reset(seed=seed, options={"randomize_plant": True, "target": (0.04, 0.0)})
        consts.append(env.task.batch._a["EQ"][0].copy())
    env.reset(seed=0, options={"target": (0.04, 0.0)})
    nominal = env.task.batch._a["EQ"][0].copy()
    assert not np.array_equal(consts[0], consts[1])
    assert not np.array_equal(consts[0], nominal)


def test_reset_is_seeded_and_options_are_checked():
    env = gym.make("viscoarm/Reach-v0")
    a, ia = env.reset(seed=5)
    b, ib = env.reset(seed=5)
    assert np.array_equal(a, b) and ia == ib
    c, ic = env.reset(seed=6)
    assert ic["target"] != ia["target"]
    for opts, word in (({"bogus": 1}, "options"), ({"target": "x"}, "target"),
                       ({"noise_seed": -1}, "noise_seed")):
        with pytest.raises(ParameterError, match=word):
            env.reset(options=opts)
    with pytest.raises(ParameterError, match="mode"):
        gym.make("viscoarm/Reach-v0", mode="torque")
    with pytest.raises(ParameterError, match="reach_range"):
        gym.make("viscoarm/Reach-v0", reach_range=(0.1, 0.01))


def test_a_joint_leaving_its_range_terminates_the_episode():
    env = gym.make("viscoarm/Reach-v0", mode="volts")
    env.reset(seed=0)
    for n in range(1, 202):
        _, _, term, trunc, info = env.step(np.ones(2, np.float32))   # full voltage
        if term or trunc:
            break
    assert term and n < 201
    assert np.any(np.abs(info["q_true"]) > 2.5)


def test_batched_reaches_are_the_reach_function():
    p = load_params("paper")
    D = np.array([[0.03, -0.05], [0.07, 0.01], [-0.02, 0.02]])
    t, q, qd, qdd = straight_reaches(p, Q_START, D, 1.0, t_hold_before=0.2, t_hold_after=0.8)
    for i, d in enumerate(D):
        tr = reach(p, Q_START, d, 1.0, t_hold_before=0.2, t_hold_after=0.8)
        assert np.array_equal(tr.t, t)
        for a, b in ((tr.q, q[i]), (tr.qd, qd[i]), (tr.qdd, qdd[i])):
            assert np.abs(a - b).max() <= 1e-12
    with pytest.raises(ParameterError, match="reach"):
        straight_reaches(p, Q_START, [[0.5, 0.5]], 1.0)


def test_the_compiled_action_conversion_is_the_documented_one():
    """env_step turns actions into volts as ReachTask.actions (its slow reference) does."""
    env = gym.make("viscoarm/Reach-v0", mode="volts").unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = rng.uniform(-1.5, 1.5, 2).astype(np.float32)     # beyond [-1, 1]: clipped
        _, _, term, trunc, info = env.step(a)
        assert np.array_equal(info["volts"], env.task.actions(a[None])[0])


@pytest.mark.parametrize("mode", ["residual", "impedance"])
def test_threaded_vector_step_equals_the_single_thread_step(mode, monkeypatch):
    """From THREAD_MIN_ENVS slots a step runs on numba's threads (chunks of slots): the same
    observations, rewards and episode ends to the bit as the one-thread kernel, over 450 steps
    (autoresets included), with an odd slot count (uneven chunks)."""
    import numba
    from viscoarm.envs import task as T
    if numba.get_num_threads() < 2:
        pytest.skip("numba runs one thread here")
    N = 67

    def run(threaded: bool):
        monkeypatch.setattr(T, "THREAD_MIN_ENVS", 2 if threaded else 10**9)
        venv = gym.make_vec("viscoarm/Reach-v0", num_envs=N, mode=mode)
        out = [venv.reset(seed=3)[0]]
        rng = np.random.default_rng(1)
        for _ in range(450):
            o, r, te, tr, _ = venv.step(0.5 * rng.uniform(-1, 1, (N, 2)))
            out.append(np.concatenate([o.ravel(), r, te, tr]))
        return out, T.step_threads(N)

    seq, n1 = run(False)
    thr, n2 = run(True)
    assert n1 == 1 and n2 >= 2
    assert all(np.array_equal(a, b) for a, b in zip(seq, thr))
