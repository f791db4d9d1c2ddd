"""Evaluators: a joint path and a time profile -> torques, rates and the objectives, for one trajectory or a
whole population in one compiled call.

* ``direct``: RNEA at every sample of the joint path (the reference).
* ``path_tables``: inverse dynamics tabulated once per path, tau = a s_ddot + b s_dot^2 + g, interpolated.
* ``population``: the one factory the optimisers, sweeps and searches use, sharded over devices
  (``sharding``).
"""

from trajax.evaluators.common import DEFAULT_SAMPLES, Summary, make_summary, time_samples
from trajax.evaluators.direct import (EvalResult, JointStates, batch_summary, evaluate, evaluate_at,
                                      evaluate_jit, joint_states, summarize)
from trajax.evaluators.path_tables import (PathEvaluator, PathTables, build_tables, make_path_evaluator,
                                           path_summary, path_trajectory, tf_min)
from trajax.evaluators.population import make_population_evaluator, resolve_evaluator
from trajax.evaluators.sharding import shard_batched

__all__ = [
    "DEFAULT_SAMPLES", "EvalResult", "JointStates", "PathEvaluator", "PathTables", "Summary", "batch_summary", "build_tables",
    "evaluate", "evaluate_at", "evaluate_jit", "joint_states", "make_path_evaluator", "make_population_evaluator", "make_summary",
    "path_summary", "path_trajectory", "resolve_evaluator", "shard_batched", "summarize", "tf_min",
    "time_samples",
]
