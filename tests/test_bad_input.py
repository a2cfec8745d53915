"""Bad input everywhere: malformed input at every user-facing entry point.

Every CLI command and option, parameter and preset files, viscoelasticity files, trajectory,
voltage-profile, perturbation-log and dataset CSVs, model files, Monte Carlo configurations,
fault specifications and UDP packets. What must hold for each:

* the CLI exits with code 2 and prints exactly one stderr line ``viscoarm: error: ...`` naming
  what is wrong, never a traceback;
* a loader returns a valid object or raises a :class:`~viscoarm.errors.ViscoarmError` with a
  one-line message, nothing else;
* a failing command leaves its ``--out`` file(s) absent, or unchanged if they existed;
* bad input fails *before* any long work: the expensive entry points (closed-loop run, training
  data collection, perturbation simulation, Monte Carlo runs, benchmarks, device serving,
  reproduce stages, worker pools) are replaced by a tripwire during the bad-input cases, so
  reaching one is a test failure (and nothing slow or resource-hungry runs);
* a malformed packet never crashes the device loop, and the codec's decoders raise nothing but
  :class:`~viscoarm.equipment.udp.PacketError`.

Commands that are not registered (yet) are skipped with the reason. Property-based parts use
hypothesis with few examples (``deadline=None``) so the module stays well under 90 s.
"""
from __future__ import annotations

import functools
import hashlib
import importlib
import io
import itertools
import json
import math
import os
import socket
import struct
import time
import zipfile
import zlib
from pathlib import Path

import click
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from viscoarm.cli.main import _register, cli as _group, main
from viscoarm.errors import ViscoarmError
from viscoarm.params import load_params

_register()
P = load_params("paper")
#: A RuntimeWarning would be extra stderr lines in front of the one-line error: make it fail.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")
#: Examples per property (VISCOARM_FUZZ_EXAMPLES=500 for a deeper search than CI's 30).
FAST = settings(max_examples=int(os.environ.get("VISCOARM_FUZZ_EXAMPLES", "30")), deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


# ================================================================================ helpers
def _commands(group=_group, prefix=()):
    for name, cmd in sorted(group.commands.items()):
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, prefix + (name,))
        else:
            yield prefix + (name,), cmd


COMMANDS = dict(_commands())
#: The commands users rely on; a missing one fails the test that needs it.
EXPECTED = [("analyze",), ("run",), ("train",), ("simulate",), ("viscoelasticity", "list"),
            ("viscoelasticity", "show"), ("viscoelasticity", "scale"),
            ("viscoelasticity", "estimate"), ("viscoelasticity", "simulate-perturbation"),
            ("device-sim",), ("montecarlo",), ("bench",), ("reproduce",), ("identify",)]


def need(path: tuple) -> click.Command:
    """The command at ``path`` (a missing one fails: a rename must not skip its cases)."""
    if path not in COMMANDS:
        pytest.fail(f"'viscoarm {' '.join(path)}' is not registered in viscoarm.cli")
    return COMMANDS[path]


class Reached(Exception):
    """Raised by the tripwires: a bad input got as far as the expensive work."""


#: (module, attribute) of the expensive steps every command reaches only after validation:
#: simulations, training, serving, the Monte Carlo runs, each benchmark, the reproduce stages.
EXPENSIVE = [("viscoarm.loop.engine", "simulate"),
             ("viscoarm.loop.fused", "fast_run"),
             ("viscoarm.loop.reference", "run_closed_loop"),
             ("viscoarm.studies.training", "collect_training_data"),
             ("viscoarm.loop.realtime", "run_realtime"),
             ("viscoarm.loop.realtime", "preflight"),          # the first exchange with a device
             ("viscoarm.loop.device", "preflight"),
             ("viscoarm.loop.device", "DeviceLink.run"),
             ("viscoarm.loop.device", "DeviceRunner.link"),     # connecting to a device
             ("viscoarm.loop.positioning", "move_to"),
             ("viscoarm.human", "simulate_perturbation"),
             ("viscoarm.human.perturbation", "simulate_perturbation"),
             ("viscoarm.studies.montecarlo.study", "_run_chunk"),
             ("viscoarm.studies.montecarlo.study", "fast_run_many"),
             ("viscoarm.bench.closedloop", "bench_full_controller"),
             ("viscoarm.bench.closedloop", "bench_mujoco"),
             ("viscoarm.bench.svr", "bench_svr"),
             ("viscoarm.bench.montecarlo", "bench_montecarlo"),
             ("viscoarm.bench.reproduce", "bench_reproduce"),
             ("viscoarm.equipment.device_server", "DeviceServer.serve"),
             ("viscoarm.report.reproduce", "run_stages"),
             ("viscoarm.analysis.summary", "analyze"),
             ("viscoarm.loop.animation", "animate_runs"),
             ("viscoarm.identification.identify", "fit_voltage_model"),
             ("viscoarm.studies.parallel", "start_helpers"),
             ("viscoarm.studies.parallel", "helper_pool"),
             ("joblib", "Parallel")]          # worker processes: never spawned for bad input


def _import_every_module():
    """Import all of viscoarm first, so that no module binds a wire through ``from X import f``
    while the tripwire is armed (monkeypatch restores X.f, not the importer's copy)."""
    import importlib
    import pkgutil

    import viscoarm
    for info in pkgutil.walk_packages(viscoarm.__path__, "viscoarm."):
        try:
            importlib.import_module(info.name)
        except ImportError as exc:    # only an optional third-party backend may be missing
            if (exc.name or "").startswith("viscoarm"):
                raise


@pytest.fixture
def tripwire(monkeypatch):
    """Replace the expensive steps by a function that raises :class:`Reached`."""
    import importlib
    _import_every_module()
    for mod, attr in EXPENSIVE:
        m = importlib.import_module(mod)       # a moved module fails here, never skips
        owner, name = (m, attr) if "." not in attr else (getattr(m, attr.split(".")[0], None),
                                                         attr.split(".")[1])
        if owner is None or not hasattr(owner, name):
            raise AssertionError(f"tripwire {mod}.{attr}: no such function (update EXPENSIVE)")

        def wire(*a, _where=f"{mod}.{attr}", **k):
            raise Reached(_where)
        monkeypatch.setattr(owner, name, wire)


def test_tripwires_are_armed():
    """Every tripwire names a function that exists (a rename would silently disarm it)."""
    import importlib
    missing = []
    for mod, attr in EXPENSIVE:
        m = importlib.import_module(mod)       # a moved module fails here, never skips
        obj = m
        for part in attr.split("."):
            obj = getattr(obj, part, None)
        if not callable(obj):
            missing.append(f"{mod}.{attr}")
    assert not missing, f"update EXPENSIVE: {missing}"


def call(capfd, args) -> tuple[int | str, str, str]:
    """Run the CLI in process; ``code`` is the exit code or ``"reached <step>"``.

    ``capfd`` captures at the file-descriptor level, so a C library printing to stderr (LAPACK
    does on NaN input) counts as an extra line too."""
    capfd.readouterr()
    try:
        code = main([str(a) for a in args])
    except Reached as exc:
        code = f"reached {exc}"
    cap = capfd.readouterr()
    return code, cap.out, cap.err


def assert_error(code, out, err, *words, exit_code=2):
    """Exit code, exactly one stderr line ``viscoarm: error: ...`` containing ``words``."""
    assert code == exit_code, f"exit {code!r}, stderr {err!r}"
    lines = err.strip().splitlines()
    assert len(lines) == 1, f"expected one stderr line, got {err!r}"
    assert lines[0].startswith("viscoarm: error: "), lines[0]
    assert "Traceback" not in err + out
    for w in words:
        assert w.lower() in lines[0].lower(), f"{w!r} not in {lines[0]!r}"


def assert_loader_ok(fn, *args, **kwargs):
    """``fn`` returns, or raises a ViscoarmError with a one-line message; returns result|None."""
    try:
        return fn(*args, **kwargs)
    except ViscoarmError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, repr(msg)
        return None


# ================================================================================ files
RNG = np.random.default_rng(8)
GARBAGE = bytes([0xEF, 0xBF, 0x00, 0xFF]) + RNG.integers(0, 256, 300, dtype=np.uint8).tobytes()
TRAJ_OK_ROWS = "".join(f"{0.01 * i:.2f},0.5236,1.5708\n" for i in range(10))
LOG_COLS = "t,dq1,dq2,dqd1,dqd2,dqdd1,dqdd2,dtau1,dtau2"


def _log_rows(n=20, value="0.01"):
    return "".join(f"{0.01 * i:.2f}," + ",".join([value] * 8) + "\n" for i in range(n))


def _ticklog(n, *, still=False, cpr=(16384, 4096), dt=0.01):
    """A tick log (viscoarm.loop.ticklog format) of ``n`` ticks: joint 1 swinging, joint 2
    swinging too unless ``still``."""
    lines = [json.dumps({"type": "header", "format": "viscoarm-ticklog", "version": 1,
                         "meta": {"counts_per_rev": list(cpr), "dt": dt}})]
    for k in range(n):
        t = k * dt
        q = (0.4 + 0.5 * math.sin(2.0 * t), 1.3 + (0.0 if still else 0.5 * math.sin(3.1 * t)))
        counts = [round(q[j] * cpr[j] / (2 * math.pi)) for j in range(2)]
        volts = [2.0 * math.cos(2.0 * t), 0.0 if still else 2.0 * math.cos(3.1 * t)]
        lines.append(json.dumps({"type": "tick", "k": k, "t": t, "counts": counts,
                                 "volts": volts, "status": 0}))
    return "\n".join(lines) + "\n"


VE_OK = """name = "user"
citation = "test"
[posture]
unit = "deg"
q = [45.0, 90.0]
[R]
unit = "N m/rad"
matrix = {R}
[D]
unit = "N m s/rad"
matrix = [[2.3, 0.9], [0.9, 2.4]]
"""

