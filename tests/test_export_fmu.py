"""``lfjc export --fmu``: each law as an FMI 2.0 co-simulation FMU that FMPy validates and
simulates, its voltage equal to the generated C's to the last bit.

The FMUs are driven by a logged run's measurements (``lfjc simulate --sensor rig --log``)
and the reference with its derivatives; the comparison is the generated double-precision C
of ``generated_c/`` (``lfjc_<law>_init_p``/``_step_p`` through ctypes) on the same inputs, on
the same machine, compiled with the same ``-ffp-contract=off``: ``np.array_equal`` is a
comparison of two builds of one source, not of two machines.
"""

from __future__ import annotations

import json
import subprocess
import zipfile

import numpy as np
import pytest

from lfjc import cli
from lfjc.codegen import CFLAGS, DEFAULT_OUT
from lfjc.codegen.build import GeneratedLib, compile_tree, find_cc
from lfjc.codegen.fmu import INPUTS, platform_dir
from lfjc.derive import CONTROLLERS, build_controller

from conftest import logged_controller_inputs

fmpy = pytest.importorskip("fmpy", reason="needs FMPy (make venv installs it)")
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(find_cc() is None or platform_dir() is None,
                                 reason="needs a C compiler and a platform FMI 2.0 names")]

DURATION = 2.0
NAMES = [n for n, _, _ in INPUTS]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "fmu"
    assert cli.main(["export", "--out", str(out), "--fmu"]) == 0
    return out


@pytest.fixture(scope="module")
def logged(cfg, tmp_path_factory):
    """A logged run's controller inputs, one row per sample: (t, y[4], ref[5])."""
    t, y, ref, r_logged = logged_controller_inputs(cfg, tmp_path_factory.mktemp("log") / "run.csv", "agdi",
                                                   "square", DURATION)
    np.testing.assert_allclose(ref[:, 0], r_logged, rtol=0, atol=1e-12)  # the log's reference
    return t, y, ref


@pytest.fixture(scope="module")
def generated_c(tmp_path_factory):
    root = tmp_path_factory.mktemp("gen")
    return GeneratedLib(compile_tree(DEFAULT_OUT, root / "lfjc.so"))


def _c_run(lib, law, y, ref, p_rows):
    """The generated C over the samples: init_p from the first (at rest), then step_p each;
    ``p_rows[k]`` the gains in force at sample k."""
    y0 = y[:1].copy()
    y0[:, 2:] = 0.0
    z = lib.init_batch(law.name, y0, ref[:1], p_rows[:1])
    us = np.empty(len(y))
    for k in range(len(y)):
        u, z, _ = lib.step_batch(law.name, y[k:k + 1], ref[k:k + 1], z, len(law.diag_names), p_rows[k:k + 1])
        us[k] = u[0]
    return us


def _signals(t, y, ref):
    sig = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in NAMES])
    sig["time"] = t
    for i, n in enumerate(NAMES):
        sig[n] = y[:, i] if i < 4 else ref[:, i - 4]
    return sig


def test_every_fmu_validates_and_describes_the_law(cfg, exported, tmp_path):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu
    index = json.loads((exported / "index.json").read_text())
    assert sorted(f for f in index["files"] if f.endswith(".fmu")) == sorted(f"lfjc_{n}.fmu" for n in CONTROLLERS)
    for name in CONTROLLERS:
        path = exported / f"lfjc_{name}.fmu"
        assert validate_fmu(str(path)) == [], name
        md = read_model_description(str(path))
        law = build_controller(name, cfg)
        assert md.fmiVersion == "2.0" and md.coSimulation.modelIdentifier == f"lfjc_{name}"
        assert not md.coSimulation.canHandleVariableCommunicationStepSize
        assert float(md.defaultExperiment.stepSize) == cfg.sampling.T_s
        by = {v.name: v for v in md.modelVariables}
        assert [v.name for v in md.modelVariables if v.causality == "input"] == NAMES
        assert by["u"].causality == "output" and by["u"].unit == "V"
        gains = [v for v in md.modelVariables if v.causality == "parameter" and v.type == "Real"]
        assert [v.name for v in gains] == list(law.param_names)
        assert all(v.variability == "tunable" for v in gains)
        assert [float(v.start) for v in gains] == [float(x) for x in law.p]
        assert [v.name for v in md.modelVariables if v.name.startswith("diag.")] == \
            [f"diag.{d}" for d in law.diag_names]
        with zipfile.ZipFile(path) as z:
            listed = {f"sources/{f}" for f in md.buildConfigurations[0].sourceFileSets[0].sourceFiles}
            assert listed == {f for f in z.namelist() if f.startswith("sources/") and f.endswith(".c")}
            assert f"binaries/{platform_dir()}/lfjc_{name}.so" in z.namelist()
            z.extractall(tmp_path / name)
        # the wrapper compiles without a warning under the generated wrappers' flags
        r = subprocess.run([find_cc(), *CFLAGS["wrappers"], "-fsyntax-only", f"lfjc_{name}_fmu.c"],
                           cwd=tmp_path / name / "sources", capture_output=True, text=True)
        assert r.returncode == 0 and not r.stderr, r.stderr


