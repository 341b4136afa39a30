"""Which gain matters, and which plant parameter hurts: normalized ITAE sensitivities.

For a metric ``M`` (ITAE of x_c, ITAE of x_jc) and a parameter ``q`` (a gain of the law or a
plant parameter of the simulated plant, the controller's model held at the config), the
normalized sensitivity is the elasticity

    S = (dM / dq) (q / M)        percent change of ITAE per percent change of q,

from the exact reverse-mode derivative of the differentiable closed loop
(:mod:`lfjc.sim.diffsim`). A gain whose value is 0 has S = 0 by definition; its absolute
derivative is reported alongside. For the plant parameters the ITAE change when the plant
value is moved by +/-20 % (the twin's uncertainty box) is also *simulated*, so the local
slope can be compared with the finite effect.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfjc.derive import build_controller
from lfjc.sim.diffsim import DiffSim
from lfjc.model import PARAM_NAMES
from lfjc.sim.twin import UNCERTAINTY
from lfjc.tuning.parameterization import UNCERTAIN_PARAMS


@dataclass
class SensitivityRow:
    name: str
    kind: str            # "gain" or "plant"
    value: float
    d_itae_xc: float     # dITAE_xc / dq, m s^2 per unit of q
    d_itae_xjc: float
    s_xc: float          # normalized (elasticity), -
    s_xjc: float
    uncertain: bool = False
    itae_xjc_minus: float | None = None   # ITAE_xjc simulated with q * (1 - UNCERTAINTY)
    itae_xjc_plus: float | None = None

    @property
    def rank_key(self) -> float:
        return max(abs(self.s_xc), abs(self.s_xjc))


def sensitivities(cfg, controller: str, reference: str, duration: float | None = None,
                  backend: str | None = None, path: str = "ideal"):
    """``(base_metrics, rows)``: the metrics at the config and the rows ranked by the
    larger of the two normalized sensitivities (gains and plant parameters together)."""
    law = build_controller(controller, cfg)
    ds = DiffSim(cfg, law, duration, backend, path)
    base = ds.evaluate(reference)
    (i_xc, i_xjc), dp, dth = ds.jacobian(reference)

    def norm(d, q, m):
        return float(d * q / m) if m != 0 else float("nan")

    rows = []
    for j, name in enumerate(law.param_names):
        q = float(law.p[j])
        rows.append(SensitivityRow(name, "gain", q, float(dp[0, j]), float(dp[1, j]),
                                   norm(dp[0, j], q, i_xc), norm(dp[1, j], q, i_xjc)))
    for j, name in enumerate(PARAM_NAMES):
        q = float(ds.theta[j])
        row = SensitivityRow(name, "plant", q, float(dth[0, j]), float(dth[1, j]),
                             norm(dth[0, j], q, i_xc), norm(dth[1, j], q, i_xjc),
                             uncertain=name in UNCERTAIN_PARAMS)
        finite = []
        for f in (1 - UNCERTAINTY, 1 + UNCERTAINTY):
            th = ds.theta.copy()
            th[j] *= f
            finite.append(ds.evaluate(reference, theta=th)["itae_xjc"])
        row.itae_xjc_minus, row.itae_xjc_plus = finite
        rows.append(row)
    rows.sort(key=lambda r: -r.rank_key if np.isfinite(r.rank_key) else 0.0)
    info = {"controller": controller, "reference": reference, "T": ds.duration,
            "itae_xc": base["itae_xc"], "itae_xjc": base["itae_xjc"], "peak_u": base["peak_u"],
            "units": {"itae": "m s^2", "T": "s", "sensitivity": "% ITAE per % parameter"},
            "derivatives": "reverse-mode AD through the compiled closed loop"
                           if ds.backend == "compiled" else "reverse-mode AD (CasADi VM)",
            "path": path, "uncertainty": UNCERTAINTY}
    return info, rows


def format_table(info: dict, rows) -> str:
    lines = [f"{info['controller']} on the {info['reference']} wave, T = {info['T']:g} s, {info['path']} path: "
             f"ITAE x_c = {info['itae_xc']:.6g} m s^2, ITAE x_jc = {info['itae_xjc']:.6g} m s^2",
             "normalized sensitivity S = (dITAE/dq)(q/ITAE), % per %; ranked by max |S|; "
             f"plant rows: ITAE x_jc simulated at q x (1 -/+ {info['uncertainty']:g}); * = uncertain",
             f"{'rank':>4} {'parameter':<24} {'kind':<5} {'value':>11} {'S x_c':>9} {'S x_jc':>9}"
             f" {'dITAE_xjc/dq':>13} {'ITAE_xjc -':>11} {'ITAE_xjc +':>11}"]
    for k, r in enumerate(rows, 1):
        fin = ("" if r.itae_xjc_minus is None
               else f" {r.itae_xjc_minus:11.5g} {r.itae_xjc_plus:11.5g}")
        name = r.name + (" *" if r.uncertain else "")
        lines.append(f"{k:>4} {name:<24} {r.kind:<5} {r.value:>11.4g} {r.s_xc:>9.3g} {r.s_xjc:>9.3g}"
                     f" {r.d_itae_xjc:>13.4g}{fin}")
    return "\n".join(lines)


def to_json(info: dict, rows) -> dict:
    out = dict(info)
    out["rows"] = [dict(rank=k, name=r.name, kind=r.kind, value=r.value, d_itae_xc=r.d_itae_xc,
                        d_itae_xjc=r.d_itae_xjc, s_xc=r.s_xc, s_xjc=r.s_xjc, uncertain=r.uncertain,
                        itae_xjc_minus=r.itae_xjc_minus, itae_xjc_plus=r.itae_xjc_plus)
                   for k, r in enumerate(rows, 1)]
    return out
