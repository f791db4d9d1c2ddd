"""The compiled programs of the geometry (kinematics, joint paths, drives) and the host-level calls that run
them on concrete arrays: the boundary where the library decides what is compiled, how and in what shapes
(the rule: ``trajax.aot``).

Programs (each ``trajax.aot.persistent_jit`` of the pure function of the same name, with its XLA options,
``trajax.xla_options``; same arguments, same results):

- ``route_excess`` (``trajax.kinematics``), ``branch_configurations``, ``sample_path`` (third order, at
  PATH_POINTS points: the path tables, an answer's joint states and the position checks share it) and
  ``trajectory_breakdown`` (``trajax.drives``): ``ONE_SHOT``, they run once per route or answer;
- ``levenberg_marquardt``, ``solve_from_seeds`` and ``continue_path`` (``trajax.joint_path``): ``ELEMENTAL``,
  whose sequential Newton and Levenberg-Marquardt steps ran twice as long at LLVM's level 0.

Host-level calls (concrete inputs, numpy or float results, errors in the library's words): the reach check
``check_route_reachable``; the start of a numerical IK path (``solve_pose``, ``pose_solutions``,
``search_start``, ``numerical_ik_start``, ``numerical_ik_path``) and of a closed-form one (``branch_of``); a
path's samples (``solve_path``, ``path_points``, ``path_q``) and its checks (``check_path``,
``position_limit_violation``).
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

from trajax import drives, joint_path, kinematics
from trajax.aot import persistent_jit
from trajax.batching import pad_rows
from trajax.errors import ModelError, RouteError, UnreachableError
from trajax.joint_path import (BRANCHES, IK_DISTINCT_TOL, IK_SEEDS, IK_SIGMA_TIE, IK_TOLERANCE,
                               POSITION_LIMIT_SLACK, IKSolution, LimitViolation, NumericalIKPath, PathPoints,
                               into_limits, ik_seeds, numerical_ik_path_from, path_failure, pose_residual)
from trajax.kinematics import require_closed_form, wrap_angle
from trajax.precision import require_float64
from trajax.robot import Robot
from trajax.route import Branch, point
from trajax.xla_options import ELEMENTAL, ONE_SHOT, tracing

# ----------------------------------------------------------------------------------------------------------
# The programs
# ----------------------------------------------------------------------------------------------------------

route_excess = persistent_jit(kinematics.route_excess, compiler_options=ONE_SHOT)
branch_configurations = persistent_jit(joint_path.branch_configurations, compiler_options=ONE_SHOT)
levenberg_marquardt = persistent_jit(joint_path.levenberg_marquardt, static_argnames=("max_iter", "full"),
                                     compiler_options=ELEMENTAL)
solve_from_seeds = persistent_jit(joint_path.solve_from_seeds, static_argnames=("max_iter",),
                                  compiler_options=ELEMENTAL)
continue_path = persistent_jit(joint_path.continue_path, compiler_options=ELEMENTAL)
sample_path = persistent_jit(joint_path.sample_path, static_argnames=("order",), compiler_options=ONE_SHOT)
trajectory_breakdown = persistent_jit(drives.trajectory_breakdown, compiler_options=ONE_SHOT)


# ----------------------------------------------------------------------------------------------------------
# Reach and branches (closed-form IK)
# ----------------------------------------------------------------------------------------------------------

def check_route_reachable(robot: Robot, route, samples: int = 2001) -> None:
    """Raise UnreachableError naming the first unreachable route point and its distance beyond reach."""
    require_closed_form(robot)
    s = np.linspace(0.0, float(route.length), samples)
    excess = np.asarray(route_excess(robot, route, jnp.asarray(s)))
    bad = np.nonzero(excess > 1e-12)[0]
    if bad.size:
        i = int(bad[0])
        xyz = np.asarray(point(route, s[i]))
        raise UnreachableError(
            f"point ({xyz[0]:.4f}, {xyz[1]:.4f}, {xyz[2]:.4f}) m at s = {s[i]:.4f} m of "
            f"{float(route.length):.4f} m is out of reach by {excess[i]:.4f} m (the first unreachable point)")


def branch_of(robot: Robot, route, q, *, tol: float = 1e-6) -> Branch:
    """The geometric branch whose closed-form IK at the route's start is the configuration q [6] rad (modulo
    2 pi, within ``tol`` rad). Raises RouteError (field ``q_start``) when none is."""
    starts = np.asarray(branch_configurations(robot, jnp.asarray(route.start), jnp.asarray(route.rotation)))
    gaps = np.max(np.abs((starts - np.asarray(q) + np.pi) % (2 * np.pi) - np.pi), axis=1)
    i = int(np.argmin(gaps))
    if gaps[i] > tol:
        raise RouteError(f"no closed-form IK branch starts in this configuration ({gaps[i]:.3g} rad away at the "
                         "nearest: a singular start?)", field="q_start")
    return BRANCHES[i]

# ----------------------------------------------------------------------------------------------------------
# The start of a numerical IK path
# ----------------------------------------------------------------------------------------------------------

def solve_pose(robot: Robot, position, rotation, q_seed, *, max_iter: int = 200, tol: float = IK_TOLERANCE):
    """``trajax.joint_path.levenberg_marquardt`` from q_seed [6] rad to the pose (world position [3] m, rotation
    [3, 3]): (q [6] rad, residual norm |F|, iterations). One compiled program per robot structure and
    max_iter (use it once per path, at the start)."""
    f64 = lambda x: jnp.asarray(x, jnp.float64)
    res = levenberg_marquardt(robot, f64(position), f64(rotation), f64(q_seed), f64(tol), max_iter=max_iter)
    return res.q, float(res.norm), int(res.iterations)


def pose_solutions(robot: Robot, position, rotation, seeds: int = IK_SEEDS) -> np.ndarray:
    """The distinct IK solutions [k, 6] rad of one pose (world position [3] m, rotation [3, 3]) found by
    Levenberg-Marquardt from ``seeds`` seeds at once (``ik_seeds``; one compiled call of
    ``trajax.joint_path.solve_from_seeds``): those with
    |F| < IK_TOLERANCE, distinct modulo 2 pi (IK_DISTINCT_TOL), in ``into_limits`` form, sorted."""
    f64 = lambda x: jnp.asarray(x, jnp.float64)
    res, turn = solve_from_seeds(robot, f64(position), f64(rotation), f64(ik_seeds(robot, seeds)),
                                 f64(IK_TOLERANCE), max_iter=200)
    q, norm, turn = np.asarray(res.q), np.asarray(res.norm), np.asarray(turn)
    kept: list[np.ndarray] = []
    for qi in q[(norm < IK_TOLERANCE) & (turn < 1e-6)]:  # a half turn has |R - R*| = 2 sqrt(2)
        qi = into_limits(robot, qi)
        if all(np.max(np.abs(np.asarray(wrap_angle(jnp.asarray(qi - k))))) > IK_DISTINCT_TOL for k in kept):
            kept.append(qi)
    kept.sort(key=lambda x: tuple(np.round(x, 9)))
    return np.array(kept).reshape(-1, robot.n_joints)


class StartSearch(NamedTuple):
    """The multi-start IK at a route's start (``search_start``). Solutions are distinct modulo 2 pi."""

    solutions: np.ndarray  # [k, 6] rad, the distinct solutions of the start pose (wrapped, into the limits where
    #                        a shift by 2 pi brings a joint there)
    follows: np.ndarray  # [k] bool: the continuation follows the whole route from it (converged, no singularity,
    #                      no jump)
    inside: np.ndarray  # [k] bool: ... and stays inside the position limits
    sigma_min: np.ndarray  # [k] the smallest singular value of the pose Jacobian along the route (its minimum)
    limit_margin: np.ndarray  # [k] rad, the least distance to a position limit along the route (inf: unlimited)
    chosen: int  # index of the chosen solution, -1 when none follows
    seeds: int  # how many seeds were solved

    @property
    def q(self) -> np.ndarray | None:
        """[6] rad, the chosen start configuration (None: none follows the route)."""
        return None if self.chosen < 0 else self.solutions[self.chosen]

    def to_json(self) -> dict:
        """What result.json reports: the chosen start (deg), the count of distinct solutions and of those
        that follow the route."""
        out = {"seeds": self.seeds, "distinct_solutions": int(len(self.solutions)),
               "solutions_that_follow": int(np.sum(self.follows))}
        if self.chosen >= 0:
            out.update({"chosen_q_deg": np.degrees(self.q).tolist(),
                        "chosen_sigma_min": float(self.sigma_min[self.chosen]),
                        "chosen_limit_margin_deg": (float(np.degrees(self.limit_margin[self.chosen]))
                                                    if np.isfinite(self.limit_margin[self.chosen]) else None)})
        return out


