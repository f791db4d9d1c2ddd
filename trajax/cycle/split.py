"""The least energy of a cycle at a given motion time T: the split of T between the moves and each move's
index_m.

The problem min sum_k E_k(m_k, t_k) s.t. sum_k t_k = T, every move feasible (thesis eqs. 5.2, 5.7 per move)
separates into one function of time per move, E_k*(t) = min over feasible index_m of E_k(index_m, t):

* ``cycle_energy_tables`` + ``min_plus_split``: E_k*(t) = min_m E_k(m, t) tabulated on a uniform t grid
  t_j = j h and an index_m grid, then min_{sum t_k = T} sum_k E_k*(t_k) by a min-plus convolution of the
  tables (exact on the grid, every T = j h at once: the E*(T) trade-off curve, ``energy_curve``).
* ``move_profiles``, ``polish_split`` and ``marginals``: the continuous optimum from E_k*(t), a function of
  time per move with its one-sided derivatives (an accurate inner minimisation over index_m: the frontier
  r = 1 solved from tf_min, the envelope theorem), and the KKT condition of min sum_k E_k*(t_k) s.t.
  sum_k t_k = T, t_k >= tmin_k: one multiplier mu = -lambda between every interior move's one-sided marginals
  dE_k*/dt_k (equal marginals where E_k* is smooth; E_k* has kinks where the constraint binding on its
  frontier moves to the next sample), dE_k*/dt_k >= mu at a bound. The polish brackets mu and every t_k at
  once (every point evaluated feasible, sum_k t_k = T to rounding).
* ``exact_cycle_energy``: the grid optimum, then the polish and its optimality condition, at one T.

Units: s, J, J/s; index_m dimensionless.
"""

from __future__ import annotations

import functools
from typing import NamedTuple, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from trajax.batching import map_chunks, pad_rows
from trajax.cycle.min_time import CycleTime, MoveTime
from trajax.cycle.stacked import CycleEvaluator, cycle_summary
from trajax.evaluators.path_tables import path_summary, tf_min
from trajax.exact import TF_MARGIN
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN

# ----------------------------------------------------------------------------------------------------------
# Tables and the min-plus convolution
# ----------------------------------------------------------------------------------------------------------

class EnergyTables(NamedTuple):
    """E_k*(t_j) = min over the index_m grid of E_k(m, t_j), t_j = j h (j = 0 .. J), +inf where no index_m is
    feasible (and at j = 0)."""

    h: float  # s, the t step
    t: np.ndarray  # [J + 1] s
    index_m: np.ndarray  # [M] the index_m grid
    energy: np.ndarray  # [K, J + 1] J
    best_m: np.ndarray  # [K, J + 1] the minimising index_m (NaN where infeasible)


@functools.partial(jax.jit, static_argnames=("samples", "profile"))
def _feasible_energy(tables, robot, index_m, tf, *, samples, profile):
    s = path_summary(tables, robot, index_m, tf, samples=samples, profile=profile)
    return (jnp.where(s.feasible, s.energy, jnp.inf),)


def cycle_energy_tables(cycle: CycleEvaluator, h: float, n_steps: int, index_m_grid: np.ndarray,
                        chunk: int = 16384) -> EnergyTables:
    """Tabulate E_k*(t) on t_j = j h, j = 1 .. n_steps, over ``index_m_grid`` [M] (every move, the same
    compiled chunk program). Cost: K M n_steps trajectories."""
    m = np.asarray(index_m_grid, np.float64)
    t = h * np.arange(n_steps + 1, dtype=np.float64)
    mm, tt = np.meshgrid(m, t[1:], indexing="ij")
    flat_m, flat_t = mm.ravel(), tt.ravel()
    energy = np.full((cycle.n_moves, n_steps + 1), np.inf)
    best = np.full((cycle.n_moves, n_steps + 1), np.nan)
    chunk = int(min(chunk, flat_m.size))
    for k, ev in enumerate(cycle.moves):
        fn = functools.partial(_feasible_energy, ev.tables, ev.robot, samples=ev.samples, profile=ev.profile)
        (e,) = map_chunks(fn, (flat_m, flat_t), chunk)
        e = e.reshape(m.size, n_steps)
        i = np.argmin(e, axis=0)
        energy[k, 1:] = e[i, np.arange(n_steps)]
        best[k, 1:] = np.where(np.isfinite(energy[k, 1:]), m[i], np.nan)
    return EnergyTables(float(h), t, m, energy, best)


class GridSplit(NamedTuple):
    """The min-plus convolution of K tables: the best split of every total T_j = j h."""

    total: np.ndarray  # [J + 1] J, min over splits with sum_k j_k = j of sum_k E_k*(j_k h) (+inf: none)
    steps: np.ndarray  # [J + 1, K] int, the minimising j_k (-1 where infeasible)


