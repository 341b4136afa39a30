"""Small dense linear algebra in extended precision, for the numbers emitted as C constants.

The matrices the laws and the velocity filter are designed from (the ZOH's matrix
exponential, Tustin, the discrete and continuous Riccati equations, linear solves) are 2x2
to 7x7. In double precision through LAPACK and BLAS their last bits depend on the kernels
the BLAS library picks for the CPU it runs on (OpenBLAS's DYNAMIC_ARCH: another
``OPENBLAS_CORETYPE`` gives another LQR gain in its 13th digit), so the generated C would
depend on the machine it was generated on. Here the same problems are solved in decimal
floating point at :data:`DPS` significant digits (the standard library's :mod:`decimal`:
every operation is specified to the last digit by the General Decimal Arithmetic standard
and computed with integer arithmetic, so it gives the same digits on every CPU; on these
sizes it is several times faster than mpmath, docs/generated-c-api.md), and each result is
rounded once to the nearest double (:func:`to_double`).

* Deterministic by construction: the inputs are doubles (config values, the CasADi
  linearization, T_s) taken exactly, every operation is decimal's, nothing starts from a
  BLAS result: the matrix exponential by Taylor series with scaling and squaring, inverses
  by Gauss-Jordan with partial pivoting, the discrete Riccati equation by the
  structure-preserving doubling algorithm from ``H_0 = Q``, the continuous one through the
  Cayley transform to a discrete one.
* Correctly rounded in practice: the problems lose far fewer than ``DPS - 17`` digits to
  their conditioning, so the extended result is the exact one to well below half a unit in
  the last place of a double (``tests/test_cpu_independence.py`` solves again at
  :data:`CHECK_DPS` digits and gets the same doubles).
* Structural zeros are exact: an entry at most :data:`ZERO_REL` times the largest magnitude
  of its matrix is what is left of a mathematical zero after rounding at ``DPS`` digits and
  is written as 0.0; an entry between that and :data:`AMBIGUOUS_REL` is neither clearly zero
  nor clearly not, and is refused (ValueError) rather than guessed.

A matrix is a list of rows of :class:`decimal.Decimal`. Every function computes in the
precision of the :func:`precision` block it is called in.
"""

from __future__ import annotations

import decimal
from contextlib import contextmanager
from decimal import Decimal

import numpy as np

DPS = 50          # working precision, significant decimal digits
CHECK_DPS = 80    # the precision the tests solve again at to show the rounding is the exact one's
ZERO_REL = Decimal("1e-30")      # |entry| <= ZERO_REL * max |matrix|: a rounded zero, written as 0.0
AMBIGUOUS_REL = Decimal("1e-20")  # between ZERO_REL and this: refused
MAX_DOUBLING = 200  # doubling steps before the Riccati iteration is declared not converged
MAX_TAYLOR = 400    # terms of the exponential's series (scaled to norm <= 1/2: ~50 are needed)


@contextmanager
def precision(dps: int = DPS):
    """A block in which decimal arithmetic has ``dps`` significant digits, rounding half to
    even, and raises on overflow, division by zero and invalid operations."""
    ctx = decimal.Context(prec=dps, rounding=decimal.ROUND_HALF_EVEN, Emax=999999, Emin=-999999,
                          traps=[decimal.Overflow, decimal.DivisionByZero, decimal.InvalidOperation])
    with decimal.localcontext(ctx):
        yield


def num(v) -> Decimal:
    """A double (or int) as a Decimal, exactly."""
    return Decimal(float(v)) if not isinstance(v, (int, Decimal)) else Decimal(v)


def pi() -> Decimal:
    """pi to the working precision (Machin's formula, ``4 (4 atan(1/5) - atan(1/239))``,
    the series summed in decimal)."""
    prec = decimal.getcontext().prec
    with decimal.localcontext() as c:
        c.prec = prec + 5

        def atan_inv(x: int) -> Decimal:
            x2, term, total, k = x * x, Decimal(1) / x, Decimal(1) / x, 1
            tol = Decimal(10) ** (-(prec + 5))
            while abs(term) > tol:
                term = -term / x2
                total += term / (2 * k + 1)
                k += 1
            return total
        value = 4 * (4 * atan_inv(5) - atan_inv(239))
    return +value  # rounded to the enclosing precision


def mat(a) -> list:
    """A numpy array (at least 2-D after ``np.atleast_2d``) as a matrix, doubles taken exactly."""
    a = np.atleast_2d(np.asarray(a, dtype=float))
    return [[Decimal(float(v)) for v in row] for row in a]