TEXT_FILES = {
    # trajectory CSVs (t, theta1, theta2)
    "traj_missing_col": "t,theta1\n" + "".join(f"{0.01 * i},0.5\n" for i in range(10)),
    "traj_header_only": "t,theta1,theta2\n",
    "traj_nan": "t,theta1,theta2\n" + TRAJ_OK_ROWS + "0.10,nan,1.5\n",
    "traj_inf": "t,theta1,theta2\n" + TRAJ_OK_ROWS + "0.10,0.5,inf\n",
    "traj_text": "t,theta1,theta2\n" + TRAJ_OK_ROWS + "0.10,abc,1.5\n",
    "traj_nonmono": "t,theta1,theta2\n" + TRAJ_OK_ROWS + "0.05,0.5,1.5\n",
    "traj_few_rows": "t,theta1,theta2\n0,0.5,1.5\n0.01,0.5,1.5\n",
    "traj_limits": "t,theta1,theta2\n" + TRAJ_OK_ROWS + "0.10,0.5,9.0\n",
    "traj_too_fast": "t,theta1,theta2\n" + "".join(
        f"{0.01 * i:.2f},{0.2 * i:.1f},1.5\n" for i in range(10)),      # 20 rad/s
    "traj_huge_field": "t,theta1,theta2\n0," + "1" * 200_000 + ",1\n",
    "traj_nul": "t,theta1,theta2\n" + TRAJ_OK_ROWS + "0.10,0.5\x00,1.5\n",
    "traj_in_ms": "t,theta1,theta2\n" + "".join(f"{10 * i},0.5236,1.5708\n" for i in range(400)),
    "traj_100s": "t,theta1,theta2\n" + "".join(f"{10 * i},0.5236,1.5708\n" for i in range(11)),
    "traj_huge_time": "t,theta1,theta2\n" + TRAJ_OK_ROWS + "1e12,0.5236,1.5708\n",
    # voltage profiles (t, v1, v2)
    "volt_missing_col": "t,v1\n0,0\n0.1,0\n",
    "volt_nan": "t,v1,v2\n0,0,0\n0.1,nan,0\n",
    "volt_nonmono": "t,v1,v2\n0,0,0\n0.2,1,1\n0.1,0,0\n",
    "volt_header_only": "t,v1,v2\n",
    "volt_huge_time": "t,v1,v2\n0,0,0\n1e12,0,0\n",
    "volt_long": "t,v1,v2\n0,0,0\n3000,0,0\n",
    # perturbation logs
    "log_missing_col": "t,dq1\n0,0\n",
    "log_nan": LOG_COLS + "\n" + _log_rows() + "0.20," + ",".join(["nan"] * 8) + "\n",
    "log_text": LOG_COLS + "\n" + _log_rows(5) + "0.05," + ",".join(["x"] * 8) + "\n",
    "log_nonmono": LOG_COLS + "\n" + _log_rows() + "0.01," + ",".join(["0"] * 8) + "\n",
    "log_few_rows": LOG_COLS + "\n" + _log_rows(3),
    "log_header_only": LOG_COLS + "\n",
    "log_not_exciting": LOG_COLS + "\n" + _log_rows(20, "0"),
    "log_huge_values": LOG_COLS + "\n" + _log_rows(20, "1e300"),
    "log_huge_field": LOG_COLS + "\n0," + "1" * 200_000 + "\n",
    # parameter files
    "toml_syntax": 'base = "paper"\n[arm\n',
    "toml_wrong_type": 'base = "paper"\n[arm]\nL1 = "long"\n',
    "toml_negative_mass": 'base = "paper"\n[arm]\nm_e = -0.13\n',
    "toml_unknown_field": 'base = "paper"\n[arm]\nmass = 1.0\n',
    "toml_unknown_top": 'base = "paper"\ncolour = "red"\n',
    "toml_nan": 'base = "paper"\n[arm]\nEI2 = nan\n',
    "toml_inf": 'base = "paper"\n[equipment]\nKt = [inf, 0.02]\n',
    "toml_bool": 'base = "paper"\n[arm]\nn_modes = true\n',
    "toml_list_len": 'base = "paper"\n[arm]\nq_min = [1.0]\n',
    "toml_no_base": '[arm]\nL1 = 0.2\n',
    "toml_bad_base": 'base = "nosuch"\n',
    "toml_limits": 'base = "paper"\n[arm]\nq_min = [1.0, 1.0]\nq_max = [0.0, 0.0]\n',
    "toml_many_modes": 'base = "paper"\n[arm]\nn_modes = 100000\n',
    "toml_tiny_dt": 'base = "paper"\nsample_time = 1e-9\n',
    "toml_fast_dt": 'base = "paper"\nsample_time = 1e-5\n',
    "toml_huge_int": 'base = "paper"\n[arm]\nrho1 = 1' + "0" * 400 + "\n",
    "toml_giant_int": 'base = "paper"\n[arm]\nrho1 = 1' + "0" * 5000 + "\n",
    "toml_huge_counts": 'base = "paper"\n[equipment]\nencoder_counts = [1' + "0" * 30 + ", 4096]\n",
    "toml_tiny_step": ('base = "paper"\n[arm]\nn_modes = 8\n[equipment]\n'
                       'integrator = "rk4"\nmax_step = 1e-9\n'),
    "toml_tiny_factor": ('base = "paper"\n[equipment]\n'
                         'integrator = "rk4"\nmode_step_factor = 1e-12\n'),
    # viscoelasticity files
    "ve_not_2x2": VE_OK.format(R="[[15.0, 6.0, 1.0], [6.0, 16.0, 1.0]]"),
    "ve_not_symmetric": VE_OK.format(R="[[15.0, 6.0], [1.0, 16.0]]"),
    "ve_not_pd": VE_OK.format(R="[[1.0, 6.0], [6.0, 1.0]]"),
    "ve_nan": VE_OK.format(R="[[nan, 6.0], [6.0, 16.0]]"),
    "ve_ragged": VE_OK.format(R="[[15.0], [6.0, 16.0]]"),
    "ve_text": VE_OK.format(R='"stiff"'),
    "ve_huge_int": VE_OK.format(R="[[1" + "0" * 400 + ", 6.0], [6.0, 16.0]]"),
    "ve_no_citation": VE_OK.format(R="[[15.0, 6.0], [6.0, 16.0]]").replace('citation = "test"\n', ""),
    "ve_wrong_unit": VE_OK.format(R="[[15.0, 6.0], [6.0, 16.0]]").replace('"N m/rad"', '"kg"'),
    "ve_unknown_key": "colour = 1\n" + VE_OK.format(R="[[15.0, 6.0], [6.0, 16.0]]"),
    "ve_bad_segments": VE_OK.format(R="[[15.0, 6.0], [6.0, 16.0]]") + "[segments]\nl1 = -1\n",
    "ve_syntax": "[R\n",
    # Monte Carlo configurations
    "mc_syntax": "[study\n",
    "mc_unknown_table": "[colour]\nx = 1\n",
    "mc_unknown_field": '[arm.nosuch]\ndist = "normal"\nrel_std = 0.1\n',
    "mc_bad_dist": '[arm.m_e]\ndist = "bogus"\n',
    "mc_negative_std": '[arm.m_e]\ndist = "normal"\nrel_std = -1\n',
    "mc_nan_divergence": "[study]\ndivergence = nan\n",
    "mc_bad_preset": '[study]\npreset = "nosuch"\n',
    "mc_k_out_of_range": "[controller]\nk = 5\n",
    "mc_bad_structure": '[controller]\nstructure = "bogus"\n',
    "mc_many_modes": "[study]\nn_modes = 100000\n",
    # tick logs for identify
    "tick_short": _ticklog(50),
    "tick_still": _ticklog(1500, still=True),
    "tick_counts": _ticklog(1500, cpr=(1024, 4096)),
    "tick_dt": _ticklog(1500, dt=0.02),
    "tick_not_json": "this is not a tick log\n",
    "tick_no_fields": _ticklog(0) + '{"type": "tick", "k": 0}\n',
}
EXTENSIONS = {"tick": ".jsonl", "traj": ".csv", "volt": ".csv", "log": ".csv", "toml": ".toml", "ve": ".toml",
              "mc": ".toml"}


@functools.lru_cache(maxsize=1)
def model_bytes() -> bytes:
    """A small valid model file (fitted once per session)."""
    from viscoarm.learning.modelfile import model_to_bytes
    from viscoarm.learning.svr import SVRFeedforward
    rng = np.random.default_rng(0)
    X = rng.normal(size=(80, 6))
    y = np.column_stack([np.sin(X[:, 0]), np.cos(X[:, 1])])
    return model_to_bytes(SVRFeedforward(features="paper").fit(X, y), {"note": "bad-input test"})


def _unsign(data: bytes) -> bytes:
    """The comment-free ZIP of a model file (format in viscoarm.learning.modelfile)."""
    return data[:-80 - 2] + b"\x00\x00"


def _sign(body: bytes) -> bytes:
    """Sign a comment-free ZIP as the model-file format says: comment = prefix + sha256(body)."""
    assert body[-22:-18] == b"PK\x05\x06" and body[-2:] == b"\x00\x00"
    comment = b"viscoarm-sha256:" + hashlib.sha256(body).hexdigest().encode("ascii")
    return body[:-2] + len(comment).to_bytes(2, "little") + comment


def _members(data: bytes) -> dict:
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def _zip(members: dict) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, arr in members.items():
            with zf.open(zipfile.ZipInfo(name + ".npy", (1980, 1, 1, 0, 0, 0)), "w") as fh:
                np.lib.format.write_array(fh, np.asanyarray(arr), allow_pickle=False)
    return buf.getvalue()


def _with_meta(data: bytes, **changes) -> bytes:
    m = _members(data)
    meta = json.loads(str(m["meta"]))
    meta.update(changes)
    m["meta"] = np.array(json.dumps(meta))
    return _sign(_zip(m))


