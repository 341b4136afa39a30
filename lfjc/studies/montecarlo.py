"""Monte Carlo robustness study on the twin (N sampled plants, all three controllers).

Uncertainty (stated, and the only one sampled): each of K_s, m_jc, B_eq and B_eqjc of the
simulated plant is multiplied by an independent factor drawn uniformly from
``[1 - spread, 1 + spread]`` (default spread 0.2), around the twin's plant (config value times
its ``[twin].mismatch_*`` factor). All other twin options (friction, delay, noise, quantization)
come from the config. The controllers keep the config's nominal parameters.

Every controller runs the same sampled plants. Runs are simulated in batches by one compiled
library per controller (``lfjc.sim.twin.TwinLoop``), batches in parallel threads (the compiled call
releases the GIL), with a plain-text progress bar on stderr.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lfjc.derive.cards import PAPER_LAWS
from lfjc.core.atomic import write_text_atomic
from lfjc.sim.metrics import itae
from lfjc.signals.reference import reference_samples
from lfjc.sim.scenario import Scenario
from lfjc.sim.twin import MISMATCH_PARAMS, UNCERTAINTY, TwinLoop

DEFAULT_SPREAD = UNCERTAINTY
DEFAULT_BATCH = 25


def sample_factors(runs: int, spread: float, seed: int) -> np.ndarray:
    """Independent uniform factors in [1 - spread, 1 + spread], shape (runs, 4), ordered like
    ``MISMATCH_PARAMS`` (K_s, m_jc, B_eq, B_eqjc)."""
    if not 0 <= spread < 1:
        raise ValueError(f"spread must be in [0, 1), got {spread}")
    rng = np.random.default_rng(seed)
    return 1.0 + spread * rng.uniform(-1.0, 1.0, size=(runs, len(MISMATCH_PARAMS)))


def plant_thetas(cfg, factors: np.ndarray, scenario=None) -> np.ndarray:
    """``theta_twin`` of each sampled plant: the scenario's plant (default the config's
    ``[twin]``) with the factors applied on top of its mismatch."""
    sc = Scenario.from_twin(cfg) if scenario is None else scenario
    return np.array([sc.plant_theta(cfg, dict(zip(MISMATCH_PARAMS, f))) for f in factors])


@dataclass
class ControllerRuns:
    """Per-run results of one controller (arrays of length ``runs``)."""

    controller: str
    itae_xc: np.ndarray       # m s^2
    itae_xjc: np.ndarray      # m s^2
    peak_x: np.ndarray        # m, max |x_c|, |x_jc| over the run
    peak_u: np.ndarray        # V, max |u| applied
    sat_fraction: np.ndarray  # fraction of samples with |u| at the voltage limit
    finite: np.ndarray        # bool, the run stayed finite

    def within_position(self, limit: float) -> np.ndarray:
        return self.finite & (self.peak_x <= limit)

    def within_voltage(self, limit: float) -> np.ndarray:
        """Never reached the voltage limit (the clamp was never active)."""
        return self.finite & (self.peak_u < limit - 1e-9)


@dataclass
class MonteCarloResult:
    reference: str
    duration: float
    spread: float
    seed: int
    factors: np.ndarray
    runs: dict = field(default_factory=dict)   # controller -> ControllerRuns
    position_limit: float = 0.0
    voltage_limit: float = 0.0
    wall_time: float = 0.0
    compile_time: float = 0.0
    run_times: dict = field(default_factory=dict)  # controller -> s (wall) simulating its runs
    cpu_times: dict = field(default_factory=dict)  # controller -> s of CPU, all threads
    scenario: dict | None = None  # lfjc.sim.scenario.Scenario.metadata() of the runs

    def summary(self) -> dict:
        """Per controller: ITAE median and p95 (m s^2), fractions within the limits."""
        out = {}
        for name, r in self.runs.items():
            out[name] = {
                "itae_xc_median": _pct(r.itae_xc, 50), "itae_xc_p95": _pct(r.itae_xc, 95),
                "itae_xjc_median": _pct(r.itae_xjc, 50), "itae_xjc_p95": _pct(r.itae_xjc, 95),
                "within_position": float(np.mean(r.within_position(self.position_limit))),
                "within_voltage": float(np.mean(r.within_voltage(self.voltage_limit))),
                "within_both": float(np.mean(r.within_position(self.position_limit)
                                             & r.within_voltage(self.voltage_limit))),
                "sat_fraction_median": _pct(r.sat_fraction, 50),
                "diverged": int(np.sum(~r.finite)),
            }
        return out


def _pct(a, q) -> float:
    a = np.where(np.isfinite(a), a, np.inf)
    return float(np.percentile(a, q)) if a.size else float("nan")


class Progress:
    """A plain-text progress bar on a stream: carriage returns on a terminal, otherwise one
    line per tenth."""

    def __init__(self, label: str, total: int, stream=None, width: int = 30):
        self.label, self.total, self.width = label, total, width
        self.stream = sys.stderr if stream is None else stream
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.done = 0
        self.t0 = time.perf_counter()
        self._last_tenth = -1
        self._lock = threading.Lock()

    def advance(self, n: int) -> None:
        with self._lock:
            self.done += n
            frac = self.done / self.total if self.total else 1.0
            tenth = int(frac * 10)
            if not self.tty and tenth == self._last_tenth and self.done < self.total:
                return
            self._last_tenth = tenth
            bar = "#" * int(round(frac * self.width))
            line = (f"{self.label} [{bar:<{self.width}}] {self.done}/{self.total} runs "
                    f"{time.perf_counter() - self.t0:.1f} s")
            end = "\n" if (not self.tty or self.done >= self.total) else ""
            self.stream.write(("\r" if self.tty else "") + line + end)
            self.stream.flush()


def _evaluate(logs: np.ndarray, t: np.ndarray, r: np.ndarray, vlim: float):
    """Metrics of a batch of logs (runs, N, nlog)."""
    x_c, x_jc, u = logs[:, :, 0], logs[:, :, 1], logs[:, :, 8]
    finite = np.all(np.isfinite(logs[:, :, :9]), axis=(1, 2))
    with np.errstate(invalid="ignore"):
        ic = np.array([itae(t, x_c[i] - r) if finite[i] else np.inf for i in range(logs.shape[0])])
        ij = np.array([itae(t, x_jc[i] - r) if finite[i] else np.inf for i in range(logs.shape[0])])
        peak_x = np.where(finite, np.max(np.abs(logs[:, :, :2]), axis=(1, 2)), np.inf)
        peak_u = np.where(finite, np.max(np.abs(u), axis=1), np.inf)
        sat = np.mean(np.abs(u) >= vlim - 1e-9, axis=1)
    return ic, ij, peak_x, peak_u, sat, finite


def run_montecarlo(cfg, controllers=PAPER_LAWS, reference: str = "sine",
                   runs: int = 1000, spread: float = DEFAULT_SPREAD, seed: int = 0,
                   duration: float | None = None, jobs: int | None = None,
                   batch: int = DEFAULT_BATCH, progress: bool = True, stream=None,
                   backend: str | None = None, scenario=None) -> MonteCarloResult:
    """Simulate ``runs`` sampled plants under each controller on the twin.

    ``jobs`` threads (default: the number of cores) each run batches of ``batch`` plants.
    Measurement noise (``[twin].noise_std``) is drawn per run from ``(noise_seed, run)``, so the
    result does not depend on ``jobs`` or ``batch``. ``scenario``: a
    :class:`lfjc.sim.scenario.Scenario` run instead of the config's ``[twin]`` (its mismatch is
    the centre of the sampled box, its disturbance is shared by all runs).
    """
    from lfjc.derive import build_controller

    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    jobs = jobs or os.cpu_count() or 1
    batch = max(1, min(batch, math.ceil(runs / jobs)))
    rc = cfg.reference
    duration = rc.duration if duration is None else duration
    n = int(round(duration / cfg.sampling.T_s))
    t = np.arange(n) * cfg.sampling.T_s
    refs = reference_samples(reference, t, rc.frequency, rc.amplitude, rc.offset)
    factors = sample_factors(runs, spread, seed)
    sc = Scenario.from_twin(cfg) if scenario is None else scenario
    thetas = plant_thetas(cfg, factors, sc)
    res = MonteCarloResult(reference, duration, spread, seed, factors,
                           position_limit=cfg.limits.position_limit, voltage_limit=cfg.limits.voltage_limit)
    t_start = time.perf_counter()
    # Compile the controllers' libraries concurrently (gcc runs in subprocesses).
    with ThreadPoolExecutor(max_workers=max(1, min(jobs, len(controllers)))) as ex:
        loops = list(ex.map(lambda name: TwinLoop(cfg, build_controller(name, cfg), batch=batch,
                                                  backend=backend, scenario=sc), controllers))
    res.compile_time = time.perf_counter() - t_start
    std, nseed = sc.noise_std, sc.noise_seed
    res.scenario = sc.metadata()
    starts = list(range(0, runs, batch))
    vlim = cfg.limits.voltage_limit
    for name, loop in zip(controllers, loops):
        out = {k: np.empty(runs) for k in ("ic", "ij", "px", "pu", "sat")}
        fin = np.empty(runs, bool)
        bar = Progress(f"montecarlo {name:<4}", runs, stream) if progress else None
        local = threading.local()

        def work(i0, loop=loop, out=out, fin=fin, bar=bar, local=local):
            h = getattr(local, "h", None)
            if h is None:
                h = local.h = loop.native_copy()
            idx = np.arange(i0, min(i0 + batch, runs))
            noise = None
            if std > 0:
                noise = np.stack([std * np.random.default_rng([nseed, int(i)]).standard_normal((n, 2))
                                  for i in idx])
            logs = loop.run_batch(refs, thetas[idx], noise=noise, handle=h)
            ic, ij, px, pu, sat, f = _evaluate(logs, t, refs[:, 0], vlim)
            out["ic"][idx], out["ij"][idx], out["px"][idx] = ic, ij, px
            out["pu"][idx], out["sat"][idx], fin[idx] = pu, sat, f
            if bar:
                bar.advance(idx.size)

        t_ctrl, c_ctrl = time.perf_counter(), time.process_time()
        with ThreadPoolExecutor(max_workers=jobs) as ex:
            list(ex.map(work, starts))
        res.run_times[name] = time.perf_counter() - t_ctrl
        res.cpu_times[name] = time.process_time() - c_ctrl
        res.runs[name] = ControllerRuns(name, out["ic"], out["ij"], out["px"], out["pu"], out["sat"], fin)
    res.wall_time = time.perf_counter() - t_start
    return res


MEMORY_OVERHEAD = 16 * 2**20  # bytes, independent of the run's size (see memory_estimate)


def memory_estimate(cfg, controllers, runs: int, duration: float | None = None, jobs: int | None = None,
                    batch: int = DEFAULT_BATCH) -> int:
    """Bytes :func:`run_montecarlo` holds at its peak: each of ``jobs`` threads has a batch of
    logs (``run_batch``: the chunked log and its reshaped copy, ``nlog`` doubles a sample:
    state, measurement, voltage and the controller's diagnostics) and its noise and
    disturbance inputs; plus the reference samples and a fixed :data:`MEMORY_OVERHEAD` (the
    compiled loops' work arrays, the result tables: 3-7 MB traced for one to three laws). An
    upper estimate, for a check before anything is written."""
    from lfjc.derive import build_controller
    jobs = jobs or os.cpu_count() or 1
    batch = max(1, min(batch, math.ceil(runs / jobs)))
    duration = cfg.reference.duration if duration is None else duration
    n = int(round(duration / cfg.sampling.T_s))
    nlog = 9 + max(len(build_controller(c, cfg).diag_names) for c in controllers)
    per_sample = 2 * nlog + 2 + 2 + 3  # log twice, noise, noise padded, disturbance
    return MEMORY_OVERHEAD + 8 * (min(jobs, math.ceil(runs / batch)) * batch * n * per_sample + 7 * n + 6 * runs)


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (``MemAvailable``), or ``None``."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


# --- outputs -------------------------------------------------------------------------------

def summary_table(res: MonteCarloResult) -> str:
    """The summary as a Markdown table."""
    s = res.summary()
    lines = [
        f"Monte Carlo on the twin: {len(res.factors)} plants, K_s, m_jc, B_eq, B_eqjc each x U[1 - {res.spread:g}, "
        f"1 + {res.spread:g}], reference {res.reference}, T = {res.duration:g} s, seed {res.seed}; "
        f"ITAE in m s^2.",
        "",
        "| controller | ITAE x_c median | ITAE x_c p95 | ITAE x_jc median | ITAE x_jc p95 | "
        f"within +/-{res.position_limit:g} m | never at {res.voltage_limit:g} V | both | diverged |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, m in s.items():
        lines.append(f"| {name.upper()} | {m['itae_xc_median']:.4g} | {m['itae_xc_p95']:.4g} | "
                     f"{m['itae_xjc_median']:.4g} | {m['itae_xjc_p95']:.4g} | {m['within_position']:.1%} | "
                     f"{m['within_voltage']:.1%} | {m['within_both']:.1%} | {m['diverged']} |")
    return "\n".join(lines) + "\n"


def write_outputs(res: MonteCarloResult, out_dir, fmt: str = "png") -> list:
    """``montecarlo.csv`` (one row per controller and run), ``montecarlo.md``,
    ``montecarlo.json`` and ``montecarlo.png`` in ``out_dir``, each written atomically."""
    import json
    from pathlib import Path

    out_dir = Path(out_dir)
    written = []
    header = ["controller", "run"] + [f"f_{n}" for n in MISMATCH_PARAMS] + [
        "itae_xc", "itae_xjc", "peak_x", "peak_u", "sat_fraction", "finite"]
    rows = [",".join(header)]
    for name, r in res.runs.items():
        for i in range(len(res.factors)):
            vals = [name, str(i)] + [f"{v:.6g}" for v in res.factors[i]] + [
                f"{v:.9g}" for v in (r.itae_xc[i], r.itae_xjc[i], r.peak_x[i], r.peak_u[i], r.sat_fraction[i])
            ] + [str(int(r.finite[i]))]
            rows.append(",".join(vals))
    written.append(write_text_atomic(out_dir / "montecarlo.csv", "\n".join(rows) + "\n"))
    written.append(write_text_atomic(out_dir / "montecarlo.md", summary_table(res)))
    meta = {"reference": res.reference, "duration_s": res.duration, "runs": len(res.factors),
            "spread": res.spread, "seed": res.seed, "uncertain": list(MISMATCH_PARAMS),
            "distribution": "independent uniform factors", "itae_units": "m s^2",
            "wall_time_s": res.wall_time, "compile_time_s": res.compile_time, "run_times_s": res.run_times, "cpu_times_s": res.cpu_times,
            "summary": res.summary(), "scenario": res.scenario}
    written.append(write_text_atomic(out_dir / "montecarlo.json", json.dumps(meta, indent=2, sort_keys=True) + "\n"))
    written.append(plot_montecarlo(res, out_dir / f"montecarlo.{fmt}"))
    return written


def plot_montecarlo(res: MonteCarloResult, path):
    """Box plots of ITAE per controller (x_c, x_jc) and ITAE x_jc against the K_s factor."""
    from lfjc.io.plots import styled
    return styled(_draw_montecarlo)(res, path)


def _draw_montecarlo(res: MonteCarloResult, path):
    from lfjc.io.plots import PAPER_WIDTH, legend_outside, new_figure, save_figure

    names = list(res.runs)
    fig, axes = new_figure((14, 4.8), (PAPER_WIDTH[2], 2.8), 1, 3)
    for ax, key, title in ((axes[0], "itae_xc", "cart $x_c$"), (axes[1], "itae_xjc", "joint cart $x_{jc}$")):
        data = [np.asarray(getattr(res.runs[n], key))[np.isfinite(getattr(res.runs[n], key))] for n in names]
        ax.boxplot(data, whis=(5, 95), showfliers=True)
        ax.set_xticks(range(1, len(names) + 1), [n.upper() for n in names])
        ax.set_yscale("log")
        ax.set_ylabel("ITAE (m s$^2$)")
        ax.set_title(f"ITAE {title} (whiskers 5-95 %)")
        ax.grid(True, alpha=0.3)
    ax = axes[2]
    from lfjc.io.plots import style
    for n in names:
        st = style(n)
        ax.plot(res.factors[:, 0], res.runs[n].itae_xjc, st["marker"], color=st["color"], ms=3, mfc="none",
                alpha=0.7, label=st["label"])
    ax.set_xlabel("factor on $K_s$")
    ax.set_ylabel("ITAE $x_{jc}$ (m s$^2$)")
    ax.set_yscale("log")
    legend_outside(ax, "above", ncol=2)
    ax.grid(True, alpha=0.3)
    fig.suptitle(f"{len(res.factors)} sampled plants, \u00b1{res.spread:.0%} on $K_s$, $m_{{jc}}$, $B_{{eq}}$, "
                 f"$B_{{eq,jc}}$; {res.reference} reference, T = {res.duration:g} s")
    save_figure(fig, path)
    return path
