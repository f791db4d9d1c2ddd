"""The best timing of a fixed joint path under joint-jerk limits |d^3 q_i / dt^3| <= J_i, by sequential convex
programming: ``optimal_timing(..., joint_jerk_max=J)`` routes here.

The convex program of ``trajax.timing.optimal`` holds the path acceleration a = s_ddot constant per interval,
so its joint jerk is impulsive at the nodes. Here a is continuous (``trajax.scaling.JerkGridScaling``): the
variables are b_k = s_dot^2 and a_k at the K + 1 nodes s_k = k h (h = L / K) of a rest-to-rest motion,
  * interior intervals (k = 1 .. K - 2): a linear in s, b_{k+1} = b_k + h (a_k + a_{k+1}); at the midpoint
    b = b_k + h (3 a_k + a_{k+1}) / 4, a = (a_k + a_{k+1}) / 2;
  * end intervals: pure jerk s = c t^3 from rest (mirrored to rest), which has b(s) = b_1 (s / h)^(4/3) and
    a(s) = (2 b_1 / (3 h)) (s / h)^(1/3): a_1 = 2 b_1 / (3 h) (and a_{K-1} = -2 b_{K-1} / (3 h)), and b, a at
    the midpoint are b_1 times constants.
So b and a at the 2 K + 1 points (nodes and midpoints; ``PathDynamics``' points) are linear in the variables,
and so are the torques tau = A a + B b + G there (rows with ``LIMIT_MARGIN``, as the constant-acceleration
program has them) and the speed limits b <= speed_bound.

Time: 1 / sqrt(b) by Simpson's rule on each interior interval (c_j^2 <= b_j and t_j c_j >= 1, two rotated
cones per point, so t_j >= 1 / sqrt(b_j)), and the end intervals' exact time 3 h / sqrt(b_1). The program's time
is not the scaling's exact one (Gauss-Legendre per interval): it is slightly longer, by an amount nearly
independent of K (Simpson's error on the intervals beside the rests, where 1 / sqrt(b) is most curved and
which last longest; docs/timing.md gives its size); the reported duration is the scaling's, and a
least-energy motion whose exact duration exceeds the bound by that much is sped up to end by it (b, a scaled by
its square). Least thesis energy at a duration: the epigraph of |tau_i q'_i| at the points,
integrated by Simpson's rule in s, as in ``trajax.timing.optimal``.

Joint jerk on an interior interval, with s_dddot = a' s_dot and a' = (a_{k+1} - a_k) / h:
  q_dddot_i = sqrt(b) L_i,  L_i = q'_i a' + 3 q''_i a + q'''_i b  (affine in the variables),
imposed at both ends and the midpoint of every interior interval (a' jumps at the nodes). |L_i| <= J_i / sqrt(b)
is convex-concave: J / sqrt(b) is convex, and its tangent at the previous iterate's beta,
J (3 beta - b) / (2 beta^(3/2)), bounds it from below, so every iterate meets the true constraint. On the end
intervals the jerk is linear in c = b_1^(3/2) / (27 h^2): q_dddot_i = c (6 q'_i + 54 q''_i s + 27 q'''_i s^2)
(s from the rest end, signs mirrored at the other), so |q_dddot_i| <= J_i is the bound
b_1 <= (27 h^2 J_i / |6 q'_i + 54 q''_i s + 27 q'''_i s^2|)^(2/3) at the interval's three points: linear.

Discretisation: the end intervals' pure jerk is what makes a rest-to-rest motion's acceleration start at 0,
and it costs time that vanishes only as sqrt(h): without jerk limits this program's least time exceeds the
constant-acceleration program's (the first and last intervals, crossed slowly, take 3 h / sqrt(b_1) against
2 h / sqrt(b_1)); docs/timing.md gives the excess against K.

Iteration: the first program has no jerk rows (its optimum bounds the jerk-limited program's from below:
``lower_bound``, in the program's time); its solution slowed down (b, a scaled by lambda^2, the jerk by
lambda^3) until its jerk is within the limits is feasible: the torques A a + B b + G move on the segment to the static G, within the limits
where G is, and b shrinks. Then each program is linearised at the previous iterate (at which the tangent is
exact, so the previous iterate stays feasible and the objective cannot increase) until the objective changes
by less than ``scp_tol`` relative. The least energy starts from the jerk-limited least time slowed to the
duration. Rigid robots and drives without viscous friction (rotor inertia and Coulomb friction are in A, B and
G); the ends are rests.

Units: path units (m on a Cartesian line), s, N m, J, rad/s^3.
"""