def to_double(M) -> np.ndarray:
    """The matrix ``M`` rounded to the nearest doubles (``float(Decimal)`` converts the exact
    decimal string, correctly rounded), rounded zeros made exact (module docstring)."""
    scale = max((abs(v) for row in M for v in row), default=Decimal(0))
    out = np.zeros((len(M), len(M[0]) if M else 0))
    for i, row in enumerate(M):
        for j, v in enumerate(row):
            if abs(v) <= ZERO_REL * scale:
                continue
            if abs(v) <= AMBIGUOUS_REL * scale:
                raise ValueError(f"entry ({i}, {j}) = {float(v):.3g} is {float(abs(v) / scale):.3g} of its "
                                 "matrix's largest: neither a rounded zero nor clearly not one")
            out[i, j] = float(v)
    return out


def zeros(n: int, m: int) -> list:
    return [[Decimal(0)] * m for _ in range(n)]


def eye(n: int) -> list:
    return [[Decimal(1 if i == j else 0) for j in range(n)] for i in range(n)]


def block(M, rows: slice, cols: slice) -> list:
    return [row[cols] for row in M[rows]]


def put(M, i0: int, j0: int, S) -> None:
    """Write ``S`` into ``M`` at row ``i0``, column ``j0`` (in place)."""
    for i, row in enumerate(S):
        M[i0 + i][j0:j0 + len(row)] = row


def T(M) -> list:
    return [list(c) for c in zip(*M)]


def add(A, B) -> list:
    return [[a + b for a, b in zip(ra, rb)] for ra, rb in zip(A, B)]


def sub(A, B) -> list:
    return [[a - b for a, b in zip(ra, rb)] for ra, rb in zip(A, B)]


def scale(c, A) -> list:
    return [[c * a for a in row] for row in A]


def mul(*Ms) -> list:
    """The product of the matrices, left to right."""
    out = Ms[0]
    for B in Ms[1:]:
        cols = list(zip(*B))
        out = [[sum((a * b for a, b in zip(row, col)), Decimal(0)) for col in cols] for row in out]
    return out


def sym(A) -> list:
    """``(A + A') / 2``."""
    return [[(A[i][j] + A[j][i]) / 2 for j in range(len(A))] for i in range(len(A))]


def max_abs(A) -> Decimal:
    return max(abs(v) for row in A for v in row)


def inverse(A) -> list:
    """``A^-1`` by Gauss-Jordan elimination with partial pivoting."""
    n = len(A)
    W = [list(row) + [Decimal(1 if i == j else 0) for j in range(n)] for i, row in enumerate(A)]
    for k in range(n):
        p = max(range(k, n), key=lambda i: abs(W[i][k]))
        if W[p][k] == 0:
            raise ZeroDivisionError("singular matrix")
        W[k], W[p] = W[p], W[k]
        piv = W[k][k]
        W[k] = [v / piv for v in W[k]]
        for i in range(n):
            if i != k and W[i][k] != 0:
                f = W[i][k]
                W[i] = [a - f * b for a, b in zip(W[i], W[k])]
    return [row[n:] for row in W]


def solve(A, B) -> list:
    """``A^-1 B``."""
    return mul(inverse(A), B)


def expm(M) -> list:
    """``exp(M)``: the Taylor series of ``M / 2^s`` (``s`` so that its largest absolute row sum
    is at most 1/2) summed until a term is below the working precision, squared ``s`` times."""
    n = len(M)
    norm = max(sum(abs(v) for v in row) for row in M)
    s = 0
    while norm > Decimal("0.5"):
        norm /= 2
        s += 1
    X = scale(Decimal(1) / Decimal(2) ** s, M)
    E, term = eye(n), eye(n)
    tol = Decimal(10) ** (-(decimal.getcontext().prec + 2))
    for k in range(1, MAX_TAYLOR):
        term = scale(Decimal(1) / k, mul(term, X))
        E = add(E, term)
        if max_abs(term) <= tol * max_abs(E):
            break
    else:
        raise ArithmeticError("matrix exponential: the series did not converge")
    for _ in range(s):
        E = mul(E, E)
    return E


def zoh(A, B, T_s: Decimal):
    """``(Ad, Bd)`` of the zero-order hold: the blocks of ``expm([[A, B], [0, 0]] T_s)``."""
    n, m = len(A), len(B[0])
    M = zeros(n + m, n + m)
    put(M, 0, 0, scale(T_s, A))
    put(M, 0, n, scale(T_s, B))
    E = expm(M)
    return block(E, slice(0, n), slice(0, n)), block(E, slice(0, n), slice(n, n + m))