def min_plus_split(tables: EnergyTables) -> GridSplit:
    """min_{j_1 + ... + j_K = j} sum_k E_k[j_k] for every j, exactly, by K - 1 min-plus convolutions with
    backtracking (O(K J^2))."""
    e = tables.energy
    k_moves, n = e.shape
    total = e[0].copy()
    choice = []  # per later move: the j_k chosen for every running total j
    idx = np.arange(n)
    for k in range(1, k_moves):
        # cand[j, i] = total[j - i] + e[k, i] for i <= j
        diff = idx[:, None] - idx[None, :]
        cand = np.where(diff >= 0, total[np.clip(diff, 0, None)] + e[k][None, :], np.inf)
        i = np.argmin(cand, axis=1)
        total = cand[idx, i]
        choice.append(i)
    steps = np.full((n, k_moves), -1, dtype=np.int64)
    for j in range(n):
        if not np.isfinite(total[j]):
            continue
        rest = j
        for k in range(k_moves - 1, 0, -1):
            steps[j, k] = choice[k - 1][rest]
            rest -= steps[j, k]
        steps[j, 0] = rest
    return GridSplit(total, steps)


# ----------------------------------------------------------------------------------------------------------
# Continuous refinement and the optimality condition
# ----------------------------------------------------------------------------------------------------------
#
# The problem  min sum_k E_k(m_k, t_k)  s.t.  sum_k t_k = T,  r_k(m_k, t_k) <= 1,  m_k in [lo, hi]  separates into
# one function of time per move,
#
#   E_k*(t) = min { E_k(m, t) : m in [lo, hi], tf_min_k(m) <= t }      (r_k(m, t) <= 1  <=>  t >= tf_min_k(m)),
#
# and the outer problem  min sum_k E_k*(t_k)  s.t.  sum_k t_k = T,  t_k >= tmin_k = min_m tf_min_k(m).
#
# The inner minimum (``move_profiles``). tf_min_k does not depend on t: it falls from m = lo to the move's
# time-optimal index_m* and rises beyond, so the feasible index_m at t form the interval [a(t), b(t)] around
# index_m*, whose ends (the frontier r = 1) are roots of tf_min_k(m) = t, bracketed on tf_min's values on
# both branches and refined by safeguarded secant steps. E_k(., t) is quasi-convex in m on it (measured on
# the experiments' moves), so its minimiser is a where dE/dm(a) >= 0, b where dE/dm(b) <= 0, else the root
# of dE/dm in (a, b), refined the same way (or a kink of E in m, where a sample's torque changes sign and
# dE/dm jumps across zero: the minimiser then follows the kink as t moves).
#
# Its derivative (envelope theorem). At a root of dE/dm inside the frontier, dE*/dt = dE/dt there (at a kink
# in m, the weighted mean of dE/dt on its two sides that keeps the minimiser on it). On the frontier m = a(t)
# the minimiser moves with t: dE*/dt = dE/dt + dE/dm da/dt, da/dt = -(dr/dt)/(dr/dm) on the constraint r = 1
# that binds there (forward mode: the derivative of the sample and joint that attain the max). r is a max over
# the N samples and the joints, so the binding constraint changes along the frontier (at N = 201 the torque
# peak moves to the next sample every ~0.02 in index_m, with a jump of ~10 % in da/dt): E* has a kink there,
# a convex one (|da/dt| drops across it), and an optimum often sits exactly at one, since a whole range of
# multipliers meets there. A sample's torque changing sign makes another convex kink (|tau| in eq. 5.2).
#
# The outer problem (``polish_split``). The KKT condition with a multiplier mu = -lambda: every move above
# its bound has D-_k(t_k) <= mu <= D+_k(t_k), its one-sided derivatives (equal marginals where E_k* is
# smooth), a move at its bound D+_k(tmin_k) >= mu. With E_k* convex the responses t_k(mu) are monotone, and
# so is sum_k t_k(mu); both are bracketed at once: each sweep evaluates dE_k*/dt at ``_SWEEP_POINTS`` times
# across every move's bracket (one batched evaluation for all moves; E_k* is differentiable at all of them but
# a null set), which bounds sum_k t_k(mu) from both sides for every mu, hence mu* to an interval and every t_k
# to a narrower bracket, by ~_SWEEP_POINTS / (K + 1) a sweep. Kinks and bounds need no special case: a bracket
# closes onto a kink, whose one-sided marginals are then dE*/dt at the bracket's two ends. Every inner minimiser
# is feasible by construction (t >= tf_min(m) (1 + FRONTIER_RTOL), stepped inwards where rounding puts it
# outside), the answer is checked by the evaluator, sum_k t_k = T to rounding, and it is kept only when it is
# no worse than the grid optimum it starts from (it is better unless some E_k* is not convex there).

POLISH_BATCH = 64  # rows per batched call of the polish and the optimality report (one compiled shape [64, K])
BOUND_RTOL = 1e-9  # a move is at its bound when t_k <= tmin_k (1 + BOUND_RTOL)
MARGINAL_RTOL = 1e-6  # the optimality condition's stated tolerance (relative to the common marginal)
FRONTIER_RTOL = 1e-12  # the frontier is solved at tf_min(m) = t / (1 + FRONTIER_RTOL): feasible by a margin
_BRANCH_NODES = 128  # tf_min nodes per branch (lo .. index_m*, index_m* .. hi) bracketing the frontier
_SWEEP_POINTS = POLISH_BATCH  # times per move and sweep of the outer bracketing
_ROOT_ITERS = 80  # cap on root-finding steps (each a batched call)
_FRONTIER_TOL = 4e-15  # index_m: the frontier refined to a few units in the last place (E* is linear in it)
_STATIONARY_TOL = 1e-9  # index_m: a root (or a kink) of dE/dm: E* is quadratic (linear) in its error


