"""Control laws as CasADi Functions, all in one slot.

Every controller is a :class:`ControllerLaw` whose ``step`` Function has the signature

    step: (y[4], ref[5], z[nz], p[np]) -> (u, z_next[nz], diag[nd])

``y = [x_c, x_jc, v_c, v_jc]`` is what the controller measures (m, m/s), ``ref`` is
``[r, r', r'', r''', r'''']``, ``z`` the controller's own discrete-time state (advanced at
T_s inside the Function), ``p`` its tunable parameters (gains) and ``u`` the voltage command,
clamped to the configured limit. ``init: (y0[4], ref0[5], p[np]) -> z0[nz]`` gives the initial
state. The same Functions are simulated (``lfjc.sim.simulate``) and code-generated (``lfjc.codegen``):
``law.with_constant_gains()`` bakes ``p`` in as constants for the default generated C.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class ControllerLaw:
    name: str
    step: ca.Function
    init: ca.Function
    p: np.ndarray
    diag_names: tuple
    param_names: tuple
    info: dict = field(default_factory=dict)

    @property
    def nz(self) -> int:
        return self.step.size1_in(2)

    @property
    def n_p(self) -> int:
        return self.step.size1_in(3)

    def with_params(self, p) -> "ControllerLaw":
        p = np.asarray(p, float).ravel()
        if p.size != self.n_p:
            raise ValueError(f"{self.name}: expected {self.n_p} parameters, got {p.size}")
        return ControllerLaw(self.name, self.step, self.init, p, self.diag_names,
                             self.param_names, self.info)

    def constant_functions(self):
        """``(init(y0, ref0) -> z0, step(y, ref, z) -> (u, z_next, diag))`` with ``p`` baked in."""
        y = ca.SX.sym("y", 4)
        ref = ca.SX.sym("ref", 5)
        z = ca.SX.sym("z", self.nz)
        p = ca.DM(self.p)
        u, zn, d = self.step(y, ref, z, p)
        step = ca.Function(f"{self.name}_step", [y, ref, z], [u, zn, d],
                           ["y", "ref", "z"], ["u", "z_next", "diag"])
        init = ca.Function(f"{self.name}_init", [y, ref], [self.init(y, ref, p)],
                           ["y0", "ref0"], ["z0"])
        return init, step


from lfjc.derive.cards import CARDS, card  # noqa: E402  (the cards build ControllerLaw)

# Every law, in the cards' order (lfjc.derive.cards: the only list).
CONTROLLERS = tuple(c.name for c in CARDS)
# How tables and figures name each controller.
LABELS = {c.name: c.label for c in CARDS}


def build_controller(name: str, cfg) -> ControllerLaw:
    """Build the named controller (one of :data:`CONTROLLERS`) from a validated config."""
    return card(name).build(cfg)
