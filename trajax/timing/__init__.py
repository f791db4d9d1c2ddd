"""Time scalings and the best timing of a path: ``scaling`` (the seam: profile and free-form scalings,
``Trajectory``, ``evaluate_trajectory``), ``optimal`` (least time and least energy over every time scaling, by
a cone program), ``conic`` (the cone-program builder and its optimality check)."""

from trajax.timing.optimal import OBJECTIVES, OptimalTiming, PathDynamics, TimingError, optimal_timing, path_dynamics
from trajax.timing.scaling import GridScaling, ProfileScaling, ScalingSample, Trajectory, evaluate_trajectory

__all__ = ["OBJECTIVES", "GridScaling", "OptimalTiming", "PathDynamics", "ProfileScaling", "ScalingSample",
           "TimingError", "Trajectory", "evaluate_trajectory", "optimal_timing", "path_dynamics"]
