"""The careless and the hostile user: every finding of the attack review, rerun as described.

Each finding ends in a one-line error (exit code 2, or 3 for a safety fault) or is harmless, and
nothing is lost:

1. output paths that are not regular files (a device node, ``/dev/full``, a FIFO, a socket, a
   directory) are refused and stay what they were; a tick log is never replaced;
2. ``reproduce`` removes and replaces only what it wrote: the user's files survive a study;
3. special input files (a symlink to ``/dev/zero``, a FIFO) are refused before they are opened,
   oversized ones (ten million rows) before they are parsed;
4. a second study into a busy folder, an output the operating system refuses and a malformed
   cache entry are one line each, with the previous complete results left in place;
5. an edited number in a cache entry is noticed and the stage recomputed;
6. a second host or socket cannot take over a device, a replayed packet changes nothing, and
   with a shared key a host without it cannot command the arm;
7. absurd but valid-looking inputs are refused: a re-signed model with scaled coefficients, a
   model with too many support vectors, parameter sets whose integration would never finish;
8. the real-time path's logic does not depend on the machine's speed (lockstep device, a
   scripted link for the pre-flight), and a link that cannot hold the period is refused;
9. the ACK of a clipped WRITE carries DA_SATURATED; RESET refuses a q0 outside the joint limits.

"Refused at once" is shown structurally, not by timing (the suite must pass on a loaded
machine): a FIFO opened for reading would block forever and ``/dev/zero`` would be read forever,
so a test that returns shows neither was read; an alarm turns a hang into a failure.
"""
from __future__ import annotations

import errno
import hashlib
import io
import json
import os
import signal
import socket
import stat
import struct
import time
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest

from viscoarm.cli.main import main
from viscoarm.equipment import packets as pk
from viscoarm.equipment.device_server import DeviceServer
from viscoarm.equipment.faults import parse_fault
from viscoarm.equipment.protocol import STATUS_DA_SATURATED
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.equipment.udp import DeviceError, UdpEquipment
from viscoarm.errors import InputFileError, OutputError, ParameterError
from viscoarm.fileio import folder_lock
from viscoarm.params import load_params

P = load_params("paper")
RIGID = P.replace(**{"arm.n_modes": 0})
TRAJ_CSV = "t,theta1,theta2\n" + "".join(f"{0.01 * i:.2f},0.5236,1.5708\n" for i in range(20))


@pytest.fixture(autouse=True)
def _loopback_only(monkeypatch):
    monkeypatch.setenv("VISCOARM_LOOPBACK_ONLY", "1")


@pytest.fixture
def no_hang():
    """Fail (instead of hanging the suite) if the test blocks for 60 s."""
    def boom(signum, frame):   # noqa: ARG001
        raise TimeoutError("blocked: a special file was opened or read")
    old = signal.signal(signal.SIGALRM, boom)
    signal.alarm(60)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def one_line(capsys, argv, exit_code=2, *words):
    """Run the CLI; exactly one stderr line ``viscoarm: error: ...`` with ``words``, no
    traceback; returns the line."""
    capsys.readouterr()
    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert code == exit_code, (code, cap.err)
    assert len(lines) == 1 and lines[0].startswith("viscoarm: error: "), cap.err
    assert "Traceback" not in cap.err + cap.out
    for w in words:
        assert w.lower() in lines[0].lower(), (w, lines[0])
    return lines[0]


def _tree(folder: Path) -> dict:
    out = {}
    for p in sorted(folder.rglob("*")):
        st = os.lstat(p)
        out[str(p.relative_to(folder))] = (stat.S_IFMT(st.st_mode),
                                           p.read_bytes() if stat.S_ISREG(st.st_mode) else None)
    return out


def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


def _socket_file(path: Path) -> tuple[Path, socket.socket]:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.bind(str(path))
    return path, s


def _char_node(path: Path) -> Path:
    """A character device node (the null device's numbers), or a skip when the process may not
    make one (mknod needs root / CAP_MKNOD)."""
    try:
        os.mknod(path, stat.S_IFCHR | 0o600, os.makedev(1, 3))
    except (PermissionError, AttributeError, OSError) as exc:
        pytest.skip(f"cannot make a device node here ({exc.__class__.__name__}: {exc}); needs "
                    f"root or CAP_MKNOD")
    return path


@pytest.fixture
def no_training(monkeypatch):
    """Training would take seconds: a refused --out must stop before it."""
    import viscoarm.studies.training as T

    def reached(*a, **k):
        raise AssertionError("training started although --out is refused")
    monkeypatch.setattr(T, "collect_training_data", reached)