class Split(NamedTuple):
    """One cycle answer at a motion time T: per move index_m, tf (sum = T), energy, ratio."""

    index_m: np.ndarray  # [K]
    tf: np.ndarray  # [K] s
    energy: np.ndarray  # [K] J
    ratio: np.ndarray  # [K] max(torque, speed) ratio
    feasible: bool

    @property
    def total(self) -> float:
        return float(np.sum(self.energy))


def evaluate_split(cycle: CycleEvaluator, index_m, tf) -> Split:
    """The Split of given (index_m [K], tf [K]) on the tables."""
    rows = lambda x: pad_rows(np.asarray(x, np.float64)[None, :], POLISH_BATCH)  # the polish's one shape
    s = cycle(rows(index_m), rows(tf))
    r = np.maximum(np.asarray(s.max_torque_ratio[0]), np.asarray(s.max_speed_ratio[0]))
    return Split(np.asarray(index_m, float), np.asarray(tf, float), np.asarray(s.energy[0]), r,
                 bool(np.all(np.asarray(s.feasible[0]))))


def _candidate_energies(cycle: CycleEvaluator, index_m, tf) -> np.ndarray:
    """Total energy [P] of candidate cycles (index_m, tf [P, K]); +inf where a move is infeasible or some
    t_k <= 0 (evaluated in batches of POLISH_BATCH rows)."""
    tf = np.asarray(tf, np.float64)

    def feasible_energy(m, t):
        s = cycle(m, t)
        return s.feasible, s.energy

    feasible, energy = map_chunks(feasible_energy, (np.asarray(index_m, np.float64), np.maximum(tf, 1e-9)),
                                  POLISH_BATCH)
    ok = np.all(feasible, axis=1) & np.all(tf > 0, axis=1)
    return np.where(ok, np.sum(energy, axis=1), np.inf)


@functools.partial(jax.jit, static_argnames=("samples", "profile"))
def _tf_min_rows(stacked, robot, index_m, *, samples, profile):
    """tf_min [P, K] s of every move at index_m [P, K] (``path_tables.tf_min`` vmapped over the moves)."""
    fn = lambda tab, m: tf_min(tab, robot, m, samples=samples, profile=profile)
    return jax.vmap(fn, in_axes=(0, 1), out_axes=1)(stacked, index_m)


@functools.partial(jax.jit, static_argnames=("samples", "profile"))
def _partials_rows(stacked, robot, index_m, tf, *, samples, profile):
    """At (index_m, tf) [P, K]: E, dE/dm, dE/dt, r, dr/dm, dr/dt [P, K] (r = max(torque, speed) ratio, +inf
    where the evaluation is not ok), by forward-mode differentiation of the path evaluator (at a max over
    samples, the derivative of the constraint that attains it)."""
    def f(m, t):
        s = cycle_summary(stacked, robot, m, t, samples=samples, profile=profile)
        return s.energy, jnp.where(s.ok, jnp.maximum(s.max_torque_ratio, s.max_speed_ratio), jnp.inf)

    one, zero = jnp.ones_like(index_m), jnp.zeros_like(index_m)
    basis = (jnp.stack([one, zero]), jnp.stack([zero, one]))  # d/dm, d/dt: one primal, two tangents
    (e, r), (de, dr) = jax.vmap(lambda dm, dt: jax.jvp(f, (index_m, tf), (dm, dt)), out_axes=(None, 0))(*basis)
    return e, de[0], de[1], r, dr[0], dr[1]


def _rows(cycle: CycleEvaluator, fn, *arrays) -> tuple:
    """fn(stacked, robot, *[POLISH_BATCH, K] arrays) applied to [R, K] arrays in calls of POLISH_BATCH rows
    (``trajax.batching.map_chunks``, the last call padded): fn's output leaves as [R, K] numpy arrays."""
    call = functools.partial(fn, cycle.stacked, cycle.robot, samples=cycle.samples, profile=cycle.profile)
    return map_chunks(call, tuple(np.asarray(a, np.float64) for a in arrays), POLISH_BATCH)


class Floors(NamedTuple):
    """Each move's least time: t_k >= tmin_k, attained at index_m*_k."""

    tmin: np.ndarray  # [K] s, feasible (the minimum time with trajax.exact.TF_MARGIN)
    index_m: np.ndarray  # [K]


def move_floors(cycle: CycleEvaluator, floors: Optional[Sequence] = None) -> Floors:
    """The Floors of ``floors`` (K MoveTime, e.g. ``CycleTime.moves``) or, without them, of tf_min on 256
    index_m per move zoomed in four times (64 points within two spacings of the best)."""
    if floors is not None and all(isinstance(f, MoveTime) for f in floors):
        return Floors(np.array([f.tf for f in floors], float), np.array([f.index_m for f in floors], float))
    k_moves, lo, hi = cycle.n_moves, INDEX_M_MIN, INDEX_M_MAX
    m = np.repeat(np.linspace(lo, hi, 4 * POLISH_BATCH)[:, None], k_moves, 1)
    spacing = (hi - lo) / (4 * POLISH_BATCH - 1)
    for _ in range(5):
        (tm,) = _rows(cycle, _tf_min_rows, m)
        best = m[np.argmin(tm, axis=0), np.arange(k_moves)]
        m = np.clip(best + np.linspace(-2.0, 2.0, POLISH_BATCH)[:, None] * spacing, lo, hi)
        spacing *= 4.0 / (POLISH_BATCH - 1)
    (tm,) = _rows(cycle, _tf_min_rows, best[None])
    return Floors(tm[0] * (1.0 + TF_MARGIN), best)


