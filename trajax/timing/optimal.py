"""The best timing of a fixed joint path over every time scaling, by convex optimisation (Verscheure,
Demeulenaere, Swevers, De Schutter, Diehl, IEEE TAC 54(10), 2009; viscous friction by sequential convex
programming as in Debrouwere et al., IEEE TRO 2013).

Notation: s in [0, L] the path parameter, q(s) the joint path, q' = dq/ds. Along the path the inverse
dynamics factor exactly (``trajax.evaluators.path_tables``):
  tau(s) = A(s) s_ddot + B(s) s_dot^2 + G(s)                                   (rigid body)
  tau_d(s) = A_d s_ddot + B_d s_dot^2 + C s_dot + G + f sign(q')               (drives: A_d = A + N^2 J_m q',
                                                                               B_d = B + N^2 J_m q'', C = b_v q')
since s_dot >= 0 (sign(q' s_dot) = sign(q')). With b(s) = s_dot^2 and a(s) = s_ddot, b' = 2 a, the torques are
affine in (a, b) but for the viscous term C sqrt(b).

Discretisation: K intervals of width h = L / K, nodes s_k = k h. b is a variable at the nodes, a is constant
on each interval (so b is linear in s there, b_{k+1} = b_k + 2 h a_k, and the time scaling is exact:
``trajax.scaling.GridScaling``). The path tables are evaluated at 2 K + 1 points (the nodes and the
interval midpoints: exact there, not interpolated). Torque limits hold at both ends of every interval (the
acceleration jumps at a node), speed limits at the nodes and midpoints, each with a relative margin of
``LIMIT_MARGIN``. Integrals over an interval use Simpson's rule in s (ends and midpoint). Second-order cones give the time:
  c_k^2 <= b_k (c_k <= s_dot_k),  d_k (c_k + c_{k+1}) >= 1,  T = sum_k 2 h d_k  (interval time 2h/(c_k+c_{k+1})).

Objectives:
  * least time T;
  * least thesis energy (eq. 5.2) sum_i int |tau_i qd_i| dt = sum_i int |tau_i q'_i| ds at T <= duration: linear
    in epigraph variables (a linear program plus the time cones);
  * least bus energy of the drive model (``trajax.drives``) for a motion that ends by ``duration``: per interval
    E_k = int tau_d . q' ds + int sum_i R_i (tau_d,i / (N_i k_t,i))^2 dt, the copper loss a quadratic-over-linear
    cone (tau^2 / (c_k + c_{k+1})), and the bus's regeneration max(E_k, eta E_k) (convex, increasing) by two
    linear rows per interval. The motion may end before ``duration`` (slow motion costs holding current): its
    own duration is reported.
Viscous friction (b_v > 0) makes the problem convex-concave: C sqrt(b) with C > 0 in a "<=" row is concave,
and is replaced by its tangent at the previous iterate (an upper bound, so each iterate is feasible for the
true constraints); with C < 0 it is convex and is bounded by C c with c <= sqrt(b) (a cone). The iteration
stops when the objective changes by less than ``scp_tol`` relative; its answer is a local optimum and says so
(``global_optimum`` False).

Optional smoothness: a bound on the path jerk |a_{k+1} - a_k| / h <= ``path_jerk_max`` (linear; from and to
a_{-1} = a_K = 0 at the ends, as the octic starts and ends without acceleration).

The solver is Clarabel (interior point). Every answer carries a check of its optimality conditions recomputed
from the primal and dual vectors (``trajax.timing.conic.kkt_residuals``). An infeasible problem (a duration
below the least time, limits no timing meets) is an answer with ``feasible`` False and, for a duration too
short, the least time.

Units: path units (m on a Cartesian line), s, N m, J.
"""

from __future__ import annotations

import time as _time
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from trajax.robot import Robot
from trajax.scaling import GridScaling
from trajax.timing.common import (DEFAULT_INTERVALS, INFEASIBLE, LIMIT_MARGIN, OBJECTIVES, SOLVED, OptimalTiming,
                                  PathDynamics, TimingError, path_dynamics, timed_solve)
from trajax.timing.conic import KKT, Affine, ConeProgram, kkt_residuals
from trajax.timing.jerk import jerk_timing


