"""Linear analysis of the loop (lfjc.studies.margins): the blocks against independent formulas, the
margins against python-control, the closed-loop poles against the Jacobian of one simulated
sample, and the margins against nonlinear simulation and the rig-like twin."""

from __future__ import annotations

import json
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from lfjc.studies import margins as M
from lfjc.cli import main
from lfjc.core.config import load_config
from lfjc.derive import build_controller
from lfjc.model import linearize
from lfjc.model.sensor import filter_matrices

ROOT = Path(__file__).resolve().parents[1]


OLD_DEFAULTS = ROOT / "configs" / "tuning" / "defaults_2026-12-13.toml"


@pytest.fixture(scope="module")
def cfg():
    """The checks below were built on the margins of the defaults before the margin retuning
    (Bryson LQR on the sampled plant, unstable in the rig loop with one sample of delay); the
    shipped defaults are checked by the tests at the end of this file."""
    return load_config(OLD_DEFAULTS)


@pytest.fixture(scope="module")
def laws(cfg):
    return {n: build_controller(n, cfg) for n in ("lqr", "gdi", "agdi")}


def _z(w, T):
    return np.exp(1j * w * T)


def test_plant_statespace_is_the_model_sampled_with_zoh(cfg):
    P_c, P_d = M.plant_statespace(cfg)
    A, B = linearize(cfg)
    T = cfg.sampling.T_s
    np.testing.assert_allclose(P_c.A, A)
    np.testing.assert_allclose(P_c.B, B)
    assert P_c.dt == 0 and P_d.dt == T
    np.testing.assert_allclose(P_d.A, expm(A * T), rtol=1e-12, atol=1e-14)
    # Gamma = int_0^T e^{As} ds B by Simpson's rule
    from scipy.integrate import simpson
    s = np.linspace(0, T, 201)
    G = simpson(np.stack([expm(A * si) @ B for si in s]), x=s, axis=0)
    np.testing.assert_allclose(P_d.B, G, rtol=1e-8, atol=1e-14)
    # the simulator's RK4 map is the same sampled plant to ~1e-10
    Phi, Gam = M.plant_matrices(cfg, plant_model="rk4")
    np.testing.assert_allclose(Phi, P_d.A, atol=1e-9)
    np.testing.assert_allclose(Gam, P_d.B, rtol=1e-7, atol=1e-12)


def test_lqr_ideal_loop_is_K_times_the_sampled_plant(cfg, laws):
    loop = M.build_loop(cfg, laws["lqr"], "ideal", 0)
    _, P_d = M.plant_statespace(cfg)
    K = laws["lqr"].p.reshape(1, 4)
    T = cfg.sampling.T_s
    for f_hz in (0.3, 7.0, 42.0, 310.0):
        z = _z(2 * math.pi * f_hz, T)
        expect = (K @ np.linalg.solve(z * np.eye(4) - P_d.A, P_d.B))[0, 0]
        got = loop.response(np.array([2 * math.pi * f_hz]))[0]
        assert abs(got - expect) <= 1e-9 * abs(expect)
        # one sample of delay multiplies L by 1/z
        got1 = M.build_loop(cfg, laws["lqr"], "ideal", 1).response(np.array([2 * math.pi * f_hz]))[0]
        assert abs(got1 - expect / z) <= 1e-9 * abs(expect)


def test_rig_sensor_is_unity_position_and_the_tustin_velocity_filter(cfg):
    A, B, C, D, _ = M.sensor_matrices(cfg, "rig")
    vf = cfg.velocity_filter
    Ad, Bd, Cd, Dd = filter_matrices(vf.cutoff_hz, vf.zeta, cfg.sampling.T_s)
    T = cfg.sampling.T_s
    for f_hz in (1.0, 50.0, 400.0):
        z = _z(2 * math.pi * f_hz, T)
        H = C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D   # 4 x 4: x -> y
        h = (Cd @ np.linalg.solve(z * np.eye(2) - Ad, Bd) + Dd)[0, 0]  # position -> velocity
        expect = np.zeros((4, 4), complex)
        expect[0, 0] = expect[1, 1] = 1.0
        expect[2, 0] = expect[3, 1] = h
        np.testing.assert_allclose(H, expect, atol=1e-9 * abs(h))


