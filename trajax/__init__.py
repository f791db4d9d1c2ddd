"""trajax: batched, compiled optimal trajectories for 6-DOF arms from octic time profiles.

Implements W. Pérez Bailón (UMSNH, 2011): modified-DH robot model -> straight route and octic profile ->
closed-form IK -> recursive Newton-Euler -> energy and limit ratios -> binary GA (minimum energy) and GA +
bisection (minimum time).

float64 by default: call ``trajax.configure()`` once, before the first JAX computation (it switches on
``jax_enable_x64`` and the library's default XLA CPU options; ``trajax.precision``). Importing trajax changes
no environment variable and no JAX setting; without x64 the library's entry points raise ``TrajaxError``
rather than compute in float32.

The public API (none of it imports the application, ``trajax.app``):

* model: ``builtin_robot``, ``load_robot``, ``robot_from_dict``, ``Robot``; ``fk``, ``ik``, ``rnea`` ...
* route and joint path: ``thesis_route``, ``make_route``, ``Branch``; ``closed_form_path``; waypoints:
  ``make_waypoint_route``, ``joint_spline_path``; the multi-start IK ``numerical_ik_start``, ``pose_solutions``
* evaluators: ``make_population_evaluator`` (index_m [P], tf [P] -> Summary [P]), ``make_path_evaluator``,
  ``evaluate``, ``batch_summary``, ``tf_min``; objectives ``energy_objective``, ``ratio_objective``
* the GA (thesis 3.1.1, 5.3) as ask/tell: the module ``trajax.ga`` (``init``, ``ask``, ``tell``, ``run``,
  ``decode``, ``make_runner``), ``GAConfig``, ``GAState``, ``GAResult``; trajectory searches ``ga_search``
* minimum time (thesis 5.4): ``bisect_min_time`` (Python over steps, any GA), ``ga_bisect_min_time`` (GA +
  bisection as one compiled program), ``to_bisection_result``
* exact methods: ``exact_min_energy``, ``exact_min_time``, ``exhaustive_search``, ``certificate``
* gradient polishing: ``polish``
* cycles of moves (the package ``trajax.cycle``): ``make_cycle_evaluator``, ``CycleEvaluator``,
  ``continue_line``, ``check_meeting``, ``min_cycle_time_exact``, ``exact_cycle_energy``,
  ``ga_cycle_energy``, ``evaluate_split``
* URDF: ``robot_from_urdf`` (a file: (Robot, warnings)), ``robot_from_urdf_string``, ``robot_to_urdf``
* the grid evaluator (sorted dense grids): ``grid_energy``, ``grid_tf_min``, ``grid_ratio``
* setup: ``configure`` (float64 and XLA options, ``trajax.precision``)
"""
import sys

from trajax import cycle  # noqa: E402
from trajax.cycle import (CycleEvaluator, check_meeting, continue_line, evaluate_split,  # noqa: E402
                          exact_cycle_energy, ga_cycle_energy, make_cycle_evaluator, min_cycle_time_exact)
from trajax.dynamics import gravity_torque, kinetic_energy, mass_matrix, potential_energy, rnea  # noqa: E402
from trajax.errors import ModelError, NoClosedFormIK, RouteError, TrajaxError, UnreachableError  # noqa: E402
from trajax.evaluators import (EvalResult, PathEvaluator, PathTables, Summary, batch_summary,  # noqa: E402
                               build_tables, evaluate, evaluate_jit, make_path_evaluator,
                               make_population_evaluator, summarize, tf_min)
from trajax.evaluators.dense_grid import grid_energy, grid_ratio, grid_tf_min  # noqa: E402
from trajax.exact import (Certificate, ExactResult, ExhaustiveResult, NoFeasibleTrajectory,  # noqa: E402
                          certificate, exact_min_energy, exact_min_time, exhaustive_search, genome_grid)
from trajax.compiled import check_route_reachable, numerical_ik_path, numerical_ik_start, pose_solutions  # noqa: E402
from trajax.joint_path import (ClosedFormPath, JointLinePath, NumericalIKPath, PathPoints, closed_form_path,  # noqa: E402
                               joint_line_path)
from trajax.kinematics import Pose, fk, ik  # noqa: E402
from trajax.objectives import energy_objective, max_ratio, ratio_objective  # noqa: E402
from trajax.optimisers import ga  # noqa: E402
from trajax.optimisers.bisection import (BisectionResult, BisectionStep, CompiledBisection,  # noqa: E402
                                         bisect_min_time, to_bisection_result)
from trajax.optimisers.ga import GAConfig, GAResult, GAState  # noqa: E402
from trajax.optimisers.polish import PolishResult, polish  # noqa: E402
from trajax.optimisers.trajectory_ga import ga_bisect_min_time, ga_search  # noqa: E402
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN, octic  # noqa: E402
from trajax.robot import Robot
from trajax.parsers import builtin_robot, load_robot, load_robot_with_warnings, robot_from_dict  # noqa: E402
from trajax.precision import configure  # noqa: E402
from trajax.urdf import robot_from_urdf, robot_from_urdf_string, robot_to_urdf  # noqa: E402
from trajax.route import Branch, Route, make_route, thesis_route  # noqa: E402
from trajax.waypoints import WaypointRoute, make_waypoint_route  # noqa: E402
from trajax.joint_path import JointSplinePath, joint_spline_path  # noqa: E402

# ``import trajax.ga`` (the docs call it a module): the GA's module under its public name, one module object
sys.modules.setdefault("trajax.ga", ga)

__all__ = [
    "batch_summary", "bisect_min_time", "BisectionResult", "BisectionStep", "Branch", "build_tables",
    "builtin_robot", "Certificate", "certificate", "check_meeting", "check_route_reachable", "continue_line",
    "cycle", "CycleEvaluator", "evaluate_split", "exact_cycle_energy", "ga_cycle_energy", "grid_energy",
    "grid_ratio", "grid_tf_min", "make_cycle_evaluator", "min_cycle_time_exact", "closed_form_path",
    "ClosedFormPath", "CompiledBisection", "configure", "energy_objective", "EvalResult", "evaluate", "evaluate_jit",
    "exact_min_energy", "exact_min_time", "ExactResult", "exhaustive_search", "ExhaustiveResult", "fk", "ga",
    "ga_bisect_min_time", "ga_search", "GAConfig", "GAResult", "GAState", "genome_grid", "gravity_torque", "ik",
    "INDEX_M_MAX", "INDEX_M_MIN", "joint_line_path", "JointLinePath", "kinetic_energy", "load_robot", "load_robot_with_warnings",
    "make_path_evaluator", "make_population_evaluator", "make_route", "mass_matrix", "max_ratio", "ModelError",
    "NoClosedFormIK", "NoFeasibleTrajectory", "numerical_ik_path", "NumericalIKPath", "octic", "PathEvaluator",
    "PathPoints", "PathTables", "polish", "PolishResult", "Pose", "potential_energy", "ratio_objective", "rnea", "robot_to_urdf",
    "Robot", "robot_from_dict", "robot_from_urdf", "robot_from_urdf_string", "Route", "RouteError", "summarize", "Summary", "tf_min", "thesis_route",
    "to_bisection_result", "TrajaxError", "UnreachableError",
    "WaypointRoute", "make_waypoint_route", "JointSplinePath", "joint_spline_path", "numerical_ik_start",
    "pose_solutions",
]