class _Vars(NamedTuple):
    b: slice
    c: slice
    d: slice
    cm: slice | None
    e: slice | None
    w: slice | None
    z: slice | None
    K: int
    n: int
    h: float


def _points(K: int, which: int):
    """Point indices 2k + which [K] of the interval ends (0, 2) and midpoints (1)."""
    return 2 * np.arange(K) + which


# weights of b_k and b_{k+1} at an interval's left end, midpoint and right end (b is linear in s there)
_B_WEIGHTS = ((1.0, 0.0), (0.5, 0.5), (0.0, 1.0))
_SIMPSON = (1.0 / 6.0, 4.0 / 6.0, 1.0 / 6.0)
LIMIT_POINTS = (0, 2)
ENERGY_POINTS = (0, 1, 2)
ENERGY_WEIGHTS = _SIMPSON


def _torque(prog: ConeProgram, v: _Vars, pd: PathDynamics, which: int, weight, beta, *, mode: str) -> Affine:
    """weight * tau_d at the interval points ``which`` (0 left, 1 mid, 2 right) as K n rows (row k n + i).
    weight [P, n] or a scalar. The viscous term C sqrt(b) (weight C per row) is written by ``mode``:
      "upper": an upper bound of the true row: its concave part (C > 0) is the tangent at beta [P], its
               convex part (C < 0) is C c with c <= sqrt(b) (for "<=" rows: a conservative constraint);
      "tangent": the tangent at beta for both signs (inside an objective);
      "relax": C c with 0 <= c <= sqrt(b) for both signs (a relaxation: its optimum bounds the true one
               from below, since c = sqrt(b) reproduces every true row)."""
    K, n = v.K, v.n
    j = _points(K, which)
    w = np.broadcast_to(np.asarray(weight, float), pd.A.shape)[j]  # [K, n]
    rows = np.arange(K * n)
    kk = np.repeat(np.arange(K), n)
    wl, wr = _B_WEIGHTS[which]
    A, B = (w * pd.A[j]).ravel(), (w * pd.B[j]).ravel()
    # a_k = (b_{k+1} - b_k) / (2 h): the acceleration is no variable of its own
    r = [rows, rows]
    c = [v.b.start + kk, v.b.start + kk + 1]
    x = [wl * B - A / (2.0 * v.h), wr * B + A / (2.0 * v.h)]
    const = (w * (pd.G[j] + pd.coulomb[j])).ravel()
    Cw = (w * pd.C[j]).ravel()
    if np.any(Cw != 0.0):
        sd = {0: v.c.start + kk, 1: v.cm.start + kk, 2: v.c.start + kk + 1}[which]
        lin = {"upper": np.maximum(Cw, 0.0), "tangent": Cw, "relax": np.zeros_like(Cw)}[mode]
        via_c = Cw - lin
        # C sqrt(b) <= C (sqrt(beta) + (b - beta) / (2 sqrt(beta))) for C >= 0
        root = np.sqrt(np.maximum(np.repeat(beta[j], n), 1e-300))  # b = 0 at a rest: no 0/0 in the rows
        r += [rows, rows, rows]
        c += [v.b.start + kk, v.b.start + kk + 1, sd]
        x += [lin * wl / (2.0 * root), lin * wr / (2.0 * root), via_c]
        const = const + lin * root / 2.0
    return Affine(np.concatenate(r), np.concatenate(c), np.concatenate(x), const)


def _limit_lines(pd: PathDynamics, v: _Vars, bound):
    """The rigid (viscosity-free) torque-limit rows alpha b_k + beta b_{k+1} <= gamma of ``_torque`` at the
    points LIMIT_POINTS and both signs, as [K, R] arrays (R = 2 len(LIMIT_POINTS) n, in the order the program
    builds them: point, sign, joint)."""
    K, n, h = v.K, v.n, v.h
    alphas, betas, gammas = [], [], []
    for which in LIMIT_POINTS:
        j = _points(K, which)
        wl, wr = _B_WEIGHTS[which]
        A, B, G = pd.A[j], pd.B[j], pd.G[j] + pd.coulomb[j]
        for sign in (1.0, -1.0):
            alphas.append(sign * (wl * B - A / (2.0 * h)))
            betas.append(sign * (wr * B + A / (2.0 * h)))
            gammas.append(bound.reshape(K, n) - sign * G)
    return np.hstack(alphas), np.hstack(betas), np.hstack(gammas)