# ============================================================ 1. outputs that are not files
def test_train_out_on_a_device_node_keeps_the_node(tmp_path, capsys, no_training):
    node = _char_node(tmp_path / "node")
    one_line(capsys, ["train", "--out", node], 2, "--out", "character device")
    assert stat.S_ISCHR(os.lstat(node).st_mode)                 # the node stays a node


def test_out_dev_full_is_refused_and_stays_a_device(capsys, no_training):
    full = Path("/dev/full")
    if not full.exists():
        pytest.skip("no /dev/full on this system")
    before = os.lstat(full)
    one_line(capsys, ["train", "--out", full], 2, "--out", "character device")
    after = os.lstat(full)
    assert stat.S_ISCHR(after.st_mode) and after.st_rdev == before.st_rdev


@pytest.mark.parametrize("kind", ["fifo", "socket", "directory", "symlink-to-fifo"])
def test_every_output_option_refuses_special_files(tmp_path, capsys, no_training, kind):
    target = tmp_path / "target.json"
    keep = None
    if kind == "fifo":
        _fifo(target)
    elif kind == "socket":
        _, keep = _socket_file(target)
    elif kind == "directory":
        target.mkdir()
    else:
        _fifo(tmp_path / "pipe")
        target.symlink_to(tmp_path / "pipe")
    try:
        before = _tree(tmp_path)
        for argv in (["train", "--out", target],
                     ["train", "--out", tmp_path / "m.npz", "--dataset-out", target],
                     ["run", "--modes", "0", "--out", target],
                     ["simulate", "--pd", "--out", target],
                     ["montecarlo", "--n", "1", "--out", target],
                     ["bench", "--out", target],
                     ["viscoelasticity", "simulate-perturbation", "--out", target]):
            one_line(capsys, argv, 2, "out", "target.json")
        assert _tree(tmp_path) == before
    finally:
        if keep is not None:
            keep.close()


def test_run_stem_derived_files_are_checked_before_simulating(tmp_path, capsys):
    """``run --out OUT`` writes OUT.csv and OUT.json: a FIFO at OUT.json is refused up front,
    OUT.csv is not written either."""
    _fifo(tmp_path / "r.json")
    one_line(capsys, ["run", "--modes", "0", "--out", tmp_path / "r"], 2, "r.json", "FIFO")
    assert not (tmp_path / "r.csv").exists()
    assert stat.S_ISFIFO(os.lstat(tmp_path / "r.json").st_mode)


def test_tick_log_on_a_special_file_is_refused_before_the_device(tmp_path, capsys):
    log = _fifo(tmp_path / "log.fifo")
    srv = DeviceServer(SimulatedArm(RIGID, seed=1), clock="lockstep").start()
    try:
        one_line(capsys, ["run", "--realtime", "--device", srv.url, "--log", log], 2, "--log",
                 "FIFO")
        assert srv.stats["requests"] == 0
    finally:
        srv.stop()
        srv.close()
    assert stat.S_ISFIFO(os.lstat(log).st_mode)


def test_an_existing_tick_log_is_never_replaced(tmp_path):
    from viscoarm.loop.ticklog import TickLog
    p = tmp_path / "run.ticks.jsonl"
    p.write_text("yesterday's run\n")
    with pytest.raises(OutputError, match="never replaced"):
        TickLog(p, {})
    assert p.read_text() == "yesterday's run\n"


# ============================================================ 2. reproduce keeps the user's files
@pytest.mark.reproduce
def test_reproduce_keeps_the_users_files_and_removes_only_its_own(tmp_path, capsys):
    from viscoarm.report.publication import MANIFEST
    from viscoarm.report.reproduce import reproduce
    out = tmp_path / "study"
    mine = {"models/my_model.npz": b"a model I trained last week",
            "datasets/lab_data.csv": b"t,q\n0,1\n", "runs/my_run.csv": b"t\n0\n",
            "figures/poster.png": b"\x89PNG mine", "notes.json": b"{}"}
    for rel, data in mine.items():
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_bytes(data)
    reproduce(out, quick=True, only=["training"])
    ours = json.loads((out / MANIFEST).read_text())["files"]
    assert any(r.startswith("datasets/training") for r in ours)
    reproduce(out, quick=True, only=["viscoelasticity"])      # training's files are stale now
    for rel, data in mine.items():
        assert (out / rel).read_bytes() == data, rel            # every file of the user's
    assert not any((out / r).exists() for r in ours if r.startswith("datasets/training"))
    assert (out / "figures" / "fig06_viscoelasticity.png").exists()