class Branches(NamedTuple):
    """tf_min on the nodes of both branches of every move (falling to index_m*, rising beyond)."""

    left_m: np.ndarray  # [G, K] lo .. index_m*_k
    left_tf: np.ndarray  # [G, K] s
    right_m: np.ndarray  # [G, K] index_m*_k .. hi
    right_tf: np.ndarray  # [G, K] s


def move_branches(cycle: CycleEvaluator, floors: Floors) -> Branches:
    u = np.linspace(0.0, 1.0, _BRANCH_NODES)[:, None]
    left = INDEX_M_MIN + u * (floors.index_m - INDEX_M_MIN)[None]
    right = floors.index_m[None] + u * (INDEX_M_MAX - floors.index_m)[None]
    (tm,) = _rows(cycle, _tf_min_rows, np.concatenate([left, right]))
    return Branches(left, tm[:_BRANCH_NODES], right, tm[_BRANCH_NODES:])


def _bracketed_secant(fn, x_neg, f_neg, x_pos, f_pos, active, tol, ftol_neg=-1.0, ftol_pos=-1.0):
    """Roots on brackets [B] (f(x_neg) <= 0 < f(x_pos), either order) for the rows where ``active``: secant
    steps through the last two iterates, a bisection wherever the secant leaves the bracket or two steps
    have not halved it (Dekker's safeguard), and only bisections in a row after three of them (a root at a
    jump of f, such as dE/dm at a kink of E, defeats the secant); fn(x [B]) -> f
    [B] is one batched evaluation. Returns (x_neg, x_pos) within ``tol``, or both at x_neg where
    -ftol_neg <= f(x_neg) <= 0, or at x_pos where 0 < f(x_pos) <= ftol_pos (a root to the accuracy needed)."""
    x_neg, f_neg, x_pos, f_pos = (np.array(a, float) for a in (x_neg, f_neg, x_pos, f_pos))
    x_a, f_a, x_b, f_b = x_neg.copy(), f_neg.copy(), x_pos.copy(), f_pos.copy()  # the last two iterates
    width = np.abs(x_pos - x_neg)
    w_two, w_one = np.full(width.shape, np.inf), np.full(width.shape, np.inf)  # the widths 2 and 1 steps ago
    forced = np.zeros(width.shape, int)  # bisections forced so far: from the third on, a row only bisects
    for _ in range(_ROOT_ITERS):
        at_neg, at_pos = f_neg >= -ftol_neg, f_pos <= ftol_pos
        x_pos = np.where(active & at_neg, x_neg, x_pos)
        x_neg = np.where(active & ~at_neg & at_pos, x_pos, x_neg)
        width = np.abs(x_pos - x_neg)
        act = active & (width > tol)
        if not act.any():
            break
        with np.errstate(divide="ignore", invalid="ignore"):
            x = x_b - f_b * (x_b - x_a) / (f_b - f_a)
        secant = np.isfinite(x) & ((x - x_neg) * (x - x_pos) < 0) & (width <= 0.5 * w_two) & (forced < 3)
        forced = forced + (act & ~secant)
        x = np.where(act, np.where(secant, x, 0.5 * (x_neg + x_pos)), x_neg)
        f = fn(x)
        neg = act & (f <= 0)
        pos = act & ~(f <= 0)
        x_a, f_a = np.where(act, x_b, x_a), np.where(act, f_b, f_a)
        x_b, f_b = np.where(act, x, x_b), np.where(act, f, f_b)
        x_neg, f_neg = np.where(neg, x, x_neg), np.where(neg, f, f_neg)
        x_pos, f_pos = np.where(pos, x, x_pos), np.where(pos, f, f_pos)
        w_two, w_one = np.where(act, w_one, w_two), np.where(act, width, w_one)
        width = np.abs(x_pos - x_neg)
    return x_neg, x_pos


class Profiles(NamedTuple):
    """E_k*(t) and its one-sided derivatives at times t [B, K]."""

    t: np.ndarray  # [B, K] s
    index_m: np.ndarray  # [B, K], the minimiser m*_k(t) (feasible)
    energy: np.ndarray  # [B, K] J, E_k*(t)
    d_minus: np.ndarray  # [B, K] J/s, dE*/dt (-inf at the bound t <= tmin_k: t cannot fall)
    d_plus: np.ndarray  # [B, K] J/s, dE*/dt (the derivative on the side of t where the binding constraint
    #                     of the frontier point binds: E* is differentiable except at isolated kinks)
    dE_dm: np.ndarray  # [B, K] J, dE/dm at the minimiser
    frontier: np.ndarray  # [B, K] int: -1 / +1 the minimiser is the frontier's lower / upper end, 0 inside
    ratio: np.ndarray  # [B, K] r at the minimiser (<= 1)