@pytest.fixture
def files(tmp_path) -> dict:
    """Name -> path of every malformed input file (and a few good ones) in ``tmp_path/in``."""
    d = tmp_path / "in"
    d.mkdir()
    out = {"dir": d, "missing": d / "missing.csv", "missing_toml": d / "missing.toml"}
    for name, text in TEXT_FILES.items():
        p = d / (name + EXTENSIONS[name.split("_")[0]])
        p.write_text(text)
        out[name] = p
    for name, ext in (("garbage", ".bin"), ("garbage_csv", ".csv"), ("garbage_toml", ".toml"),
                      ("garbage_npz", ".npz")):
        out[name] = d / (name + ext)
        out[name].write_bytes(GARBAGE)
    out["empty_csv"] = d / "empty.csv"
    out["empty_csv"].write_bytes(b"")
    out["empty_toml"] = d / "empty.toml"
    out["empty_toml"].write_bytes(b"")
    out["a_file"] = d / "a_file"
    out["a_file"].write_text("not a folder\n")
    good = model_bytes()
    models = {"model_ok": good,
              "model_truncated": good[:len(good) // 2],
              "model_bitflip": good[:1000] + bytes([good[1000] ^ 0x10]) + good[1001:],
              "model_wrong_version": _with_meta(good, version=99),
              "model_wrong_format": _with_meta(good, format="something-else"),
              "model_unsigned": _unsign(good),
              "model_empty": b""}
    for name, data in models.items():
        out[name] = d / (name + ".npz")
        out[name].write_bytes(data)
    # perturbation logs with bad sidecars (the CSV itself is fine)
    good_log = LOG_COLS + "\n" + "".join(
        f"{0.01 * i:.2f}," + ",".join(f"{math.sin(i * (k + 1)):.4f}" for k in range(8)) + "\n"
        for i in range(40))
    for name, side in (("log_bad_sidecar", "{not json"),
                       ("log_sidecar_not_pd", '{"inertia": [[1, 2], [2, 1]]}'),
                       ("log_sidecar_posture", '{"inertia": [[1, 0], [0, 1]], "posture": "up"}'),
                       ("log_sidecar_list", "[1, 2]"),
                       ("log_sidecar_giant", '{"inertia": [[1' + "0" * 5000 + ", 0], [0, 1]]}")):
        out[name] = d / (name + ".csv")
        out[name].write_text(good_log)
        out[name].with_suffix(".json").write_text(side)
    return out


# ================================================================================ 1. every command
@pytest.mark.parametrize("path", EXPECTED, ids=[" ".join(p) for p in EXPECTED])
def test_every_expected_command_helps_and_rejects_unknown_options(capfd, path):
    need(path)
    code, out, err = call(capfd, [*path, "--help"])
    assert code == 0 and "Usage:" in out and not err
    assert_error(*call(capfd, [*path, "--no-such-option"]), "no such option")


@pytest.mark.parametrize("argv,words", [(["no-such-command"], ["no such command"]),
                                        (["viscoelasticity", "no-such-command"],
                                         ["no such command"]),
                                        (["--no-such-option"], ["no such option"]),
                                        ([], ["expected a command"]),
                                        (["viscoelasticity"], ["expected a command"])])
def test_unknown_commands_are_one_line_errors(capfd, argv, words):
    assert_error(*call(capfd, argv), *words)


def test_every_registered_command_is_covered():
    """A new command must be added to EXPECTED (and given its cases below)."""
    assert sorted(COMMANDS) == sorted(p for p in EXPECTED if p in COMMANDS), sorted(COMMANDS)


def _typed_option_cases():
    """(command path, argv) for every option whose type click checks, with a value it must refuse."""
    cases = []
    for path in EXPECTED:
        cmd = COMMANDS.get(path)
        if cmd is None:
            continue
        for p in cmd.params:
            if not isinstance(p, click.Option) or p.name == "help":
                continue
            flag = max(p.opts, key=len)
            n = p.nargs if p.nargs > 0 else 1
            t = p.type
            if p.is_flag:
                cases.append((path, flag, [f"{flag}=yes"]))
                continue
            if isinstance(t, click.Choice):
                cases.append((path, flag, [flag, "no-such-choice"] + ["x"] * (n - 1)))
            elif isinstance(t, (click.types.IntParamType, click.types.FloatParamType)):
                cases.append((path, flag, [flag, "not-a-number"] + ["1"] * (n - 1)))
                lo, hi = getattr(t, "min", None), getattr(t, "max", None)    # IntRange, FloatRange
                if lo is not None:
                    cases.append((path, flag, [flag, str(lo - 1)] + ["1"] * (n - 1)))
                if hi is not None:
                    cases.append((path, flag, [flag, str(hi + 1)] + ["1"] * (n - 1)))
            if n > 1:     # too few values for a multi-value option
                cases.append((path, flag, [flag, "1"]))
    return cases


TYPED = _typed_option_cases()


@pytest.mark.parametrize("path,flag,argv", TYPED,
                         ids=[f"{' '.join(c[0])} {' '.join(c[2])}" for c in TYPED])
def test_typed_option_refuses_a_wrong_value(capfd, tripwire, path, flag, argv):
    code, out, err = call(capfd, [*path, *argv])
    assert_error(code, out, err)
    assert flag in err or "requires" in err or "not take a value" in err, err


def test_commands_with_required_options_say_what_is_missing(capfd, tripwire):
    for path, cmd in COMMANDS.items():
        required = [p for p in cmd.params if getattr(p, "required", False)]
        if required:
            assert_error(*call(capfd, list(path)), "missing")


#: Arguments that make each command runnable, so that the fuzzed option is what gets checked.
BASE_ARGS = {("analyze",): [], ("run",): [], ("train",): ["--out", "{tmp}/m.npz"],
             ("simulate",): ["--pd", "--out", "{tmp}/run"], ("montecarlo",): ["--n", "1"],
             ("device-sim",): ["--port", "0"], ("bench",): [], ("reproduce",): ["--out", "{tmp}/r"],
             ("viscoelasticity", "list"): [], ("viscoelasticity", "show"): ["shadmehr1994"],
             ("viscoelasticity", "scale"): ["shadmehr1994"],
             ("viscoelasticity", "estimate"): ["{tmp}/log.csv"],
             ("viscoelasticity", "simulate-perturbation"): ["--out", "{tmp}/p.csv"],
             ("identify",): ["--log", "{tmp}/log.csv", "--out", "{tmp}/my.toml"]}
#: Options that contact other machines (a random address may wait for a network timeout).
NETWORK_OPTIONS = {"--scheduler"}
ALL_OPTIONS = sorted((path, max(p.opts, key=len), p.nargs) for path, cmd in COMMANDS.items()
                     for p in cmd.params if isinstance(p, click.Option) and not p.is_flag
                     and p.name != "help" and max(p.opts, key=len) not in NETWORK_OPTIONS)
#: Command-line text: anything but NUL (exec cannot pass it); "\udcff" is how Python spells an
#: argument byte that is not UTF-8 (surrogateescape), e.g. a Latin-1 file name.
_TEXT = st.one_of(st.text(st.characters(blacklist_characters="\x00"), max_size=30), st.sampled_from(
    ["", "-1", "0", "nan", "inf", "-inf", "1e400", "1,2", "1,2,3", "a,b", " ", "--json", "-",
     "/", ".", "..", "x" * 300, "\udcff.toml", "\udcff", "udp://", "udp://127.0.0.1:0", "paper",
     "none"]))


@FAST
@given(option=st.sampled_from(ALL_OPTIONS or [None]), values=st.lists(_TEXT, min_size=3,
                                                                     max_size=3))
def test_any_text_in_any_option_never_tracebacks(capfd, tripwire, tmp_path, monkeypatch, option,
                                                 values):
    """Any text for any option of any command: a one-line error, a quick exit 0, or the command
    accepts it and reaches its work (the tripwire); never another exception, never a traceback."""
    assume(option is not None)
    path, flag, nargs = option
    monkeypatch.chdir(tmp_path)            # stray relative paths land in the temporary folder
    (tmp_path / "log.csv").write_text(LOG_COLS + "\n" + _log_rows(20))
    base = [a.replace("{tmp}", str(tmp_path)) for a in BASE_ARGS.get(path, [])]
    if flag in base:                       # the fuzzed option replaces the base one
        i = base.index(flag)
        del base[i:i + 2]
    code, out, err = call(capfd, [*path, *base, flag, *values[:max(nargs, 1)]])
    if isinstance(code, str):
        assert code.startswith("reached "), code
    elif code != 0:
        assert_error(code, out, err, exit_code=code)
    assert "Traceback" not in out + err

# ================================================================================ 2. per-command cases
#: (command, arguments, words the message must contain). ``{name}`` is a path from ``files``.
CASES = [
    # --- run
    ("run", ["--seed", "abc"], ["--seed"]),
    ("run", ["--seed", "-1"], ["--seed"]),
    ("run", ["--k", "2"], ["--k", "[0, 1)"]),
    ("run", ["--k", "nan"], ["--k"]),
    ("run", ["--k", "-0.5"], ["--k"]),
    ("run", ["--k", "abc"], ["--k"]),
    ("run", ["--modes", "-1"], ["--modes"]),
    ("run", ["--modes", "9"], ["--modes"]),
    ("run", ["--feedforward", "bogus"], ["--feedforward"]),
    ("run", ["--feedback", "bogus"], ["--feedback"]),
    ("run", ["--trajectory", "{missing}"], ["trajectory", "missing.csv"]),
    ("run", ["--trajectory", "{dir}"], ["--trajectory", "directory"]),
    ("run", ["--trajectory", "{garbage_csv}"], ["trajectory", "utf-8"]),
    ("run", ["--trajectory", "{empty_csv}"], ["trajectory", "empty"]),
    ("run", ["--trajectory", "{traj_missing_col}"], ["header", "theta2"]),
    ("run", ["--trajectory", "{traj_header_only}"], ["at least 5 data rows"]),
    ("run", ["--trajectory", "{traj_nan}"], ["row 11", "theta1", "finite"]),
    ("run", ["--trajectory", "{traj_inf}"], ["row 11", "theta2", "finite"]),
    ("run", ["--trajectory", "{traj_text}"], ["row 11", "theta1", "'abc'"]),
    ("run", ["--trajectory", "{traj_nonmono}"], ["row 11", "column t", "greater"]),
    ("run", ["--trajectory", "{traj_few_rows}"], ["at least 5"]),
    ("run", ["--trajectory", "{traj_limits}"], ["row 11", "theta2", "within"]),
    ("run", ["--trajectory", "{traj_too_fast}"], ["theta1", "speed"]),
    ("run", ["--trajectory", "{traj_huge_field}"], ["field larger"]),
    ("run", ["--trajectory", "{traj_nul}"], ["theta1"]),
    ("run", ["--trajectory", "{traj_in_ms}"], ["column t", "duration"]),
    ("run", ["--trajectory", "{traj_huge_time}"], ["column t", "duration"]),
    ("run", ["--trajectory", "{traj_100s}", "--preset", "{toml_fast_dt}"], ["ticks"]),
    ("run", ["--preset", "nosuch"], ["preset", "nosuch"]),
    ("run", ["--preset", "p" * 300], ["preset"]),
    ("run", ["--preset", "{missing_toml}"], ["parameter file", "missing.toml"]),
    ("run", ["--preset", "{dir}"], ["parameter file"]),
    ("run", ["--preset", "{garbage_toml}"], ["utf-8"]),
    ("run", ["--preset", "{empty_toml}"], ["[arm]"]),
    ("run", ["--preset", "{toml_syntax}"], ["syntax"]),
    ("run", ["--preset", "{toml_wrong_type}"], ["arm.L1", "number", "'long'"]),
    ("run", ["--preset", "{toml_negative_mass}"], ["arm.m_e", "-0.13"]),
    ("run", ["--preset", "{toml_unknown_field}"], ["arm.mass", "unknown"]),
    ("run", ["--preset", "{toml_unknown_top}"], ["colour", "unknown"]),
    ("run", ["--preset", "{toml_nan}"], ["arm.EI2", "finite"]),
    ("run", ["--preset", "{toml_inf}"], ["equipment.Kt", "finite"]),
    ("run", ["--preset", "{toml_bool}"], ["arm.n_modes", "integer"]),
    ("run", ["--preset", "{toml_list_len}"], ["arm.q_min", "2 numbers"]),
    ("run", ["--preset", "{toml_no_base}"], ["missing"]),
    ("run", ["--preset", "{toml_bad_base}"], ["base", "nosuch"]),
    ("run", ["--preset", "{toml_limits}"], ["q_min"]),
    ("run", ["--preset", "{toml_many_modes}"], ["arm.n_modes", "100000"]),
    ("run", ["--preset", "{toml_tiny_dt}"], ["sample_time", "1e-09"]),
    ("run", ["--preset", "{toml_huge_int}"], ["arm.rho1", "401 digits"]),
    ("run", ["--preset", "{toml_giant_int}"], ["toml", "digits"]),
    ("run", ["--preset", "{toml_huge_counts}"], ["equipment.encoder_counts", "2^31"]),
    ("run", ["--feedforward", "svr"], ["--model"]),
    ("run", ["--model", "{model_ok}"], ["--model", "--feedforward svr"]),
    ("run", ["--feedforward", "svr", "--model", "{missing}"], ["model file", "missing.csv"]),
    ("run", ["--feedforward", "svr", "--model", "{dir}"], ["--model", "directory"]),
    ("run", ["--feedforward", "svr", "--model", "{garbage_npz}"], ["not one"]),
    ("run", ["--feedforward", "svr", "--model", "{model_empty}"], ["0 bytes"]),
    ("run", ["--feedforward", "svr", "--model", "{model_truncated}"], ["checksum"]),
    ("run", ["--feedforward", "svr", "--model", "{model_bitflip}"], ["sha-256", "mismatch"]),
    ("run", ["--feedforward", "svr", "--model", "{model_unsigned}"], ["checksum"]),
    ("run", ["--feedforward", "svr", "--model", "{model_wrong_version}"], ["version", "99"]),
    ("run", ["--feedforward", "svr", "--model", "{model_wrong_format}"], ["format"]),
    ("run", ["--out", "{dir}"], ["--out", "folder"]),
    ("run", ["--out", "{a_file}/sub/run"], ["--out", "is a file"]),
    ("run", ["--device", "udp://127.0.0.1:9", "--integrator", "rk4"], ["--integrator",
                                                                        "--device"]),
    ("run", ["--device", "udp://127.0.0.1:9", "--modes", "0"], ["--modes", "--device"]),
    ("run", ["--device", "garbage"], ["device url", "garbage"]),
    ("run", ["--realtime"], ["--device"]),
    ("run", ["--realtime", "--device", "garbage"], ["device url", "garbage"]),
    ("run", ["--realtime", "--device", "udp://127.0.0.1:0"], ["device url"]),
    ("run", ["--realtime", "--device", "http://127.0.0.1:80"], ["device url"]),
    ("run", ["--structure", "bogus"], ["--structure"]),
    ("run", ["--fc-velocity", "abc"], ["--fc-velocity", "cut-off"]),
    ("run", ["--fc-velocity", "0"], ["--fc-velocity", "(0, 50)"]),
    ("run", ["--fc-velocity", "50"], ["--fc-velocity", "(0, 50)"]),
    ("run", ["--fc-velocity", "nan"], ["--fc-velocity"]),
    ("run", ["--fc-velocity", "none"], ["--fc-velocity"]),
    ("run", ["--fc-velocity", "1e400"], ["--fc-velocity"]),
    ("run", ["--fc-diff", "abc"], ["--fc-diff", "'none'"]),
    ("run", ["--fc-diff", "-1"], ["--fc-diff"]),
    ("run", ["--fc-diff", "inf"], ["--fc-diff"]),
    ("run", ["--fc-diff", "60"], ["--fc-diff", "(0, 50)"]),
    ("run", ["--structure", "observer", "--k", "none"], ["--structure", "--k"]),
    ("run", ["--fc-diff", "5", "--k", "none"], ["--fc-diff", "--k"]),
    ("run", ["--key", "{model_ok}"], ["--key", "--device"]),
    ("run", ["--log", "{dir}/x.jsonl"], ["--log", "--device"]),
    ("run", ["--realtime", "--device", "udp://127.0.0.1:9", "--key", "{missing}"],
     ["key file", "missing.csv"]),
    ("run", ["--realtime", "--device", "udp://127.0.0.1:9", "--key", "{empty_csv}"],
     ["key file", "at least 16 bytes"]),
    ("run", ["--realtime", "--device", "udp://127.0.0.1:9", "--log", "{a_file}"],
     ["--log", "never replaced"]),
    ("run", ["--realtime", "--device", "udp://127.0.0.1:9", "--log", "{dir}"],
     ["--log", "directory"]),
    ("run", ["--preset", "{toml_tiny_step}"], ["equipment.max_step", "steps per simulated"]),
    ("run", ["--preset", "{toml_tiny_factor}"], ["equipment.mode_step_factor", "arm.n_modes"]),
    # --- train
    ("train", ["{no_out}"], ["missing option", "--out"]),
    ("train", ["--C", "0"], ["--C", "positive"]),
    ("train", ["--C", "-1"], ["--C"]),
    ("train", ["--C", "nan"], ["--C"]),
    ("train", ["--C", "inf"], ["--C"]),
    ("train", ["--C", "1,2,3"], ["--C"]),
    ("train", ["--C", "abc"], ["--C"]),
    ("train", ["--epsilon", "-1"], ["--epsilon"]),
    ("train", ["--epsilon", "nan"], ["--epsilon"]),
    ("train", ["--gamma", "abc"], ["--gamma"]),
    ("train", ["--gamma", "0"], ["--gamma"]),
    ("train", ["--gamma", "inf"], ["--gamma"]),
    ("train", ["--gamma", "-2"], ["--gamma"]),
    ("train", ["--fc", "0"], ["--fc"]),
    ("train", ["--fc", "nan"], ["--fc"]),
    ("train", ["--seed", "-1"], ["--seed"]),
    ("train", ["--features", "bogus"], ["--features"]),
    ("train", ["--target", "bogus"], ["--target"]),
    ("train", ["--data", "bogus"], ["--data"]),
    ("train", ["--gate", "bogus"], ["--gate"]),
    ("train", ["--features", "mechanical", "--target", "voltage"], ["--features", "mechanical"]),
    ("train", ["--trajectory", "{garbage_csv}"], ["trajectory"]),
    ("train", ["--trajectory", "{traj_nonmono}"], ["row 11"]),
    ("train", ["--preset", "{toml_negative_mass}"], ["arm.m_e"]),
    ("train", ["--out", "{dir}"], ["--out", "folder"]),
    ("train", ["--out", "{a_file}/m.npz"], ["--out", "is a file"]),
    ("train", ["--dataset-out", "{dir}"], ["--dataset-out", "folder"]),
    ("train", ["--dataset-out", "{a_file}/x/ds.csv"], ["--dataset-out", "is a file"]),
    ("train", ["--device", "garbage"], ["device url", "garbage"]),
    ("train", ["--device", "udp://127.0.0.1:0"], ["device url"]),
    ("train", ["--key", "{model_ok}"], ["--key", "--device"]),
    ("train", ["--device", "udp://127.0.0.1:9", "--key", "{missing}"], ["key file"]),
    ("train", ["--device", "udp://127.0.0.1:9", "--key", "{empty_csv}"],
     ["key file", "at least 16 bytes"]),
    # --- simulate
    ("simulate", [], ["exactly one of"]),
    ("simulate", ["--pd", "--voltages", "{volt_nan}"], ["exactly one of"]),
    ("simulate", ["--voltages", "{missing}"], ["voltage file"]),
    ("simulate", ["--voltages", "{dir}"], ["voltage file"]),
    ("simulate", ["--voltages", "{garbage_csv}"], ["voltage file"]),
    ("simulate", ["--voltages", "{empty_csv}"], ["empty"]),
    ("simulate", ["--voltages", "{volt_missing_col}"], ["header", "v2"]),
    ("simulate", ["--voltages", "{volt_nan}"], ["row 2", "v1", "finite"]),
    ("simulate", ["--voltages", "{volt_nonmono}"], ["row 3", "column t"]),
    ("simulate", ["--voltages", "{volt_header_only}"], ["at least 2"]),
    ("simulate", ["--voltages", "{traj_huge_field}"], ["field larger"]),
    ("simulate", ["--voltages", "{volt_huge_time}"], ["column t", "duration"]),
    ("simulate", ["--voltages", "{volt_long}", "--dt", "1e-5"], ["ticks"]),
    ("simulate", ["--voltages", "{volt_nan}", "--kp", "1", "1"], ["--kp"]),
    ("simulate", ["--voltages", "{volt_nan}", "--dt", "nan"], ["--dt"]),
    ("simulate", ["--pd", "--dt", "0.01"], ["--dt"]),
    ("simulate", ["--pd", "--kp", "nan", "1"], ["--kp"]),
    ("simulate", ["--pd", "--kp", "-1", "1"], ["--kp"]),
    ("simulate", ["--pd", "--kd", "1", "inf"], ["--kd"]),
    ("simulate", ["--pd", "--fc", "nan"], ["--fc"]),
    ("simulate", ["--pd", "--fc", "-1"], ["--fc"]),
    ("simulate", ["--pd", "--q0", "nan", "0"], ["--q0"]),
    ("simulate", ["--pd", "--modes", "9"], ["--modes"]),
    ("simulate", ["--pd", "--seed", "-1"], ["--seed"]),
    ("simulate", ["--pd", "--trajectory", "{garbage_csv}"], ["trajectory"]),
    ("simulate", ["--pd", "--trajectory", "{dir}"], ["trajectory"]),
    ("simulate", ["--pd", "--trajectory", "{traj_limits}"], ["theta2"]),
    ("simulate", ["--pd", "--preset", "{toml_syntax}"], ["syntax"]),
    ("simulate", ["--pd", "--out", "{dir}"], ["--out", "folder"]),
    ("simulate", ["--pd", "--out", "{a_file}/run"], ["--out", "is a file"]),
    ("simulate", ["--pd", "--out", "o" * 300], ["--out", "too long"]),
    # --- viscoelasticity
    ("viscoelasticity", ["no-such-command"], ["no such command"]),
    ("viscoelasticity list", ["--json=1"], ["--json"]),
    ("viscoelasticity show", [], ["missing argument"]),
    ("viscoelasticity show", ["nosuch"], ["viscoelasticity entry", "nosuch"]),
    ("viscoelasticity show", ["n" * 300], ["viscoelasticity entry"]),
    ("viscoelasticity show", ["{missing_toml}"], ["viscoelasticity file"]),
    ("viscoelasticity show", ["{dir}"], ["viscoelasticity file"]),
    ("viscoelasticity show", ["{garbage_toml}"], ["utf-8"]),
    ("viscoelasticity show", ["{ve_syntax}"], ["syntax"]),
    ("viscoelasticity show", ["{ve_not_2x2}"], ["R in", "2x2"]),
    ("viscoelasticity show", ["{ve_not_symmetric}"], ["R in", "symmetric"]),
    ("viscoelasticity show", ["{ve_not_pd}"], ["R in", "positive definite", "eigenvalues"]),
    ("viscoelasticity show", ["{ve_nan}"], ["R in", "finite"]),
    ("viscoelasticity show", ["{ve_ragged}"], ["R in"]),
    ("viscoelasticity show", ["{ve_text}"], ["R in"]),
    ("viscoelasticity show", ["{ve_huge_int}"], ["R in"]),
    ("viscoelasticity show", ["{ve_no_citation}"], ["citation"]),
    ("viscoelasticity show", ["{ve_wrong_unit}"], ["R.unit", "kg"]),
    ("viscoelasticity show", ["{ve_unknown_key}"], ["colour"]),
    ("viscoelasticity show", ["{ve_bad_segments}"], ["segments"]),
    ("viscoelasticity scale", ["shadmehr1994", "--q-robot", "abc"], ["--q-robot"]),
    ("viscoelasticity scale", ["shadmehr1994", "--q-robot", "nan,1"], ["--q-robot"]),
    ("viscoelasticity scale", ["shadmehr1994", "--q-robot", "1,2,3"], ["--q-robot"]),
    ("viscoelasticity scale", ["shadmehr1994", "--error", "nan"], ["--error"]),
    ("viscoelasticity scale", ["shadmehr1994", "--error", "-1"], ["--error"]),
    ("viscoelasticity scale", ["shadmehr1994", "--error", "abc"], ["--error"]),
    ("viscoelasticity scale", ["shadmehr1994", "--preset", "{toml_nan}"], ["arm.EI2"]),
    ("viscoelasticity scale", ["{ve_not_pd}"], ["positive definite"]),
    ("viscoelasticity estimate", ["{missing}"], ["perturbation log"]),
    ("viscoelasticity estimate", ["{dir}"], ["directory"]),
    ("viscoelasticity estimate", ["{garbage_csv}"], ["utf-8"]),
    ("viscoelasticity estimate", ["{empty_csv}"], ["empty"]),
    ("viscoelasticity estimate", ["{log_missing_col}"], ["missing column", "dq2"]),
    ("viscoelasticity estimate", ["{log_header_only}"], ["at least 10"]),
    ("viscoelasticity estimate", ["{log_nan}"], ["row 21", "dq1", "finite"]),
    ("viscoelasticity estimate", ["{log_text}"], ["row 6", "dq1", "'x'"]),
    ("viscoelasticity estimate", ["{log_nonmono}"], ["row 21", "column t"]),
    ("viscoelasticity estimate", ["{log_few_rows}"], ["at least 10"]),
    ("viscoelasticity estimate", ["{log_huge_field}"], ["field larger"]),
    ("viscoelasticity estimate", ["{log_not_exciting}", "--inertia", "1,0,1"], ["rank"]),
    ("viscoelasticity estimate", ["{log_not_exciting}"], ["inertia"]),
    ("viscoelasticity estimate", ["{log_huge_values}", "--inertia", "1,0,1"], ["numerical"]),
    ("viscoelasticity estimate", ["{log_huge_values}", "--estimate-inertia"], ["numerical"]),
    ("viscoelasticity estimate", ["{log_bad_sidecar}"], [".json", "json"]),
    ("viscoelasticity estimate", ["{log_sidecar_not_pd}"], ["inertia", "positive definite"]),
    ("viscoelasticity estimate", ["{log_sidecar_posture}"], ["posture"]),
    ("viscoelasticity estimate", ["{log_sidecar_list}"], ["json object"]),
    ("viscoelasticity estimate", ["{log_sidecar_giant}"], [".json"]),
    ("viscoelasticity estimate", ["{log_nan}", "--method", "bogus"], ["--method"]),
    ("viscoelasticity estimate", ["{log_bad_sidecar}", "--inertia", "a,b,c"], ["--inertia"]),
    ("viscoelasticity estimate", ["{log_nan}", "--inertia", "1,2,1"], ["--inertia", "definite"]),
    ("viscoelasticity simulate-perturbation", ["{no_out}"], ["missing option", "--out"]),
    ("viscoelasticity simulate-perturbation", ["--seed", "-1"], ["--seed"]),
    ("viscoelasticity simulate-perturbation", ["--seed", "abc"], ["--seed"]),
    ("viscoelasticity simulate-perturbation", ["--duration", "nan"], ["--duration"]),
    ("viscoelasticity simulate-perturbation", ["--duration", "0"], ["--duration"]),
    ("viscoelasticity simulate-perturbation", ["--duration", "-5"], ["--duration"]),
    ("viscoelasticity simulate-perturbation", ["--duration", "1e9"], ["--duration"]),
    ("viscoelasticity simulate-perturbation", ["--entry", "nosuch"], ["nosuch"]),
    ("viscoelasticity simulate-perturbation", ["--entry", "{ve_not_pd}"], ["positive definite"]),
    ("viscoelasticity simulate-perturbation", ["--out", "{dir}"], ["--out", "directory"]),
    ("viscoelasticity simulate-perturbation", ["--out", "{a_file}/p.csv"], ["--out", "is a file"]),
    # --- device-sim (all fail before serving)
    ("device-sim", [], ["--port"]),
    ("device-sim", ["--port", "-1"], ["--port"]),
    ("device-sim", ["--port", "70000"], ["--port"]),
    ("device-sim", ["--port", "abc"], ["--port"]),
    ("device-sim", ["--port", "0", "--host", "8.8.8.8"], ["loopback"]),
    ("device-sim", ["--port", "0", "--host", "bogus"], ["loopback"]),
    ("device-sim", ["--port", "0", "--fault", "bogus"], ["fault", "bogus"]),
    ("device-sim", ["--port", "0", "--fault", "loss:abc"], ["fault", "abc"]),
    ("device-sim", ["--port", "0", "--fault", "loss:2"], ["fault"]),
    ("device-sim", ["--port", "0", "--fault", ""], ["fault"]),
    ("device-sim", ["--port", "0", "--reset", "bogus"], ["--reset", "bogus"]),
    ("device-sim", ["--port", "0", "--reset", ""], ["--reset"]),
    ("device-sim", ["--port", "0", "--watchdog", "nan"], ["--watchdog"]),
    ("device-sim", ["--port", "0", "--watchdog", "-1"], ["--watchdog"]),
    ("device-sim", ["--port", "0", "--duration", "-1"], ["--duration"]),
    ("device-sim", ["--port", "0", "--duration", "nan"], ["--duration"]),
    ("device-sim", ["--port", "0", "--clock", "bogus"], ["--clock"]),
    ("device-sim", ["--port", "0", "--seed", "-1"], ["--seed"]),
    ("device-sim", ["--port", "0", "--preset", "{toml_syntax}"], ["syntax"]),
    ("device-sim", ["--port", "0", "--preset", "{toml_many_modes}"], ["n_modes"]),
    ("device-sim", ["--port", "0", "--key", "{missing}"], ["key file"]),
    ("device-sim", ["--port", "0", "--key", "{empty_csv}"], ["key file", "at least 16 bytes"]),
    ("device-sim", ["--port", "0", "--preset", "{toml_tiny_step}"], ["equipment.max_step"]),
    # --- montecarlo
    ("montecarlo", [], ["--n"]),
    ("montecarlo", ["--n", "0"], ["--n"]),
    ("montecarlo", ["--n", "abc"], ["--n"]),
    ("montecarlo", ["--n", "1", "--controller", "bogus"], ["--controller", "bogus"]),
    ("montecarlo", ["--n", "1", "--controller", "pd+pd"], ["--controller"]),
    ("montecarlo", ["--n", "1", "--controller", ""], ["--controller"]),
    ("montecarlo", ["--n", "1", "--controller", "viscoelastic+svr"], ["--model"]),
    ("montecarlo", ["--n", "1", "--controller", "full", "--model", "{garbage_npz}"], ["not one"]),
    ("montecarlo", ["--n", "1", "--controller", "full", "--model", "{model_bitflip}"],
     ["mismatch"]),
    ("montecarlo", ["--n", "1", "--controller", "full", "--model", "{missing}"], ["model file"]),
    ("montecarlo", ["--n", "1", "--config", "{missing_toml}"], ["config"]),
    ("montecarlo", ["--n", "1", "--config", "{dir}"], ["--config"]),
    ("montecarlo", ["--n", "1", "--config", "{garbage_toml}"], ["config"]),
    ("montecarlo", ["--n", "1", "--config", "{mc_syntax}"], ["syntax"]),
    ("montecarlo", ["--n", "1", "--config", "{mc_unknown_table}"], ["colour"]),
    ("montecarlo", ["--n", "1", "--config", "{mc_unknown_field}"], ["arm.nosuch"]),
    ("montecarlo", ["--n", "1", "--config", "{mc_bad_dist}"], ["bogus"]),
    ("montecarlo", ["--n", "1", "--config", "{mc_negative_std}"], ["rel_std"]),
    ("montecarlo", ["--n", "1", "--config", "{mc_nan_divergence}"], ["divergence"]),
    ("montecarlo", ["--n", "1", "--config", "{mc_bad_preset}"], ["nosuch"]),
    ("montecarlo", ["--n", "1", "--config", "{mc_k_out_of_range}"], ["k"]),
    ("montecarlo", ["--n", "1", "--config", "{mc_bad_structure}"], ["structure"]),
    ("montecarlo", ["--n", "1", "--config", "{mc_many_modes}"], ["n_modes"]),
    ("montecarlo", ["--n", "1", "--seed", "-1"], ["--seed"]),
    ("montecarlo", ["--n", "1", "--workers", "0"], ["--workers"]),
    ("montecarlo", ["--n", "1", "--chunk-size", "0"], ["--chunk-size"]),
    ("montecarlo", ["--n", "1", "--out", "{dir}/x.txt"], ["--out"]),
    ("montecarlo", ["--n", "1", "--out", "{a_file}/x.json"], ["--out"]),
    # --- bench
    ("bench", ["--repeats", "0"], ["--repeats"]),
    ("bench", ["--only", "bogus"], ["--only", "bogus"]),
    ("bench", ["--only", ""], ["--only"]),
    ("bench", ["--out", "{dir}"], ["--out"]),
    ("bench", ["--out", "{a_file}/b.json"], ["--out"]),
    ("montecarlo", ["--n", "1", "--scheduler", "garbage"], ["scheduler", "garbage"]),
    ("montecarlo", ["--n", "1", "--workers", "100000"], ["--workers"]),
    # --- reproduce (skipped until registered)
    ("reproduce", ["--out", "{a_file}"], ["--out", "file"]),
    ("reproduce", ["--out", "{a_file}/report"], ["--out"]),
    ("reproduce", ["--seed", "-1"], ["--seed"]),
    ("reproduce", ["--seed", "abc"], ["--seed"]),
    ("reproduce", ["--preset", "nosuch"], ["preset", "nosuch"]),
    ("reproduce", ["--preset", "{toml_syntax}"], ["syntax"]),
    ("reproduce", ["--preset", "{toml_many_modes}"], ["n_modes"]),
    ("reproduce", ["--jobs", "0"], ["jobs"]),
    ("reproduce", ["--jobs", "-5"], ["jobs"]),
    ("reproduce", ["--jobs", "abc"], ["--jobs"]),
    ("reproduce", ["--jobs", "100000"], ["jobs"]),
    ("reproduce", ["--scheduler", "garbage"], ["scheduler", "garbage"]),
    ("reproduce", ["--viscoelasticity", "nosuch"], ["nosuch"]),
    ("reproduce", ["--viscoelasticity", "{ve_not_pd}"], ["positive definite"]),
    ("reproduce", ["--viscoelasticity", "{garbage_toml}"], ["utf-8"]),
    ("reproduce", ["--trajectory", "{missing}"], ["trajectory"]),
    ("reproduce", ["--device", "garbage"], ["device url", "garbage"]),
    ("reproduce", ["--device", "udp://127.0.0.1:70000"], ["device url"]),
    ("reproduce", ["--device", "udp://127.0.0.1:9", "--jobs", "2"], ["jobs", "--device"]),
    ("reproduce", ["--device", "udp://127.0.0.1:9", "--scheduler", "tcp://x:1"],
     ["scheduler", "--device"]),
    ("reproduce", ["--device", "udp://127.0.0.1:9", "--integrator", "ros2"],
     ["integrator", "--device"]),
    ("reproduce", ["--key", "{model_ok}"], ["--key", "--device"]),
    ("reproduce", ["--device", "udp://127.0.0.1:9", "--key", "{missing}"], ["key file"]),
    ("reproduce", ["--trajectory", "{garbage_csv}"], ["trajectory"]),
    ("run", ["--animate", "{dir}"], ["--animate", "folder"]),
    ("run", ["--animate", "{dir}/arm.png"], ["--animate", ".gif or .mp4"]),
    ("run", ["--animate", "{dir}/arm"], ["--animate", ".gif or .mp4"]),
    ("run", ["--animate", "{a_file}/arm.gif"], ["--animate", "is a file"]),
    ("run", ["--feedback", "lqr", "--k", "2"], ["--k"]),
    # --- analyze
    ("analyze", ["--k", "2"], ["--k", "[0, 1)"]),
    ("analyze", ["--k", "abc"], ["--k"]),
    ("analyze", ["--posture", "1"], ["--posture", "theta1,theta2"]),
    ("analyze", ["--posture", "1,nan"], ["--posture"]),
    ("analyze", ["--posture", "a,b"], ["--posture"]),
    ("analyze", ["--posture", "100,100"], ["posture", "joint limits"]),
    ("analyze", ["--feedback", "bogus"], ["--feedback"]),
    ("analyze", ["--modes", "9"], ["--modes"]),
    ("analyze", ["--preset", "no-such-preset"], ["preset"]),
    ("analyze", ["--preset", "{garbage_toml}"], ["toml"]),
    ("analyze", ["--out", "{a_file}/x"], ["--out", "is a file"]),
    ("analyze", ["--out", "{a_file}"], ["--out", "is a file"]),
    ("reproduce", ["--trajectory", "{traj_nonmono}"], ["row 11", "column t"]),
    ("reproduce", ["--trajectory", "{traj_huge_time}"], ["duration"]),
    # --- identify
    ("identify", ["{no_out}", "--log", "{tick_short}"], ["missing option", "--out"]),
    ("identify", [], ["--device", "--log", "neither"]),
    ("identify", ["--device", "udp://127.0.0.1:9", "--log", "{tick_short}"], ["both"]),
    ("identify", ["--log", "{missing}"], ["--log", "missing.csv"]),
    ("identify", ["--log", "{dir}"], ["--log", "directory"]),
    ("identify", ["--log", "{garbage_csv}"], ["garbage_csv"]),
    ("identify", ["--log", "{empty_csv}"], ["empty"]),
    ("identify", ["--log", "{garbage_npz}"], ["--log", ".jsonl", ".csv"]),
    ("identify", ["--log", "{tick_not_json}"], ["tick_not_json.jsonl", "header"]),
    ("identify", ["--log", "{tick_no_fields}"], ["tick_no_fields.jsonl", "t"]),
    ("identify", ["--log", "{tick_short}"], ["too short"]),
    ("identify", ["--log", "{tick_short}", "--log", "{tick_short}"], ["too short"]),
    ("identify", ["--log", "{tick_still}"], ["joint 2", "excitation"]),
    ("identify", ["--log", "{tick_counts}"], ["counts per revolution", "(16384, 4096)",
                                               "(1024, 4096)"]),
    ("identify", ["--log", "{tick_dt}"], ["sample time", "0.01", "0.02"]),
    ("identify", ["--log", "{tick_short}", "--out", "{dir}"], ["--out", "folder"]),
    ("identify", ["--log", "{tick_short}", "--out", "{dir}/x.txt"], ["--out", ".toml"]),
    ("identify", ["--log", "{tick_short}", "--out", "{a_file}/x.toml"], ["--out", "is a file"]),
    ("identify", ["--log", "{tick_short}", "--montecarlo", "{dir}"], ["--montecarlo", "folder"]),
    ("identify", ["--log", "{tick_short}", "--montecarlo", "{dir}/mc.csv"],
     ["--montecarlo", ".toml"]),
    ("identify", ["--log", "{tick_short}", "--preset", "{toml_syntax}"], ["syntax"]),
    ("identify", ["--log", "{tick_short}", "--preset", "nosuch"], ["preset", "nosuch"]),
    ("identify", ["--log", "{tick_short}", "--seed", "-1"], ["--seed"]),
    ("identify", ["--device", "garbage"], ["device url", "garbage"]),
    ("identify", ["--device", "udp://127.0.0.1:0"], ["device url"]),
    ("identify", ["--device", "http://127.0.0.1:80"], ["device url"]),
]
#: The --out each command writes when a case gives none (so "no half-written output" is checked).
DEFAULT_OUT = {"analyze": "analysis", "train": "m.npz", "simulate": "run", "run": "run",
               "identify": "my.toml",
               "viscoelasticity simulate-perturbation": "p.csv", "montecarlo": "study.json",
               "bench": "bench.json", "reproduce": "report"}
SENTINEL = "SENTINEL: must survive a failing command\n"
#: Commands whose --out is a folder
FOLDER_OUT = {"reproduce", "analyze"}


def _fill(arg: str, files: dict) -> str:
    return arg.format(**{k: str(v) for k, v in files.items()}) if "{" in arg else arg


def _tree(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.mark.parametrize("existing", [False, True], ids=["out-absent", "out-exists"])
@pytest.mark.parametrize("command,args,words", CASES,
                         ids=[f"{c} {' '.join(a)}" for c, a, _ in CASES])
def test_bad_input_one_line_exit_2_nothing_written(capfd, tripwire, files, tmp_path, existing,
                                                   command, args, words):
    path = tuple(command.split())
    if path not in COMMANDS and not (len(path) == 1 and path[0] in _group.commands):
        need(path)
    argv = [*path, *(_fill(a, files) for a in args if a != "{no_out}")]
    outdir = tmp_path / "out"
    outdir.mkdir()
    cmd = COMMANDS.get(path)
    if cmd is not None and any("--out" in p.opts for p in cmd.params) and not (
            {"--out", "{no_out}"} & set(args)):
        argv += ["--out", str(outdir / DEFAULT_OUT[command])]
    if existing:    # every file a command could write, present before the failing call
        for name in DEFAULT_OUT.values():
            for ext in ("", ".csv", ".json", ".npz"):
                if command in FOLDER_OUT and name == DEFAULT_OUT[command] and not ext:
                    (outdir / name).mkdir()           # these commands write a folder
                    (outdir / name / "results.json").write_text(SENTINEL)
                else:
                    (outdir / (name + ext)).write_text(SENTINEL)
    before = _tree(outdir)
    t0 = time.perf_counter()
    code, out, err = call(capfd, argv)
    elapsed = time.perf_counter() - t0
    assert_error(code, out, err, *words)
    assert _tree(outdir) == before, "a failing command changed or left files in --out's folder"
    assert elapsed < 20.0, f"bad input took {elapsed:.1f} s to be refused"


# ================================================================================ 3. file fuzz
@FAST
@given(data=st.binary(max_size=400))
def test_random_bytes_in_every_file_option(capfd, tripwire, tmp_path, data):
    """Random bytes as every input file of every command: exit 2 and one line, no traceback."""
    d = tmp_path / "fuzz"
    d.mkdir(exist_ok=True)
    f = d / "input.toml"          # .toml: viscoelasticity/preset loaders treat it as a file
    f.write_bytes(data)
    csvf = d / "input.csv"
    csvf.write_bytes(data)
    npz = d / "input.npz"
    npz.write_bytes(data)
    jsonl = d / "input.jsonl"
    jsonl.write_bytes(data)
    argvs = [["run", "--trajectory", csvf], ["run", "--preset", f],
             ["run", "--feedforward", "svr", "--model", npz],
             ["train", "--trajectory", csvf, "--out", d / "m.npz"],
             ["simulate", "--voltages", csvf, "--out", d / "run"],
             ["simulate", "--pd", "--trajectory", csvf, "--out", d / "run"],
             ["viscoelasticity", "show", f], ["viscoelasticity", "scale", f],
             ["viscoelasticity", "scale", "shadmehr1994", "--preset", f],
             ["viscoelasticity", "estimate", csvf],
             ["identify", "--log", csvf, "--out", d / "m.toml"],
             ["identify", "--log", jsonl, "--out", d / "m.toml"]]
    if ("montecarlo",) in COMMANDS:
        argvs += [["montecarlo", "--n", "1", "--controller", "full", "--model", npz]]
    if ("device-sim",) in COMMANDS:
        argvs += [["device-sim", "--port", "0", "--preset", f]]
    for argv in argvs:
        code, out, err = call(capfd, argv)
        assert_error(code, out, err)
    assert sorted(p.name for p in d.iterdir()) == ["input.csv", "input.jsonl", "input.npz",
                                                  "input.toml"]


_CELL = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                  st.sampled_from(["", "abc", "1e400", "-1e400", "1e300", "1e-300", "-0", "0x10",
                                   " 1 ", "nan", "inf", '"2"', "\x00", "é", "1_0"]),
                  st.integers(-10, 10).map(str))
MUTATIONS = ("cell", "drop_column", "rename_column", "extra_column", "duplicate_time",
             "time_back", "short_row", "long_row", "blank_line", "bom", "drop_header",
             "duplicate_column", "quote")


def csv_case(columns, min_rows: int):
    """Strategy: (valid, text) -- a valid CSV of ``columns`` (smooth signals, increasing time)
    with 0-2 mutations from :data:`MUTATIONS`; ``valid`` is True when unmutated and long enough."""
    return st.tuples(st.permutations(list(columns)), st.integers(0, 30),
                     st.floats(0.005, 0.05),
                     st.lists(st.tuples(st.sampled_from(MUTATIONS), st.integers(0, 10**6), _CELL),
                              max_size=2),
                     st.just(min_rows))


def render_case(case, value):
    """The text of a :func:`csv_case` draw; ``value(column, t)`` gives a valid cell value."""
    header, n, dt, mutations, min_rows = case
    header = list(header)
    rows = [[repr(round(i * dt, 9)) if c == "t" else repr(value(c, i * dt)) for c in header]
            for i in range(n)]
    prefix = ""
    for kind, pos, cell in mutations:
        if not header:
            break
        j = pos % len(header)
        i = pos % max(len(rows), 1)
        if kind == "cell" and rows and j < len(rows[i]):
            rows[i][j] = cell
        elif kind == "drop_column":
            del header[j]
            for r in rows:
                if j < len(r):
                    del r[j]
        elif kind == "rename_column":
            header[j] = header[j].upper() + "x"
        elif kind == "extra_column":
            header.append("extra")
            for r in rows:
                r.append(cell.replace(",", ";"))
        elif kind == "duplicate_time" and rows and "t" in header:
            rows.insert(i, list(rows[i]))
        elif kind == "time_back" and len(rows) > 1 and "t" in header:
            k = header.index("t")
            if k < min(len(rows[i]), len(rows[i - 1])):
                rows[i][k], rows[i - 1][k] = rows[i - 1][k], rows[i][k]
        elif kind == "short_row" and rows:
            rows[i] = rows[i][:-1]
        elif kind == "long_row" and rows:
            rows[i] = rows[i] + ["1"]
        elif kind == "blank_line" and rows:
            rows.insert(i, [])
        elif kind == "bom":
            prefix = "\ufeff"
        elif kind == "drop_header":
            header = []
        elif kind == "duplicate_column":
            header.append(header[j])
            for r in rows:
                r.append(r[j] if j < len(r) else "0")
        elif kind == "quote" and rows and j < len(rows[i]):
            rows[i][j] = '"' + rows[i][j]
    text = prefix + "\n".join([",".join(header)] + [",".join(r) for r in rows]) + "\n"
    return (not mutations and n >= min_rows), text


def _traj_value(c, t):
    return 0.5 + 0.1 * math.sin(2 * t) if c == "theta1" else 1.5 + 0.1 * math.cos(3 * t)


@FAST
@given(case=csv_case(("t", "theta1", "theta2"), 5))
def test_trajectory_csv_fuzz(capfd, tripwire, tmp_path, case):
    """Malformed trajectory CSVs: a valid Trajectory or an InputFileError, and the same verdict
    through ``viscoarm run --trajectory`` (exit 2, or the run is reached for a valid file)."""
    from viscoarm.trajectories import load_trajectory_csv
    valid, text = render_case(case, _traj_value)
    f = tmp_path / "traj.csv"
    f.write_text(text)
    traj = assert_loader_ok(load_trajectory_csv, f, P)
    if valid:
        assert traj is not None, "a valid trajectory file was refused"
    if traj is not None:      # what the loader promises: finite, on the grid, within the limits
        assert np.all(np.isfinite(traj.q)) and np.all(np.isfinite(traj.qd))
        np.testing.assert_allclose(np.diff(traj.t), P.sample_time, rtol=1e-9)
        assert np.all(traj.q >= np.array(P.arm.q_min) - 1e-6)
        assert np.all(traj.q <= np.array(P.arm.q_max) + 1e-6)
    code, out, err = call(capfd, ["run", "--trajectory", f])
    if traj is None:
        assert_error(code, out, err, "trajectory")
    else:
        assert code == "reached viscoarm.loop.engine.simulate", (code, err)


@FAST
@given(case=csv_case(("t", "v1", "v2"), 2))
def test_voltage_profile_fuzz(tmp_path, case):
    from viscoarm.cli.simulate import load_voltage_profile
    valid, text = render_case(case, lambda c, t: math.sin(5 * t) * (1 if c == "v1" else -2))
    f = tmp_path / "volts.csv"
    f.write_text(text)
    res = assert_loader_ok(load_voltage_profile, f)
    if valid:
        assert res is not None, "a valid voltage profile was refused"
    if res is not None:
        t, v, _ = res
        assert t[0] == 0 and np.all(np.diff(t) > 0) and np.all(np.isfinite(v))


LOG_NAMES = tuple(LOG_COLS.split(","))


def _log_value(c, t):
    k = LOG_NAMES.index(c)
    return 0.01 * math.sin((k + 1) * 7.0 * t + k)


@FAST
@given(case=csv_case(LOG_NAMES, 10), method=st.sampled_from(["ls", "kf", "ud"]),
       options=st.sampled_from([["--inertia", "0.1,0.01,0.05"], ["--estimate-inertia"],
                                ["--inertia", "0.1,0.01,0.05", "--intercept"]]))
def test_perturbation_log_fuzz(capfd, tmp_path, case, method, options):
    """Malformed and extreme perturbation logs through read_log and ``viscoelasticity estimate``
    (which runs the estimator: fast): exit 0 with an estimate, or exit 2 with one line."""
    from viscoarm.human import read_log
    valid, text = render_case(case, _log_value)
    f = tmp_path / "log.csv"
    f.write_text(text)
    log = assert_loader_ok(read_log, f)
    if valid:
        assert log is not None, "a valid perturbation log was refused"
    if log is not None:
        assert np.all(np.diff(log.t) > 0) and log.n_samples >= 10
        assert np.all(np.isfinite(log.dq)) and np.all(np.isfinite(log.dtau))
    code, out, err = call(capfd, ["viscoelasticity", "estimate", f, "--method", method, *options])
    if log is None or code != 0:
        assert_error(code, out, err)
    else:
        assert "Traceback" not in err + out and "R (stiffness)" in out


def _dataset_columns():
    from viscoarm.learning.dataset import CSV_COLUMNS
    return tuple(CSV_COLUMNS)


@FAST
@given(case=csv_case(_dataset_columns(), 2),
       sidecar=st.one_of(st.none(), st.just("{bad"), st.just("[]"),
                         st.just('{"format": "viscoarm-dataset", "version": 7}'),
                         st.just('{"n_samples": "many"}')))
def test_dataset_csv_fuzz(tmp_path, case, sidecar):
    from viscoarm.learning.dataset import load_dataset
    valid, text = render_case(case, lambda c, t: math.sin(3 * t + len(c)))
    f = tmp_path / "ds.csv"
    f.write_text(text)
    side = f.with_suffix(".json")
    if sidecar is None:
        side.unlink(missing_ok=True)
    else:
        side.write_text(sidecar)
    ds = assert_loader_ok(load_dataset, f)
    if valid and sidecar is None:
        assert ds is not None, "a valid dataset file was refused"
    if ds is not None:
        assert np.all(np.diff(ds.t) > 0) and np.all(np.isfinite(ds.table()))


_TOML_VALUE = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**12, 10**12),
    st.sampled_from([0, -1, 1e-300, 1e300, 10**400, True, "text", "", [1.0], [1.0, 2.0],
                     [1.0, 2.0, 3.0], ["a", "b"], [[1.0]], {"x": 1}, [float("nan"), 1.0]]))


