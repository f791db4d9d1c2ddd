"""The GA searches over trajectories: one compiled program per (objective, GA settings, sample count).

* ``ga_search``: one GA run (thesis 3.1.1, 5.3) minimising the energy or the ratio r at one tf;
* ``ga_bisect_min_time``: the minimum travel time by GA + successive bisection on tf (thesis 5.4,
  eqs. 5.5-5.13) as ONE compiled program: a ``lax.while_loop`` over bisection steps whose body runs the GA's
  own ``lax.while_loop`` (``trajax.optimisers.bisection.bisection_loop``).

Both are jitted once at a stable boundary with the robot and the joint path's tables (path evaluator) or the
joint path itself (direct evaluator) as traced pytrees, so a second run (another route, another tf, another
seed) reuses the compiled program. The path-dynamics tables are built outside the GA programs by the
module-level jitted ``build_tables``: its compile (the nested derivatives of the IK and the RNEA, most of a
GA program's compile time) is shared by every search in the process, the energy, ratio and bisection
programs included, and the tables of the last (robot, path) pair are kept, so repeated searches on one route
build them once. Inside, the population evaluation is one batched (and sharded) call per generation, and the
whole GA is one ``lax.while_loop``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from trajax.aot import persistent_jit
from trajax.evaluators.path_tables import build_tables, tables_robot, tile_for
from trajax.evaluators.population import make_population_evaluator
from trajax.objectives import electrical_energy_objective, energy_objective, energy_total, ratio_objective
from trajax.optimisers import ga
from trajax.optimisers.bisection import (CompiledBisection, RatioGA, bisection_loop, check_bisection_args,
                                         max_doublings)
from trajax.xla_options import ELEMENTAL

# "energy": eq. 5.2 (drive torques where the robot has drives); "energy_electrical": E_elec (trajax.drives)
OBJECTIVES = {"energy": energy_objective, "energy_electrical": electrical_energy_objective,
              "ratio": ratio_objective}
# The integrals each objective reads (besides the peaks): the path evaluator computes only those
OBJECTIVE_TOTALS = {"energy": (energy_total("thesis"),), "energy_electrical": (energy_total("electrical"),),
                    "ratio": ()}


_LAST_TABLES: list = []  # [(robot, path, tables)] of the last concrete pair (frozen pytrees: reuse is safe)


def _operand(robot, path, evaluator: str):
    """What the compiled search evaluates on: the path's tables (evaluator "path"), else the path itself."""
    return route_tables(robot, path) if evaluator == "path" else path


def _searched(robot, evaluator: str):
    """The robot the compiled search gets: ``tables_robot(robot)`` for the path evaluator (robots of one joint
    count share its programs), the robot itself for the direct one (its kinematics)."""
    return tables_robot(robot) if evaluator == "path" else robot


def route_tables(robot, path):
    """``build_tables(robot, path)``, kept for the last concrete (robot, path) pair: the searches, the polish
    and the exact methods of one run share one build."""
    if any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves((robot, path))):
        return build_tables(robot, path)  # traced by a caller's jit: never cache tracers
    if _LAST_TABLES and _LAST_TABLES[0][0] is robot and _LAST_TABLES[0][1] is path:
        return _LAST_TABLES[0][2]
    tables = build_tables(robot, path)
    _LAST_TABLES[:] = [(robot, path, tables)]
    return tables


def _population_eval(robot, operand, samples: int, profile: str, evaluator: str, population: int,
                     objective: str):
    if evaluator == "path":  # the tile is chosen for the whole population (one program on any device count);
        # the sums the objective does not read are skipped (what it reads is the same bits)
        return make_population_evaluator(robot, None, samples=samples, profile=profile, evaluator="path",
                                         tables=operand, tile=tile_for(population),
                                         totals=OBJECTIVE_TOTALS[objective])
    return make_population_evaluator(robot, operand, samples=samples, profile=profile, evaluator=evaluator)