def move_profiles(cycle: CycleEvaluator, floors: Floors, branches: Branches, t) -> Profiles:
    """E_k*(t) = min over feasible index_m of E_k(index_m, t), its minimiser and its one-sided derivatives, for
    every move at times t [B, K] >= tmin_k (see the comment above ``POLISH_BATCH``)."""
    lo, hi = INDEX_M_MIN, INDEX_M_MAX
    t = np.asarray(t, float)
    nb, k_moves = t.shape
    tt = t / (1.0 + FRONTIER_RTOL)
    # the frontier: the feasible run of nodes around index_m* on each branch, then its ends refined
    g = _BRANCH_NODES
    bad_l = branches.left_tf[None] > tt[:, None]  # [B, G, K]
    last_bad = np.where(bad_l.any(1), g - 1 - np.argmax(bad_l[:, ::-1], axis=1), -1)  # [B, K]
    bad_r = branches.right_tf[None] > tt[:, None]
    first_bad = np.where(bad_r.any(1), np.argmax(bad_r, axis=1), g)
    kk = np.arange(k_moves)[None]
    has_a, has_b = last_bad >= 0, first_bad < g
    ia, ib = np.clip(last_bad, 0, g - 2), np.clip(first_bad, 1, g - 1)
    xa_bad, xa_ok = branches.left_m[ia, kk], branches.left_m[ia + 1, kk]
    xb_ok, xb_bad = branches.right_m[ib - 1, kk], branches.right_m[ib, kk]
    fa_bad, fa_ok = branches.left_tf[ia, kk] - tt, branches.left_tf[ia + 1, kk] - tt
    fb_ok, fb_bad = branches.right_tf[ib - 1, kk] - tt, branches.right_tf[ib, kk] - tt
    tt2 = np.concatenate([tt, tt])

    def frontier_fn(x):
        (tm,) = _rows(cycle, _tf_min_rows, x.reshape(2 * nb, k_moves))
        return (tm - tt2).ravel()

    x_ok, _ = _bracketed_secant(frontier_fn, np.concatenate([xa_ok, xb_ok]).ravel(),
                            np.concatenate([fa_ok, fb_ok]).ravel(), np.concatenate([xa_bad, xb_bad]).ravel(),
                            np.concatenate([fa_bad, fb_bad]).ravel(), np.concatenate([has_a, has_b]).ravel(),
                            _FRONTIER_TOL, ftol_neg=1e-16)
    x_ok = x_ok.reshape(2 * nb, k_moves)
    a = np.where(has_a, x_ok[:nb], lo)
    b = np.where(has_b, x_ok[nb:], hi)
    # the minimiser of the quasi-convex E(., t) on [a, b]
    pe = _rows(cycle, _partials_rows, np.concatenate([a, b]), np.concatenate([t, t]))
    em_a, em_b = pe[1][:nb], pe[1][nb:]
    at_a = em_a >= 0
    at_b = ~at_a & (em_b <= 0)
    # E flat on [a, b] to rounding (a vertical lift: its energy is the potential-energy gain): a will do
    flat = (np.abs(em_a) + np.abs(em_b)) * (b - a) <= 1e-14 * np.abs(pe[0][:nb])
    at_a = at_a | (flat & ~at_b)
    inside = ~at_a & ~at_b

    def slope_fn(x):
        return _rows(cycle, _partials_rows, x.reshape(nb, k_moves), t)[1].ravel()

    m = np.where(at_a, a, b)
    x_neg, x_pos = m.copy(), m.copy()
    if inside.any():
        xn, xp = _bracketed_secant(slope_fn, a.ravel(), em_a.ravel(), b.ravel(), em_b.ravel(), inside.ravel(),
                                   _STATIONARY_TOL, 1e-13, 1e-13)
        x_neg = np.where(inside, xn.reshape(nb, k_moves), m)
        x_pos = np.where(inside, xp.reshape(nb, k_moves), m)
        m = np.where(inside, 0.5 * (x_neg + x_pos), m)
    side = np.where(at_a & has_a, -1, np.where(at_b & has_b, 1, 0))
    e, e_m, e_t, r, r_m, r_t = _rows(cycle, _partials_rows, m, t)
    for step in 2.0 ** np.arange(8):  # rounding on the frontier: step inwards until feasible
        bad = ~(r <= 1.0)
        if not bad.any():
            break
        m = np.where(bad, m - side * step * 1e-14 * (hi - lo), m)
        e, e_m, e_t, r, r_m, r_t = _rows(cycle, _partials_rows, m, t)
    # on the frontier the minimiser moves along the constraint that binds there: dm/dt = -(dr/dt) / (dr/dm)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = -r_t / r_m
    d = e_t + np.where((side != 0) & np.isfinite(v), e_m * v, 0.0)
    if inside.any():
        # inside, the minimiser is a root of dE/dm or a kink of E in m (where a sample's torque changes sign:
        # dE/dm jumps from - to + across it, and the minimiser follows the kink as t moves). Either way, from
        # the partials on both sides of the final bracket (dE/dm = g- <= 0 and g+ >= 0, dE/dt = h-, h+), E*
        # moves along the curve where the two sides meet: dE*/dt = (h- g+ - h+ g-) / (g+ - g-), a weighted
        # mean of h- and h+ (= dE/dt at a smooth root, to the bracket's width).
        pn = _rows(cycle, _partials_rows, np.concatenate([x_neg, x_pos]), np.concatenate([t, t]))
        g_neg, g_pos = np.minimum(pn[1][:nb], 0.0), np.maximum(pn[1][nb:], 0.0)
        h_neg, h_pos = pn[2][:nb], pn[2][nb:]
        jump = g_pos - g_neg
        w_pos = np.where(jump > 0, -g_neg / np.where(jump > 0, jump, 1.0), 0.5)
        d = np.where(inside, (1.0 - w_pos) * h_neg + w_pos * h_pos, d)
    d_minus = np.where(t <= floors.tmin[None], -np.inf, d)
    return Profiles(t, m, e, d_minus, d, e_m, side, r)


