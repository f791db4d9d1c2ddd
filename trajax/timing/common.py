"""What every best timing of a path shares (``trajax.timing.optimal``, ``trajax.timing.jerk``): the path's
dynamics at the grid's points, the answer's fields, the solver's statuses and the limits' margin.

Units: path units (m on a Cartesian line), s, N m, J.
"""

from __future__ import annotations

import time as _time
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from trajax.drives import coulomb_sign
from trajax.errors import RouteError, TrajaxError
from trajax.evaluators.path_tables import build_tables, columns, drive_column
from trajax.robot import Robot
from trajax.scaling import GridScaling
from trajax.timing.conic import KKT

OBJECTIVES = ("time", "thesis", "electrical")
DEFAULT_INTERVALS = 1000
SOLVED = ("Solved", "AlmostSolved")
INFEASIBLE = ("PrimalInfeasible", "AlmostPrimalInfeasible")


class TimingError(TrajaxError):
    """The conic solver failed (neither an answer nor a certificate of infeasibility)."""


class PathDynamics(NamedTuple):
    """The path's dynamics at P = 2 K + 1 points uniform in s (numpy). Per point [P, n]: q' (qp), A, B, G
    (the drive-torque columns with drives), C = b_v q' (zeros without drives), the Coulomb term f sign(q')
    (zeros without drives); speed_bound [P] = min_i (qd_max_i / |q'_i|)^2 (inf where no joint moves)."""

    s: np.ndarray
    qp: np.ndarray
    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    C: np.ndarray
    coulomb: np.ndarray
    speed_bound: np.ndarray
    length: float


def path_dynamics(robot: Robot, path, intervals: int) -> PathDynamics:
    """The coefficients of ``PathDynamics`` from the path tables at 2 K + 1 nodes (their node values: the
    joint path to third order and the RNEA at each point, no interpolation)."""
    if intervals < 2:
        raise ValueError(f"intervals must be >= 2, got {intervals}")
    tables = build_tables(robot, path, grid=2 * intervals + 1)
    if not bool(tables.reachable):
        raise RouteError("the joint path is not reachable along the whole route")
    nodes = np.asarray(tables.nodes)
    n = robot.n_joints
    qp, A, B, G = (nodes[:, sl] for sl in columns(n))
    if not np.all(np.isfinite(nodes[:, :4 * n])):
        raise RouteError("the path dynamics are not finite along the route")
    if robot.has_drives:
        C = nodes[:, drive_column(n)]
        coul = np.asarray(robot.coulomb) * np.asarray(coulomb_sign(robot, jnp.asarray(qp)))
    else:
        C = np.zeros_like(qp)
        coul = np.zeros_like(qp)
    qd_max = np.asarray(robot.qd_max)
    with np.errstate(divide="ignore"):
        speed = np.min((qd_max / np.abs(qp)) ** 2, axis=1)
    return PathDynamics(np.asarray(tables.s), qp, A, B, G, C, coul, speed, float(tables.length))


class OptimalTiming(NamedTuple):
    """The answer of ``optimal_timing``.

    feasible: a timing meets every limit (and ends by the duration); scaling: the GridScaling (None when
    infeasible); objective: "time", "thesis" or "electrical"; value: the cone program's objective (s or J);
    duration: the motion's own duration T_m (s; <= the duration asked for); min_time: the least time (s) where
    it was computed (always for "time", and for an energy problem whose duration is too short); status:
    Clarabel's; kkt: the optimality residuals recomputed from the solution (of the last program);
    global_optimum: False after sequential convex programming (viscous friction), whose answer is a local
    optimum; lower_bound: then the optimum of the convex relaxation (no timing does better), else None;
    iterations: cone programs solved; setup_s, solve_s: the time to build the programs (including the path
    tables) and to solve them; intervals: K."""

    feasible: bool
    scaling: GridScaling | None
    objective: str
    value: float
    duration: float
    min_time: float | None
    status: str
    kkt: KKT | None
    global_optimum: bool
    lower_bound: float | None
    iterations: int
    setup_s: float
    solve_s: float
    intervals: int


# The limits are imposed at the collocation points with this relative margin, so that the trajectory sampled
# between them (where the program does not constrain it) meets them too: measured excess without it <= 5e-6
# (viscous friction, K = 200), ~1e-9 on the rigid thesis routes.
LIMIT_MARGIN = 1e-5


def timed_solve(build, clock: dict, tol: float):
    """``build()`` -> (ConeProgram, extra), then its solve at ``tol``: (Solution, ProgramData, extra), with the
    build's and the solve's wall times added to ``clock``'s "setup" and "solve" (s) and "count" increased."""
    t1 = _time.perf_counter()
    prog, extra = build()
    t2 = _time.perf_counter()
    sol, data = prog.solve(tol=tol)
    clock["setup"] += t2 - t1
    clock["solve"] += _time.perf_counter() - t2
    clock["count"] += 1
    return sol, data, extra
