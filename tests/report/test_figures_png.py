"""save_png draws a figure once and encodes its pixels: the bytes must be those of matplotlib's
own ``savefig`` (which draws a figure with a layout engine twice), for every kind of layout the
report's figures use."""
import io

import numpy as np
import pytest

from viscoarm.report import figures as F


def _figure(layout, *, dpi=None):
    plt = F.plt
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 6.0, 601)
    kw = {} if dpi is None else {"dpi": dpi}
    fig, axes = plt.subplots(1, 2, figsize=(8.0, 3.5), layout=layout, **kw)
    for ax in axes:
        for k in range(3):
            ax.plot(t, np.sin(t * (k + 1)) + 0.01 * rng.standard_normal(t.size), label=f"{k}")
        ax.set_xlabel("time t [s]")
        ax.set_ylabel("angle [rad]")
        ax.legend()
    im = axes[1].imshow(rng.random((5, 5)), extent=(0, 6, -1, 1), aspect="auto")
    fig.colorbar(im, ax=axes[1])
    F._title(fig, 12, "a title long enough to need the layout")
    if layout == "tight_layout()":
        fig.tight_layout()
    return fig


@pytest.mark.parametrize("layout", ["constrained", "tight", "tight_layout()", None])
def test_save_png_writes_the_bytes_savefig_writes(tmp_path, layout):
    lay = None if layout == "tight_layout()" else layout
    ref = io.BytesIO()
    _figure(lay).savefig(ref, format="png", dpi=F.DPI, metadata={"Software": None})
    F.save_png(_figure(lay), tmp_path / "a.png")
    got = (tmp_path / "a.png").read_bytes()
    assert got[:8] == b"\x89PNG\r\n\x1a\n"
    assert got == ref.getvalue()


def test_save_png_uses_its_dpi_whatever_the_figures(tmp_path):
    ref = io.BytesIO()
    _figure("constrained", dpi=72).savefig(ref, format="png", dpi=F.DPI,
                                           metadata={"Software": None})
    F.save_png(_figure("constrained", dpi=72), tmp_path / "a.png")
    assert (tmp_path / "a.png").read_bytes() == ref.getvalue()


def test_save_png_closes_the_figure(tmp_path):
    fig = _figure(None)
    F.save_png(fig, tmp_path / "a.png")
    assert fig.number not in F.plt.get_fignums()