@pytest.mark.reproduce
def test_reproduce_refuses_to_overwrite_a_file_it_did_not_write(tmp_path, capsys):
    from viscoarm.report.reproduce import reproduce
    out = tmp_path / "study"
    reproduce(out, quick=True, only=["viscoelasticity"])
    fig = out / "figures" / "fig06_viscoelasticity.png"
    # edited in place: the published file is a hard link into the cache, so the cache entry
    # changes too (and is recomputed, with a warning); the figure is the user's now
    fig.write_bytes(b"my own figure under that name")
    (out / "results.json").write_text('{"the user": "edited this"}')
    outside = lambda tree: {k: v for k, v in tree.items()             # noqa: E731
                            if not k.startswith("cache") and k != ".viscoarm.lock"}
    before = outside(_tree(out))
    with pytest.warns(UserWarning, match="changed figures/fig06"), \
            pytest.raises(OutputError, match="did not write"):
        reproduce(out, quick=True, only=["viscoelasticity"])
    assert outside(_tree(out)) == before


# ============================================================ 3. special and huge inputs
def _special_inputs(tmp_path: Path) -> dict:
    zero = tmp_path / "zero.csv"
    zero.symlink_to("/dev/zero")
    return {"zero": zero, "fifo": _fifo(tmp_path / "fifo.csv"),
            "zero_toml": _link(tmp_path / "zero.toml", "/dev/zero"),
            "fifo_toml": _fifo(tmp_path / "fifo.toml"),
            "zero_npz": _link(tmp_path / "zero.npz", "/dev/zero"),
            "fifo_npz": _fifo(tmp_path / "fifo.npz")}


def _link(path: Path, target: str) -> Path:
    path.symlink_to(target)
    return path


@pytest.mark.parametrize("src", ["zero", "fifo"])
def test_special_files_are_refused_by_every_loader(tmp_path, capsys, no_hang, src):
    f = _special_inputs(tmp_path)
    csv, toml, npz = f[src], f[f"{src}_toml"], f[f"{src}_npz"]
    for argv in (["run", "--trajectory", csv], ["train", "--trajectory", csv, "--out",
                                                 tmp_path / "m.npz"],
                 ["simulate", "--voltages", csv, "--out", tmp_path / "o"],
                 ["simulate", "--pd", "--trajectory", csv, "--out", tmp_path / "o"],
                 ["reproduce", "--trajectory", csv, "--out", tmp_path / "r"],
                 ["montecarlo", "--n", "1", "--config", toml],
                 ["run", "--preset", toml], ["viscoelasticity", "show", toml],
                 ["reproduce", "--viscoelasticity", toml, "--out", tmp_path / "r"],
                 ["run", "--feedforward", "svr", "--model", npz],
                 ["viscoelasticity", "estimate", csv]):
        one_line(capsys, argv, 2)
    from viscoarm.human.logfile import read_log
    from viscoarm.learning.dataset import load_dataset
    from viscoarm.learning.modelfile import load_model
    from viscoarm.loop.ticklog import read_ticklog
    from viscoarm.loop.run import Run
    for fn, path in ((load_dataset, csv), (read_log, csv), (read_ticklog, csv),
                     (load_model, npz), (Run.load, csv)):
        with pytest.raises(InputFileError):
            fn(path)
    assert not (tmp_path / "r").exists() and not (tmp_path / "m.npz").exists()


def test_ten_million_rows_are_refused_before_parsing(tmp_path, capsys, monkeypatch):
    """A trajectory of ten million (empty) rows is under the byte limit: the line count refuses
    it, and no row reaches the CSV parser; a sparse 1 GiB file is refused by its size without
    being read."""
    import viscoarm.trajectories as T
    rows = tmp_path / "rows.csv"
    rows.write_bytes(b"t,theta1,theta2\n" + b"\n" * 10_000_000)
    sparse = tmp_path / "sparse.csv"
    with open(sparse, "wb") as fh:
        fh.truncate(1 << 30)

    def parsed(*a, **k):
        raise AssertionError("the CSV parser was reached")
    monkeypatch.setattr(T.csv, "reader", parsed)
    one_line(capsys, ["run", "--trajectory", rows], 2, "lines", "before parsing")
    one_line(capsys, ["run", "--trajectory", sparse], 2, "GiB", "before reading")
    one_line(capsys, ["simulate", "--voltages", rows, "--out", tmp_path / "o"], 2, "lines")


def test_a_file_that_grows_while_read_is_refused(tmp_path, monkeypatch):
    from viscoarm import fileio
    from viscoarm.fileio import inputs
    f = tmp_path / "f.csv"
    f.write_bytes(b"x" * 100)
    real = os.fstat

    class Small:                       # fstat says 10 bytes, the file has 100
        def __init__(self, st):
            self.st_mode, self.st_size = st.st_mode, 10
    monkeypatch.setattr(inputs.os, "fstat", lambda fd: Small(real(fd)))
    with pytest.raises(InputFileError, match="grew while read"):
        fileio.read_input_bytes(f, what="f", kind="CSV", max_bytes=50)


