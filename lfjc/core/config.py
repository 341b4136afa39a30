"""Configuration: TOML on disk, validated once into frozen, typed dataclasses.

Every section of the file is one frozen dataclass below. Each field carries its unit and a
check in its metadata; :func:`load_config` walks those fields, so adding a parameter means
adding one field (and its line in ``configs/lfjc_default.toml``), nothing else.

Errors are :class:`ConfigError` with a one-line message ``FILE: [section].key: problem``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import numbers
import sys
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path

# Where the default config is (the project's, else the packaged one): lfjc.core.project.
from lfjc.core.project import DEFAULT_CONFIG, WORK_DIR as PROJECT_ROOT  # noqa: F401


class ConfigError(ValueError):
    """A configuration file or value is unusable; the message is one line."""


# --- field helpers -----------------------------------------------------------------------

def _positive(v):
    return None if v > 0 else "must be > 0"


def _nonnegative(v):
    return None if v >= 0 else "must be >= 0"


def _fraction(v):
    return None if 0 < v <= 1 else "must be in (0, 1]"


def _at_least_one(v):
    return None if v >= 1 else "must be >= 1"


def _any(v):
    return None


def num(unit: str, check=_any, doc: str = "", interval: tuple | None = None):
    """A float field with a unit and a check; ``interval`` ``(lo, hi, lo_open, hi_open)``: the
    set the check accepts when it is an interval (emitted into the generated C, where the
    harness checks a reloaded gain against it: :func:`gain_rules`)."""
    meta = {"unit": unit, "check": check, "doc": doc}
    if interval is not None:
        meta["interval"] = interval
    return field(metadata=meta)


def choice(*options: str, doc: str = ""):
    """A string field restricted to ``options``."""
    return field(metadata={"choices": options, "doc": doc})


def flag(doc: str = ""):
    return field(metadata={"doc": doc})


def integer(unit: str = "-", check=_at_least_one, doc: str = ""):
    return field(metadata={"unit": unit, "check": check, "doc": doc})


def _range(unit: str, lo: float, hi: float, why: str, lo_open: bool = False):
    """A check: ``lo <= v <= hi`` (``lo < v`` with ``lo_open``); the problem names the broken
    end, its unit and ``why`` (the physical or numerical reason for the bounds)."""
    u = "" if unit == "-" else f" {unit}"

    def check(v):
        if v < lo or (lo_open and v == lo):
            return f"{'at or ' if lo_open else ''}below {lo:g}{u}: {why}"
        if v > hi:
            return f"above {hi:g}{u}: {why}"
        return None
    return check


def bounded(unit: str, lo: float, hi: float, why: str, doc: str = "", lo_open: bool = False):
    """A float field with a unit, physical bounds and the reason for them."""
    return field(metadata={"unit": unit, "check": _range(unit, lo, hi, why, lo_open), "doc": doc,
                           "bounds": (lo, hi, lo_open), "interval": (lo, hi, lo_open, False)})


def bounded_int(unit: str, lo: int, hi: int, why: str, doc: str = ""):
    return field(metadata={"unit": unit, "check": _range(unit, lo, hi, why), "doc": doc,
                           "bounds": (lo, hi, False), "interval": (lo, hi, False, False)})


# Run budgets (project choices, measured on a 2-core machine: `lfjc simulate --duration 100`
# takes 2.8 s and 187 MB at 1 kHz). A config or --duration that would need more is refused
# before anything runs.
MAX_DURATION_S = 3600.0          # one hour of a run
MAX_SAMPLES = 3_600_000          # an hour at 1 kHz: about 1.5 GB of results, a 2.3 GB CSV
MAX_PLANT_STEPS = 36_000_000     # samples x rk4_substeps: an hour at 1 kHz with 10 substeps


def critically_damped(rate_gain):
    """The error coefficient of a critically damped loop ``phi'' + a phi' + b phi = 0``:
    ``b = a^2 / 4`` (a double pole at ``-a / 2``). The one home of the rule ``c2 = c1^2/4``,
    ``c4 = c3^2/4``: ``[two_loop] damping = "critical"`` and ``lfjc.studies.agdi_tuning`` use it."""
    return rate_gain * rate_gain / 4  # not **: beyond 1.3e154 that raises, this is inf (refused by the bounds)


def equivalent_mass(p):
    """``J_eq = M_c + eta_g K_g^2 J_m / r_mp^2`` (kg), Quanser's equivalent mass of the cart:
    its own mass plus the rotor inertia seen through gearbox and pinion. ``p``: numbers or
    CasADi symbols with the attributes of :class:`PlantParams` (the model calls it on both)."""
    return p.M_c + p.eta_g * p.K_g**2 * p.J_m / p.r_mp**2


def state_derivative(x_c, x_jc, v_c, v_jc, u, p):
    """Paper eqs. 1-3 with volts as the input: ``(x_c', x_jc', v_c', v_jc')`` of the state and
    the motor voltage ``u``. The plant's equations once, on numbers or CasADi symbols like
    :func:`equivalent_mass`: ``lfjc.model.plant_rhs`` builds the simulated and generated plant
    from them, and :func:`plant_modes` (the physical-plausibility check of a config) its
    linearization."""
    J_eq = equivalent_mass(p)
    F_c = p.eta_g * p.K_g * p.K_t / (p.R_m * p.r_mp) * (p.eta_m * u - p.K_g * p.K_m * v_c / p.r_mp)
    a_c = (-p.K_s * (x_c - x_jc) - p.B_eq * v_c + F_c) / J_eq
    a_jc = (p.K_s * (x_c - x_jc) - p.B_eqjc * v_jc) / p.m_jc
    return v_c, v_jc, a_c, a_jc


# --- sections ----------------------------------------------------------------------------

@dataclass(frozen=True)
class PlantParams:
    """Physical parameters of the IP02 cart + flexible joint cart (paper eqs. 1-3)."""

    # Bounds: what a small DC servo motor, a gearbox and a cart on the IP02's 0.814 m track
    # can be (IP02 values in brackets). The plant's modes are checked against the sample rate
    # and the RK4 step in _check_plant_modes.
    R_m: float = bounded("Ohm", 0.1, 100.0, "not the armature of a small DC servo motor (IP02: 2.6)",
                         "motor armature resistance")
    K_t: float = bounded("N m/A", 1e-4, 1.0, "not a small DC servo motor's torque constant (IP02: 7.68e-3)",
                         "motor torque constant")
    K_m: float = bounded("V s/rad", 1e-4, 1.0, "not a small DC servo motor's back-EMF constant "
                         "(IP02: 7.68e-3, = K_t in SI)", "motor back-EMF constant")
    K_g: float = bounded("-", 1.0, 100.0, "gear ratio from 1 (direct drive) to 100, beyond which the "
                         "cart cannot be back-driven (IP02: 3.71)", "planetary gearbox ratio")
    eta_g: float = bounded("-", 0.1, 1.0, "an efficiency is at most 1; below 0.1 the motor cannot "
                           "move the cart", "gearbox efficiency")
    eta_m: float = bounded("-", 0.1, 1.0, "an efficiency is at most 1; below 0.1 the motor cannot "
                           "move the cart", "motor efficiency")
    J_m: float = bounded("kg m^2", 1e-9, 1e-3, "not the rotor of a small DC servo motor (IP02: 3.9e-7)",
                         "rotor moment of inertia")
    r_mp: float = bounded("m", 1e-3, 0.05, "not the pinion of a rack-and-pinion cart (IP02: 6.35e-3)",
                          "motor pinion radius")
    M_c: float = bounded("kg", 0.05, 20.0, "not a cart the track carries (IP02: 0.57, 0.94 with its weight)",
                         "cart mass")
    B_eq: float = bounded("N s/m", 0.0, 100.0, "damping is >= 0; above 100 N s/m the motor's 17 N at "
                          "10 V moves the cart at less than 0.2 m/s (IP02: 4.3)", "cart viscous damping")
    m_jc: float = bounded("kg", 0.01, 20.0, "not a cart the track carries (0.40 here)", "joint-cart mass")
    K_s: float = bounded("N/m", 1.0, 1e5, "not a spring between two carts (Quanser ships several; 363 "
                         "here)", "spring stiffness")
    B_eqjc: float = bounded("N s/m", 0.0, 100.0, "damping is >= 0; above 100 N s/m the spring cannot "
                            "move the joint cart", "joint-cart viscous damping")

    @property
    def J_eq(self) -> float:
        """Equivalent mass of the cart, kg (:func:`equivalent_mass`)."""
        return equivalent_mass(self)

    @property
    def force_per_volt(self) -> float:
        """Motor force per volt at standstill, N/V."""
        return self.eta_g * self.eta_m * self.K_g * self.K_t / (self.R_m * self.r_mp)

    @property
    def back_emf_damping(self) -> float:
        """Back-EMF damping on the cart, N s/m (already inside F_c)."""
        return self.eta_g * self.K_g**2 * self.K_t * self.K_m / (self.R_m * self.r_mp**2)


@dataclass(frozen=True)
class HardwareParams:
    """Sensors and actuator of the rig."""

    encoder_m_per_count: float = bounded("m/count", 1e-8, 1e-3, "from 10 nm (beyond any rotary encoder "
                                         "on the 14.8 mm position pinion) to 1 mm per count (coarser than the 2 mm "
                                         "position budget; IP02: 2.2749e-5)", "K_enc, both carts")
    dac_bits: int = bounded_int("bits", 8, 24, "control-board DACs have 8 to 24 bits (Q8-USB: 16)",
                                "DAC resolution")
    dac_range: float = bounded("V", 1.0, 50.0, "not a control board's analog output (Q2-USB: +/-10 V)",
                               "DAC output range is +/- this")


@dataclass(frozen=True)
class Limits:
    voltage_limit: float = bounded("V", 0.1, 24.0, "from 0.1 V (the motor cannot move the cart) to 24 V "
                                   "(the most a VoltPAQ-X1 at gain 3 gives the 6 V motor)",
                                   "motor voltage saturation")
    position_limit: float = bounded("m", 0.01, 0.40, "the IP02 track is 0.814 m long: at most 0.40 m from "
                                    "centre (Quanser labs: 0.30)", "software travel limit from centre")


@dataclass(frozen=True)
class Sampling:
    sample_rate: float = bounded("Hz", 100.0, 10000.0, "from 100 Hz (the 50 Hz velocity filter and "
                                 "the plant's 6 Hz coupled mode need it; IP02 courseware: 500 Hz) to "
                                 "10 kHz (beyond the Q8-USB's 8 kHz fast clock)", "control rate 1/T_s")
    rk4_substeps: int = bounded_int("-", 1, 64, "the plant function is unrolled over the substeps: "
                                    "more than 64 makes the generated C and the simulator's "
                                    "compile too big, and changes nothing at double precision",
                                    "RK4 steps per sample in the simulated plant")

    @property
    def T_s(self) -> float:
        return 1.0 / self.sample_rate


@dataclass(frozen=True)
class VelocityFilter:
    """Filtered derivative wc^2 s / (s^2 + 2 zeta wc s + wc^2), Tustin at T_s."""

    cutoff_hz: float = bounded("Hz", 1.0, 5000.0, "below 1 Hz the estimate lags the reference by tens "
                               "of degrees; it must also stay below half the sample rate", "wc / (2 pi)")
    zeta: float = bounded("-", 0.1, 10.0, "below 0.1 the filter rings on every encoder count, above 10 "
                          "it is a slow first-order lag (IP02 labs: 0.9)", "damping ratio")


@dataclass(frozen=True)
class Reference:
    """The paper's scenarios (Section 5.1): square and sine of the same frequency and amplitude."""

    frequency: float = bounded("Hz", 1e-3, 20.0, "from 1 mHz to 20 Hz, 3x the plant's coupled mode "
                               "(the cart cannot follow faster)")
    amplitude: float = bounded("m", 0.0, 0.40, "at most the 0.40 m half-track; amplitude + |offset| "
                               "must stay within [limits].position_limit")
    offset: float = bounded("m", -0.40, 0.40, "at most the 0.40 m half-track; amplitude + |offset| "
                            "must stay within [limits].position_limit")
    duration: float = bounded("s", 0.0, MAX_DURATION_S, "a run lasts at most an hour", lo_open=True)


