"""Work cycles: K rest-to-rest moves through waypoints, with dwells (a pick -> lift -> place -> return cycle).

Each move k is a joint path q_k(s) (``trajax.joint_path``) run with its own time profile from rest to rest
(thesis eq. 2.28 per move: sigma(0) = 0, sigma(1) = 1, sigma' = sigma'' = 0 at both ends), so the moves'
dynamics are independent and every cycle quantity separates over the moves:

  cycle energy  E = sum_k E_k(m_k, t_k)            (thesis eq. 5.2 per move; a dwell costs nothing under it),
  cycle time    T_cycle = sum_k t_k + sum_k dwell_k,
  feasibility   every move feasible (torque and speed ratios <= 1, thesis eq. 5.7).

A move may itself run through waypoints without stopping (``trajax.waypoints``: one joint path, one
profile); blending one move into the next is out of scope: it would couple the moves' dynamics.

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
* ``move_profiles``, ``polish_split`` and ``marginals``: the continuous optimum from E_k*(t) = min over feasible
  index_m of E_k(index_m, t), a function of time per move with its one-sided derivatives (an accurate inner
  minimisation over index_m: the frontier r = 1 solved from tf_min, the envelope theorem), and the KKT
  condition of min sum_k E_k*(t_k) s.t. sum_k t_k = T, t_k >= tmin_k: one multiplier mu = -lambda between
  every interior move's one-sided marginals dE_k*/dt_k (equal marginals where E_k* is smooth; E_k* has kinks
  where the constraint binding on its frontier moves to the next sample), dE_k*/dt_k >= mu at a bound. The
  polish brackets mu and every t_k at once (every point evaluated feasible, sum_k t_k = T to rounding).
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

from trajax.aot import persistent_jit
from trajax.errors import RouteError
from trajax.evaluators.common import DEFAULT_SAMPLES, Summary
from trajax.evaluators.path_tables import (DEFAULT_GRID, PathEvaluator, PathTables, build_tables, path_summary,
                                          tf_min)
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN
from trajax.route import Branch, Route
from trajax.xla_options import ONE_SHOT

MEET_POSE_TOL = 1e-9  # m (position) and rad (orientation): consecutive moves meet in the same pose
MEET_Q_TOL = 1e-6  # rad: ... and in the same joint configuration (modulo 2 pi)
_PATH_NODES = 1025  # nodes on which a path's end configurations are read (as the position-limit check does)


# ----------------------------------------------------------------------------------------------------------
# Meeting of consecutive moves
# ----------------------------------------------------------------------------------------------------------

def wrapped(dq) -> np.ndarray:
    """Angle differences mapped to [-pi, pi) (rad)."""
    return (np.asarray(dq) + np.pi) % (2.0 * np.pi) - np.pi


# id(path) -> (path, its end configurations): a cycle's set-up asks for each move's ends several times (its
# own start, the next move's seed, the meetings, the dwells), and a numerical IK path's come from a
# continuation over the whole move. The entry holds the path, so its id is not reused while it is kept.
_ENDS: dict = {}
_ENDS_KEPT = 64


def path_end_configurations(path) -> tuple[np.ndarray, np.ndarray]:
    """(q at s = 0, q at s = L) [n] rad of a joint path, read from its continuation on 1025 nodes (computed
    once per path object in a process; the arrays are read-only)."""
    from trajax.joint_path import path_q

    hit = _ENDS.get(id(path))
    if hit is not None and hit[0] is path:
        return hit[1]
    s = jnp.linspace(0.0, 1.0, _PATH_NODES) * path.length
    q = np.asarray(path_q(path, s))
    ends = (q[0].copy(), q[-1].copy())
    for end in ends:
        end.setflags(write=False)
    if len(_ENDS) >= _ENDS_KEPT:
        _ENDS.clear()
    _ENDS[id(path)] = (path, ends)
    return ends


@persistent_jit(compiler_options=ONE_SHOT)
def _tool_pose(robot, q):
    """fk(robot, q) as one compiled program (the cycle's set-up asks for a few poses; op by op each cost
    ~0.1 s of dispatch)."""
    from trajax.kinematics import fk

    return fk(robot, q)


def pose_gap(robot, q_a, q_b) -> tuple[float, float]:
    """(position gap m, orientation gap rad) between the tool poses of q_a and q_b [n]."""
    from trajax.route import rotation_log

    pa, pb = _tool_pose(robot, jnp.asarray(q_a)), _tool_pose(robot, jnp.asarray(q_b))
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
    p = _tool_pose(robot, jnp.asarray(q, jnp.float64))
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


@persistent_jit(compiler_options=ONE_SHOT)
def _branch_starts(robot, position, rotation):
    """The closed-form IK of one pose on every branch of ALL_BRANCHES: [8, n] rad, in that order."""
    from trajax.kinematics import Pose, ik

    return jnp.stack([ik(robot, Pose(position, rotation), b) for b in ALL_BRANCHES])


def continue_line(robot, route: Route, q_prev, branch: Optional[Branch] = None, *, q_tol: float = MEET_Q_TOL):
    """The joint path of a Cartesian line move that starts in the configuration q_prev [n] rad where the
    previous move ended (branch and seed continuity).

    PUMA-class arms (closed form): ``branch`` when given (checked), else the geometric branch whose start
    configuration is q_prev (the 8 branches tried). Other arms: the numerical IK seeded with q_prev. Raises
    RouteError when no such path starts within ``q_tol`` rad of q_prev (a jump between the moves).
    """
    from trajax.joint_path import closed_form_path, numerical_ik_path
    from trajax.kinematics import check_route_reachable

    q_prev = np.asarray(q_prev, float)
    if robot.ik_family == "puma":
        check_route_reachable(robot, route)
        starts = np.asarray(_branch_starts(robot, route.start, route.rotation))
        cands = [branch] if branch is not None else list(ALL_BRANCHES)
        gaps = [float(np.max(np.abs(wrapped(starts[ALL_BRANCHES.index(Branch(*b))] - q_prev)))) for b in cands]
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
# Dwells
# ----------------------------------------------------------------------------------------------------------

class Holding(NamedTuple):
    """The drives holding the arm at rest (a dwell after a move)."""

    torque: np.ndarray  # [n] N m, the drive torque tau_d = g(q)
    current: np.ndarray  # [n] A, tau_d / (N k_t) (motor side)
    power: float  # W, the bus power sum_i R_i i_i^2


def holding(robot, q) -> Holding:
    """Holding the configuration q [n] rad at rest: qd = qdd = 0, so the drive torque (``trajax.drives``) is
    the gravity torque g(q) = rnea(q, 0, 0) (the rotor-inertia and viscous terms vanish with qdd and qd, and
    Coulomb friction at standstill counts 0, ``trajax.drives.coulomb_sign``), and the bus power is the copper
    loss sum_i R_i i_i^2 (no motion: no mechanical power, nothing to regenerate). Without drives (the
    thesis's rigid-body model) the power is tau . qd = 0. A dwell of d s costs power * d J of electrical energy
    (``dwell_energy``); under the thesis's objective, eq. 5.2 (|tau| |qd| integrated), it costs nothing."""
    tau, current, power = _holding_terms(robot, jnp.asarray(q, jnp.float64))
    return Holding(np.asarray(tau), np.asarray(current), float(power))


@persistent_jit(compiler_options=ONE_SHOT)
def _holding_terms(robot, q):
    """``holding``'s (torque [n], current [n], power ()) as one compiled program."""
    from trajax.drives import bus_power, drive_torque, motor_current
    from trajax.dynamics import gravity_torque

    zero = jnp.zeros_like(q)
    tau = drive_torque(robot, gravity_torque(robot, q), zero, zero)
    return tau, motor_current(robot, tau), bus_power(robot, tau, zero)


def dwell_energy(robot, q, dwell_s: float) -> dict:
    """A dwell of ``dwell_s`` s at q [n] rad: {"thesis": 0.0, "electrical": holding power * dwell_s} (J)."""
    return {"thesis": 0.0, "electrical": holding(robot, q).power * float(dwell_s)}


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
    rows = lambda x: np.repeat(np.asarray(x, np.float64)[None, :], POLISH_BATCH, 0)  # the polish's one shape
    s = cycle(rows(index_m), rows(tf))
    r = np.maximum(np.asarray(s.max_torque_ratio[0]), np.asarray(s.max_speed_ratio[0]))
    return Split(np.asarray(index_m, float), np.asarray(tf, float), np.asarray(s.energy[0]), r,
                 bool(np.all(np.asarray(s.feasible[0]))))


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
    (the last one padded): a tuple of [R, K] numpy arrays."""
    n = arrays[0].shape[0]
    pad = (-n) % POLISH_BATCH
    arrays = [np.concatenate([np.asarray(a, np.float64), np.repeat(np.asarray(a[:1], np.float64), pad, 0)])
              for a in arrays]
    outs = [fn(cycle.stacked, cycle.robot, *(jnp.asarray(a[i:i + POLISH_BATCH]) for a in arrays),
               samples=cycle.samples, profile=cycle.profile) for i in range(0, n + pad, POLISH_BATCH)]
    outs = [o if isinstance(o, tuple) else (o,) for o in outs]
    return tuple(np.concatenate([np.asarray(o[j]) for o in outs])[:n] for j in range(len(outs[0])))


class Floors(NamedTuple):
    """Each move's least time: t_k >= tmin_k, attained at index_m*_k."""

    tmin: np.ndarray  # [K] s, feasible (the minimum time with trajax.exact.TF_MARGIN)
    index_m: np.ndarray  # [K]


def move_floors(cycle: CycleEvaluator, floors: Optional[Sequence] = None) -> Floors:
    """The Floors of ``floors`` (K MoveTime, e.g. ``CycleTime.moves``) or, without them, of tf_min on 256
    index_m per move zoomed in four times (64 points within two spacings of the best)."""
    from trajax.exact import TF_MARGIN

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
    ga: Optional["CycleGAResult"] = None  # method "ga": the GA run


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