# ============================================================ 4. one line, previous results kept
@pytest.mark.reproduce
def test_second_study_into_a_busy_folder_is_one_line_and_touches_nothing(tmp_path, capsys):
    out = tmp_path / "study"
    out.mkdir()
    (out / "results.json").write_text("the last complete study\n")
    with folder_lock(out):             # a study in progress (another open file: flock conflicts)
        before = _tree(out)
        one_line(capsys, ["reproduce", "--quick", "--out", out], 2, "no other study", "in use")
        assert _tree(out) == before


@pytest.mark.parametrize("err", [errno.EACCES, errno.EROFS, errno.ENOSPC, errno.EDQUOT])
def test_os_errors_on_outputs_are_one_line_and_keep_the_old_file(tmp_path, capsys, monkeypatch,
                                                                 err):
    """Permission, read-only file system, disk full, quota: the write of OUT.csv fails at the
    rename; one line, exit 2, the previous OUT.csv and OUT.json intact, no temporary file."""
    out = tmp_path / "r"
    for ext in (".csv", ".json"):
        out.with_suffix(ext).write_text("previous complete run\n")
    real = os.replace

    def refuse(src, dst):
        if str(dst).startswith(str(tmp_path)):
            raise OSError(err, os.strerror(err))
        return real(src, dst)
    monkeypatch.setattr(os, "replace", refuse)
    one_line(capsys, ["run", "--modes", "0", "--out", out], 2, "run file", os.strerror(err))
    for ext in (".csv", ".json"):
        assert out.with_suffix(ext).read_text() == "previous complete run\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv", "r.json"]


def test_a_name_too_long_is_one_line(tmp_path, capsys):
    one_line(capsys, ["run", "--modes", "0", "--out", tmp_path / ("o" * 300)], 2, "too long")


def test_train_output_refused_after_training_is_one_line(tmp_path, capsys, monkeypatch):
    """The model file cannot be written after training (disk full at that moment): one line,
    exit 2, the previous model kept."""
    import tempfile

    import viscoarm.studies.training as T
    from viscoarm.learning.synthetic import synthetic_dataset
    monkeypatch.setattr(T, "collect_training_data",
                        lambda *a, **k: synthetic_dataset(200, seed=1))
    model = tmp_path / "m.npz"
    model.write_bytes(b"previous model")
    real = tempfile.mkstemp

    def full(*a, dir=None, **k):
        if str(dir).startswith(str(tmp_path)):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(*a, dir=dir, **k)
    monkeypatch.setattr(tempfile, "mkstemp", full)
    one_line(capsys, ["train", "--data", "target", "--out", model], 2, "no space")
    assert model.read_bytes() == b"previous model"


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0,
                    reason="root ignores file permissions")
def test_unwritable_folder_is_refused_before_the_work(tmp_path, capsys, no_training):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        one_line(capsys, ["train", "--out", ro / "m.npz"], 2, "not writable")
        one_line(capsys, ["reproduce", "--quick", "--out", ro / "study"], 2, "--out")
    finally:
        ro.chmod(0o700)


@pytest.fixture(scope="module")
def c_sweep_study(tmp_path_factory):
    """A study of the C-sweep (and its training data) only: (folder, results)."""
    from viscoarm.report.reproduce import reproduce
    out = tmp_path_factory.mktemp("attacks") / "study"
    return out, reproduce(out, quick=True, only=["c_sweep"])


@pytest.mark.reproduce
def test_report_write_failing_keeps_the_last_complete_results(c_sweep_study, tmp_path,
                                                              monkeypatch):
    """Disk full when report.html is written: one line (an OutputError, exit code 2), and the
    last complete results.json and report.html are still there, unchanged."""
    import shutil

    from viscoarm.report.reproduce import reproduce
    src, _ = c_sweep_study
    out = tmp_path / "copy"
    shutil.copytree(src, out)
    (entry,) = (out / "cache").glob("c_sweep-*/entry.json")
    entry.unlink()                                            # the C-sweep runs again
    before = {n: (out / n).read_bytes() for n in ("results.json", "report.html")}
    real = os.replace

    def full(s, d):
        if Path(d).name == "report.html":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(s, d)
    monkeypatch.setattr(os, "replace", full)
    with pytest.raises(OutputError, match="report.html.*No space left") as e:
        reproduce(out, quick=True, only=["c_sweep"])
    assert "\n" not in str(e.value) and e.value.exit_code == 2
    assert {n: (out / n).read_bytes() for n in before} == before
    assert not list(out.glob(".report.html.*"))               # no temporary file left