class IKStart(NamedTuple):
    """``numerical_ik_start``'s result."""

    path: NumericalIKPath
    search: StartSearch | None  # the multi-start search, where one ran (no seed and no start given)


def _follow(path: NumericalIKPath, samples: int):
    """The continuation of ``path`` on ``samples`` nodes: (follows, inside the limits, min sigma, limit margin
    rad, first failure's RouteError or None)."""
    robot = path.robot
    s = jnp.linspace(0.0, 1.0, samples) * path.length
    sol = solve_path(path, s)
    res, sig, step = (np.asarray(x) for x in sol.diagnostics)
    q = np.asarray(sol.q)
    failure = path_failure(path, np.asarray(s), res, sig, step)
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    margin = float(np.min(np.minimum(q - lo, hi - q))) if np.all(np.isfinite(q)) else -np.inf
    return failure is None, margin >= -POSITION_LIMIT_SLACK, float(np.min(sig)), margin, failure


def search_start(robot: Robot, route, *, seeds: int = IK_SEEDS, check_samples: int = 513) -> StartSearch:
    """The multi-start IK of a route's start: every distinct solution of the start pose (``pose_solutions``),
    each followed along the whole route (continuation on ``check_samples`` nodes), and the one chosen to start
    the joint path: among those that follow (inside the position limits if any is), the largest smallest
    singular value along the route, and among those equal to it within IK_SIGMA_TIE the farthest from the
    position limits."""
    sols = pose_solutions(robot, route.start, route.rotation, seeds)
    follows, inside, sigma, margin = [], [], [], []
    for q0 in sols:
        f, ins, sg, mg, _ = _follow(numerical_ik_path_from(robot, route, q0), check_samples)
        follows.append(f)
        inside.append(f and ins)
        sigma.append(sg)
        margin.append(mg)
    follows, inside = np.array(follows, bool), np.array(inside, bool)
    sigma, margin = np.array(sigma, float), np.array(margin, float)
    chosen = -1
    pool = np.nonzero(inside)[0] if inside.any() else np.nonzero(follows)[0]
    if pool.size:
        best = np.max(sigma[pool])
        tied = pool[sigma[pool] >= best * (1.0 - IK_SIGMA_TIE)]
        chosen = int(tied[np.argmax(margin[tied])])
    return StartSearch(sols, follows, inside, sigma, margin, chosen, int(seeds))


