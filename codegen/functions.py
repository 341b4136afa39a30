"""The CasADi Functions that are emitted as C, named by the C symbols they become.

Each is built from the one definition the simulator runs (``lfjc.model``, ``lfjc.derive``),
only renamed so the symbols of all files can be linked into one program:

    lfjc_<name>_casadi_init   (y0[4], ref0[5])        -> (z0[nz], ok)    gains as constants
    lfjc_<name>_casadi_step   (y[4], ref[5], z)       -> (u, z_next, diag, ok)
    lfjc_<name>_p_casadi_init (y0, ref0, p[np])       -> (z0, ok)        gains as an input
    lfjc_<name>_p_casadi_step (y, ref, z, p)          -> (u, z_next, diag, ok)
    lfjc_plant_casadi_step    (x[4], u)               -> x_next[4]
    lfjc_plant_casadi_step_p  (x[4], u, theta[13])    -> x_next[4]
    lfjc_plant_casadi_step_f  (x[4], u, theta[15], f[2], h, v_s) -> x_next[4]
                              h seconds of held u with forces f on the carts and smooth
                              Coulomb friction theta[13:15] (the scenarios' virtual cart)
    lfjc_vfilter_casadi_init  (pos[2])                -> z[4]
    lfjc_vfilter_casadi_step  (pos[2], z[4])          -> (vel[2], z_next[4])
    lfjc_reference_casadi_square (t, frequency, amplitude, offset) -> ref[5]
    lfjc_reference_casadi_sine   (t, frequency, amplitude, offset) -> ref[5]
    lfjc_sensor_casadi_counts (pos[2])                -> counts[2]   encoder counts (as reals)
    lfjc_sensor_casadi_dac    (u)                     -> v           saturated, nearest DAC code
    lfjc_sensor_casadi_dac_saturate (u)               -> v           saturated only (ideal path)
    lfjc_scenario_casadi_delay_line (c, held[2], delay) -> (held_next[2], u[2], h[2])
                              the computation delay of the scenarios' virtual cart
    lfjc_scenario_casadi_<shape> (t, amplitude, time, duration) -> d   step, ramp, pulse

``u`` is saturated at the voltage limit exactly as ``lfjc.sim.simulate`` does after the controller,
so the C command is the simulated one.

The controller Functions carry the finite guard of :mod:`lfjc.derive.guard`: ``ok`` is 1
exactly when every input (measurement, reference, state, gains) and every output of the
law (its unclamped ``u``, ``z_next``, ``diag``) is finite, and ``u`` is 0 when ``ok`` is 0.
With ``ok`` = 1 every output is bit for bit what the unguarded law gives; the C wrappers
turn ``ok`` = 0 into ``LFJC_ERR_NONFINITE`` and leave the state as it was.
"""

from __future__ import annotations

import casadi as ca

from lfjc.derive import ControllerLaw
from lfjc.derive.guard import guarded
from lfjc.model import PARAM_NAMES, _SymParams, coulomb_forces, plant_rhs, plant_step, plant_step_parametric, rk4
from lfjc.model.delay import delay_line_function
from lfjc.model.disturbance import SHAPES as DISTURBANCE_SHAPES
from lfjc.model.disturbance import shape_function
from lfjc.model.sensor import encoder_counts, quantize_voltage, saturate, velocity_filter
from lfjc.signals.reference import KINDS as REFERENCE_KINDS
from lfjc.signals.reference import reference_function


def _sx(f: ca.Function) -> ca.Function:
    return f if f.is_a("SXFunction") else f.expand()


def renamed(f: ca.Function, name: str) -> ca.Function:
    """``f`` as an SX Function called ``name`` (same inputs, outputs and their names)."""
    f = _sx(f)
    args = f.sx_in()
    return ca.Function(name, args, f.call(args), f.name_in(), f.name_out())


def controller_functions(law: ControllerLaw, cfg) -> dict[str, ca.Function]:
    """The four controller Functions keyed ``init``, ``step``, ``init_p``, ``step_p``."""
    base, base_p = f"lfjc_{law.name}_casadi", f"lfjc_{law.name}_p_casadi"
    # u is zeroed by the guard before the clamp: clamp(u) when ok, clamp(0) = 0 otherwise.
    step, init = guarded(law.step, zero_outputs=("u",)), guarded(law.init)
    y = ca.SX.sym("y", 4)
    ref = ca.SX.sym("ref", 5)
    z = ca.SX.sym("z", law.nz)
    p = ca.SX.sym("p", law.n_p)
    lim = cfg.limits.voltage_limit
    u, z_next, diag, ok = step(y, ref, z, p)
    u = ca.fmin(ca.fmax(u, -lim), lim)
    step_p = ca.Function(f"{base_p}_step", [y, ref, z, p], [u, z_next, diag, ok],
                         ["y", "ref", "z", "p"], ["u", "z_next", "diag", "ok"])
    init_p = ca.Function(f"{base_p}_init", [y, ref, p], init(y, ref, p),
                         ["y0", "ref0", "p"], ["z0", "ok"])
    # Gains substituted as numbers, so CasADi folds them into the constants of the C.
    gains = ca.DM(law.p)
    step_c = ca.Function(f"{base}_step", [y, ref, z], step_p(y, ref, z, gains),
                         ["y", "ref", "z"], ["u", "z_next", "diag", "ok"])
    init_c = ca.Function(f"{base}_init", [y, ref], init_p(y, ref, gains), ["y0", "ref0"],
                         ["z0", "ok"])
    return {"init": init_c, "step": step_c, "init_p": init_p, "step_p": step_p}