# ============================================================ 5. cache poisoning
@pytest.mark.reproduce
@pytest.mark.parametrize("poison", ["edited_rmse", "wrong_type_resigned", "escape_path"])
def test_poisoned_cache_entry_is_recomputed_with_a_warning(c_sweep_study, tmp_path, poison):
    import shutil

    from viscoarm.report.cache import entry_digest
    from viscoarm.report.reproduce import StudyWarning, reproduce
    src, clean = c_sweep_study
    out = tmp_path / "copy"
    shutil.copytree(src, out)
    (entry,) = (out / "cache").glob("c_sweep-*/entry.json")
    info = json.loads(entry.read_text())
    true_rmse = info["data"]["rows"][0]["rmse"][0]
    if poison == "edited_rmse":                  # the finding: a better number typed in
        info["data"]["rows"][0]["rmse"][0] = 1e-6
    elif poison == "wrong_type_resigned":        # malformed, its digest recomputed to match
        info["data"]["rows"][0]["rmse"] = "tiny"
        info["digest"] = entry_digest(info)
    else:                                         # a record pointing out of the entry
        info["data"]["figures"][0]["file"] = "../../../../../etc/passwd"
        info["digest"] = entry_digest(info)
    entry.write_text(json.dumps(info))
    with pytest.warns(StudyWarning) as warned:
        res = reproduce(out, quick=True, only=["c_sweep"])
    said = [str(w.message) for w in warned]
    assert len(said) == 1 and said[0].startswith("cache entry c_sweep-") \
        and said[0].endswith("computing the stage again") and "\n" not in said[0], said
    st = {s["id"]: s["status"] for s in res["stages"]}
    assert st["c_sweep"] == "computed" and st["training"] == "cached"
    assert res["table3"][0]["rmse"][0] == true_rmse == clean["table3"][0]["rmse"][0]
    assert json.loads((out / "results.json").read_text())["table3"] == clean["table3"]


def test_the_cli_prints_a_warning_as_one_line():
    from rich.console import Console

    from viscoarm.report.terminal import RichReporter
    buf = io.StringIO()
    RichReporter(Console(file=buf, width=60)).warning("cache entry x-1: changed\nentry.json; "
                                                      "computing the stage again " + "y" * 80)
    lines = buf.getvalue().splitlines()
    assert len(lines) == 1 and lines[0].startswith("viscoarm: warning: cache entry x-1: changed")


# ============================================================ 6. one owner per device
@pytest.fixture
def lockstep_device():
    srv = DeviceServer(SimulatedArm(RIGID, seed=3), clock="lockstep", watchdog=0.05).start()
    yield srv
    srv.stop()
    srv.close()


def _volts_applied(srv) -> set:
    return {(v1, v2) for _, v1, v2 in srv.commands}


def test_a_second_socket_cannot_take_over_a_running_device(lockstep_device):
    srv = lockstep_device
    owner = UdpEquipment(srv.url, timeout=0.5)
    owner.reset(q0=(0.5, 1.5), seed=1)
    owner.write([1.0, 0.5])
    owner.wait_until(0.01)
    intruder = UdpEquipment(srv.url, timeout=0.5)
    with pytest.raises(DeviceError) as e:
        intruder.reset(q0=(0.5, 1.5))
    assert e.value.code == pk.ERR_NOT_OWNER
    with pytest.raises(DeviceError) as e:
        intruder.write([6.0, 6.0])                 # the finding: 6 V held on both motors
    assert e.value.code == pk.ERR_NOT_OWNER
    assert (6.0, 6.0) not in _volts_applied(srv)
    owner.write([0.0, 0.0])                        # the owner still commands the arm
    owner.read()
    owner.close()                                   # RELEASE: now the device is free
    intruder.reset(q0=(0.5, 1.5))
    intruder.close()


def test_ownership_passes_after_the_owners_watchdog(lockstep_device):
    srv = lockstep_device
    owner = UdpEquipment(srv.url, timeout=0.5)
    owner.reset(q0=(0.5, 1.5))
    owner.write([1.0, 0.5])
    other = UdpEquipment(srv.url, timeout=0.5)
    with pytest.raises(DeviceError):
        other.reset(q0=(0.5, 1.5))
    time.sleep(srv.watchdog * 1.5)                 # the owner died: silent for its watchdog
    other.reset(q0=(0.5, 1.5))                     # ... so the outputs are its to command
    with pytest.raises(DeviceError) as e:
        owner.read()
    assert e.value.code == pk.ERR_NOT_OWNER
    other.close()
    owner._sock.close()


def _recv(sock, timeout=2.0) -> bytes:
    import select
    r, _, _ = select.select([sock], [], [], timeout)
    assert r, "no reply"
    return sock.recv(512)


