"""Plant scenarios: what the simulated loop adds to the nominal one, read from TOML.

A scenario names the sensor path, the computation delay, friction, parameter mismatch and
disturbances of a simulated run; every simulator of the project (``lfjc simulate``, the twin,
Monte Carlo, the tuner) takes one. The files live in ``configs/scenarios/``::

    [scenario]
    name = "cart_force_step"          # required
    description = "1 N on the cart from t = 3 s"

    [sensor]                          # all optional (defaults: ideal, no noise)
    path = "rig"                      # "ideal" (true state) or "rig" (encoder positions,
                                      #  filtered-derivative velocities)
    quantization = true               # encoder counts and the DAC step ([hardware]); rig only
    noise_std = 1.0e-5                # m, white Gaussian noise on both positions; rig only
    noise_seed = 1

    [delay]
    samples = 1.0                     # computation delay, 0 <= samples <= 2, fractions allowed

    [friction]
    coulomb_c = 0.5                   # N, smooth Coulomb friction on the cart
    coulomb_jc = 0.1                  # N, on the joint cart
    coulomb_velocity = 0.002          # m/s, smooth sign v / sqrt(v^2 + this^2)
    viscous_c = 0.0                   # N s/m added to B_eq of the simulated plant
    viscous_jc = 0.0                  # N s/m added to B_eqjc

    [mismatch]                        # simulated / config value, any plant parameter
    K_s = 1.2

    [[disturbance]]                   # any number of these, summed per kind
    kind = "cart_force"               # "cart_force" (N), "joint_force" (N), "voltage" (V)
    shape = "step"                    # "step", "ramp" (0 at time, amplitude at time + duration,
                                      #  then held) or "pulse" (amplitude for duration)
    amplitude = 1.0
    time = 3.0                        # s
    duration = 0.0                    # s (ramp and pulse: > 0)

Errors are :class:`lfjc.core.config.ConfigError` with one line ``FILE: [section].key: problem``.
The controllers always keep the config's values; a scenario changes the simulated plant,
sensor and actuator only. ``[twin]`` of a config is the scenario :meth:`Scenario.from_twin`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfjc.core import project
from lfjc.core.config import ConfigError, parse_toml, read_config_text, shown
from lfjc.model.delay import MAX_DELAY
from lfjc.model.disturbance import SHAPES as DISTURBANCE_SHAPES
from lfjc.model.disturbance import shape_samples

SCENARIO_DIR = project.project_or_packaged("configs") / "scenarios"
SENSOR_PATHS = ("ideal", "rig")
DISTURBANCE_KINDS = ("cart_force", "joint_force", "voltage")  # columns of the disturbance input


@dataclass(frozen=True)
class Disturbance:
    kind: str          # DISTURBANCE_KINDS
    shape: str         # DISTURBANCE_SHAPES
    amplitude: float   # N or V
    time: float        # s
    duration: float = 0.0  # s

    def samples(self, t: np.ndarray) -> np.ndarray:
        """The signal at the sample instants ``t`` (held over each sample): the shape of
        :mod:`lfjc.model.disturbance`, the one the virtual cart's generated C computes."""
        t = np.asarray(t, float)
        return shape_samples(self.shape, t, self.amplitude, self.time, self.duration).reshape(t.shape)