def _toml_scalar(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else
                                            "-inf" if v == -math.inf else repr(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_scalar(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_scalar(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def _field_names():
    import dataclasses

    from viscoarm.params.model import ArmParams, EquipmentParams
    return ([("arm", f.name) for f in dataclasses.fields(ArmParams)]
            + [("equipment", f.name) for f in dataclasses.fields(EquipmentParams)]
            + [("arm", "nosuch"), ("equipment", "Kt_typo"), (None, "sample_time"),
               (None, "name"), (None, "base"), (None, "junk")])


@FAST
@given(changes=st.lists(st.tuples(st.sampled_from(_field_names()), _TOML_VALUE), min_size=1,
                        max_size=3),
       with_base=st.booleans())
def test_parameter_file_fuzz(capfd, tripwire, tmp_path, changes, with_base):
    """Wrong types, ranges and unknown fields in a preset file: Params or ParameterError; a
    Params that loads builds the simulated arm and the default reach, or says why not."""
    from viscoarm.equipment.simulated import SimulatedArm
    from viscoarm.trajectories import default_trajectory
    top, secs = {}, {"arm": {}, "equipment": {}}
    if with_base:
        top["base"] = "paper"
    for (sec, name), v in changes:
        (top if sec is None else secs[sec])[name] = v
    text = "".join(f"{k} = {_toml_scalar(v)}\n" for k, v in top.items())
    for sec, kv in secs.items():
        if kv:
            text += f"[{sec}]\n" + "".join(f"{k} = {_toml_scalar(v)}\n" for k, v in kv.items())
    f = tmp_path / "p.toml"
    f.write_text(text)
    params = assert_loader_ok(load_params, f)
    if params is not None:
        assert params.arm.n_modes <= 8 and 1e-5 <= params.sample_time <= 1.0
        assert_loader_ok(SimulatedArm, params)
        assert_loader_ok(default_trajectory, params)
    code, out, err = call(capfd, ["run", "--preset", f])
    if params is None:
        assert_error(code, out, err, "p.toml")
    elif code != "reached viscoarm.loop.engine.simulate":
        assert_error(code, out, err)     # e.g. the default reach outside the file's limits


_MATRIX = st.one_of(
    st.lists(st.lists(st.floats(-50, 50), min_size=2, max_size=2), min_size=2, max_size=2),
    st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=3),
             min_size=0, max_size=3),
    st.tuples(st.floats(0.1, 50), st.floats(-20, 20), st.floats(0.1, 50)).map(
        lambda a: [[a[0], a[1]], [a[1], a[2]]]),
    _TOML_VALUE)


@FAST
@given(R=_MATRIX, D=_MATRIX, posture=st.one_of(_TOML_VALUE, st.just([45.0, 90.0])),
       unit=st.sampled_from(["deg", "rad", "grad", 1]), segments=st.booleans())
def test_viscoelasticity_file_fuzz(capfd, tmp_path, R, D, posture, unit, segments):
    """Matrices of any shape and value: a symmetric positive definite entry or ParameterError;
    ``viscoelasticity show`` (which computes hand stiffness and modes) exits 0 or 2."""
    from viscoarm.human import load_viscoelasticity
    text = (f'citation = "fuzz"\n[posture]\nunit = {_toml_scalar(unit)}\n'
            f"q = {_toml_scalar(posture)}\n[R]\nunit = \"N m/rad\"\nmatrix = {_toml_scalar(R)}\n"
            f"[D]\nunit = \"N m s/rad\"\nmatrix = {_toml_scalar(D)}\n")
    if segments:
        text += ("[segments]\nl1 = 0.33\nl2 = 0.34\nm1 = 1.93\nm2 = 1.52\nI1 = 0.0141\n"
                 "I2 = 0.0188\nlc1 = 0.165\nlc2 = 0.19\n")
    f = tmp_path / "ve.toml"
    f.write_text(text)
    ve = assert_loader_ok(load_viscoelasticity, f)
    if ve is not None:     # independent check of what the loader promises
        for A in (ve.R, ve.D):
            assert A.shape == (2, 2) and np.all(np.isfinite(A))
            assert A[0, 1] == A[1, 0] and np.linalg.eigvalsh(A)[0] > 0
    code, out, err = call(capfd, ["viscoelasticity", "show", f])
    if ve is None:
        assert_error(code, out, err, "ve.toml")
    else:
        assert code == 0 and "Traceback" not in err, err


@FAST
@given(cut=st.integers(0, 20000), pos=st.integers(0, 20000), bit=st.integers(0, 7),
       kind=st.sampled_from(["truncate", "flip", "append", "random"]))
def test_model_file_byte_mutations(capfd, tmp_path, cut, pos, bit, kind):
    """Any truncation, bit flip or appended byte is refused with an InputFileError (checksum)."""
    from viscoarm.learning.modelfile import load_model
    b = model_bytes()
    if kind == "truncate":
        data = b[:cut % len(b)]
    elif kind == "flip":
        i = pos % len(b)
        data = b[:i] + bytes([b[i] ^ (1 << bit)]) + b[i + 1:]
    elif kind == "append":
        data = b + bytes([bit])
    else:
        data = np.random.default_rng(pos).integers(0, 256, cut % 3000, dtype=np.uint8).tobytes()
    f = tmp_path / "m.npz"
    f.write_bytes(data)
    assert assert_loader_ok(load_model, f) is None
    assert_error(*call(capfd, ["run", "--feedforward", "svr", "--model", f]), "m.npz")


def _member_change():
    arrays = st.one_of(
        st.just(None),    # delete the member
        st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=6).map(np.array),
        st.integers(0, 3).map(lambda k: np.zeros((k, 2, 1))),
        st.just(np.array("text")), st.just(np.arange(4, dtype=np.int8)),
        st.just(np.array([[np.nan] * 2] * 16)))
    meta = st.sampled_from([
        {"version": "1"}, {"format": None}, {"hyperparameters": {"C": -1}},
        {"hyperparameters": {"features": "bogus"}}, {"hyperparameters": "x"},
        {"feature_codes": [[0], [1]]}, {"feature_codes": 5}, {"resolved": {"C": [1.0]}},
        {"resolved": None}, {"svr_state": [{}, {}]}, {"svr_state": "x"}, {"y_var": "x"},
        {"meta": {"anything": [1, 2]}}, {"created_with": None}])
    return st.one_of(st.tuples(st.just("array"), st.sampled_from(
        ["link1_support_vectors", "link1_dual_coef", "link1_intercept", "link2_support",
         "link2_n_support", "link2_x_mean", "link1_x_scale", "X_probe", "y_probe", "meta",
         "extra"]), arrays), st.tuples(st.just("meta"), st.just(None), meta))


@FAST
@given(change=_member_change())
def test_model_file_signed_but_inconsistent(change):
    """A correctly signed file with a changed, missing or extra member: a model that still
    reproduces its probe predictions, or an InputFileError naming the file; never another error."""
    from viscoarm.learning.modelfile import model_from_bytes
    what, name, value = change
    if what == "meta":
        data = _with_meta(model_bytes(), **value)
    else:
        m = _members(model_bytes())
        if value is None:
            m.pop(name, None)
        else:
            m[name] = value
        data = _sign(_zip(m))
    model = assert_loader_ok(model_from_bytes, data, name="fuzz.npz")
    if model is not None:
        np.testing.assert_allclose(model.predict(model.X_probe_), model.y_probe_, atol=1e-12)


@FAST
@given(text=st.one_of(
    st.text(max_size=40),
    st.tuples(st.sampled_from(["loss", "delay", "duplicate", "reorder", "glitch", "freeze",
                               "saturate", "LOSS", ""]),
              st.sampled_from(["", ":", ":0", ":-1", ":nan", ":inf", ":1e400", ":0.5", ":abc",
                               ":99999999999"]),
              st.lists(st.sampled_from(["at=1", "at=-1", "at=nan", "joint=3", "joint=x",
                                        "for=0", "until=1", "x=1", "=", ",", "p=2"]),
                       max_size=3)).map(lambda a: a[0] + a[1] + "".join("," + k for k in a[2]))))
def test_fault_spec_fuzz(text):
    """``device-sim --fault`` strings: a FaultSpec or a one-line ParameterError."""
    faults = importlib.import_module("viscoarm.equipment.faults")
    assert_loader_ok(faults.parse_fault, text)


_MC_TABLE = st.dictionaries(
    st.sampled_from(["dist", "std", "rel_std", "sigma", "low", "high", "rel_low", "rel_high",
                     "value", "mean", "junk"]),
    st.one_of(st.sampled_from(["normal", "lognormal", "uniform", "fixed", "bogus"]),
              _TOML_VALUE), max_size=4)


@FAST
@given(study=st.dictionaries(st.sampled_from(["preset", "n_modes", "integrator", "divergence",
                                              "trajectory", "junk"]), _TOML_VALUE, max_size=3),
       fields=st.dictionaries(st.sampled_from(["arm.m_e", "arm.B1", "equipment.Kt",
                                               "arm.n_modes", "arm.nosuch", "equipment.da_bits"]),
                              _MC_TABLE, max_size=2),
       controller=st.dictionaries(st.sampled_from(["k", "structure", "fc_diff", "junk"]),
                                  _TOML_VALUE, max_size=2))
def test_montecarlo_config_fuzz(tmp_path, study, fields, controller):
    """Monte Carlo TOML configurations: a StudyConfig or a one-line ViscoarmError."""
    mc = importlib.import_module("viscoarm.studies.montecarlo")
    text = ""
    for sec, kv in (("study", study), ("controller", controller)):
        if kv:
            text += f"[{sec}]\n" + "".join(f"{k} = {_toml_scalar(v)}\n" for k, v in kv.items())
    for name, kv in fields.items():
        text += f"[{name}]\n" + "".join(f"{k} = {_toml_scalar(v)}\n" for k, v in kv.items())
    f = tmp_path / "mc.toml"
    f.write_text(text)
    cfg = assert_loader_ok(mc.load_config, f)
    if cfg is not None:
        for i in range(2):      # a config that loads can be sampled, or says why not
            assert_loader_ok(mc.sample_plant, P, cfg, 0, i)


# ================================================================================ 4. writers
@pytest.mark.parametrize("make_parents", [True, False])
def test_atomic_writers_leave_old_file_when_the_write_fails(tmp_path, monkeypatch, make_parents):
    """An interrupted write (os.replace fails) leaves the old file and no temporary file (the
    one writer of every output: viscoarm.fileio)."""
    from functools import partial

    from viscoarm.fileio import atomic_write_text
    fn = partial(atomic_write_text, make_parents=make_parents)
    target = tmp_path / "out.csv"
    target.write_text(SENTINEL)

    def broken(src, dst):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError):
        fn(target, "new content\n" * 1000)
    assert target.read_text() == SENTINEL
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


