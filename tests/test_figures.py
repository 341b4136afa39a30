"""Figures: the panels, labels and titles they promise (read back from the figure objects),
and the resolution and format options."""

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import lfjc.io.plots as plots  # noqa: E402
from lfjc.derive import build_controller  # noqa: E402
from lfjc.sim.simulate import ClosedLoop  # noqa: E402


@pytest.fixture
def captured(monkeypatch):
    figs = []

    def keep(fig, path, dpi=None):
        figs.append((fig, str(path)))
    monkeypatch.setattr(plots, "save_figure", keep)
    return figs


def _texts(fig):
    out = []
    for ax in fig.axes:
        out += [ax.get_ylabel(), ax.get_xlabel(), ax.get_title()]
        leg = ax.get_legend()
        if leg:
            out += [t.get_text() for t in leg.get_texts()]
    out += [t.get_text() for t in fig.texts]
    if fig._suptitle is not None:
        out.append(fig._suptitle.get_text())
    return [t for t in out if t]


def test_agdi_run_figure_has_adaptive_terms_and_disturbance(cfg, captured):
    from lfjc.sim.scenario import load_scenario
    from lfjc.sim.twin import TwinLoop
    sc = load_scenario("cart_force_step")
    res = TwinLoop(cfg, build_controller("agdi", cfg), scenario=sc).run("square", 4.0)
    plots.plot_run(res, "x.png", disturbance=sc.disturbance_samples(res.t), reference="square")
    fig, _ = captured[-1]
    labels = [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel()]
    assert labels[:2] == ["position (mm)", "motor voltage $V_m$ (V)"]
    assert any("cart force" in s and "(N)" in s for s in labels), labels
    assert "$\\hat C(t)$" in labels and "$S(t)$" in labels
    assert any(len(ax.child_axes) == 1 for ax in fig.axes)  # the zoom on the first step
    # the LQR has no adaptive terms: two panels
    lqr = ClosedLoop(cfg, build_controller("lqr", cfg), "ideal").run("square", 3.0)
    plots.plot_run(lqr, "y.png", reference="square")
    assert len([a for a in captured[-1][0].axes if a.get_ylabel()]) == 2


def test_compare_figures_units_titles_and_styles(cfg, captured, tmp_path):
    from lfjc.studies.compare import _time_figures
    runs = {(n, sc): ClosedLoop(cfg, build_controller(n, cfg), "ideal").run(sc, 6.0)
            for n in ("lqr", "gdi", "agdi") for sc in ("square", "sine")}
    _time_figures(runs, tmp_path, "rig", "pdf")
    assert [p.rsplit("/", 1)[1] for _, p in captured] == ["fig4_square.pdf", "fig5_sine.pdf", "fig6_voltage.pdf"]
    for fig, path in captured:
        texts = _texts(fig)
        assert not any("Fig." in t or "sensor" in t or "rig" in t or " um" in t or "(um)" in t for t in texts), texts
    sine = _texts(captured[1][0])
    assert any("\u00b5m" in t for t in sine) and "LQR - AGDI" in sine and "GDI - AGDI" in sine
    # the three controllers differ in line style and marker, not only in colour
    ax = captured[0][0].axes[0]
    styles = {(ln.get_linestyle(), ln.get_marker()) for ln in ax.get_lines() if ln.get_label() in ("LQR", "GDI", "AGDI")}
    assert len(styles) == 3


def test_length_scale_and_dpi_setting(tmp_path):
    assert plots.length_scale(np.array([2e-4, -5e-4])) == (1e6, "\u00b5m")
    assert plots.length_scale(np.array([2e-3])) == (1e3, "mm")
    import matplotlib.pyplot as plt
    from PIL import Image
    for dpi in (72, 200):
        fig = plt.figure(figsize=(2, 1))
        with plots.figure_settings(dpi=dpi):
            plots.save_figure(fig, tmp_path / f"d{dpi}.png")
        assert Image.open(tmp_path / f"d{dpi}.png").size == (2 * dpi, dpi)
    assert plots._SETTINGS["dpi"] == plots.DEFAULT_DPI
