"""Code-generation benchmark.

1. Step time of each generated controller in C: median ns/step over >= 1e6 steps of a small C
   timing program (codegen/verify/lfjc_bench.c, built with the manifest's flags at -O2),
   baked gains and runtime gains, beside calling the very same CasADi Function from Python.
2. The gain-tuning loop, end to end: edit a gain in a config file -> `lfjc codegen` (a fresh
   process, as a user runs it) -> compile the double tree -> equivalence smoke test (C step
   vs the Python law on 1000 inputs, and a 10 s C closed loop vs lfjc.sim.simulate). The compile is
   incremental (objects cached by content, see lfjc.codegen.build), as make would rebuild
   the firmware; a full rebuild of the same tree is timed beside it.

    .venv/bin/python benchmarks/bench_codegen.py [--steps 1000000] [--repeat 5] [--json]
    .venv/bin/python benchmarks/bench_codegen.py --single-itae    (the float-vs-double table)
    .venv/bin/python benchmarks/bench_codegen.py --smoke          (every path once, small sizes)
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from lfjc.codegen import CFLAGS, generate
from lfjc.codegen.build import EXACT, VERIFY_DIR, GeneratedLib, compile_tree, find_cc
from lfjc.codegen.functions import controller_functions
from lfjc.codegen.tree import write_tree
from lfjc.core.config import DEFAULT_CONFIG, load_config
from lfjc.derive import CONTROLLERS, build_controller
from lfjc.sim.simulate import ClosedLoop

from timing import smoke_mode  # benchmarks/timing.py

OPT = "-O2"


def c_step_times(gen_dir: Path, work: Path, steps: int) -> dict:
    """``{controller: {"ns_per_step": ..., "ns_per_step_p": ...}}`` from the C timing program."""
    cc = find_cc()
    objs = work / "bench_obj"
    compile_tree(gen_dir, work / "lfjc_bench_lib.so", OPT, verify=False)
    out = {}
    lib_objs = sorted((work / "lfjc_bench_lib_obj").glob("*.o"))
    objs.mkdir(exist_ok=True)
    for name in CONTROLLERS:
        N = name.upper()
        exe = objs / f"bench_{name}"
        cmd = [cc, OPT, *EXACT, *CFLAGS["wrappers"], f"-I{gen_dir}", f"-DLFJC_CTRL={name}",
               f'-DLFJC_CTRL_HEADER="lfjc_{name}.h"', f"-DLFJC_CTRL_NDIAG=LFJC_{N}_NDIAG",
               f"-DLFJC_CTRL_NP=LFJC_{N}_NP", f"-DLFJC_CTRL_P_DEFAULT=LFJC_{N}_P_DEFAULT",
               str(VERIFY_DIR / "lfjc_bench.c"), *map(str, lib_objs), "-o", str(exe), "-lm"]
        subprocess.run(cmd, check=True)
        r = subprocess.run([str(exe), str(steps)], check=True, capture_output=True, text=True)
        out[name] = json.loads(r.stdout)
    return out


def python_call_times(cfg, calls: int = 20000) -> dict:
    """Median ns per call of the generated-from CasADi step Function called from Python."""
    out = {}
    rng = np.random.default_rng(0)
    for name in CONTROLLERS:
        law = build_controller(name, cfg)
        f = controller_functions(law, cfg)["step"]
        y, r, z = rng.normal(0, 0.01, 4), np.zeros(5), np.array(law.init([0] * 4, [0] * 5, law.p)).ravel()
        per_batch = []
        batch = 1000
        for _ in range(calls // batch):
            t0 = time.perf_counter_ns()
            for _ in range(batch):
                u, z_next, d, _ok = f(y, r, z)
            per_batch.append((time.perf_counter_ns() - t0) / batch)
        out[name] = statistics.median(per_batch)
    return out


def _children_cpu() -> float:
    """CPU seconds (user + sys) used so far by this process and its finished children."""
    return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                  resource.getrusage(resource.RUSAGE_CHILDREN)))


def _lfjc_command():
    exe = Path(sys.executable).with_name("lfjc")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "lfjc.cli"]


def edit_to_compiled(work: Path, gain: float, in_process: bool = False) -> dict:
    """One pass of the tuning loop with ``[two_loop].c1 = gain``; wall times in seconds.

    ``in_process``: regenerate by calling :func:`lfjc.codegen.generate` in this (warm)
    interpreter, as a tuning script would, instead of running ``lfjc codegen``.
    """
    run = work / f"edit_{gain!r}"
    run.mkdir()
    c0 = _children_cpu()
    t0 = time.perf_counter()
    text = DEFAULT_CONFIG.read_text()
    text, n = re.subn(r"(?m)^c1 = [0-9.eE+-]+", f"c1 = {gain!r}", text)
    assert n == 1, "could not find [two_loop].c1 in the default config"
    cfg_path = run / "edited.toml"
    cfg_path.write_text(text)
    if in_process:
        write_tree(generate(load_config(cfg_path)), run / "gen")
    else:
        r = subprocess.run([*_lfjc_command(), "codegen", "--config", str(cfg_path), "--out", str(run / "gen")],
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"lfjc codegen failed:\n{r.stderr}")
    t1, c1 = time.perf_counter(), _children_cpu()
    so = compile_tree(run / "gen", run / "lfjc.so", OPT)
    t2, c2 = time.perf_counter(), _children_cpu()
    # Smoke test: the C AGDI against the Python law of the edited config.
    cfg = load_config(cfg_path)
    law = build_controller("agdi", cfg)
    lib = GeneratedLib(so)
    res = ClosedLoop(cfg, law, "ideal").run("square")
    nd = len(law.diag_names)
    xs, _, _ = lib.loop("agdi", res.ref, nd)
    dx = float(np.abs(xs - res.x).max())
    idx = np.arange(0, len(res.t), len(res.t) // 1000)[:1000]
    z = lib.init_batch("agdi", res.y[:1], res.ref[:1])
    u_c, _, _ = lib.step_batch("agdi", res.y[idx], res.ref[idx], np.repeat(z, len(idx), 0), nd)
    u_py = np.array(law.step.map(len(idx))(res.y[idx].T, res.ref[idx].T, np.repeat(z, len(idx), 0).T,
                                           ca.DM(law.p))[0]).ravel()
    lim = cfg.limits.voltage_limit
    du = float(np.abs(u_c - np.clip(u_py, -lim, lim)).max())
    t3 = time.perf_counter()
    if dx > 1e-9 or du > 1e-9:
        raise SystemExit(f"smoke test failed: max |dx| {dx:.3g}, max |du| {du:.3g}")
    full = float("nan")
    if not in_process:  # the full rebuild does not depend on how the tree was regenerated
        t4 = time.perf_counter()
        compile_tree(run / "gen", run / "full.so", OPT, cache=False)
        full = time.perf_counter() - t4
    return {"regenerate_s": t1 - t0, "compile_s": t2 - t1, "edit_to_compiled_s": t2 - t0,
            "smoke_s": t3 - t2, "edit_to_verified_s": t3 - t0, "max_dx": dx,
            "full_rebuild_s": full, "regenerate_cpu_s": c1 - c0, "compile_cpu_s": c2 - c1}


def import_time(module: str, repeat: int = 3) -> float:
    """Median wall time of a fresh interpreter importing ``module`` minus one importing nothing."""
    def once(code):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        return time.perf_counter() - t0
    return statistics.median(once(f"import {module}") - once("pass") for _ in range(repeat))


def single_precision_itae(cfg, work: Path, duration: float | None = None) -> dict:
    """``{(controller, sensor, reference): (dev x_c, dev x_jc)}``: relative ITAE deviation of
    the single-precision closed loop from the double one (both generated C), 10 s."""
    from lfjc.sim.metrics import itae
    write_tree(generate(cfg), work / "itae_gen")
    lib_d = GeneratedLib(compile_tree(work / "itae_gen", work / "itae_d.so", OPT))
    lib_f = GeneratedLib(compile_tree(work / "itae_gen" / "single", work / "itae_f.so", OPT), "float")
    out = {}
    for name in CONTROLLERS:
        law = build_controller(name, cfg)
        nd = len(law.diag_names)
        for sensor in ("ideal", "rig"):
            for ref in ("square", "sine"):
                res = ClosedLoop(cfg, law, sensor).run(ref, duration)
                xd = lib_d.loop(name, res.ref, nd, rig=sensor == "rig")[0]
                xf = lib_f.loop(name, res.ref, nd, rig=sensor == "rig")[0].astype(float)
                r = res.ref[:, 0]
                out[(name, sensor, ref)] = tuple(
                    abs(itae(res.t, r - xf[:, c]) - itae(res.t, r - xd[:, c])) / itae(res.t, r - xd[:, c])
                    for c in (0, 1))
    return out


def main(argv=None) -> int:
    smoke = smoke_mode()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1_000_000, help="C steps per controller (>= 1e6)")
    ap.add_argument("--repeat", type=int, default=5, help="passes of the tuning loop")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--single-itae", action="store_true",
                    help="only print the single-vs-double closed-loop ITAE table")
    args = ap.parse_args(argv)
    if smoke:  # each path once with small sizes: a crash shows, the figures mean nothing
        args.steps, args.repeat = 20_000, 1
    if find_cc() is None:
        print("bench_codegen: no C compiler", file=sys.stderr)
        return 2
    cfg = load_config()
    work = Path(tempfile.mkdtemp(prefix="lfjc-bench-codegen-"))
    if args.single_itae:
        try:
            table = single_precision_itae(cfg, work, 1.0 if smoke else None)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        print(f"single-precision closed-loop ITAE deviation from double, 10 s, x_c / x_jc "
              f"(config sha256 {cfg.sha256[:12]}):")
        print(f"  {'controller':<10} " + " ".join(f"{s + ' ' + r:>20}" for s in ("ideal", "rig")
                                                  for r in ("square", "sine")))
        for name in CONTROLLERS:
            cells = [f"{100 * table[(name, s, r)][0]:.3f}% / {100 * table[(name, s, r)][1]:.3f}%"
                     for s in ("ideal", "rig") for r in ("square", "sine")]
            print(f"  {name:<10} " + " ".join(f"{c:>20}" for c in cells))
        return 0
    try:
        write_tree(generate(cfg), work / "gen")
        c = c_step_times(work / "gen", work, args.steps)
        py = python_call_times(cfg, 2000 if smoke else 20000)
        # Gains never used before, so the object cache cannot hold the edited files.
        base = load_config().two_loop.c1 * (1 + 1e-9 * (time.time_ns() % 1_000_000))
        # Warm the simulator's compiled-chunk cache so the loop times what a user repeats.
        if not smoke:
            edit_to_compiled(work, base)
        loops = [edit_to_compiled(work, base * (1 + 1e-3 * (i + 1))) for i in range(args.repeat)]
        warm = [edit_to_compiled(work, base * (1 + 1e-3 * (i + 1 + args.repeat)), in_process=True)
                for i in range(args.repeat)]
        imports = {m: import_time(m, 1 if smoke else 3) for m in ("lfjc.codegen", "scipy.signal")}
    finally:
        shutil.rmtree(work, ignore_errors=True)
    med = {k: statistics.median(p[k] for p in loops) for k in loops[0]}
    med_warm = {k: statistics.median(p[k] for p in warm) for k in warm[0]}
    result = {"c": c, "python_ns_per_call": py, "loop_median": med, "loop_passes": len(loops),
              "loop_in_process_median": med_warm,
              "import_s": imports,
              "opt": OPT, "cc": os.path.basename(find_cc())}
    if args.json:
        print(json.dumps(result, indent=2, sort_keys=True))
        return 0
    print(f"C step time ({args.steps} steps, {OPT}, median of 1000-step batches) vs the same "
          f"CasADi Function called from Python:")
    print(f"  {'controller':<10} {'C ns/step':>10} {'cpu':>7} {'fastest':>8} {'C _p ns/step':>13} {'cpu':>7} "
          f"{'Python ns/call':>15} {'ratio':>6}")
    for name in CONTROLLERS:
        r = c[name]
        print(f"  {name:<10} {r['ns_per_step']:>10.1f} {r['ns_per_step_cpu']:>7.1f} {r['ns_per_step_min']:>8.1f} "
              f"{r['ns_per_step_p']:>13.1f} {r['ns_per_step_p_cpu']:>7.1f} {py[name]:>15.0f} "
              f"{py[name] / r['ns_per_step']:>6.0f}")
    print("  (ns/step: median wall time of 1000-step batches, the figure; cpu: median on the thread's "
          "CPU clock; fastest: quickest batch)")
    print(f"edit a gain -> lfjc codegen -> compile -> smoke test (median of {len(loops)} passes):")
    print(f"  regenerate {med['regenerate_s']:.2f} s + compile {med['compile_s']:.2f} s = "
          f"edit-to-compiled {med['edit_to_compiled_s']:.2f} s; smoke test {med['smoke_s']:.2f} s "
          f"(edit-to-verified {med['edit_to_verified_s']:.2f} s, max |dx| {med['max_dx']:.2g} m)")
    print(f"  CPU time (user+sys, less sensitive to other load): regenerate {med['regenerate_cpu_s']:.2f} s, "
          f"compile {med['compile_cpu_s']:.2f} s")
    print(f"  full rebuild of the double tree instead of incremental: {med['full_rebuild_s']:.2f} s")
    print(f"  regenerating in a warm interpreter (generate() + write_tree()) instead: "
          f"{med_warm['regenerate_s']:.2f} s + compile {med_warm['compile_s']:.2f} s = "
          f"{med_warm['edit_to_compiled_s']:.2f} s")
    print(f"  of the regenerate step, importing lfjc.codegen takes {imports['lfjc.codegen']:.2f} s, "
          f"of which scipy.signal (lfjc.model.sensor) {imports['scipy.signal']:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