# ================================================================================ 5. UDP packets
def _crc_packet(fmt: str, *fields) -> bytes:
    """Build a packet by the layout of docs/PROTOCOL.md (independent of the codec's encoder)."""
    body = struct.pack(fmt, *fields)
    return body + struct.pack("<I", zlib.crc32(body))


_F64 = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                 st.sampled_from([0.0, -0.0, 1e308, -1e308, 5e-324]))


@settings(max_examples=300, deadline=None)
@given(typ=st.integers(0, 255), flags=st.integers(0, 2**16 - 1), seq=st.integers(0, 2**32 - 1),
       arg=st.integers(0, 2**32 - 1), x0=_F64, x1=_F64,
       c=st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(-2**31, 2**31 - 1)),
       version=st.sampled_from([3, 3, 3, 2, 0, 1, 255]),
       magic=st.sampled_from([b"VARM", b"VARN"]))
def test_codec_decoders_raise_only_packet_error_on_sealed_packets(typ, flags, seq, arg, x0, x1, c,
                                                                  version, magic):
    """Packets with a valid CRC but any header and field values (random bytes rarely get past
    the CRC, these do): decode exactly the fields, or raise PacketError (one line)."""
    udp = importlib.import_module("viscoarm.equipment.packets")
    req = _crc_packet("<4sBBHIIdd", magic, version, typ, flags, seq, arg, x0, x1)
    t = x0
    rep = _crc_packet("<4sBBHIIdii", magic, version, typ, flags, seq, arg, t, *c)
    valid_header = magic == b"VARM" and version == udp.VERSION == 3
    for data, decode, kinds in ((req, udp.decode_request, udp.REQUEST_TYPES),
                                (rep, udp.decode_reply, udp.REPLY_TYPES)):
        try:
            got = decode(data)
        except udp.PacketError as exc:
            assert "\n" not in str(exc)
            assert not (valid_header and typ in kinds), f"valid packet refused: {exc}"
            continue
        assert valid_header and typ in kinds
        assert (got.type, got.seq, got.arg) == (typ, seq, arg)
    for data in (req[:-1], req + b"\x00", req[:5] + bytes([req[5] ^ 1]) + req[6:]):
        for decode in (udp.decode_request, udp.decode_reply):
            with pytest.raises(udp.PacketError):
                decode(data)