def test_fractional_delay_interpolates_the_integer_ones(cfg):
    for d in (0.0, 1.0, 2.0):
        A0 = M.delayed_plant_matrices(cfg, d)[0]
        A1 = M.delayed_plant_matrices(cfg, d + 1e-9)[0]
        assert A1.shape[0] == A0.shape[0] + 1  # one more buffered command
    # f -> 0 and f -> 1 of the split-sample model reach the integer-delay plants
    w = np.array([2 * math.pi * 20.0])
    law = build_controller("lqr", cfg)
    L1 = M.build_loop(cfg, law, "ideal", 1).response(w)[0]
    for d in (1.0 - 1e-7, 1.0 + 1e-7):
        assert abs(M.build_loop(cfg, law, "ideal", d).response(w)[0] - L1) < 1e-5 * abs(L1)


def _pc_margins(loop):
    import control as ct
    w = M._grid(loop.T_s)
    w = w[w < math.pi / loop.T_s * (1 - 1e-6)]
    fr = ct.frequency_response(loop.L, w).complex.ravel()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        frd = ct.stability_margins((np.abs(fr), np.degrees(np.unwrap(np.angle(fr))), w), returnall=True)
    return frd, M.control_margins(loop)


CASES = [("ideal", 0.0), ("rig", 0.0), ("ideal", 1.0), ("rig", 0.5)]


@pytest.mark.parametrize("name", ["lqr", "gdi", "agdi"])
@pytest.mark.parametrize("sensor,delay", CASES)
@pytest.mark.slow
def test_margins_agree_with_python_control(cfg, laws, name, sensor, delay):
    loop = M.build_loop(cfg, laws[name], sensor, delay)
    m = M.margins(loop)
    (gm, pm, sm, wpc, wgc, wms), poly = _pc_margins(loop)
    T = loop.T_s
    # gain crossovers and phase margins: the same set
    assert len(wgc) == len(m["gain_crossovers_hz"]) >= 1
    np.testing.assert_allclose(np.sort(wgc) / (2 * math.pi), m["gain_crossovers_hz"], rtol=1e-6)
    np.testing.assert_allclose(pm, m["phase_margins_deg"], atol=1e-4)
    # python-control's default (polynomial, via a transfer function: ill-conditioned with the
    # poles clustered near z = 1) finds the same crossover among spurious ones, to 0.01 deg
    assert np.min(np.abs(poly["pm"] - m["phase_margin_deg"])) < 1e-2
    # phase crossovers below the Nyquist frequency: the same critical gains
    mine = sorted(k for k, f in zip(m["critical_gains"], m["phase_crossovers_hz"]) if f < 0.4999 / T)
    np.testing.assert_allclose(np.sort(gm), mine, rtol=1e-5)
    # modulus margin: the least |1 + L| (python-control lists every local minimum)
    if m["modulus_margin_hz"] < 0.499 / T:
        assert abs(np.min(sm) - m["modulus_margin"]) < 1e-6
    else:
        assert m["modulus_margin"] <= np.min(sm) + 1e-9
    assert "warning" not in m
    if m["stable"]:
        # the reported gain margin up is a critical gain and its delay margin PM / crossover
        assert m["gain_margin_up"] in m["critical_gains"]
        assert m["delay_margin_samples"] == pytest.approx(
            math.radians(m["phase_margin_deg"]) / (2 * math.pi * m["gain_crossover_hz"] * T), rel=1e-9)


@pytest.mark.parametrize("name", ["lqr", "gdi", "agdi"])
@pytest.mark.parametrize("sensor,delay", CASES + [("rig", 1.0), ("rig", 1.3)])
@pytest.mark.slow
def test_closed_loop_poles_are_the_eigenvalues_of_one_simulated_sample(cfg, laws, name, sensor, delay):
    A, keep = M.closed_loop_jacobian(cfg, laws[name], sensor, delay)
    ej = np.linalg.eigvals(A[np.ix_(keep, keep)])
    for model, tol in (("rk4", 1e-10), ("zoh", 1e-9)):
        el = M.build_loop(cfg, laws[name], sensor, delay, plant_model=model).closed_loop_poles()
        assert el.size == ej.size
        assert max(np.min(np.abs(e - ej)) for e in el) < tol
        assert max(np.min(np.abs(e - el)) for e in ej) < tol


