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

Its margins: :mod:`lfjc.analysis.margins`.
"""


from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from lfjc.derive import ControllerLaw, build_controller
from lfjc.model import STATE_NAMES, linearize, plant_step
from lfjc.model.sensor import velocity_filter

def _control():
    import control  # imported here: python-control costs ~0.5 s to load
    return control


SENSORS = ("ideal", "rig")
PLANT_MODELS = ("zoh", "rk4")
MAX_DELAY = 50.0  # samples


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