def test_fmpy_simulates_each_fmu_to_the_generated_c_last_bit(cfg, exported, logged, generated_c):
    t, y, ref = logged
    T = cfg.sampling.T_s
    for name in CONTROLLERS:
        law = build_controller(name, cfg)
        res = fmpy.simulate_fmu(str(exported / f"lfjc_{name}.fmu"), start_time=0.0, stop_time=t[-1] + T,
                                output_interval=T, input=_signals(t, y, ref), output=["u", "status", "sample"])
        # the row after the step from t_k holds that step's command
        assert len(res) == len(t) + 1 and res["sample"][-1] == len(t) and not res["status"].any()
        c = _c_run(generated_c, law, y, ref, np.tile(law.p, (len(t), 1)))
        assert np.array_equal(res["u"][1:], c), (name, np.abs(res["u"][1:] - c).max())
        assert np.abs(c).max() > 1.0  # a run that commands something


def _slave(path, tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp_path / path.stem)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="test")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, vr


def test_tunable_gains_change_the_law_mid_run_and_a_broken_rule_stops_it_at_0_v(cfg, exported, logged,
                                                                               generated_c, tmp_path):
    from fmpy.fmi1 import FMICallException
    t, y, ref = logged
    T = cfg.sampling.T_s
    law = build_controller("agdi", cfg)
    i1, i2 = law.param_names.index("c1"), law.param_names.index("c2")
    p_new = law.p.copy()
    p_new[i1] *= 1.2
    p_new[i2] = p_new[i1] ** 2 / 4  # damping = "critical" holds
    switch = 700
    rows = np.tile(law.p, (len(t), 1))
    rows[switch:] = p_new
    fmu, vr = _slave(exported / "lfjc_agdi.fmu", tmp_path)
    u = np.empty(len(t))
    for k in range(len(t)):
        if k == switch:
            fmu.setReal([vr["c1"], vr["c2"]], [p_new[i1], p_new[i2]])
        fmu.setReal([vr[n] for n in NAMES], list(y[k]) + list(ref[k]))
        fmu.doStep(currentCommunicationPoint=k * T, communicationStepSize=T)
        u[k] = fmu.getReal([vr["u"]])[0]
    assert np.array_equal(u, _c_run(generated_c, law, y, ref, rows))
    assert not np.array_equal(u, _c_run(generated_c, law, y, ref, np.tile(law.p, (len(t), 1))))
    # c1 alone breaks c2 = c1^2/4: the next step is refused and the command is 0 V
    fmu.setReal([vr["c1"]], [p_new[i1] * 1.1])
    with pytest.raises(FMICallException):
        fmu.doStep(currentCommunicationPoint=len(t) * T, communicationStepSize=T)
    assert fmu.getReal([vr["u"]]) == [0.0]
    fmu.freeInstance()


@pytest.mark.parametrize("bad", ["nan_input", "inf_gain", "step_size", "interval"])
def test_a_non_finite_input_or_gain_a_foreign_step_or_a_gain_outside_its_interval_fail_the_step_at_0_v(
        cfg, exported, logged, tmp_path, bad):
    from fmpy.fmi1 import FMICallException
    t, y, ref = logged
    T = cfg.sampling.T_s
    fmu, vr = _slave(exported / "lfjc_gdi.fmu", tmp_path)
    for k in range(50):  # a running law first, commanding a non-zero voltage
        fmu.setReal([vr[n] for n in NAMES], list(y[k]) + list(ref[k]))
        fmu.doStep(currentCommunicationPoint=k * T, communicationStepSize=T)
    assert fmu.getReal([vr["u"]])[0] != 0.0
    h = T
    if bad == "nan_input":
        fmu.setReal([vr["x_jc"]], [float("nan")])
    elif bad == "inf_gain":
        fmu.setReal([vr["w"]], [float("inf")])
    elif bad == "step_size":
        h = 2 * T
    else:
        fmu.setReal([vr["c1"], vr["c2"]], [-1.0, 0.25])  # c1 >= 0 in the config
    with pytest.raises(FMICallException):
        fmu.doStep(currentCommunicationPoint=50 * T, communicationStepSize=h)
    assert fmu.getReal([vr["u"]]) == [0.0]
    fmu.freeInstance()


def test_the_export_is_reproducible(cfg, exported, tmp_path):
    again = tmp_path / "again"
    assert cli.main(["export", "--out", str(again), "--fmu", "--controllers", "lqr"]) == 0
    assert (again / "lfjc_lqr.fmu").read_bytes() == (exported / "lfjc_lqr.fmu").read_bytes()
