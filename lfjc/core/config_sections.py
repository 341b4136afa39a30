"""The config's sections as frozen, typed dataclasses (one per TOML section), the field helpers
that give each field its unit, check and documentation, and the equations of motion the
plausibility checks use. :mod:`lfjc.core.config` loads, validates and writes them."""

from __future__ import annotations

import typing
from dataclasses import dataclass, field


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