@persistent_jit(static_argnames=("objective", "ga_cfg", "samples", "profile", "evaluator"),
                compiler_options=ELEMENTAL)
def _ga_search(robot, operand, key, tf, max_generations, *, objective: str, ga_cfg: ga.GAConfig, samples: int,
               profile: str, evaluator: str) -> ga.GAResult:
    fn = OBJECTIVES[objective](_population_eval(robot, operand, samples, profile, evaluator, ga_cfg.population,
                                                objective))
    return ga.run(key, fn, ga_cfg, max_generations, (tf,))


def ga_search(robot, path, key, tf, max_generations, *, objective: str, ga_cfg: ga.GAConfig, samples: int,
              profile: str, evaluator: str) -> ga.GAResult:
    """Run the binary GA (thesis 3.1.1, 5.3) minimising ``objective`` ("energy": E of eq. 5.2 subject to the
    limits; "energy_electrical": E_elec of ``trajax.drives`` subject to the limits; "ratio": r = max
    torque/speed ratio) over index_m at travel time tf (s, traced scalar).

    robot, path: the model and the joint path (``trajax.joint_path``); key: PRNG key (see ``trajax.ga.run``
    for its threading); max_generations: traced int cap (at most ``ga_cfg.max_generations``); ga_cfg,
    samples (N per trajectory), profile, evaluator ("path" or "direct"): static. Returns a ``GAResult``.
    tf runs as an array of the robot's dtype and max_generations as int32 (not weakly typed), so that callers
    passing Python numbers, weak or strong arrays share one compiled search.
    """
    tf = jnp.asarray(tf, robot.mass.dtype)
    max_generations = jnp.asarray(max_generations, jnp.int32)
    return _ga_search(_searched(robot, evaluator), _operand(robot, path, evaluator), key, tf, max_generations,
                      objective=objective, ga_cfg=ga_cfg, samples=samples, profile=profile, evaluator=evaluator)


class GATrace(NamedTuple):
    """What the compiled bisection keeps of each GA call (``CompiledBisection.h_trace``, leaves [H, ...])."""

    converged: jax.Array     # () bool; stopped by the thesis 5.3 rule
    history_best: jax.Array  # [G] best ratio after each generation (``ga.GAResult``)
    history_mean: jax.Array  # [G] mean ratio of each generation


@persistent_jit(static_argnames=("ga_cfg", "samples", "profile", "evaluator", "max_steps", "max_doublings"),
                compiler_options=ELEMENTAL)
def _ga_bisection(robot, operand, key, tf_init, generations, tf_lo, tol_tf, tol_r, tf_max_cap, *,
                  ga_cfg: ga.GAConfig, samples: int, profile: str, evaluator: str, max_steps: int,
                  max_doublings: int) -> CompiledBisection:
    fn = ratio_objective(_population_eval(robot, operand, samples, profile, evaluator, ga_cfg.population,
                                          "ratio"))

    def ratio_ga(k, tf):
        # the bracket arithmetic stays float64 (Python floats in bisect_min_time); the GA gets tf in the
        # robot's precision, as the time mode's ga_search calls do (a no-op in float64)
        res = ga.run(k, fn, ga_cfg, generations, (tf.astype(robot.mass.dtype),))
        return RatioGA(res.best_index_m, res.best_objective, res.generations, res.evaluations,
                       GATrace(res.converged, res.history_best, res.history_mean))

    g, dt = ga_cfg.max_generations, jnp.result_type(float)  # the GA history dtype
    like = GATrace(jax.ShapeDtypeStruct((), bool), jax.ShapeDtypeStruct((g,), dt), jax.ShapeDtypeStruct((g,), dt))
    return bisection_loop(ratio_ga, key, tf_init, tf_lo=tf_lo, tol_tf=tol_tf, tol_r=tol_r,
                          tf_max_cap=tf_max_cap, max_steps=max_steps, max_doublings=max_doublings,
                          trace_like=like)