@dataclass(frozen=True)
class Scenario:
    """One plant scenario (see the module doc); ``path`` and ``sha256`` identify its file."""

    name: str
    description: str = ""
    sensor: str = "ideal"
    quantization: bool = False
    noise_std: float = 0.0
    noise_seed: int = 0
    delay: float = 0.0
    coulomb_c: float = 0.0
    coulomb_jc: float = 0.0
    coulomb_velocity: float = 0.002
    viscous_c: float = 0.0
    viscous_jc: float = 0.0
    mismatch: tuple = ()             # ((parameter, factor), ...)
    disturbances: tuple = ()         # (Disturbance, ...)
    path: str = ""
    sha256: str = ""

    @property
    def friction(self) -> bool:
        """Whether the plant carries Coulomb terms (a Coulomb force > 0)."""
        return self.coulomb_c > 0 or self.coulomb_jc > 0

    @property
    def has_disturbance(self) -> bool:
        return len(self.disturbances) > 0

    def factor(self, name: str) -> float:
        return dict(self.mismatch).get(name, 1.0)

    def replace(self, **changes) -> "Scenario":
        return dataclasses.replace(self, **changes)

    def plant_theta(self, cfg, extra_factors=None) -> np.ndarray:
        """The simulated plant ``[theta(13) ordered like PARAM_NAMES, coulomb_c, coulomb_jc]``:
        config values times the mismatch factors (times ``extra_factors[name]`` where given),
        ``viscous_*`` added to ``B_eq`` / ``B_eqjc``."""
        from lfjc.model import PARAM_NAMES, param_vector
        theta = param_vector(cfg)
        extra = extra_factors or {}
        for i, n in enumerate(PARAM_NAMES):
            f = self.factor(n)
            if n in extra:
                f = f * extra[n]
            theta[i] *= f
        theta[PARAM_NAMES.index("B_eq")] += self.viscous_c
        theta[PARAM_NAMES.index("B_eqjc")] += self.viscous_jc
        return np.concatenate([theta, [self.coulomb_c, self.coulomb_jc]])

    def disturbance_samples(self, t: np.ndarray) -> np.ndarray:
        """``(N, 3)``: cart force (N), joint-cart force (N), voltage offset (V) at ``t``."""
        out = np.zeros((np.asarray(t).size, len(DISTURBANCE_KINDS)))
        for d in self.disturbances:
            out[:, DISTURBANCE_KINDS.index(d.kind)] += d.samples(t)
        return out

    def metadata(self) -> dict:
        """What a simulated log records about its scenario."""
        return {"name": self.name, "path": self.path, "sha256": self.sha256}

    def summary(self) -> str:
        """One line for tables: the non-default parts."""
        parts = [f"sensor {self.sensor}"]
        if self.quantization:
            parts.append("quantization")
        if self.noise_std:
            parts.append(f"noise {self.noise_std:g} m")
        parts.append(f"delay {self.delay:g} samples")
        if self.friction:
            parts.append(f"Coulomb {self.coulomb_c:g} N / {self.coulomb_jc:g} N")
        if self.viscous_c or self.viscous_jc:
            parts.append(f"viscous +{self.viscous_c:g} / +{self.viscous_jc:g} N s/m")
        for n, f in self.mismatch:
            if f != 1.0:
                parts.append(f"{n} x{f:g}")
        for d in self.disturbances:
            parts.append(f"{d.kind} {d.shape} {d.amplitude:g} at {d.time:g} s")
        return ", ".join(parts)

    @classmethod
    def from_twin(cls, cfg) -> "Scenario":
        """The scenario of a config's ``[twin]`` section (rig sensor path, delay 0 or 1)."""
        tw = cfg.twin
        return cls(name="twin", description=f"[twin] of {cfg.path}", sensor="rig",
                   quantization=tw.quantization, noise_std=tw.noise_std, noise_seed=tw.noise_seed,
                   delay=1.0 if tw.computation_delay else 0.0, coulomb_c=tw.coulomb_c,
                   coulomb_jc=tw.coulomb_jc, coulomb_velocity=tw.coulomb_velocity,
                   mismatch=tuple((n, getattr(tw, f"mismatch_{n}")) for n in ("K_s", "m_jc", "B_eq", "B_eqjc")),
                   path=str(cfg.path), sha256=cfg.sha256)


# --- loading ---------------------------------------------------------------------------------

# What the harness's scenario reader takes (firmware_harness/src/scenario.c, scenario.h): a
# name of at most 63 bytes, at most SCN_MAX_DIST disturbances, a noise seed of at most 4e9.
# A scenario is checked against these when it is read, so that ``lfjc run --scenario`` never
# hands the harness a file it refuses.
HARNESS_NAME_BYTES = 63
HARNESS_MAX_DISTURBANCES = 32
HARNESS_MAX_SEED = 4_000_000_000


def _twin_bounds(key):
    """``(lo, hi, lo_open)`` of ``[twin].key``: the scenario's friction has the twin's bounds."""
    from lfjc.core.config import TwinParams
    return next(f for f in dataclasses.fields(TwinParams) if f.name == key).metadata["bounds"]