def test_a_replayed_packet_changes_nothing(lockstep_device):
    srv = lockstep_device
    dev = UdpEquipment(srv.url, timeout=0.5)
    dev.reset(q0=(0.5, 1.5))
    captured = pk.encode_request(pk.Request(pk.REQ_WRITE, dev._seq + 1, 0, dev.session, 3.0, 3.0))
    dev._sock.send(captured)                       # as the owner's own request ...
    dev._seq += 1
    rep = pk.decode_reply(_recv(dev._sock))
    assert rep.type == pk.REP_ACK
    dev.write([0.0, 0.0])
    n = len(srv.commands)
    dev._sock.send(captured)                       # ... sent again later: refused
    rep = pk.decode_reply(_recv(dev._sock))
    assert rep.type == pk.REP_ERROR and rep.arg == pk.ERR_REPLAY
    old = pk.encode_request(pk.Request(pk.REQ_WRITE, 10**6, 0, dev.session ^ 1, 3.0, 3.0))
    dev._sock.send(old)                            # a packet of another session: refused
    rep = pk.decode_reply(_recv(dev._sock))
    assert rep.type == pk.REP_ERROR and rep.arg == pk.ERR_SESSION
    assert len(srv.commands) == n and srv.stats["replays"] == 2
    dev.close()


def test_with_a_shared_key_no_other_host_can_command_the_arm(tmp_path):
    key_file = tmp_path / "arm.key"
    key_file.write_text(os.urandom(32).hex() + "\n")
    key = pk.load_key(key_file)
    srv = DeviceServer(SimulatedArm(RIGID, seed=3), clock="lockstep", key=key).start()
    try:
        with pytest.raises(ParameterError, match="key file"):
            UdpEquipment(srv.url, timeout=0.3, slow_timeout=0.3)         # no key
        other = tmp_path / "other.key"
        other.write_text(os.urandom(32).hex())
        with pytest.raises(ParameterError, match="same key"):
            UdpEquipment(srv.url, timeout=0.3, slow_timeout=0.3, key=other)
        dev = UdpEquipment(srv.url, timeout=0.5, key=key_file)
        assert dev.authenticated
        dev.reset(q0=(0.5, 1.5))
        dev.write([1.0, 1.0])
        forged = pk.encode_request(pk.Request(pk.REQ_WRITE, 99, 0, dev.session, 6.0, 6.0))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.settimeout(1.0)
            s.sendto(forged, ("127.0.0.1", srv.port))                    # no MAC
            rep = pk.decode_reply(s.recv(512))
        assert rep.type == pk.REP_ERROR and rep.arg == pk.ERR_AUTH
        assert (6.0, 6.0) not in _volts_applied(srv) and srv.stats["unauthenticated"] >= 3
        dev.close()
    finally:
        srv.stop()
        srv.close()
    with pytest.raises(ParameterError, match="at least 16 bytes"):
        (tmp_path / "short.key").write_text("secret")
        pk.load_key(tmp_path / "short.key")


@pytest.mark.parametrize("version", [1, 2])
def test_old_protocol_version_is_refused_with_a_clear_error(lockstep_device, version):
    srv = lockstep_device
    for typ in (pk.REQ_HELLO, pk.REQ_RESET):      # a version 2 host's RESET changes nothing
        body = struct.pack("<4sBBHIIdd", b"VARM", version, typ, 0, 5, 0, 0.0, 0.0)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.settimeout(1.0)
            s.sendto(body + struct.pack("<I", zlib.crc32(body)), ("127.0.0.1", srv.port))
            data = s.recv(512)
        assert len(data) == 36 and data[4] == version and data[5] == pk.REP_ERROR   # its layout
        assert struct.unpack_from("<II", data, 8) == (5, pk.ERR_VERSION)
    assert srv._owner is None


@pytest.mark.parametrize("version", [1, 2])
def test_an_old_device_is_named_by_the_host(version):
    """A device speaking an older version drops version 3 packets; the host's probe in that
    version gets its answer and the error says so."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as old:
        old.bind(("127.0.0.1", 0))
        old.settimeout(0.05)
        import threading
        stop = threading.Event()

        def serve():
            while not stop.is_set():
                try:
                    data, addr = old.recvfrom(512)
                except (socket.timeout, OSError):
                    continue
                if len(data) == 36 and data[4] == version:           # answers its version only
                    body = struct.pack("<4sBBHIIdii", b"VARM", version, 0x81, 0,
                                       struct.unpack_from("<I", data, 8)[0], 0, 0.05, 16384, 4096)
                    old.sendto(body + struct.pack("<I", zlib.crc32(body)), addr)
        th = threading.Thread(target=serve, daemon=True)
        th.start()
        try:
            with pytest.raises(ParameterError, match=f"version {version} device"):
                UdpEquipment(f"udp://127.0.0.1:{old.getsockname()[1]}", slow_timeout=0.3,
                             retries=0)
        finally:
            stop.set()
            th.join(1.0)


# ============================================================ 7. absurd but valid-looking inputs
def _model_members():
    from viscoarm.learning.modelfile import model_to_bytes
    from viscoarm.learning.svr import SVRFeedforward
    rng = np.random.default_rng(0)
    X = rng.normal(size=(120, 6))
    y = np.column_stack([np.sin(X[:, 0]), np.cos(X[:, 1])])
    data = model_to_bytes(SVRFeedforward(features="paper").fit(X, y), {"note": "attack test"})
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def _signed(members: dict) -> bytes:
    """A model file as save_model makes it (its checksum is no secret: anyone can re-sign)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, arr in members.items():
            with zf.open(zipfile.ZipInfo(name + ".npy", (1980, 1, 1, 0, 0, 0)), "w") as fh:
                np.lib.format.write_array(fh, np.asanyarray(arr), allow_pickle=False)
    body = buf.getvalue()
    comment = b"viscoarm-sha256:" + hashlib.sha256(body).hexdigest().encode()
    return body[:-2] + len(comment).to_bytes(2, "little") + comment