from __future__ import annotations

import time as _time
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from trajax.compiled import path_points
from trajax.robot import Robot
from trajax.scaling import JerkGridScaling
from trajax.timing.conic import Affine, ConeProgram, kkt_residuals
from trajax.timing.common import (DEFAULT_INTERVALS, INFEASIBLE, LIMIT_MARGIN, SOLVED, OptimalTiming, PathDynamics,
                                  TimingError, path_dynamics, timed_solve)

JERK_OBJECTIVES = ("time", "thesis")
# b at the end intervals' midpoints (s = h / 2 from the rest) per unit b_1, and a there per unit b_1 / h
_END_B = 2.0 ** (-4.0 / 3.0)
_END_A = 2.0 ** (-1.0 / 3.0) * 2.0 / 3.0


class _Jerk(NamedTuple):
    """The path at the P = 2 K + 1 points: its dynamics and q'', q''' [P, n]; h the grid width."""

    pd: PathDynamics
    q2: np.ndarray
    q3: np.ndarray
    K: int
    n: int
    h: float


def _point_values(K: int, h: float, bcol: int, acol: int) -> tuple[Affine, Affine]:
    """b and a at the P = 2 K + 1 points as expressions of the node variables (columns bcol + k, acol + k)."""
    nodes, k = np.arange(K + 1), np.arange(1, K - 1)  # k: the interior intervals
    mid = 2 * k + 1
    ones = np.ones(k.size)
    ends = np.array([1, 2 * K - 1]), np.array([1, K - 1]), np.array([1.0, -1.0])  # points, nodes, signs
    # (rows, columns, values) triplets: nodes, interior midpoints, the pure-jerk end intervals' midpoints
    b_parts = [(2 * nodes, bcol + nodes, np.ones(K + 1)), (mid, bcol + k, ones), (mid, acol + k, 0.75 * h * ones),
               (mid, acol + k + 1, 0.25 * h * ones), (ends[0], bcol + ends[1], _END_B * np.ones(2))]
    a_parts = [(2 * nodes, acol + nodes, np.ones(K + 1)), (mid, acol + k, 0.5 * ones), (mid, acol + k + 1, 0.5 * ones),
               (ends[0], bcol + ends[1], ends[2] * _END_A / h)]
    expr = lambda parts: Affine(*(np.concatenate(x) for x in zip(*parts)), np.zeros(2 * K + 1))
    return expr(b_parts), expr(a_parts)


def _end_bound(pj: _Jerk, jmax: np.ndarray) -> float:
    """The largest b_1 (and b_{K-1}) whose pure-jerk end segments meet the jerk limits at their three points:
    min over both ends of (27 h^2 J_i / |6 q'_i +- 54 q''_i u +- 27 q'''_i u^2|)^(2/3), u from the rest."""
    K, h, qp = pj.K, pj.h, pj.pd.qp
    u = np.array([0.0, 0.5 * h, h])[:, None]
    start = slice(0, 3)
    end = slice(2 * K, 2 * K - 3, -1)  # from the rest end inwards, u = L - s
    poly_start = 6.0 * qp[start] + 54.0 * pj.q2[start] * u + 27.0 * pj.q3[start] * u**2
    poly_end = -6.0 * qp[end] + 54.0 * pj.q2[end] * u - 27.0 * pj.q3[end] * u**2
    worst = np.max(np.abs(np.concatenate([poly_start, poly_end])) / jmax, axis=0)  # [n] per unit J
    with np.errstate(divide="ignore"):
        return float(np.min((27.0 * h * h / worst) ** (2.0 / 3.0)))


class _Built(NamedTuple):
    prog: ConeProgram
    b: slice
    a: slice
    time: Affine


