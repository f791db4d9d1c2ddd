"""The best timing of a path: ``optimal`` (least time and least energy over every time scaling, by a cone
program), ``jerk`` (the same under joint-jerk limits, by sequential convex programming), ``conic`` (the
cone-program builder and its optimality check). The scalings and trajectories it
produces are ``trajax.scaling``'s, evaluated by ``trajax.evaluators.direct`` (re-exported here)."""

from trajax.evaluators.direct import evaluate_trajectory, trajectory_at, trajectory_jerk, trajectory_states
from trajax.scaling import GridScaling, JerkGridScaling, ProfileScaling, ScalingSample, Trajectory
from trajax.timing.optimal import (OBJECTIVES, CycleTiming, OptimalTiming, PathDynamics, TimingError, optimal_cycle,
                                   optimal_timing, path_dynamics)

__all__ = ["OBJECTIVES", "CycleTiming", "GridScaling", "JerkGridScaling", "OptimalTiming", "PathDynamics",
           "ProfileScaling", "ScalingSample", "TimingError", "Trajectory", "evaluate_trajectory", "optimal_cycle",
           "optimal_timing", "path_dynamics", "trajectory_at", "trajectory_jerk", "trajectory_states"]
