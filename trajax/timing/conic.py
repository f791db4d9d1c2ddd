"""A small builder of sparse cone programs for Clarabel (interior point; zero, non-negative and second-order
cones), and an independent check of a solution's optimality conditions.

Clarabel solves  min 1/2 x'Px + q'x  s.t.  A x + s = b,  s in K  (K a product of cones, rows in cone order).
Here the objective is linear (P = 0) and constraints are written as affine expressions of the variables:
``Affine`` is F x + g with F sparse [m, n_var], so that a constraint reads "F x + g == 0", ">= 0" or "lies in
a second-order cone" and becomes A = -F, b = g. Expressions are built with numpy and scipy.sparse only, in
vectorised blocks (one block per family of K constraints), so that setting up a program of a thousand grid
intervals costs milliseconds.

``kkt_residuals`` recomputes the primal residual, the dual residual, the cone memberships and the duality gap
from the returned primal and dual vectors, independently of the solver's own status.
"""

from __future__ import annotations

from typing import NamedTuple

import clarabel
import numpy as np
import scipy.sparse as sp


class Affine:
    """F x + g: F sparse [m, n_var] (CSR), g [m]. The variables' count n_var is fixed by the program."""

    __slots__ = ("F", "g")
    __array_ufunc__ = None  # ``ndarray - Affine`` defers to Affine.__rsub__ instead of broadcasting

    def __init__(self, F, g):
        self.F = sp.csr_matrix(F)
        self.g = np.asarray(g, dtype=float).reshape(-1)

    @property
    def rows(self) -> int:
        return self.F.shape[0]

    def __add__(self, other):
        if isinstance(other, Affine):
            width = max(self.F.shape[1], other.F.shape[1])  # made before and after more variables
            return Affine(_widen(self.F, width) + _widen(other.F, width), self.g + other.g)
        return Affine(self.F, self.g + np.broadcast_to(np.asarray(other, float), self.g.shape))

    __radd__ = __add__

    def __neg__(self):
        return Affine(-self.F, -self.g)

    def __sub__(self, other):
        return self + (-other)

    def __rsub__(self, other):
        return (-self) + other

    def scale(self, w):
        """Row-wise product w * (F x + g), w scalar or [m]."""
        w = np.broadcast_to(np.asarray(w, float), self.g.shape)
        return Affine(sp.diags(w) @ self.F, w * self.g)

    __mul__ = scale
    __rmul__ = scale

    def __getitem__(self, idx):
        idx = np.arange(self.rows)[idx]
        return Affine(self.F[idx], self.g[idx])

    def total(self):
        """The sum of the rows: one row."""
        return Affine(sp.csr_matrix(self.F.sum(axis=0)), [self.g.sum()])


def _widen(F, width: int):
    """F [m, w] with zero columns appended to [m, width]: an expression made before later variables."""
    if F.shape[1] == width:
        return F
    F = F.tocsr(copy=True)
    F.resize((F.shape[0], width))
    return F


def vstack(parts) -> Affine:
    width = max(p.F.shape[1] for p in parts)
    return Affine(sp.vstack([_widen(p.F, width) for p in parts], format="csr"),
                  np.concatenate([p.g for p in parts]))


def interleave(parts) -> Affine:
    """Rows [p0[0], p1[0], ..., p0[1], p1[1], ...] of equally long expressions: the row order of K cones of
    dimension len(parts), each made of one row of every part."""
    stacked = vstack(parts)
    m, k = parts[0].rows, len(parts)
    order = np.arange(m * k).reshape(k, m).T.reshape(-1)
    return stacked[order]


class Solution(NamedTuple):
    """Clarabel's answer: status (its name), x [n_var] primal, z [m] dual, s [m] slacks, the objective's
    value, the solve time (s) and the iteration count."""

    status: str
    x: np.ndarray
    z: np.ndarray
    s: np.ndarray
    objective: float
    solve_time: float
    iterations: int


class ProgramData(NamedTuple):
    """The program as Clarabel takes it: A (CSC) [m, n_var], b [m], q [n_var], its cone list, and the cones
    as (kind, dimension) in row order, kind in "zero", "nonneg", "soc"."""

    A: sp.csc_matrix
    b: np.ndarray
    q: np.ndarray
    cones: list
    dims: list


class KKT(NamedTuple):
    """Relative residuals of the optimality conditions, recomputed from x, z and s."""

    primal: float  # ||A x + s - b|| / (1 + ||b||)
    dual: float  # ||A' z + q|| / (1 + ||q||)
    cone: float  # worst cone violation of s (primal) and z (dual; the cones are self-dual), relative
    gap: float  # |q'x + b'z| / (1 + |q'x|)