@pytest.fixture(scope="module")
def device():
    """A lockstep DeviceServer around a rigid SimulatedArm (in process, loopback port)."""
    ds = importlib.import_module("viscoarm.equipment.device_server")
    from viscoarm.equipment.simulated import SimulatedArm
    arm = SimulatedArm(P.replace(**{"arm.n_modes": 0}), seed=0)
    server = ds.DeviceServer(arm, host="127.0.0.1", port=0, clock="lockstep", watchdog=0.05,
                             max_advance=0.05)
    yield server
    server.close()


_REQUEST = st.one_of(
    st.binary(max_size=64).map(lambda b: ("raw", b)),
    st.tuples(st.just("req"), st.sampled_from([1, 2, 3, 4, 5, 0, 6, 0x7F, 0x81]),
              st.integers(0, 3), st.integers(0, 2**32 - 1), _F64, _F64,
              st.sampled_from([("127.0.0.1", 5000), ("127.0.0.1", 5001)])))


_NEWCOMERS = itertools.count()


@settings(max_examples=40, deadline=None)
@given(ops=st.lists(_REQUEST, min_size=1, max_size=25))
def test_malformed_packets_never_crash_the_device_loop(device, ops):
    """Garbage, unknown types, NaN/inf/huge values, requests from a second host, in any order:
    ``handle`` answers or drops, never raises, and every answer is encodable; afterwards the
    device still says HELLO and accepts a RESET."""
    udp = importlib.import_module("viscoarm.equipment.packets")
    for i, op in enumerate(ops):
        if op[0] == "raw":
            data, addr = op[1], ("127.0.0.1", 5000)
        else:
            _, typ, flags, arg, x0, x1, addr = op
            if typ == udp.REQ_ADVANCE and math.isfinite(x0):
                x0 = device._t + abs(x0) % 0.02        # keep the simulated time short
            data = _crc_packet("<4sBBHIIdd", b"VARM", 2, typ, flags, i, arg, x0, x1)
        rep = device.handle(data, addr)
        assert rep is None or isinstance(rep, udp.Reply)
        if rep is not None:
            udp.decode_reply(udp.encode_reply(rep))
    hello = device.handle(udp.encode_request(udp.Request(udp.REQ_HELLO, 1)), ("127.0.0.1", 5000))
    assert hello is not None and hello.type == udp.REP_HELLO
    time.sleep(device.watchdog)        # whoever owns it now has been silent for its watchdog
    newcomer = ("127.0.0.1", 6000 + next(_NEWCOMERS))       # a socket never seen before
    reset = device.handle(udp.encode_request(udp.Request(udp.REQ_RESET, 2)), newcomer)
    assert reset is not None and reset.type == udp.REP_STATE


