"""``lfjc export --mex``: each law as a MEX function, built and run in GNU Octave
(``mkoctfile --mex`` through the exported ``build_mex.m``), its voltage equal to the Python
law's to the last bit.

Octave drives each MEX function over a logged run's measurements and reference, with the
config's gains baked in (``lfjc_<law>_step``) and with the gains passed (``_step_p``); the
comparison is the CasADi Functions the simulator runs, evaluated in Python on the same
inputs on the same machine.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from lfjc import cli
from lfjc.derive import CONTROLLERS, build_controller

from conftest import logged_controller_inputs

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(shutil.which("octave-cli") is None or shutil.which("mkoctfile") is None,
                                 reason="needs GNU Octave with mkoctfile (Debian: octave, liboctave-dev)")]

DURATION = 1.0


def _octave(script: str, cwd, timeout=300):
    return subprocess.run(["octave-cli", "--no-gui", "--no-history", "--norc", "-q", "--eval", script],
                          cwd=cwd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "ex"
    assert cli.main(["export", "--out", str(out), "--mex"]) == 0
    r = _octave("build_mex()", out / "mex")
    assert r.returncode == 0, r.stdout + r.stderr
    for n in CONTROLLERS:
        assert (out / "mex" / f"lfjc_{n}.mex").is_file()
    return out / "mex"


@pytest.fixture(scope="module")
def inputs(cfg, tmp_path_factory):
    """A logged run's controller inputs: measured y (at rest in the first row) and the reference."""
    _, y, ref, _ = logged_controller_inputs(cfg, tmp_path_factory.mktemp("log") / "run.csv", "gdi", "sine", DURATION)
    y[0, 2:] = 0.0
    return y, ref


def _python(law, y, ref, with_p: bool):
    if with_p:
        z = law.init(y[0], ref[0], law.p)
        step = lambda yk, rk, z: law.step(yk, rk, z, law.p)  # noqa: E731
    else:
        init, step = law.constant_functions()
        z = init(y[0], ref[0])
    u = np.empty(len(y))
    for k in range(len(y)):
        uk, z, _ = step(y[k], ref[k], z)
        u[k] = float(uk)
    return u


def test_octave_runs_every_mex_function_to_the_python_law_last_bit(cfg, built, inputs, tmp_path):
    y, ref = inputs
    np.savetxt(tmp_path / "in.txt", np.hstack([y, ref]), fmt="%.17g")
    for n in CONTROLLERS:
        law = build_controller(n, cfg)
        script = f"""
d = load('{tmp_path / "in.txt"}'); m = size(d, 1); u = zeros(m, 1); up = u; s = []; sp = [];
p = lfjc_{n}('gains');
for k = 1:m
  [u(k), s] = lfjc_{n}(d(k, 1:4), d(k, 5:9), s);
  [up(k), sp] = lfjc_{n}(d(k, 1:4), d(k, 5:9), sp, p);
end
fid = fopen('{tmp_path / "out.txt"}', 'w'); fprintf(fid, '%.17g %.17g\\n', [u up]'); fclose(fid);
"""
        r = _octave(script, built)
        assert r.returncode == 0 and not r.stderr, r.stderr
        out = np.loadtxt(tmp_path / "out.txt")
        assert np.array_equal(out[:, 0], _python(law, y, ref, with_p=False)), n
        assert np.array_equal(out[:, 1], _python(law, y, ref, with_p=True)), n
        assert np.abs(out[:, 0]).max() > 0.1


def test_the_mex_function_describes_itself_and_refuses_bad_arguments(cfg, built):
    law = build_controller("agdi", cfg)
    script = r"""
names = lfjc_agdi('param_names'); printf('%s,', names{:}); printf('\n');
printf('%.17g,', lfjc_agdi('gains')); printf('\n'); printf('%d\n', lfjc_agdi('nz'));
tries = {@() lfjc_agdi([1 2 3], zeros(1, 5), []), @() lfjc_agdi(zeros(1, 4), zeros(1, 5), zeros(1, 3)), ...
         @() lfjc_agdi(zeros(1, 4), zeros(1, 5), [], ones(1, 2)), @() lfjc_agdi('nonsense'), ...
         @() lfjc_agdi([0 NaN 0 0], zeros(1, 5), [])};
for i = 1:numel(tries)
  try, tries{i}(); printf('no error\n'); catch err, printf('%s|%s\n', err.identifier, err.message); end
end
[u, s, d, status] = lfjc_agdi([0 NaN 0 0], zeros(1, 5), []);
printf('%g %d %d %d\n', u, numel(s), numel(d), status);
"""
    r = _octave(script, built)
    assert r.returncode == 0 and not r.stderr, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[0].rstrip(",").split(",") == list(law.param_names)
    assert [float(v) for v in lines[1].rstrip(",").split(",")] == [float(v) for v in law.p]
    assert int(lines[2]) == law.nz
    ids = [ln.split("|")[0] for ln in lines[3:8]]
    assert ids == ["lfjc:args"] * 4 + ["lfjc:nonfinite"], lines
    assert "y = [x_c x_jc v_c v_jc] must be a real double vector of 4 elements" in lines[3]
    assert lines[8] == f"0 0 {len(law.diag_names)} 2"
