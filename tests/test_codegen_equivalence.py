"""The generated C computes what the Python Functions compute.

A fresh generation is compiled with the host compiler under the manifest's warning flags
(any warning fails), then compared with the CasADi Functions the simulator runs:
raw entry points through ``casadi.external``, the wrapper API through ctypes, and the whole
firmware loop (generated controller + generated plant step) against ``lfjc.sim.simulate``.
"""

from __future__ import annotations

import ctypes

import casadi as ca
import numpy as np
import pytest

from lfjc.codegen import generate
from lfjc.codegen.build import GeneratedLib, compile_tree, find_cc
from lfjc.codegen.functions import controller_functions, plant_functions, vfilter_functions_c
from lfjc.codegen.tree import write_tree
from lfjc.derive import CONTROLLERS, build_controller
from lfjc.sim.metrics import itae
from lfjc.model import param_vector, plant_step, plant_step_parametric
from lfjc.model.sensor import vfilter_functions
from lfjc.sim.simulate import ClosedLoop

pytestmark = pytest.mark.skipif(find_cc() is None, reason="needs a C compiler")

N_RANDOM = 10_000
REL_TOL = 1e-12
LOOP_TOL = 1e-9
SINGLE_ITAE_TOL = 0.01


@pytest.fixture(scope="module")
def built(cfg, tmp_path_factory):
    root = tmp_path_factory.mktemp("codegen")
    write_tree(generate(cfg), root / "gen")
    so = compile_tree(root / "gen", root / "lfjc.so")
    so_single = compile_tree(root / "gen" / "single", root / "lfjc_single.so")
    return {"so": so, "dir": root / "gen", "double": GeneratedLib(so),
            "float": GeneratedLib(so_single, "float")}


@pytest.fixture(scope="module")
def laws(cfg):
    return {n: build_controller(n, cfg) for n in CONTROLLERS}


@pytest.fixture(scope="module")
def runs(cfg, laws):
    """Python closed loops: ``runs[(controller, sensor, reference)] -> SimResult``."""
    out = {}
    for n, law in laws.items():
        for sensor in ("ideal", "rig"):
            loop = ClosedLoop(cfg, law, sensor)
            for ref in ("square", "sine"):
                out[(n, sensor, ref)] = loop.run(ref)
    return out


