"""Adaptation laws of the AGDI switching gain ([agdi] adaptation): the paper's eqs. 28-29 and
the law of Plestan, Shtessel, Bregeault and Poznyak (Int. J. Control 83(9), 2010).

The force runs compose the law's step Function with an RK4 step of the model's equations
(:func:`lfjc.model.plant_rhs`) plus a generalized force on the cart, accumulated by CasADi
over the samples (a constant-force input for these tests only)."""

import casadi as ca
import numpy as np
import pytest

from lfjc.core.config import ConfigError, parse_config
from lfjc.derive import build_controller
from lfjc.derive.agdi import AGDI_PARAMS, MUTATIONS, PLESTAN_PARAMS, TWO_LOOP_PARAMS, build_two_loop
from lfjc.model import plant_rhs
from lfjc.signals.reference import reference_samples

T_FORCE = (3.0, 6.0)  # s: 1 N on the cart from 3 s to 6 s
DURATION = 10.0  # s


def force_run(cfg, law, force=1.0, duration=DURATION, window=T_FORCE):
    """Sine of the config, ideal sensing, ``force`` N on the cart during ``window``."""
    T_s, n = cfg.sampling.T_s, cfg.sampling.rk4_substeps
    pl = cfg.plant
    x, z, ref = ca.SX.sym("x", 4), ca.SX.sym("z", law.nz), ca.SX.sym("ref", 5)
    p, F = ca.SX.sym("p", law.n_p), ca.SX.sym("F")
    u, zn, d = law.step(x, ref, z, p)

    def f(xx):
        return plant_rhs(xx, u, pl) + ca.vertcat(0, 0, F / pl.J_eq, 0)

    h, xn = T_s / n, x
    for _ in range(n):
        k1 = f(xn)
        k2 = f(xn + h / 2 * k1)
        k3 = f(xn + h / 2 * k2)
        k4 = f(xn + h * k3)
        xn = xn + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    one = ca.Function("one", [ca.vertcat(x, z), ref, p, F], [ca.vertcat(xn, zn), ca.vertcat(x, u, d)])
    N = int(round(duration / T_s))
    t = np.arange(N) * T_s
    rc = cfg.reference
    refs = reference_samples("sine", t, rc.frequency, rc.amplitude, rc.offset)
    Fc = np.where((t >= window[0]) & (t < window[1]), force, 0.0)
    s0 = np.concatenate([np.zeros(4), np.array(law.init(np.zeros(4), refs[0], law.p)).ravel()])
    _, log = one.mapaccum("acc", N)(s0, refs.T, law.p, Fc[None, :])
    log = np.array(log).T
    out = {n: log[:, 5 + i] for i, n in enumerate(law.diag_names)}
    out.update(t=t, x=log[:, :4], u=log[:, 4], r=refs[:, 0])
    return out


@pytest.fixture(scope="module")
def plestan_cfg():
    """The Plestan law's band, rate and floor were chosen on the two-loop gains before the
    margin retuning (configs/tuning/defaults_2026-12-13.toml); with the shipped, slower
    gains K_i falls only 17 % in the 4 s after the force (docs/tuning.md, section 8)."""
    from lfjc.core.config import PROJECT_ROOT, load_config
    old = load_config(PROJECT_ROOT / "configs" / "tuning" / "defaults_2026-12-13.toml")
    return old.replace("agdi", adaptation="plestan")


@pytest.fixture(scope="module")
def plestan_run(plestan_cfg):
    return force_run(plestan_cfg, build_controller("agdi", plestan_cfg))


def test_default_is_the_paper_law_with_its_parameter_vector(cfg):
    assert cfg.agdi.adaptation == "paper"
    law = build_controller("agdi", cfg)
    assert law.param_names == TWO_LOOP_PARAMS + AGDI_PARAMS
    assert law.info["adaptation"] == "paper"


