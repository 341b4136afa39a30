"""Configuration: TOML on disk, validated once into frozen, typed dataclasses.

Every section of the file is one frozen dataclass (:mod:`lfjc.core.config_sections`, whose
names this module re-exports). Each field carries its unit and a check in its metadata;
:func:`load_config` walks those fields, so adding a parameter means adding one field (and its
line in ``configs/lfjc_default.toml``), nothing else.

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
from dataclasses import dataclass
from pathlib import Path

# Where the default config is (the project's, else the packaged one): lfjc.core.project.
from lfjc.core.project import DEFAULT_CONFIG, WORK_DIR as PROJECT_ROOT  # noqa: F401
from lfjc.core.config_sections import (  # noqa: F401 (re-exported: the sections' home is that module)
    AGDIGains, BOARD_DAC_BITS, ConfigError, HardwareParams, LQIGains, LQRGains, Limits, MAX_DURATION_S,
    MAX_PLANT_STEPS, MAX_SAMPLES, OPTIONAL_SECTIONS, PlantParams, Reference, RigParams, STM32Params,
    Sampling, TwinParams, TwoLoopGains, VelocityFilter, bounded, bounded_int, choice, critically_damped,
    dac_bits_conflict, equivalent_mass, flag, integer, num, state_derivative)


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

    # The sections, typed (one property per name of SECTIONS).
    @property
    def plant(self) -> PlantParams:
        return self.sections["plant"]

    @property
    def hardware(self) -> HardwareParams:
        return self.sections["hardware"]

    @property
    def limits(self) -> Limits:
        return self.sections["limits"]

    @property
    def sampling(self) -> Sampling:
        return self.sections["sampling"]

    @property
    def velocity_filter(self) -> VelocityFilter:
        return self.sections["velocity_filter"]

    @property
    def reference(self) -> Reference:
        return self.sections["reference"]

    @property
    def lqr(self) -> LQRGains:
        return self.sections["lqr"]

    @property
    def lqi(self) -> LQIGains:
        return self.sections["lqi"]

    @property
    def two_loop(self) -> TwoLoopGains:
        return self.sections["two_loop"]

    @property
    def agdi(self) -> AGDIGains:
        return self.sections["agdi"]

    @property
    def twin(self) -> TwinParams:
        return self.sections["twin"]

    @property
    def rig(self) -> RigParams:
        return self.sections["rig"]

    @property
    def stm32(self) -> STM32Params:
        return self.sections["stm32"]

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
