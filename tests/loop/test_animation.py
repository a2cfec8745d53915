"""Modal deflections recorded by every engine, kept by Run files, and drawn by Run.animate."""
import numpy as np
import pytest

from viscoarm.control.system import make_controller
from viscoarm.errors import ParameterError
from viscoarm.loop.animation import _geometry, animate_runs
from viscoarm.loop.engine import simulate
from viscoarm.loop.run import Run
from viscoarm.params import load_params
from viscoarm.trajectories import reach


@pytest.fixture(scope="module")
def flex_runs():
    p = load_params("flexible")
    tr = reach(p, (0.5236, 1.5708), (0.05, 0.03), 0.6, t_hold_before=0.1, t_hold_after=0.2)
    ctrl = make_controller(p, tr, feedforward="mechanical", k=0.3)
    return (p, simulate(p, ctrl, tr, engine="fused"), simulate(p, ctrl, tr, engine="reference"))


def test_every_engine_records_the_modes(flex_runs):
    p, fused, ref = flex_runs
    assert fused.modes.shape == ref.modes.shape == (len(fused.t), p.arm.n_modes)
    assert np.abs(fused.modes - ref.modes).max() < 1e-9
    assert np.abs(fused.modes).max() > 1e-6           # the flexible link does bend (m)
    rigid = load_params("paper").replace(**{"arm.n_modes": 0})
    tr = reach(rigid, (0.5236, 1.5708), (0.05, 0.03), 0.3)
    assert simulate(rigid, make_controller(rigid, tr), tr).modes is None


def test_run_files_keep_the_modes_and_old_files_still_load(flex_runs, tmp_path):
    _, fused, _ = flex_runs
    fused.save(tmp_path / "run")
    back = Run.load(tmp_path / "run")
    assert np.array_equal(back.modes, fused.modes)
    header = (tmp_path / "run.csv").read_text().splitlines()[0].split(",")
    assert header[-2:] == ["delta1", "delta2"]
    # a file written before the columns existed: the same without them
    rows = [line.split(",")[:-2] for line in (tmp_path / "run.csv").read_text().splitlines()]
    (tmp_path / "old.csv").write_text("\n".join(",".join(r) for r in rows) + "\n")
    (tmp_path / "old.json").write_text((tmp_path / "run.json").read_text())
    old = Run.load(tmp_path / "old")
    assert old.modes is None and np.array_equal(old.q, fused.q)


def test_the_drawn_shape_is_the_sum_of_the_mode_shapes(flex_runs):
    p, fused, _ = flex_runs
    from viscoarm.dynamics.modes import modal_data
    elbow, axis, nrm, w = _geometry(fused, p.arm)
    k = int(np.argmax(np.abs(fused.modes).sum(1)))
    assert w[k, -1] == pytest.approx(fused.modes[k].sum(), rel=1e-12)    # phi_j(L) = 1
    x = np.linspace(0, p.arm.L2, w.shape[1])
    assert np.allclose(w[k], modal_data(p.arm, 2).shape(x) @ fused.modes[k])
    assert w[k, 0] == pytest.approx(0.0, abs=1e-15)                       # clamped at the hub
    assert np.allclose(np.linalg.norm(axis[:, -1] - elbow, axis=1), p.arm.L2)


def test_animate_writes_a_gif_with_one_frame_per_tenth_of_a_second(flex_runs, tmp_path):
    from PIL import Image
    _, fused, _ = flex_runs
    out = fused.animate(tmp_path / "arm.gif", fps=10, dpi=50)
    im = Image.open(out)
    assert im.format == "GIF" and im.n_frames == len(range(0, len(fused.t), 10))
    assert not list(tmp_path.glob(".*"))            # no temporary file left behind
    two = animate_runs({"a": fused, "b": fused}, tmp_path / "two.gif", fps=5, dpi=40,
                       max_frames=4, title="two")
    assert Image.open(two).n_frames == 4


def test_animate_refuses_bad_arguments(flex_runs, tmp_path):
    _, fused, _ = flex_runs
    with pytest.raises(ParameterError, match="gif"):
        fused.animate(tmp_path / "arm.png")
    with pytest.raises(ParameterError, match="fps"):
        fused.animate(tmp_path / "arm.gif", fps=0)
    with pytest.raises(ParameterError, match="scale"):
        fused.animate(tmp_path / "arm.gif", scale=-1)
    assert not list(tmp_path.iterdir())


def test_animate_writes_through_the_atomic_writer(flex_runs, tmp_path):
    """What is at the path and is not a regular file stays as it is (a FIFO, a folder); a path
    the system refuses is a one-line OutputError (exit 2 in the CLI), no temporary file left;
    a missing folder is created."""
    import os
    from viscoarm.errors import OutputError
    _, fused, _ = flex_runs
    fifo = tmp_path / "pipe.gif"
    os.mkfifo(fifo)
    (tmp_path / "dir.gif").mkdir()
    (tmp_path / "a_file").write_text("x")
    for bad, words in ((fifo, "FIFO"), (tmp_path / "dir.gif", "directory"),
                       (tmp_path / "a_file" / "arm.gif", "a parent is a file")):
        with pytest.raises(OutputError, match=words) as exc:
            fused.animate(bad, dpi=30, max_frames=2)
        assert "animation path" in str(exc.value) and "\n" not in str(exc.value)
    assert fifo.is_fifo() and (tmp_path / "dir.gif").is_dir()
    out = fused.animate(tmp_path / "new" / "arm.gif", dpi=30, max_frames=2)
    assert out == tmp_path / "new" / "arm.gif" and out.stat().st_size > 0
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a_file", "arm.gif", "dir.gif",
                                                          "new", "pipe.gif"]


def test_animation_bytes_are_the_file_animate_writes(flex_runs, tmp_path):
    """animation_bytes (what the study's drawing process makes) is the file animate_runs
    writes, with the same checks of its options."""
    from viscoarm.loop.animation import animation_bytes
    _, fused, _ = flex_runs
    runs = {"a": fused, "b": fused}
    path = animate_runs(runs, tmp_path / "two.gif", fps=5, dpi=40, max_frames=3, title="two")
    data = animation_bytes(runs, "gif", fps=5, dpi=40, max_frames=3, title="two")
    assert data == path.read_bytes() and data.startswith(b"GIF8")
    with pytest.raises(ParameterError, match="fps"):
        animation_bytes(runs, "gif", fps=-1)
    with pytest.raises(ParameterError, match="animation format"):
        animation_bytes(runs, "png")
