"""The studies' one call for a closed-loop run: on the simulated arm or on a device.

A study does not know where its runs execute beyond one ``runner`` argument: ``None`` runs on
the simulated arm of the parameters (:func:`viscoarm.loop.engine.simulate`, the engine chooser),
a :class:`~viscoarm.loop.device.DeviceRunner` on the device behind its URL (the plant is the
device; the arguments that describe a simulated plant, ``n_modes`` and ``integrator``, do not
apply and are recorded as such). :func:`closed_loop` is that dispatch; ``RunSpec.runner`` carries
the runner to :func:`viscoarm.studies.spec.execute`.
"""
from __future__ import annotations

from .run import Run


def closed_loop(runner, params, controller, trajectory, *, engine: str = "auto",
                integrator: str | None = None, seed: int | None = 0,
                n_modes: int | None = None, label: str | None = None,
                meta: dict | None = None, describe: bool = True,
                on_blowup: str = "raise") -> Run:
    """One closed-loop run of ``controller`` along ``trajectory``.

    Parameters
    ----------
    runner : DeviceRunner or None
        None: the simulated arm of ``params`` through :func:`~viscoarm.loop.engine.simulate`
        (every other argument as there); a device runner: the device (``params``,
        ``engine``, ``integrator``, ``n_modes`` and ``on_blowup`` describe a simulated plant
        and are not used; a fault ends the study with exit code 3).
    params : Params
        The simulated plant (the controller carries its own model).

    Returns
    -------
    Run
        A device's run has ``meta["runner"] = "device"`` and the device's URL in
        ``meta["device_url"]``.
    """
    if runner is None:
        from .engine import simulate
        return simulate(params, controller, trajectory, engine=engine, integrator=integrator,
                        seed=seed, n_modes=n_modes, label=label, meta=meta, describe=describe,
                        on_blowup=on_blowup)
    m = dict(meta or {})
    m.update(runner="device", plant="the device")
    m.pop("integrator", None)
    return runner.run(controller, trajectory, seed=seed, label=label, meta=m, describe=describe)
