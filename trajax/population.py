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
        raise ConfigError("trajectory.evaluator: \"path\" is not available yet")
    else:
        raise ConfigError(f"trajectory.evaluator: unknown evaluator {evaluator!r}")
    return fn