@dataclass(frozen=True)
class LQRGains:
    """Bryson's rule: Q = diag(1/budget^2), R = 1/voltage_budget^2."""

    # Bryson budgets from well below the sensors' resolution to beyond the plant's reach.
    position_budget: float = bounded("m", 1e-5, 1.0, "from 10 um (below one encoder count) to 1 m "
                                     "(longer than the track)", "acceptable position error, both carts")
    velocity_budget: float = bounded("m/s", 1e-4, 10.0, "from 0.1 mm/s to 10 m/s (beyond any speed "
                                     "of the cart)", "acceptable velocity error, both carts")
    voltage_budget: float = bounded("V", 0.01, 100.0, "from 10 mV to 100 V (4x the largest voltage "
                                    "limit)", "acceptable voltage")
    discrete: bool = flag("discrete Riccati at T_s (true) or continuous (false)")
    design: str = choice("state", "delay", doc="model the Riccati equation is solved on: \"state\" the "
                         "sampled plant; \"delay\" the sampled plant with one sample of computation "
                         "delay (derive/lqr.py)")


def _delay_samples(v):
    return None if v in (0, 1) else "must be 0 or 1 (samples of computation delay the design assumes)"


@dataclass(frozen=True)
class LQIGains:
    """LQI (derive/lqi.py): the [lqr] budgets, plus Bryson's rule on the joint cart's
    integrated error, on the sampled plant augmented with the assumed computation delay."""

    integral_budget: float = bounded("m s", 1e-7, 10.0, "a budget > 0: 1e-7 m s (0.1 um for 1 s) is below one "
                                     "encoder count, 10 m s beyond any error the 0.6 m travel allows",
                                     "acceptable integral of the joint cart's error", lo_open=True)
    design_delay: int = integer("samples", _delay_samples, "computation delay the design assumes (0 or 1)")


def _hurwitz_kappa(v):
    # s^4 + 4a s^3 + 6a^2 s^2 + 4a^3 s + kappa a^4 is Hurwitz for 0 < kappa < 5 (Routh)
    return None if 0 < v < 5 else "must be in (0, 5) for a stable prefilter"


