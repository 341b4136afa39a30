"""The check of every tuned result: the margins of the loop as it runs, on the nominal and on
sampled plants, against the targets of :mod:`lfjc.analysis.margins`."""

from __future__ import annotations

import math
from dataclasses import dataclass

from lfjc.tuning.margin_search import plant_configs, plant_margins, worst_of
from lfjc.tuning.parameterization import TuneError


# --- the check of every tuned result: the margins of the loop as it runs -------------------
#
# Every `lfjc tune` mode checks the config it is about to write (docs/tuning.md, section 10):
# the controller built on that config, in the loop as it runs on the rig (lfjc.analysis.margins
# build_loop with the "rig" sensor path: encoder positions at unity gain, velocities from the
# config's [velocity_filter]; one sample of computation delay; the config's sample rate), around
# the nominal plant and `plants` plants of the +-20 % box (plant_configs: the plants of the
# margin line search and of the robust tuner), against the targets of lfjc.analysis.margins
# (TARGET_DELAY_MARGIN, TARGET_GAIN_MARGIN_DB, TARGET_MODULUS_MARGIN) and closed-loop stability.

CHECK_SENSOR = "rig"
CHECK_DELAY = 1.0   # samples of computation delay: the rig's, as in the margin line search and robust tuner
CHECK_PLANTS = 8    # sampled plants besides the nominal one: the default of --margins and --margin-constraints


def _fmt(v, spec: str = ".4g") -> str:
    if v is None:
        return "n/a"
    return "inf" if v == math.inf else f"{v:{spec}}"


def comment_safe(text: str) -> str:
    """``text`` for one comment line of a written config: control characters (a newline in a
    path) escaped, so that nothing of it can become a TOML line."""
    return "".join(c if c.isprintable() else f"\\x{ord(c):02x}" if ord(c) < 256 else f"\\u{ord(c):04x}"
                   for c in text)