def test_plestan_law_appends_its_gains_and_is_a_different_law(cfg, plestan_cfg):
    law = build_controller("agdi", plestan_cfg)
    assert law.param_names == TWO_LOOP_PARAMS + AGDI_PARAMS + PLESTAN_PARAMS
    assert law.info["adaptation"] == "plestan"
    for n in PLESTAN_PARAMS:
        assert law.p[law.param_names.index(n)] == getattr(plestan_cfg.agdi, n)
    # same state, different update: one step from the same point gives a different C_hat
    paper = build_controller("agdi", cfg)
    y, ref = np.array([1e-4, 0.0, 0.0, 0.0]), np.zeros(5)  # small: no saturation, no hold
    z = np.array(paper.init(y, ref, paper.p)).ravel()
    z[-2:] = 1.0  # C_hat_o, C_hat_i
    zn_pl = np.array(law.step(y, ref, z, law.p)[1]).ravel()
    zn_pa = np.array(paper.step(y, ref, z, paper.p)[1]).ravel()
    assert zn_pl.shape == zn_pa.shape and not np.allclose(zn_pl[2:], zn_pa[2:])


def test_plestan_law_is_code_generated(plestan_cfg):
    from lfjc.codegen import generate
    files = generate(plestan_cfg, ("agdi",))
    src = files["lfjc_agdi.c"].decode()
    for n in PLESTAN_PARAMS:
        assert f'"{n}"' in src, f"{n} missing from the generated gain names"
    header = files["lfjc_agdi.h"].decode()
    np_line = [ln for ln in header.splitlines() if "LFJC_AGDI_NP" in ln and "#define" in ln]
    assert np_line and str(len(TWO_LOOP_PARAMS + AGDI_PARAMS + PLESTAN_PARAMS)) in np_line[0]


@pytest.mark.parametrize("key, value, message", [
    ("adaptation", '"plestan2"', r"\[agdi\]\.adaptation: must be one of paper, plestan"),
    ("plestan_rate_i", "-1.0", r"\[agdi\]\.plestan_rate_i = -1\.0: at or below 0"),
    ("plestan_band_o", "0.0", r"\[agdi\]\.plestan_band_o = 0\.0: at or below 0"),
    ("plestan_floor_i", "60.0", r"\[agdi\]\.plestan_floor_i: must not exceed plestan_max_i"),
])
def test_bad_adaptation_keys_are_one_line_errors(default_text, key, value, message):
    lines = [f"{key} = {value}" if ln.startswith(f"{key} =") else ln for ln in default_text.splitlines()]
    assert lines != default_text.splitlines()
    with pytest.raises(ConfigError, match=message) as exc:
        parse_config("\n".join(lines), "cfg.toml")
    assert "\n" not in str(exc.value)


def test_mutations_are_builder_options_only(cfg):
    with pytest.raises(ValueError, match="unknown mutation"):
        build_two_loop(cfg, True, mutations=("no_such",))
    with pytest.raises(ValueError, match="AGDI law only"):
        build_two_loop(cfg, False, mutations=("robust_off",))
    assert build_controller("agdi", cfg).info["mutations"] == ()
    assert set(MUTATIONS) == {"robust_off", "robust_sign", "printed_adaptation", "no_projection"}


def test_plestan_update_is_the_discrete_law_sample_by_sample(plestan_cfg, plestan_run):
    # K_{k+1} = clip(K_k + T_s rate |S_k| sign(|S_k| - band), floor, max), unless held
    ag, T_s, d = plestan_cfg.agdi, plestan_cfg.sampling.T_s, plestan_run
    held = d["saturated"][:-1] > 0.5
    for loop in ("o", "i"):
        K, S = d[f"C_hat_{loop}"], d[f"S_{loop}"]
        rate, band = getattr(ag, f"plestan_rate_{loop}"), getattr(ag, f"plestan_band_{loop}")
        lo, hi = getattr(ag, f"plestan_floor_{loop}"), getattr(ag, f"plestan_max_{loop}")
        want = np.clip(K[:-1] + T_s * rate * np.abs(S[:-1]) * np.sign(np.abs(S[:-1]) - band), lo, hi)
        want = np.where(held, K[:-1], want)
        assert np.max(np.abs(K[1:] - want)) < 1e-12, f"K_{loop} does not follow the law"
        assert np.allclose(d[f"C_{loop}"], K), f"C_{loop} should be the adapted gain itself"
    assert d["C_hat_i"][0] == ag.plestan_floor_i