class Marginals(NamedTuple):
    """The optimality (KKT) condition of min sum_k E_k*(t_k) s.t. sum_k t_k = T, t_k >= tmin_k, with
    E_k*(t) = min over feasible index_m of E_k(index_m, t):

    one multiplier mu = -lambda in the subdifferential of every move above its bound (the marginals dE_k*/dt_k
    all equal mu where E_k* is smooth; at a kink, mu between its one-sided marginals), and dE_k*/dt_k >= mu
    at a move's bound t_k = tmin_k (more time saves it less than it costs the others: a vertical lift whose
    energy is the potential-energy gain has dE/dt = 0 and sits at its bound).

    Each move's marginals are read at both ends of an interval of times [t_lo_k, t_hi_k] holding t_k: the
    polish's final brackets (which hold the optimum), or t_k itself for a split given from outside. By
    convexity the subdifferential anywhere in it lies within [D_k(t_lo), D_k(t_hi)] (D- = -inf at a bound),
    so the condition reads: [max_k D_k(t_lo_k), min_k D_k(t_hi_k)] is not empty; ``spread`` is by how much it
    is, relative to |mu|. A kink shows as a move whose two ends differ (its bracket closes onto the kink)."""

    dE_dt: np.ndarray  # [K] J/s: dE_k*/dt_k at t_k (where kinked, the one-sided value nearest mu; bound: D+)
    dE_dt_minus: np.ndarray  # [K] J/s, dE_k*/dt at t_lo_k (-inf at a bound)
    dE_dt_plus: np.ndarray  # [K] J/s, dE_k*/dt at t_hi_k
    dE_dm: np.ndarray  # [K] J, dE_k/dm_k at the minimiser index_m*_k(t_k)
    index_m: np.ndarray  # [K], the minimiser of E_k*(t_k)
    interior: np.ndarray  # [K] bool: t_k above its bound
    limited: np.ndarray  # [K] bool: the minimiser on the frontier r_k = 1 (the move's limits active)
    kinked: np.ndarray  # [K] bool: interior with D+ - D- > MARGINAL_RTOL |mu| (a kink of E_k* at t_k)
    at_bound: np.ndarray  # [K] bool: t_k <= tmin_k (1 + BOUND_RTOL)
    common: float  # J/s, mu: the middle of [max D-, min D+] (NaN when every move is at its bound)
    interval: tuple  # (max_k D-_k, min_k D+_k) J/s: the multipliers that fit
    spread: float  # max(0, max D- - min D+) / |mu|: 0 when the condition holds exactly
    smooth_spread: float  # (max - min) / |mu| of dE_k*/dt_k over the interior moves where E_k* is smooth
    bound_ok: bool  # every move at its bound has D+_k >= mu - MARGINAL_RTOL |mu|
    holds: bool  # spread <= MARGINAL_RTOL
    t_lo: np.ndarray  # [K] s
    t_hi: np.ndarray  # [K] s
    gap_bound: float  # J: sum_k (D+_k - D-_k)(t_hi_k - t_lo_k) over interior moves, a bound on the energy above
    #                   the optimum when the brackets hold it (NaN for a split given from outside)

    def to_json(self) -> dict:
        fin = lambda a: [float(x) if np.isfinite(x) else None for x in a]
        return {"dE_dt_J_per_s": fin(self.dE_dt), "dE_dt_minus_J_per_s": fin(self.dE_dt_minus),
                "dE_dt_plus_J_per_s": fin(self.dE_dt_plus), "dE_dm_J": self.dE_dm.tolist(),
                "index_m_star": self.index_m.tolist(), "interior": self.interior.tolist(),
                "limits_active": self.limited.tolist(), "kinked": self.kinked.tolist(),
                "at_bound": self.at_bound.tolist(), "common_marginal_J_per_s": self.common,
                "multiplier_interval_J_per_s": fin(self.interval), "relative_spread": self.spread,
                "smooth_moves_relative_spread": self.smooth_spread,
                "bound_moves_ok": self.bound_ok, "holds": self.holds, "tolerance": MARGINAL_RTOL,
                "t_bracket_s": [self.t_lo.tolist(), self.t_hi.tolist()],
                "energy_gap_bound_J": self.gap_bound if np.isfinite(self.gap_bound) else None,
                "condition": "one multiplier mu with D-_k <= mu <= D+_k for every move above its bound "
                             "(equal marginals dE_k*/dt_k where E_k* is smooth, mu between the one-sided "
                             "marginals at a kink) and D+_k >= mu at a bound t_k = tmin_k; E_k*(t) = min over "
                             "feasible index_m of E_k(index_m, t), D-_k and D+_k its derivative at the ends of "
                             "the bracket holding t_k; relative_spread = max(0, max D- - min D+) / |mu|"}


