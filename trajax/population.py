"""Population evaluators: one compiled call that maps index_m [B], tf [B] to a ``Summary`` of [B] arrays.

Every optimiser, sweep and exhaustive search goes through ``make_population_evaluator`` so that the choice
of evaluator (``"direct"``: IK + RNEA at every sample; ``"path"``: the path-dynamics tables) and the
sharding over devices live in one place.
"""

from __future__ import annotations

import functools
from typing import Callable

from trajax.errors import ConfigError
from trajax.evaluate import DEFAULT_SAMPLES, Summary, batch_summary
from trajax.route import Branch

PopulationEvaluator = Callable[..., Summary]


def make_population_evaluator(robot, route, *, samples: int = DEFAULT_SAMPLES, profile: str = "octic",
                              branch: Branch = Branch(), evaluator: str = "direct") -> PopulationEvaluator:
    """A function ``(index_m [B], tf [B]) -> Summary [B]``, jitted, reusable for any B without side effects.

    evaluator: "direct" (``trajax.evaluate.batch_summary``) or "path" (``trajax.path_dynamics``).
    """
    if evaluator == "direct":
        fn = functools.partial(batch_summary, robot, route, samples=samples, profile=profile, branch=branch)
    elif evaluator == "path":
        from trajax.path_dynamics import build_tables, path_summary

        # Tables built once per route, here; passed to the sharded call as operands, not constants.
        tables = build_tables(robot, route, branch=branch)
        fn = functools.partial(path_summary, tables, robot, samples=samples, profile=profile)
    else:
        raise ConfigError(f"trajectory.evaluator: unknown evaluator {evaluator!r}")
    from trajax.parallel import shard_batched  # the one sharding step (all local devices)

    return shard_batched(fn)


# Kinds whose population evaluation uses the path-dynamics tables when the config leaves the choice open.
PATH_DEFAULT_KINDS = ("energy", "time", "exhaustive", "sweep")


def resolve_evaluator(choice: str, kind: str) -> str:
    """The evaluator a run uses: the config's explicit choice, else "path" for the population searches in
    PATH_DEFAULT_KINDS and "direct" for everything else (evaluate mode always uses "direct")."""
    if choice in ("direct", "path"):
        return choice
    return "path" if kind in PATH_DEFAULT_KINDS else "direct"
