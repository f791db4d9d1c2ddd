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
* ``polish_split``: continuous refinement of (m_k, t_k) from the grid optimum by a safeguarded projected
  method (constrained Newton steps on the moves' 2 x 2 models, projected gradient, compass moves, moves put
  at their bound tmin_k; every iterate feasible with sum_k t_k = T exactly), and ``marginals``, the KKT
  condition of min sum_k E_k*(t_k) s.t. sum_k t_k = T, t_k >= tmin_k: the interior moves share one marginal
  dE_k/dt_k = -lambda, a move at its bound may have dE_k/dt_k >= -lambda.
* ``ga_cycle_energy``: the thesis's binary GA over a genome of K index_m genes and K - 1 time-fraction
  genes (20 bits each), one batched evaluation of the whole population x K moves per generation.

Units: m, rad, s, J. Joint indices 1-based.
"""

from __future__ import annotations

import functools
import itertools
from typing import NamedTuple, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from trajax.errors import RouteError
from trajax.evaluators.common import DEFAULT_SAMPLES, Summary
from trajax.evaluators.path_tables import DEFAULT_GRID, PathEvaluator, PathTables, build_tables, path_summary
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


def min_cycle_time_exact(cycle: CycleEvaluator, dwells: Sequence[float], *, bits: int = 20,
                         chunk: Optional[int] = None) -> CycleTime:
    """Exact minimum cycle time: per move the closed-form tf_min over all 2^bits genomes of index_m, refined
    (``trajax.exact.exact_min_time``); the sum plus the dwells. Raises NoFeasibleTrajectory (naming no move)
    when a move admits no finite time."""
    from trajax.exact import exact_min_time

    moves = []
    for ev in cycle.moves:
        ex = exact_min_time(ev, bits=bits) if chunk is None else exact_min_time(ev, bits=bits, chunk=chunk)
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
    rows = lambda x: np.repeat(np.asarray(x, np.float64)[None, :], POLISH_BATCH, 0)  # the polish's one shape
    s = cycle(rows(index_m), rows(tf))
    r = np.maximum(np.asarray(s.max_torque_ratio[0]), np.asarray(s.max_speed_ratio[0]))
    return Split(np.asarray(index_m, float), np.asarray(tf, float), np.asarray(s.energy[0]), r,
                 bool(np.all(np.asarray(s.feasible[0]))))


@functools.partial(jax.jit, static_argnames=("samples", "profile"))
def _local_model(stacked, robot, index_m, tf, *, samples, profile):
    """Per move at (index_m [K], tf [K]): E_k [K] J, its gradient [K, 2] over (index_m, tf) (J, J/s), its
    Hessian [K, 2, 2] and the gradient [K, 2] of the max ratio r_k (one compiled program for the polish's
    steps and the optimality report)."""
    def one(tab, m, t):
        fn = lambda x: path_summary(tab, robot, x[0], x[1], samples=samples, profile=profile).energy

        def ratio(x):
            s = path_summary(tab, robot, x[0], x[1], samples=samples, profile=profile)
            return jnp.maximum(s.max_torque_ratio, s.max_speed_ratio)

        x = jnp.stack([m, t])
        return fn(x), jax.grad(fn)(x), jax.hessian(fn)(x), jax.grad(ratio)(x)

    return jax.vmap(one)(stacked, index_m, tf)


def local_model(cycle: CycleEvaluator, index_m, tf):
    """(E [K] J, grad [K, 2] over (index_m, tf), Hessian [K, 2, 2], grad r [K, 2]) of every move at
    (index_m, tf)."""
    out = _local_model(cycle.stacked, cycle.robot, jnp.asarray(index_m, jnp.float64), jnp.asarray(tf, jnp.float64),
                       samples=cycle.samples, profile=cycle.profile)
    return tuple(np.asarray(a) for a in out)


BOUND_RTOL = 1e-9  # a move is at its bound when t_k <= tmin_k (1 + BOUND_RTOL)
LIMIT_TOL = 1e-6  # ... and its limits are active inside its range when r_k >= 1 - LIMIT_TOL
MARGINAL_RTOL = 1e-4  # the optimality condition's stated tolerance (relative to the common marginal)


class Marginals(NamedTuple):
    """The optimality (KKT) condition of min sum_k E_k*(t_k) s.t. sum_k t_k = T, t_k >= tmin_k, with
    E_k*(t) = min over feasible index_m of E_k(index_m, t):

    every interior move (t_k > tmin_k) has the same marginal dE_k*/dt_k = -lambda; a move at its bound
    t_k = tmin_k may have dE_k*/dt_k >= -lambda (more time saves it less than it costs the others: a vertical
    lift whose energy is the potential-energy gain has dE/dt = 0 and sits at its bound). dE_k*/dt_k is
    dE_k/dt_k where the move's limits are inactive (r_k < 1; index_m inside its range with dE_k/dm_k = 0, or
    held at an end of it: the envelope theorem), and the derivative along the limit r_k = 1 where they are
    active (index_m then moves with t_k: dE*/dt = dE/dt - dE/dm (dr/dt) / (dr/dm))."""

    dE_dt: np.ndarray  # [K] J/s, dE_k*/dt_k as above
    dE_dm: np.ndarray  # [K] J, dE_k/dm_k
    interior: np.ndarray  # [K] bool: t_k above its bound
    limited: np.ndarray  # [K] bool: interior with its limits active (r_k >= 1 - LIMIT_TOL)
    at_bound: np.ndarray  # [K] bool: t_k <= tmin_k (1 + BOUND_RTOL) (False for every move without bounds)
    common: float  # J/s, the mean dE_k*/dt_k over the interior moves (-lambda; NaN without one)
    spread: float  # (max - min) / |common| of dE_k*/dt_k over the interior moves (0 with fewer than 2)
    bound_ok: bool  # every move at its bound has dE_k/dt_k >= common - MARGINAL_RTOL |common|
    holds: bool  # spread <= MARGINAL_RTOL and bound_ok

    def to_json(self) -> dict:
        return {"dE_dt_J_per_s": self.dE_dt.tolist(), "dE_dm_J": self.dE_dm.tolist(),
                "interior": self.interior.tolist(), "limits_active": self.limited.tolist(),
                "at_bound": self.at_bound.tolist(), "common_marginal_J_per_s": self.common,
                "relative_spread": self.spread, "bound_moves_ok": self.bound_ok, "holds": self.holds,
                "tolerance": MARGINAL_RTOL,
                "condition": "dE_k*/dt_k equal (= -lambda) over the interior moves (t_k > tmin_k); "
                             "dE_k*/dt_k >= -lambda at a move's bound t_k = tmin_k"}


def _bounds(floors, k_moves):
    if floors is None:
        return np.zeros(k_moves), np.full(k_moves, np.nan)
    return np.array([f.tf for f in floors], float), np.array([f.index_m for f in floors], float)


def marginals(cycle: CycleEvaluator, split: Split, floors: Optional[Sequence[MoveTime]] = None) -> Marginals:
    """The optimality condition at ``split``; floors: the moves' minimum-time answers (their tf are the
    bounds tmin_k), or None (no move is then at a bound)."""
    _, g, _, gr = local_model(cycle, split.index_m, split.tf)
    dm, dt = g[:, 0], g[:, 1].copy()
    tmin, _ = _bounds(floors, cycle.n_moves)
    at_bound = (split.tf <= tmin * (1.0 + BOUND_RTOL)) if floors is not None else np.zeros(cycle.n_moves, bool)
    interior = ~at_bound
    limited = interior & (split.ratio >= 1.0 - LIMIT_TOL) & (np.abs(gr[:, 0]) > 0)
    dt[limited] -= dm[limited] * gr[limited, 1] / gr[limited, 0]
    sel = dt[interior]
    common = float(sel.mean()) if sel.size else float("nan")
    spread = float((sel.max() - sel.min()) / abs(common)) if sel.size >= 2 and common != 0.0 else 0.0
    scale = abs(common) if np.isfinite(common) else 0.0
    bound_ok = bool(np.all(dt[at_bound] >= (common if np.isfinite(common) else -np.inf) - MARGINAL_RTOL * scale))
    return Marginals(dt, dm, interior, limited, at_bound, common, spread, bound_ok,
                     bool(spread <= MARGINAL_RTOL and bound_ok))


POLISH_BATCH = 64  # candidates per batched evaluation of the polish (one compiled shape [64, K])


def _newton_direction(g, h, free, m_fixed):
    """The step (dm [K], dt [K]) minimising the moves' quadratic models subject to sum_k dt_k = 0 over the
    free moves (dt = dm = 0 elsewhere, dm = 0 where index_m is held at its range's end); each 2 x 2 Hessian
    made positive definite (eigenvalues clamped)."""
    k_moves = g.shape[0]
    dm, dt = np.zeros(k_moves), np.zeros(k_moves)
    inv = np.zeros((k_moves, 2, 2))
    for k in np.flatnonzero(free):
        hk = h[k].copy()
        if m_fixed[k]:
            hk[0, :] = hk[:, 0] = 0.0
            hk[0, 0] = 1.0
        w, v = np.linalg.eigh(0.5 * (hk + hk.T))
        floor = 1e-8 * max(float(np.max(np.abs(w))), 1e-300)
        inv[k] = (v / np.maximum(np.abs(w), floor)) @ v.T
        if m_fixed[k]:
            inv[k][0, :] = inv[k][:, 0] = 0.0
    gi = np.einsum("kij,kj->ki", inv, g)  # H^-1 g per move
    denom = float(np.sum(inv[free, 1, 1]))
    lam = -float(np.sum(gi[free, 1])) / denom if denom > 0 else 0.0
    step = -(gi + lam * inv[:, :, 1])
    dm[free], dt[free] = step[free, 0], step[free, 1]
    return dm, dt


def polish_split(cycle: CycleEvaluator, start: Split, steps: int = 60, *,
                 floors: Optional[Sequence[MoveTime]] = None, lo: float = INDEX_M_MIN,
                 hi: float = INDEX_M_MAX) -> Split:
    """Refine a feasible split continuously, keeping sum_k t_k = T exactly and every iterate feasible.

    A safeguarded projected method on (index_m_k, t_k): each step evaluates, in one batched call, the
    constrained Newton step of the moves' 2 x 2 quadratic models (sum dt_k = 0 over the free moves; index_m
    held at its range's ends where the gradient points out) and the projected gradient, each on a ladder of
    step lengths 1, 1/2, ..., a compass of time transfers between every pair of moves and of index_m moves
    (sizes shrinking when nothing improves), and, with ``floors`` (the moves' minimum-time answers), each move
    put at its bound (index_m*_k, tmin_k) with its spare time shared by the others. The best feasible
    candidate that lowers the energy is taken, so the answer is never worse than ``start``; infeasible
    candidates (a ratio above 1, t_k below tmin_k) are simply not taken."""
    k_moves = cycle.n_moves
    total = float(np.sum(start.tf))
    m, t, e = np.asarray(start.index_m, float).copy(), np.asarray(start.tf, float).copy(), start.total
    tmin, mstar = _bounds(floors, k_moves)
    step_t, step_m = 0.25 * float(np.min(t)), 0.05 * (hi - lo)
    ladder = 2.0 ** -np.arange(24)
    for _ in range(steps):
        _, g, h, gr = local_model(cycle, m, t)
        r = evaluate_split(cycle, m, t).ratio
        at_bound = (t <= tmin * (1.0 + BOUND_RTOL)) if floors is not None else np.zeros(k_moves, bool)
        free = ~at_bound
        limited = free & (r >= 1.0 - LIMIT_TOL) & (np.abs(gr[:, 0]) > 0)
        m_fixed = ((m <= lo) & (g[:, 0] > 0)) | ((m >= hi) & (g[:, 0] < 0))
        cm, ct = [], []
        for k in np.flatnonzero(limited):  # along its limit r_k = 1: index_m follows t_k, pulled inside
            others = free & ~limited
            if not others.any():
                continue
            v = -gr[k, 1] / gr[k, 0]  # dm/dt on r_k = const
            pull = -np.sign(gr[k, 0]) * max(abs(v), 1e-3)
            for sgn in (-1.0, 1.0):
                for kappa in (0.0, 0.1, 1.0):
                    d = sgn * step_t * ladder[:12]
                    mm = np.repeat(m[None], d.size, 0)
                    tt = np.repeat(t[None], d.size, 0)
                    mm[:, k] += d * v + kappa * np.abs(d) * pull
                    tt[:, k] += d
                    tt[:, others] -= (d / others.sum())[:, None]
                    cm.append(mm)
                    ct.append(tt)
        newton_free = free & ~limited
        if newton_free.sum() >= 1:
            dm, dt = _newton_direction(g, h, newton_free, m_fixed)
            cm.append(m[None] + ladder[:, None] * dm[None])
            ct.append(t[None] + ladder[:, None] * dt[None])
            gm = np.where(newton_free & ~m_fixed, -g[:, 0], 0.0)
            gt = np.where(newton_free, -(g[:, 1] - g[newton_free, 1].mean()), 0.0)
            scale = max(np.max(np.abs(gt)) / step_t, np.max(np.abs(gm)) / step_m, 1e-300)
            cm.append(m[None] + ladder[:16, None] * gm[None] / scale)
            ct.append(t[None] + ladder[:16, None] * gt[None] / scale)
        for i, j in itertools.permutations(range(k_moves), 2):
            tt = t.copy()
            tt[i] -= step_t
            tt[j] += step_t
            cm.append(m[None])
            ct.append(tt[None])
        for k in range(k_moves):
            for s in (-step_m, step_m):
                mm = m.copy()
                mm[k] += s
                cm.append(mm[None])
                ct.append(t[None])
        if floors is not None:
            for k in np.flatnonzero(free):
                others = free.copy()
                others[k] = False
                if not others.any():
                    continue
                mm, tt = m.copy(), t.copy()
                mm[k], tt[k] = mstar[k], tmin[k]
                tt[others] += (t[k] - tmin[k]) / others.sum()
                cm.append(mm[None])
                ct.append(tt[None])
        cm, ct = np.concatenate(cm), np.concatenate(ct)
        cm = np.clip(cm, lo, hi)
        ct[:, -1] = total - np.sum(ct[:, :-1], axis=1)  # sum_k t_k = T to rounding
        energy = _candidate_energies(cycle, cm, ct)
        i = int(np.argmin(energy))
        if energy[i] < e - 1e-15 * abs(e):
            m, t, e = cm[i], ct[i], float(energy[i])
        else:
            step_t, step_m = step_t / 8.0, step_m / 8.0
            if step_t < 1e-13 * total and step_m < 1e-13 * (hi - lo):
                break
    out = evaluate_split(cycle, m, t)
    return out if out.feasible and out.total <= start.total else start


def _candidate_energies(cycle: CycleEvaluator, index_m, tf) -> np.ndarray:
    """Total energy [P] of candidate cycles (index_m, tf [P, K]); +inf where a move is infeasible or some
    t_k <= 0 (evaluated in batches of POLISH_BATCH rows)."""
    p = index_m.shape[0]
    pad = (-p) % POLISH_BATCH
    mm = np.concatenate([index_m, np.repeat(index_m[:1], pad, 0)])
    tt = np.concatenate([tf, np.repeat(tf[:1], pad, 0)])
    out = []
    for a in range(0, mm.shape[0], POLISH_BATCH):
        tb = np.maximum(tt[a:a + POLISH_BATCH], 1e-9)
        s = cycle(mm[a:a + POLISH_BATCH], tb)
        ok = np.all(np.asarray(s.feasible), axis=1) & np.all(tt[a:a + POLISH_BATCH] > 0, axis=1)
        out.append(np.where(ok, np.sum(np.asarray(s.energy), axis=1), np.inf))
    return np.concatenate(out)[:p]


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


def exact_cycle_energy(cycle: CycleEvaluator, total: float, min_time, *, t_steps: int = 512,
                       index_m_grid: Optional[np.ndarray] = None, polish_steps: int = 60) -> CycleEnergy:
    """Minimum of sum_k E_k(m_k, t_k) subject to sum_k t_k = T = ``total`` and every move feasible: tables on
    t_j = j T / t_steps (the min-plus optimum is exact on that grid and on ``index_m_grid``, default 257 points),
    then ``polish_split``. min_time: the CycleTime of ``min_cycle_time_exact`` (its moves' (index_m, tf) are
    the bounds t_k >= tmin_k of the polish and of the optimality condition) or just the minimum motion time
    (no bounds). T below the minimum motion time is an answer: feasible False."""
    floors = min_time.moves if isinstance(min_time, CycleTime) else None
    min_motion_time = min_time.motion_time if isinstance(min_time, CycleTime) else float(min_time)
    if total < min_motion_time:
        return CycleEnergy("exact", False, float(total), float(min_motion_time), None, None, None)
    grid_m = np.linspace(INDEX_M_MIN, INDEX_M_MAX, 257) if index_m_grid is None else np.asarray(index_m_grid)
    tables = cycle_energy_tables(cycle, total / t_steps, t_steps, grid_m)
    split = min_plus_split(tables)
    if not np.isfinite(split.total[t_steps]):  # T above the minimum but finer than the grid can split
        return CycleEnergy("exact", False, float(total), float(min_motion_time), None, None, None)
    grid_split = _split_from_grid(cycle, tables, split.steps[t_steps])
    best = polish_split(cycle, grid_split, polish_steps, floors=floors) if polish_steps else grid_split
    return CycleEnergy("exact", True, float(total), float(min_motion_time), best, grid_split,
                       marginals(cycle, best, floors))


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

    return ga.fresh_state(key, cfg, jnp.inf)


# Elites a cycle's GA keeps by default. The thesis's GA (no elites) loses the best of a 60-bit genome to
# crossover and mutation: on route 1 + a line (1.4 x the minimum motion time, N = 51) seed 0 stops 1.4e-4
# above the exact split, seed 1 2.8e-6; with 2 elites 5.9e-10 and 7.0e-8.
CYCLE_ELITES = 2


def cycle_ga_config(n_moves: int, population: int = 100, max_generations: int = 300, tol: float = 1e-6,
                    converge_count: int = 96, elitism: int = CYCLE_ELITES, mutation_rate: float = 0.0025):
    """The thesis's GA settings for a genome of 2K - 1 genes of 20 bits (0.25 % of the bits mutated), with
    ``CYCLE_ELITES`` elites."""
    from trajax.optimisers.ga import GAConfig

    bits = GENE_BITS * (2 * n_moves - 1)
    return GAConfig(population=population, bits=bits, mutation_bits=int(round(mutation_rate * population * bits)),
                    tol=tol, max_generations=max_generations, elitism=elitism,
                    converge_count=min(converge_count, population), lo=0.0, hi=1.0)


def ga_cycle_energy(cycle: CycleEvaluator, total: float, floors, key, cfg=None) -> CycleEnergy:
    """Minimum cycle energy at motion time T by the binary GA over (m_1 .. m_K, K - 1 time fractions).

    floors: the moves' minimum-time answers (K MoveTime, e.g. ``CycleTime.moves``) or K lower bounds on tf
    (s); T below their sum is an answer, feasible False. cfg: ``cycle_ga_config(K, ...)`` (default)."""
    moves = list(floors) if all(isinstance(f, MoveTime) for f in floors) else None
    floors = np.asarray([f.tf for f in moves] if moves else floors, float)
    if total < floors.sum():
        return CycleEnergy("ga", False, float(total), float(floors.sum()), None, None, None)
    cfg = cycle_ga_config(cycle.n_moves) if cfg is None else cfg
    res = _ga_cycle(cycle.stacked, cycle.robot, key, jnp.asarray(floors), jnp.asarray(total, jnp.float64), cfg=cfg,
                    samples=cycle.samples, profile=cycle.profile)
    split = evaluate_split(cycle, np.asarray(res.index_m), np.asarray(res.tf))
    return CycleEnergy("ga", split.feasible, float(total), float(floors.sum()), split, None,
                       marginals(cycle, split, moves), res)
