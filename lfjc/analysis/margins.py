"""Margins of the sampled loop (:func:`margins`): from the frequency response on a dense grid with
crossings refined by root finding; gain margins up and down are the edges of the interval of
stable loop gains around 1, checked by closed-loop eigenvalues. The loop is
:mod:`lfjc.analysis.loop`'s."""

from __future__ import annotations

import math

import numpy as np

from lfjc.derive import build_controller
from lfjc.analysis.loop import (_control, delayed_plant_matrices, sensor_matrices, controller_linearization, LoopModel,
                                 series_loop, build_loop, MAX_DELAY)

# Targets of issue 12 for the loop as it runs on the rig with one sample of delay.
TARGET_DELAY_MARGIN = 1.0    # samples, further to the delay in the loop
TARGET_GAIN_MARGIN_DB = 6.0  # up and down
TARGET_MODULUS_MARGIN = 0.5  # min |1 + L|



# ---------------------------------------------------------------- margins

N_GRID = 6000


def _grid(T_s: float) -> np.ndarray:
    w_ny = math.pi / T_s
    return np.unique(np.concatenate([np.logspace(-2, math.log10(w_ny), N_GRID),
                                     np.linspace(w_ny * 0.5, w_ny, N_GRID // 4)]))


def _refine(f, a: float, b: float) -> float:
    from scipy.optimize import brentq
    fa, fb = f(a), f(b)
    if fa == 0:
        return a
    if fb == 0 or fa * fb > 0:
        return b
    return brentq(f, a, b, xtol=1e-12, rtol=1e-12, maxiter=200)


def _wrap_deg(a: float) -> float:
    """Angle in degrees wrapped to (-180, 180]."""
    a = (a + 180.0) % 360.0 - 180.0
    return 180.0 if a == -180.0 else a


def margins(loop: LoopModel) -> dict:
    """Gain margins up and down (dB), phase margins at every gain crossover, delay margin
    (samples, ms), modulus margin ``min |1 + L|``, crossover frequencies and the closed-loop
    poles of ``loop``. Frequencies in Hz, up to the Nyquist frequency."""
    T = loop.T_s
    w = _grid(T)
    Lw = loop.response(w)
    resp = lambda x: complex(loop.response(np.array([x]))[0])  # noqa: E731
    rho = loop.spectral_radius()
    stable = rho < 1.0

    # gain crossovers |L| = 1
    mag = np.abs(Lw)
    lm = np.log(mag)
    wgc = []
    for i in np.flatnonzero(np.sign(lm[:-1]) * np.sign(lm[1:]) < 0):
        wgc.append(_refine(lambda x: math.log(abs(resp(x))), w[i], w[i + 1]))
    pms = [_wrap_deg(math.degrees(np.angle(resp(x))) + 180.0) for x in wgc]
    # delay that moves each crossover's phase onto -180 degrees (positive delay only)
    dms = [((pm % 360.0) / 360.0) * 2 * math.pi / (x * T) for pm, x in zip(pms, wgc)]

    # phase crossovers: L real and negative; the Nyquist frequency is one when L(-1) < 0
    im = Lw.imag
    wpc = []
    for i in np.flatnonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0):
        x = _refine(lambda v: resp(v).imag, w[i], w[i + 1])
        if resp(x).real < 0:
            wpc.append(x)
    L_ny = resp(math.pi / T)
    if L_ny.real < 0 and not any(abs(x - math.pi / T) < 1e-6 * math.pi / T for x in wpc):
        wpc.append(math.pi / T)
    crit = sorted((-1.0 / resp(x).real, x) for x in wpc)

    # the interval of stable gains around 1: edges among the critical gains, checked by eigenvalues
    gm_up = gm_dn = None
    w_up = w_dn = None
    if stable:
        ups = [(k, x) for k, x in crit if k > 1.0]
        dns = [(k, x) for k, x in crit if k < 1.0]
        for k, x in ups:
            if loop.spectral_radius(k * (1 + 1e-6)) >= 1.0:
                gm_up, w_up = k, x
                break
        for k, x in reversed(dns):
            if loop.spectral_radius(k * (1 - 1e-6)) >= 1.0:
                gm_dn, w_dn = k, x
                break

    warn = []
    if stable:  # an edge the grid missed would show as instability beyond the reported margin
        for k in ((10.0, 100.0, 1e3) if gm_up is None else ()):
            if loop.spectral_radius(k) >= 1.0:
                warn.append(f"unstable at {k:g}x the loop gain, but no phase crossover found below it")
                break
        for k in ((0.1, 1e-2, 1e-3) if gm_dn is None else ()):
            if loop.spectral_radius(k) >= 1.0:
                warn.append(f"unstable at {k:g}x the loop gain, but no phase crossover found above it")
                break

    # modulus margin
    s = np.abs(1.0 + Lw)
    i = int(np.argmin(s))
    from scipy.optimize import minimize_scalar
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    res = minimize_scalar(lambda x: abs(1.0 + resp(x)), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-10 * hi})
    ms, wms = (float(res.fun), float(res.x)) if res.fun < s[i] else (float(s[i]), float(w[i]))

    poles = loop.closed_loop_poles()
    hz = lambda x: None if x is None else x / (2 * math.pi)  # noqa: E731
    db = lambda k: None if k is None else 20 * math.log10(k)  # noqa: E731
    j = int(np.argmin(dms)) if dms and stable else None
    out = {
        "controller": loop.controller, "sensor": loop.sensor, "delay_samples": loop.delay,
        "T_s": T, "stable": bool(stable), "spectral_radius": rho,
        "gain_margin_up_db": db(gm_up), "gain_margin_down_db": None if gm_dn is None else -db(gm_dn),
        "gain_margin_up": gm_up, "gain_margin_down": gm_dn,
        "phase_crossover_up_hz": hz(w_up), "phase_crossover_down_hz": hz(w_dn),
        "phase_margin_deg": pms[j] if j is not None else (min(pms) if pms else None),
        "gain_crossover_hz": hz(wgc[j]) if j is not None else None,
        "delay_margin_samples": dms[j] if j is not None else None,
        "delay_margin_ms": dms[j] * T * 1e3 if j is not None else None,
        "modulus_margin": ms, "modulus_margin_hz": hz(wms),
        "gain_crossovers_hz": [hz(x) for x in wgc], "phase_margins_deg": pms,
        "delay_margins_samples": dms,
        "phase_crossovers_hz": [hz(x) for _, x in crit], "critical_gains": [k for k, _ in crit],
        "closed_loop_poles": [[float(p.real), float(p.imag)] for p in sorted(poles, key=lambda p: -abs(p))],
        "loop_states": loop.state_names, "dropped_controller_states": loop.dropped_states,
    }
    if warn:
        out["warning"] = "; ".join(warn)
    if not stable:
        out["note"] = "the closed loop is unstable: margins of an unstable loop are not reported"
        for k in ("gain_margin_up_db", "gain_margin_down_db", "gain_margin_up", "gain_margin_down",
                  "delay_margin_samples", "delay_margin_ms"):
            out[k] = None
    return out


def critical_delay(cfg, law, sensor: str, delay: float = 0.0, p=None, plant_model: str = "zoh",
                   step: float = 0.25, limit: float = 10.0, tol: float = 1e-4) -> float | None:
    """The least extra delay (samples, fractional) beyond ``delay`` at which the closed loop of
    the exact split-sample model loses stability: a scan in ``step`` then bisection. ``None``
    when the loop is unstable at ``delay`` or stays stable up to ``delay + limit``."""
    if isinstance(law, str):
        law = build_controller(law, cfg)
    sens = sensor_matrices(cfg, sensor)
    cm = controller_linearization(law, p)

    def rho(d):
        A, B, C = series_loop(delayed_plant_matrices(cfg, delay + d, plant_model), sens, cm)
        return float(np.max(np.abs(np.linalg.eigvals(A - B @ C))))

    if rho(0.0) >= 1.0:
        return None
    a = 0.0
    for b in np.arange(step, limit + step / 2, step):
        if rho(b) >= 1.0:
            while b - a > tol:
                m = 0.5 * (a + b)
                a, b = (m, b) if rho(m) < 1.0 else (a, m)
            return 0.5 * (a + b)
        a = b
    return None


def analyze(cfg, controller: str, sensor: str = "ideal", delay: float = 0.0, p=None,
            plant_model: str = "zoh", exact_delay: bool = True) -> dict:
    """:func:`margins` of the named controller's loop, with the issue's targets checked and
    (``exact_delay``) the delay margin of the split-sample model, :func:`critical_delay`."""
    law = build_controller(controller, cfg)
    loop = build_loop(cfg, law, sensor, delay, p, plant_model)
    m = margins(loop)
    m["targets"] = target_check(m)
    m["plant_model"] = plant_model
    if exact_delay:
        dm = m["delay_margin_samples"]
        limit = max(10.0, 1.5 * dm + 1.0) if dm is not None else 10.0
        m["delay_margin_exact_samples"] = critical_delay(cfg, law, sensor, delay, p, plant_model,
                                                         limit=min(limit, MAX_DELAY)) \
            if m["stable"] else None
    return m



def target_check(m: dict) -> dict:
    """Each target of issue 12 met (True/False), for a margins dict."""
    def ge(v, t):
        return v is not None and v >= t
    up, dn = m["gain_margin_up_db"], m["gain_margin_down_db"]
    return {
        "delay_margin_ge_1_sample": ge(m["delay_margin_samples"], TARGET_DELAY_MARGIN),
        "gain_margin_up_ge_6_db": m["stable"] and (up is None or up >= TARGET_GAIN_MARGIN_DB),
        "gain_margin_down_ge_6_db": m["stable"] and (dn is None or dn >= TARGET_GAIN_MARGIN_DB),
        "modulus_margin_ge_0_5": m["stable"] and m["modulus_margin"] >= TARGET_MODULUS_MARGIN,
    }


def control_margins(loop: LoopModel) -> dict:
    """python-control's ``stability_margins`` of ``L`` (all crossings), for cross-checks."""
    ct = _control()
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, sm, wpc, wgc, wms = ct.stability_margins(loop.L, returnall=True)
    return {"gm": np.atleast_1d(gm), "pm": np.atleast_1d(pm), "sm": np.atleast_1d(sm),
            "wpc": np.atleast_1d(wpc), "wgc": np.atleast_1d(wgc), "wms": np.atleast_1d(wms)}