def _marginals(lo: Profiles, mid: Profiles, hi: Profiles, floors: Floors, gap: bool) -> Marginals:
    t = mid.t[0]
    at_bound = t <= floors.tmin * (1.0 + BOUND_RTOL)
    interior = ~at_bound
    d_minus = np.where(at_bound, -np.inf, lo.d_plus[0])
    d_plus = hi.d_plus[0]
    lo_mu, hi_mu = float(np.max(d_minus)), float(np.min(d_plus))
    mu = 0.5 * (lo_mu + hi_mu) if np.isfinite(lo_mu) else float("nan")
    scale = abs(mu) if np.isfinite(mu) and mu != 0.0 else 1.0
    spread = max(0.0, lo_mu - hi_mu) / scale if np.isfinite(mu) else 0.0
    kinked = interior & (d_plus - d_minus > MARGINAL_RTOL * scale)
    d = np.where(at_bound, d_plus, np.clip(mu, d_minus, d_plus) if np.isfinite(mu) else mid.d_plus[0])
    d = np.where(interior & ~kinked, mid.d_plus[0], d)
    bound_ok = bool(np.all(d_plus[at_bound] >= (mu if np.isfinite(mu) else -np.inf) - MARGINAL_RTOL * scale))
    t_lo, t_hi = lo.t[0], hi.t[0]
    gap_bound = (float(np.sum((np.where(interior, d_plus - d_minus, 0.0)) * (t_hi - t_lo))) if gap
                 else float("nan"))
    smooth = d[interior & ~kinked]
    smooth_spread = float((smooth.max() - smooth.min()) / scale) if smooth.size >= 2 else 0.0
    return Marginals(d, d_minus, d_plus, mid.dE_dm[0], mid.index_m[0], interior, mid.frontier[0] != 0, kinked,
                     at_bound, mu, (lo_mu, hi_mu), spread, smooth_spread, bound_ok, bool(spread <= MARGINAL_RTOL),
                     t_lo, t_hi, gap_bound)


def _profiles_at(cycle, floors, branches, t_lo, t, t_hi) -> tuple[Profiles, Profiles, Profiles]:
    p = move_profiles(cycle, floors, branches, np.stack([t_lo, t, t_hi]))
    return tuple(Profiles(*(a[i:i + 1] for a in p)) for i in range(3))


def marginals(cycle: CycleEvaluator, split: Split, floors: Optional[Sequence] = None,
              branches: Optional[Branches] = None) -> Marginals:
    """The optimality condition at ``split``'s times, read at t_k itself (the marginals of E_k*, whatever the
    split's index_m). floors: the moves' minimum-time answers (K MoveTime) or a Floors; without them
    ``move_floors``."""
    fl = floors if isinstance(floors, Floors) else move_floors(cycle, floors)
    br = move_branches(cycle, fl) if branches is None else branches
    t = np.maximum(np.asarray(split.tf, float), fl.tmin)
    return _marginals(*_profiles_at(cycle, fl, br, t, t, t), fl, gap=False)


def _bracket_step(prof: Profiles, lower, upper, total):
    """One sweep of the outer bracketing: from dE*/dt at the sampled times [B, K], the multipliers c that are
    surely below mu* (sum_k of an upper bound on t_k(c) < T) and surely above (a lower bound > T), and each
    move's new bracket [a lower bound on t_k(mu_a), an upper bound on t_k(mu_b)] with mu_a, mu_b the nearest."""
    ts, dm, dp = prof.t, prof.d_minus, prof.d_plus
    cands = np.unique(np.concatenate([dm[np.isfinite(dm)], dp[np.isfinite(dp)]]))[:, None, None]
    low = np.max(np.where(dm[None] <= cands, ts[None], lower[None, None]), axis=1)  # [C, K] <= t_k(c)
    high = np.min(np.where(dp[None] >= cands, ts[None], upper[None, None]), axis=1)  # [C, K] >= t_k(c)
    ia = np.flatnonzero(np.sum(high, axis=1) < total)  # c < mu* (a prefix: the sums grow with c)
    ib = np.flatnonzero(np.sum(low, axis=1) > total)  # c > mu*
    new_lower = np.maximum(low[ia[-1]], lower) if ia.size else lower
    new_upper = np.minimum(high[ib[0]], upper) if ib.size else upper
    return new_lower, new_upper


BRACKET_RTOL = 1e-11  # the outer bracketing stops when every move's bracket is below BRACKET_RTOL T


