"""Linear analysis of the sampled loop as it runs: plant, sensor path, controller, delay.

The loop is broken at the plant input (the motor voltage) and read as one SISO discrete-time
system at T_s, with negative feedback (closed loop ``1 / (1 + L)``)::

    v --> [delay z^-n] --> [plant with ZOH, fraction f of a sample late] --> x
      --> [sensor: ideal (y = x) or rig (encoder positions at unity gain, velocities from
           the configured filtered derivative)] --> y
      --> [controller linearized at rest] --> u ;   L(z) = -u / v

Every block is read off the Functions the simulator and the generated C run, by CasADi
Jacobians: the velocity filter is :func:`lfjc.model.sensor.vfilter_functions`, the controller
is ``law.step`` of :mod:`lfjc.derive` (LQR: its gain; GDI/AGDI: their step Function at
``y = 0, ref = 0, z = init(0, 0, p)``, internal states included). The plant is sampled exactly
with a zero-order hold (``plant_model="zoh"``, matrix exponential) or with the simulator's
RK4 map (``"rk4"``, Jacobians of :func:`lfjc.model.plant_step`).

A delay of ``D = n + f`` samples (``n`` integer, ``0 <= f < 1``) is modelled exactly for a
zero-order hold (split sample, the modified z-transform): during each sample the plant sees
the previous command for ``f T_s`` and the current one for the rest,
``x+ = Phi x + Gamma_0 c_k + Gamma_1 c_{k-1}``; no rational approximation (Thiran, Pade).

Controller states that the measurement does not reach or that do not reach the command (the
reference prefilter; the adaptive gains, whose rate ``|S|`` has zero derivative at rest) do not
change ``L`` and are left out of it; :attr:`LoopModel.dropped_states` names them.

Margins (:func:`margins`) are computed from the frequency response on a dense grid with
crossings refined by root finding; gain margins up and down are the edges of the interval of
stable loop gains around 1, checked by closed-loop eigenvalues.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from lfjc.derive import ControllerLaw, build_controller
from lfjc.model import STATE_NAMES, linearize, plant_step
from lfjc.model.sensor import saturate as clamp
from lfjc.model.sensor import velocity_filter

SENSORS = ("ideal", "rig")
PLANT_MODELS = ("zoh", "rk4")
MAX_DELAY = 50.0  # samples

# Targets of issue 12 for the loop as it runs on the rig with one sample of delay.
TARGET_DELAY_MARGIN = 1.0    # samples, further to the delay in the loop
TARGET_GAIN_MARGIN_DB = 6.0  # up and down
TARGET_MODULUS_MARGIN = 0.5  # min |1 + L|


def _control():
    import control  # imported here: python-control costs ~0.5 s to load
    return control


# ---------------------------------------------------------------- blocks

_LINEAR_CACHE: dict = {}


def _linear_plant(cfg):
    """``linearize(cfg)``, kept per parameter set (delay scans rebuild the plant many times)."""
    key = tuple(np.round(np.array([getattr(cfg.plant, f) for f in cfg.plant.__dataclass_fields__], float), 15))
    if key not in _LINEAR_CACHE:
        _LINEAR_CACHE.clear()
        _LINEAR_CACHE[key] = linearize(cfg)
    return _LINEAR_CACHE[key]


def plant_matrices(cfg, T_s: float | None = None, plant_model: str = "zoh"):
    """``(Phi, Gamma)`` of the plant over ``T_s`` (default the config's) with the input held."""
    if plant_model not in PLANT_MODELS:
        raise ValueError(f"plant_model must be one of {', '.join(PLANT_MODELS)}, got {plant_model!r}")
    T = cfg.sampling.T_s if T_s is None else float(T_s)
    if T == 0.0:
        return np.eye(4), np.zeros((4, 1))
    if plant_model == "zoh":
        from scipy.linalg import expm
        A, B = _linear_plant(cfg)
        M = np.zeros((5, 5))
        M[:4, :4], M[:4, 4:] = A, B
        E = expm(M * T)
        return E[:4, :4], E[:4, 4:]
    step = plant_step(cfg, T, cfg.sampling.rk4_substeps)
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    xn = step(x, u)
    jac = ca.Function("plant_rk4_jac", [], [ca.densify(ca.jacobian(xn, x)), ca.densify(ca.jacobian(xn, u))])
    Phi, Gamma = jac.call([])
    return np.array(Phi), np.array(Gamma).reshape(4, 1)


def plant_statespace(cfg, plant_model: str = "zoh"):
    """``(P_c, P_d)``: the plant as continuous and sampled (ZOH at T_s, dt = T_s)
    python-control StateSpace objects, input volts, output the state ``[x_c, x_jc, v_c, v_jc]``."""
    ct = _control()
    A, B = linearize(cfg)
    names = dict(inputs=["V_m"], outputs=list(STATE_NAMES), states=list(STATE_NAMES))
    P_c = ct.ss(A, B, np.eye(4), np.zeros((4, 1)), name="plant", **names)
    Phi, Gamma = plant_matrices(cfg, plant_model=plant_model)
    P_d = ct.ss(Phi, Gamma, np.eye(4), np.zeros((4, 1)), cfg.sampling.T_s, name="plant_d", **names)
    return P_c, P_d


def delayed_plant_matrices(cfg, delay: float, plant_model: str = "zoh"):
    """The plant with ``delay`` samples of input delay as ``(A, B, C, D, names)``, state
    ``[x, c_{k-1}, ..., c_{k-m}]`` (``m = ceil(delay)``), input the command ``c_k``."""
    if not (math.isfinite(delay) and 0 <= delay <= MAX_DELAY):
        raise ValueError(f"delay must be in [0, {MAX_DELAY:g}] samples, got {delay!r}")
    T = cfg.sampling.T_s
    n = int(math.floor(delay + 1e-12))
    f = delay - n
    if f < 1e-12:
        f = 0.0
    m = n + (1 if f > 0 else 0)
    if f == 0:
        Phi, G0 = plant_matrices(cfg, T, plant_model)
        G1 = np.zeros((4, 1))
    else:
        # first f T with the older command, then (1 - f) T with the newer one
        Phi_a, Ga = plant_matrices(cfg, f * T, plant_model)
        Phi_b, Gb = plant_matrices(cfg, (1 - f) * T, plant_model)
        Phi, G1, G0 = Phi_b @ Phi_a, Phi_b @ Ga, Gb
    N = 4 + m
    A = np.zeros((N, N))
    B = np.zeros((N, 1))
    A[:4, :4] = Phi
    if m == 0:
        B[:4] = G0
    else:
        # buffer b_j = c_{k-j}, j = 1..m; the plant sees c_{k-n} (newer) and c_{k-n-1} (older)
        def col(j):  # column of c_{k-j}: the input for j = 0, buffer entry j otherwise
            return None if j == 0 else 4 + j - 1
        for j, G in ((n, G0), (n + 1, G1)):
            if j > m or not np.any(G):
                continue
            c = col(j)
            if c is None:
                B[:4] += G
            else:
                A[:4, c:c + 1] += G
        B[4, 0] = 1.0
        for j in range(1, m):
            A[4 + j, 4 + j - 1] = 1.0
    C = np.zeros((4, N))
    C[:, :4] = np.eye(4)
    names = list(STATE_NAMES) + [f"c_k-{j}" for j in range(1, m + 1)]
    return A, B, C, np.zeros((4, 1)), names


def sensor_matrices(cfg, sensor: str):
    """The sensor path ``x -> y`` as ``(A, B, C, D, names)`` from the velocity filter's CasADi
    Function (rig) or the identity (ideal). Encoder quantization is a unity gain."""
    if sensor not in SENSORS:
        raise ValueError(f"unknown sensor path {sensor!r}; expected one of {', '.join(SENSORS)}")
    if sensor == "ideal":
        return np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((4, 0)), np.eye(4), []
    vf = cfg.velocity_filter
    _, vf_step = velocity_filter(vf, cfg.sampling.T_s)
    x = ca.SX.sym("x", 4)
    zf = ca.SX.sym("zf", vf_step.size1_in(1))
    pos = x[:2]
    vel, zf_next = vf_step(pos, zf)
    y = ca.vertcat(pos, vel)
    J = ca.Function("sensor_jac", [x, zf], [ca.densify(ca.jacobian(zf_next, zf)), ca.densify(ca.jacobian(zf_next, x)),
                                            ca.densify(ca.jacobian(y, zf)), ca.densify(ca.jacobian(y, x))])
    A, B, C, D = (np.array(M) for M in J(np.zeros(4), np.zeros(zf.numel())))
    return A, B, C, D, [f"vfilter_{i}" for i in range(zf.numel())]


def _reach(G: np.ndarray, start) -> set:
    """States reachable from ``start`` along ``G[i, j] != 0`` (j enters the update of i)."""
    seen, frontier = set(start), list(start)
    while frontier:
        j = frontier.pop()
        for i in np.flatnonzero(G[:, j]):
            if int(i) not in seen:
                seen.add(int(i))
                frontier.append(int(i))
    return seen


@dataclass
class ControllerModel:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    kept: list          # indices into z of the kept states
    dropped: list       # indices into z of the states that do not change L
    z0: np.ndarray      # operating point of the controller state


def controller_linearization(law: ControllerLaw, p=None) -> ControllerModel:
    """``law.step`` linearized at rest (``y = 0``, ``ref = 0``, ``z = init(0, 0, p)``) by CasADi
    Jacobians: ``z+ = A z + B y``, ``u = C z + D y``, reduced to the states on a path from
    ``y`` to ``u`` (exact for the transfer function ``y -> u``)."""
    p = law.p if p is None else np.asarray(p, float)
    y = ca.SX.sym("y", 4)
    z = ca.SX.sym("z", law.nz)
    u, zn, _ = law.step(y, ca.DM.zeros(5), z, ca.DM(p))
    z0 = np.array(law.init(np.zeros(4), np.zeros(5), p)).ravel()
    J = ca.Function("ctrl_jac", [y, z], [ca.densify(ca.jacobian(zn, z)), ca.densify(ca.jacobian(zn, y)),
                                         ca.densify(ca.jacobian(u, z)), ca.densify(ca.jacobian(u, y))])
    A, B, C, D = (np.array(M) for M in J(np.zeros(4), z0))
    nz = law.nz
    reached = _reach(A != 0, [i for i in range(nz) if np.any(B[i] != 0)])
    observed = _reach((A != 0).T, [i for i in range(nz) if C[0, i] != 0])
    kept = sorted(reached & observed)
    dropped = [i for i in range(nz) if i not in kept]
    k = np.array(kept, int)
    return ControllerModel(A[np.ix_(k, k)], B[k], C[:, k], D, kept, dropped, z0)


# ---------------------------------------------------------------- the loop

@dataclass
class LoopModel:
    """The broken loop and its blocks; ``L`` and ``plant_c``/``plant_d`` are StateSpace."""
    L: object
    plant_c: object
    plant_d: object
    controller: str
    sensor: str
    delay: float
    T_s: float
    state_names: list
    dropped_states: list
    gain: float = 1.0

    def closed_loop_matrix(self, gain: float = 1.0) -> np.ndarray:
        """State matrix of the loop closed with ``gain * L`` (negative feedback)."""
        A, B, C, D = (np.asarray(M, float) for M in (self.L.A, self.L.B, self.L.C, self.L.D))
        d = 1.0 + gain * D[0, 0]
        return A - gain * B @ C / d

    def closed_loop_poles(self, gain: float = 1.0) -> np.ndarray:
        return np.linalg.eigvals(self.closed_loop_matrix(gain))

    def spectral_radius(self, gain: float = 1.0) -> float:
        return float(np.max(np.abs(self.closed_loop_poles(gain))))

    def response(self, w: np.ndarray) -> np.ndarray:
        """``L(exp(j w T_s))`` for angular frequencies ``w`` (rad/s)."""
        A, B, C, D = (np.asarray(M, float) for M in (self.L.A, self.L.B, self.L.C, self.L.D))
        if A.shape[0] == 0:
            return np.full(np.shape(w), D[0, 0], complex)
        return frequency_response(A, B, C, w, self.T_s)[:, 0, 0] + D[0, 0]


def frequency_response(A, B, C, w, T_s: float) -> np.ndarray:
    """``C (zI - A)^-1 B`` at ``z = exp(j w T_s)`` for angular frequencies ``w`` (rad/s):
    ``len(w) x ny x nu``, complex."""
    z = np.exp(1j * np.asarray(w, float) * T_s)
    n = A.shape[0]
    M = z[:, None, None] * np.eye(n)[None] - A[None]
    X = np.linalg.solve(M, np.broadcast_to(B, (z.size,) + B.shape).astype(complex))
    return C @ X


def plant_sensor_series(plant, sens, extra: int = 0):
    """``(A, B, Cy)`` of ``v -> plant(+delay) -> sensor -> y`` (y the controller's 4 inputs),
    with ``extra`` more states (zero rows and columns) after the plant's and the sensor's."""
    Ap, Bp, Cp = plant[:3]
    As, Bs, Cs, Ds = sens[:4]
    npl, nse = Ap.shape[0], As.shape[0]
    N = npl + nse + extra
    A = np.zeros((N, N))
    B = np.zeros((N, 1))
    A[:npl, :npl] = Ap
    B[:npl] = Bp
    i1, i2 = npl, npl + nse
    A[i1:i2, i1:i2] = As          # sensor driven by the plant output Cp xp
    A[i1:i2, :npl] = Bs @ Cp
    Cy = np.zeros((4, N))         # y = Cs xs + Ds Cp xp
    Cy[:, i1:i2] = Cs
    Cy[:, :npl] = Ds @ Cp
    return A, B, Cy


def series_loop(plant, sens, cm: ControllerModel, gain: float = 1.0):
    """``(A, B, C)`` of ``v -> plant(+delay) -> sensor -> controller -> -gain u`` (no feedthrough:
    the sampled plant is strictly proper)."""
    A, B, Cy = plant_sensor_series(plant, sens, cm.A.shape[0])
    i2 = plant[0].shape[0] + sens[0].shape[0]
    A[i2:, i2:] += cm.A
    A[i2:] += cm.B @ Cy
    Cu = cm.D @ Cy
    Cu[:, i2:] += cm.C
    return A, B, -gain * Cu


def build_loop(cfg, law: ControllerLaw | str, sensor: str = "ideal", delay: float = 0.0, p=None,
               plant_model: str = "zoh", gain: float = 1.0) -> LoopModel:
    """The loop broken at the plant input as one discrete-time StateSpace ``L(z)``
    (negative-feedback convention: closed loop ``1 / (1 + L)``), times ``gain``."""
    ct = _control()
    if isinstance(law, str):
        law = build_controller(law, cfg)
    T_s = cfg.sampling.T_s
    plant = delayed_plant_matrices(cfg, delay, plant_model)
    sens = sensor_matrices(cfg, sensor)
    cm = controller_linearization(law, p)
    A, B, C = series_loop(plant, sens, cm, gain)
    names = plant[4] + sens[4] + [f"{law.name}_z{i}" for i in cm.kept]
    L = ct.ss(A, B, C, np.zeros((1, 1)), T_s, name="L", inputs=["v"], outputs=["L"], states=names)
    P_c, P_d = plant_statespace(cfg, plant_model)
    return LoopModel(L, P_c, P_d, law.name, sensor, float(delay), T_s, names,
                     [f"{law.name}_z{i}" for i in cm.dropped], float(gain))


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


def format_report(m: dict) -> str:
    """The margins as lines of text (what ``lfjc margins`` prints)."""
    def f(v, spec=".4g", unit=""):
        return "n/a" if v is None else f"{v:{spec}}{unit}"
    lines = [f"{m['controller']}, sensor {m['sensor']}, delay {m['delay_samples']:g} samples "
             f"(T_s = {m['T_s'] * 1e3:g} ms), loop broken at the plant input, {len(m['loop_states'])} states"]
    lines.append(f"closed loop: {'stable' if m['stable'] else 'UNSTABLE'}, spectral radius "
                 f"{m['spectral_radius']:.6f}")
    if m["stable"]:
        up = "inf" if m["gain_margin_up_db"] is None else f"{m['gain_margin_up_db']:.3f} dB"
        dn = "inf" if m["gain_margin_down_db"] is None else f"{m['gain_margin_down_db']:.3f} dB"
        lines.append(f"gain margin up: {up}" + (f" (phase crossover {m['phase_crossover_up_hz']:.4g} Hz)"
                                                 if m["phase_crossover_up_hz"] is not None else ""))
        lines.append(f"gain margin down: {dn}" + (f" (phase crossover {m['phase_crossover_down_hz']:.4g} Hz)"
                                                   if m["phase_crossover_down_hz"] is not None else ""))
        lines.append(f"phase margin: {f(m['phase_margin_deg'], '.3f', ' deg')} at gain crossover "
                     f"{f(m['gain_crossover_hz'], '.4g', ' Hz')}")
        ex = m.get("delay_margin_exact_samples")
        lines.append(f"delay margin: {f(m['delay_margin_samples'], '.4f', ' samples')} = "
                     f"{f(m['delay_margin_ms'], '.4f', ' ms')} (phase margin / crossover)"
                     + (f"; split-sample model: {ex:.4f} samples" if ex is not None else ""))
    else:
        lines.append(f"margins: not defined for an unstable loop (phase at the gain crossover: "
                     f"{f(m['phase_margin_deg'], '.3f', ' deg')} from -180)")
    lines.append(f"modulus margin min|1+L|: {m['modulus_margin']:.4f} at {m['modulus_margin_hz']:.4g} Hz "
                 f"(peak sensitivity {1 / m['modulus_margin']:.3g})")
    lines.append("gain crossovers: " + (", ".join(f"{x:.4g} Hz (PM {p:.2f} deg)" for x, p in
                                                 zip(m["gain_crossovers_hz"], m["phase_margins_deg"])) or "none"))
    poles = m["closed_loop_poles"]
    lines.append("closed-loop poles (largest |z| first): " + ", ".join(
        f"{re:.6f}{im:+.6f}j" if im else f"{re:.6f}" for re, im in poles))
    if m.get("warning"):
        lines.append(f"warning: {m['warning']}")
    if m["dropped_controller_states"]:
        lines.append("controller states outside the loop (do not change L): "
                     + ", ".join(m["dropped_controller_states"]))
    t = m["targets"]
    mark = lambda ok: "met" if ok else "NOT met"  # noqa: E731
    lines.append(f"targets: delay margin >= 1 sample {mark(t['delay_margin_ge_1_sample'])}; "
                 f"GM up >= 6 dB {mark(t['gain_margin_up_ge_6_db'])}; "
                 f"GM down >= 6 dB {mark(t['gain_margin_down_ge_6_db'])}; "
                 f"modulus margin >= 0.5 {mark(t['modulus_margin_ge_0_5'])}")
    return "\n".join(lines)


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


# ---------------------------------------------------------------- the same loop, simulated

def closed_loop_sample(cfg, law: ControllerLaw, sensor: str = "ideal", delay: float = 0.0,
                       gain: float = 1.0, saturate: bool = True) -> ca.Function:
    """One sample of the closed loop with ``delay`` samples of computation delay, built from the
    simulator's Functions (``plant_step`` RK4, the velocity filter, ``law.step``), nonlinear:
    the controller's own nonlinearities and the voltage limit (``saturate``) are kept, the
    encoder is ideal (quantization is the unity gain of the linear analysis).

    ``cl_sample: (s, ref[5], p) -> s_next`` with ``s = [x(4), zf(4 rig / 0), z(nz), c_{k-1..k-m}]``;
    the command is ``gain`` times the controller's. :func:`closed_loop_state0` is a rest state.
    """
    if sensor not in SENSORS:
        raise ValueError(f"unknown sensor path {sensor!r}; expected one of {', '.join(SENSORS)}")
    T, sub = cfg.sampling.T_s, cfg.sampling.rk4_substeps
    n = int(math.floor(delay + 1e-12))
    f = delay - n
    f = 0.0 if f < 1e-12 else f
    m = n + (1 if f > 0 else 0)
    nf = 4 if sensor == "rig" else 0
    s = ca.SX.sym("s", 4 + nf + law.nz + m)
    ref = ca.SX.sym("ref", 5)
    p = ca.SX.sym("p", law.n_p)
    x, zf, z, buf = s[:4], s[4:4 + nf], s[4 + nf:4 + nf + law.nz], s[4 + nf + law.nz:]
    if sensor == "rig":
        vf = cfg.velocity_filter
        _, vf_step = velocity_filter(vf, T)
        vel, zf_next = vf_step(x[:2], zf)
        y = ca.vertcat(x[:2], vel)
    else:
        y, zf_next = x, zf
    c, z_next, _ = law.step(y, ref, z, p)
    c = gain * c
    if saturate:
        lim = cfg.limits.voltage_limit
        c = clamp(c, lim)
    hist = [c] + [buf[j] for j in range(m)]  # hist[j] = c_{k-j}
    if f == 0:
        x_next = plant_step(cfg, T, sub)(x, hist[n])
    else:
        x_mid = plant_step(cfg, f * T, sub)(x, hist[n + 1])
        x_next = plant_step(cfg, (1 - f) * T, sub)(x_mid, hist[n])
    buf_next = ca.vertcat(*hist[:m]) if m else ca.SX(0, 1)
    return ca.Function("cl_sample", [s, ref, p], [ca.vertcat(x_next, zf_next, z_next, buf_next)],
                       ["s", "ref", "p"], ["s_next"])


def closed_loop_state0(cfg, law: ControllerLaw, sensor: str, delay: float, x0=None, p=None) -> np.ndarray:
    """Rest state of :func:`closed_loop_sample` with the plant at ``x0`` (filter at rest there)."""
    x0 = np.zeros(4) if x0 is None else np.asarray(x0, float)
    p = law.p if p is None else np.asarray(p, float)
    n = int(math.floor(delay + 1e-12))
    m = n + (1 if delay - n > 1e-12 else 0)
    parts = [x0]
    if sensor == "rig":
        vf = cfg.velocity_filter
        vf_init, _ = velocity_filter(vf, cfg.sampling.T_s)
        parts.append(np.array(vf_init(x0[:2])).ravel())
    y0 = np.concatenate([x0[:2], [0.0, 0.0]]) if sensor == "rig" else x0
    parts.append(np.array(law.init(y0, np.zeros(5), p)).ravel())
    parts.append(np.zeros(m))
    return np.concatenate(parts)


def closed_loop_jacobian(cfg, law: ControllerLaw, sensor: str, delay: float, gain: float = 1.0, p=None):
    """``ds_next/ds`` of :func:`closed_loop_sample` at rest (CasADi Jacobian), and the indices
    of the states on a cycle with the plant (:func:`lfjc.sim.diffsim.feedback_states`)."""
    from lfjc.sim.diffsim import feedback_states
    fn = closed_loop_sample(cfg, law, sensor, delay, gain)
    p = law.p if p is None else np.asarray(p, float)
    s = ca.SX.sym("s", fn.size1_in(0))
    J = ca.Function("cl_jac", [s], [ca.densify(ca.jacobian(fn(s, ca.DM.zeros(5), ca.DM(p)), s))])
    A = np.array(J(closed_loop_state0(cfg, law, sensor, delay, p=p)))
    return A, feedback_states(A)


def simulate_closed_loop(cfg, law: ControllerLaw, sensor: str, delay: float, n: int, x0,
                         gain: float = 1.0, p=None) -> np.ndarray:
    """``n`` samples of :func:`closed_loop_sample` from rest at ``x0`` with a zero reference
    (CasADi's virtual machine, no compilation); returns the plant states, shape (n + 1, 4)."""
    fn = closed_loop_sample(cfg, law, sensor, delay, gain)
    p = law.p if p is None else np.asarray(p, float)
    acc = fn.mapaccum("cl_acc", n, [0], [0])
    s0 = closed_loop_state0(cfg, law, sensor, delay, x0, p)
    S = np.array(acc(s0, ca.DM.zeros(5, n), ca.DM(p)))
    return np.vstack([s0[:4], S[:4].T])


# ---------------------------------------------------------------- figure

def plot_margins(loop: LoopModel, m: dict, path) -> None:
    """Bode (magnitude, phase) and Nyquist plots of ``L`` in one figure, written atomically."""
    from lfjc.io.plots import styled
    styled(_draw_margins)(loop, m, path)


def _draw_margins(loop: LoopModel, m: dict, path) -> None:
    from lfjc.io.plots import PAPER_WIDTH, figure_legend, new_figure, save_figure
    T = loop.T_s
    w = _grid(T)
    Lw = loop.response(w)
    f = w / (2 * math.pi)
    fig = new_figure((12, 7.0), (PAPER_WIDTH[2], 4.2), None)
    gs = fig.add_gridspec(2, 2, width_ratios=[1.25, 1])
    am, ap, an = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[1, 0]), fig.add_subplot(gs[:, 1])
    am.semilogx(f, 20 * np.log10(np.abs(Lw)), color="tab:blue")
    am.axhline(0, color="k", lw=0.8)
    am.set_ylabel("|L| (dB)")
    ph = np.degrees(np.unwrap(np.angle(Lw)))
    ph -= 360.0 * round((ph[np.argmin(np.abs(np.abs(Lw) - 1))] - (-180.0 + (m["phase_margin_deg"] or 0))) / 360.0) \
        if m["phase_margin_deg"] is not None else 0.0
    ap.semilogx(f, ph, color="tab:blue")
    for k in range(-5, 3):
        ap.axhline(-180 + 360 * k, color="k", lw=0.6, ls=":")
    ap.set_ylim(ph.min() - 20, ph.max() + 20)
    ap.set_ylabel("phase of L (deg)")
    ap.set_xlabel("frequency (Hz)")
    for x in m["gain_crossovers_hz"]:
        am.axvline(x, color="tab:red", lw=0.8, ls="--")
        ap.axvline(x, color="tab:red", lw=0.8, ls="--")
    for a in (am, ap):
        a.grid(True, which="both", alpha=0.3)
        a.set_xlim(f[0], f[-1])

    an.plot(Lw.real, Lw.imag, color="tab:blue", label="L, 0 to Nyquist")
    an.plot(Lw.real, -Lw.imag, color="tab:blue", ls="--", lw=0.8, label="mirror")
    an.plot([-1], [0], "r+", ms=12)
    th = np.linspace(0, 2 * np.pi, 200)
    an.plot(np.cos(th), np.sin(th), color="k", lw=0.6, ls=":", label="unit circle")
    mm = m["modulus_margin"]
    an.plot(-1 + mm * np.cos(th), mm * np.sin(th), color="tab:red", lw=0.8, label=f"|1+L| = {mm:.3g}")
    an.plot(-1 + 0.5 * np.cos(th), 0.5 * np.sin(th), color="tab:green", lw=0.8, ls="--",
            label="target 0.5")
    an.set_xlim(-3, 1.5)
    an.set_ylim(-2.5, 2.5)
    an.set_aspect("equal")
    an.grid(True, alpha=0.3)
    an.set_xlabel("Re L")
    an.set_ylabel("Im L")
    figure_legend(fig, *an.get_legend_handles_labels(), where="lower")
    fmt = lambda v, s="": "n/a" if v is None else f"{v:.3g}{s}"  # noqa: E731
    gm = lambda v: "inf" if v is None else f"{v:.3g} dB"  # noqa: E731  (stable loop: None = unbounded)
    if m["stable"]:
        title = (f"GM +{gm(m['gain_margin_up_db'])} / -{gm(m['gain_margin_down_db'])}, "
                 f"PM {fmt(m['phase_margin_deg'], ' deg')}, DM {fmt(m['delay_margin_samples'])} samples, "
                 f"min|1+L| {m['modulus_margin']:.3g}")
    else:
        title = f"closed loop UNSTABLE (spectral radius {m['spectral_radius']:.4f})"
    am.set_title(f"{loop.controller.upper()}, sensor {loop.sensor}, delay {loop.delay:g} samples:\n{title}")
    an.set_title("Nyquist (zoom at -1)")
    save_figure(fig, path)
