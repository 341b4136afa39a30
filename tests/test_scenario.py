"""Plant scenarios: the loader refuses bad files in one line; every simulator takes them;
rig.toml is configs/twin_rig.toml; delays (integer and fractional), disturbances and the
position limit do what they say."""

import json

import numpy as np
import pytest

from lfjc.cli import main
from lfjc.core.config import ConfigError
from lfjc.derive import build_controller
from lfjc.sim.loop import LoopOptions, loop_sample, plant_parameters
from lfjc.model import param_vector, plant_step_parametric
from lfjc.sim.scenario import SCENARIO_DIR, Scenario, load_scenario, parse_scenario
from lfjc.sim.simulate import ClosedLoop
from lfjc.sim.twin import TwinLoop, apply_twin_overlay, default_twin_overlay

GOOD = '[scenario]\nname = "x"\n'


@pytest.fixture(scope="module")
def lqr(cfg):
    """The LQR as static state feedback (design "state"), which these checks recompute."""
    return build_controller("lqr", cfg.replace("lqr", design="state"))


@pytest.mark.parametrize("text, message", [
    ('[scenario]\nname = "x"\n[bogus]\n', "[bogus]: unknown section"),
    ('[sensor]\npath = "rig"\n', "[scenario]: missing section"),
    ('[scenario]\ndescription = "no name"\n', "[scenario].name: expected a non-empty name"),
    (GOOD + '[delay]\nsamples = 3\n', "[delay].samples: must be <= 2"),
    (GOOD + '[delay]\nsamples = -0.5\n', "[delay].samples: must be >= 0"),
    (GOOD + '[delay]\nsamples = "one"\n', "[delay].samples: expected a number"),
    (GOOD + '[delay]\nsample = 1\n', "[delay].sample: unknown key"),
    (GOOD + '[sensor]\npath = "lab"\n', "[sensor].path: must be one of ideal, rig"),
    (GOOD + '[sensor]\nquantization = 1\n', "[sensor].quantization: expected true or false"),
    (GOOD + '[sensor]\nnoise_std = 1e-5\n', "[sensor].noise_std: needs path = \"rig\""),
    (GOOD + '[friction]\ncoulomb_c = -1\n', "[friction].coulomb_c: must be >= 0"),
    (GOOD + '[mismatch]\nK_z = 1.2\n', "[mismatch].K_z: unknown key"),
    (GOOD + '[mismatch]\nK_s = 0\n', "[mismatch].K_s: must be > 0"),
    (GOOD + '[disturbance]\nkind = "cart_force"\n', "write it as [[disturbance]]"),
    (GOOD + '[[disturbance]]\nkind = "wind"\nshape = "step"\namplitude = 1\ntime = 0\n',
     "[[disturbance]] 1.kind: must be one of"),
    (GOOD + '[[disturbance]]\nkind = "voltage"\nshape = "ramp"\namplitude = 1\ntime = 0\n',
     "[[disturbance]] 1.duration: a ramp needs duration > 0"),
    (GOOD + '[[disturbance]]\nkind = "voltage"\nshape = "step"\namplitude = 11\ntime = 0\n',
     "[[disturbance]] 1.amplitude: must be <= 10"),
    (GOOD + '[[disturbance]]\nkind = "voltage"\nshape = "step"\ntime = 0\n', "1.amplitude: missing key"),
    ('[scenario\n', "not valid TOML"),
])
def test_bad_scenario_files_give_one_line(tmp_path, capsys, text, message):
    with pytest.raises(ConfigError) as exc:
        parse_scenario(text, "s.toml")
    assert message in str(exc.value) and "\n" not in str(exc.value)
    f = tmp_path / "bad.toml"
    f.write_text(text)
    out = tmp_path / "run.csv"
    assert main(["simulate", "--controller", "lqr", "--reference", "sine", "--duration", "0.1",
                 "--scenario", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lfjc: error: ") and err.count("\n") == 1 and message in err
    assert not out.exists()


def test_every_shipped_scenario_loads():
    names = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
    assert {"nominal", "delay1", "cart_force_step", "joint_force_step", "friction", "mismatch", "rig"} <= set(names)
    for n in names:
        sc = load_scenario(SCENARIO_DIR / f"{n}.toml")
        assert sc.name == n and len(sc.sha256) == 64
    sc = load_scenario("cart_force_step")  # a bare name is looked up in configs/scenarios/
    assert sc.disturbances[0].amplitude == 1.0 and sc.disturbances[0].time == 3.0


def test_rig_scenario_is_the_twin_rig_overlay(cfg):
    rig = load_scenario(SCENARIO_DIR / "rig.toml")
    tcfg = apply_twin_overlay(cfg, default_twin_overlay())
    twin = Scenario.from_twin(tcfg)
    for f in ("sensor", "quantization", "noise_std", "noise_seed", "delay", "coulomb_c", "coulomb_jc",
              "coulomb_velocity", "viscous_c", "viscous_jc"):
        assert getattr(rig, f) == getattr(twin, f), f
    assert np.array_equal(rig.plant_theta(cfg), twin.plant_theta(cfg))
    law = build_controller("gdi", cfg)
    a = TwinLoop(cfg, law, scenario=rig).run("square", 1.0)
    b = TwinLoop(tcfg, law).run("square", 1.0)
    assert np.max(np.abs(a.x - b.x)) <= 1e-12 and np.max(np.abs(a.u - b.u)) <= 1e-12


def test_nominal_scenario_is_the_ideal_simulator(cfg, lqr):
    a = TwinLoop(cfg, lqr, scenario=load_scenario(SCENARIO_DIR / "nominal.toml")).run("square", 2.0)
    b = ClosedLoop(cfg, lqr, "ideal").run("square", 2.0)
    assert np.max(np.abs(a.x - b.x)) <= 1e-12 and np.max(np.abs(a.u - b.u)) <= 1e-12


def test_delay_one_equals_the_twin_computation_delay():
    """Two code paths run here, on one machine: a scenario's one-sample delay and the twin's
    ``computation_delay`` switch compute the same loop (to rounding: 1e-12 on states of order
    0.01-1 and a command of order 10 V)."""
    from lfjc.core.config import PROJECT_ROOT, load_config
    cfg = load_config(PROJECT_ROOT / "configs" / "tuning" / "defaults_2026-12-13.toml")
    for name in ("lqr", "gdi", "agdi"):
        law = build_controller(name, cfg)
        r = TwinLoop(cfg, law, scenario=Scenario("d1", sensor="rig", delay=1.0)).run("square", 1.5)
        ref = TwinLoop(cfg.replace("twin", computation_delay=True), law).run("square", 1.5)
        assert np.max(np.abs(np.column_stack([r.x, r.u]) - np.column_stack([ref.x, ref.u]))) <= 1e-12, name


@pytest.mark.parametrize("delay", [1.0, 2.0])
@pytest.mark.slow
def test_integer_delay_applies_each_command_that_many_samples_late(cfg, lqr, delay):
    r = TwinLoop(cfg, lqr, scenario=Scenario("d", delay=delay)).run("sine", 1.0)
    m = int(delay)
    assert np.all(r.u[:m] == 0)
    c = np.array([float(lqr.step(r.y[k], r.ref[k], 0, lqr.p)[0]) for k in range(r.t.size - m)])
    assert np.max(np.abs(r.u[m:] - c)) <= 1e-12


@pytest.mark.slow
def test_fractional_delay_splits_the_step_at_the_switch(cfg, lqr):
    """One sample with delay f: the held command c_{k-1} for f T_s, then c_k: the model's RK4
    over the two sub-intervals; f -> 0 and f -> 1 approach delays 0 and 1."""
    T_s, n = cfg.sampling.T_s, cfg.sampling.rk4_substeps
    theta = Scenario("x").plant_theta(cfg)
    x = np.array([0.01, -0.005, 0.2, -0.1])
    for f in (0.25, 0.5, 0.8):
        opts = LoopOptions(delay=f, plant="affine")
        smp = loop_sample(cfg, lqr, opts)
        c_prev = 3.0
        s = np.concatenate([x, [0.0], np.zeros(4), [c_prev]])
        s_next, log = smp(s, np.zeros(5), lqr.p, plant_parameters(cfg, opts)(theta))
        c = float(lqr.step(x, np.zeros(5), 0, lqr.p)[0])
        x_mid = plant_step_parametric(f * T_s, n)(x, c_prev, theta[:13])
        x_ref = np.array(plant_step_parametric((1 - f) * T_s, n)(x_mid, c, theta[:13])).ravel()
        assert np.max(np.abs(np.array(s_next).ravel()[:4] - x_ref)) < 1e-14
        assert float(log[8]) == c and float(s_next[-1]) == c
    runs = {d: TwinLoop(cfg, lqr, scenario=Scenario("d", delay=d)).run("square", 1.0)
            for d in (0.0, 1e-9, 0.5, 1 - 1e-9, 1.0)}
    assert np.max(np.abs(runs[1e-9].x - runs[0.0].x)) < 1e-8
    assert np.max(np.abs(runs[1 - 1e-9].x - runs[1.0].x)) < 1e-8
    mid = np.max(np.abs(runs[0.5].x - runs[0.0].x))
    assert 1e-6 < mid < np.max(np.abs(runs[1.0].x - runs[0.0].x))


@pytest.mark.slow
def test_cart_force_step_offset_is_the_hand_computation_for_lqr(cfg, lqr):
    """LQR has no integral action: a constant force F on the cart at rest is balanced by the
    motor, u = -F / force_per_volt, and u = -(K_xc + K_xjc) X with x_c = x_jc = X (spring
    unloaded at rest): X = F / (force_per_volt (K_xc + K_xjc))."""
    sc = load_scenario(SCENARIO_DIR / "cart_force_step.toml")
    loop = TwinLoop(cfg, lqr, scenario=sc)
    refs = np.zeros((8000, 5))
    r = loop.run_refs(refs)
    assert np.max(np.abs(r.x[:2999])) == 0.0  # nothing before 3 s
    K = lqr.p
    X = 1.0 / (cfg.plant.force_per_volt * (K[0] + K[1]))
    assert r.x[-1, 0] == pytest.approx(X, rel=1e-6) and r.x[-1, 1] == pytest.approx(X, rel=1e-6)
    assert r.u[-1] == pytest.approx(-1.0 / cfg.plant.force_per_volt, rel=1e-6)
    # the same force through the other plant forms (friction form with zero Coulomb forces)
    coef = TwinLoop(cfg, lqr, scenario=sc.replace(coulomb_c=1e-300)).run_refs(refs)
    assert np.max(np.abs(coef.x - r.x)) < 1e-9


def test_cart_force_step_moves_the_gdi_response(cfg):
    gdi = build_controller("gdi", cfg)
    a = TwinLoop(cfg, gdi, scenario=load_scenario("cart_force_step")).run("sine", 5.0)
    b = ClosedLoop(cfg, gdi, "ideal").run("sine", 5.0)
    k3 = 3000
    assert np.max(np.abs(a.x[:k3] - b.x[:k3])) <= 1e-12
    # GDI rejects it fast (about 0.1 mm) and ends up cancelling the force with the motor
    assert np.max(np.abs(a.x[k3 + 1:, 0] - b.x[k3 + 1:, 0])) > 5e-5
    du = np.mean(a.u[4000:] - b.u[4000:])
    assert du == pytest.approx(-1.0 / cfg.plant.force_per_volt, rel=1e-3)


def test_joint_force_is_unmatched(cfg, lqr):
    """0.2 N on the joint cart at rest: the spring carries it, x_c - x_jc = -F / K_s."""
    sc = load_scenario("joint_force_step")
    r = TwinLoop(cfg, lqr, scenario=sc).run_refs(np.zeros((8000, 5)))
    assert r.x[-1, 0] - r.x[-1, 1] == pytest.approx(-0.2 / cfg.plant.K_s, rel=1e-6)


def test_voltage_offset_enters_at_the_motor(cfg, lqr):
    sc = load_scenario("voltage_offset_ramp")
    r = TwinLoop(cfg, lqr, scenario=sc).run_refs(np.zeros((8000, 5)))
    assert r.u[-1] == pytest.approx(-0.5, rel=1e-6)  # the loop cancels the offset at rest


def test_position_limit_stops_the_simulator_like_the_harness(cfg, lqr, tmp_path, capsys):
    res = ClosedLoop(cfg, lqr, "ideal").run("sine", 3.0, amplitude=0.4)
    lim = cfg.limits.position_limit
    k = int(np.flatnonzero(np.any(np.abs(res.y[:, :2]) > lim, axis=1))[0])
    st = res.stopped_at_limit(lim)
    assert st.exit_reason == "position_limit" and st.stop_step == k and st.t.size == k + 1
    assert st.u[-1] == 0.0 and np.array_equal(st.u[:-1], res.u[:k])
    assert ClosedLoop(cfg, lqr, "ideal").run("sine", 1.0).stopped_at_limit(lim).exit_reason == "completed"
    # Through the CLI a reference beyond the limit is refused up front, so a force the motor
    # cannot hold (40 N > 10 V x 1.73 N/V) pushes the cart out instead.
    push = tmp_path / "push.toml"
    push.write_text('[scenario]\nname = "push"\ndescription = "40 N on the cart"\n\n'
                    '[[disturbance]]\nkind = "cart_force"\nshape = "step"\namplitude = 40.0\ntime = 0.5\n')
    out = tmp_path / "run.csv"
    rc = main(["simulate", "--controller", "lqr", "--reference", "sine", "--duration", "3",
               "--scenario", str(push), "--out", str(out)])
    assert rc == 10
    assert "position limit" in capsys.readouterr().err
    meta = json.loads((tmp_path / "run.csv.json").read_text())
    k = meta["stop_step"]
    assert meta["exit_reason"] == "position_limit" and 500 < k < 3000
    rows = out.read_text().splitlines()
    assert len(rows) == k + 2  # header + rows 0..k
    u_col = rows[0].split(",").index("u")
    assert float(rows[-1].split(",")[u_col]) == 0.0


def test_simulated_log_records_the_scenario(tmp_path, capsys):
    out = tmp_path / "run.csv"
    f = SCENARIO_DIR / "delay1.toml"
    assert main(["simulate", "--controller", "lqr", "--reference", "square", "--duration", "1",
                 "--scenario", str(f), "--out", str(out), "--json"]) == 0
    meta = json.loads((tmp_path / "run.csv.json").read_text())
    assert meta["scenario"]["name"] == "delay1"
    import hashlib
    assert meta["scenario"]["sha256"] == hashlib.sha256(f.read_bytes()).hexdigest()
    assert json.loads(capsys.readouterr().out)["scenario"] == "delay1"
    assert main(["simulate", "--controller", "lqr", "--reference", "square", "--sensor", "rig",
                 "--scenario", str(f), "--out", str(out)]) == 2


@pytest.mark.slow
def test_twin_compare_and_montecarlo_take_a_scenario(tmp_path, cfg):
    rig = str(SCENARIO_DIR / "rig.toml")
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["twin-compare", "--out", str(a), "--duration", "0.5", "--scenario", rig]) == 0
    assert main(["twin-compare", "--out", str(b), "--duration", "0.5", "--twin", str(default_twin_overlay())]) == 0
    ma, mb = (json.loads((d / "twin_metrics.json").read_text()) for d in (a, b))
    assert ma["scenario"]["name"] == "rig"
    assert ma["metrics"] == mb["metrics"]  # the same runs, to the last digit
    assert json.loads((a / "twin_lqr_sine.csv.json").read_text())["scenario"]["name"] == "rig"
    from lfjc.studies.montecarlo import plant_thetas, run_montecarlo, sample_factors
    tcfg = apply_twin_overlay(cfg, default_twin_overlay())
    fac = sample_factors(5, 0.2, 0)
    assert np.array_equal(plant_thetas(cfg, fac, load_scenario(rig)), plant_thetas(tcfg, fac))
    r1 = run_montecarlo(cfg, ("lqr",), runs=3, duration=0.5, progress=False, scenario=load_scenario(rig), jobs=1)
    r2 = run_montecarlo(tcfg, ("lqr",), runs=3, duration=0.5, progress=False, jobs=1)
    assert np.array_equal(r1.runs["lqr"].itae_xc, r2.runs["lqr"].itae_xc)
    assert r1.scenario["name"] == "rig"


def test_differentiable_twin_takes_a_scenario(cfg, lqr):
    from lfjc.sim.diffsim import DiffSim
    rig = load_scenario(SCENARIO_DIR / "rig.toml")
    tcfg = apply_twin_overlay(cfg, default_twin_overlay())
    a = DiffSim(cfg, lqr, 0.3, "vm", "twin", rig).evaluate("square")
    b = DiffSim(tcfg, lqr, 0.3, "vm", "twin").evaluate("square")
    for k in a:
        assert a[k] == pytest.approx(b[k], rel=1e-12, abs=1e-15), k
    c = DiffSim(cfg, lqr, 0.3, "vm", "twin", rig.replace(delay=0.5)).evaluate("square")
    assert c["itae_xc"] != a["itae_xc"]
    assert param_vector(cfg).size == 13


@pytest.mark.slow
def test_tuner_takes_a_plant_scenario(tmp_path, capsys):
    out = tmp_path / "tuned.toml"
    f = str(SCENARIO_DIR / "delay_half.toml")
    # (one iteration from the shipped LQR already misses the rig-loop modulus margin on a sampled plant)
    assert main(["tune", "--controller", "lqr", "--scenario", "square", "--path", "twin", "--plant-scenario", f,
                 "--max-iter", "1", "--duration", "0.2", "--out", str(out), "--json", "--allow-unsafe"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["settings"]["plant_scenario"]["name"] == "delay_half" and out.exists()
    for extra in ([], ["--path", "twin", "--twin", "none"]):
        assert main(["tune", "--controller", "lqr", "--plant-scenario", f, "--out", str(tmp_path / "x.toml"),
                     *extra]) == 2
        assert "--plant-scenario" in capsys.readouterr().err
    assert main(["montecarlo", "--out", str(tmp_path), "--scenario", f, "--twin", str(default_twin_overlay())]) == 2
    assert main(["twin-compare", "--out", str(tmp_path), "--scenario", f, "--ablation"]) == 2
    assert not (tmp_path / "x.toml").exists()


def test_disturbance_shapes_and_viscous_friction(cfg):
    sc = parse_scenario(GOOD + '''
[friction]
viscous_c = 2.0
viscous_jc = 0.5
[mismatch]
B_eq = 1.5
[[disturbance]]
kind = "cart_force"
shape = "ramp"
amplitude = 2.0
time = 1.0
duration = 2.0
[[disturbance]]
kind = "cart_force"
shape = "pulse"
amplitude = 1.0
time = 2.0
duration = 0.5
[[disturbance]]
kind = "voltage"
shape = "step"
amplitude = -0.25
time = 0.5
''')
    t = np.array([0.0, 0.5, 1.0, 2.0, 2.4, 2.5, 3.0, 9.0])
    d = sc.disturbance_samples(t)
    assert np.allclose(d[:, 0], [0, 0, 0, 1 + 1, 1.4 + 1, 1.5, 2, 2])
    assert np.array_equal(d[:, 1], np.zeros(t.size))
    assert np.array_equal(d[:, 2], [0, -0.25, -0.25, -0.25, -0.25, -0.25, -0.25, -0.25])
    from lfjc.model import PARAM_NAMES
    th, th0 = sc.plant_theta(cfg), param_vector(cfg)
    i, j = PARAM_NAMES.index("B_eq"), PARAM_NAMES.index("B_eqjc")
    assert th[i] == th0[i] * 1.5 + 2.0 and th[j] == th0[j] + 0.5
    assert np.array_equal(np.delete(th[:13], [i, j]), np.delete(th0, [i, j]))


def test_a_scenario_that_is_not_a_regular_file_is_refused_without_blocking(tmp_path, capsys):
    import os
    fifo = tmp_path / "s.toml"
    os.mkfifo(fifo)
    out = tmp_path / "run.csv"
    assert main(["simulate", "--controller", "lqr", "--reference", "sine", "--duration", "1",
                 "--scenario", str(fifo), "--log", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a regular file" in err[0] and "scenario file" in err[0]
    assert not out.exists()
