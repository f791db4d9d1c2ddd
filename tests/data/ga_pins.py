"""Pinned GA runs: the cases, how to run them, and the recorder of ``ga_pins.json``.

``ga_pins.json`` was written by ``PYTHONPATH=$PWD python tests/data/ga_pins.py`` with the GA as it was before
the ask/tell refactor (commit cb86ade, ``ga.make_runner`` / ``ga_search`` on ``ga.run``). The published
case-study numbers depend on the GA's exact arithmetic and key threading, so ``tests/test_ga.py`` checks that
every case still gives the same bits (float.hex) -- ``python tests/data/ga_pins.py --check`` does the same.
Re-recorded once since, when the trajectory searches' programs moved to XLA CPU's elemental fusion emitters
(``trajax.xla_options``): in ``route1_energy_tf1_seed0`` one entry of ``history_best`` and two of
``history_mean`` moved by at most 3.6e-16 relative (the emitters contract multiply-adds differently); its best
index_m, objective and generation count, and every other case, are unchanged bit for bit. Re-recorded a
second time when the table build moved to LLVM's optimisation level 0 (``trajax.xla_options.ONE_SHOT``): the
tables' last bits moved, and with them in the two trajectory cases entries of ``objective``, ``history_best``
and ``history_mean`` (and route 1's ``best_objective``) by at most 5.6e-16 relative; their best index_m and
generation counts, and every family case, are unchanged bit for bit.

Cases: the synthetic objective family of ``tests/test_ga.py`` on the thesis settings, elitism, an odd
population and NaN objectives; and two trajectory searches (``ga_search``, path evaluator, N = 101): minimum
energy on thesis route 1 at tf = 1 s and the ratio objective on route 2 at tf = 0.6 s (20 generations).
"""
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp

PINS = Path(__file__).with_name("ga_pins.json")


def family(x, a, b, c, lb, nan_above):
    """objective a (x - c)^2 + b x (NaN where x > nan_above); violation lb - x."""
    obj = a * (x - c) ** 2 + b * x
    return jnp.where(x > nan_above, jnp.nan, obj), lb - x


def _params(a=0.0, b=0.0, c=0.0, lb=0.0, nan_above=10.0):
    return a, b, c, lb, nan_above


SMALL = dict(population=11, bits=12, mutation_bits=1, max_generations=30, converge_count=10, elitism=1)

# name -> (config overrides, objective parameters, seed, max_generations or None)
FAMILY_CASES = {
    "quad_seed0": ({}, _params(a=1.0, c=1.8), 0, None),
    "quad_seed1": ({}, _params(a=1.0, c=1.8), 1, None),
    "constrained_seed2": ({}, _params(b=1.0, lb=1.7), 2, None),
    "low_elite_seed5": ({"elitism": 1}, _params(b=1.0), 5, None),
    "nan_above_seed0": ({}, _params(a=1.0, c=1.9, nan_above=2.0), 0, None),
    "small_low_seed2_g7": (SMALL, _params(b=1.0), 2, 7),
    "small_all_nan_seed0": (SMALL, _params(b=1.0, nan_above=0.0), 0, None),
}
# name -> (objective, route number, tf, seed, max_generations)
TRAJECTORY_CASES = {
    "route1_energy_tf1_seed0": ("energy", 1, 1.0, 0, 200),
    "route2_ratio_tf0.6_seed3_g20": ("ratio", 2, 0.6, 3, 20),
}
TRAJECTORY_SAMPLES = 101


def _hex(x):
    return [float(v).hex() for v in jnp.ravel(jnp.asarray(x))]


def outcome(res) -> dict:
    """The pinned fields of a GAResult: scalars, histories and the final population, bit for bit."""
    st = res.state
    return {
        "best_index_m": float(res.best_index_m).hex(),
        "best_objective": float(res.best_objective).hex(),
        "best_violation": float(res.best_violation).hex(),
        "generations": int(res.generations),
        "evaluations": int(res.evaluations),
        "converged": bool(res.converged),
        "history_best": _hex(res.history_best),
        "history_mean": _hex(res.history_mean),
        "population": ["".join(str(int(b)) for b in row) for row in st.bits],
        "objective": _hex(st.objective),
        "violation": _hex(st.violation),
    }


def run_family_case(name: str):
    from trajax.optimisers import ga
    overrides, p, seed, mg = FAMILY_CASES[name]
    runner = ga.make_runner(family, ga.GAConfig()._replace(**overrides))
    return runner(jax.random.PRNGKey(seed), *p, max_generations=mg)


def run_trajectory_case(name: str):
    from trajax.joint_path import closed_form_path
    from trajax.optimisers.ga import GAConfig
    from trajax.optimisers.trajectory_ga import ga_search
    from trajax.parsers import builtin_robot
    from trajax.route import thesis_route
    objective, route_no, tf, seed, mg = TRAJECTORY_CASES[name]
    robot = builtin_robot()
    path = closed_form_path(robot, thesis_route(route_no))
    return ga_search(robot, path, jax.random.PRNGKey(seed), jnp.asarray(tf), jnp.asarray(mg, jnp.int32),
                     objective=objective, ga_cfg=GAConfig(), samples=TRAJECTORY_SAMPLES, profile="octic",
                     evaluator="path")


def record() -> dict:
    pins = {name: outcome(run_family_case(name)) for name in FAMILY_CASES}
    pins.update({name: outcome(run_trajectory_case(name)) for name in TRAJECTORY_CASES})
    return pins


if __name__ == "__main__":
    import trajax  # noqa: F401  (x64)
    new = record()
    if "--check" in sys.argv:
        old = json.loads(PINS.read_text())
        bad = [k for k in old if old[k] != new[k]]
        print("all pins identical" if not bad else f"DIFFERENT: {bad}")
        sys.exit(1 if bad else 0)
    PINS.write_text(json.dumps(new, indent=1) + "\n")
    print(f"wrote {PINS}")