def test_plestan_gain_rises_outside_the_band_falls_inside_it_and_stays_bounded(plestan_cfg, plestan_run):
    ag, d, t = plestan_cfg.agdi, plestan_run, plestan_run["t"]
    K, S = d["C_hat_i"], np.abs(d["S_i"])
    band, floor = ag.plestan_band_i, ag.plestan_floor_i
    before = (t >= T_FORCE[0] - 0.5) & (t < T_FORCE[0])
    k_before = K[before].max()
    # while the force acts, |S_i| leaves the band and the gain rises, at least 10x
    during = (t >= T_FORCE[0]) & (t < T_FORCE[1])
    assert S[during].max() > 2 * band, f"|S_i| never left the band (max {S[during].max():.3g})"
    k_peak_idx = np.argmax(np.where(during, K, -np.inf))
    k_peak = K[k_peak_idx]
    assert k_peak > 10 * max(k_before, floor), f"K_i rose from {k_before:.3g} to only {k_peak:.3g}"
    grow = during[:-1] & (S[:-1] > band)
    assert np.all(np.diff(K)[grow] > 0), "K_i must grow at every sample outside the band"
    # back inside the band (sliding restored) while the force still acts
    late = (t >= T_FORCE[1] - 1.0) & (t < T_FORCE[1])
    assert np.median(S[late]) <= 1.05 * band, f"|S_i| not back at the band: median {np.median(S[late]):.3g}"
    # after the force, |S_i| stays inside the band and the gain falls
    after = t >= T_FORCE[1] + 0.2
    assert S[after].max() < band, f"|S_i| left the band after the force: {S[after].max():.3g}"
    assert np.all(np.diff(K)[after[:-1]] <= 0), "K_i must not grow inside the band"
    k_end = K[-1]
    assert k_end < 0.7 * K[np.searchsorted(t, T_FORCE[1])], (
        f"K_i fell only from {K[np.searchsorted(t, T_FORCE[1])]:.3g} to {k_end:.3g} in 4 s")
    # bounded: far from the safety projection, and the run tracks
    assert K.max() < 0.2 * ag.plestan_max_i and d["C_hat_o"].max() < 0.2 * ag.plestan_max_o
    assert np.all(np.isfinite(d["x"])) and np.max(np.abs(d["x"][:, 1] - d["r"])[t > 8]) < 2e-3


def test_plestan_gain_removes_more_of_the_offset_than_its_floor(plestan_cfg, plestan_run):
    # the same law with the gain pinned at its floor (max = floor). The force's peak error is
    # the same for both (the inversion's own bandwidth sets it); what the adapted gain buys is
    # the late part of the force window, through the integral inside S.
    pinned_cfg = plestan_cfg.replace("agdi", plestan_max_i=plestan_cfg.agdi.plestan_floor_i,
                                     plestan_max_o=plestan_cfg.agdi.plestan_floor_o)
    pinned = force_run(pinned_cfg, build_controller("agdi", pinned_cfg))
    t = plestan_run["t"]
    k = (t >= T_FORCE[1] - 1.0) & (t < T_FORCE[1])
    out = {}
    for n, r in (("adapted", plestan_run), ("pinned", pinned)):
        out[n] = (abs(np.mean(r["x"][k, 0] - r["r"][k])), np.max(np.abs(r["x"][k, 1] - r["r"][k])))
    assert out["adapted"][0] < 0.6 * out["pinned"][0], f"cart offset (m), joint-cart error (m): {out}"
    assert out["adapted"][1] < 0.6 * out["pinned"][1], f"cart offset (m), joint-cart error (m): {out}"


def summary(cfg):
    """Lines describing the 1 N cart-force run of both adaptation laws (docs/formulation.md)."""
    lines = []
    for law_name in ("paper", "plestan"):
        c = cfg.replace("agdi", adaptation=law_name)
        d = force_run(c, build_controller("agdi", c))
        t = d["t"]
        at = {s: d["C_i"][np.searchsorted(t, s)] for s in (T_FORCE[0], T_FORCE[1], DURATION - 1e-3)}
        k = (t >= T_FORCE[1] - 1.0) & (t < T_FORCE[1])
        lines.append(
            f"{law_name:8s} C_i at {T_FORCE[0]:g} s {at[T_FORCE[0]]:.3g}, peak {d['C_i'].max():.3g}, "
            f"at {T_FORCE[1]:g} s {at[T_FORCE[1]]:.3g}, at {DURATION:g} s {at[DURATION - 1e-3]:.3g} m/s^2; "
            f"last second of the force: mean cart error {np.mean(d['x'][k, 0] - d['r'][k]):.2e} m, "
            f"max |joint-cart error| {np.max(np.abs(d['x'][k, 1] - d['r'][k])):.2e} m")
    return lines


if __name__ == "__main__":
    from lfjc.core.config import load_config
    print("\n".join(summary(load_config())))
