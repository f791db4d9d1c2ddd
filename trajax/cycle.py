"""Work cycles: K rest-to-rest moves through waypoints, with dwells (a pick -> lift -> place -> return cycle).

Each move k is a joint path q_k(s) (``trajax.joint_path``) run with its own time profile from rest to rest
(thesis eq. 2.28 per move: sigma(0) = 0, sigma(1) = 1, sigma' = sigma'' = 0 at both ends), so the moves'
dynamics are independent and every cycle quantity separates over the moves:

  cycle energy  E = sum_k E_k(m_k, t_k)            (thesis eq. 5.2 per move; a dwell costs nothing under it),
  cycle time    T_cycle = sum_k t_k + sum_k dwell_k,
  feasibility   every move feasible (torque and speed ratios <= 1, thesis eq. 5.7).

Blending through waypoints (moves that do not stop) is out of scope: it couples the moves' dynamics.

Pieces:

* ``continue_line`` / ``check_meeting``: consecutive moves meet in the same pose (within ``MEET_POSE_TOL`` m
  and rad) and the same joint configuration (within ``MEET_Q_TOL`` rad, angles compared modulo 2 pi); a line
  move after another move takes the IK branch (closed form) or the seed (numerical IK) that starts where
  the previous move ended. A gap or a jump is a ``RouteError`` whose ``field`` names the move.
* ``CycleEvaluator``: the moves' path-dynamics tables stacked along a leading axis [K, ...]; one batched call
  evaluates a population x K moves (``path_summary`` vmapped over the moves).
* ``min_cycle_time_exact`` (the closed-form tf_min over the 2^20 genomes per move, ``trajax.exact``) and
  ``min_cycle_time_ga`` (the thesis's GA + bisection per move, ``trajax.optimisers.trajectory_ga``): with
  rest-to-rest moves, min T = sum_k min_m tf_min_k(m) + dwells.
* ``cycle_energy_tables`` + ``min_plus_split``: E_k*(t) = min_m E_k(m, t) tabulated on a uniform t grid
  t_j = j h and an index_m grid, then min_{sum t_k = T} sum_k E_k*(t_k) by a min-plus convolution of the
  tables (exact on the grid, every T = j h at once: the E*(T) trade-off curve).
* ``polish_split``: continuous refinement of (m_k, t_k) from the grid optimum with optax's L-BFGS on
  m_k = lo + (hi - lo) sigmoid(a_k), t = T softmax(z) (so sum_k t_k = T exactly), and the optimality check:
  at an interior optimum the marginal energies dE_k/dt_k are equal across moves (a Lagrange multiplier).
* ``ga_cycle_energy``: the thesis's binary GA over a genome of K index_m genes and K - 1 time-fraction
  genes (20 bits each), one batched evaluation of the whole population x K moves per generation.

Units: m, rad, s, J. Joint indices 1-based.
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import NamedTuple, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax

from trajax.errors import RouteError
from trajax.evaluators.common import DEFAULT_SAMPLES, Summary
from trajax.evaluators.path_tables import (DEFAULT_GRID, PathEvaluator, PathTables, build_tables, path_summary,
                                           tf_min)
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN
from trajax.route import Branch, Route

MEET_POSE_TOL = 1e-9  # m (position) and rad (orientation): consecutive moves meet in the same pose
MEET_Q_TOL = 1e-6  # rad: ... and in the same joint configuration (modulo 2 pi)
_PATH_NODES = 1025  # nodes on which a path's end configurations are read (as the position-limit check does)


# ----------------------------------------------------------------------------------------------------------
# Meeting of consecutive moves
# ----------------------------------------------------------------------------------------------------------

def wrapped(dq) -> np.ndarray:
    """Angle differences mapped to [-pi, pi) (rad)."""
    return (np.asarray(dq) + np.pi) % (2.0 * np.pi) - np.pi


def path_end_configurations(path) -> tuple[np.ndarray, np.ndarray]:
    """(q at s = 0, q at s = L) [n] rad of a joint path, read from its continuation on 1025 nodes."""
    from trajax.joint_path import _path_q

    s = jnp.linspace(0.0, 1.0, _PATH_NODES) * path.length
    q = np.asarray(_path_q(path, s))
    return q[0], q[-1]


def pose_gap(robot, q_a, q_b) -> tuple[float, float]:
    """(position gap m, orientation gap rad) between the tool poses of q_a and q_b [n]."""
    from trajax.kinematics import fk
    from trajax.route import rotation_log

    pa, pb = fk(robot, jnp.asarray(q_a)), fk(robot, jnp.asarray(q_b))
    dp = float(np.linalg.norm(np.asarray(pa.position) - np.asarray(pb.position)))
    dr = float(np.linalg.norm(rotation_log(np.asarray(pa.rotation).T @ np.asarray(pb.rotation))))
    return dp, dr


class Meeting(NamedTuple):
    """How move k + 1 starts where move k ended (0-based k)."""

    move: int  # k + 1, the later move (0-based)
    position_gap: float  # m
    orientation_gap: float  # rad
    joint_gap: float  # rad, max over joints, modulo 2 pi


def check_meeting(robot, paths: Sequence, labels: Sequence[str], *, pose_tol: float = MEET_POSE_TOL,
                  q_tol: float = MEET_Q_TOL) -> list[Meeting]:
    """Check that every move starts in the pose and configuration where the previous one ended.

    paths: the K joint paths; labels: K names for the error's ``field`` (e.g. "moves[2]"). Raises RouteError
    naming the later move of the first pair that does not meet (a gap in the pose, or a jump in the joints).
    Returns one Meeting per consecutive pair.
    """
    out = []
    ends = [path_end_configurations(p) for p in paths]
    for k in range(1, len(paths)):
        q_end, q_start = ends[k - 1][1], ends[k][0]
        dp, dr = pose_gap(robot, q_end, q_start)
        dq = float(np.max(np.abs(wrapped(q_start - q_end))))
        if dp > pose_tol or dr > pose_tol:
            raise RouteError(f"does not start where move {k} ends: a gap of {dp:.3g} m and {dr:.3g} rad in the "
                             f"tool pose (tolerance {pose_tol:g})", field=labels[k])
        if dq > q_tol:
            raise RouteError(f"starts in the pose where move {k} ends but in another joint configuration: a jump of "
                             f"{dq:.3g} rad (tolerance {q_tol:g} rad)", field=labels[k])
        out.append(Meeting(k, dp, dr, dq))
    return out


def pose_of(robot, q) -> tuple[np.ndarray, np.ndarray]:
    """(position [3] m, rotation [3, 3]) of the tool at q [n] (forward kinematics)."""
    from trajax.kinematics import fk

    p = fk(robot, jnp.asarray(q, jnp.float64))
    return np.asarray(p.position), np.asarray(p.rotation)


def line_from(start, rotation, end, rotation_end=None) -> Route:
    """A Cartesian line move from a pose (start [3] m, rotation [3, 3]) to ``end`` [3] m, keeping the
    orientation or turning to ``rotation_end`` [3, 3] (the route of ``trajax.route.make_route`` for poses given
    as matrices: the start of a move that begins where the previous one ended)."""
    from trajax.route import rotation_log

    start, end, rotation = (np.asarray(x, float) for x in (start, end, rotation))
    turn = np.zeros(3) if rotation_end is None else rotation_log(rotation.T @ np.asarray(rotation_end, float))
    moves = np.linalg.norm(end - start) >= 1e-9
    turns = np.linalg.norm(turn) >= 1e-9
    if not moves and not turns:
        raise RouteError("must differ from the move's start (zero-length move)", field="end")
    return Route(jnp.asarray(start), jnp.asarray(end if moves else start), jnp.asarray(rotation),
                 jnp.asarray(turn), "turn" if turns else "line")


ALL_BRANCHES = tuple(Branch(*b) for b in itertools.product((1, -1), repeat=3))


def continue_line(robot, route: Route, q_prev, branch: Optional[Branch] = None, *, q_tol: float = MEET_Q_TOL):
    """The joint path of a Cartesian line move that starts in the configuration q_prev [n] rad where the
    previous move ended (branch and seed continuity).

    PUMA-class arms (closed form): ``branch`` when given (checked), else the geometric branch whose start
    configuration is q_prev (the 8 branches tried). Other arms: the numerical IK seeded with q_prev. Raises
    RouteError when no such path starts within ``q_tol`` rad of q_prev (a jump between the moves).
    """
    from trajax.joint_path import closed_form_path, numerical_ik_path
    from trajax.kinematics import Pose, check_route_reachable, ik

    q_prev = np.asarray(q_prev, float)
    if robot.ik_family == "puma":
        check_route_reachable(robot, route)
        pose = Pose(route.start, route.rotation)
        cands = [branch] if branch is not None else list(ALL_BRANCHES)
        gaps = [float(np.max(np.abs(wrapped(np.asarray(ik(robot, pose, b)) - q_prev)))) for b in cands]
        i = int(np.argmin(gaps))
        if gaps[i] > 1e-3:  # the closed form at a single pose: far from q_prev on every branch
            which = f"branch {tuple(cands[0])}" if branch is not None else "any IK branch"
            raise RouteError(f"no joint path of this line starts in the previous move's end configuration "
                             f"({which}: {gaps[i]:.3g} rad away)")
        path = closed_form_path(robot, route, cands[i])
    else:
        path = numerical_ik_path(robot, route, q_prev)
    q0, _ = path_end_configurations(path)
    gap = float(np.max(np.abs(wrapped(q0 - q_prev))))
    if gap > q_tol:
        raise RouteError(f"the line's joint path starts {gap:.3g} rad from the previous move's end configuration "
                         f"(tolerance {q_tol:g} rad): a jump between the moves")
    return path


# ----------------------------------------------------------------------------------------------------------
# The stacked evaluator
# ----------------------------------------------------------------------------------------------------------

def stack_tables(tables: Sequence[PathTables]) -> PathTables:
    """K tables (same grid, same joint count) as one PathTables with a leading [K] axis on every leaf."""
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *tables)


@functools.partial(jax.jit, static_argnames=("samples", "profile"))
def cycle_summary(stacked: PathTables, robot, index_m, tf, *, samples: int = DEFAULT_SAMPLES,
                  profile: str = "octic") -> Summary:
    """Summaries of a population of cycles: index_m [P, K], tf [P, K] -> Summary of [P, K] arrays (one batched
    call: ``path_summary`` vmapped over the K moves' stacked tables)."""
    fn = lambda tab, m, t: path_summary(tab, robot, m, t, samples=samples, profile=profile)
    s = jax.vmap(fn, in_axes=(0, 1, 1))(stacked, index_m, tf)
    return jax.tree_util.tree_map(lambda a: jnp.moveaxis(a, 0, 1), s)


class CycleEvaluator(NamedTuple):
    """The moves' path evaluators and their tables stacked [K, ...]."""

    robot: object
    moves: tuple  # K PathEvaluator
    stacked: PathTables
    samples: int
    profile: str

    @property
    def n_moves(self) -> int:
        return len(self.moves)

    def __call__(self, index_m, tf) -> Summary:
        """index_m [P, K], tf [P, K] -> Summary [P, K]."""
        dtype = self.stacked.coeffs.dtype
        return cycle_summary(self.stacked, self.robot, jnp.asarray(index_m, dtype), jnp.asarray(tf, dtype),
                             samples=self.samples, profile=self.profile)


def make_cycle_evaluator(robot, paths: Sequence, *, samples: int = DEFAULT_SAMPLES, profile: str = "octic",
                         grid: int = DEFAULT_GRID) -> CycleEvaluator:
    """Build every move's tables once (one compiled ``build_tables`` for all of them)."""
    tables = [build_tables(robot, p, grid=grid) for p in paths]
    moves = tuple(PathEvaluator(t, robot, samples, profile) for t in tables)
    return CycleEvaluator(robot, moves, stack_tables(tables), samples, profile)


# ----------------------------------------------------------------------------------------------------------
# Minimum cycle time
# ----------------------------------------------------------------------------------------------------------

class MoveTime(NamedTuple):
    """One move's minimum-time answer."""

    index_m: float
    tf: float  # s, feasible (the exact method adds trajax.exact.TF_MARGIN)
    energy: float  # J at (index_m, tf)
    ratio: float  # max(torque, speed) ratio at (index_m, tf)
    binding: str  # "torque" or "speed": the limit that sets tf
    joint: int  # 1-based joint of that limit
    feasible: bool


class CycleTime(NamedTuple):
    """The minimum cycle time: motion time sum_k tf_k plus the dwells."""

    method: str  # "exact" or "ga-bisection"
    feasible: bool
    motion_time: float  # s, sum_k tf_k
    dwell_time: float  # s
    cycle_time: float  # s, motion + dwells
    moves: tuple  # K MoveTime


def _move_time(ev: PathEvaluator, index_m: float, tf: float, feasible: bool = True) -> MoveTime:
    s = ev(jnp.asarray([index_m]), jnp.asarray([tf]))
    tr, sr = float(s.max_torque_ratio[0]), float(s.max_speed_ratio[0])
    binding, joint = ("torque", int(s.max_torque_joint[0])) if tr >= sr else ("speed", int(s.max_speed_joint[0]))
    return MoveTime(float(index_m), float(tf), float(s.energy[0]), max(tr, sr), binding, joint,
                    bool(feasible and bool(s.feasible[0])))


def _cycle_time(method, moves, dwells) -> CycleTime:
    motion = float(sum(m.tf for m in moves))
    dwell = float(sum(dwells))
    return CycleTime(method, all(m.feasible for m in moves), motion, dwell, motion + dwell, tuple(moves))


def min_cycle_time_exact(cycle: CycleEvaluator, dwells: Sequence[float], *, bits: int = 20) -> CycleTime:
    """Exact minimum cycle time: per move the closed-form tf_min over all 2^bits genomes of index_m, refined
    (``trajax.exact.exact_min_time``); the sum plus the dwells. Raises NoFeasibleTrajectory (naming no move)
    when a move admits no finite time."""
    from trajax.exact import exact_min_time

    moves = []
    for ev in cycle.moves:
        ex = exact_min_time(ev, bits=bits)
        moves.append(_move_time(ev, ex.index_m, ex.tf))
    return _cycle_time("exact", moves, dwells)


def min_cycle_time_ga(robot, paths: Sequence, dwells: Sequence[float], key, *, cycle: CycleEvaluator,
                      **bisection) -> CycleTime:
    """Minimum cycle time by the thesis's GA + successive bisection per move (one compiled program for every
    move: ``trajax.optimisers.trajectory_ga.ga_bisect_min_time``, keys ``fold_in(key, k)``). ``bisection``:
    that function's keyword settings (tf_init, tf_lo, tol_tf, ..., ga_cfg, samples, profile)."""
    from trajax.optimisers.bisection import to_bisection_result
    from trajax.optimisers.trajectory_ga import ga_bisect_min_time

    moves = []
    for k, (path, ev) in enumerate(zip(paths, cycle.moves)):
        res = to_bisection_result(ga_bisect_min_time(robot, path, jax.random.fold_in(key, k), **bisection))
        moves.append(_move_time(ev, res.index_m, res.tf, res.feasible))
    return _cycle_time("ga-bisection", moves, dwells)


# ----------------------------------------------------------------------------------------------------------
# Minimum energy at a given cycle time: tables and the min-plus convolution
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
    from trajax.batching import map_chunks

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
    s = cycle(jnp.asarray(index_m)[None, :], jnp.asarray(tf)[None, :])
    r = np.maximum(np.asarray(s.max_torque_ratio[0]), np.asarray(s.max_speed_ratio[0]))
    return Split(np.asarray(index_m, float), np.asarray(tf, float), np.asarray(s.energy[0]), r,
                 bool(np.all(np.asarray(s.feasible[0]))))


@functools.partial(jax.jit, static_argnames=("samples", "profile"))
def _energy_and_marginals(stacked, robot, index_m, tf, *, samples, profile):
    """Per move E_k, dE_k/dt_k, dE_k/dm_k at (index_m [K], tf [K])."""
    def one(tab, m, t):
        fn = lambda mm, tt: path_summary(tab, robot, mm, tt, samples=samples, profile=profile).energy
        e, (dm, dt) = jax.value_and_grad(fn, argnums=(0, 1))(m, t)
        return e, dt, dm

    return jax.vmap(one)(stacked, index_m, tf)


class Marginals(NamedTuple):
    """The optimality condition of a split: at an interior optimum, dE_k/dt_k = lambda for every move whose
    limits are inactive (r_k < 1), and dE_k/dm_k = 0 where index_m is inside its range."""

    dE_dt: np.ndarray  # [K] J/s
    dE_dm: np.ndarray  # [K] J
    interior: np.ndarray  # [K] bool: r_k < 1 - 1e-6 (the move's limits inactive)
    spread: float  # (max - min) / max |.| of dE_k/dt_k over the interior moves (0 with fewer than 2)


def marginals(cycle: CycleEvaluator, split: Split) -> Marginals:
    _, dt, dm = _energy_and_marginals(cycle.stacked, cycle.robot, jnp.asarray(split.index_m),
                                      jnp.asarray(split.tf), samples=cycle.samples, profile=cycle.profile)
    dt, dm = np.asarray(dt), np.asarray(dm)
    interior = split.ratio < 1.0 - 1e-6
    sel = dt[interior]
    spread = float((sel.max() - sel.min()) / np.max(np.abs(sel))) if sel.size >= 2 else 0.0
    return Marginals(dt, dm, interior, spread)


POLISH_PENALTY = 1e4  # J per unit of (r - 1)^2 above the limits (the polish keeps feasible iterates only)


@functools.partial(jax.jit, static_argnames=("samples", "profile", "steps"))
def _polish_split(stacked, robot, a0, z0, total, lo, hi, *, samples, profile, steps):
    def unpack(x):
        a, z = x
        return lo + (hi - lo) * jax.nn.sigmoid(a), total * jax.nn.softmax(z)

    def parts(x):
        m, t = unpack(x)
        fn = lambda tab, mm, tt: path_summary(tab, robot, mm, tt, samples=samples, profile=profile)
        s = jax.vmap(fn)(stacked, m, t)
        r = jnp.maximum(s.max_torque_ratio, s.max_speed_ratio)
        return jnp.sum(s.energy), jnp.all(s.feasible), r

    def loss(x):
        e, _, r = parts(x)
        return e + POLISH_PENALTY * jnp.sum(jnp.square(jnp.maximum(r - 1.0, 0.0)))

    opt = optax.lbfgs()
    x = (a0, z0)
    e0, ok0, _ = parts(x)
    best = (x, jnp.where(ok0, e0, jnp.inf))
    value_and_grad = optax.value_and_grad_from_state(loss)

    def body(carry, _):
        x, state, best = carry
        value, grad = value_and_grad(x, state=state)
        updates, state = opt.update(grad, state, x, value=value, grad=grad, value_fn=loss)
        x = optax.apply_updates(x, updates)
        e, ok, _ = parts(x)
        take = ok & (e < best[1])
        best = jax.tree_util.tree_map(lambda n, o: jnp.where(take, n, o), (x, e), best)
        return (x, state, best), None

    (_, _, best), _ = jax.lax.scan(body, (x, opt.init(x), best), None, length=steps)
    m, t = unpack(best[0])
    return m, t, best[1]


def _logit(p):
    p = np.clip(p, 1e-12, 1.0 - 1e-12)
    return np.log(p) - np.log1p(-p)


def polish_split(cycle: CycleEvaluator, start: Split, steps: int = 60, *, lo: float = INDEX_M_MIN,
                 hi: float = INDEX_M_MAX) -> Split:
    """Refine a feasible split continuously, keeping sum_k t_k = T: L-BFGS (optax) on
    m_k = lo + (hi - lo) sigmoid(a_k), t_k = T softmax(z)_k, minimising sum_k E_k + a quadratic penalty on
    r_k - 1 > 0; the best feasible iterate is kept, so the answer is never worse than ``start``."""
    total = float(np.sum(start.tf))
    a0 = _logit((np.asarray(start.index_m) - lo) / (hi - lo))
    z0 = np.log(np.asarray(start.tf) / total)
    m, t, e = _polish_split(cycle.stacked, cycle.robot, jnp.asarray(a0), jnp.asarray(z0), jnp.asarray(total),
                            jnp.asarray(lo), jnp.asarray(hi), samples=cycle.samples, profile=cycle.profile,
                            steps=steps)
    if not np.isfinite(float(e)):
        return start
    out = evaluate_split(cycle, np.asarray(m), np.asarray(t))
    return out if out.feasible and out.total <= start.total else start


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
    ga: Optional["CycleGAResult"] = None  # method "ga": the GA run


def _split_from_grid(cycle, tables: EnergyTables, steps_row) -> Split:
    k = np.arange(cycle.n_moves)
    m = tables.best_m[k, steps_row]
    return evaluate_split(cycle, m, steps_row * tables.h)


def exact_cycle_energy(cycle: CycleEvaluator, total: float, min_motion_time: float, *, t_steps: int = 512,
                       index_m_grid: Optional[np.ndarray] = None, polish_steps: int = 60) -> CycleEnergy:
    """Minimum of sum_k E_k(m_k, t_k) subject to sum_k t_k = T = ``total`` and every move feasible: tables on
    t_j = j T / t_steps (the min-plus optimum is exact on that grid and on ``index_m_grid``, default 257 points),
    then ``polish_split``. T below ``min_motion_time`` is an answer: feasible False."""
    if total < min_motion_time:
        return CycleEnergy("exact", False, float(total), float(min_motion_time), None, None, None)
    grid_m = np.linspace(INDEX_M_MIN, INDEX_M_MAX, 257) if index_m_grid is None else np.asarray(index_m_grid)
    tables = cycle_energy_tables(cycle, total / t_steps, t_steps, grid_m)
    split = min_plus_split(tables)
    if not np.isfinite(split.total[t_steps]):  # T above the minimum but finer than the grid can split
        return CycleEnergy("exact", False, float(total), float(min_motion_time), None, None, None)
    grid_split = _split_from_grid(cycle, tables, split.steps[t_steps])
    best = polish_split(cycle, grid_split, polish_steps) if polish_steps else grid_split
    return CycleEnergy("exact", True, float(total), float(min_motion_time), best, grid_split,
                       marginals(cycle, best))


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


# ----------------------------------------------------------------------------------------------------------
# The GA over the cycle
# ----------------------------------------------------------------------------------------------------------

GENE_BITS = 20


def decode_genes(bits, n_genes: int):
    """Genomes [..., G * 20] -> [..., G] in [0, 1] (each gene as ``trajax.optimisers.ga.decode`` on [0, 1])."""
    b = bits.reshape(bits.shape[:-1] + (n_genes, GENE_BITS)).astype(jnp.float64)
    w = 2.0 ** jnp.arange(GENE_BITS - 1, -1, -1, dtype=jnp.float64)
    return jnp.sum(b * w, axis=-1) / (2.0**GENE_BITS - 1.0)


def split_of_genes(u, floors, total, lo, hi):
    """Genes u [..., 2K - 1] -> (index_m [..., K], tf [..., K]): m_k = lo + (hi - lo) u_k; the slack
    T - sum_k floor_k shared by stick breaking of the K - 1 time-fraction genes (fraction_1 = u_K,
    fraction_k = u_{K+k-1} prod_{j<k} (1 - u_{K+j-1}), the last move the rest), tf_k = floor_k + slack
    fraction_k; every split of T with tf_k >= floor_k is reached."""
    k_moves = floors.shape[-1]
    m = lo + (hi - lo) * u[..., :k_moves]
    g = u[..., k_moves:]
    rest = jnp.cumprod(1.0 - g, axis=-1)
    lead = jnp.concatenate([jnp.ones_like(g[..., :1]), rest[..., :-1]], axis=-1)
    frac = jnp.concatenate([g * lead, rest[..., -1:]], axis=-1)
    return m, floors + (total - jnp.sum(floors)) * frac


class CycleGAResult(NamedTuple):
    index_m: jax.Array  # [K]
    tf: jax.Array  # [K]
    energy: jax.Array  # () J
    violation: jax.Array  # () max_k r_k - 1
    generations: jax.Array
    evaluations: jax.Array
    converged: jax.Array
    history_best: jax.Array  # [G]


@functools.partial(jax.jit, static_argnames=("cfg", "samples", "profile"))
def _ga_cycle(stacked, robot, key, floors, total, *, cfg, samples, profile):
    from trajax.optimisers import ga

    k_moves = floors.shape[0]
    n_genes = 2 * k_moves - 1
    lo, hi = INDEX_M_MIN, INDEX_M_MAX

    def fitness(genomes):
        m, t = split_of_genes(decode_genes(genomes, n_genes), floors, total, lo, hi)
        s = cycle_summary(stacked, robot, m, t, samples=samples, profile=profile)  # [P, K]: one batched call
        r = jnp.maximum(s.max_torque_ratio, s.max_speed_ratio)
        ok = jnp.all(s.ok, axis=1)
        return (jnp.where(ok, jnp.sum(s.energy, axis=1), jnp.inf),
                jnp.where(ok, jnp.max(r, axis=1) - 1.0, jnp.inf))

    key, k_init = jax.random.split(key)
    state = init_state(k_init, cfg)
    state = ga.tell(state, state.bits, fitness(state.bits))

    def cond(carry):
        s, _ = carry
        return (~s.converged) & (s.generation < cfg.max_generations)

    def body(carry):
        s, k = carry
        k, k_gen = jax.random.split(k)
        children = ga.ask(s, k_gen)
        return ga.tell(s, children, fitness(children)), k

    state, _ = jax.lax.while_loop(cond, body, (state, key))
    m, t = split_of_genes(decode_genes(state.best_bits, n_genes), floors, total, lo, hi)
    return CycleGAResult(m, t, state.best_objective, state.best_violation, state.generation, state.evaluations,
                         state.converged, state.history_best)


def init_state(key, cfg):
    """``trajax.optimisers.ga.init`` for a genome of several 20-bit genes (cfg.bits = G * 20 may exceed the
    scalar GA's 30-bit limit: the state's ``best_index_m`` is then meaningless and unused)."""
    from trajax.optimisers import ga

    P, B, G = cfg.population, cfg.bits, cfg.max_generations
    inf = jnp.asarray(jnp.inf, jnp.float64)
    return ga.GAState(
        bits=jax.random.bernoulli(key, 0.5, (P, B)).astype(jnp.uint8), objective=jnp.full((P,), jnp.inf),
        violation=jnp.full((P,), jnp.inf), best_bits=jnp.zeros((B,), jnp.uint8), best_index_m=inf,
        best_objective=inf, best_violation=inf, generation=jnp.zeros((), jnp.int32),
        converged=jnp.zeros((), bool), history_best=jnp.full((G,), jnp.inf), history_mean=jnp.full((G,), jnp.inf),
        evaluations=jnp.zeros((), jnp.int32), config=cfg)


def cycle_ga_config(n_moves: int, population: int = 100, max_generations: int = 300, tol: float = 1e-6,
                    converge_count: int = 96, elitism: int = 0, mutation_rate: float = 0.0025):
    """The thesis's GA settings for a genome of 2K - 1 genes of 20 bits (0.25 % of the bits mutated)."""
    from trajax.optimisers.ga import GAConfig

    bits = GENE_BITS * (2 * n_moves - 1)
    return GAConfig(population=population, bits=bits, mutation_bits=int(round(mutation_rate * population * bits)),
                    tol=tol, max_generations=max_generations, elitism=elitism,
                    converge_count=min(converge_count, population), lo=0.0, hi=1.0)


def ga_cycle_energy(cycle: CycleEvaluator, total: float, floors: Sequence[float], key, cfg=None) -> CycleEnergy:
    """Minimum cycle energy at motion time T by the binary GA over (m_1 .. m_K, K - 1 time fractions).

    floors [K]: per-move lower bounds on tf (the moves' minimum times); T below their sum is an answer,
    feasible False. cfg: ``cycle_ga_config(K, ...)`` (default)."""
    floors = np.asarray(floors, float)
    if total < floors.sum():
        return CycleEnergy("ga", False, float(total), float(floors.sum()), None, None, None)
    cfg = cycle_ga_config(cycle.n_moves) if cfg is None else cfg
    res = _ga_cycle(cycle.stacked, cycle.robot, key, jnp.asarray(floors), jnp.asarray(total, jnp.float64), cfg=cfg,
                    samples=cycle.samples, profile=cycle.profile)
    split = evaluate_split(cycle, np.asarray(res.index_m), np.asarray(res.tf))
    return CycleEnergy("ga", split.feasible, float(total), float(floors.sum()), split, None,
                       marginals(cycle, split), res)