class Binding(NamedTuple):
    """Which limit rows can bind (``_binding_rows``): torque [K, R] (``_limit_lines``' rows), node [K + 1]
    and mid [K] (the speed limits at the nodes and the interval midpoints)."""

    torque: np.ndarray
    node: np.ndarray
    mid: np.ndarray


def _binding_rows(pd: PathDynamics, v: _Vars, bound, speed_bound, rtol: float = 1e-7) -> Binding:
    """Which limit rows can bind: a row that is tight at no vertex of its interval's feasible polygon in
    (b_k, b_{k+1}) is implied by the others and is left out of the program (typically 2-4 of the 4 n torque
    rows of an interval remain, which makes the program several times smaller). The polygon is bounded by
    every torque row (``_limit_lines``), b >= 0 and the speed limits (node and midpoint; a large box where a
    limit is infinite); a row can bind iff its line keeps a segment inside every other line's half-plane,
    vectorised over the intervals. A node's speed limit is kept where it binds in either interval beside it.
    Rows that couple more than two nodes (a path-jerk bound) only shrink the polygon: a row they would make
    redundant is kept, never one they need."""
    K = v.K
    alpha, beta, gamma = _limit_lines(pd, v, bound)
    R = alpha.shape[1]
    node, mid = speed_bound[0::2], speed_bound[1::2]
    finite = np.concatenate([node[np.isfinite(node)], mid[np.isfinite(mid)]])
    big = 1e3 * (finite.max() if finite.size else 1.0) + 1.0
    node = np.where(np.isfinite(node), node, big)
    mid = np.where(np.isfinite(mid), mid, big)
    u0, u1 = node[:-1, None], node[1:, None]
    # a row that holds at the four corners of the speed box [0, u_k] x [0, u_{k+1}] holds on the polygon inside
    # it: only the others are candidates, packed into M columns (the rest padded with copies of -x <= 0)
    corners = [alpha * cx + beta * cy for cx, cy in ((0.0, 0.0), (u0, 0.0), (0.0, u1), (u0, u1))]
    tol_box = 1e-9 * (1.0 + np.maximum(u0, u1)) * np.hypot(alpha, beta)
    cand = np.any([c > gamma - tol_box for c in corners], axis=0)  # [K, R]
    order = np.argsort(~cand, axis=1, kind="stable")
    M = max(int(cand.sum(axis=1).max()), 1)
    cols = order[:, :M]
    valid = np.take_along_axis(cand, cols, axis=1)
    pick = lambda a, pad: np.where(valid, np.take_along_axis(a, cols, axis=1), pad)
    box = 1.0 + np.maximum(np.maximum(node[:-1], node[1:]), 2.0 * mid)  # the polygon's size: tolerances scale
    one, zero = np.ones((K, 1)), np.zeros((K, 1))
    # the polygon's other sides: -x <= 0, -y <= 0, x <= u_k, y <= u_{k+1}, (x + y) / 2 <= u_mid
    A = np.hstack([pick(alpha, -1.0), -one, zero, one, zero, 0.5 * one])
    B = np.hstack([pick(beta, 0.0), zero, -one, zero, one, 0.5 * one])
    C = np.hstack([pick(gamma, 0.0), zero, zero, u0, u1, mid[:, None]])
    scale = np.maximum(np.hypot(A, B), 1e-300)
    A, B, C = A / scale, B / scale, C / scale  # unit normals: residuals are distances
    # each candidate line i, p_i + r d_i (p_i = C_i n_i, d_i = n_i rotated by 90 degrees), against every line
    # j: n_j . d_i r <= C_j - n_j . p_i bounds r above or below; the line bounds the polygon iff the bounds
    # leave a segment (a parallel line j that excludes line i empties it)
    Ai, Bi, Ci = A[:, :, None], B[:, :, None], C[:, :, None]
    dot_d = B[:, None, :] * Ai - A[:, None, :] * Bi  # n_j . d_i with d_i = (-B_i, A_i): [K, L, L]
    slack = C[:, None, :] - Ci * (A[:, None, :] * Ai + B[:, None, :] * Bi)
    tol = rtol * box[:, None, None]
    parallel = np.abs(dot_d) <= 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        r = slack / np.where(parallel, 1.0, dot_d)
    hi = np.min(np.where(~parallel & (dot_d > 0), r, np.inf), axis=2)
    lo = np.max(np.where(~parallel & (dot_d < 0), r, -np.inf), axis=2)
    excluded = np.any(parallel & (slack < -tol), axis=2)
    segment = (lo <= hi + tol[:, :, 0]) & ~excluded  # [K, L]: line i bounds the polygon
    keep = np.zeros((K, R), bool)
    np.put_along_axis(keep, cols, segment[:, :M] & valid, axis=1)
    empty = ~np.any(segment, axis=1)
    keep[empty] = True  # an empty polygon: keep every row (the program says infeasible)
    segment[empty] = True
    left, right, middle = segment[:, M + 2], segment[:, M + 3], segment[:, M + 4]
    node_keep = np.concatenate([left, [False]]) | np.concatenate([[False], right])
    return Binding(keep, node_keep, middle)