@dataclass(frozen=True)
class TwoLoopGains:
    """The two-loop GDI law shared by GDI and AGDI (formulation note, sections 2-3).

    Inner loop (cart -> volts): phi_i'' + c1 phi_i' + c2 phi_i = 0. Outer loop (joint cart ->
    cart command): phi_o'' + c3 phi_o' + c4 phi_o = 0, stacked with "cart at r" (weight w).
    Units below are those of the linear deviation (phi = e, in m).

    ``damping = "critical"``: ``c2 = c1^2/4`` and ``c4 = c3^2/4`` are computed
    (:func:`critically_damped`) and a file that gives them as well is refused; ``"free"``: both
    are read from the file.
    """

    # derived keys: {damping: {key: (source key, rule)}}
    DERIVED_BY: typing.ClassVar[str] = "damping"
    DERIVED: typing.ClassVar[dict] = {"critical": {"c2": ("c1", critically_damped), "c4": ("c3", critically_damped)},
                                      "free": {}}

    # Gains: > 0 (stable error dynamics) and below what any allowed sample rate can hold
    # (10 kHz: 6.3e4 rad/s); whether a loop is stable at T_s is what `lfjc tune` checks
    # (spectral radius), not the config.
    c1: float = bounded("1/s", 0.0, 1e5, "the error dynamics must be stable (> 0) and slower than "
                        "the 10 kHz highest sample rate (6.3e4 rad/s)", "inner loop, error-rate coefficient",
                        lo_open=True)
    c2: float = bounded("1/s^2", 0.0, 1e10, "the error dynamics must be stable (> 0) and slower than "
                        "the 10 kHz highest sample rate ((6.3e4 rad/s)^2)", "inner loop, error coefficient",
                        lo_open=True)
    c3: float = bounded("1/s", 0.0, 1e5, "the error dynamics must be stable (> 0) and slower than "
                        "the 10 kHz highest sample rate (6.3e4 rad/s)", "outer loop, error-rate coefficient",
                        lo_open=True)
    c4: float = bounded("1/s^2", 0.0, 1e10, "the error dynamics must be stable (> 0) and slower than "
                        "the 10 kHz highest sample rate ((6.3e4 rad/s)^2)", "outer loop, error coefficient",
                        lo_open=True)
    damping: str = choice("critical", "free",
                          doc="critical: c2 = c1^2/4, c4 = c3^2/4 computed; free: c2, c4 given")
    w: float = bounded("-", 0.0, 1e3, "a weight >= 0; above 1e3 the load row counts for less than 1e-6 "
                       "of the outer loop's cost", "outer-loop cart-priority weight (0 = load priority)")
    cart_row_reference: str = choice("shaped", "raw",
                                     doc="reference of the outer loop's cart row: r_f or r")
    deviation: str = choice("linear", "quadratic", doc="error function: x - x_d or n (x - x_d)^2")
    n_inner: float = bounded("1/m", 1e-3, 1e4, "n e^2 must be comparable to e for errors from 0.1 mm "
                             "to 1 km", "quadratic deviation scale, inner loop")
    n_outer: float = bounded("1/m", 1e-3, 1e4, "n e^2 must be comparable to e for errors from 0.1 mm "
                             "to 1 km", "quadratic deviation scale, outer loop")
    scaling: str = choice("norm", "constant", doc="nu = nu0 ||M||^2 + nu_min, or nu = nu_min")
    nu0_inner: float = bounded("1/V^2", 0.0, 1e6, "a scaling >= 0; above 1e6 it swamps N_i^2 = 6.0 at "
                               "any voltage", "dynamic scaling, inner loop (nu0 M_i^2)")
    nu_min_inner: float = bounded("(m/s^2/V)^2", 0.0, 1e6, "a floor > 0; above 1e6 it swamps N_i^2 = 6.0",
                                  "scaling floor, inner loop", lo_open=True)
    nu0_outer: float = bounded("1/m^2", 0.0, 1e6, "a scaling >= 0; above 1e6 it swamps N_o^2 = 8.2e5 "
                               "over the track", "dynamic scaling, outer loop (nu0 M_o^2)")
    nu_min_outer: float = bounded("1/s^4", 0.0, 1e8, "a floor > 0; above 1e8 it swamps N_o^2 = 8.2e5",
                                  "scaling floor, outer loop", lo_open=True)
    null_gain_inner: float = bounded("V s/m", 0.0, 1e3, "a gain >= 0; 1e3 V s/m already turns 10 mm/s "
                                     "of relative velocity into the 10 V limit", "lambda_i = -k (v_c - v_jc)")
    null_gain_outer: float = bounded("s", 0.0, 10.0, "a gain >= 0; above 10 s the null term is larger "
                                     "than the track for any velocity above 4 cm/s", "lambda_o = x_jc - k v_jc")
    prefilter: str = choice("none", "critical", "governed",
                            doc="reference shaping inside the controller")
    prefilter_bandwidth: float = bounded("rad/s", 0.0, 1e5, "a pole > 0 and slower than the 10 kHz "
                                         "highest sample rate", "pole of the 4th-order critical prefilter",
                                         lo_open=True)
    prefilter_voltage: float = bounded("V", 0.0, 100.0, "a budget > 0, at most 4x the largest voltage "
                                       "limit", "governed prefilter: feed-forward voltage budget of r_f",
                                       lo_open=True)
    prefilter_velocity: float = bounded("m/s", 0.0, 100.0, "a limit > 0; the cart never reaches 100 m/s",
                                        "governed prefilter: limit of the r_f' set-point", lo_open=True)
    prefilter_acceleration: float = bounded("m/s^2", 0.0, 1e4, "a limit > 0; the cart never reaches "
                                            "1e4 m/s^2", "governed prefilter: limit of the r_f'' set-point",
                                            lo_open=True)
    prefilter_jerk: float = bounded("m/s^3", 0.0, 1e7, "a limit > 0; the cart never reaches 1e7 m/s^3",
                                    "governed prefilter: limit of the r_f''' set-point", lo_open=True)
    prefilter_position_factor: float = num("-", _hurwitz_kappa,
                                           "governed prefilter: braking-curve slope at r, in a/4",
                                           interval=(0.0, 5.0, True, True))