def _build(robot: Robot, pj: _Jerk, objective: str, duration, jmax, beta) -> _Built:
    """One program: the limits, the time cones and the objective; the jerk rows linearised at beta [M] (b at
    ``_jerk_rows``' points of the previous iterate), or none when beta is None."""
    K, n, h, pd = pj.K, pj.n, pj.h, pj.pd
    P = 2 * K + 1
    prog = ConeProgram()
    X = prog.x
    b, a = prog.var("b", K + 1), prog.var("a", K + 1)
    timed = np.arange(2, 2 * K - 1)  # every point but the end intervals' ends and midpoints
    c, t = prog.var("c", timed.size), prog.var("t", timed.size)
    bp, ap = _point_values(K, h, b.start, a.start)
    # the relations of the nodes' b and a
    prog.eq(X(b, [0, K]))
    prog.eq(X(a, [0, K]))
    prog.eq(X(a, [1]) - (2.0 / (3.0 * h)) * X(b, [1]))
    prog.eq(X(a, [K - 1]) + (2.0 / (3.0 * h)) * X(b, [K - 1]))
    k = np.arange(1, K - 1)
    prog.eq(X(b, k + 1) - X(b, k) - h * (X(a, k) + X(a, k + 1)))
    # time: c^2 <= b, t c >= 1 at the timed points; Simpson on the interior intervals, 3 h t_1 at the ends
    one = prog.const(np.ones(timed.size))
    prog.rotated(bp[timed], one, X(c))
    prog.rotated(X(t), X(c), one)
    weight = np.zeros(P)
    weight[2:2 * K - 1:2] += h / 3.0
    weight[[2, 2 * K - 2]] -= h / 6.0  # node 1 and K - 1 end one interior interval each
    weight[3:2 * K - 2:2] = 2.0 * h / 3.0
    weight[[2, 2 * K - 2]] += 3.0 * h
    time_total = X(t).scale(weight[timed]).total()
    # speed and torque limits at every point
    speed = pd.speed_bound * (1.0 - LIMIT_MARGIN) ** 2
    finite = np.flatnonzero(np.isfinite(speed))
    prog.le(bp[finite], speed[finite])
    rep = np.repeat(np.arange(P), n)
    tau = ap[rep].scale(pd.A.ravel()) + bp[rep].scale(pd.B.ravel()) + (pd.G + pd.coulomb).ravel()
    tau_max = np.tile(np.asarray(robot.tau_max, float), P) * (1.0 - LIMIT_MARGIN)
    moving = np.flatnonzero(np.isin(rep, [0, 2 * K], invert=True))  # the rests' static rows: checked below
    prog.le(tau[moving], tau_max[moving])
    prog.le(-tau[moving], tau_max[moving])
    # jerk: the end intervals' bound on b_1, b_{K-1}; the interior rows at both ends and the midpoint
    kk, jp = _jerk_rows(K)
    jm = np.asarray(jmax, float) * (1.0 - LIMIT_MARGIN)
    if beta is not None:
        prog.le(X(b, [1, K - 1]), _end_bound(pj, jm))
        M = jp.size
        rows = np.arange(M)
        slope = Affine(np.concatenate([rows, rows]), np.concatenate([a.start + kk + 1, a.start + kk]),
                       np.concatenate([np.full(M, 1.0 / h), np.full(M, -1.0 / h)]), np.zeros(M))
        mrep = np.repeat(rows, n)
        jrep = jp[mrep]
        L = (slope[mrep].scale(pd.qp[jp].ravel()) + ap[jrep].scale(3.0 * pj.q2[jp].ravel())
             + bp[jrep].scale(pj.q3[jp].ravel()))
        root = np.sqrt(np.repeat(beta, n))
        # J / sqrt(b) >= J (3 beta - b) / (2 beta^(3/2)), each row divided by J / sqrt(beta) (rows of order
        # one: unscaled, a limit of 1e5 rad/s^3 leaves the solver at AlmostSolved with a noisy objective):
        # |L| sqrt(beta) / J + b / (2 beta) <= 3 / 2
        unit = L.scale(root / np.tile(jm, M))
        tangent = bp[jrep].scale(1.0 / (2.0 * root**2))
        for sign in (1.0, -1.0):
            prog.le(sign * unit + tangent, 1.5)
    if objective == "time":
        prog.minimise(time_total)
    else:
        prog.le(time_total, duration)
        e = prog.var("e", P * n)
        power = tau.scale(pd.qp.ravel())
        for sign in (1.0, -1.0):
            prog.le(sign * power - X(e))
        simpson = np.full(P, 2.0 * h / 3.0)
        simpson[0::2] = h / 3.0
        simpson[[0, -1]] = h / 6.0
        prog.minimise(X(e).scale(np.repeat(simpson, n)).total())
    return _Built(prog, b, a, time_total)