def _program(robot: Robot, pd: PathDynamics, objective: str, duration, beta, *, sd_start: float,
             sd_end: float, path_jerk_max, viscous: bool, relax: bool = False, prune: bool = True):
    """The cone program of one sequential convex programming iteration (linearised at beta [P]), or with
    ``relax`` the convex relaxation of the viscous terms (``_torque``'s "relax"). ``prune`` False keeps the
    limit rows that cannot bind (the same optimum, a larger program)."""
    prog = ConeProgram()
    v, time_total, energy = _add_move(prog, robot, pd, objective, beta, sd_start=sd_start, sd_end=sd_end,
                                      path_jerk_max=path_jerk_max, viscous=viscous, relax=relax, prune=prune)
    if objective == "time":
        prog.minimise(time_total)
    else:
        prog.le(time_total, duration)
        prog.minimise(energy)
    return prog, v


def _add_move(prog: ConeProgram, robot: Robot, pd: PathDynamics, objective: str, beta, *, sd_start: float,
              sd_end: float, path_jerk_max, viscous: bool, relax: bool = False, prune: bool = True):
    """One move's variables and constraints in ``prog``: returns (its _Vars, its duration T as a one-row
    expression, its energy for ``objective`` as a one-row expression, None for "time")."""
    limit_mode = "relax" if relax else "upper"
    K = (pd.s.shape[0] - 1) // 2
    n = pd.A.shape[1]
    h = pd.length / K
    b, c, d = prog.var("b", K + 1), prog.var("c", K + 1), prog.var("d", K)
    cm = prog.var("cm", K) if viscous else None
    e = prog.var("e", len(ENERGY_POINTS) * K * n) if objective == "thesis" else None
    w = prog.var("w", K) if objective == "electrical" else None
    z = prog.var("z", K) if objective == "electrical" else None
    v = _Vars(b, c, d, cm, e, w, z, K, n, h)
    X = prog.x
    bk, bk1 = X(b, slice(0, K)), X(b, slice(1, K + 1))
    acc = (bk1 - bk).scale(1.0 / (2.0 * h))  # a_k [K]
    # the ends
    prog.eq(X(b, [0]) - sd_start**2)
    prog.eq(X(b, [K]) - sd_end**2)
    # c = s_dot is known at the ends: fixing it there keeps the degenerate cone c_0^2 <= b_0 = 0 of a rest
    # out of the solver's tolerance (c_0 ~ 1e-4 would shorten the first interval's time by ~1e-3)
    prog.eq(X(c, [0]) - sd_start)
    prog.eq(X(c, [K]) - sd_end)
    # time: c_k^2 <= b_k, d_k (c_k + c_{k+1}) >= 1
    one_k1, one_k = prog.const(np.ones(K + 1)), prog.const(np.ones(K))
    prog.rotated(X(b), one_k1, X(c))
    csum = X(c, slice(0, K)) + X(c, slice(1, K + 1))
    prog.rotated(X(d), csum, one_k)
    time_total = (2.0 * h) * X(d).total()
    if viscous:  # s_dot at the midpoints: cm_k^2 <= (b_k + b_{k+1}) / 2
        prog.rotated(0.5 * (bk + bk1), one_k, X(cm))
    if relax:
        prog.ge(X(c))
        prog.ge(X(cm))
    speed_bound = pd.speed_bound * (1.0 - LIMIT_MARGIN) ** 2
    node_bound = speed_bound[0::2]
    mid_bound = speed_bound[1::2]
    tau_max = np.tile(np.asarray(robot.tau_max, float), K) * (1.0 - LIMIT_MARGIN)
    rows = [_torque(prog, v, pd, which, sign, beta, mode=limit_mode) for which in LIMIT_POINTS
            for sign in (1.0, -1.0)]
    bounds = [tau_max] * len(rows)
    node_rows, mid_rows = np.isfinite(node_bound), np.isfinite(mid_bound)
    if prune and not viscous:  # each row involves (b_k, b_{k+1}) only: keep those bounding the polygon
        keep = _binding_rows(pd, v, tau_max, speed_bound)
        masks = [keep.torque[:, r * n:(r + 1) * n].reshape(-1) for r in range(len(rows))]
        rows = [r[np.flatnonzero(m)] for r, m in zip(rows, masks)]
        bounds = [bnd[m] for bnd, m in zip(bounds, masks)]
        node_rows &= keep.node
        mid_rows &= keep.mid
    # speed limits at the nodes and midpoints
    if node_rows.any():
        prog.le(X(b, np.flatnonzero(node_rows)), node_bound[node_rows])
    if mid_rows.any():
        prog.le((0.5 * (bk + bk1))[np.flatnonzero(mid_rows)], mid_bound[mid_rows])
    # torque limits at both ends of every interval
    for r, bound in zip(rows, bounds):
        prog.le(r, bound)
    if path_jerk_max is not None:
        jh = path_jerk_max * h
        for expr in (acc[1:] - acc[:-1], acc[[0]], acc[[K - 1]]):
            prog.le(expr, jh)
            prog.le(-expr, jh)
    # objective
    energy = None
    if objective != "time":
        if objective == "thesis":
            parts = []
            for slot, which in enumerate(ENERGY_POINTS):
                ew = X(e, slice(slot * K * n, (slot + 1) * K * n))
                for sign in (1.0, -1.0):
                    prog.le(_torque(prog, v, pd, which, sign * pd.qp, beta, mode=limit_mode) - ew)
                parts.append((h * ENERGY_WEIGHTS[slot]) * ew.total())
            energy = sum(parts[1:], parts[0])
        else:
            eta = float(robot.regen_efficiency) if robot.regen_efficiency is not None else 0.0
            mech = None
            cones = []
            rcu = _copper_weight(robot)  # [n] R / (N k_t)^2
            for which in range(3):
                term = _torque(prog, v, pd, which, h * _SIMPSON[which] * pd.qp, beta,
                               mode=limit_mode).group_sum(n)
                mech = term if mech is None else mech + term
                if np.any(rcu > 0.0):
                    tau = _torque(prog, v, pd, which, 1.0, beta, mode="tangent" if not relax else "relax")
                    scale = np.sqrt(2.0 * h * _SIMPSON[which] * rcu)
                    for i in np.flatnonzero(rcu > 0.0):
                        cones.append(scale[i] * tau[np.arange(K) * n + i])
            energy = mech
            if cones:
                prog.rotated(X(w), csum, *cones)
                energy = mech + X(w)
            else:
                prog.eq(X(w))
            prog.ge(X(z) - energy)
            prog.ge(X(z) - eta * energy)
            energy = X(z).total()
    return v, time_total, energy


