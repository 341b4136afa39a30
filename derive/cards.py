"""One card per control law: the only list of laws.

A card says once what the rest of the toolchain needs to know about a law: its name (the
``--controller`` choice, the generated ``lfjc_<name>_*`` symbols and the C controller table
``lfjc_laws.h`` that ``lfjc codegen`` writes from :data:`CARDS`), how tables and figures
show it, which config section holds its gains, how its bandwidth scales (the margin line
search of ``lfjc tune --margins``), which tuners take it, and whether it is one of the
paper's three laws (the comparisons of Tables 1-4). :data:`lfjc.derive.CONTROLLERS`,
:data:`lfjc.derive.LABELS`, the plot styles (:mod:`lfjc.io.plots`), the tuners and the studies
read it.

The contract a law meets (:class:`lfjc.derive.ControllerLaw`):

- ``step: (y[4], ref[5], z[nz], p[np]) -> (u, z_next[nz], diag[nd])`` and
  ``init: (y0[4], ref0[5], p[np]) -> z0[nz]``, CasADi Functions that expand to plain SX
  (no ``if_else`` on the inputs' sparsity, no calls to external or iterative solvers): the
  same graph is simulated, differentiated by the tuners and emitted as C for every target
  (host harness, PIL, STM32, FMU, MEX), and the finite guard wraps it (``lfjc.derive.guard``);
- ``u`` clamped to the config's voltage limit inside ``step``; ``z`` the law's whole memory
  (the harness restarts a law by ``init`` only);
- ``p`` the tunable gains, in ``param_names`` order, with the config's rules for them
  (``lfjc.core.config.gain_rules_problem``), so the runtime-gain variant (``_step_p``) and a
  gains file can change them without a rebuild.

A solver-based law (an MPC) does not fit this contract as it stands: its step would need a
fixed iteration count unrolled into SX (an explicit or fast-gradient MPC does), or a
generated solver (acados, CasADi's ``qrqp`` with code generation) linked beside the step,
with its worst-case time measured on each target (``lfjc pil``) and a fallback when it does
not converge within the sample.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class LawCard:
    name: str
    label: str                  # tables and figures
    style: dict                 # matplotlib colour, line style, marker
    builder: str                # "module:function", function(cfg) -> ControllerLaw
    gain_section: str           # the config section its gains are derived from
    # the margin line search's bandwidth scale s: (section, key, power): key * s**power
    bandwidth: tuple
    tuner: str | None           # lfjc tune's parameterization: "lqr" (the budgets), "two_loop", None
    robust_shape: tuple | None  # lfjc tune --robust: the shape's factor names, None: not taken
    paper: bool                 # one of the paper's laws (Tables 1-4)
    builder_kwargs: tuple = ()  # extra keyword arguments of the builder, as (name, value) pairs

    def build(self, cfg):
        module, func = self.builder.split(":")
        return getattr(importlib.import_module(module), func)(cfg, **dict(self.builder_kwargs))

    def bandwidth_scaled(self, cfg, s: float):
        """``cfg`` with this law's bandwidth scaled by ``s`` (see :attr:`bandwidth`)."""
        by_section: dict = {}
        for section, key, power in self.bandwidth:
            v = getattr(getattr(cfg, section), key)
            for _ in range(abs(power)):   # one rounding per factor: (c2 s) s, budget / s
                v = v * s if power > 0 else v / s
            by_section.setdefault(section, {})[key] = v
        for section, values in by_section.items():
            cfg = cfg.replace(section, **values)
        return cfg


_TWO_LOOP_BANDWIDTH = (("two_loop", "c1", 1), ("two_loop", "c2", 2), ("two_loop", "c3", 1), ("two_loop", "c4", 2))
_LQR_BANDWIDTH = (("lqr", "position_budget", -1), ("lqr", "velocity_budget", -1))

CARDS = (
    LawCard("lqr", "LQR", dict(color="tab:blue", ls="-", marker="o"), "lfjc.derive.lqr:build_lqr", "lqr",
            _LQR_BANDWIDTH, "lqr", ("s", "r"), True),
    LawCard("gdi", "GDI", dict(color="tab:orange", ls="--", marker="s"), "lfjc.derive.agdi:build_two_loop",
            "two_loop", _TWO_LOOP_BANDWIDTH, "two_loop", ("s", "d1", "d2", "wf"), True,
            (("adaptive", False),)),
    LawCard("agdi", "AGDI", dict(color="tab:green", ls="-.", marker="^"), "lfjc.derive.agdi:build_two_loop",
            "two_loop", _TWO_LOOP_BANDWIDTH, "two_loop", ("s", "d1", "d2", "wf"), True,
            (("adaptive", True),)),
    LawCard("lqi", "LQI", dict(color="tab:purple", ls=":", marker="D"), "lfjc.derive.lqi:build_lqi", "lqi",
            _LQR_BANDWIDTH + (("lqi", "integral_budget", -1),), None, None, False),
)

EXTRA_LAWS_ENV = "LFJC_EXTRA_LAWS"


def _extra_cards() -> tuple:
    """Laws outside the package: ``LFJC_EXTRA_LAWS=module:NAME[,module:NAME...]``, each NAME a
    :class:`LawCard` in an importable module, read once when the cards are first imported.
    A card there is a law like the built-in ones (simulate, codegen, the harness, the boards)."""
    import os
    spec = os.environ.get(EXTRA_LAWS_ENV, "").strip()
    out = []
    for item in filter(None, (x.strip() for x in spec.split(","))):
        module, _, name = item.partition(":")
        try:
            c = getattr(importlib.import_module(module), name or "CARD")
        except (ImportError, AttributeError) as exc:
            raise ImportError(f"{EXTRA_LAWS_ENV}: {item}: {exc}") from None
        if not isinstance(c, LawCard):
            raise ImportError(f"{EXTRA_LAWS_ENV}: {item} is not a LawCard")
        if not c.name.isidentifier() or not c.name.islower() or c.name in {x.name for x in CARDS + tuple(out)}:
            raise ImportError(f"{EXTRA_LAWS_ENV}: {item}: the name {c.name!r} must be a new lower-case identifier")
        out.append(c)
    return tuple(out)


CARDS = CARDS + _extra_cards()
BY_NAME = {c.name: c for c in CARDS}
# The paper's three laws, in its order: the comparisons of Tables 1-4 and Figs. 4-9.
PAPER_LAWS = tuple(c.name for c in CARDS if c.paper)
# The two-loop laws (GDI, AGDI): the deviation function's and the prefilter's studies.
TWO_LOOP_LAWS = tuple(c.name for c in CARDS if c.gain_section == "two_loop")


def card(name: str) -> LawCard:
    try:
        return BY_NAME[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; expected one of {', '.join(BY_NAME)}") from None