def plant_functions(cfg) -> dict[str, ca.Function]:
    """``step`` (parameters of the config as constants) and ``step_p`` (theta as an input)."""
    T_s, n = cfg.sampling.T_s, cfg.sampling.rk4_substeps
    return {"step": renamed(plant_step(cfg, T_s, n), "lfjc_plant_casadi_step"),
            "step_p": renamed(plant_step_parametric(T_s, n), "lfjc_plant_casadi_step_p"),
            "step_f": plant_step_forces(n)}


def plant_step_forces(substeps: int) -> ca.Function:
    """``lfjc_plant_casadi_step_f: (x[4], u, theta[15], f[2], h, v_s) -> x_next[4]``: ``h`` s of
    held volts ``u`` (``substeps`` RK4 steps of :func:`lfjc.model.plant_rhs`) with external
    generalized forces ``f`` (N, cart and joint cart) and the smooth Coulomb friction
    :func:`lfjc.model.coulomb_forces` of ``theta[13:15]`` (N) with velocity scale ``v_s``:
    ``theta`` is ``[plant parameters (PARAM_NAMES), coulomb_c, coulomb_jc]``, the simulated
    plant of a scenario (``lfjc.sim.scenario.Scenario.plant_theta``)."""
    nth = len(PARAM_NAMES)
    x, u, f = ca.SX.sym("x", 4), ca.SX.sym("u"), ca.SX.sym("f", 2)
    th, h, v_s = ca.SX.sym("theta", nth + 2), ca.SX.sym("h"), ca.SX.sym("v_s")
    p = _SymParams(th[:nth])

    def rhs(xx, uu):
        return plant_rhs(xx, uu, p, f - coulomb_forces(xx, th[nth], th[nth + 1], v_s))
    x_next = rk4(rhs, x, u, h / substeps, substeps)
    return ca.Function("lfjc_plant_casadi_step_f", [x, u, th, f, h, v_s], [x_next],
                       ["x", "u", "theta", "f", "h", "v_s"], ["x_next"])


def vfilter_functions_c(cfg) -> dict[str, ca.Function]:
    vf = cfg.velocity_filter
    init, step = velocity_filter(vf, cfg.sampling.T_s)
    return {"init": renamed(init, "lfjc_vfilter_casadi_init"),
            "step": renamed(step, "lfjc_vfilter_casadi_step")}


def reference_functions() -> dict[str, ca.Function]:
    """The reference signals of :mod:`lfjc.signals.reference`, keyed by kind (square, sine)."""
    return {k: renamed(reference_function(k), f"lfjc_reference_casadi_{k}") for k in REFERENCE_KINDS}


def sensor_functions(cfg) -> dict[str, ca.Function]:
    """The virtual cart's encoder and DAC of :mod:`lfjc.model.sensor` with the config's
    resolutions: ``counts`` (positions to counts), ``dac`` (saturate at the DAC range, then
    the nearest code) and ``dac_saturate`` (the saturation alone, for ideal sensing)."""
    hw = cfg.hardware
    pos, u = ca.SX.sym("pos", 2), ca.SX.sym("u")
    sat = saturate(u, hw.dac_range)
    return {
        "counts": ca.Function("lfjc_sensor_casadi_counts", [pos], [encoder_counts(pos, hw.encoder_m_per_count)],
                              ["pos"], ["counts"]),
        "dac": ca.Function("lfjc_sensor_casadi_dac", [u], [quantize_voltage(sat, hw.dac_bits, hw.dac_range)],
                           ["u"], ["v"]),
        "dac_saturate": ca.Function("lfjc_sensor_casadi_dac_saturate", [u], [sat], ["u"], ["v"]),
    }


def scenario_functions(cfg) -> dict[str, ca.Function]:
    """The scenarios' delay line (:func:`lfjc.model.delay.delay_line_function`, the delay an
    input) and disturbance shapes (:mod:`lfjc.model.disturbance`), keyed ``delay_line`` and
    by shape, as the virtual cart runs them."""
    out = {"delay_line": renamed(delay_line_function(cfg.sampling.T_s), "lfjc_scenario_casadi_delay_line")}
    out.update({k: renamed(shape_function(k), f"lfjc_scenario_casadi_{k}") for k in DISTURBANCE_SHAPES})
    return out