def test_garbage_datagrams_do_not_stop_a_serving_device():
    """Over a real loopback socket: 300 malformed datagrams, then a client still connects."""
    ds = importlib.import_module("viscoarm.equipment.device_server")
    udp = importlib.import_module("viscoarm.equipment.packets")
    client = importlib.import_module("viscoarm.equipment.udp")
    from viscoarm.equipment.simulated import SimulatedArm
    arm = SimulatedArm(P.replace(**{"arm.n_modes": 0}), seed=0)
    server = ds.DeviceServer(arm, host="127.0.0.1", port=0, clock="lockstep").start()
    try:
        rng = np.random.default_rng(3)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for k in range(300):
                n = int(rng.integers(0, 80)) if k % 3 else udp.PACKET_SIZE
                s.sendto(rng.integers(0, 256, n, dtype=np.uint8).tobytes(),
                         ("127.0.0.1", server.port))
        dev = client.UdpEquipment(server.url, timeout=0.2, retries=3,
                               counts_per_rev=P.equipment.encoder_counts)
        try:
            reading = dev.reset(q0=(0.5, 1.5), seed=1)
            assert np.all(np.isfinite(reading.counts))
        finally:
            dev.close()
        assert server.stats["malformed"] >= 250
    finally:
        server.stop()
        server.close()