def _bisection_call(robot, path, key, tf_init, *, tf_lo, tol_tf, tol_r, max_steps, tf_max_cap, generations,
                    ga_cfg, samples, profile, evaluator):
    """(args, static kwargs) of ``_ga_bisection`` for ``ga_bisect_min_time``'s arguments, validated."""
    check_bisection_args(tf_init, tf_lo, tol_tf, tol_r, max_steps, tf_max_cap)
    ga.validate_ga_config(ga_cfg)
    if not (isinstance(generations, int) and generations >= 1):
        raise ValueError(f"objective.generations: must be an integer >= 1, got {generations!r}")
    d = 8 * math.ceil(max(max_doublings(tf_init, tf_max_cap), 1) / 8)
    dt = jnp.result_type(float)
    args = (_searched(robot, evaluator), _operand(robot, path, evaluator), key, jnp.asarray(tf_init, dt),
            jnp.asarray(generations, jnp.int32), jnp.asarray(tf_lo, dt), jnp.asarray(tol_tf, dt),
            jnp.asarray(tol_r, dt), jnp.asarray(tf_max_cap, dt))
    static = dict(ga_cfg=ga_cfg, samples=samples, profile=profile, evaluator=evaluator, max_steps=max_steps,
                  max_doublings=d)
    return args, static


def ga_bisect_min_time(robot, path, key, tf_init: float = 1.0, *, tf_lo: float = 0.2, tol_tf: float = 1e-3,
                       tol_r: float = 1e-3, max_steps: int = 40, tf_max_cap: float = 60.0,
                       generations: int = 20, ga_cfg: ga.GAConfig = ga.GAConfig(max_generations=20),
                       samples: int = 1001, profile: str = "octic", evaluator: str = "path"
                       ) -> CompiledBisection:
    """Minimum travel time by GA + bisection (thesis 5.4, eqs. 5.5-5.13) in one compiled program.

    The same search as ``bisect_min_time(ratio_ga, tf_init, ...)`` with
    ``ratio_ga(tf) = ga_search(robot, path, fold_in(key, i), tf, generations, objective="ratio", ...)`` for
    the i-th call (i = 0, 1, ...), and the same answers: each GA call is ``ga.run`` on the ratio
    r = max(|tau_i|/tau_max_i, |qd_i|/qd_max_i) over index_m, capped at ``generations`` (traced; at most
    ``ga_cfg.max_generations``). robot, path: pytrees (traced, so another route reuses the program);
    tf_init, tf_lo, tol_tf, tol_r, tf_max_cap, generations: traced scalars; ga_cfg, samples, profile,
    evaluator, max_steps: static (a new value compiles a new program), and so is the history length
    1 + D + max_steps with D the doublings from tf_init to tf_max_cap rounded up to a multiple of 8.
    Returns a ``CompiledBisection`` (arrays with the history of every GA call, and in ``h_trace`` each
    call's ``GATrace``; ``trajax.optimisers.bisection.to_bisection_result`` gives the Python
    ``BisectionResult``). The bracket arithmetic is float64 whatever the robot's precision; each GA call
    gets tf in the robot's dtype. Raises ValueError for invalid settings (the rules of ``bisect_min_time``).
    """
    args, static = _bisection_call(robot, path, key, tf_init, tf_lo=tf_lo, tol_tf=tol_tf, tol_r=tol_r,
                                   max_steps=max_steps, tf_max_cap=tf_max_cap, generations=generations,
                                   ga_cfg=ga_cfg, samples=samples, profile=profile, evaluator=evaluator)
    return _ga_bisection(*args, **static)


def compile_ga_bisection(robot, path, key, tf_init: float = 1.0, **kwargs):
    """``ga_bisect_min_time`` compiled ahead of the call: (run() -> CompiledBisection, compile seconds), so
    that a caller can report the search and the compilation apart (the time mode). Same keywords."""
    args, static = _bisection_call(robot, path, key, tf_init, **kwargs)
    return _ga_bisection.precompile(*args, **static)  # loaded from trajax.aot's cache when it is there