def _copper_weight(robot: Robot) -> np.ndarray:
    if not robot.has_drives:
        return np.zeros(robot.n_joints)
    return np.asarray(robot.resistance / (robot.gear_ratio * robot.torque_constant) ** 2, float)


def _grid_scalings(pds, b_solutions, bound: float | None):
    """The moves' GridScalings and durations (s, in numpy: GridScaling.duration's formula) from the solver's b
    at each move's nodes. Where the durations' sum overshoots ``bound`` (s; None: no bound) by the solver's
    tolerance (~1e-8 relative), every move is sped up by that factor (b scaled by its square), so that the
    motions end by the bound exactly, well inside the limits' margin."""
    nodes = [(pd.s[0::2], np.maximum(b, 0.0)) for pd, b in zip(pds, b_solutions)]
    durations = []
    for s, b in nodes:
        sd = np.sqrt(b)
        durations.append(float(np.sum(2.0 * np.diff(s) / (sd[:-1] + sd[1:]))))
    total = float(sum(durations))
    scale = total / bound if bound is not None and total > bound else 1.0
    return ([GridScaling(jnp.asarray(s), jnp.asarray(b * scale**2)) for s, b in nodes],
            [d / scale for d in durations])


def _point_b(bnodes: np.ndarray) -> np.ndarray:
    """b at the 2 K + 1 points from b at the K + 1 nodes (linear in s on each interval)."""
    out = np.empty(2 * bnodes.shape[0] - 1)
    out[0::2] = bnodes
    out[1::2] = 0.5 * (bnodes[:-1] + bnodes[1:])
    return out