def tustin(A, B, C, D, T_s: Decimal):
    """``(Ad, Bd, Cd, Dd)`` by the bilinear transform, the formulas of
    ``scipy.signal.cont2discrete(..., method="bilinear")``:
    ``Ad = M^-1 (I + A T/2)``, ``Bd = M^-1 B T``, ``Cd = C M^-1``, ``Dd = D + C Bd / 2``,
    ``M = I - A T/2``."""
    n = len(A)
    h = T_s / 2
    Minv = inverse(sub(eye(n), scale(h, A)))
    Ad = mul(Minv, add(eye(n), scale(h, A)))
    Bd = mul(Minv, scale(T_s, B))
    Cd = mul(C, Minv)
    Dd = add(D, scale(Decimal("0.5"), mul(C, Bd)))
    return Ad, Bd, Cd, Dd


def dare(A, B, Q, R) -> list:
    """The stabilizing solution P of ``P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q`` by the
    structure-preserving doubling algorithm (Chu, Fan and Lin, 2005):
    ``A_0 = A, G_0 = B R^-1 B', H_0 = Q``, ``W = I + G_k H_k``,
    ``A_{k+1} = A_k W^-1 A_k``, ``G_{k+1} = G_k + A_k W^-1 G_k A_k'``,
    ``H_{k+1} = H_k + A_k' H_k W^-1 A_k`` -> P, quadratically once ``A_k`` shrinks."""
    n = len(A)
    Ak, Gk, Hk = A, sym(mul(B, solve(R, T(B)))), sym(Q)
    tol = Decimal(10) ** (-(decimal.getcontext().prec - 8))
    for _ in range(MAX_DOUBLING):
        Winv = inverse(add(eye(n), mul(Gk, Hk)))
        WA = mul(Winv, Ak)
        H_next = sym(add(Hk, mul(T(Ak), Hk, WA)))
        Gk = sym(add(Gk, mul(Ak, Winv, Gk, T(Ak))))
        Ak = mul(Ak, WA)
        step = max_abs(sub(H_next, Hk))
        Hk = H_next
        if step <= tol * max_abs(Hk):
            return Hk
    raise ArithmeticError(f"discrete Riccati equation: no convergence in {MAX_DOUBLING} doubling steps")


def dlqr_gain(A, B, Q, R) -> list:
    """``K = (R + B'PB)^-1 B'PA`` with P from :func:`dare`."""
    P = dare(A, B, Q, R)
    return solve(add(R, mul(T(B), P, B)), mul(T(B), P, A))


def clqr_gain(A, B, Q, R) -> list:
    """``K = R^-1 B'P`` with P the stabilizing solution of ``A'P + PA - PBR^-1B'P + Q = 0``.

    The Cayley transform with ``g`` the largest absolute row sum of A (at least 1), ``F =
    (gI - A)^-1``, maps it onto the discrete problem ``Ad = (gI + A) F``, ``Bd = sqrt(2g) F B``
    with stage cost ``[x; u]' [[Qd, S], [S', Rd]] [x; u]``, ``Qd = 2g F'QF``,
    ``S = sqrt(2g) F'QFB``, ``Rd = R + B'F'QFB``, which has the same stabilizing P; the cross
    term is removed and :func:`dare` solves it. The residual of the continuous equation is
    checked."""
    n = len(A)
    g = max(Decimal(1), max(sum(abs(v) for v in row) for row in A))
    F = inverse(sub(scale(g, eye(n)), A))
    r2g = (2 * g).sqrt()
    Ad = mul(add(scale(g, eye(n)), A), F)
    Bd = scale(r2g, mul(F, B))
    FQF = mul(T(F), Q, F)
    Qd, S = scale(2 * g, FQF), scale(r2g, mul(FQF, B))
    Rd = add(R, mul(T(B), FQF, B))
    Rd_St = solve(Rd, T(S))
    P = dare(sub(Ad, mul(Bd, Rd_St)), Bd, sym(sub(Qd, mul(S, Rd_St))), Rd)
    res = add(add(mul(T(A), P), mul(P, A)), sub(Q, mul(P, B, solve(R, mul(T(B), P)))))
    size = max(max_abs(P), max_abs(Q)) * max(Decimal(1), max_abs(A))
    if max_abs(res) > Decimal(10) ** (-(decimal.getcontext().prec // 2)) * size:
        raise ArithmeticError("continuous Riccati equation: the Cayley-transformed solution does not satisfy it")
    return solve(R, mul(T(B), P))