@dataclass(frozen=True)
class AGDIGains:
    """Sliding-mode robust term and adaptive gain (paper eqs. 19-29, leakage sign).

    Units below are those of the linear deviation: S_o, S_i in m/s; C_o in m/s^2 (units of
    M_o), C_i in m/s^2 (units of M_i); C_hat_o = C_o / |x_c_cmd|, C_hat_i = C_i / |u_eq|.
    """

    # Bounds: the robust and adaptive terms are accelerations; the cart's largest is about
    # 24 m/s^2 (17 N at 10 V on 0.7 kg), so terms 100x beyond that are not a tuning.
    epsilon_o: float = bounded("m/s", 1e-9, 100.0, "a width > 0 (1e-9: a sign function) and below "
                               "100 m/s, beyond any velocity of the cart", "boundary-layer width, outer loop")
    epsilon_i: float = bounded("m/s", 1e-9, 100.0, "a width > 0 (1e-9: a sign function) and below "
                               "100 m/s, beyond any velocity of the cart", "boundary-layer width, inner loop")
    eta_o: float = bounded("m/s^2", 0.0, 1e4, "a gain >= 0, at most 400x the cart's top acceleration",
                           "reaching gain, outer loop")
    eta_i: float = bounded("m/s^2", 0.0, 1e4, "a gain >= 0, at most 400x the cart's top acceleration",
                           "reaching gain, inner loop")
    k1: float = bounded("1/s", 0.0, 1e4, "a leakage >= 0, slower than the 10 kHz highest sample rate",
                        "leakage, outer adaptation")
    k2: float = bounded("-", 0.0, 1e4, "a rate >= 0; 1e4 already adapts within one sample",
                        "rate, outer adaptation")
    k3: float = bounded("1/s", 0.0, 1e4, "a leakage >= 0, slower than the 10 kHz highest sample rate",
                        "leakage, inner adaptation")
    k4: float = bounded("-", 0.0, 1e4, "a rate >= 0; 1e4 already adapts within one sample",
                        "rate, inner adaptation")
    epsilon_a_o: float = bounded("1/(m^2 s^2)", 0.0, 1e6, "a scale >= 0 (only k2 epsilon_a_o matters); "
                                 "1e6 keeps the product finite in single precision",
                                 "adaptation scale, outer loop")
    epsilon_a_i: float = bounded("1/(V^2 s^2)", 0.0, 1e6, "a scale >= 0 (only k4 epsilon_a_i matters); "
                                 "1e6 keeps the product finite in single precision",
                                 "adaptation scale, inner loop")
    C_hat0_o: float = bounded("1/s^2", 0.0, 1e3, "C_hat(0) >= 0 (paper) and at most C_hat_max_o",
                              "initial adaptive gain, outer loop")
    C_hat0_i: float = bounded("m/(s^2 V)", 0.0, 1e3, "C_hat(0) >= 0 (paper) and at most C_hat_max_i",
                              "initial adaptive gain, inner loop")
    C_hat_max_o: float = bounded("1/s^2", 0.0, 1e3, "a bound > 0; times the 0.4 m half-track, 1e3 is "
                                 "already 16x the cart's top acceleration", "projection bound, outer adaptive gain",
                                 lo_open=True)
    C_hat_max_i: float = bounded("m/(s^2 V)", 0.0, 1e3, "a bound > 0; times the 10 V limit, 1e3 is "
                                 "already 400x the cart's top acceleration", "projection bound, inner adaptive gain",
                                 lo_open=True)
    boundary: str = choice("sat", "tanh", doc="boundary layer replacing S/||S||")
    freeze_on_saturation: bool = flag("hold adaptive gains and integrals while |u| exceeds the limit")
    # Adaptation law of the switching gain. "paper": C = |u_eq| C_hat + eta with eqs. 28-29
    # (leakage sign). "plestan": Plestan, Shtessel, Bregeault, Poznyak, Int. J. Control 83(9),
    # 2010: C = K, K' = rate |S| sign(|S| - band), K in [floor, max], K(0) = floor.
    adaptation: str = choice("paper", "plestan", doc="adaptation law of the switching gain")
    plestan_rate_o: float = bounded("1/s^2", 0.0, 1e8, "a rate > 0; 1e8 reaches the bound within one sample",
                                    "plestan: K_o' = rate |S_o| outside the band", lo_open=True)
    plestan_rate_i: float = bounded("1/s^2", 0.0, 1e8, "a rate > 0; 1e8 reaches the bound within one sample",
                                    "plestan: K_i' = rate |S_i| outside the band", lo_open=True)
    plestan_band_o: float = bounded("m/s", 0.0, 100.0, "a band > 0, below 100 m/s, beyond any velocity of the cart",
                                    "plestan: K_o grows while |S_o| > band", lo_open=True)
    plestan_band_i: float = bounded("m/s", 0.0, 100.0, "a band > 0, below 100 m/s, beyond any velocity of the cart",
                                    "plestan: K_i grows while |S_i| > band", lo_open=True)
    plestan_floor_o: float = bounded("m/s^2", 0.0, 1e4, "a gain > 0, at most 400x the cart's top acceleration",
                                     "plestan: lower bound and initial value of K_o", lo_open=True)
    plestan_floor_i: float = bounded("m/s^2", 0.0, 1e4, "a gain > 0, at most 400x the cart's top acceleration",
                                     "plestan: lower bound and initial value of K_i", lo_open=True)
    plestan_max_o: float = bounded("m/s^2", 0.0, 1e4, "a gain > 0, at most 400x the cart's top acceleration",
                                   "plestan: projection bound of K_o", lo_open=True)
    plestan_max_i: float = bounded("m/s^2", 0.0, 1e4, "a gain > 0, at most 400x the cart's top acceleration",
                                   "plestan: projection bound of K_i", lo_open=True)

    # (lo, hi): lo <= hi (the initial adaptive gain within its projection bound)
    ORDERED: typing.ClassVar[tuple] = (("C_hat0_o", "C_hat_max_o"), ("C_hat0_i", "C_hat_max_i"),
                                       ("plestan_floor_o", "plestan_max_o"), ("plestan_floor_i", "plestan_max_i"))

    def validate(self):
        for lo, hi in self.ORDERED:
            if getattr(self, lo) > getattr(self, hi):
                return (lo, f"must not exceed {hi} = {getattr(self, hi)!r}, got {getattr(self, lo)!r}")
        return None


@dataclass(frozen=True)
class TwinParams:
    """Rig-like options of the digital twin (formulation note section 5), all off by default.

    Friction is Coulomb friction with a smooth sign, ``F = F_C v / sqrt(v^2 + coulomb_velocity^2)``
    (smooth so that RK4 and the identification's derivatives stay well defined); the viscous
    part is the plant's ``B_eq`` / ``B_eqjc`` (a second viscous coefficient could not be told
    apart from it). A mismatch factor multiplies the config value in the simulated plant only;
    the controllers keep the config values. Velocities are always estimated by the filtered
    derivative of (noisy, quantized) positions, as on the rig.
    """

    coulomb_c: float = bounded("N", 0.0, 100.0, "a force >= 0; above 100 N (6x the motor's 17 N at "
                               "10 V, the most `lfjc identify` fits) the cart never moves",
                               "Coulomb friction force on the cart")
    coulomb_jc: float = bounded("N", 0.0, 100.0, "a force >= 0; above 100 N (6x the motor's 17 N at "
                                "10 V, the most `lfjc identify` fits) the cart never moves",
                                "Coulomb friction force on the joint cart")
    coulomb_velocity: float = bounded("m/s", 1e-6, 1.0, "the smooth sign's width: from 1 um/s (a step) "
                                      "to 1 m/s (no longer Coulomb friction)",
                                      "smooth sign: v / sqrt(v^2 + coulomb_velocity^2)")
    computation_delay: bool = flag("apply the command computed at sample k at sample k+1")
    noise_std: float = bounded("m", 0.0, 0.01, "a deviation >= 0; 10 mm is 440 encoder counts, not a "
                               "sensor", "white Gaussian noise on both measured positions")
    noise_seed: int = bounded_int("-", 0, 2**32 - 1, "a seed >= 0 of 32 bits (a C uint32_t, numpy's legacy seeds)",
                                  "seed of the measurement-noise sequence")
    quantization: bool = flag("encoder and DAC quantization ([hardware] resolutions)")
    mismatch_K_s: float = bounded("-", 0.1, 10.0, "a ratio from 1/10 to 10 (the range `lfjc identify` "
                                  "fits)", "simulated K_s / config K_s")
    mismatch_m_jc: float = bounded("-", 0.1, 10.0, "a ratio from 1/10 to 10 (the range `lfjc identify` "
                                   "fits)", "simulated m_jc / config m_jc")
    mismatch_B_eq: float = bounded("-", 0.1, 10.0, "a ratio from 1/10 to 10 (the range `lfjc identify` "
                                   "fits)", "simulated B_eq / config B_eq")
    mismatch_B_eqjc: float = bounded("-", 0.1, 10.0, "a ratio from 1/10 to 10 (the range `lfjc identify` "
                                     "fits)", "simulated B_eqjc / config B_eqjc")


def _sign(v):
    return None if v in (1, -1) else "must be +1 or -1"


# Analog-output resolution of each board, as Quanser's documentation states it, with the
# source; None where the documentation searched does not settle it (then [rig].dac_bits is
# taken as given and stays marked unverified in the config).
BOARD_DAC_BITS = {
    "q8_usb": (16, "Quanser HIL SDK, Quanser Q8-USB: 'eight 16-bit single-ended analog outputs with a "
                   "programmable range' (https://docs.quanser.com/hil_sdk/documentation/q8_usb.html)"),
    "q2_usb": (None, "no Quanser page giving the Q2-USB's analog-output resolution was found"),
    "qpid_e": (None, "the Quanser QPIDe card page (https://docs.quanser.com/hil_sdk/documentation/qpid_e.html) "
                     "was found, but not the part giving its analog-output resolution"),
}