class _Solved(NamedTuple):
    sol: object  # conic.Solution of the last program
    data: object  # its ProgramData
    moves: list  # each move's _Vars
    lower_bound: float | None  # the viscous relaxation's optimum (None without viscous friction)


def _floor(beta: np.ndarray) -> np.ndarray:
    """The linearisation points kept off b = 0 (a rest), where the tangent of sqrt(b) is vertical."""
    return np.maximum(beta, 1e-9 * max(float(beta.max()), 1e-12))


def _sequential(build, pds, clock: dict, *, scp_iterations: int, scp_tol: float, tol: float) -> _Solved:
    """Solve the program ``build(dynamics, betas, viscous, relax) -> (ConeProgram, [_Vars per move])`` over the
    moves' PathDynamics ``pds``: once where no drive has viscous friction; otherwise by sequential convex
    programming, the viscous terms linearised at the previous iterate's b (the first point: the solution
    without them) until the objective changes by less than ``scp_tol`` relative, then the convex relaxation
    for a lower bound. ``clock`` accumulates "setup", "solve" (s) and "count" (programs solved)."""
    viscous = any(bool(np.any(pd.C != 0.0)) for pd in pds)

    def run(dyns, betas, visc, relax=False):
        return timed_solve(lambda: build(dyns, betas, visc, relax), clock, tol)

    betas = [np.ones(pd.s.shape[0]) for pd in pds]
    if viscous:  # the first linearisation point: the same problem without the viscous term
        sol, _, moves = run([pd._replace(C=np.zeros_like(pd.C)) for pd in pds], betas, False)
        if sol.status in SOLVED:
            betas = [_point_b(np.maximum(sol.x[v.b], 0.0)) for v in moves]
    previous = None
    for _ in range(scp_iterations if viscous else 1):
        sol, data, moves = run(pds, [_floor(b) for b in betas], viscous)
        if sol.status not in SOLVED:
            break
        betas = [_point_b(np.maximum(sol.x[v.b], 0.0)) for v in moves]
        if previous is not None and abs(sol.objective - previous) <= scp_tol * max(abs(previous), 1e-12):
            break
        previous = sol.objective
    lower = None
    if viscous and sol.status in SOLVED:
        relaxed, _, _ = run(pds, [_floor(b) for b in betas], True, relax=True)
        lower = float(relaxed.objective) if relaxed.status in SOLVED else None
    return _Solved(sol, data, moves, lower)


