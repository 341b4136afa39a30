"""Figures: the panels, labels and titles they promise (read back from the figure objects),
and the resolution and format options."""

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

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


# --- layout: legends outside the data, axes limits from the data ---------------------------
# Every figure `lfjc demo` writes (Figs. 4-6 analogues and the trade-off) and those of simulate,
# twin-compare, margins and paper-conditions, drawn from short runs in both styles, then read
# back through matplotlib's renderer.

def _axes_tree(fig):
    out = []
    for ax in fig.axes:
        out += [ax] + list(ax.child_axes)
    return out


def legend_overlaps(fig) -> list:
    """``(legend title or first label, axes ylabel, points)``: data points of a Line2D, inside
    its axes, that fall in a legend's box (display coordinates)."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legends = list(fig.legends) + [a.get_legend() for a in _axes_tree(fig) if a.get_legend() is not None]
    bad = []
    for leg in legends:
        box = leg.get_window_extent(renderer)
        name = leg.get_texts()[0].get_text() if leg.get_texts() else "?"
        for ax in _axes_tree(fig):
            abox = ax.get_window_extent(renderer)
            for ln in ax.get_lines():
                xy = np.asarray(ln.get_xydata(), float)
                if not ln.get_visible() or not xy.size:
                    continue
                d = ln.get_transform().transform(xy)
                inside = ((d[:, 0] >= abox.x0) & (d[:, 0] <= abox.x1) & (d[:, 1] >= abox.y0) & (d[:, 1] <= abox.y1)
                          & (d[:, 0] >= box.x0) & (d[:, 0] <= box.x1) & (d[:, 1] >= box.y0) & (d[:, 1] <= box.y1))
                if inside.any():
                    bad.append((name, ax.get_ylabel(), int(inside.sum())))
    return bad


def ylim_excess(ax) -> float:
    """How far the y-limits of ``ax`` reach beyond the range of its data (the points of its
    lines within the x-limits, and horizontal reference lines), in units of that range
    (log10 on a log axis); 0 when the limits are inside it (a clipped spike)."""
    x0, x1 = sorted(ax.get_xlim())
    ys = []
    for ln in ax.get_lines():
        xy = np.asarray(ln.get_xydata(), float)
        if not xy.size:
            continue
        if ln.get_transform() == ax.transData:
            ys.append(xy[(xy[:, 0] >= x0) & (xy[:, 0] <= x1), 1])
        elif ln.get_transform() == ax.get_yaxis_transform():  # axhline: y in data units
            ys.append(xy[:, 1])
    y = np.concatenate(ys) if ys else np.zeros(0)
    y = y[np.isfinite(y)]
    if not y.size:
        return 0.0
    y0, y1 = ax.get_ylim()
    f = np.log10 if ax.get_yscale() == "log" else (lambda v: v)
    if ax.get_yscale() == "log":
        y = y[y > 0]
    lo, hi = float(f(y.min())), float(f(y.max()))
    span = (hi - lo) or max(abs(hi), 1e-12)
    return max(lo - float(f(y0)), float(f(y1)) - hi, 0.0) / span


MAX_YLIM_EXCESS = 0.12  # matplotlib's own margin is 0.05 of the range each side


@pytest.fixture(scope="module")
def short_runs(cfg):
    return {(n, sc): ClosedLoop(cfg, build_controller(n, cfg), "ideal").run(sc, 5.0)
            for n in ("lqr", "gdi", "agdi") for sc in ("square", "sine")}


def _all_figures(cfg, short_runs, tmp_path, captured):
    """Draw every figure once into ``captured``: ``[(fig, path), ...]``."""
    from lfjc.studies import compare, margins, paper_conditions, twin_compare
    res = short_runs[("agdi", "square")]
    plots.plot_run(res, tmp_path / "run.png", reference="square", voltage_limit=cfg.limits.voltage_limit)
    compare._time_figures(short_runs, tmp_path, "ideal", "png", cfg.limits.voltage_limit)
    sweep = {sc: {"LQR": [[0.2 * k, 0.05 / k, 0.06 / k] for k in (1, 2, 3, 4, 5, 6)],
                  "GDI": [[0.25 * k, 0.04 / k, 0.07 / k] for k in (1, 2, 3, 4, 5)],
                  "AGDI": [[0.25 * k, 0.041 / k, 0.069 / k] for k in (1, 2, 3, 4, 5)]} for sc in ("square", "sine")}
    compare._tradeoff_figure(sweep, tmp_path, 5.0, "ideal", "png")
    twin = {key: {"twin": (r, None)} for key, r in short_runs.items()}
    twin_compare.plot_twin_compare(twin, "square", tmp_path / "twin_square.png")
    loop = margins.build_loop(cfg, "lqr", "ideal", 1.0)
    margins.plot_margins(loop, margins.margins(loop), tmp_path / "margins.png")
    pts = {"LQR": [[s, 0.05 / s ** 0.3, 0.06 / s ** 0.2] for s in (0.1, 1.0, 10.0)],
           "GDI": [[w, 0.04 + 0.01 * w, 0.07 - 0.005 * w] for w in (0.0, 1.0, 2.0, 4.0)],
           "AGDI": [[w, 0.041 + 0.01 * w, 0.069 - 0.005 * w] for w in (0.0, 1.0, 2.0, 4.0)]}
    paper_conditions.plot_pareto({"sine": {"points": pts, "deflection_bound": 0.02, "paper_point": [0.004, 0.012],
                                           "default_w": 1.0}}, tmp_path)
    return captured


@pytest.mark.slow
@pytest.mark.parametrize("style", ["screen", "paper"])
def test_legends_cover_no_data_and_limits_follow_the_data(cfg, short_runs, tmp_path, captured, style):
    with plots.figure_settings(style=style):
        figs = _all_figures(cfg, short_runs, tmp_path, captured)
        names = [p.rsplit("/", 1)[1] for _, p in figs]
        assert {"run.png", "fig4_square.png", "fig5_sine.png", "fig6_voltage.png", "fig_tradeoff.png",
                "twin_square.png", "margins.png", "pareto_sine.png"} <= set(names), names
        problems = []
        for fig, path in figs:
            with plots.style_context():
                for leg, ylabel, n in legend_overlaps(fig):
                    problems.append(f"{path}: legend '{leg}' covers {n} points of '{ylabel}'")
                for ax in fig.axes:  # main axes (insets have their own limits)
                    if ax.get_aspect() == 1.0:  # the Nyquist plot: a fixed window at -1
                        continue
                    e = ylim_excess(ax)
                    if e > MAX_YLIM_EXCESS:
                        problems.append(f"{path}: y-limits of '{ax.get_ylabel()}' reach {e:.2f} of the data's "
                                        "range beyond it")
            if style == "paper":
                w = fig.get_size_inches()[0]
                assert w in (3.5, 7.0), (path, w)
            plt.close(fig)
        assert not problems, "\n".join(problems)


def test_figsize_setting_and_saturation_marks(cfg, captured, tmp_path):
    res = ClosedLoop(cfg, build_controller("lqr", cfg), "ideal").run("square", 3.0)
    with plots.figure_settings(figsize=(5.0, 4.0)):
        plots.plot_run(res, tmp_path / "r.png", reference="square")
    fig, _ = captured[-1]
    plt.close(fig)
    assert tuple(fig.get_size_inches()) == (5.0, 4.0)
    assert plots._SETTINGS["figsize"] is None and plots._SETTINGS["style"] == "screen"
    # the clamp is found from its plateau without the limit, and at the limit with it
    u = np.array([0.0, 3.0, 10.0, 10.0, 10.0, -2.0, -10.0, 1.0])
    assert plots.saturation_mask(u).tolist() == [False, False, True, True, True, False, True, False]
    assert not plots.saturation_mask(np.array([0.0, 3.0, 9.0, 1.0])).any()
    assert plots.saturation_mask(u, limit=12.0).sum() == 0
    t = np.arange(u.size) * 0.001
    assert plots.saturation_intervals(t, u, 10.0) == [(0.002, 0.005), (0.006, 0.007)]
    # the voltage panel is shaded where |u| is at the limit (a square step of this LQR saturates)
    if plots.saturation_mask(res.u, cfg.limits.voltage_limit).any():
        volt = [a for a in fig.axes if a.get_ylabel().startswith("motor voltage")][0]
        assert volt.collections, "no saturation shading"


# --- the report: definitions, embedded figures, one HTML file ------------------------------

def test_report_html_embeds_figures_and_converts_tables(tmp_path):
    import base64
    import re

    from lfjc.io.report_html import markdown_to_html, write_report_html
    (tmp_path / "sub").mkdir()
    plots.save_figure(plt.figure(figsize=(1, 1)), tmp_path / "sub" / "f.png")
    md = ("# Title\n\nA `code` span & text.\n\n- x_c: cart\n- x_jc: joint cart\n\n"
          "| a | b |\n|---|---|\n| 1 | 2 |\n\n![a figure](sub/f.png)\n\n![absent](nope.pdf)\n")
    (tmp_path / "report.md").write_text(md)
    out = write_report_html(tmp_path / "report.md")
    text = out.read_text()
    assert "<h1>Title</h1>" in text and "<code>code</code>" in text and "&amp; text" in text
    assert "<li>x_c: cart</li>" in text and "<th>a</th>" in text and "<td>2</td>" in text
    m = re.search(r'<img alt="a figure" src="data:image/png;base64,([^"]+)"', text)
    assert m and base64.b64decode(m.group(1)) == (tmp_path / "sub" / "f.png").read_bytes()
    assert "nope.pdf" in text and not re.search(r'(src|href)="(?!data:)', text)  # nothing external
    assert markdown_to_html("plain", tmp_path).count("<p>plain</p>") == 1


def test_demo_glossary_and_compare_report_embed_their_figures(cfg):
    from lfjc.studies.compare import render_report
    from lfjc.studies.demo import glossary
    text = "\n".join(glossary(cfg))
    for word in ("x_c:", "x_jc:", "r:", "u (V_m", "square reference", "sine reference", "LQR:", "LQI:", "GDI:",
                 "AGDI:", "ITAE:", f"f = {cfg.reference.frequency:g} Hz", f"{cfg.reference.amplitude * 1e3:g} mm"):
        assert word in text, word
    sim = {sc: {lab: dict(itae_xc=1.0, itae_xjc=1.0, peak_u=1.0, rms_u=1.0, itae_deflection=0.1)
                for lab in ("LQR", "GDI", "AGDI")} for sc in ("square", "sine")}
    res = {"sim": sim, "T": 4.0, "units": "m s^2", "deflection_bound": {},
           "scenario": {"sensor": "ideal", "T_s": 0.001, "voltage_limit_V": 10.0, "deviation": "linear",
                        "prefilter": "critical", "config": "configs/lfjc_default.toml", "config_sha256": "0" * 64},
           "deviation_study": {"linear": {sc: {lab: sim[sc][lab] for lab in ("GDI", "AGDI")} for sc in sim}},
           "tradeoff": {"square": {"LQR": [[1.0, 1.0, 1.0]]}, "sine": {}},
           "tradeoff_axes": {"LQR_R_scales": [1.0], "two_loop_bandwidth_scales": [1.0]}}
    md = render_report(res)
    for name in ("fig4_square.png", "fig5_sine.png", "fig6_voltage.png", "fig_tradeoff.png"):
        assert f"]({name})" in md, name
    assert "`lfjc compare --out DIR --sensor ideal --duration 4`" in md
    # each figure follows its table
    assert md.index("## ITAE of x_c") < md.index("](fig4_square.png)") < md.index("## Voltage") \
        < md.index("](fig6_voltage.png)") < md.index("## Ordering")


@pytest.mark.slow
def test_cli_figure_options(tmp_path):
    from PIL import Image

    from lfjc.cli import main
    png = tmp_path / "run.png"
    assert main(["simulate", "--controller", "lqr", "--reference", "square", "--duration", "1", "--log",
                 str(tmp_path / "run.csv"), "--plot", str(png), "--style", "paper", "--dpi", "100"]) == 0
    with Image.open(png) as im:
        assert im.size[0] == 350  # 3.5 in at 100 dpi
    assert main(["simulate", "--controller", "lqr", "--reference", "square", "--duration", "1", "--log",
                 str(tmp_path / "run.csv"), "--plot", str(png), "--figsize", "4,3", "--dpi", "100"]) == 0
    with Image.open(png) as im:
        assert im.size == (400, 300)
    assert plots._SETTINGS == {"dpi": plots.DEFAULT_DPI, "figsize": None, "style": "screen"}
    from lfjc.cli import UsageError, build_parser
    with pytest.raises(UsageError, match="--figsize must be W,H"):
        build_parser().parse_args(["margins", "--controller", "lqr", "--figsize", "4"])
