"""The rig-like twin: off-by-default options reduce it to the simulator's paths, each option
does what it says, the chirp excitation, the [twin] overlay and the Tables 3-4 command."""

import numpy as np
import pytest

from lfjc.cli import main
from lfjc.core.config import ConfigError
from lfjc.derive.lqr import build_lqr
from lfjc.signals.excitation import CHIRP_FREQUENCY_RATIO, chirp_samples
from lfjc.model import PARAM_NAMES, param_vector, plant_step_parametric
from lfjc.signals.reference import reference_samples
from lfjc.sim.simulate import ClosedLoop
from lfjc.sim.twin import TwinLoop, apply_twin_overlay, default_twin_overlay, twin_plant_step, twin_theta


@pytest.fixture(scope="module")
def lqr(cfg):
    """The LQR as static state feedback (design "state"), which these checks recompute."""
    return build_lqr(cfg.replace("lqr", design="state"))


def test_default_twin_options_are_all_off(cfg):
    tw = cfg.twin
    assert (tw.coulomb_c, tw.coulomb_jc, tw.noise_std) == (0.0, 0.0, 0.0)
    assert not tw.computation_delay and not tw.quantization
    assert np.array_equal(twin_theta(cfg)[:len(PARAM_NAMES)], param_vector(cfg))


def test_twin_with_quantization_only_equals_the_rig_sensor_path(cfg, lqr):
    c = cfg.replace("twin", quantization=True)
    a = ClosedLoop(c, lqr, "rig").run("square", duration=2.5)
    b = TwinLoop(c, lqr).run("square", duration=2.5)
    assert np.max(np.abs(a.x - b.x)) < 1e-12, np.max(np.abs(a.x - b.x))
    assert np.max(np.abs(a.u - b.u)) < 1e-9, np.max(np.abs(a.u - b.u))


def test_friction_free_twin_plant_equals_the_model_step(cfg):
    T_s, n = cfg.sampling.T_s, cfg.sampling.rk4_substeps
    ref = plant_step_parametric(T_s, n)
    th = twin_theta(cfg)
    x = np.array([0.01, -0.02, 0.3, -0.1])
    for friction in (False, True):  # with friction terms present but zero forces
        tw = twin_plant_step(T_s, n, cfg.twin.coulomb_velocity, friction)
        assert np.allclose(np.array(tw(x, 2.0, th)), np.array(ref(x, 2.0, th[:13])), rtol=0, atol=1e-15)


def test_coulomb_friction_opposes_motion_with_a_smooth_sign(cfg):
    T_s, n = cfg.sampling.T_s, cfg.sampling.rk4_substeps
    tw = twin_plant_step(T_s, n, cfg.twin.coulomb_velocity, True)
    th0 = twin_theta(cfg)
    th = th0.copy()
    th[-2:] = [1.0, 0.5]
    x = np.array([0.0, 0.0, 0.2, -0.2])  # v >> coulomb_velocity: full Coulomb force
    dv = (np.array(tw(x, 0.0, th)) - np.array(tw(x, 0.0, th0))).ravel()[2:]
    J_eq, m_jc = cfg.plant.J_eq, cfg.plant.m_jc
    assert dv[0] == pytest.approx(-1.0 / J_eq * T_s, rel=2e-2)
    assert dv[1] == pytest.approx(+0.5 / m_jc * T_s, rel=2e-2)
    # at rest the smooth sign is zero: no force
    x0 = np.zeros(4)
    assert np.array_equal(np.array(tw(x0, 0.0, th)), np.array(tw(x0, 0.0, th0)))


@pytest.mark.parametrize("coulomb", [0.0, 0.5])
def test_compiled_twin_plant_equals_the_identification_model(cfg, lqr, coulomb):
    """The loop's plant (per-run coefficients) replays through twin_plant_step (symbolic
    parameters, used by lfjc identify) to rounding."""
    c = cfg.replace("twin", coulomb_c=coulomb, coulomb_jc=coulomb / 4, mismatch_K_s=1.3)
    res = TwinLoop(c, lqr).run("sine", duration=1.0)
    step = twin_plant_step(c.sampling.T_s, c.sampling.rk4_substeps, c.twin.coulomb_velocity, coulomb > 0)
    th = twin_theta(c)
    x = res.x[0]
    for k in range(res.t.size - 1):
        x = np.array(step(x, res.u[k], th)).ravel()
        assert np.max(np.abs(x - res.x[k + 1])) < 1e-12, k


def test_computation_delay_applies_each_command_one_sample_late(cfg, lqr):
    refs = reference_samples("sine", np.arange(1500) * cfg.sampling.T_s, 0.2, 0.02)
    c = cfg.replace("twin", computation_delay=True)
    res = TwinLoop(c, lqr).run_refs(refs)
    # Recompute the command the LQR gave at each sample from what it saw.
    K = lqr.p
    x_ref = np.column_stack([refs[:, 0], refs[:, 0], refs[:, 1], refs[:, 1]])
    cmd = np.clip(-(res.y - x_ref) @ K, -10, 10)
    assert res.u[0] == 0.0
    assert np.allclose(res.u[1:], cmd[:-1], atol=1e-12)