def max_rel(a, b) -> float:
    """Largest |a - b| / |b| (|a - b| where b == 0)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (a.shape, b.shape)
    assert np.isfinite(b).all(), "reference has non-finite values"
    d = np.abs(a - b)
    scale = np.where(b != 0, np.abs(b), 1.0)
    return float((d / scale).max()) if d.size else 0.0


def _eval(f: ca.Function, *cols):
    """``f`` on every column of the inputs (CasADi virtual machine), outputs as (N, n) arrays."""
    n = cols[0].shape[0]
    res = f.map(n)(*[ca.DM(np.asarray(c, float).T) for c in cols])
    res = res if isinstance(res, (list, tuple)) else [res]
    return [np.array(r).T for r in res]


def _controller_inputs(law, run, rng):
    """(y, ref, z, p) rows: N_RANDOM random ones plus a 10 s closed-loop trajectory.

    The trajectory's controller states come from iterating the Python law over the logged
    measurements; random states scatter around them (the law's state has no fixed range).
    """
    y_t, r_t = run.y, run.ref
    step_acc = ca.Function("acc", [law.step.sx_in(2), law.step.sx_in(0), law.step.sx_in(1)],
                           [law.step(law.step.sx_in(0), law.step.sx_in(1), law.step.sx_in(2),
                                     ca.DM(law.p))[1]]).mapaccum(len(y_t))
    z0 = np.array(law.init(y_t[0], r_t[0], law.p)).ravel()
    z_next = np.array(step_acc(ca.DM(z0), ca.DM(y_t.T), ca.DM(r_t.T))).T
    z_t = np.vstack([z0, z_next[:-1]])
    scale_y = np.array([0.3, 0.3, 1.0, 1.0])
    w = 2 * np.pi * 0.5
    scale_r = 0.05 * w ** np.arange(5)
    y_r = rng.uniform(-1, 1, (N_RANDOM, 4)) * scale_y
    r_r = rng.uniform(-1, 1, (N_RANDOM, 5)) * scale_r
    zs = np.abs(z_t).max(axis=0) + 1e-3
    z_r = z_t[rng.integers(0, len(z_t), N_RANDOM)] + rng.normal(0, 0.1, (N_RANDOM, law.nz)) * zs
    y, r, z = np.vstack([y_t, y_r]), np.vstack([r_t, r_r]), np.vstack([z_t, z_r])
    p = law.p * (1 + 0.2 * rng.uniform(-1, 1, (len(y), law.n_p)))
    return y, r, z, p


def _law_reference(law, cfg, y, r, z, p):
    """What the simulator computes: the law's step, then the saturation of lfjc.sim.simulate."""
    u, zn, d = _eval(law.step, y, r, z, p)
    lim = cfg.limits.voltage_limit
    return np.clip(u[:, 0], -lim, lim), zn, d


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.slow
def test_controller_c_api_matches_the_python_law(cfg, laws, runs, built, name):
    law = laws[name]
    rng = np.random.default_rng(4)
    y, r, z, p = _controller_inputs(law, runs[(name, "ideal", "square")], rng)
    lib, nd = built["double"], len(law.diag_names)
    gains = np.tile(law.p, (len(y), 1))
    for label, pv, ref_p in (("baked gains", None, gains), ("runtime gains", p, p)):
        u, zn, d = lib.step_batch(name, y, r, z, nd, pv)
        u_py, zn_py, d_py = _law_reference(law, cfg, y, r, z, ref_p)
        for what, c, py in (("u", u, u_py), ("z_next", zn, zn_py), ("diag", d, d_py)):
            err = max_rel(c, py)
            assert err <= REL_TOL, f"{name} step ({label}): {what} max rel diff {err:.3g} over {len(y)} inputs"
        z0 = lib.init_batch(name, y, r, pv)
        (z0_py,) = _eval(law.init, y, r, ref_p)
        assert max_rel(z0, z0_py) <= REL_TOL, f"{name} init ({label}) differs"


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.slow
def test_raw_casadi_entry_points_match_the_functions_they_were_generated_from(cfg, laws, runs,
                                                                             built, name):
    law = laws[name]
    y, r, z, p = _controller_inputs(law, runs[(name, "rig", "sine")], np.random.default_rng(5))
    fs = controller_functions(law, cfg)
    for key, inputs in (("step", (y, r, z)), ("step_p", (y, r, z, p)),
                        ("init", (y, r)), ("init_p", (y, r, p))):
        ext = ca.external(fs[key].name(), str(built["so"]))
        for i, (c, py) in enumerate(zip(_eval(ext, *inputs), _eval(fs[key], *inputs))):
            err = max_rel(c, py)
            assert err <= REL_TOL, f"{fs[key].name()} output {i}: max rel diff {err:.3g}"


@pytest.mark.slow
def test_plant_step_c_matches_the_python_plant(cfg, runs, built):
    rng = np.random.default_rng(6)
    run = runs[("agdi", "ideal", "square")]
    x = np.vstack([run.x, rng.uniform(-1, 1, (N_RANDOM, 4)) * [0.3, 0.3, 1.0, 1.0]])
    u = np.concatenate([run.u, rng.uniform(-12, 12, N_RANDOM)])
    th0 = param_vector(cfg)
    theta = th0 * (1 + 0.2 * rng.uniform(-1, 1, (len(x), th0.size)))
    lib = built["double"]
    T_s, n = cfg.sampling.T_s, cfg.sampling.rk4_substeps
    (ref,) = _eval(plant_step(cfg, T_s, n), x, u[:, None])
    assert max_rel(lib.plant_batch(x, u), ref) <= REL_TOL
    (ref_p,) = _eval(plant_step_parametric(T_s, n), x, u[:, None], theta)
    assert max_rel(lib.plant_batch(x, u, theta), ref_p) <= REL_TOL
    theta_f = np.column_stack([theta, rng.uniform(0, 1, (len(x), 2))])
    forces = rng.uniform(-5, 5, (len(x), 2))
    h = rng.uniform(0, T_s, (len(x), 1))
    v_s = rng.uniform(1e-4, 1e-2, (len(x), 1))
    for key, f in plant_functions(cfg).items():
        ext = ca.external(f.name(), str(built["so"]))
        args = {"step": (x, u[:, None]), "step_p": (x, u[:, None], theta),
                "step_f": (x, u[:, None], theta_f, forces, h, v_s)}[key]
        assert max_rel(_eval(ext, *args)[0], _eval(f, *args)[0]) <= REL_TOL, f.name()
    # without forces and friction, over one period, the force step is the parametric step
    f_step = plant_functions(cfg)["step_f"]
    zero = np.zeros((len(x), 2))
    (ref_f,) = _eval(f_step, x, u[:, None], np.column_stack([theta, zero]), zero,
                     np.full((len(x), 1), T_s), v_s)
    assert max_rel(ref_f, ref_p) <= REL_TOL


def test_velocity_filter_c_matches_the_python_filter(cfg, runs, built):
    rng = np.random.default_rng(7)
    vf = cfg.velocity_filter
    init, step = vfilter_functions(vf.cutoff_hz, vf.zeta, cfg.sampling.T_s)
    run = runs[("agdi", "rig", "square")]
    pos = np.vstack([run.y[:, :2], rng.uniform(-0.3, 0.3, (N_RANDOM, 2))])
    z = rng.normal(0, 1e-3, (len(pos), 4))
    lib = built["double"]
    assert max_rel(lib.vfilter_init_batch(pos), _eval(init, pos)[0]) <= REL_TOL
    vel, zn = lib.vfilter_step_batch(pos, z)
    vel_py, zn_py = _eval(step, pos, z)
    assert max_rel(vel, vel_py) <= REL_TOL and max_rel(zn, zn_py) <= REL_TOL
    for f in vfilter_functions_c(cfg).values():
        ext = ca.external(f.name(), str(built["so"]))
        args = (pos,) if f.n_in() == 1 else (pos, z)
        for c, py in zip(_eval(ext, *args), _eval(f, *args)):
            assert max_rel(c, py) <= REL_TOL, f.name()


@pytest.mark.parametrize("sensor", ("ideal", "rig"))
@pytest.mark.parametrize("name", CONTROLLERS)
def test_generated_closed_loop_reproduces_the_simulation(laws, runs, built, name, sensor):
    nd = len(laws[name].diag_names)
    for ref in ("square", "sine"):
        res = runs[(name, sensor, ref)]
        xs, us, d = built["double"].loop(name, res.ref, nd, rig=(sensor == "rig"))
        dx = float(np.abs(xs - res.x).max())
        assert dx <= LOOP_TOL, f"{name}/{sensor}/{ref}: max |dx| = {dx:.3g} over 10 s"
        assert float(np.abs(us - res.u).max()) <= 1e-6, f"{name}/{sensor}/{ref}: u differs"


@pytest.mark.parametrize("name", CONTROLLERS)
def test_runtime_gains_reproduce_the_simulation_with_changed_gains(cfg, laws, built, name):
    law = laws[name]
    p = law.p.copy()
    p[0] *= 1.1
    loop = ClosedLoop(cfg, law, "ideal")
    res = loop.run("square", p=p)
    nd = len(law.diag_names)
    xs, _, _ = built["double"].loop(name, res.ref, nd, p=p)
    assert float(np.abs(xs - res.x).max()) <= LOOP_TOL
    xs_default, _, _ = built["double"].loop(name, res.ref, nd, p=law.p)
    xs_baked, _, _ = built["double"].loop(name, res.ref, nd)
    assert float(np.abs(xs_default - xs_baked).max()) <= LOOP_TOL
    assert float(np.abs(xs_baked - xs).max()) > 1e-6, f"{name}: changing {law.param_names[0]} had no effect"


def _itae_dev(t, r, x_ref, x, col):
    i_ref = itae(t, r - x_ref[:, col])
    return abs(itae(t, r - x[:, col].astype(float)) - i_ref) / i_ref


@pytest.mark.parametrize("name", CONTROLLERS)
def test_single_precision_closed_loop_itae_within_one_percent_of_double(laws, runs, built, name):
    nd = len(laws[name].diag_names)
    for ref in ("square", "sine"):
        res = runs[(name, "ideal", ref)]
        xd, _, _ = built["double"].loop(name, res.ref, nd)
        xf, _, _ = built["float"].loop(name, res.ref, nd)
        for col in (0, 1):
            dev = _itae_dev(res.t, res.ref[:, 0], xd, xf, col)
            assert dev <= SINGLE_ITAE_TOL, (
                f"{name}/ideal/{ref}: single-precision ITAE of state {col} deviates {dev:.3%}")


@pytest.mark.parametrize("name", CONTROLLERS)
def test_single_precision_on_the_rig_path_is_within_the_quantization_spread_of_double(
        laws, runs, built, name):
    """Through the encoders a 10 nm difference flips counts and moves ITAE by up to ~3 % even
    in double; single precision must stay within that spread (or 1 %, whichever is larger)."""
    nd = len(laws[name].diag_names)
    for ref in ("square", "sine"):
        res = runs[(name, "rig", ref)]
        r = res.ref[:, 0]
        xd, _, _ = built["double"].loop(name, res.ref, nd, rig=True)
        xf, _, _ = built["float"].loop(name, res.ref, nd, rig=True)
        assert np.isfinite(xf).all(), f"{name}/rig/{ref}: single precision diverged"
        for col in (0, 1):
            spread = max(_itae_dev(res.t, r, xd, built["double"].loop(
                name, res.ref, nd, x0=[eps, 0, 0, 0], rig=True)[0], col)
                for eps in (1e-8, -1e-8, 1e-7, -1e-7))
            dev = _itae_dev(res.t, r, xd, xf, col)
            assert dev <= max(SINGLE_ITAE_TOL, spread), (
                f"{name}/rig/{ref}: single-precision ITAE of state {col} deviates {dev:.3%}, "
                f"double's spread under 10-100 nm offsets is {spread:.3%}")


class _Meas(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("x_c", "x_jc", "v_c", "v_jc")]


class _Ref(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("r", "r_d1", "r_d2", "r_d3", "r_d4")]


def test_plant_output_may_alias_input_and_diag_may_be_null(laws, built):
    lib = built["double"].lib
    x = (ctypes.c_double * 4)(0.01, -0.02, 0.3, -0.1)
    out = (ctypes.c_double * 4)()
    assert lib.lfjc_plant_step(x, ctypes.c_double(5.0), out) == 0
    assert lib.lfjc_plant_step(x, ctypes.c_double(5.0), x) == 0
    assert list(x) == list(out)
    law = laws["agdi"]
    y, r = _Meas(0.01, 0.0, 0.1, 0.0), _Ref(0.02, 0, 0, 0, 0)
    states = [(ctypes.c_double * law.nz)() for _ in range(2)]
    u = [ctypes.c_double() for _ in range(2)]
    diag = (ctypes.c_double * len(law.diag_names))()
    for s in states:
        assert lib.lfjc_agdi_init(ctypes.byref(y), ctypes.byref(r), s) == 0
    assert lib.lfjc_agdi_step(ctypes.byref(y), ctypes.byref(r), states[0], ctypes.byref(u[0]), diag) == 0
    assert lib.lfjc_agdi_step(ctypes.byref(y), ctypes.byref(r), states[1], ctypes.byref(u[1]), None) == 0
    assert u[0].value == u[1].value and list(states[0]) == list(states[1])


@pytest.mark.slow
def test_single_precision_tree_builds_for_a_cortex_m4_without_any_double_arithmetic(built, tmp_path):
    """On an FPU that has only single precision a double operation becomes a call into the
    soft-float library (``__aeabi_d*``); none may appear."""
    import shutil
    import subprocess
    from concurrent.futures import ThreadPoolExecutor

    from lfjc.codegen import CFLAGS

    cc = shutil.which("arm-none-eabi-gcc")
    if cc is None:
        pytest.skip("needs arm-none-eabi-gcc")
    target = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-O2"]

    def build(c):
        flags = CFLAGS["casadi"] if c.name.endswith("_casadi.c") else CFLAGS["wrappers"]
        obj = tmp_path / (c.stem + ".o")
        r = subprocess.run([cc, *target, *flags, *CFLAGS["single_extra"], "-c", str(c), "-o", str(obj)],
                           capture_output=True, text=True)
        assert r.returncode == 0 and not r.stderr, f"{c.name}:\n{r.stderr}"
        nm = subprocess.run([cc[:-3] + "nm", "-u", str(obj)], capture_output=True, text=True, check=True)
        return {line.split()[-1] for line in nm.stdout.splitlines() if line.strip()}

    with ThreadPoolExecutor() as pool:
        undefined = set().union(*pool.map(build, sorted((built["dir"] / "single").glob("*.c"))))
    doubles = sorted(s for s in undefined if s.startswith(("__aeabi_d", "__aeabi_f2d"))
                     or s in {"sin", "cos", "sqrt", "exp", "log", "pow", "fabs", "floor", "fmax", "fmin", "tanh"})
    assert not doubles, f"double-precision operations in the single-precision tree: {doubles}"


@pytest.mark.slow
def test_every_generated_function_has_a_small_fixed_stack_frame(built, tmp_path):
    import subprocess
    from concurrent.futures import ThreadPoolExecutor

    from lfjc.codegen import CFLAGS

    def frames(c):
        flags = CFLAGS["casadi"] if c.name.endswith("_casadi.c") else CFLAGS["wrappers"]
        obj = tmp_path / f"{c.parent.name}_{c.stem}.o"
        subprocess.run([find_cc(), "-O2", "-fstack-usage", *flags, "-c", str(c), "-o", str(obj)],
                       check=True, capture_output=True)
        return [line.rsplit("\t", 2) for line in obj.with_suffix(".su").read_text().splitlines()]

    sources = sorted(built["dir"].glob("*.c")) + sorted((built["dir"] / "single").glob("*.c"))
    with ThreadPoolExecutor() as pool:
        rows = [r for rs in pool.map(frames, sources) for r in rs]
    for where, size, kind in rows:
        assert kind == "static", f"{where}: stack frame is {kind}, not fixed"
    big = {where: int(size) for where, size, _ in rows if int(size) > 2048}
    assert not big, f"stack frames over 2 KiB: {big}"


class _Ref(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("r", "r_d1", "r_d2", "r_d3", "r_d4")]


def test_reference_c_is_the_python_reference_bit_for_bit(cfg, built):
    """generated_c's lfjc_reference against lfjc.signals.reference.reference_samples (the simulators')."""
    from lfjc.signals.reference import reference_samples
    lib = built["double"].lib
    fn = lib.lfjc_reference
    fn.argtypes = [ctypes.c_int] + [ctypes.c_double] * 4 + [ctypes.POINTER(_Ref)]
    rng = np.random.default_rng(11)
    T_s = cfg.sampling.T_s
    t = np.concatenate([np.arange(20_000) * T_s, rng.uniform(0, 1e4, 2000)])
    out = _Ref()
    for shape, kind in ((0, "square"), (1, "sine")):
        for f, a, off in ((0.2, 0.02, 0.0), (1.7, 0.05, 0.01), (13.0, 0.001, -0.02)):
            py = reference_samples(kind, t, f, a, off)
            c = np.empty_like(py)
            for i, ti in enumerate(t):
                assert fn(shape, ti, f, a, off, ctypes.byref(out)) == 0
                c[i] = (out.r, out.r_d1, out.r_d2, out.r_d3, out.r_d4)
            assert np.array_equal(c, py), f"{kind} f={f}: max diff {np.abs(c - py).max():.3g}"
    assert fn(2, 0.0, 0.2, 0.02, 0.0, ctypes.byref(out)) != 0  # unknown shape


def test_encoder_and_dac_c_are_the_python_sensor_bit_for_bit(cfg, built):
    """lfjc_encoder_counts and lfjc_dac_output against lfjc.model.sensor (the simulator's
    encoder and DAC), ties and out-of-range values included."""
    from lfjc.model.sensor import encoder_counts, quantize_voltage
    hw = cfg.hardware
    lib = built["double"].lib
    K = hw.encoder_m_per_count
    rng = np.random.default_rng(12)
    ties = (np.arange(-2000, 2000) + 0.5) * K
    pos = np.concatenate([rng.uniform(-0.4, 0.4, 20_000), ties, [0.0, -0.0, K / 2, -K / 2, 1e3, -1e3]])
    pos = pos.reshape(-1, 2) if pos.size % 2 == 0 else np.append(pos, 0.0).reshape(-1, 2)
    counts = np.empty_like(pos)
    c2 = (ctypes.c_double * 2)()
    for i, p in enumerate(pos):
        assert lib.lfjc_encoder_counts((ctypes.c_double * 2)(*p), c2) == 0
        counts[i] = c2[0], c2[1]
    assert np.array_equal(counts, encoder_counts(pos, K))
    lsb = 2 * hw.dac_range / 2**hw.dac_bits
    u = np.concatenate([rng.uniform(-12, 12, 20_000), (np.arange(-300, 300) + 0.5) * lsb,
                        [hw.dac_range, -hw.dac_range, 1e6, -1e6, 0.0]])
    dac = lib.lfjc_dac_output
    dac.argtypes = [ctypes.c_double, ctypes.POINTER(ctypes.c_double)]
    sat = lib.lfjc_dac_saturate
    sat.argtypes = dac.argtypes
    v = ctypes.c_double()
    c_out = np.empty_like(u)
    c_sat = np.empty_like(u)
    for i, ui in enumerate(u):
        assert dac(ui, ctypes.byref(v)) == 0
        c_out[i] = v.value
        assert sat(ui, ctypes.byref(v)) == 0
        c_sat[i] = v.value
    clipped = np.clip(u, -hw.dac_range, hw.dac_range)
    assert np.array_equal(c_sat, clipped)
    assert np.array_equal(c_out, quantize_voltage(clipped, hw.dac_bits, hw.dac_range))
    # the codes are whole multiples of the LSB, within half an LSB of the command
    assert np.all(np.abs(c_out - clipped) <= lsb / 2) and np.array_equal(c_out / lsb, np.round(c_out / lsb))


def test_delay_line_c_is_the_simulators_delay_bit_for_bit(cfg, built):
    """lfjc_delay_line (the delay an input) against lfjc.model.delay.delay_inputs with the
    delay as a number, the form lfjc.sim.loop.loop_sample compiles: which command, for how long."""
    from lfjc.model.delay import delay_inputs
    lib = built["double"].lib
    fn = lib.lfjc_delay_line
    D2 = ctypes.c_double * 2
    fn.argtypes = [ctypes.c_double, D2, ctypes.c_double, D2, D2, D2]
    T_s = cfg.sampling.T_s
    rng = np.random.default_rng(13)
    delays = [0.0, 0.25, 0.5, 0.999, 1.0, 1.3, 1.75, 2.0, *rng.uniform(0, 2, 50)]
    for d in delays:
        c, h1, h2 = rng.uniform(-10, 10, 3)
        held_next, u, h = D2(), D2(), D2()
        assert fn(c, D2(h1, h2), d, held_next, u, h) == 0
        assert list(held_next) == [c, h1]
        py = delay_inputs([c, h1, h2], float(d), T_s)
        if len(py) == 1:  # a whole number of samples: the first segment has no length
            py = [(u[0], 0.0)] + py
        assert [(u[0], h[0]), (u[1], h[1])] == py, f"delay {d}: C {list(u)}, {list(h)}; Python {py}"
    # the held commands shift through: c_k becomes c_{k-1}, then c_{k-2}
    held, out = D2(0.0, 0.0), D2()
    for k, ck in enumerate((1.0, 2.0, 3.0)):
        assert fn(ck, held, 2.0, held, out, D2()) == 0
        assert out[1] == (0.0 if k < 2 else 1.0)


def test_disturbance_shapes_c_are_the_simulators_bit_for_bit(cfg, built):
    """lfjc_disturbance_shape against lfjc.sim.scenario.Disturbance.samples at the sample
    instants, the switching instants themselves included."""
    from lfjc.sim.scenario import DISTURBANCE_SHAPES, Disturbance
    lib = built["double"].lib
    fn = lib.lfjc_disturbance_shape
    fn.argtypes = [ctypes.c_int] + [ctypes.c_double] * 4 + [ctypes.POINTER(ctypes.c_double)]
    T_s = cfg.sampling.T_s
    rng = np.random.default_rng(14)
    t = np.arange(6000) * T_s
    v = ctypes.c_double()
    for code, shape in enumerate(DISTURBANCE_SHAPES):
        for amp, t0, dur in ((1.0, 3.0, 0.5), (-2.5, 0.0, 1.0), (0.7, 1.2345, 0.001), *rng.uniform(0.1, 4, (3, 3))):
            tt = np.concatenate([t, [t0, t0 + dur, np.nextafter(t0, 0), np.nextafter(t0 + dur, 0)]])
            py = Disturbance("cart_force", shape, float(amp), float(t0), float(dur)).samples(tt)
            c = np.empty_like(tt)
            for i, ti in enumerate(tt):
                assert fn(code, ti, amp, t0, dur, ctypes.byref(v)) == 0
                c[i] = v.value
            assert np.array_equal(c, py), f"{shape}: max diff {np.abs(c - py).max():.3g}"
            assert t0 == 0 or np.ptp(py) > 0  # the shape switches within the instants tested
    assert fn(3, 0.0, 1.0, 0.0, 1.0, ctypes.byref(v)) != 0  # unknown shape