def polish_split(cycle: CycleEvaluator, start: Split, steps: int = 60, *, floors: Optional[Sequence] = None,
                 branches: Optional[Branches] = None) -> tuple[Split, Marginals]:
    """The continuous optimum of sum_k E_k(m_k, t_k) s.t. sum_k t_k = sum_k start.tf_k, every move feasible,
    and its optimality condition: the outer bracketing (at most ``steps`` sweeps; it stops when every move's
    bracket is below BRACKET_RTOL T) over the inner minima of ``move_profiles``. Returns (the answer, its
    Marginals, read at the final brackets' ends); the answer is ``start`` where that is better (it is not
    when the E_k* are convex)."""
    total = float(np.sum(start.tf))
    fl = floors if isinstance(floors, Floors) else move_floors(cycle, floors)
    br = move_branches(cycle, fl) if branches is None else branches
    lower = fl.tmin.copy()
    upper = np.maximum(total - (np.sum(fl.tmin) - fl.tmin), fl.tmin)
    u = np.linspace(0.0, 1.0, _SWEEP_POINTS)[:, None]
    for _ in range(steps):
        if np.max(upper - lower) <= BRACKET_RTOL * total:
            break
        prof = move_profiles(cycle, fl, br, lower[None] + u * (upper - lower)[None])
        new_lower, new_upper = _bracket_step(prof, lower, upper, total)
        if np.any(new_lower > new_upper):  # dE*/dt not monotone in t (non-convex, or rounding): stop here
            break
        lower, upper = new_lower, new_upper
    span = float(np.sum(upper - lower))
    theta = float(np.clip((total - np.sum(lower)) / span, 0.0, 1.0)) if span > 0 else 0.0
    t = lower + theta * (upper - lower)
    k = int(np.argmax(t - fl.tmin))
    t[k] = total - (np.sum(t) - t[k])  # sum_k t_k = T to rounding, on the move farthest from its bound
    lo, mid, hi = _profiles_at(cycle, fl, br, lower, t, upper)
    best = evaluate_split(cycle, mid.index_m[0], t)
    if best.feasible and (not start.feasible or best.total <= start.total):
        return best, _marginals(lo, mid, hi, fl, gap=True)
    return start, marginals(cycle, start, fl, br)


# ----------------------------------------------------------------------------------------------------------
# The exact answer at one T, and the E*(T) curve
# ----------------------------------------------------------------------------------------------------------

class CycleEnergy(NamedTuple):
    """Minimum cycle energy at motion time T (dwells excluded)."""

    method: str  # "exact" or "ga"
    feasible: bool
    motion_time: float  # s, T
    min_motion_time: float  # s, sum_k min_m tf_min_k
    split: Optional[Split]  # the answer (None when infeasible)
    grid_split: Optional[Split]  # exact: the min-plus grid optimum before the polish
    marginals: Optional[Marginals]
    ga: Optional[tuple] = None  # method "ga": the GA run (a trajax.cycle.ga.CycleGAResult)


def _split_from_grid(cycle, tables: EnergyTables, steps_row) -> Split:
    k = np.arange(cycle.n_moves)
    m = tables.best_m[k, steps_row]
    return evaluate_split(cycle, m, steps_row * tables.h)


def exact_cycle_energy(cycle: CycleEvaluator, total: float, min_time, *, t_steps: int = 512,
                       index_m_grid: Optional[np.ndarray] = None, polish_steps: int = 60) -> CycleEnergy:
    """Minimum of sum_k E_k(m_k, t_k) subject to sum_k t_k = T = ``total`` and every move feasible: tables on
    t_j = j T / t_steps (the min-plus optimum is exact on that grid and on ``index_m_grid``, default 257 points),
    then ``polish_split`` (at most ``polish_steps`` bracketing sweeps; 0: the grid optimum, with its optimality
    condition) and its ``Marginals``. min_time: the CycleTime of ``min_cycle_time_exact`` (its moves' (index_m,
    tf) are the bounds t_k >= tmin_k of the polish and of the optimality condition) or just the minimum motion
    time (the bounds then from ``move_floors``). T below the minimum motion time is an answer: feasible
    False."""
    min_motion_time = min_time.motion_time if isinstance(min_time, CycleTime) else float(min_time)
    if total < min_motion_time:
        return CycleEnergy("exact", False, float(total), float(min_motion_time), None, None, None)
    grid_m = np.linspace(INDEX_M_MIN, INDEX_M_MAX, 257) if index_m_grid is None else np.asarray(index_m_grid)
    tables = cycle_energy_tables(cycle, total / t_steps, t_steps, grid_m)
    split = min_plus_split(tables)
    if not np.isfinite(split.total[t_steps]):  # T above the minimum but finer than the grid can split
        return CycleEnergy("exact", False, float(total), float(min_motion_time), None, None, None)
    grid_split = _split_from_grid(cycle, tables, split.steps[t_steps])
    floors = move_floors(cycle, min_time.moves if isinstance(min_time, CycleTime) else None)
    if polish_steps:
        best, mg = polish_split(cycle, grid_split, polish_steps, floors=floors)
    else:
        best, mg = grid_split, marginals(cycle, grid_split, floors)
    return CycleEnergy("exact", True, float(total), float(min_motion_time), best, grid_split, mg)


class EnergyCurve(NamedTuple):
    """E*(T) on T_j = j h from the min-plus convolution (grid optima; +inf below the minimum cycle time)."""

    motion_time: np.ndarray  # [J + 1] s
    energy: np.ndarray  # [J + 1] J
    steps: np.ndarray  # [J + 1, K]
    tables: EnergyTables


def energy_curve(cycle: CycleEvaluator, t_max: float, t_steps: int = 512,
                 index_m_grid: Optional[np.ndarray] = None) -> EnergyCurve:
    """The energy-cycle-time trade-off curve E*(T) for T in (0, t_max] (motion time), one table."""
    grid_m = np.linspace(INDEX_M_MIN, INDEX_M_MAX, 257) if index_m_grid is None else np.asarray(index_m_grid)
    tables = cycle_energy_tables(cycle, t_max / t_steps, t_steps, grid_m)
    split = min_plus_split(tables)
    return EnergyCurve(tables.t, split.total, split.steps, tables)