# ================================================================================ 6. real time
def test_realtime_run_without_a_device_is_a_one_line_error(capfd, tmp_path):
    """``run --realtime --device`` (and ``run``, ``train``, ``reproduce --device``) to a port where
    nothing listens: a one-line error, no traceback, and no output or log file claiming a
    run."""
    need(("run",))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:   # a port that is surely free
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "rt"
    url = f"udp://127.0.0.1:{port}"
    for argv in (["run", "--realtime", "--device", url, "--out", out, "--log",
                  tmp_path / "rt.ticks.jsonl"],
                 ["run", "--device", url, "--out", out],
                 ["train", "--device", url, "--out", tmp_path / "m.npz"],
                 ["reproduce", "--device", url, "--quick", "--out", tmp_path / "study"]):
        code, o, err = call(capfd, argv)
        assert isinstance(code, int) and code == 2
        assert_error(code, o, err, f"127.0.0.1:{port}", exit_code=code)
        left = [p for p in tmp_path.rglob("*") if p.is_file()]
        assert [p.name for p in left if p.name != ".viscoarm.lock"] == [], \
            f"files left by a run that never ran: {argv[0]}"



# ================================================================================ 7. identify
def test_identify_refuses_a_device_with_other_counts_per_revolution_before_any_voltage(
        capfd, tmp_path, monkeypatch):
    """A device whose encoders differ from the preset's: one line naming both, exit 2, and the
    device never receives a RESET or a WRITE (nothing is driven)."""
    monkeypatch.setenv("VISCOARM_LOOPBACK_ONLY", "1")
    ds = importlib.import_module("viscoarm.equipment.device_server")
    from viscoarm.equipment.simulated import SimulatedArm

    class Counting(SimulatedArm):
        calls: list = []

        def write(self, volts):
            Counting.calls.append(("write", np.array(volts, float)))
            super().write(volts)

        def reset(self, **kw):
            Counting.calls.append(("reset", None))
            return super().reset(**kw)

    arm = Counting(P.replace(**{"equipment.encoder_counts": (8192, 4096)}), seed=0)
    server = ds.DeviceServer(arm, clock="lockstep").start()
    Counting.calls.clear()                  # what the server did to warm up does not count
    try:
        code, out, err = call(capfd, ["identify", "--device", server.url,
                                      "--out", tmp_path / "my.toml"])
    finally:
        server.stop()
        server.close()
    assert_error(code, out, err, "counts per revolution", "(16384, 4096)", "(8192, 4096)")
    assert [c for c in Counting.calls if c[0] in ("reset", "write")
            and (c[1] is None or np.any(c[1] != 0))] == [], Counting.calls
    assert sorted(p.name for p in tmp_path.iterdir()) == []