def optimal_timing(robot: Robot, path, objective: str = "time", duration: float | None = None, *,
                   intervals: int = DEFAULT_INTERVALS, sd_start: float = 0.0, sd_end: float = 0.0,
                   path_jerk_max: float | None = None, scp_iterations: int = 30, scp_tol: float = 1e-6,
                   tol: float = 1e-8, dynamics: PathDynamics | None = None,
                   joint_jerk_max=None) -> OptimalTiming:
    """The best time scaling of ``path`` for ``objective``:

    * "time": the least travel time under the robot's torque (drive torque) and speed limits;
    * "thesis": the least eq. 5.2 energy sum_i int |tau_i qd_i| dt for a motion of duration <= ``duration`` s;
    * "electrical": the least bus energy E_elec of the drive model for a motion that ends by ``duration`` s.

    intervals: K grid intervals in s; sd_start, sd_end: the path speeds s_dot at the ends (path units / s;
    0: rest to rest); path_jerk_max: an optional bound on |d s_ddot / ds| (1/s^2); scp_iterations, scp_tol:
    the sequential convex programming's cap and relative stopping change (viscous friction only); tol: the
    solver's gap and feasibility tolerance. ``dynamics``: the path's ``path_dynamics`` at K intervals, where the
    caller has them already. joint_jerk_max: limits on |d^3 q_i / dt^3| (rad/s^3, a scalar or [n]): the timing
    is then ``trajax.timing.jerk.jerk_timing``'s (rest to rest, "time" or "thesis", a JerkGridScaling, a local
    optimum). Raises TimingError if the solver fails; an infeasible problem is an answer (``feasible`` False)."""
    if joint_jerk_max is not None:
        if sd_start != 0.0 or sd_end != 0.0 or path_jerk_max is not None:
            raise ValueError("joint_jerk_max times rest-to-rest motions without path_jerk_max")
        return jerk_timing(robot, path, objective, duration, joint_jerk_max=joint_jerk_max, intervals=intervals,
                           scp_tol=scp_tol, tol=tol, dynamics=dynamics)
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if objective != "time" and (duration is None or not duration > 0.0):
        raise ValueError(f"an energy objective needs a duration > 0, got {duration!r}")
    if not (sd_start >= 0.0 and sd_end >= 0.0):
        raise ValueError(f"the end path speeds must be >= 0, got {sd_start!r} and {sd_end!r}")
    if path_jerk_max is not None and not path_jerk_max > 0.0:
        raise ValueError(f"path_jerk_max must be > 0, got {path_jerk_max!r}")
    duration_bound = duration
    t0 = _time.perf_counter()
    pd = dynamics if dynamics is not None else path_dynamics(robot, path, intervals)
    K = (pd.s.shape[0] - 1) // 2
    clock = {"setup": _time.perf_counter() - t0, "solve": 0.0, "count": 0}
    viscous = bool(np.any(pd.C != 0.0))

    def build(dyns, betas, visc, relax):
        prog, v = _program(robot, dyns[0], objective, duration, betas[0], sd_start=sd_start, sd_end=sd_end,
                           path_jerk_max=path_jerk_max, viscous=visc, relax=relax)
        return prog, [v]

    sol, data, (v,), lower = _sequential(build, [pd], clock, scp_iterations=scp_iterations, scp_tol=scp_tol,
                                         tol=tol)
    common = dict(objective=objective, global_optimum=not viscous, intervals=K)
    if sol.status in INFEASIBLE:
        min_time = None
        if objective != "time":
            try:
                fastest = optimal_timing(robot, path, "time", intervals=K, sd_start=sd_start, sd_end=sd_end,
                                         path_jerk_max=path_jerk_max, scp_iterations=scp_iterations,
                                         scp_tol=scp_tol, tol=tol, dynamics=pd)
                min_time = fastest.value if fastest.feasible else None
            except TimingError:  # an infeasible least-time program the solver could not certify: no least time
                min_time = None
        return OptimalTiming(False, None, value=float("nan"), duration=float("nan"), min_time=min_time,
                             status=sol.status, kkt=None, lower_bound=None, iterations=clock["count"],
                             setup_s=clock["setup"], solve_s=clock["solve"], **common)
    if sol.status not in SOLVED:
        raise TimingError(f"the conic solver stopped with status {sol.status} after {sol.iterations} iterations")
    kkt = kkt_residuals(sol, data)
    (scaling,), (duration,) = _grid_scalings([pd], [sol.x[v.b]], None if objective == "time" else duration_bound)
    value = float(sol.objective)
    return OptimalTiming(True, scaling, value=value, duration=duration,
                         min_time=value if objective == "time" else None, status=sol.status, kkt=kkt,
                         lower_bound=lower, iterations=clock["count"], setup_s=clock["setup"],
                         solve_s=clock["solve"], **common)