def test_integer_delays_on_either_side_of_the_delay_margin(cfg, laws):
    for name in ("lqr", "gdi", "agdi"):
        m = M.margins(M.build_loop(cfg, laws[name], "ideal", 0))
        dm = m["delay_margin_samples"]
        assert 1 < dm < 10
        below, above = math.floor(dm), math.ceil(dm)
        assert M.build_loop(cfg, laws[name], "ideal", below).spectral_radius() < 1
        assert M.build_loop(cfg, laws[name], "ideal", above).spectral_radius() > 1
        # with D samples in the loop the margin left is the margin minus D
        m1 = M.margins(M.build_loop(cfg, laws[name], "ideal", 1))
        assert m1["delay_margin_samples"] == pytest.approx(dm - 1, abs=1e-6)
    # the exact (split-sample) critical delay is close to PM / crossover
    dm = M.margins(M.build_loop(cfg, laws["lqr"], "rig", 0))["delay_margin_samples"]
    exact = M.critical_delay(cfg, laws["lqr"], "rig")
    assert abs(exact - dm) < 0.01
    assert M.build_loop(cfg, laws["lqr"], "rig", exact - 0.002).spectral_radius() < 1
    assert M.build_loop(cfg, laws["lqr"], "rig", exact + 0.002).spectral_radius() > 1


def _grows(X, n=500):
    """Amplitude of x_c over the last n samples, relative to the initial offset x_c(0)."""
    return np.max(np.abs(X[-n:, 0])) / abs(X[0, 0])


@pytest.mark.parametrize("name", ["lqr", "gdi", "agdi"])
def test_gain_margin_predicts_the_simulated_oscillation(cfg, laws, name):
    """Nonlinear loop built from the simulator's Functions (RK4 plant, filter, law.step,
    voltage limit), rig sensing: 0.9x the gain margin decays, 1.1x grows."""
    m = M.margins(M.build_loop(cfg, laws[name], "rig", 0))
    gm = m["gain_margin_up"]
    assert 1.0 < gm < 2.0
    x0 = [1e-6, 0, 0, 0]
    stable = M.simulate_closed_loop(cfg, laws[name], "rig", 0, 3000, x0, gain=0.9 * gm)
    growing = M.simulate_closed_loop(cfg, laws[name], "rig", 0, 3000, x0, gain=1.1 * gm)
    assert _grows(stable) < 0.1
    assert _grows(growing) > 100
    # the oscillation is at the phase crossover of the gain margin
    u = np.diff(growing[-1000:, 0])
    f_sim = np.argmax(np.abs(np.fft.rfft(u * np.hanning(u.size)))) / (u.size * cfg.sampling.T_s)
    assert abs(f_sim - m["phase_crossover_up_hz"]) < 3.0


def test_delay_margin_predicts_the_simulated_oscillation(cfg, laws):
    """Delays below and above the margin, integer (ideal sensing) and fractional (rig: the
    simulated plant is stepped f T_s with the older command, then (1 - f) T_s)."""
    x0 = [1e-6, 0, 0, 0]
    m = M.margins(M.build_loop(cfg, laws["lqr"], "rig", 0))
    dm = m["delay_margin_samples"]
    assert 0.3 < dm < 0.9
    assert _grows(M.simulate_closed_loop(cfg, laws["lqr"], "rig", dm - 0.1, 3000, x0)) < 0.1
    assert _grows(M.simulate_closed_loop(cfg, laws["lqr"], "rig", dm + 0.1, 3000, x0)) > 100
    dm_i = M.margins(M.build_loop(cfg, laws["lqr"], "ideal", 0))["delay_margin_samples"]
    assert _grows(M.simulate_closed_loop(cfg, laws["lqr"], "ideal", math.floor(dm_i), 3000, x0)) < 0.1
    assert _grows(M.simulate_closed_loop(cfg, laws["lqr"], "ideal", math.ceil(dm_i), 3000, x0)) > 100


def test_twin_with_one_sample_delay_oscillates_exactly_when_the_margin_says(cfg):
    """The rig-like twin (lfjc.sim.twin, one-sample computation delay, filtered velocities; no
    noise, friction or quantization): the default LQR has less than one sample of delay margin
    with rig sensing and ends in a limit cycle; a softer LQR with more than one holds."""
    from lfjc.sim.twin import TwinLoop
    n = 3000
    seen = {}
    for pb in (cfg.lqr.position_budget, 0.01):
        c = cfg.replace("lqr", position_budget=pb).replace("twin", computation_delay=True)
        law = build_controller("lqr", c)
        dm0 = M.margins(M.build_loop(c, law, "rig", 0))["delay_margin_samples"]
        res = TwinLoop(c, law, backend="vm").run_refs(np.zeros((n, 5)), x0=np.array([1e-6, 0, 0, 0]))
        seen[pb] = (dm0, res)
    dm_default, res_default = seen[cfg.lqr.position_budget]
    dm_soft, res_soft = seen[0.01]
    assert dm_default < 1 < dm_soft
    lim = cfg.limits.voltage_limit
    assert np.max(np.abs(res_default.u[-500:])) == pytest.approx(lim)      # saturating limit cycle
    assert np.max(np.abs(res_soft.x[-500:, 0])) < 1e-3 * 1e-6               # decayed from 1 um


