"""Crash-safe tick logs: header first, one flushed line per tick, partial logs load."""
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from viscoarm.errors import InputFileError, OutputError, ParameterError
from viscoarm.loop.ticklog import TickLog, read_ticklog


def test_roundtrip_with_numpy_and_non_finite(tmp_path):
    path = tmp_path / "run.jsonl"
    with TickLog(path, {"seed": 3, "params": {"a": np.float64(1.5)}}) as log:
        for k in range(5):
            log.tick({"k": k, "q": np.array([0.1 * k, -0.2]), "v": [math.nan, math.inf],
                      "n": np.int64(k)})
        log.event("note", {"text": "hello"})
    data = read_ticklog(path)
    assert data.meta == {"seed": 3, "params": {"a": 1.5}} and data.complete and not data.torn
    assert [t["k"] for t in data.ticks] == list(range(5))
    assert np.allclose(data.column("q")[:, 0], 0.1 * np.arange(5))
    assert math.isnan(data.ticks[0]["v"][0]) and data.ticks[0]["v"][1] == math.inf
    assert data.end["status"] == "ok" and data.end["n_ticks"] == 5
    assert data.events == [{"type": "note", "text": "hello"}]
    assert [p.name for p in tmp_path.iterdir()] == ["run.jsonl"]      # no temp file left


def test_header_is_on_disk_before_the_first_tick(tmp_path):
    path = tmp_path / "run.jsonl"
    log = TickLog(path, {"x": 1})
    first = path.read_text().splitlines()
    assert len(first) == 1 and json.loads(first[0])["type"] == "header"
    log.tick({"k": 0})
    assert len(path.read_text().splitlines()) == 2     # flushed to the OS, no buffering
    log.abandon()
    data = read_ticklog(path)
    assert not data.complete and len(data.ticks) == 1


def test_torn_last_line_is_ignored(tmp_path):
    path = tmp_path / "run.jsonl"
    log = TickLog(path, {})
    for k in range(3):
        log.tick({"k": k})
    log.abandon()
    with open(path, "ab") as fh:
        fh.write(b'{"type": "tick", "k": 3, "q": [0.1')     # what a crash mid-write leaves
    data = read_ticklog(path)
    assert data.torn and [t["k"] for t in data.ticks] == [0, 1, 2]
    with open(path, "ab") as fh:
        fh.write(b"\n")                                     # torn, then newline-terminated
    data = read_ticklog(path)
    assert data.torn and len(data.ticks) == 3


def test_malformed_middle_line_names_the_line(tmp_path):
    path = tmp_path / "run.jsonl"
    log = TickLog(path, {})
    log.tick({"k": 0})
    log.abandon()
    with open(path, "ab") as fh:
        fh.write(b"garbage\n" + b'{"type": "tick", "k": 2}\n')
    with pytest.raises(InputFileError, match="line 3"):
        read_ticklog(path)


@pytest.mark.parametrize("content, words", [(b"", "header"), (b'{"type": "tick"}\n', "header"),
                                            (b'{"type": "header", "format": "viscoarm-ticklog", '
                                             b'"version": 9}\n', "version"),
                                            (b"\xff\xfe\n{}\n", "line 1")])
def test_bad_files(tmp_path, content, words):
    path = tmp_path / "bad.jsonl"
    path.write_bytes(content)
    with pytest.raises(InputFileError, match=words):
        read_ticklog(path)
    with pytest.raises(InputFileError, match="existing"):
        read_ticklog(tmp_path / "missing.jsonl")


@pytest.mark.parametrize("fsync", ["never", 0, -1, True, 1.5])
def test_bad_fsync_policy(tmp_path, fsync):
    with pytest.raises(ParameterError, match="fsync"):
        TickLog(tmp_path / "x.jsonl", {}, fsync=fsync)
    assert not (tmp_path / "x.jsonl").exists()


@pytest.mark.parametrize("fsync", ["every", 3])
def test_fsync_policies_write_the_same_log(tmp_path, fsync):
    path = tmp_path / "x.jsonl"
    with TickLog(path, {}, fsync=fsync) as log:
        for k in range(7):
            log.tick({"k": k})
    assert [t["k"] for t in read_ticklog(path).ticks] == list(range(7))


def test_unserialisable_record_is_a_parameter_error(tmp_path):
    with TickLog(tmp_path / "x.jsonl", {}) as log:
        with pytest.raises(ParameterError, match="JSON"):
            log.tick({"k": object()})


WRITER = textwrap.dedent("""
    import sys, time
    import numpy as np
    from viscoarm.loop.ticklog import TickLog
    log = TickLog(sys.argv[1], {"kind": "kill-test"})
    k = 0
    while True:
        q = np.array([np.sin(0.01 * k), np.cos(0.01 * k)])
        log.tick({"k": k, "t": 0.01 * k, "q": q, "check": float(q.sum() + k),
                  "pad": "x" * 200})
        if k == 20:
            print("ready", flush=True)
        k += 1
        time.sleep(0.0005)
""")


def test_kill_9_loses_at_most_the_tick_in_flight(tmp_path):
    path = tmp_path / "killed.jsonl"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.3)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    size = os.path.getsize(path)
    data = read_ticklog(path)
    assert data.meta == {"kind": "kill-test"} and not data.complete
    ks = [t["k"] for t in data.ticks]
    assert len(ks) > 50 and ks == list(range(len(ks)))          # every tick, in order, no gap
    for t in data.ticks:                                        # and each one intact
        q = np.array([np.sin(0.01 * t["k"]), np.cos(0.01 * t["k"])])
        assert t["q"] == q.tolist() and t["check"] == float(q.sum() + t["k"])
    # the file ends on a complete line, or on the one line being written at the kill
    raw = open(path, "rb").read()
    assert raw.endswith(b"\n") or data.torn
    assert size == len(raw)


def test_unwritable_path_is_a_one_line_output_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="in a folder"):
        TickLog(blocker / "run.jsonl", {})


def test_an_existing_log_is_never_replaced(tmp_path):
    path = tmp_path / "run.jsonl"
    path.write_text("the user's file\n")
    with pytest.raises(OutputError, match="never replaced"):
        TickLog(path, {})
    assert path.read_text() == "the user's file\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.jsonl"]     # no temp file left
