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
    """F x + g with F sparse [m, n_var] held as COO triplets (rows r, columns c, values v; duplicates add up)
    and g [m]: sums, scalings and row selections are concatenations and gathers of the triplets, so that a
    program's thousands of rows are assembled without a sparse-matrix conversion per operation. Columns are
    absolute variable indices: an expression made before later variables are declared stays valid."""

    __slots__ = ("r", "c", "v", "g")
    __array_ufunc__ = None  # ``ndarray - Affine`` defers to Affine.__rsub__ instead of broadcasting

    def __init__(self, r, c, v, g):
        self.r = np.asarray(r, dtype=np.int64).reshape(-1)
        self.c = np.asarray(c, dtype=np.int64).reshape(-1)
        self.v = np.asarray(v, dtype=float).reshape(-1)
        self.g = np.asarray(g, dtype=float).reshape(-1)

    @classmethod
    def from_matrix(cls, F, g) -> "Affine":
        """From a scipy.sparse matrix F [m, n_var] and g [m]."""
        F = sp.coo_matrix(F)
        return cls(F.row, F.col, F.data, g)

    @property
    def rows(self) -> int:
        return self.g.shape[0]

    def matrix(self, width: int) -> sp.csr_matrix:
        """F as CSR [m, width] (duplicate entries summed)."""
        return sp.csr_matrix((self.v, (self.r, self.c)), shape=(self.rows, width))

    def __add__(self, other):
        if isinstance(other, Affine):
            if other.rows != self.rows:
                raise ValueError(f"adding expressions of {self.rows} and {other.rows} rows")
            return Affine(np.concatenate([self.r, other.r]), np.concatenate([self.c, other.c]),
                          np.concatenate([self.v, other.v]), self.g + other.g)
        return Affine(self.r, self.c, self.v, self.g + np.broadcast_to(np.asarray(other, float), self.g.shape))

    __radd__ = __add__

    def __neg__(self):
        return Affine(self.r, self.c, -self.v, -self.g)

    def __sub__(self, other):
        return self + (-other)

    def __rsub__(self, other):
        return (-self) + other

    def scale(self, w):
        """Row-wise product w * (F x + g), w scalar or [m]."""
        if np.ndim(w) == 0:
            w = float(w)
            return Affine(self.r, self.c, w * self.v, w * self.g)
        w = np.asarray(w, float).reshape(-1)
        return Affine(self.r, self.c, w[self.r] * self.v, w * self.g)

    __mul__ = scale
    __rmul__ = scale

    def __getitem__(self, idx):
        """The rows idx (a slice, indices in any order, repeats allowed, or a mask) as a new expression."""
        sel = np.arange(self.rows)[idx]
        # each triplet goes to every new row that selects its row: group the triplets by row, then gather
        order = np.argsort(self.r, kind="stable")
        starts = np.searchsorted(self.r[order], np.arange(self.rows + 1))
        counts = (starts[1:] - starts[:-1])[sel]
        new_rows = np.repeat(np.arange(sel.size), counts)
        offsets = np.arange(new_rows.size) - np.repeat(np.cumsum(counts) - counts, counts)
        take = order[np.repeat(starts[:-1][sel], counts) + offsets]
        return Affine(new_rows, self.c[take], self.v[take], self.g[sel])

    def total(self):
        """The sum of the rows: one row."""
        return Affine(np.zeros_like(self.r), self.c, self.v, [self.g.sum()])

    def group_sum(self, size: int):
        """Sums of consecutive groups of ``size`` rows: m rows -> m / size rows."""
        if self.rows % size:
            raise ValueError(f"{self.rows} rows are no whole number of groups of {size}")
        return Affine(self.r // size, self.c, self.v, self.g.reshape(-1, size).sum(axis=1))


def vstack(parts) -> Affine:
    offsets = np.cumsum([0] + [p.rows for p in parts[:-1]])
    return Affine(np.concatenate([p.r + o for p, o in zip(parts, offsets)]),
                  np.concatenate([p.c for p in parts]), np.concatenate([p.v for p in parts]),
                  np.concatenate([p.g for p in parts]))


def interleave(parts) -> Affine:
    """Rows [p0[0], p1[0], ..., p0[1], p1[1], ...] of equally long expressions: the row order of K cones of
    dimension len(parts), each made of one row of every part."""
    k = len(parts)
    m = parts[0].rows
    if any(p.rows != m for p in parts):
        raise ValueError("interleaving expressions of different lengths")
    g = np.empty(m * k)
    for j, p in enumerate(parts):
        g[j::k] = p.g
    return Affine(np.concatenate([p.r * k + j for j, p in enumerate(parts)]),
                  np.concatenate([p.c for p in parts]), np.concatenate([p.v for p in parts]), g)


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
    as runs (kind, dimension, count) in row order, kind in "zero", "nonneg", "soc" (a zero or non-negative
    cone of dimension m counts once)."""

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
        return Affine(np.arange(m), cols, np.ones(m), np.zeros(m))

    def const(self, g) -> Affine:
        """A constant expression with rows g [m]."""
        g = np.atleast_1d(np.asarray(g, float))
        return Affine([], [], [], g)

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
                dims.append((kind, e.rows, 1))
        for dim, e in self._soc:
            parts.append(e)
            count = e.rows // dim
            cones.extend([clarabel.SecondOrderConeT(dim)] * count)  # one cone object, listed count times
            dims.append(("soc", dim, count))
        e = vstack(parts)
        q = np.zeros(self.n)
        np.add.at(q, self._objective.c, self._objective.v)
        A = sp.csc_matrix((-e.v, (e.r, e.c)), shape=(e.rows, self.n))  # duplicates summed
        A.eliminate_zeros()
        return ProgramData(A, e.g, q, cones, dims), float(self._objective.g[0])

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
    worst, row = 0.0, 0
    for kind, dim, count in dims:
        span = dim * count
        ss, zz = s[row:row + span], z[row:row + span]
        if kind == "zero":
            worst = max(worst, np.max(np.abs(ss)))  # s = 0 there; z is free
        elif kind == "nonneg":
            worst = max(worst, -min(0.0, ss.min()), -min(0.0, zz.min()))
        else:
            for v in (ss.reshape(-1, dim), zz.reshape(-1, dim)):
                worst = max(worst, float(np.max(np.linalg.norm(v[:, 1:], axis=1) - v[:, 0])))
        row += span
    pobj = q @ x
    gap = abs(pobj + b @ z) / (1.0 + abs(pobj))
    return KKT(float(primal), float(dual), float(max(worst, 0.0) / scale), float(gap))