class ConeProgram:
    """Variables are declared first (``var``), then constraints (``eq``, ``ge``, ``soc``) and the objective
    (``minimise``); ``solve`` builds the matrices in cone order and calls Clarabel."""

    def __init__(self):
        self.n = 0
        self._names: dict[str, slice] = {}
        self._zero: list[Affine] = []
        self._nonneg: list[Affine] = []
        self._soc: list[tuple[int, Affine]] = []  # (cone dimension, rows of all cones of that block)
        self._objective: Affine | None = None

    def var(self, name: str, size: int) -> slice:
        """Declare ``size`` variables; returns their slice in x."""
        sl = slice(self.n, self.n + size)
        self._names[name] = sl
        self.n += size
        return sl

    def x(self, sl: slice, idx=None) -> Affine:
        """The variables of ``sl`` (or the entries ``idx`` of them) as an expression."""
        cols = np.arange(sl.start, sl.stop)
        if idx is not None:
            cols = cols[idx]
        m = cols.size
        return Affine(sp.csr_matrix((np.ones(m), (np.arange(m), cols)), shape=(m, self.n)), np.zeros(m))

    def const(self, g) -> Affine:
        """A constant expression with rows g [m]."""
        g = np.atleast_1d(np.asarray(g, float))
        return Affine(sp.csr_matrix((g.size, self.n)), g)

    def eq(self, expr: Affine):
        self._zero.append(expr)

    def ge(self, expr: Affine):
        """expr >= 0 row-wise."""
        self._nonneg.append(expr)

    def le(self, expr: Affine, bound=0.0):
        """expr <= bound row-wise."""
        self._nonneg.append(bound - expr)

    def soc(self, t: Affine, *u: Affine):
        """||(u_1[k], ..., u_j[k])|| <= t[k] for every row k: len(t) cones of dimension 1 + len(u)."""
        self._soc.append((1 + len(u), interleave([t, *u])))

    def rotated(self, x: Affine, y: Affine, *u: Affine):
        """sum_j u_j[k]^2 <= x[k] y[k], x, y >= 0, for every row k (a rotated cone, written as the
        standard one ||(x - y, 2 u)|| <= x + y)."""
        self.soc(x + y, x - y, *(2.0 * ui for ui in u))

    def minimise(self, expr: Affine):
        self._objective = expr.total() if expr.rows > 1 else expr

    def matrices(self):
        """A (CSC), b, q and Clarabel's cone list, in cone order: zero, non-negative, second-order."""
        parts, cones, dims = [], [], []
        for block, cone, kind in ((self._zero, clarabel.ZeroConeT, "zero"),
                                  (self._nonneg, clarabel.NonnegativeConeT, "nonneg")):
            if block:
                e = vstack(block)
                parts.append(e)
                cones.append(cone(e.rows))
                dims.append((kind, e.rows))
        for dim, e in self._soc:
            parts.append(e)
            cones.extend(clarabel.SecondOrderConeT(dim) for _ in range(e.rows // dim))
            dims.extend(("soc", dim) for _ in range(e.rows // dim))
        e = vstack(parts)
        e = Affine(_widen(e.F, self.n), e.g)
        q = np.asarray(_widen(self._objective.F, self.n).todense()).reshape(-1)
        return ProgramData(sp.csc_matrix(-e.F), e.g, q, cones, dims), float(self._objective.g[0])

    def solve(self, *, tol: float = 1e-9, max_iter: int = 200) -> tuple[Solution, ProgramData]:
        data, offset = self.matrices()
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.tol_gap_abs = tol
        settings.tol_gap_rel = tol
        settings.tol_feas = tol
        settings.max_iter = max_iter
        P = sp.csc_matrix((self.n, self.n))
        solver = clarabel.DefaultSolver(P, data.q, data.A, data.b, data.cones, settings)
        sol = solver.solve()
        out = Solution(str(sol.status).split(".")[-1], np.asarray(sol.x), np.asarray(sol.z), np.asarray(sol.s),
                       float(sol.obj_val) + offset, float(sol.solve_time), int(sol.iterations))
        return out, data


def kkt_residuals(sol: Solution, data: "ProgramData") -> KKT:
    """The optimality conditions of ``sol`` recomputed from its vectors and the program's matrices."""
    A, b, q, dims = data.A, data.b, data.q, data.dims
    x, z, s = sol.x, sol.z, sol.s
    primal = np.linalg.norm(A @ x + s - b) / (1.0 + np.linalg.norm(b))
    dual = np.linalg.norm(A.T @ z + q) / (1.0 + np.linalg.norm(q))
    scale = 1.0 + max(np.max(np.abs(s)), np.max(np.abs(z)))
    worst, row, i = 0.0, 0, 0
    while i < len(dims):
        kind, dim = dims[i]
        j = i
        while j < len(dims) and dims[j] == (kind, dim):  # a run of equal cones, checked at once
            j += 1
        span = (j - i) * dim
        ss, zz = s[row:row + span], z[row:row + span]
        if kind == "zero":
            worst = max(worst, np.max(np.abs(ss)))  # s = 0 there; z is free
        elif kind == "nonneg":
            worst = max(worst, -min(0.0, ss.min()), -min(0.0, zz.min()))
        else:
            for v in (ss.reshape(-1, dim), zz.reshape(-1, dim)):
                worst = max(worst, float(np.max(np.linalg.norm(v[:, 1:], axis=1) - v[:, 0])))
        row += span
        i = j
    pobj = q @ x
    gap = abs(pobj + b @ z) / (1.0 + abs(pobj))
    return KKT(float(primal), float(dual), float(max(worst, 0.0) / scale), float(gap))