def dac_bits_conflict(board: str, dac_bits: int) -> str | None:
    """Why ``dac_bits`` contradicts the documented resolution of ``board``, or None."""
    bits, source = BOARD_DAC_BITS.get(board, (None, ""))
    if bits is not None and dac_bits != bits:
        return f"{dac_bits} bits, but the {board} analog outputs are {bits}-bit ({source})"
    return None


@dataclass(frozen=True)
class RigParams:
    """The board and its wiring to the rig (not law data: it reaches the harness as a
    ``--rig`` profile file written by :mod:`lfjc.hardware.rig`, never as generated constants)."""

    board: str = choice("q2_usb", "q8_usb", "qpid_e", doc="HIL board type (hil_open's card type)")
    card_id: str = flag("hil_open's card identifier (\"0\": the first board of that type)")
    encoder_channel_cart: int = bounded_int("-", 0, 63, "a HIL encoder channel number", "cart encoder input")
    encoder_channel_joint: int = bounded_int("-", 0, 63, "a HIL encoder channel number", "joint-cart encoder input")
    encoder_sign_cart: int = integer("-", _sign, "+1: the cart moving positive counts up")
    encoder_sign_joint: int = integer("-", _sign, "+1: the joint cart moving positive counts up")
    motor_channel: int = bounded_int("-", 0, 63, "a HIL analog output channel number", "amplifier command output")
    motor_sign: int = integer("-", _sign, "+1: positive volts move the cart positive")
    amplifier_gain: float = bounded("-", 0.1, 10.0, "motor volts per DAC volt; a VoltPAQ-X1 is 1 or 3",
                                    "power amplifier gain (the DAC is commanded volts / gain)")
    dac_bits: int = bounded_int("bits", 8, 24, "control-board DACs have 8 to 24 bits", "the board's analog output resolution")
    dac_range: float = bounded("V", 1.0, 50.0, "not a control board's analog output", "the board's analog output range, +/-")
    card_options: str = flag("hil_set_card_specific_options string (\"\" for none)")
    io_mode: str = choice("split", "read_write", "board_clocked",
                          doc="split read/write calls, one hil_read_write per sample, or a task on the board's clock")
    estop_line: int = bounded_int("-", -1, 63, "a digital input line, or -1 for none", "limit switch / E-stop input")
    estop_active_level: int = bounded_int("-", 0, 1, "a line level", "level of estop_line that means stop")
    rms_limit: float = bounded("V", 0.0, 24.0, "0 (off) up to the largest voltage limit", "RMS motor voltage limit")
    rms_window: float = bounded("s", 0.01, 3600.0, "from one sample to an hour", "time constant of the running RMS")
    braking_zone: bool = flag("stop where the cart at 0 V would coast past [limits].position_limit")
    braking_margin: float = bounded("-", 1.0, 10.0, "a safety factor >= 1", "factor on the model's coasting distance")

    def validate(self):
        if self.encoder_channel_cart == self.encoder_channel_joint:
            return ("encoder_channel_joint", "must differ from encoder_channel_cart")
        if len(self.card_options) > 255 or "\n" in self.card_options:
            return ("card_options", "must be one line of at most 255 characters")
        if not self.card_id or len(self.card_id) > 31 or "\n" in self.card_id:
            return ("card_id", "must be one line of 1 to 31 characters")
        why = dac_bits_conflict(self.board, self.dac_bits)
        if why:
            return ("dac_bits", why)
        return None


@dataclass(frozen=True)
class STM32Params:
    """The NUCLEO-F446RE image's output stage (firmware_harness/stm32f4/; not law data: it
    reaches the image as ``lfjc_board.h``). The board's supervisor clamps the command to the
    smaller of ``[limits].voltage_limit`` and what the stage can give; ``lfjc flash`` refuses a
    config whose law saturates above that (the law would count on volts the stage cannot
    give). The supervisor's rig checks (braking zone, RMS limit) come from ``[rig]``."""

    output_range: float = bounded("V", 1.0, 50.0, "an amplifier's input range after a bipolar stage",
                                  "what the DAC image reaches, +/-: the DAC buffer's swing times the analog stage")
    pwm_supply: float = bounded("V", 1.0, 60.0, "an H-bridge's supply voltage", "bridge supply: the PWM image's volts at 100 % duty")
    pwm_max_duty: float = bounded("-", 0.5, 1.0, "a bridge needs off-time for its bootstrap drivers; 1 = no cap",
                                  "largest PWM duty the image writes")

    # A config written before this section existed loads with these (its values were the
    # image's constants then, except the output range: the stage never reached 10 V).
    DEFAULTS = {"output_range": 8.78, "pwm_supply": 10.0, "pwm_max_duty": 0.95}

    def pwm_range(self) -> float:
        return self.pwm_supply * self.pwm_max_duty


# Sections a config may leave out: built from the class's DEFAULTS (an older project's config
# keeps loading). Every other section is required.
OPTIONAL_SECTIONS = ("stm32",)


SECTIONS: dict[str, type] = {
    "plant": PlantParams,
    "hardware": HardwareParams,
    "limits": Limits,
    "sampling": Sampling,
    "velocity_filter": VelocityFilter,
    "reference": Reference,
    "lqr": LQRGains,
    "lqi": LQIGains,
    "two_loop": TwoLoopGains,
    "agdi": AGDIGains,
    "twin": TwinParams,
    "rig": RigParams,
    "stm32": STM32Params,
}


@dataclass(frozen=True)
class Config:
    """The whole validated configuration. ``sections`` maps section name to its dataclass.

    ``sha256`` is that of the file's bytes for a loaded config; a config changed by
    :meth:`replace` carries the sha256 of its :meth:`to_toml` text (the file it would be
    written as), so generated code never claims a file it was not generated from.
    """

    path: str
    sha256: str
    sections: dict

    def __getattr__(self, name):
        try:
            return self.__dict__["sections"][name]
        except KeyError:
            raise AttributeError(name) from None

    def replace(self, section: str, **changes) -> "Config":
        """A copy with some fields of one section changed, validated exactly as
        :func:`parse_config` validates a file (types, choices, bounds, cross-checks) and
        hashed again."""
        if section not in self.sections:
            raise ConfigError(f"{self.path}: [{section}]: unknown section")
        old = self.sections[section]
        cls = type(old)
        hints = typing.get_type_hints(cls)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        values = {}
        for key, value in changes.items():
            if key not in fields:
                raise ConfigError(f"{self.path}: [{section}].{key}: unknown key")
            values[key] = _coerce(f"{self.path}: [{section}].{key}", value, hints[key], fields[key].metadata)
        values.update(_derive_replaced(f"{self.path}: [{section}]", old, values))
        sec = dataclasses.replace(old, **values)
        if sec == old:
            return self
        _check_dataclass(section, sec, self.path)
        new = dict(self.sections)
        new[section] = sec
        _check_config(new, self.path)
        cfg = Config(self.path, "", new)
        return Config(self.path, hashlib.sha256(cfg.to_toml().encode()).hexdigest(), new)

    def to_toml(self) -> str:
        """The configuration as TOML (no comments), loadable by :func:`load_config`."""
        lines = []
        for name, sec in self.sections.items():
            lines.append(f"[{name}]")
            derived = derived_keys(sec)
            for f in dataclasses.fields(sec):
                if f.name not in derived:
                    lines.append(f"{f.name} = {_toml_value(getattr(sec, f.name))}")
            lines.append("")
        return "\n".join(lines)