@pytest.mark.parametrize("probe", ["rescaled_probe", "far_probe"])
def test_resigned_model_with_scaled_coefficients_is_refused(tmp_path, capsys, probe):
    """Dual coefficients x 1e6, re-signed; the probe predictions made consistent (the checksum
    and the probe check pass), or the probe rows moved far from the data so that they predict
    little: the output check on the model's own training inputs refuses it."""
    from viscoarm.learning.modelfile import model_from_bytes
    m = _model_members()
    for link in (1, 2):
        m[f"link{link}_dual_coef"] = m[f"link{link}_dual_coef"] * 1e6
    if probe == "far_probe":
        m["X_probe"] = m["X_probe"] + 1e3
    with pytest.raises(InputFileError, match="probe"):
        model_from_bytes(_signed(m), name="x")         # stale probe values: refused anyway
    m["y_probe"] = _predict_unchecked(m)               # ... so the attacker updates them
    f = tmp_path / "scaled.npz"
    f.write_bytes(_signed(m))
    model_from_bytes(f.read_bytes(), name=str(f))      # a self-consistent model file ...
    line = one_line(capsys, ["run", "--feedforward", "svr", "--model", f], 2, "DA range")
    assert "scaled.npz" in line                          # ... refused by the output check


def _predict_unchecked(m: dict) -> np.ndarray:
    """What the members predict at their X_probe, as the attacker computes it: scikit-learn's
    own prediction of the rebuilt model, with the loader's probe check switched off for that
    one call (its tolerance, 1e-12 V, is what makes the stale probe values fail above)."""
    import viscoarm.learning.modelfile as MF
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(MF, "_PROBE_ATOL", np.inf)
        model = MF.model_from_bytes(_signed(m), name="probe")
    return model.predict(m["X_probe"])