def _deg_list(q) -> str:
    return "[" + ", ".join(f"{v:.3f}" for v in np.degrees(np.asarray(q))) + "]"


def numerical_ik_start(robot: Robot, route, q_seed=None, *, q_start=None, check_samples: int = 513,
                       seeds: int = None) -> IKStart:
    """The joint path of ``route`` (a ``Route`` or ``trajax.waypoints.WaypointRoute``) by numerical IK, and
    how its start was found. Needs n = 6.

    * ``q_start`` [6] rad: the path starts in this configuration (it must solve the start pose: the route's
      start is its forward kinematics);
    * ``q_seed`` [6] rad: Levenberg-Marquardt from this seed (the solution it converges to, the nearest in
      practice);
    * neither: ``search_start`` with ``seeds`` seeds (default IK_SEEDS).

    The path is then followed on ``check_samples`` nodes. A failure raises RouteError naming the field to set
    (``q_seed`` or ``q_start``, as ``q_seed_deg`` / ``start_q_deg`` in a config) and, where the multi-start
    search found a start configuration that follows the route, that value in degrees."""
    require_float64("numerical_ik_start")
    n = robot.n_joints
    if n != 6:
        raise ModelError(f"robot {robot.name!r}: a Cartesian route needs 6 joints, the robot has {n}")
    seeds = IK_SEEDS if seeds is None else int(seeds)

    def suggestion(field):
        search = search_start(robot, route, seeds=seeds, check_samples=check_samples)
        if search.q is None:
            return search, ""
        return search, (f"; {field} = {_deg_list(search.q)} follows the route (one of {len(search.solutions)} "
                        f"distinct solutions of the start pose)")

    if q_seed is None and q_start is None:
        search = search_start(robot, route, seeds=seeds, check_samples=check_samples)
        if not len(search.solutions):
            raise RouteError(f"the numerical IK found no solution at the route's start from {seeds} seeds "
                             "spread over the joint ranges (out of reach?)", field="start")
        if search.q is None:
            fail = _follow(numerical_ik_path_from(robot, route, search.solutions[0]), check_samples)[4]
            raise RouteError(f"none of the {len(search.solutions)} distinct IK solutions of the route's start follows "
                             f"the route (the first: {fail})", field="start")
        path = numerical_ik_path_from(robot, route, search.q)
        return IKStart(path, search)
    field = "q_start" if q_start is not None else "q_seed"
    given = jnp.asarray(q_start if q_start is not None else q_seed, jnp.float64)
    if given.shape != (n,):
        raise RouteError(f"expected {n} joint angles, got shape {tuple(given.shape)}", field=field)
    if q_start is not None:
        q0, norm = given, float(jnp.linalg.norm(pose_residual(robot, given, route.start, route.rotation)))
        if not norm < IK_TOLERANCE:
            raise RouteError(f"does not solve the route's start pose (pose error {norm:.2e})", field=field)
    else:
        q0, norm, _ = solve_pose(robot, route.start, route.rotation, given)
        if not norm < IK_TOLERANCE:
            _, hint = suggestion(field)
            raise RouteError(f"the numerical IK found no solution at the route's start from this seed "
                             f"(pose error {norm:.2e} after the solve){hint or '; try another q_seed_deg'}",
                             field=field)
    path = numerical_ik_path_from(robot, route, q0)
    fail = _follow(path, check_samples)[4]
    if fail is not None:
        _, hint = suggestion(field)
        raise RouteError(f"{fail}{hint}", field=field if hint else fail.field)
    return IKStart(path, None)