@dataclass
class MarginCheck:
    """The margins of a tuned config's loop as it runs (see the comment above)."""

    controller: str
    sensor: str
    delay: float
    T_s: float
    cutoff_hz: float
    plants: int          # sampled plants besides the nominal one
    seed: int
    per_plant: list      # lfjc.analysis.margins.margins of each loop; [0] the nominal plant
    nominal: dict        # worst_of(per_plant[:1])
    worst: dict          # worst_of(per_plant)

    @property
    def met(self) -> bool:
        return bool(self.worst["met"])

    def _where(self, key: str, largest: bool = False) -> str:
        vals = [(m[key], i) for i, m in enumerate(self.per_plant) if m[key] is not None]
        i = (max if largest else min)(vals)[1]
        return "nominal plant" if i == 0 else f"sampled plant {i} of {self.plants}"

    @property
    def misses(self) -> list:
        """One phrase per missed target: the target, the worst value, the plant where it is."""
        from lfjc.analysis.margins import TARGET_DELAY_MARGIN, TARGET_GAIN_MARGIN_DB, TARGET_MODULUS_MARGIN
        w, out = self.worst, []
        if not w["stable"]:
            out.append(f"closed loop unstable, spectral radius {w['spectral_radius']:.6g} >= 1 "
                       f"({self._where('spectral_radius', largest=True)})")
        else:
            if w["delay_margin_samples"] < TARGET_DELAY_MARGIN:
                out.append(f"delay margin {w['delay_margin_samples']:.4g} samples < {TARGET_DELAY_MARGIN:g} "
                           f"({self._where('delay_margin_samples')})")
            for key, name in (("gain_margin_up_db", "gain margin up"), ("gain_margin_down_db", "gain margin down")):
                if w[key] < TARGET_GAIN_MARGIN_DB:
                    out.append(f"{name} {w[key]:.4g} dB < {TARGET_GAIN_MARGIN_DB:g} dB ({self._where(key)})")
        if w["modulus_margin"] < TARGET_MODULUS_MARGIN:
            out.append(f"modulus margin {w['modulus_margin']:.4g} < {TARGET_MODULUS_MARGIN:g} "
                       f"({self._where('modulus_margin')})")
        return out

    def _plants_text(self) -> str:
        if not self.plants:
            return "nominal plant only"
        return f"nominal and {self.plants} sampled plant{'s' if self.plants > 1 else ''}"

    def table(self) -> list:
        """The margins as lines of text: nominal plant, worst plant, targets, verdict."""
        from lfjc.analysis.margins import TARGET_DELAY_MARGIN, TARGET_GAIN_MARGIN_DB, TARGET_MODULUS_MARGIN
        n = self.plants + 1
        box = f" of the +-20 % box (seed {self.seed})" if self.plants else ""
        loop = (f"rig loop (encoder positions, velocity filter {self.cutoff_hz:g} Hz)" if self.sensor == "rig"
                else f"{self.sensor} loop")
        delay = f"{self.delay:g} sample{'s' if self.delay != 1 else ''} of delay"
        lines = [f"margin check: {self.controller}, {loop}, {delay}, T_s = {self.T_s * 1e3:g} ms; "
                 f"{self._plants_text()}{box}",
                 f"  {'':<12} {'rho':>9} {'DM (samples)':>13} {'GM up (dB)':>11} {'GM down (dB)':>13} "
                 f"{'modulus':>8}"]
        for label, w in (("nominal", self.nominal), (f"worst of {n}", self.worst)):
            lines.append(f"  {label:<12} {w['spectral_radius']:>9.6f} {_fmt(w['delay_margin_samples']):>13} "
                         f"{_fmt(w['gain_margin_up_db']):>11} {_fmt(w['gain_margin_down_db']):>13} "
                         f"{w['modulus_margin']:>8.4f}")
        lines.append(f"  {'target':<12} {'< 1':>9} {f'>= {TARGET_DELAY_MARGIN:g}':>13} "
                     f"{f'>= {TARGET_GAIN_MARGIN_DB:g}':>11} {f'>= {TARGET_GAIN_MARGIN_DB:g}':>13} "
                     f"{f'>= {TARGET_MODULUS_MARGIN:g}':>8}")
        lines.append("  targets met" if self.met else "  targets NOT met: " + "; ".join(self.misses))
        return lines

    def header_lines(self, allowed: bool = False) -> list:
        """:meth:`table` as comment lines for the written config."""
        out = ["# " + ln for ln in self.table()]
        if not self.met and allowed:
            out.append("# written with --allow-unsafe although the targets are not met")
        return out

    def error(self) -> str:
        """One line: the missed targets."""
        return (f"{self.controller}: the tuned gains miss the margin targets of the {self.sensor} loop "
                f"({self.delay:g} sample{'s' if self.delay != 1 else ''} of delay, {self._plants_text()}): "
                + "; ".join(self.misses))

    def to_json(self) -> dict:
        def finite(d):  # unbounded margins as null, the convention of `lfjc margins --json`
            return {k: (None if isinstance(v, float) and math.isinf(v) else v) for k, v in d.items()}
        from lfjc.analysis.margins import TARGET_DELAY_MARGIN, TARGET_GAIN_MARGIN_DB, TARGET_MODULUS_MARGIN
        return {"sensor": self.sensor, "delay_samples": self.delay, "T_s": self.T_s, "plants": self.plants + 1,
                "seed": self.seed, "nominal": finite(self.nominal), "worst": finite(self.worst), "met": self.met,
                "misses": self.misses,
                "targets": {"spectral_radius_lt": 1.0, "delay_margin_samples_ge": TARGET_DELAY_MARGIN,
                            "gain_margin_db_ge": TARGET_GAIN_MARGIN_DB, "modulus_margin_ge": TARGET_MODULUS_MARGIN}}


def margin_check(cfg, controller: str, plants: int = CHECK_PLANTS, seed: int = 0,
                 sensor: str = CHECK_SENSOR, delay: float = CHECK_DELAY) -> MarginCheck:
    """The margins of the loop of ``controller`` built on ``cfg`` as it runs (``sensor`` path,
    ``delay`` samples, the config's rate) on the nominal plant and ``plants`` plants of the
    +-20 % box drawn with ``seed`` (:func:`plant_configs`)."""
    if plants < 0:
        raise TuneError(f"the margin check needs >= 0 sampled plants, got {plants}")
    per = plant_margins(cfg, controller, plant_configs(cfg, plants, seed), sensor, delay)
    return MarginCheck(controller, sensor, float(delay), cfg.sampling.T_s, cfg.velocity_filter.cutoff_hz,
                       plants, seed, per, worst_of(per[:1]), worst_of(per))


def insert_header(text: str, lines: list) -> str:
    """``text`` (a config) with the comment ``lines`` after its leading comment lines."""
    rows = text.split("\n")
    k = 0
    while k < len(rows) and rows[k].startswith("#"):
        k += 1
    return "\n".join(rows[:k] + [comment_safe(ln) for ln in lines] + rows[k:])