def _point_b(K: int, h: float, b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """b at the 2 K + 1 points from the node values (``_point_values`` in numpy)."""
    out = np.empty(2 * K + 1)
    out[0::2] = b
    out[3:2 * K - 2:2] = b[1:K - 1] + h * (0.75 * a[1:K - 1] + 0.25 * a[2:K])
    out[[1, 2 * K - 1]] = _END_B * b[[1, K - 1]]
    return out


def _jerk_rows(K: int) -> tuple[np.ndarray, np.ndarray]:
    """The interior jerk rows' intervals k and points j = 2 k + (0, 1, 2) [3 (K - 2)] each."""
    k = np.repeat(np.arange(1, K - 1), 3)
    return k, 2 * k + np.tile([0, 1, 2], K - 2)


def _jerk_ratio(pj: _Jerk, jmax, b: np.ndarray, a: np.ndarray) -> float:
    """The largest |q_dddot_i| / J_i of node values (b, a) at the program's jerk points (``_jerk_rows``) and
    on the end intervals (their bound on b_1, b_{K-1})."""
    K, h = pj.K, pj.h
    k, points = _jerk_rows(K)
    which = points - 2 * k
    bp = _point_b(K, h, b, a)
    amid = np.where(which == 1, 0.5 * (a[k] + a[k + 1]), np.where(which == 0, a[k], a[k + 1]))
    slope = (a[k + 1] - a[k]) / h
    L = pj.pd.qp[points] * slope[:, None] + 3.0 * pj.q2[points] * amid[:, None] + pj.q3[points] * bp[points][:, None]
    inner = float(np.max(np.sqrt(np.maximum(bp[points], 0.0))[:, None] * np.abs(L) / jmax))
    ends = (max(b[1], b[K - 1]) / _end_bound(pj, jmax)) ** 1.5
    return max(inner, ends)


def jerk_timing(robot: Robot, path, objective: str = "time", duration: float | None = None, *, joint_jerk_max,
                intervals: int = DEFAULT_INTERVALS, scp_iterations: int = 50, scp_tol: float = 1e-6,
                tol: float = 1e-8, dynamics: PathDynamics | None = None) -> OptimalTiming:
    """The best rest-to-rest timing of ``path`` with joint jerks |d^3 q_i / dt^3| <= joint_jerk_max (rad/s^3, a
    scalar or [n]) besides the torque and speed limits: "time" (the least time) or "thesis" (the least eq. 5.2
    energy for a motion of duration <= ``duration`` s). Returns an ``OptimalTiming`` whose scaling is a
    ``JerkGridScaling`` (None when infeasible), global_optimum False (a local optimum of the sequential convex
    programming; every iterate meets the true limits), lower_bound the optimum without jerk limits in this
    formulation, iterations the cone programs solved (at most scp_iterations + 2 for "time", twice that for
    "thesis", whose least-time answer comes first). Infeasible limits or a duration below the jerk-limited
    least time are an answer with ``feasible`` False (min_time: that least time where it exists). Raises
    ValueError for an objective or robot this formulation does not cover (viscous friction), TimingError if
    the solver fails."""
    if objective not in JERK_OBJECTIVES:
        raise ValueError(f"joint jerk limits support the objectives {JERK_OBJECTIVES}, got {objective!r}")
    if objective != "time" and (duration is None or not duration > 0.0):
        raise ValueError(f"an energy objective needs a duration > 0, got {duration!r}")
    n = robot.n_joints
    jmax = np.broadcast_to(np.asarray(joint_jerk_max, float), (n,)).copy()
    if not np.all((jmax > 0.0) & np.isfinite(jmax)):
        raise ValueError(f"joint_jerk_max must be finite and > 0, got {joint_jerk_max!r}")
    t0 = _time.perf_counter()
    pd = dynamics if dynamics is not None else path_dynamics(robot, path, intervals)
    K = (pd.s.shape[0] - 1) // 2
    if K < 3:
        raise ValueError(f"joint jerk limits need intervals >= 3, got {K}")
    if np.any(pd.C != 0.0):
        raise ValueError("joint jerk limits are not supported with viscous friction in the drives")
    pts = path_points(path, jnp.asarray(pd.s))
    pj = _Jerk(pd, np.asarray(pts.ddq), np.asarray(pts.dddq), K, n, pd.length / K)
    clock = {"setup": _time.perf_counter() - t0, "solve": 0.0, "count": 0}

    def solve(objective, duration, beta):
        def build():
            built = _build(robot, pj, objective, duration, jmax, beta)
            return built.prog, built

        sol, data, built = timed_solve(build, clock, tol)
        if sol.status not in SOLVED and sol.status not in INFEASIBLE:
            raise TimingError(f"the conic solver stopped with status {sol.status} after {sol.iterations} "
                              "iterations")
        return built, sol, data

    def descend(objective, duration, b, a, value):
        """The sequential convex programming from the feasible node values (b, a) of objective ``value``."""
        last = None
        for _ in range(scp_iterations):
            beta = _point_b(K, pj.h, b, a)[_jerk_rows(K)[1]]
            built, sol, data = solve(objective, duration, beta)
            if sol.status not in SOLVED:  # the previous iterate stays the answer (it meets the limits)
                break
            last = (sol, data)
            b, a = sol.x[built.b], sol.x[built.a]
            change = abs(sol.objective - value)
            value = float(sol.objective)
            if change <= scp_tol * max(abs(value), 1e-12):
                break
        return b, a, value, last

    common = dict(objective=objective, global_optimum=False, intervals=K)

    def infeasible(status, min_time):
        return OptimalTiming(False, None, value=float("nan"), duration=float("nan"), min_time=min_time,
                             status=status, kkt=None, lower_bound=None, iterations=clock["count"],
                             setup_s=clock["setup"], solve_s=clock["solve"], **common)

    static = np.abs(pd.G[[0, -1]] + pd.coulomb[[0, -1]]) > np.asarray(robot.tau_max) * (1.0 - LIMIT_MARGIN)
    if np.any(static):  # the rests' torques are constants: no timing holds them
        return infeasible("PrimalInfeasible", None)
    built, sol, data = solve("time", None, None)
    if sol.status in INFEASIBLE:
        return infeasible(sol.status, None)
    b, a = sol.x[built.b], sol.x[built.a]
    lower = float(sol.objective)
    # the first feasible point: slowed down until its jerk meets the program's (margined) limits
    lam = min(1.0, _jerk_ratio(pj, jmax * (1.0 - LIMIT_MARGIN), b, a) ** (-1.0 / 3.0)) * (1.0 - 1e-9)
    b, a, value, last = descend("time", None, b * lam**2, a * lam**2, lower / lam)
    min_time = value
    if objective == "thesis":
        if duration < min_time:
            return infeasible("PrimalInfeasible", min_time)
        _, relaxed, _ = solve("thesis", duration, None)
        lower = float(relaxed.objective) if relaxed.status in SOLVED else None
        lam = min_time / duration
        b, a, value, last = descend("thesis", duration, b * lam**2, a * lam**2, np.inf)
    if last is None:  # no program after the start was solved: nothing certifies the answer
        return infeasible("NoSolution", min_time if objective == "thesis" else None)
    sol, data = last
    scaling = JerkGridScaling(jnp.asarray(pd.s[0::2]), jnp.asarray(np.maximum(b, 0.0)), jnp.asarray(a))
    exact = float(scaling.duration)
    if objective == "thesis" and exact > duration:  # Simpson's time against the exact one: end by the bound
        scale = (exact / duration) ** 2
        scaling = JerkGridScaling(scaling.s, scaling.b * scale, scaling.a * scale)
        exact = float(scaling.duration)
    return OptimalTiming(True, scaling, value=value, duration=exact,
                         min_time=min_time if objective == "time" else None, status=sol.status,
                         kkt=kkt_residuals(sol, data), lower_bound=lower, iterations=clock["count"],
                         setup_s=clock["setup"], solve_s=clock["solve"], **common)