def numerical_ik_path(robot: Robot, route, q_seed=None, *, q_start=None, check_samples: int = 513,
                      seeds: int = None) -> NumericalIKPath:
    """The joint path of ``route`` by numerical IK (``numerical_ik_start``'s path; see there)."""
    return numerical_ik_start(robot, route, q_seed, q_start=q_start, check_samples=check_samples, seeds=seeds).path

# ----------------------------------------------------------------------------------------------------------
# A path's samples and checks
# ----------------------------------------------------------------------------------------------------------

# Samples per call of the continuation program: one program for every sample count (the last chunk padded
# by repeating the last sample, where Newton's method stays on its solution).
CONTINUATION_CHUNK = 256


def solve_path(path: NumericalIKPath, s) -> IKSolution:
    """``path.solve(s)`` at sorted s [N] (concrete) by the program of ``trajax.joint_path.continue_path``,
    compiled on its own with LLVM's full optimisation (its
    Newton steps run sample after sample: at level 0 they took twice as long) and run in chunks of
    CONTINUATION_CHUNK samples (one program for every N, each chunk from the end of the one before), so that
    the programs that take the derivatives and dynamics at these samples compile at ``ONE_SHOT``. The same
    values as ``path.solve(s)``, which it is inside a caller's trace (s or the path traced)."""
    if tracing((path, s)):
        return IKSolution(s, *path.solve(s))  # inside a caller's trace: part of its program
    s_host = np.asarray(s)
    count = s_host.shape[0]
    padded = np.concatenate([s_host, np.repeat(s_host[-1:], -count % CONTINUATION_CHUNK)])
    q_prev, parts = path.q_start, []
    for chunk in padded.reshape(-1, CONTINUATION_CHUNK):
        q, diagnostics, q_prev = continue_path(path, q_prev, jnp.asarray(chunk, s_host.dtype))
        parts.append((q, diagnostics))
    joined = lambda *chunks: jnp.asarray(np.concatenate([np.asarray(c) for c in chunks])[:count])
    q, diagnostics = jax.tree_util.tree_map(joined, *parts)
    return IKSolution(jnp.asarray(s_host), q, diagnostics)


