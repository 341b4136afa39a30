"""A PD law on the cart position, added through its card alone (tests/test_extra_law.py)."""
import casadi as ca
import numpy as np

from lfjc.derive import ControllerLaw
from lfjc.derive.cards import LawCard


def build_pd(cfg):
    y = ca.SX.sym("y", 4)
    ref = ca.SX.sym("ref", 5)
    z = ca.SX.sym("z", 1)
    p = ca.SX.sym("p", 2)
    e = ref[0] - y[0]
    lim = cfg.limits.voltage_limit
    u = ca.fmin(ca.fmax(p[0] * e + p[1] * (ref[1] - y[2]), -lim), lim)
    step = ca.Function("pd_step", [y, ref, z, p], [u, z, e], ["y", "ref", "z", "p"], ["u", "z_next", "diag"])
    init = ca.Function("pd_init", [y, ref, p], [ca.SX.zeros(1)], ["y0", "ref0", "p"], ["z0"])
    return ControllerLaw("pd", step, init, np.array([60.0, 4.0]), ("e_xc",), ("kp", "kd"))


CARD = LawCard("pd", "PD", dict(color="tab:red", ls="-", marker="x"), "pd_law:build_pd", "pd", (), None, None,
               False)
