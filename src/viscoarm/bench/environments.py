"""Benchmark 6: the Gymnasium environments against Gymnasium's ``Reacher-v5`` (MuJoCo).

Measured side by side in one run, interleaved repetitions, medians (:func:`bench_environments`):

- single environment, ``gymnasium.make`` (with its default wrappers) and the same pre-drawn
  random actions: ``viscoarm/Reach-v0`` (paper preset, rigid link 2, the paper's controller
  with a residual action; 10 RK4 substeps per 10 ms tick) against ``Reacher-v5`` (a rigid
  two-link arm in MuJoCo, frame skip 2), steps per second;
- vector environments: ``gymnasium.make_vec("viscoarm/Reach-v0", num_envs=N)`` (the native
  vector environment: N arms in one compiled call per step) against
  ``make_vec("Reacher-v5", num_envs=M, vectorization_mode="sync")``, environment steps per
  second (N steps of one arm each count N). Sync vectorisation steps its copies one after the
  other, so its rate hardly depends on M (measured at M = 16 by default, the size the aim was
  stated with); ours at N = 256, whose steps run on numba's threads
  (:data:`viscoarm.envs.task.THREAD_MIN_ENVS`; ``vector_threads`` in the result).

Resets are part of the timed work (episodes end on their own: 201 steps here, 50 for Reacher).
The aims are judged on medians; the ratios of the fastest repetitions are printed beside them
(on a shared machine the load moves the medians of both sides, not always alike).
"""
from __future__ import annotations

import numpy as np

from .timing import interleaved

#: the performance aims of this benchmark
AIM_SINGLE_RATIO = 3.0
AIM_VECTOR_RATIO = 30.0


def _single_runner(env, actions):
    def run():
        env.reset(seed=0)
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
    return run


def _vector_runner(venv, actions):
    def run():
        for a in actions:
            venv.step(a)
    return run


def bench_environments(repeats: int = 5, *, n_single: int = 2000, n_vector: int = 256,
                       vector_steps: int = 40, reacher_vector: int = 16,
                       reacher_vector_steps: int = 60) -> dict:
    """Steps per second of our environments and Reacher-v5's, measured side by side.

    Parameters
    ----------
    repeats : int
        Interleaved repetitions (medians reported).
    n_single : int
        Steps per repetition of each single environment.
    n_vector, vector_steps : int
        Our vector environment's size and steps per repetition.
    reacher_vector, reacher_vector_steps : int
        Reacher's sync vector environment's size and steps per repetition.

    Returns
    -------
    dict
        ``steps_per_s`` (``viscoarm_single``, ``reacher_single``, ``viscoarm_vector``,
        ``reacher_vector_sync``), the two ratios, the settings, or ``{"skipped": reason}`` when
        Gymnasium or its MuJoCo environments are missing.
    """
    try:
        import gymnasium as gym
        import mujoco  # noqa: F401
    except ImportError as exc:
        return {"skipped": f"gymnasium[mujoco] is not installed ({exc.name}); "
                           "pip install 'viscoarm[test]'"}
    from ..envs.registration import register_envs
    from ..envs.task import step_threads
    register_envs()
    try:
        reacher = gym.make("Reacher-v5")
        rvec = gym.make_vec("Reacher-v5", num_envs=reacher_vector, vectorization_mode="sync")
    except Exception as exc:          # e.g. a MuJoCo build Gymnasium cannot use
        return {"skipped": f"Reacher-v5 unavailable ({exc.__class__.__name__}: {exc})"}
    ours = gym.make("viscoarm/Reach-v0")
    ovec = gym.make_vec("viscoarm/Reach-v0", num_envs=n_vector)
    rng = np.random.default_rng(0)
    a_ours = rng.uniform(-0.2, 0.2, (n_single, 2)).astype(np.float32)
    a_reacher = rng.uniform(-1, 1, (n_single, 2)).astype(np.float32)
    av_ours = rng.uniform(-0.2, 0.2, (vector_steps, n_vector, 2)).astype(np.float32)
    av_reacher = rng.uniform(-1, 1, (reacher_vector_steps, reacher_vector, 2)).astype(np.float32)
    ovec.reset(seed=0)
    rvec.reset(seed=0)
    fns = {"viscoarm_single": _single_runner(ours, a_ours),
           "reacher_single": _single_runner(reacher, a_reacher),
           "viscoarm_vector": _vector_runner(ovec, av_ours),
           "reacher_vector_sync": _vector_runner(rvec, av_reacher)}
    for f in fns.values():          # warm-up: compile, caches
        f()
    t = interleaved(fns, repeats)
    work = {"viscoarm_single": n_single, "reacher_single": n_single,
            "viscoarm_vector": n_vector * vector_steps,
            "reacher_vector_sync": reacher_vector * reacher_vector_steps}
    sps = {k: work[k] / t[k]["median_s"] for k in fns}
    best = {k: work[k] / t[k]["min_s"] for k in fns}        # fastest repetitions
    for e in (ours, reacher, ovec, rvec):
        e.close()
    return {"steps_per_s": sps, "times": t, "work_steps": work,
            "ratio_single": sps["viscoarm_single"] / sps["reacher_single"],
            "ratio_vector": sps["viscoarm_vector"] / sps["reacher_vector_sync"],
            "steps_per_s_best": best,
            "ratio_single_best": best["viscoarm_single"] / best["reacher_single"],
            "ratio_vector_best": best["viscoarm_vector"] / best["reacher_vector_sync"],
            "n_vector": n_vector, "reacher_vector": reacher_vector,
            "vector_threads": step_threads(n_vector),
            "env": "viscoarm/Reach-v0 (paper preset, rigid link 2, residual actions)",
            "gymnasium": gym.__version__}


def format_bench(r: dict) -> str:
    """Plain-text lines of :func:`bench_environments`."""
    if "skipped" in r:
        return f"Gymnasium environments: skipped ({r['skipped']})"
    s = r["steps_per_s"]
    return "\n".join([
        f"Gymnasium environments ({r['env']}; gymnasium {r['gymnasium']}) against Reacher-v5:",
        f"single: ours {s['viscoarm_single']:,.0f} steps/s, Reacher-v5 "
        f"{s['reacher_single']:,.0f} steps/s: {r['ratio_single']:.1f}x",
        f"vector: ours (native, N = {r['n_vector']}, {r.get('vector_threads', 1)} thread(s)) "
        f"{s['viscoarm_vector']:,.0f} env-steps/s, "
        f"Reacher-v5 sync (N = {r['reacher_vector']}) {s['reacher_vector_sync']:,.0f} "
        f"env-steps/s: {r['ratio_vector']:.1f}x",
        f"(fastest repetitions: {r['ratio_single_best']:.1f}x single, "
        f"{r['ratio_vector_best']:.1f}x vector; medians decide the aims)"])