@pytest.mark.slow
def test_margins_cli_json_and_plot(tmp_path, capsys):
    plot = tmp_path / "m.svg"
    assert main(["margins", "--controller", "lqr", "--sensor", "rig", "--json", "--plot", str(plot),
                 "--config", str(OLD_DEFAULTS)]) == 0
    m = json.loads(capsys.readouterr().out)
    assert plot.stat().st_size > 1000
    assert m["controller"] == "lqr" and m["sensor"] == "rig" and m["stable"]
    assert m["delay_margin_samples"] == pytest.approx(m["delay_margin_ms"] / 1.0, rel=1e-12)  # T_s = 1 ms
    assert not m["targets"]["modulus_margin_ge_0_5"]
    assert main(["margins", "--controller", "gdi", "--delay", "1", "--sensor", "rig", "--config", str(OLD_DEFAULTS)]) == 0
    out = capsys.readouterr().out
    assert "UNSTABLE" in out
    assert main(["margins", "--controller", "gdi", "--delay", "1", "--sensor", "rig"]) == 0  # the shipped defaults
    out = capsys.readouterr().out
    assert "UNSTABLE" not in out and "modulus margin >= 0.5 met" in out


@pytest.mark.parametrize("argv,msg", [
    (["--controller", "lqr", "--plot", "{d}/m.jpg"], "must end in"),
    (["--controller", "lqr", "--plot", "{d}/missing/m.png"], "does not exist"),
    (["--controller", "lqr", "--delay", "-0.5"], "--delay"),
    (["--controller", "lqr", "--delay", "nan"], "--delay"),
    (["--controller", "lqr", "--delay", "100"], "at most"),
    (["--controller", "pid"], "invalid choice"),
    (["--controller", "lqr", "--config", "{d}/none.toml"], "no such file"),
])
def test_margins_cli_bad_input(tmp_path, capsys, argv, msg):
    argv = [a.replace("{d}", str(tmp_path)) for a in argv]
    assert main(["margins", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("lfjc: error:") and "\n" not in err and msg in err
    assert list(tmp_path.rglob("*")) == []


def test_docs_table_is_what_lfjc_margins_gives():
    """Every row of both tables in docs/margins.md (the previous defaults, whose command names
    their config, and the shipped ones) against a fresh analysis."""
    text = (ROOT / "docs" / "margins.md").read_text()
    rows = re.findall(r"^\| (lqr|gdi|agdi) \| (ideal|rig) \| (\d) \|(.*)$", text, re.M)
    assert len(rows) == 24
    configs = {}
    for name, sensor, d, rest in rows:
        cells = [c.strip() for c in rest.strip().strip("|").split("|")]
        m_cfg = re.fullmatch(r"`lfjc margins --controller (\w+) --sensor (\w+) --delay (\d)( --config (\S+))?`",
                             cells[8])
        assert m_cfg and m_cfg.group(1, 2, 3) == (name, sensor, d), cells[8]
        path = m_cfg.group(5)
        if path not in configs:
            configs[path] = load_config(ROOT / path if path else None)
        m = M.analyze(configs[path], name, sensor, float(d), exact_delay=False)
        assert cells[0] == f"{m['spectral_radius']:.4f}"
        expect = ([f"{m['delay_margin_samples']:.2f}",
                   "inf" if m["gain_margin_up_db"] is None else f"{m['gain_margin_up_db']:.1f}",
                   "inf" if m["gain_margin_down_db"] is None else f"{m['gain_margin_down_db']:.1f}",
                   f"{m['phase_margin_deg']:.1f}"] if m["stable"] else ["unstable"] * 3
                  + [f"({m['phase_margin_deg']:.1f})"])
        assert cells[1:5] == expect, (name, sensor, d, path)
        assert cells[5] == f"{m['gain_crossovers_hz'][0]:.1f}"
        assert cells[6] == f"{m['modulus_margin']:.3f}"
        assert cells[7] == f"{sum(m['targets'].values())}/4"
    assert set(configs) == {None, "configs/tuning/defaults_2026-12-13.toml"}


# ---------------------------------------------------------------- the shipped defaults

@pytest.fixture(scope="module")
def shipped():
    return load_config(None)


@pytest.mark.slow
def test_shipped_defaults_meet_the_margin_targets_in_the_rig_loop(shipped):
    """Every shipped controller, rig sensing, one sample of computation delay: the four
    targets of lfjc.studies.margins on the nominal plant; LQR, GDI and AGDI also on 8 plants of the
    +-20 % box (the LQI misses the modulus margin there by 0.003: docs/tuning.md, section 8)."""
    from lfjc.studies.tune import plant_configs, worst_margins
    plants = plant_configs(shipped, 8, 0)
    for name in ("lqr", "gdi", "agdi", "lqi"):
        m = M.analyze(shipped, name, "rig", 1, exact_delay=False)
        assert all(m["targets"].values()), (name, m["targets"])
        w = worst_margins(shipped, name, plants)
        assert w["met"] if name != "lqi" else (w["stable"] and w["modulus_margin"] > 0.49), name


@pytest.mark.parametrize("sensor,delay", [("rig", 1.0), ("rig", 0.5), ("ideal", 0.0)])
def test_delay_design_poles_are_the_eigenvalues_of_one_simulated_sample(shipped, sensor, delay):
    """The LQR designed with the delay (state z = u_prev in the loop) as implemented: the
    linear loop's poles against the Jacobian of one simulated closed-loop sample."""
    law = build_controller("lqr", shipped)
    assert shipped.lqr.design == "delay" and law.p.size == 5 and law.p[4] != 0
    A, keep = M.closed_loop_jacobian(shipped, law, sensor, delay)
    ej = np.linalg.eigvals(A[np.ix_(keep, keep)])
    el = M.build_loop(shipped, law, sensor, delay, plant_model="rk4").closed_loop_poles()
    assert el.size == ej.size
    assert max(np.min(np.abs(e - ej)) for e in el) < 1e-10


def test_delay_design_is_the_riccati_solution_of_the_delayed_plant(shipped):
    """K of design = "delay" against an independent construction: the closed loop of the
    augmented plant [x; u_prev] under u = -K [x; u_prev] has the optimal cost-to-go P of the
    DARE (P = Q + A_cl' P A_cl + K' R K), and its gains beat nearby perturbed ones."""
    from scipy.linalg import solve_discrete_lyapunov
    from lfjc.derive.lqr import bryson_weights, zoh
    A, B = linearize(shipped)
    Ad, Bd = zoh(A, B, shipped.sampling.T_s)
    Aa = np.block([[Ad, Bd], [np.zeros((1, 5))]])
    Ba = np.vstack([np.zeros((4, 1)), [[1.0]]])
    Q, R = bryson_weights(shipped.lqr)
    Qa = np.zeros((5, 5))
    Qa[:4, :4] = Q
    K = build_controller("lqr", shipped).p.reshape(1, 5)

    def cost(K):
        Acl = Aa - Ba @ K
        if np.max(np.abs(np.linalg.eigvals(Acl))) >= 1:
            return np.inf
        return np.trace(solve_discrete_lyapunov(Acl.T, Qa + K.T @ R @ K))
    c0 = cost(K)
    rng = np.random.default_rng(1)
    for _ in range(20):
        assert cost(K * (1 + 1e-3 * rng.standard_normal(K.shape))) > c0
    state = build_controller("lqr", shipped.replace("lqr", design="state")).p
    assert state.size == 4 and not np.allclose(state, K[0, :4], rtol=1e-3)


def test_shipped_defaults_hold_on_the_twin_where_the_old_ones_limit_cycle(cfg, shipped):
    """The rig-like twin with its one-sample delay and filtered velocities (no noise, friction
    or quantization), from 1 um off rest: every shipped controller decays, every previous
    default ends at the voltage limit."""
    from lfjc.sim.twin import TwinLoop
    n = 3000
    for name in ("lqr", "gdi", "agdi"):
        for c, decays in ((shipped, True), (cfg, False)):
            c = c.replace("twin", computation_delay=True)
            law = build_controller(name, c)
            res = TwinLoop(c, law, backend="vm").run_refs(np.zeros((n, 5)), x0=np.array([1e-6, 0, 0, 0]))
            if decays:
                assert np.max(np.abs(res.x[-500:, 0])) < 1e-2 * 1e-6, name
            else:
                assert np.max(np.abs(res.u[-500:])) == pytest.approx(c.limits.voltage_limit), name
