"""Translate a CasADi SX Function into sympy expressions, instruction by instruction.

Used to prove CasADi expressions equal to independent sympy derivations symbolically (not
at sample points) and to render derived laws in LaTeX.
"""

from __future__ import annotations

import casadi as ca
import sympy as sp

_BINARY = {
    ca.OP_ADD: lambda a, b: a + b,
    ca.OP_SUB: lambda a, b: a - b,
    ca.OP_MUL: lambda a, b: a * b,
    ca.OP_DIV: lambda a, b: a / b,
    ca.OP_POW: lambda a, b: a**b,
    ca.OP_CONSTPOW: lambda a, b: a**b,
    ca.OP_FMIN: sp.Min,
    ca.OP_FMAX: sp.Max,
    ca.OP_ATAN2: sp.atan2,
}
_UNARY = {
    ca.OP_NEG: lambda a: -a,
    ca.OP_SQ: lambda a: a**2,
    ca.OP_SQRT: sp.sqrt,
    ca.OP_SIN: sp.sin,
    ca.OP_COS: sp.cos,
    ca.OP_TAN: sp.tan,
    ca.OP_EXP: sp.exp,
    ca.OP_LOG: sp.log,
    ca.OP_FABS: sp.Abs,
    ca.OP_TANH: sp.tanh,
    ca.OP_SIGN: sp.sign,
    ca.OP_INV: lambda a: 1 / a,
    ca.OP_TWICE: lambda a: 2 * a,
    ca.OP_FLOOR: sp.floor,
}


def casadi_to_sympy(fn: ca.Function, inputs):
    """Outputs of the SX Function ``fn`` as lists of sympy expressions.

    ``inputs`` is a list, one entry per input of ``fn``, of sequences of sympy symbols (one
    per element, column-major). Numeric constants are converted with ``sp.nsimplify`` so
    that exact rationals survive the round trip.
    """
    if not fn.is_a("SXFunction"):
        fn = fn.expand()
    work = {}
    outs = [[sp.Integer(0)] * fn.nnz_out(i) for i in range(fn.n_out())]
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        o = fn.instruction_output(k)
        i = fn.instruction_input(k)
        if op == ca.OP_CONST:
            work[o[0]] = sp.nsimplify(fn.instruction_constant(k), rational=True)
        elif op == ca.OP_INPUT:
            work[o[0]] = sp.sympify(inputs[i[0]][i[1]])
        elif op == ca.OP_OUTPUT:
            outs[o[0]][o[1]] = work[i[0]]
        elif op in _BINARY:
            work[o[0]] = _BINARY[op](work[i[0]], work[i[1]])
        elif op in _UNARY:
            work[o[0]] = _UNARY[op](work[i[0]])
        else:
            raise NotImplementedError(f"CasADi operation {op} has no sympy translation")
    return outs