def test_measurement_noise_is_seeded_and_has_the_configured_std(cfg, lqr):
    c = cfg.replace("twin", noise_std=1e-4, noise_seed=3)
    loop = TwinLoop(c, lqr)
    a, b = loop.run("sine", duration=2.0), loop.run("sine", duration=2.0)
    assert np.array_equal(a.y, b.y)
    err = a.y[:, :2] - a.x[:, :2]
    assert np.std(err) == pytest.approx(1e-4, rel=0.05)


def test_mismatch_factors_change_only_the_simulated_plant(cfg, lqr):
    c = cfg.replace("twin", mismatch_K_s=1.2, mismatch_B_eqjc=2.0)
    th = twin_theta(c)
    assert th[PARAM_NAMES.index("K_s")] == pytest.approx(1.2 * cfg.plant.K_s)
    assert th[PARAM_NAMES.index("B_eqjc")] == pytest.approx(2.0 * cfg.plant.B_eqjc)
    assert np.array_equal(build_lqr(c.replace("lqr", design="state")).p, lqr.p)  # the controller keeps the config's model


def test_batched_runs_equal_single_runs(cfg, lqr):
    refs = reference_samples("square", np.arange(2300) * cfg.sampling.T_s, 0.2, 0.02)
    th = np.tile(twin_theta(cfg), (3, 1))
    th[1, PARAM_NAMES.index("K_s")] *= 0.8
    th[2, PARAM_NAMES.index("m_jc")] *= 1.2
    batch = TwinLoop(cfg, lqr, batch=4).run_batch(refs, th)
    single = TwinLoop(cfg, lqr)
    for i in range(3):
        assert np.array_equal(batch[i, :, :4], single.run_refs(refs, theta=th[i]).x)


def test_chirp_derivatives_match_finite_differences():
    t = np.linspace(0, 10, 200001)
    r = chirp_samples(t, 0.2, 0.02)
    h = t[1] - t[0]
    for k in range(4):
        fd = np.gradient(r[:, k], h)
        inner = slice(10, -10)
        scale = np.max(np.abs(r[:, k + 1]))
        assert np.max(np.abs(fd[inner] - r[inner, k + 1])) < 1e-4 * scale, k
    assert np.max(np.abs(r[:, 0])) <= 0.02 + 1e-15


def test_chirp_sweeps_one_decade_from_the_configured_frequency():
    t = np.arange(10001) * 1e-3  # t_end = 10 s
    r = chirp_samples(t, 0.2, 0.02)
    assert r[0, 1] == pytest.approx(0.02 * 2 * np.pi * 0.2)                        # starts at f0
    assert abs(r[-1, 1]) <= 0.02 * 2 * np.pi * 0.2 * CHIRP_FREQUENCY_RATIO + 1e-12  # ends at 10 f0
    cycles = 0.2 * 10 + 0.5 * (CHIRP_FREQUENCY_RATIO - 1) * 0.2 * 10  # integral of f(t) dt
    crossings = np.count_nonzero(np.diff(np.signbit(r[1:, 0])))
    assert abs(crossings - 2 * cycles) <= 1
    np.testing.assert_allclose(reference_samples("chirp", t, 0.2, 0.02, 0.01)[:, 0], r[:, 0] + 0.01)


def test_paper_references_unchanged_by_the_chirp():
    t = np.arange(5000) * 1e-3
    sq = reference_samples("square", t, 0.2, 0.02)
    assert set(np.unique(sq[:, 0])) == {-0.02, 0.02} and not sq[:, 1:].any()
    with pytest.raises(ValueError, match="chirp"):
        reference_samples("prbs", t, 0.2, 0.02)


def test_twin_overlay_merges_and_validates(cfg, tmp_path):
    c = apply_twin_overlay(cfg, default_twin_overlay())
    assert c.twin.quantization and c.twin.computation_delay and c.twin.mismatch_K_s == 1.2
    assert c.plant == cfg.plant
    p = tmp_path / "o.toml"
    p.write_text("[twin]\nnoise_std = 2e-5\n")
    assert apply_twin_overlay(cfg, p).twin.noise_std == 2e-5
    p.write_text("[twin]\nnoise_std = -1.0\n")
    with pytest.raises(ConfigError, match=r"\[twin\]\.noise_std"):
        apply_twin_overlay(cfg, p)
    p.write_text("[plant]\nK_s = 1.0\n")
    with pytest.raises(ConfigError, match="only a \\[twin\\]"):
        apply_twin_overlay(cfg, p)


@pytest.mark.slow
def test_twin_compare_writes_tables_beside_the_paper(tmp_path, capsys):
    out = tmp_path / "tc"
    assert main(["twin-compare", "--out", str(out), "--duration", "2"]) == 0
    md = (out / "twin_tables.md").read_text()
    assert "Table 3 analogue" in md and "Table 4 analogue" in md and "7.2477" in md
    assert "of 4 twin cells (paper's experiment: 3 of 4)" in md
    for f in ("twin_square.png", "twin_sine.png", "twin_metrics.json", "twin_agdi_sine.csv"):
        assert (out / f).stat().st_size > 0, f