def _derived_keys(cls, mode) -> dict:
    """``{key: (source key, rule)}`` of the keys of section ``cls`` computed under the choice
    ``mode`` of its ``DERIVED_BY`` field (empty for a section without derived keys)."""
    return getattr(cls, "DERIVED", {}).get(mode, {})


def derived_keys(sec) -> dict:
    """:func:`_derived_keys` of a section as it is set (``[two_loop]`` with ``damping =
    "critical"``: c2 from c1, c4 from c3)."""
    by = getattr(sec, "DERIVED_BY", None)
    return _derived_keys(type(sec), getattr(sec, by)) if by is not None else {}


# a derived key given to Config.replace that agrees with its rule to this relative tolerance
# keeps the rule (a bandwidth scaling c1 -> s c1, c2 -> s^2 c2); another value frees the keys
DERIVED_RTOL = 1e-9


def _derive_replaced(where: str, old, values: dict) -> dict:
    """The derived keys of section ``old`` recomputed after the changes ``values``. A derived
    key given among the changes with a value its rule does not give (``lfjc tune`` moves c2
    on its own) switches the section to ``free`` (``damping = "free"``), so the file written
    from the result (:meth:`Config.to_toml`) states that value once, and says it is free; a
    config file that gives it under the rule is refused instead (:func:`build_section`)."""
    by = getattr(type(old), "DERIVED_BY", None)
    if by is None:
        return {}
    mode = values.get(by, getattr(old, by))
    rules = _derived_keys(type(old), mode)
    computed = {key: rule(values.get(src, getattr(old, src))) for key, (src, rule) in rules.items()}
    off = [k for k, v in computed.items() if k in values and not math.isclose(values[k], v, rel_tol=DERIVED_RTOL)]
    if off:
        if by in values:
            key = off[0]
            raise ConfigError(f"{where}.{key}: computed from {rules[key][0]} ({by} = \"{mode}\"): "
                              f"{values[key]!r} differs from {computed[key]!r}")
        free = next(m for m, r in type(old).DERIVED.items() if not r)
        # the keys not given keep following the rule for this change, then are free
        return {by: free, **{k: v for k, v in computed.items() if k not in values}}
    return computed


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v)
    return str(v)


def shown(value) -> str:
    """A TOML value as an error message echoes it: ``repr`` of a scalar, the kind of an array
    or a table (whose repr could be nested thousands deep)."""
    if isinstance(value, list):
        return f"an array of {len(value)}"
    if isinstance(value, dict):
        return "a table"
    return repr(value)


def _type_name(t) -> str:
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}[t]


def _coerce(where: str, value, ftype, meta):
    if ftype is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {shown(value)}")
        return value
    if ftype is int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ConfigError(f"{where}: expected an integer, got {shown(value)}")
        return int(value)
    if ftype is float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ConfigError(f"{where}: expected a number, got {shown(value)}")
        try:
            value = float(value)
        except OverflowError:  # a TOML integer beyond the double range
            raise ConfigError(f"{where}: beyond the double range (1.8e308), got {shown(value)}") from None
        if not math.isfinite(value):
            raise ConfigError(f"{where}: must be finite, got {shown(value)}")
        return value
    if ftype is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {shown(value)}")
        if "choices" in meta and value not in meta["choices"]:
            raise ConfigError(f"{where}: must be one of {', '.join(meta['choices'])}, got {shown(value)}")
        return value
    raise TypeError(ftype)


def _check_dataclass(section: str, obj, path: str) -> None:
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        check = f.metadata.get("check")
        if check is not None and not isinstance(v, (bool, str)):
            problem = check(v)
            if problem:
                raise ConfigError(f"{path}: [{section}].{f.name} = {v!r}: {problem}")
    post = getattr(obj, "validate", None)
    if post is not None:
        problem = post()
        if problem:
            key, msg = problem
            raise ConfigError(f"{path}: [{section}].{key}: {msg}")


# --- checks across sections ----------------------------------------------------------------

def plant_modes(plant, K_s_factor=1.0, m_jc_factor=1.0, B_eq_extra=0.0, B_eqjc_extra=0.0):
    """Eigenvalues (rad/s) of the linearized plant, ``x' = A x + B u``: the columns of ``A``
    are :func:`state_derivative` of the unit states at 0 V (the equations are linear and
    vanish at rest). The factors and extra damping describe the twin's mismatch and its
    linearized Coulomb friction."""
    import numpy as np

    p = dataclasses.replace(plant, K_s=plant.K_s * K_s_factor, m_jc=plant.m_jc * m_jc_factor,
                            B_eq=plant.B_eq + B_eq_extra, B_eqjc=plant.B_eqjc + B_eqjc_extra)
    with np.errstate(all="ignore"):  # a plant beyond the double range is refused by its modes, silently
        A = np.array([state_derivative(*np.eye(4)[i], 0.0, p) for i in range(4)], dtype=float).T
        if not np.all(np.isfinite(A)):
            return np.full(4, np.inf + 0j)
        return np.linalg.eigvals(A)


# RK4 on x' = lambda x is stable up to |lambda h| = 2.8 and accurate to about 2 % per step at
# |lambda h| = 1: the simulated plant keeps |lambda h| <= 1 for every mode.
RK4_MAX_LAMBDA_H = 1.0


def _check_plant_modes(s: dict, path: str) -> None:
    """The plant (nominal and as the twin simulates it) must be sampled above its fastest
    oscillation (Nyquist) and be integrated stably and accurately by RK4 at T_s / substeps."""
    plant, tw = s["plant"], s["twin"]
    variants = [("", plant_modes(plant))]
    twin = plant_modes(plant, tw.mismatch_K_s, tw.mismatch_m_jc,
                       plant.B_eq * (tw.mismatch_B_eq - 1) + tw.coulomb_c / tw.coulomb_velocity,
                       plant.B_eqjc * (tw.mismatch_B_eqjc - 1) + tw.coulomb_jc / tw.coulomb_velocity)
    variants.append((" (as the [twin] simulates it: mismatch and Coulomb friction slope)", twin))
    _check_modes(plant, s["sampling"], variants, path)


def check_simulated_plant(plant, sampling, where: str, what: str, coulomb=(0.0, 0.0),
                          coulomb_velocity: float = 1.0) -> None:
    """The plausibility check of a config's plant applied to a plant another input simulates
    (a scenario's mismatched plant, ``what`` saying so in the errors): every parameter within
    the bounds of ``[plant]``, and the modes, with the slope of the Coulomb friction
    ``coulomb`` (N, cart and joint cart) linearized, sampled and integrated as
    :func:`_check_plant_modes` requires. :class:`ConfigError` naming ``where``."""
    for f in dataclasses.fields(plant):
        v = getattr(plant, f.name)
        problem = f.metadata["check"](v)
        if problem:
            raise ConfigError(f"{where}: [plant].{f.name} {what} = {v!r}: {problem}")
    lam = plant_modes(plant, B_eq_extra=coulomb[0] / coulomb_velocity, B_eqjc_extra=coulomb[1] / coulomb_velocity)
    _check_modes(plant, sampling, [(f" {what}", lam)], where)