def check_path(path: NumericalIKPath, samples: int = 513) -> None:
    """Raise RouteError with the path position of the first sample the continuation cannot follow."""
    s = jnp.linspace(0.0, 1.0, samples) * path.length
    res, sig, step = (np.asarray(x) for x in solve_path(path, s).diagnostics)
    fail = path_failure(path, np.asarray(s), res, sig, step)
    if fail is not None:
        raise fail


# Points per call of ``path_points``'s program: the path tables' nodes (``trajax.evaluators.path_tables.
# DEFAULT_GRID``). Fewer points are padded to it, so that the tables, an answer's joint states and the position
# checks of one path type share one compiled program (measured on route 1, a first run: the tables' program
# split from its RNEA rows compiles in 2.4 s against 3.3 s whole, and an answer's joint states no longer
# compile a program of their own, 0.7 s more).
PATH_POINTS = 4097


def path_points(path, s) -> PathPoints:
    """The path to third order at sorted path parameters s [N] (``trajax.joint_path.sample_path``; a numerical
    IK path is solved
    there first, ``solve_path``), by one compiled program per path type: N < PATH_POINTS points are padded to
    PATH_POINTS by repeating the last one (a numerical IK path's solution at the N points, so that the
    continuation runs at those alone) and cut back (numpy arrays, but inside a caller's trace). A point's
    values do not depend on the points after it (the wrist reference and the unwrapping run forward along s),
    so the padding changes none of them but by rounding."""
    count = int(s.shape[0])
    solution = solve_path(path, s) if path.solves_ik else None
    if count >= PATH_POINTS:
        return sample_path(path, s, order=3, solution=solution)
    # the last row repeated: in numpy outside a trace (no eager concatenate to compile), jnp inside one
    pad = lambda a: pad_rows(a if isinstance(a, jax.core.Tracer) else np.asarray(a), PATH_POINTS)
    solution = None if solution is None else jax.tree_util.tree_map(pad, solution)
    pts = sample_path(path, pad(s), order=3, solution=solution)
    cut = lambda a: a[:count] if isinstance(a, jax.core.Tracer) else np.asarray(a)[:count]
    return pts._replace(s=cut(pts.s), q=cut(pts.q), dq=cut(pts.dq), ddq=cut(pts.ddq), dddq=cut(pts.dddq))


def path_q(path, s):
    """q(s) [N, n] rad of a joint path at sorted path parameters s [N], compiled (a numerical IK path's
    ``solve_path``; another's ``path_points``)."""
    return solve_path(path, s).q if path.solves_ik else path_points(path, s).q


def position_limit_violation(robot: Robot, path, samples: int = 1025) -> Optional[LimitViolation]:
    """Check q(s) against robot.q_min/q_max [n] on ``samples`` nodes uniform in s (continuous joints have
    infinite limits). The path does not depend on the time profile, so a violation makes the move infeasible
    for every index_m and tf. Returns None when the path stays inside, else the first violation."""
    length = float(path.length)
    s = jnp.linspace(0.0, 1.0, samples) * length
    q = np.asarray(path_q(path, s))
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    below = q < lo - POSITION_LIMIT_SLACK
    above = q > hi + POSITION_LIMIT_SLACK
    bad = below | above
    if not bad.any():
        return None
    i, j = np.argwhere(bad)[0]
    bound = lo[j] if below[i, j] else hi[j]
    return LimitViolation(int(j) + 1, float(s[i]), i / (samples - 1), float(q[i, j]), float(bound))
