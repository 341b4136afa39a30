"""An IPOPT iteration callback for CasADi's ``nlpsol`` (option ``iteration_callback``).

:class:`IterationCallback` receives the solver's outputs after every iteration and hands
them to :meth:`IterationCallback.iteration` as ``{name: DM}`` (``x``, ``f``, ``g``,
``lam_x``, ``lam_g``, ``lam_p``); subclasses keep what they need (the best feasible iterate
of ``lfjc tune``) or report progress (``lfjc identify``).
"""

from __future__ import annotations

import casadi as ca


class IterationCallback(ca.Callback):
    def __init__(self, nx: int, ng: int, name: str):
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.k = -1  # IPOPT reports its starting point as iteration 0
        self.construct(name, {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def iteration(self, d: dict) -> None:
        """Called with the solver's outputs after iteration ``self.k``."""

    def eval(self, arg):
        self.k += 1
        self.iteration(dict(zip(ca.nlpsol_out(), arg)))
        return [0]
