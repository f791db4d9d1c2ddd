"""Objectives for the optimisers, built on a population evaluator (thesis section 5.3 eq. 5.2–5.3, 5.4 eq. 5.7).

An objective maps index_m [P] (and traced extras such as tf) to (objective [P], violation [P]), the GA's
interface: violation <= 0 is feasible, feasible individuals rank before infeasible ones, infeasible ones by
how far they violate. A trajectory that is not ``ok`` (an unreachable sample, a non-finite number) gets
objective = violation = +inf: it can never be the answer and never carries a NaN into the ranking.
"""

from __future__ import annotations

import jax.numpy as jnp

from trajax.evaluators.direct import Summary


def max_ratio(summary: Summary):
    """r = max over joints and samples of max(|tau_i| / tau_max_i, |qd_i| / qd_max_i) (eq. 5.7 with speeds)."""
    return jnp.maximum(summary.max_torque_ratio, summary.max_speed_ratio)


ENERGY_MODELS = ("thesis", "electrical")
# The Summary field each energy model reads (the integral a path evaluator is asked for: ``path_summary``'s totals)
ENERGY_TOTAL = {"thesis": "energy", "electrical": "energy_electrical"}


def energy_total(energy: str = "thesis") -> str:
    """The Summary field of an energy model: "thesis" (eq. 5.2, ``energy``, with the drive torques where the
    robot has drives) or "electrical" (E_elec at the drives' bus, ``energy_electrical``)."""
    if energy not in ENERGY_TOTAL:
        raise ValueError(f"energy must be one of {ENERGY_MODELS}, got {energy!r}")
    return ENERGY_TOTAL[energy]


def energy_value(summary: Summary, energy: str = "thesis"):
    """The energy an optimiser minimises: ``summary``'s field ``energy_total(energy)``."""
    return getattr(summary, energy_total(energy))


def energy_terms(summary: Summary, energy: str = "thesis"):
    """Minimum energy subject to the torque and speed limits: (E, r - 1); ``energy`` selects E
    (``energy_value``)."""
    bad = ~summary.ok
    objective = jnp.where(bad, jnp.inf, energy_value(summary, energy))
    violation = jnp.where(bad, jnp.inf, max_ratio(summary) - 1.0)
    return objective, violation


def ratio_terms(summary: Summary):
    """The ratio r itself, minimised by the GA inside the minimum-time bisection: (r, 0)."""
    bad = ~summary.ok
    objective = jnp.where(bad, jnp.inf, max_ratio(summary))
    return objective, jnp.where(bad, jnp.inf, 0.0)


def energy_objective(population_eval, energy: str = "thesis"):
    """GA objective ``(index_m [P], tf) -> (E [P], r - 1 [P])`` at one travel time (E: ``energy_value``)."""
    def fn(index_m, tf):
        return energy_terms(population_eval(index_m, jnp.full_like(index_m, tf)), energy)
    return fn


def electrical_energy_objective(population_eval):
    """``energy_objective`` minimising the electrical energy E_elec (``trajax.drives``)."""
    return energy_objective(population_eval, "electrical")


def ratio_objective(population_eval):
    """GA objective ``(index_m [P], tf) -> (r [P], 0)`` at one travel time."""
    def fn(index_m, tf):
        return ratio_terms(population_eval(index_m, jnp.full_like(index_m, tf)))
    return fn