def _check_modes(plant, smp, variants, path: str) -> None:
    import numpy as np

    T_s = 1.0 / smp.sample_rate
    h = T_s / smp.rk4_substeps
    for what, lam in variants:
        if not np.all(np.isfinite(lam)):
            raise ConfigError(f"{path}: [plant]{what}: its modes are beyond the double range (no plant "
                              f"the sampled loop or RK4 can follow)")
        osc = float(max(abs(lam.imag)))
        if osc >= math.pi / T_s:
            raise ConfigError(
                f"{path}: [plant].K_s = {plant.K_s!r}: the spring mode{what}, {osc / (2 * math.pi):.4g} Hz "
                f"with m_jc = {plant.m_jc:g} kg and J_eq = {plant.J_eq:.4g} kg, is above the Nyquist "
                f"frequency {smp.sample_rate / 2:g} Hz of [sampling].sample_rate: no sampled loop controls it")
        fast = float(max(abs(lam)))
        if fast * h > RK4_MAX_LAMBDA_H:
            need = math.ceil(fast * T_s / RK4_MAX_LAMBDA_H)
            raise ConfigError(
                f"{path}: [sampling].rk4_substeps = {smp.rk4_substeps}: the plant's fastest mode{what}, "
                f"{fast:.4g} rad/s, needs |lambda| T_s / rk4_substeps <= {RK4_MAX_LAMBDA_H:g} for RK4 "
                f"(stable and accurate): {need} substeps at least")


def run_budget_problem(sample_rate: float, substeps: int, duration: float):
    """Why a run of ``duration`` s would exceed the memory or time budget, or ``None``."""
    samples = duration * sample_rate
    if samples < 2:
        return f"shorter than two samples of {1.0 / sample_rate:g} s"
    if samples > MAX_SAMPLES:
        return (f"{samples:.4g} samples at {sample_rate:g} Hz exceed the budget of {MAX_SAMPLES:.4g} "
                f"(memory of the results)")
    if samples * substeps > MAX_PLANT_STEPS:
        return (f"{samples:.4g} samples x {substeps} RK4 substeps exceed the budget of "
                f"{MAX_PLANT_STEPS:.4g} plant steps (run time)")
    return None


def _check_config(s: dict, path: str) -> None:
    """Checks that involve more than one value (after each section passed its own)."""
    hw, lim, smp, vf, ref = s["hardware"], s["limits"], s["sampling"], s["velocity_filter"], s["reference"]
    if hw.dac_range < lim.voltage_limit:
        raise ConfigError(f"{path}: [limits].voltage_limit: exceeds [hardware].dac_range")
    rig = s["rig"]
    if lim.voltage_limit > rig.dac_range * rig.amplifier_gain:
        raise ConfigError(f"{path}: [limits].voltage_limit: {lim.voltage_limit:g} V exceeds what the board's "
                          f"+/-{rig.dac_range:g} V DAC gives through [rig].amplifier_gain = {rig.amplifier_gain:g}")
    if vf.cutoff_hz >= smp.sample_rate / 2:
        raise ConfigError(f"{path}: [velocity_filter].cutoff_hz = {vf.cutoff_hz!r}: at or above half of "
                          f"[sampling].sample_rate ({smp.sample_rate / 2:g} Hz): Tustin cannot place it")
    if ref.amplitude + abs(ref.offset) > lim.position_limit:
        raise ConfigError(f"{path}: [reference].amplitude = {ref.amplitude!r}: amplitude + |offset| = "
                          f"{ref.amplitude + abs(ref.offset):g} m leaves [limits].position_limit "
                          f"({lim.position_limit:g} m)")
    if s["lqr"].design == "delay" and not s["lqr"].discrete:
        raise ConfigError(f"{path}: [lqr].design = \"delay\": needs discrete = true (the delay is one sample)")
    problem = run_budget_problem(smp.sample_rate, smp.rk4_substeps, ref.duration)
    if problem:
        raise ConfigError(f"{path}: [reference].duration = {ref.duration!r}: {problem}")
    _check_plant_modes(s, path)


def check_run(cfg: Config, duration=None, frequency=None, amplitude=None) -> None:
    """Check command-line overrides of the reference (``--duration``, ``--frequency``,
    ``--amplitude``) with the config's bounds and budgets; :class:`ConfigError` names the
    option. ``None``: not given."""
    given = {"duration": duration, "frequency": frequency, "amplitude": amplitude}
    for key, value in given.items():
        if value is None:
            continue
        try:
            cfg.replace("reference", **{key: value})
        except ConfigError as exc:
            why = str(exc).split(": ", 2)[-1]
            raise ConfigError(f"--{key} {exact(value)}: {why}") from None


def exact(v: float) -> str:
    """A number as short as ``:g`` writes it when that is the same number, else ``repr`` (all
    the digits): an error about ``--amplitude 0.3000001`` must not call it 0.3."""
    short = f"{v:g}"
    return short if float(short) == v else repr(float(v))


def build_section(section: str, cls: type, table, path: str):
    """One validated section ``cls`` from a TOML table (every key known, none missing, each
    value of its type and within its bounds); errors name ``path`` and ``[section].key``."""
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: [{section}]: expected a table")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in table:
        if key not in fields:
            raise ConfigError(f"{path}: [{section}].{key}: unknown key")
    derived, by = {}, getattr(cls, "DERIVED_BY", None)
    if by is not None:
        if by not in table:  # before the keys it decides about
            raise ConfigError(f"{path}: [{section}].{by}: missing key")
        mode = _coerce(f"{path}: [{section}].{by}", table[by], hints[by], fields[by].metadata)
        derived = _derived_keys(cls, mode)
    values = {}
    for name, f in fields.items():
        if name in derived:
            if name in table:
                raise ConfigError(f"{path}: [{section}].{name}: computed from {derived[name][0]} ({by} = "
                                  f"\"{mode}\"): remove the line, or set {by} = \"free\" to give it")
            continue
        if name not in table:
            raise ConfigError(f"{path}: [{section}].{name}: missing key")
        values[name] = _coerce(f"{path}: [{section}].{name}", table[name], hints[name], f.metadata)
    for name, (src, rule) in derived.items():
        values[name] = rule(values[src])
    obj = cls(**values)
    _check_dataclass(section, obj, path)
    return obj


def parse_toml(text: str, path: str = "<string>") -> dict:
    """The tables of TOML ``text``; :class:`ConfigError` (one line) when it is not TOML."""
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise ConfigError(f"{path}: not valid TOML: arrays or tables nested too deep") from None
    except ValueError as exc:  # TOMLDecodeError, or Python's limit of 4300 digits of an integer
        if not isinstance(exc, tomllib.TOMLDecodeError) and "integer string conversion" in str(exc):
            raise ConfigError(f"{path}: not valid TOML: an integer of more than "
                              f"{sys.get_int_max_str_digits()} digits") from None
        raise ConfigError(f"{path}: not valid TOML: {_one_line(exc)}") from None


def parse_config(text: str, path: str = "<string>") -> Config:
    data = parse_toml(text, path)
    for name in data:
        if name not in SECTIONS:
            raise ConfigError(f"{path}: [{name}]: unknown section")
    sections = {}
    for name, cls in SECTIONS.items():
        if name not in data and name in OPTIONAL_SECTIONS:
            sections[name] = build_section(name, cls, dict(cls.DEFAULTS), path)
            continue
        if name not in data:
            raise ConfigError(f"{path}: [{name}]: missing section")
        sections[name] = build_section(name, cls, data[name], path)
    _check_config(sections, path)
    return Config(path, hashlib.sha256(text.encode()).hexdigest(), sections)


def _one_line(exc) -> str:
    return " ".join(str(exc).split())


MAX_CONFIG_BYTES = 1 << 20  # 1 MiB: the default config is 9 kB