class CycleTiming(NamedTuple):
    """The answer of ``optimal_cycle``: one cone program over every move of a work cycle.

    feasible; scalings: each move's GridScaling (None when infeasible); durations [k] s; value: the program's
    objective (the least motion time, s, or the least total energy, J); motion_time: sum of the durations (s);
    min_time: the least motion time where it was computed (always for "time", and for an energy problem whose
    motion time is too short); status, kkt, setup_s, solve_s as in ``OptimalTiming``; intervals: K per move;
    global_optimum, lower_bound, iterations as in ``OptimalTiming`` (viscous friction: sequential convex
    programming over all moves at once)."""

    feasible: bool
    scalings: list | None
    durations: list | None
    objective: str
    value: float
    motion_time: float
    min_time: float | None
    status: str
    kkt: KKT | None
    setup_s: float
    solve_s: float
    intervals: int
    global_optimum: bool = True
    lower_bound: float | None = None
    iterations: int = 1


def optimal_cycle(robot: Robot, paths, objective: str = "time", motion_time: float | None = None, *,
                  intervals: int = DEFAULT_INTERVALS, scp_iterations: int = 30, scp_tol: float = 1e-6,
                  tol: float = 1e-8, dynamics=None) -> CycleTiming:
    """The best timing of a work cycle of rest-to-rest moves ``paths`` (each a joint path), over every time
    scaling of every move at once:

    * "time": the least motion time, the sum of the moves' least times;
    * "thesis" or "electrical": the least total energy of motions whose durations add up to at most
      ``motion_time`` s (the split of the cycle's time between the moves is the program's: exact, as each move's
      least energy E_k*(t) is convex in t).

    Dwells between the moves are rests at the move ends and cost no energy under eq. 5.2 (under the drive model
    their holding current is the caller's to add; it does not depend on the timing). ``dynamics``: the moves'
    ``path_dynamics`` at K intervals. With viscous friction in the drives the program is solved by sequential
    convex programming over every move at once (``optimal_timing``'s scp_iterations and scp_tol), its answer a
    local optimum with the convex relaxation's lower bound."""
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if objective != "time" and (motion_time is None or not motion_time > 0.0):
        raise ValueError(f"an energy objective needs a motion time > 0, got {motion_time!r}")
    t0 = _time.perf_counter()
    pds = list(dynamics) if dynamics is not None else [path_dynamics(robot, p, intervals) for p in paths]
    K = (pds[0].s.shape[0] - 1) // 2
    clock = {"setup": _time.perf_counter() - t0, "solve": 0.0, "count": 0}

    def build(dyns, betas, visc, relax):
        prog = ConeProgram()
        parts = [_add_move(prog, robot, pd, objective, beta, sd_start=0.0, sd_end=0.0, path_jerk_max=None,
                           viscous=visc, relax=relax) for pd, beta in zip(dyns, betas)]
        total_time = sum((p[1] for p in parts[1:]), parts[0][1])
        if objective == "time":
            prog.minimise(total_time)
        else:
            prog.le(total_time, motion_time)
            prog.minimise(sum((p[2] for p in parts[1:]), parts[0][2]))
        return prog, [p[0] for p in parts]

    sol, data, moves, lower = _sequential(build, pds, clock, scp_iterations=scp_iterations, scp_tol=scp_tol,
                                          tol=tol)
    setup, solve = clock["setup"], clock["solve"]
    scp = dict(global_optimum=not any(bool(np.any(pd.C != 0.0)) for pd in pds), lower_bound=lower,
               iterations=clock["count"])
    if sol.status in INFEASIBLE:
        min_time = None
        if objective != "time":
            fastest = optimal_cycle(robot, paths, "time", intervals=K, scp_iterations=scp_iterations,
                                    scp_tol=scp_tol, tol=tol, dynamics=pds)
            min_time = fastest.value if fastest.feasible else None
        return CycleTiming(False, None, None, objective, float("nan"), float("nan"), min_time, sol.status, None,
                           setup, solve, K, **scp)
    if sol.status not in SOLVED:
        raise TimingError(f"the conic solver stopped with status {sol.status} after {sol.iterations} iterations")
    out, durations = _grid_scalings(pds, [sol.x[v.b] for v in moves],
                                    None if objective == "time" else motion_time)
    value = float(sol.objective)
    return CycleTiming(True, out, durations, objective, value, float(sum(durations)),
                       value if objective == "time" else None, sol.status, kkt_residuals(sol, data), setup, solve, K,
                       **scp)
