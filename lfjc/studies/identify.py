"""Identification of the weakly sourced plant parameters from a logged run.

Fits ``K_s, m_jc, B_eq, B_eqjc`` (and, when enabled, the Coulomb forces of the twin's friction
model, ``coulomb_c, coulomb_jc``) to the measured positions of a CSV log by nonlinear least
squares with multiple shooting (CasADi + IPOPT):

    min_{q, X_0..X_K}  1/2 sum_k |pos_k - C x_k(q, X)|^2 / sigma_s^2
    s.t.               X_{j+1} = Phi_M(X_j, u_{jM..jM+M-1}, q)     (continuity)

where ``Phi_M`` is ``M`` samples of the simulator's own sampled plant (zero-order-held logged
volts, RK4 substeps, ``lfjc.sim.twin.twin_plant_step``), ``X_j`` the state at every ``M``-th
sample and ``q`` the parameters relative to the config's values. Only positions are fitted:
in a rig log velocities are filtered estimates, not measurements. The other plant parameters
(the motor, gearbox, M_c: firmly sourced) are held at the config's values.

Uncertainty: Gauss-Newton covariance of the constrained problem at the solution,
``Cov(w) = s^2 [[J'J, G'], [G, 0]]^-1`` (top-left block), with ``s^2`` the residual variance
``SSR / (n_residuals - n_free)``. It assumes white measurement noise and a correct model
structure; quantization, friction left out of the fit, or a delay make it optimistic.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from lfjc.core.atomic import write_text_atomic
from lfjc.core.ipopt import IterationCallback
from lfjc.io.logs import LogError
from lfjc.model import PARAM_NAMES
from lfjc.sim.twin import N_THETA, TWIN_PARAM_NAMES, twin_plant_step

FIT_PARAMS = ("K_s", "m_jc", "B_eq", "B_eqjc")
FRICTION_PARAMS = ("coulomb_c", "coulomb_jc")
FRICTION_SCALE = 0.1  # N: decision variable 1 = 0.1 N of Coulomb friction
MIN_SAMPLES = 200
# Only the positions are fitted: a log in which both carts stay within a few encoder counts
# (IP02: 2.3e-5 m per count) holds nothing to identify, whatever the voltage (none applied,
# or a cart held). IPOPT "succeeds" on an all-zero log at the config's values with an
# uncertainty that is not finite; such a log is refused before the fit.
MIN_MOTION_PTP = 1e-4    # m peak to peak, about 4 encoder counts
# ... and a log of this plant stays within these (the IP02's track is 0.814 m long; no amplifier
# of the rig gives 100 V): larger values are another unit or another machine.
MAX_POSITION = 10.0      # m
MAX_VOLTAGE = 100.0      # V


@dataclass
class Log:
    path: str
    t: np.ndarray    # (N,) s
    pos: np.ndarray  # (N, 2) m, measured x_c, x_jc
    u: np.ndarray    # (N,) V applied over [t_k, t_k+1)
    T_s: float
    position_columns: tuple


def _intervals(log, interval, what: str):
    """``(M, K, n)``: ``K`` whole intervals of ``M`` samples cover the first ``n`` samples."""
    M = int(interval)
    K = (log.t.size - 1) // M
    if K < 1:
        raise ValueError(f"log too short for {what} intervals of {M} samples")
    return M, K, K * M + 1


def read_log(path, columns=None) -> Log:
    """Read and check a log for identification (:func:`lfjc.io.logs.load_log`: the project's
    CSV, a CSV mapped by ``columns``, or a ``.mat``; plus: a line end after the last line of a
    CSV, at least ``MIN_SAMPLES`` samples, a uniform time step). Velocities are not needed.

    Positions are the measured ``y_x_c, y_x_jc`` columns (:mod:`lfjc.core.log_schema`: what the
    encoders read, in a simulated and in a rig log alike). A log without measured positions (a
    rig log of QUARC, Simulink or another tool, its encoder positions mapped onto ``x_c, x_jc``
    by ``columns``) is fitted to its ``x_c, x_jc``, read as the encoder positions
    (:func:`lfjc.core.log_schema.measured_positions`); ``Log.position_columns`` names the pair
    used. Raises :class:`lfjc.io.logs.LogError` with one line naming the file and the line.
    """
    from lfjc.core.log_schema import MEASURED_POSITIONS, TRUE_POSITIONS, measured_positions
    from lfjc.io.logs import load_log

    # streamed for a CSV; a cut-off CSV log is refused
    cols = load_log(path, columns, need=("t", "x_c", "x_jc", "u"), require_final_newline=True)
    path = str(path)
    n = cols["t"].size
    if n < MIN_SAMPLES:
        raise LogError(f"{path}: line {n + 1}: only {n} samples, need at least {MIN_SAMPLES}")
    t = cols["t"]
    dt = np.diff(t)
    period = float(np.median(dt))
    bad = np.flatnonzero(np.abs(dt - period) > 1e-6 * period + 1e-9)
    if bad.size:
        k = int(bad[0])  # samples k and k + 1 are lines k + 2 and k + 3
        raise LogError(f"{path}: line {k + 3}: time step {dt[k]:.6g} s differs from the log's period "
                       f"{period:.6g} s (missing or repeated samples)")
    T_s = float((t[-1] - t[0]) / (n - 1))
    # Measured positions: the project's logs have them (lfjc.core.log_schema; a pre-schema
    # harness log's x_c, x_jc were renamed to y_* by the reader); a foreign rig log has its
    # encoder positions under x_c, x_jc.
    names = measured_positions(cols)
    if names is None:
        have = [n for n in MEASURED_POSITIONS + TRUE_POSITIONS if n in cols]
        raise LogError(f"{path}: line 1: no measured positions to identify from: {','.join(MEASURED_POSITIONS)}, "
                       f"or {','.join(TRUE_POSITIONS)} in a log without measured ones (the log has "
                       f"{','.join(have) or 'none of them'})")
    pos = np.column_stack([cols[names[0]], cols[names[1]]])
    if not np.all(np.isfinite(pos)):
        k = int(np.flatnonzero(~np.all(np.isfinite(pos), axis=1))[0])
        raise LogError(f"{path}: line {k + 2}: non-finite position in {names[0]} or {names[1]}")
    big = [(nm, a, lim) for nm, a, lim in ((names[0], pos[:, 0], MAX_POSITION), (names[1], pos[:, 1], MAX_POSITION),
                                           ("u", cols["u"], MAX_VOLTAGE)) if np.max(np.abs(a)) > lim]
    if big:
        nm, a, lim = big[0]
        k = int(np.flatnonzero(np.abs(a) > lim)[0])
        raise LogError(f"{path}: line {k + 2}: {nm} = {float(a[k]):.6g} is beyond {lim:g} "
                       f"{'V' if nm == 'u' else 'm'}: not a log of the cart (wrong --columns scale?)")
    motion = float(np.max(np.ptp(pos, axis=0)))
    if motion < MIN_MOTION_PTP:
        raise LogError(f"{path}: no excitation to identify from: the carts move by {motion:.3g} m peak to "
                       f"peak, less than {MIN_MOTION_PTP:g} m (the voltage varies by "
                       f"{float(np.ptp(cols['u'])):.3g} V)")
    return Log(path, t, pos, cols["u"], T_s, names)


@dataclass
class Identified:
    names: tuple            # fitted parameter names
    values: np.ndarray      # fitted values (SI)
    initial: np.ndarray     # starting values (the config's)
    std: np.ndarray         # 1-sigma uncertainty (SI), nan if not estimable
    rms: np.ndarray         # (2,) m, position residual RMS per cart
    fit_pct: np.ndarray     # (2,) %, 100 (1 - |e| / |y - mean y|) per cart
    sigma: float            # m, residual standard deviation used for the covariance
    iterations: int
    status: str
    success: bool
    wall_time: float
    at_bound: tuple         # names of parameters that ended at a bound (covariance invalid)

    def report(self) -> str:
        lines = [f"IPOPT: {self.status} after {self.iterations} iterations, {self.wall_time:.1f} s",
                 f"fit x_c  = {self.fit_pct[0]:.3f} %  RMS residual {self.rms[0] * 1e6:.3g} \u00b5m",
                 f"fit x_jc = {self.fit_pct[1]:.3f} %  RMS residual {self.rms[1] * 1e6:.3g} \u00b5m",
                 f"{'parameter':<11}{'initial':>12}{'identified':>14}{'1-sigma':>12}{'rel.':>9}"]
        for n, v0, v, s in zip(self.names, self.initial, self.values, self.std):
            unit = _UNITS.get(n, "")
            rel = f"{s / abs(v):.2%}" if v != 0 and math.isfinite(s) else "-"
            mark = "  (at bound)" if n in self.at_bound else ""
            lines.append(f"{n:<11}{v0:>12.5g}{v:>14.6g}{s:>12.3g}{rel:>9}  {unit}{mark}")
        return "\n".join(lines)


_UNITS = {"K_s": "N/m", "m_jc": "kg", "B_eq": "N s/m", "B_eqjc": "N s/m", "coulomb_c": "N", "coulomb_jc": "N"}


def _base_theta(cfg) -> np.ndarray:
    theta = np.zeros(N_THETA)
    for i, n in enumerate(PARAM_NAMES):
        theta[i] = getattr(cfg.plant, n)
    theta[len(PARAM_NAMES)] = cfg.twin.coulomb_c
    theta[len(PARAM_NAMES) + 1] = cfg.twin.coulomb_jc
    return theta


class _Progress(IterationCallback):
    def __init__(self, nx, ng, report):
        self.report = report
        IterationCallback.__init__(self, nx, ng, "lfjc_identify_progress")

    def iteration(self, d):
        self.report(self.k, float(d["f"]))


def identify(cfg, log: Log, friction: bool = False, interval: int = 50, max_iter: int = 100,
             verbose: bool = False, progress=None) -> Identified:
    """Fit the parameters to ``log`` starting from the config's values (see module docstring).

    ``friction``: also fit the Coulomb forces (the twin's smooth-sign model, with the
    config's ``[twin].coulomb_velocity``). ``interval``: samples per shooting interval.
    ``progress(k, cost)`` is called after every IPOPT iteration ``k`` (cost: half the sum of
    squared residuals in encoder counts).
    """
    t0 = time.perf_counter()
    names = FIT_PARAMS + (FRICTION_PARAMS if friction else ())
    base = _base_theta(cfg)
    idx = [TWIN_PARAM_NAMES.index(n) for n in names]
    scale = np.array([FRICTION_SCALE if n in FRICTION_PARAMS else base[i] for n, i in zip(names, idx)])
    if np.any(scale <= 0):
        zero = [n for n, s in zip(names, scale) if s <= 0]
        raise ValueError(f"cannot fit {', '.join(zero)}: the config's value is 0 (used as the scale)")
    initial = np.array([base[i] for i in idx])
    q0 = initial / scale
    nq = len(names)

    M, K, n_used = _intervals(log, interval, "shooting")
    pos = log.pos[:n_used]
    u = log.u[:n_used - 1]

    step = twin_plant_step(log.T_s, cfg.sampling.rk4_substeps, cfg.twin.coulomb_velocity, friction)
    # One shooting interval: (x_j, u[M], q) -> (positions at the M - 1 inner samples, x_{j+1}).
    xs = ca.SX.sym("x", 4)
    us = ca.SX.sym("u", M)
    qs = ca.SX.sym("q", nq)
    th = ca.SX(ca.DM(base))
    for k, i in enumerate(idx):
        th[i] = qs[k] * scale[k]
    x = xs
    inner = []
    for k in range(M):
        x = step(x, us[k], th)
        if k < M - 1:
            inner.append(x[:2])
    F = ca.Function("shoot", [xs, us, qs], [ca.horzcat(*inner), x])
    FK = F.map(K, "thread", os.cpu_count() or 1)

    x_scale = np.array([1e-2, 1e-2, 1e-1, 1e-1])
    Xs = ca.MX.sym("X", 4, K + 1)               # scaled node states
    q = ca.MX.sym("q", nq)
    X = ca.diag(ca.DM(x_scale)) @ Xs
    U = ca.DM(u.reshape(K, M).T)                 # column j: the volts of interval j
    inner_pos, x_end = FK(X[:, :K], U, ca.repmat(q, 1, K))
    sig = cfg.hardware.encoder_m_per_count      # residuals in encoder counts: O(1) numbers
    meas_nodes = pos[::M].T                      # (2, K + 1)
    # inner_pos is 2 x ((M-1) K), interval-major: column j (M-1) + k is sample j M + k + 1.
    meas_inner = np.concatenate([pos[j * M + 1:(j + 1) * M] for j in range(K)], axis=0).T
    r_nodes = (X[:2, :] - ca.DM(meas_nodes)) / sig
    r_inner = (inner_pos - ca.DM(meas_inner)) / sig
    res = ca.vertcat(ca.vec(r_nodes), ca.vec(r_inner))
    g = ca.vec((x_end - X[:, 1:]) / ca.DM(np.tile(x_scale[:, None], (1, K))))
    w = ca.vertcat(q, ca.vec(Xs))
    nlp = {"x": w, "f": 0.5 * ca.sumsqr(res), "g": g}
    opts = {"ipopt.max_iter": max_iter, "ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-8,
            "ipopt.print_level": 5 if verbose else 0, "print_time": verbose,
            "ipopt.sb": "yes", "show_eval_warnings": verbose}
    if progress is not None:
        opts["iteration_callback"] = _Progress(w.numel(), g.numel(), progress)
    solver = ca.nlpsol("identify", "ipopt", nlp, opts)

    # Initial nodes: measured positions and their smoothed finite-difference velocities.
    v_est = np.gradient(_smooth(pos, 5), log.T_s, axis=0)
    X0 = np.column_stack([pos, v_est])[::M].T / x_scale[:, None]
    lbq = np.array([0.0 if n in FRICTION_PARAMS else 0.1 for n in names])
    ubq = np.array([1e3 if n in FRICTION_PARAMS else 10.0 for n in names])
    lbw = np.concatenate([lbq, -np.inf * np.ones(4 * (K + 1))])
    ubw = np.concatenate([ubq, np.inf * np.ones(4 * (K + 1))])
    w0 = np.concatenate([q0, X0.ravel(order="F")])
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=0, ubg=0)
    stats = solver.stats()
    w_opt = np.array(sol["x"]).ravel()
    q_opt = w_opt[:nq]
    values = q_opt * scale

    # Fit quality and the Gauss-Newton covariance of the constrained problem.
    Jf = ca.Function("identify_jacobians", [w], [res, ca.jacobian(res, w), ca.jacobian(g, w)])
    r_val, J, G = Jf(w_opt)
    r_val = np.array(r_val).ravel() * sig
    J = _to_scipy(J) * sig
    G = _to_scipy(G)
    n_res, n_free = r_val.size, nq + 4
    with np.errstate(all="ignore"):  # a fit gone astray shows as a non-finite uncertainty, refused below
        s2 = float(r_val @ r_val) / max(n_res - n_free, 1)
        std_q = _constrained_std(J, G, nq, s2) if math.isfinite(s2) else np.full(nq, np.nan)
    std = std_q * scale
    bad = [n for n, v in zip(names, std) if not math.isfinite(float(v))]
    if bad:
        raise ValueError(f"{log.path}: the log does not determine {', '.join(bad)} (uncertainty not finite: "
                         f"too little excitation, or a parameter without effect on the positions); nothing written")

    r_nodes_v = r_val[:2 * (K + 1)].reshape(K + 1, 2)
    r_inner_v = r_val[2 * (K + 1):].reshape(-1, 2)
    e = np.vstack([r_nodes_v, r_inner_v])
    rms = np.sqrt(np.mean(e**2, axis=0))
    dev = np.linalg.norm(pos - pos.mean(axis=0), axis=0)
    fit_pct = 100.0 * (1.0 - np.linalg.norm(e, axis=0) / np.where(dev > 0, dev, np.nan))
    at_bound = tuple(n for n, v, lo, hi in zip(names, q_opt, lbq, ubq)
                     if abs(v - lo) < 1e-6 * max(1, abs(lo)) or abs(v - hi) < 1e-6 * abs(hi))
    return Identified(names, values, initial, std, rms, fit_pct, math.sqrt(s2),
                      int(stats.get("iter_count", -1)), str(stats.get("return_status", "?")),
                      bool(stats.get("success", False)), time.perf_counter() - t0, at_bound)


def _smooth(a, half: int):
    k = np.ones(2 * half + 1) / (2 * half + 1)
    padded = np.pad(a, ((half, half), (0, 0)), mode="edge")
    return np.column_stack([np.convolve(padded[:, j], k, mode="valid") for j in range(a.shape[1])])


def _to_scipy(m):
    import scipy.sparse as sp
    m = ca.DM(m)
    rows, cols = m.sparsity().get_triplet()
    return sp.csc_matrix((np.array(m.nonzeros()), (rows, cols)), shape=m.shape)


def _constrained_std(J, G, nq: int, s2: float) -> np.ndarray:
    """1-sigma of the first ``nq`` unknowns: ``s2`` times the top-left block of the inverse
    KKT matrix of the linearized least-squares problem with equality constraints."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    H = (J.T @ J).tocsc()
    n, m = H.shape[0], G.shape[0]
    KKT = sp.bmat([[H, G.T], [G, None]], format="csc")
    rhs = np.zeros((n + m, nq))
    rhs[np.arange(nq), np.arange(nq)] = 1.0
    try:
        sol = spla.splu(KKT).solve(rhs)
    except RuntimeError:  # singular: a parameter the log does not determine
        return np.full(nq, np.nan)
    var = np.diag(sol[:nq, :nq]) * s2
    return np.where(var >= 0, np.sqrt(np.abs(var)), np.nan)


def identified_config(cfg, ident: Identified):
    """The config with the identified values in ``[plant]`` (and the Coulomb forces in
    ``[twin]``); the twin's mismatch factors of the identified parameters are reset to 1,
    since the config now describes the plant the log came from."""
    plant = {n: float(v) for n, v in zip(ident.names, ident.values) if n in FIT_PARAMS}
    out = cfg.replace("plant", **plant)
    twin = {f"mismatch_{n}": 1.0 for n in plant}
    twin.update({n: float(v) for n, v in zip(ident.names, ident.values) if n in FRICTION_PARAMS})
    return out.replace("twin", **twin)


def write_config(cfg, ident: Identified, log: Log, path) -> Path:
    """Write the identified config as a complete TOML file, atomically, after checking that it
    loads back."""
    from lfjc.core.config import parse_config

    new = identified_config(cfg, ident)
    head = [f"# Identified by `lfjc identify` from {log.path} ({log.t.size} samples, T_s = {log.T_s:g} s,",
            f"# positions {','.join(log.position_columns)}), starting from {cfg.path}.",
            f"# IPOPT: {ident.status}; fit x_c {ident.fit_pct[0]:.3f} %, x_jc {ident.fit_pct[1]:.3f} %."]
    for n, v, s in zip(ident.names, ident.values, ident.std):
        head.append(f"# {n} = {v:.6g} +/- {s:.3g} (1 sigma, Gauss-Newton) {_UNITS.get(n, '')}")
    text = "\n".join(head) + "\n\n" + new.to_toml()
    parse_config(text, str(path))  # must load back; raises ConfigError otherwise
    return write_text_atomic(path, text)


@dataclass
class Replay:
    """The identified plant's prediction of a log (:func:`replay`)."""
    label: str
    path: str
    t: np.ndarray        # (n,) s
    measured: np.ndarray  # (n, 2) m
    predicted: np.ndarray  # (n, 2) m
    rms: np.ndarray      # (2,) m
    fit_pct: np.ndarray  # (2,) %, as Identified.fit_pct
    interval: int


def _node_velocity(pos, T_s: float, window: int):
    """Velocities from positions: the derivative of a local quadratic least-squares fit over
    ``window`` samples (Savitzky-Golay), which keeps quantization noise low without the lag of
    a moving average."""
    from scipy.signal import savgol_filter
    w = min(window, pos.shape[0] - (1 - pos.shape[0] % 2))
    if w < 3:
        return np.gradient(pos, T_s, axis=0)
    return savgol_filter(pos, w, 2, deriv=1, delta=T_s, axis=0, mode="interp")


def replay(cfg, ident: Identified, log: Log, label: str = "", interval: int = 50,
           window: int = 7) -> Replay:
    """The identified plant driven by the log's volts, restarted every ``interval`` samples
    from the measured positions and velocities estimated from them (:func:`_node_velocity`
    over ``window`` samples; the horizon is that of the fit's shooting intervals): positions
    predicted against measured.
    On a second log this is the validation of the identified parameters."""
    theta = _base_theta(identified_config(cfg, ident))
    friction = any(n in FRICTION_PARAMS for n in ident.names)
    step = twin_plant_step(log.T_s, cfg.sampling.rk4_substeps, cfg.twin.coulomb_velocity, friction)
    M, K, n = _intervals(log, interval, "prediction")
    pos = log.pos[:n]
    X0 = np.column_stack([pos, _node_velocity(pos, log.T_s, window)])[:-1:M].T                      # (4, K)
    FK = step.mapaccum("replay_interval", M).map(K)
    U = log.u[:n - 1].reshape(1, K * M)
    X = np.array(FK(ca.DM(X0), ca.DM(U), ca.repmat(ca.DM(theta), 1, K * M)))  # (4, K M)
    pred = np.vstack([pos[:1], X[:2].T])
    e = pred - pos
    rms = np.sqrt(np.mean(e**2, axis=0))
    dev = np.linalg.norm(pos - pos.mean(axis=0), axis=0)
    fit = 100.0 * (1.0 - np.linalg.norm(e, axis=0) / np.where(dev > 0, dev, np.nan))
    return Replay(label, log.path, log.t[:n], pos, pred, rms, fit, M)


def plot_fit(replays, path) -> None:
    """Measured and predicted positions and the residuals of each :class:`Replay` (the
    identification log, then a validation log), one column per log."""
    from lfjc.io.plots import styled
    styled(_draw_fit)(replays, path)


def _draw_fit(replays, path) -> None:
    from lfjc.io.plots import PAPER_WIDTH, figure_legend, length_scale, new_figure, save_figure

    n = len(replays)
    fig, axes = new_figure((7.5 * n, 8.4), (PAPER_WIDTH[1 if n == 1 else 2], 4.6), 3, n, sharex="col",
                           squeeze=False)
    for j, rp in enumerate(replays):
        a0, a1, a2 = axes[:, j]
        for k, (lab, col) in enumerate((("cart $x_c$", "tab:blue"), ("joint cart $x_{jc}$", "tab:orange"))):
            a = (a0, a1)[k]
            a.plot(rp.t, rp.measured[:, k] * 1e3, color="0.2", lw=1.4, label="measured")
            a.plot(rp.t, rp.predicted[:, k] * 1e3, color=col, ls="--", lw=1.0, label="identified model")
            a.set_ylabel(f"{lab} (mm)")
            a.set_title(f"{rp.label}: {lab}, fit {rp.fit_pct[k]:.2f} %")
        e = rp.predicted - rp.measured
        f, unit = length_scale(e)
        a2.plot(rp.t, e[:, 0] * f, color="tab:blue", lw=0.8, label="$x_c$")
        a2.plot(rp.t, e[:, 1] * f, color="tab:orange", ls="-.", lw=0.8, label="$x_{jc}$")
        a2.set_ylabel(f"model $-$ measured ({unit})")
        a2.set_xlabel("time $t$ (s)")
        for a in axes[:, j]:
            a.grid(True, alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    h2, l2 = axes[2, 0].get_legend_handles_labels()
    figure_legend(fig, handles + h2, labels + [f"model $-$ measured, {v}" for v in l2])
    fig.supxlabel(f"model restarted from the measured state every {replays[0].interval} samples", fontsize="small")
    save_figure(fig, path)