@dataclass(frozen=True)
class GainRules:
    """What the config requires of a law's gains, by gain index (``names``: the law's
    ``param_names``): the interval of the gain's config key (``lo``, ``hi``, ``lo_open``,
    ``hi_open``; ``bounded`` False for a gain that is no config key, such as the LQR and LQI
    state-feedback gains computed from the Bryson budgets), the pairs ``(i, j)`` with
    ``p[i] <= p[j]`` required (``AGDIGains.ORDERED``), and the pairs ``(i, j)`` with ``p[j] =
    p[i]^2 / 4`` required (``[two_loop] damping = "critical"``: :func:`critically_damped`).
    The generated C carries them (``LFJC_<LAW>_P_LO`` ...), and the harness checks a gains
    file against them; ``lfjc run --gains`` checks the TOML with the config's own validation
    first, which also holds the rules no interval states (the state-feedback gains must
    stabilize their design model: ``lfjc.hardware.harness.gains_problem``)."""

    names: tuple
    bounded: tuple
    lo: tuple
    hi: tuple
    lo_open: tuple
    hi_open: tuple
    ordered: tuple
    squared_quarter: tuple


def gain_rules(cfg: Config, names) -> GainRules:
    """:class:`GainRules` of the gains ``names`` under ``cfg`` (a gain is the config key of the
    same name in the first section that has one)."""
    names = tuple(names)
    fields_by_name = {}
    for sec in cfg.sections.values():
        for f in dataclasses.fields(sec):
            fields_by_name.setdefault(f.name, f)
    rows = []
    for n in names:
        iv = fields_by_name[n].metadata.get("interval") if n in fields_by_name else None
        rows.append((True, *map(float, iv[:2]), bool(iv[2]), bool(iv[3])) if iv is not None
                    else (False, 0.0, 0.0, False, False))
    index = {n: i for i, n in enumerate(names)}
    ordered = tuple((index[a], index[b]) for a, b in AGDIGains.ORDERED if a in index and b in index)
    derived = TwoLoopGains.DERIVED.get(getattr(cfg.sections.get("two_loop"), "damping", None), {})
    squared = tuple((index[src], index[dst]) for dst, (src, rule) in derived.items()
                    if rule is critically_damped and src in index and dst in index)
    cols = list(zip(*rows)) if rows else [(), (), (), (), ()]
    return GainRules(names, *map(tuple, cols), ordered, squared)


SQUARED_RTOL = 1e-12  # p[j] = p[i]^2 / 4 to this relative tolerance (a file's decimal rounding)


def gain_rules_problem(rules: GainRules, values) -> str | None:
    """Why the gains ``values`` (one per name of ``rules``) break ``rules``, or ``None``: the
    check ``firmware_harness/src/gains.c`` makes of a gains file, in the same order (every
    gain finite, every gain in its interval, the ordered pairs, the squared pairs), with the
    same first broken rule (tests/test_gain_rules.py runs both on the same files)."""
    v = [float(x) for x in values]
    for i, name in enumerate(rules.names):  # every gain finite first (the file's parse)
        if not math.isfinite(v[i]):
            return f"{name} = {v[i]!r}: not a finite number"
    for i, name in enumerate(rules.names):
        if not rules.bounded[i]:
            continue
        lo, hi = rules.lo[i], rules.hi[i]
        if v[i] < lo or (rules.lo_open[i] and v[i] == lo) or v[i] > hi or (rules.hi_open[i] and v[i] == hi):
            return (f"{name} = {v[i]!r}: outside {'(' if rules.lo_open[i] else '['}{lo!r}, {hi!r}"
                    f"{')' if rules.hi_open[i] else ']'}, the config's bounds")
    for i, j in rules.ordered:
        if v[i] > v[j]:
            return f"{rules.names[i]} = {v[i]!r}: must not exceed {rules.names[j]} = {v[j]!r}"
    for i, j in rules.squared_quarter:
        if abs(v[j] - v[i] * v[i] / 4) > SQUARED_RTOL * abs(v[j]):
            return (f"{rules.names[j]} = {v[j]!r}: must be {rules.names[i]}^2/4 = {v[i] * v[i] / 4!r} "
                    f"(damping = \"critical\")")
    return None


def load_config(path: str | Path | None = None) -> Config:
    """Load and validate a configuration file (``None``: ``configs/lfjc_default.toml``).
    Only a regular file of at most ``MAX_CONFIG_BYTES`` is read (not a FIFO, a device or a
    directory)."""
    p = Path(path) if path is not None else DEFAULT_CONFIG
    return parse_config(read_config_text(p), str(p))


def read_toml(path) -> dict:
    """The tables of a TOML file read like a config (:func:`read_config_text`), for the
    overlays (``[twin]``, ``[agdi]``); errors are :class:`ConfigError`, one line."""
    p = Path(path)
    return parse_toml(read_config_text(p, "TOML overlay"), str(p))


def read_config_text(p: Path, what: str = "config file", limit: int = MAX_CONFIG_BYTES) -> str:
    """The text of a config-like file (``what``: its kind, for the errors): a regular file of
    at most ``limit`` bytes (``MAX_CONFIG_BYTES``), UTF-8."""
    import os
    import stat

    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {_one_line(exc.strerror or exc)}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ConfigError(f"{p}: is a directory, expected a {what}")
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f"{p}: not a regular file (a FIFO, device or socket), expected a {what}")
        if st.st_size > limit:
            raise ConfigError(f"{p}: {st.st_size} bytes, more than a {what}'s {limit} bytes")
        with os.fdopen(fd, "rb", closefd=False) as fh:
            raw = fh.read(limit + 1)
        if len(raw) > limit:  # grew while it was read
            raise ConfigError(f"{p}: more than a {what}'s {limit} bytes")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {_one_line(exc.strerror or exc)}") from None
    finally:
        os.close(fd)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: cannot read: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return text


# ---- the [rig] bounds the harness's profile parser checks -----------------------------------
# profile key -> RigParams field whose bounds it takes (firmware_harness/src/rig_profile.c)
RIG_PROFILE_BOUNDS = {"encoder_channels": "encoder_channel_cart", "motor_channel": "motor_channel",
                      "amplifier_gain": "amplifier_gain", "dac_range": "dac_range", "dac_bits": "dac_bits",
                      "estop_line": "estop_line", "estop_active_level": "estop_active_level",
                      "rms_limit": "rms_limit", "rms_window": "rms_window", "braking_margin": "braking_margin"}


def rig_bounds_header() -> str:
    """``lfjc_rig_bounds.h``: the interval of every bounded ``[rig]`` value, as the harness's
    ``--rig`` profile parser checks it, from :class:`RigParams`'s fields (one definition: the
    config refuses what the harness would)."""
    import dataclasses
    fields = {f.name: f for f in dataclasses.fields(RigParams)}
    lines = ["/* Generated by `lfjc codegen` from lfjc.core.config.RigParams: the interval of every bounded",
             " * [rig] value, which firmware_harness/src/rig_profile.c checks a --rig profile against",
             " * (LO, HI, and RANGE as text for its messages). Do not edit: change the config's field. */",
             "#ifndef LFJC_RIG_BOUNDS_H", "#define LFJC_RIG_BOUNDS_H", ""]
    for key, name in RIG_PROFILE_BOUNDS.items():
        lo, hi, lo_open = fields[name].metadata["bounds"]
        if lo_open:
            raise ValueError(f"[rig].{name}: an open bound is not expressed in the profile's checks")
        M = key.upper()
        text = (lambda v: repr(v) if isinstance(v, float) else str(v))
        lines += [f"#define LFJC_RIG_{M}_LO {text(lo)}", f"#define LFJC_RIG_{M}_HI {text(hi)}",
                  f'#define LFJC_RIG_{M}_RANGE "[{lo:g}, {hi:g}]"']
    lines += ["", "#endif /* LFJC_RIG_BOUNDS_H */", ""]
    return "\n".join(lines)