def test_a_model_of_too_many_support_vectors_is_refused(tmp_path):
    from viscoarm.learning.modelfile import MAX_SUPPORT_VECTORS, load_model
    m = _model_members()
    S = MAX_SUPPORT_VECTORS + 1
    sv, dc = m["link1_support_vectors"], m["link1_dual_coef"]
    reps = -(-S // sv.shape[0])
    m["link1_support_vectors"] = np.tile(sv, (reps, 1))[:S]
    m["link1_dual_coef"] = np.tile(dc, (1, reps))[:, :S] / reps
    m["link1_support"] = np.arange(S, dtype=np.int32)
    f = tmp_path / "huge.npz"
    f.write_bytes(_signed(m))
    with pytest.raises(InputFileError, match="support vectors: expected at most"):
        load_model(f)
    big = tmp_path / "big.npz"
    with open(big, "wb") as fh:
        fh.truncate(1 << 30)
    with pytest.raises(InputFileError, match="before reading"):
        load_model(big)


@pytest.mark.parametrize("toml, words", [
    ('base = "paper"\n[arm]\nn_modes = 8\n[equipment]\nintegrator = "rk4"\nmax_step = 1e-9\n',
     ["equipment.max_step", "1e-09"]),
    ('base = "paper"\n[equipment]\nexp_max_step = 1e-12\n', ["equipment.exp_max_step", "1e-12"]),
    ('base = "paper"\n[equipment]\nintegrator = "rk4"\nmode_step_factor = 1e-12\n',
     ["equipment.mode_step_factor", "arm.n_modes"])])
def test_parameter_sets_that_never_finish_are_refused(tmp_path, capsys, monkeypatch, toml, words):
    import viscoarm.loop.engine as E

    def reached(*a, **k):
        raise AssertionError("the simulation started")
    monkeypatch.setattr(E, "simulate", reached)
    f = tmp_path / "p.toml"
    f.write_text(toml)
    for argv in (["run", "--preset", f], ["simulate", "--pd", "--preset", f, "--out",
                                           tmp_path / "o"],
                 ["reproduce", "--quick", "--preset", f, "--out", tmp_path / "r"],
                 ["device-sim", "--port", "0", "--preset", f]):
        one_line(capsys, argv, 2, *words, "steps per simulated second")
    from viscoarm.params import load_params as lp
    with pytest.raises(ParameterError, match="integration step"):
        SimulatedArm(lp(f))                        # the API path refuses it too


# ============================================================ 8. real time without the machine's speed
class ScriptedLink:
    """A device for the pre-flight whose round trips are scripted on a simulated clock."""

    lockstep = False
    url = "udp://scripted"

    def __init__(self, clock, rtts):
        self.clock, self.rtts, self.i = clock, list(rtts), 0

    def reset(self, **kw):
        pass

    def read(self):
        self.clock.now += self.rtts[self.i % len(self.rtts)]
        self.i += 1

    def pop_link_events(self):
        return []


@pytest.mark.parametrize("rtts, ok, limit", [
    ([1e-4], True, 3e-3),                          # fast link: the lower bound, 0.3 periods
    ([1e-4] * 250 + [1.5e-3] * 6, True, 4.5e-3),    # rare spikes: 3 x the worst
    ([1e-4] * 200 + [3e-3] * 56, False, None),      # p99 beyond 2.5 ms: refused
    ([2e-3] * 255 + [8e-3], True, 6e-3)])           # one huge spike: the upper bound
def test_preflight_decides_from_the_measurement(rtts, ok, limit):
    from viscoarm.loop.realtime import SimulatedClock, preflight
    clock = SimulatedClock()
    rep = preflight(ScriptedLink(clock, rtts), 0.01, q0=(0.5, 1.5), clock=clock,
                    sleep=clock.sleep, spin=0.0)
    assert rep.ok is ok and (rep.n == 256 if ok else rep.n == 204)   # stops at 4 beyond 2.5 ms
    assert clock.now >= rep.n * 0.0025 - 0.0025            # paced a quarter period apart
    if ok:
        assert rep.stale_limit == pytest.approx(limit, rel=1e-6)
        assert "stale-reply limit" in rep.line() and "needs p99 <= 2.50 ms" in rep.line()
    else:
        assert "expected a link and machine that hold the 10.0 ms period" in rep.refusal()


def test_a_link_too_slow_for_the_period_is_refused_before_any_voltage(tmp_path, capsys):
    """Every reply 5 ms late (device-side delay): whatever the machine's load, p99 > 2.5 ms."""
    srv = DeviceServer(SimulatedArm(RIGID, seed=1), clock="wall",
                       faults=[parse_fault("delay:5,at=0")]).start()
    try:
        one_line(capsys, ["run", "--realtime", "--device", srv.url, "--log",
                          tmp_path / "rt.jsonl"], 2, "hold the 10.0 ms period", "p99")
    finally:
        srv.stop()
        srv.close()
    assert all(c[1:] == (0.0, 0.0) for c in srv.commands)      # not a volt was written
    assert not (tmp_path / "rt.jsonl").exists()


def test_realtime_cli_logic_runs_in_simulated_time(tmp_path, capsys):
    """The CLI real-time run against a lockstep device: no deadline miss, no stale reply, the
    same run twice (the machine's load cannot change it)."""
    runs = []
    for i in range(2):
        srv = DeviceServer(SimulatedArm(RIGID, seed=2), clock="lockstep").start()
        try:
            assert main(["run", "--realtime", "--device", srv.url, "--json", "--seed", "2",
                         "--log", str(tmp_path / f"rt{i}.jsonl")]) == 0
        finally:
            srv.stop()
            srv.close()
        runs.append(json.loads(capsys.readouterr().out))
    assert runs[0]["rmse"] == runs[1]["rmse"] and runs[0]["faults"] == []
    assert runs[0]["preflight"]["lockstep"] and runs[0]["preflight"]["stale_limit_s"] is None


# ============================================================ 9. minor
def test_ack_of_a_clipped_write_says_da_saturated_and_reset_refuses_far_postures(
        lockstep_device):
    dev = UdpEquipment(lockstep_device.url, timeout=0.5)
    dev.reset(q0=(0.5, 1.5))
    dev.write([12.0, 0.0])                         # beyond the 10 V DA range
    assert dev.status & STATUS_DA_SATURATED
    dev.write([1.0, 0.0])
    assert not dev.status & STATUS_DA_SATURATED
    with pytest.raises(DeviceError) as e:
        dev.reset(q0=(100.0, -100.0))
    assert e.value.code == pk.ERR_BAD_VALUE
    dev.read()                                     # the refused RESET changed nothing
    dev.close()
