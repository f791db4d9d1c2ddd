"""The minimum cycle time: with rest-to-rest moves, min T_cycle = sum_k min_m tf_min_k(m) + sum_k dwell_k.

Each move's least time is found on its own: ``min_cycle_time_exact`` by the closed-form tf_min over the 2^20
genomes of index_m per move (``trajax.exact``), ``min_cycle_time_ga`` by the thesis's GA + bisection per move
(thesis section 5.4, ``trajax.optimisers.trajectory_ga``).

Units: s, J; joint indices 1-based.
"""

from __future__ import annotations

from typing import NamedTuple, Optional, Sequence

import jax
import jax.numpy as jnp

from trajax.cycle.stacked import CycleEvaluator
from trajax.evaluators.path_tables import PathEvaluator
from trajax.exact import exact_min_time
from trajax.optimisers.bisection import to_bisection_result
from trajax.optimisers.trajectory_ga import ga_bisect_min_time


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
    moves = []
    for k, (path, ev) in enumerate(zip(paths, cycle.moves)):
        res = to_bisection_result(ga_bisect_min_time(robot, path, jax.random.fold_in(key, k), **bisection))
        moves.append(_move_time(ev, res.index_m, res.tf, res.feasible))
    return _cycle_time("ga-bisection", moves, dwells)