def _num(where, v, lo=None, hi=None, lo_open=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{where}: expected a number, got {shown(v)}")
    try:
        v = float(v)
    except OverflowError:  # a TOML integer beyond the double range
        raise ConfigError(f"{where}: beyond the double range (1.8e308), got {v!r}") from None
    if not math.isfinite(v):
        raise ConfigError(f"{where}: must be finite, got {v!r}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ConfigError(f"{where}: must be {'>' if lo_open else '>='} {lo:g}, got {v!r}")
    if hi is not None and v > hi:
        raise ConfigError(f"{where}: must be <= {hi:g}, got {v!r}")
    return v


def _table(path, data, name, keys):
    t = data.get(name, {})
    if not isinstance(t, dict):
        raise ConfigError(f"{path}: [{name}]: expected a table")
    for k in t:
        if k not in keys:
            raise ConfigError(f"{path}: [{name}].{k}: unknown key (expected one of {', '.join(keys)})")
    return t


def parse_scenario(text: str, path: str = "<string>") -> Scenario:
    """Validate a scenario file's text; :class:`ConfigError` (one line) on any problem."""
    from lfjc.model import PARAM_NAMES
    data = parse_toml(text, path)
    known = ("scenario", "sensor", "delay", "friction", "mismatch", "disturbance")
    for k in data:
        if k not in known:
            raise ConfigError(f"{path}: [{k}]: unknown section (expected one of {', '.join(known)})")
    if "scenario" not in data:
        raise ConfigError(f"{path}: [scenario]: missing section")
    sc = _table(path, data, "scenario", ("name", "description"))
    name = sc.get("name")
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "_-." for c in name):
        raise ConfigError(f"{path}: [scenario].name: expected a non-empty name of letters, digits, "
                          f"'_', '-', '.', got {shown(name)}")
    if len(name.encode()) > HARNESS_NAME_BYTES:
        raise ConfigError(f"{path}: [scenario].name: {len(name.encode())} bytes, more than the "
                          f"{HARNESS_NAME_BYTES} the harness keeps")
    desc = sc.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError(f"{path}: [scenario].description: expected a string, got {shown(desc)}")
    kw = {"name": name, "description": desc}

    se = _table(path, data, "sensor", ("path", "quantization", "noise_std", "noise_seed"))
    sensor = se.get("path", "ideal")
    if sensor not in SENSOR_PATHS:
        raise ConfigError(f"{path}: [sensor].path: must be one of {', '.join(SENSOR_PATHS)}, got {shown(sensor)}")
    kw["sensor"] = sensor
    q = se.get("quantization", False)
    if not isinstance(q, bool):
        raise ConfigError(f"{path}: [sensor].quantization: expected true or false, got {shown(q)}")
    kw["quantization"] = q
    kw["noise_std"] = _num(f"{path}: [sensor].noise_std", se.get("noise_std", 0.0), 0.0, 1e-3)
    seed = se.get("noise_seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= HARNESS_MAX_SEED:
        raise ConfigError(f"{path}: [sensor].noise_seed: expected an integer from 0 to {HARNESS_MAX_SEED} "
                          f"(what the harness reads), got {shown(seed)}")
    kw["noise_seed"] = seed
    if sensor == "ideal" and (q or kw["noise_std"] > 0):
        key = "quantization" if q else "noise_std"
        raise ConfigError(f"{path}: [sensor].{key}: needs path = \"rig\" (the ideal path sees the true state)")

    de = _table(path, data, "delay", ("samples",))
    kw["delay"] = _num(f"{path}: [delay].samples", de.get("samples", 0.0), 0.0, MAX_DELAY)

    fr = _table(path, data, "friction", ("coulomb_c", "coulomb_jc", "coulomb_velocity", "viscous_c", "viscous_jc"))
    for k in ("viscous_c", "viscous_jc"):
        kw[k] = _num(f"{path}: [friction].{k}", fr.get(k, 0.0), 0.0, 100.0)
    for k, default in (("coulomb_c", 0.0), ("coulomb_jc", 0.0), ("coulomb_velocity", 0.002)):
        kw[k] = _num(f"{path}: [friction].{k}", fr.get(k, default), *_twin_bounds(k))

    mm = _table(path, data, "mismatch", PARAM_NAMES)
    kw["mismatch"] = tuple((k, _num(f"{path}: [mismatch].{k}", v, 0.0, 100.0, lo_open=True)) for k, v in mm.items())

    dl = data.get("disturbance", [])
    if not isinstance(dl, list):
        raise ConfigError(f"{path}: [disturbance]: write it as [[disturbance]] (a list of tables)")
    if len(dl) > HARNESS_MAX_DISTURBANCES:
        raise ConfigError(f"{path}: [[disturbance]]: {len(dl)} of them, more than the "
                          f"{HARNESS_MAX_DISTURBANCES} the harness holds")
    dist = []
    for i, d in enumerate(dl):
        where = f"{path}: [[disturbance]] {i + 1}"
        if not isinstance(d, dict):
            raise ConfigError(f"{where}: expected a table")
        keys = ("kind", "shape", "amplitude", "time", "duration")
        for k in d:
            if k not in keys:
                raise ConfigError(f"{where}.{k}: unknown key (expected one of {', '.join(keys)})")
        for k in ("kind", "shape", "amplitude", "time"):
            if k not in d:
                raise ConfigError(f"{where}.{k}: missing key")
        if not isinstance(d["kind"], str) or d["kind"] not in DISTURBANCE_KINDS:
            raise ConfigError(f"{where}.kind: must be one of {', '.join(DISTURBANCE_KINDS)}, got {shown(d['kind'])}")
        if not isinstance(d["shape"], str) or d["shape"] not in DISTURBANCE_SHAPES:
            raise ConfigError(f"{where}.shape: must be one of {', '.join(DISTURBANCE_SHAPES)}, "
                              f"got {shown(d['shape'])}")
        bound = 10.0 if d["kind"] == "voltage" else 100.0
        amp = _num(f"{where}.amplitude", d["amplitude"], -bound, bound)
        t0 = _num(f"{where}.time", d["time"], 0.0, 1e5)
        dur = _num(f"{where}.duration", d.get("duration", 0.0), 0.0, 1e5)
        if d["shape"] != "step" and dur <= 0:
            raise ConfigError(f"{where}.duration: a {d['shape']} needs duration > 0, got {dur!r}")
        dist.append(Disturbance(d["kind"], d["shape"], amp, t0, dur))
    kw["disturbances"] = tuple(dist)
    return Scenario(**kw, path=path, sha256=hashlib.sha256(text.encode()).hexdigest())


def check_scenario(scenario: Scenario, cfg, duration=None) -> None:
    """Refuse a scenario that ``cfg``'s runs cannot simulate meaningfully: its simulated plant
    (the config's values times the mismatch, plus the viscous terms and the slope of the
    Coulomb friction) must pass the config's own plausibility check
    (:func:`lfjc.core.config.check_simulated_plant`: the bounds of ``[plant]``, Nyquist, RK4);
    and, with the run's ``duration`` (s) given, every disturbance must start within the run
    (one starting at or after its end is never applied). :class:`ConfigError`, one line."""
    from lfjc.core.config import PlantParams, check_simulated_plant
    from lfjc.model import PARAM_NAMES

    where = scenario.path or scenario.name
    theta = scenario.plant_theta(cfg)
    plant = PlantParams(**{n: float(v) for n, v in zip(PARAM_NAMES, theta)})
    changed = [n for n, f in scenario.mismatch if f != 1.0]
    what = ("as the scenario simulates it (" + ", ".join(f"[mismatch].{n}" for n in changed) +
            (", viscous friction" if scenario.viscous_c or scenario.viscous_jc else "") + ")")
    check_simulated_plant(plant, cfg.sampling, where, what, (scenario.coulomb_c, scenario.coulomb_jc),
                          scenario.coulomb_velocity)
    if duration is None:
        return
    for i, d in enumerate(scenario.disturbances):
        if d.time >= duration:
            raise ConfigError(f"{where}: [[disturbance]] {i + 1}.time = {d.time!r} s: at or after the end of "
                              f"the {duration:g} s run (it would never be applied)")


def load_scenario(path) -> Scenario:
    """Read and validate a scenario file (a bare name is looked up in ``configs/scenarios/``)."""
    p = Path(path)
    if not p.exists() and p.suffix == "" and (SCENARIO_DIR / f"{p.name}.toml").exists():
        p = SCENARIO_DIR / f"{p.name}.toml"
    # Read like a config: a regular file only (a FIFO would block), size-capped, UTF-8.
    return parse_scenario(read_config_text(p, "scenario file"), str(p))


__all__ = ["Scenario", "Disturbance", "load_scenario", "parse_scenario", "check_scenario", "SCENARIO_DIR",
           "DISTURBANCE_KINDS"]
