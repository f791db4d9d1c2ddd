"""Successive bisection on the travel time ``tf`` driven by a GA (thesis section 5.4, eqs. 5.5-5.13).

At each candidate ``tf`` a GA (:mod:`trajax.optimisers.ga`) minimises the
ratio ``r`` (the largest torque/speed demand over its limit; ``r <= 1`` is
feasible) over ``index_m``.  The bracket ``[tf_lo, tf_hi]`` keeps ``tf_hi``
feasible and ``tf_lo`` infeasible (or the user lower bound), and is halved
until it is narrower than ``tol_tf`` and the feasible answer at ``tf_hi``
uses the limits to within ``tol_r`` (``1 - r_hi <= tol_r``).

This is plain Python over steps: each step is one call of ``ratio_ga``, which
the caller compiles once with ``tf`` traced (see :func:`trajax.optimisers.ga.make_runner`).
"""
from __future__ import annotations

import math
from typing import Callable, List, NamedTuple, Tuple

__all__ = ["BisectionStep", "BisectionResult", "bisect_min_time"]

INFEASIBLE_REASON = "infeasible up to tf_max_cap"


class BisectionStep(NamedTuple):
    """One evaluation of ``ratio_ga``; ``tf_lo``/``tf_hi`` are the bracket *after* it."""

    tf: float
    index_m: float
    r: float
    feasible: bool
    tf_lo: float
    tf_hi: float
    phase: str  # "initial" (tf_init), "double" (tf_hi doubled) or "bisect"


class BisectionResult(NamedTuple):
    """Result of :func:`bisect_min_time`.

    index_m, tf, ratio: the feasible answer at ``tf_hi`` (when ``feasible``);
        when not feasible, the last point tried (the largest ``tf``).
    feasible:  a feasible ``tf`` was found.
    steps:     number of bisection steps (GA calls in the bisection loop; the
               initial and doubling calls are not counted, see ``history``).
    criterion: "converged", "max_steps" or "infeasible up to tf_max_cap".
    doubled:   how many times ``tf_hi`` was doubled before bisection (0 = tf_init feasible).
    history:   every GA call, in order, as :class:`BisectionStep`.
    """

    index_m: float
    tf: float
    ratio: float
    feasible: bool
    steps: int
    criterion: str
    doubled: int
    history: List[BisectionStep]


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"bisection.{name}: must be a finite number > 0, got {value!r}")


def bisect_min_time(
    ratio_ga: Callable[[float], Tuple[float, float]],
    tf_init: float,
    *,
    tf_lo: float = 0.2,
    tol_tf: float = 1e-3,
    tol_r: float = 1e-3,
    max_steps: int = 40,
    tf_max_cap: float = 60.0,
) -> BisectionResult:
    """Minimum feasible travel time by successive bisection (thesis 5.4, eqs. 5.5-5.13).

    ``ratio_ga(tf) -> (index_m, r)`` runs a GA minimising ``r`` at travel time
    ``tf`` and returns its best ``index_m`` and ``r`` (``r <= 1`` feasible; NaN
    counts as infeasible).

    1. ``tf_hi = tf_init``.  While ``r(tf_hi) > 1``: ``tf_lo = tf_hi`` (a
       known-infeasible time is a valid lower bracket), double ``tf_hi``
       (the last try is clamped to ``tf_max_cap``).  If still infeasible at
       ``tf_max_cap`` -> ``feasible=False``, criterion ``"infeasible up to tf_max_cap"``.
    2. Loop: ``tf = (tf_hi - tf_lo)/2 + tf_lo``; if ``r(tf) > 1``: ``tf_lo = tf``,
       else ``tf_hi = tf`` and ``(index_m, r, tf)`` becomes the answer.  Stop with
       ``"converged"`` when ``tf_hi - tf_lo <= tol_tf`` and ``1 - r_hi <= tol_r``,
       or ``"max_steps"`` after ``max_steps`` steps.

    Raises ``ValueError`` when ``tf_lo >= tf_init`` or a tolerance/limit is invalid.
    """
    _check_positive("tf_init", tf_init)
    _check_positive("tol_tf", tol_tf)
    _check_positive("tol_r", tol_r)
    _check_positive("tf_max_cap", tf_max_cap)
    if not (isinstance(max_steps, int) and not isinstance(max_steps, bool) and max_steps >= 0):
        raise ValueError(f"bisection.max_steps: must be an integer >= 0, got {max_steps!r}")
    if not (isinstance(tf_lo, (int, float)) and math.isfinite(tf_lo) and tf_lo >= 0):
        raise ValueError(f"objective.tf_lo: must be a finite number >= 0, got {tf_lo!r}")
    tf_lo = float(tf_lo)
    tf_hi = float(tf_init)
    if tf_lo >= tf_hi:
        raise ValueError(f"objective.tf_lo: must be < tf_hi (tf_init), got tf_lo={tf_lo}, tf_hi={tf_hi}")

    history: List[BisectionStep] = []

    def evaluate(tf: float) -> Tuple[float, float, bool]:
        index_m, r = ratio_ga(tf)
        index_m, r = float(index_m), float(r)
        return index_m, r, bool(r <= 1.0)  # NaN -> infeasible

    # --- phase 1: make tf_hi feasible by doubling
    index_m, r, ok = evaluate(tf_hi)
    history.append(BisectionStep(tf_hi, index_m, r, ok, tf_lo, tf_hi, "initial"))
    doubled = 0
    while not ok:
        if tf_hi >= tf_max_cap:
            return BisectionResult(index_m, tf_hi, r, False, 0, INFEASIBLE_REASON, doubled, history)
        tf_lo = tf_hi
        tf_hi = min(2.0 * tf_hi, float(tf_max_cap))
        doubled += 1
        index_m, r, ok = evaluate(tf_hi)
        history.append(BisectionStep(tf_hi, index_m, r, ok, tf_lo, tf_hi, "double"))

    best = (index_m, r, tf_hi)  # the feasible answer at tf_hi

    # --- phase 2: bisection
    steps = 0
    criterion = "max_steps"
    while True:
        if tf_hi - tf_lo <= tol_tf and 1.0 - best[1] <= tol_r:
            criterion = "converged"
            break
        if steps >= max_steps:
            criterion = "max_steps"
            break
        tf = (tf_hi - tf_lo) / 2.0 + tf_lo
        index_m, r, ok = evaluate(tf)
        steps += 1
        if ok:
            tf_hi = tf
            best = (index_m, r, tf)
        else:
            tf_lo = tf
        history.append(BisectionStep(tf, index_m, r, ok, tf_lo, tf_hi, "bisect"))

    return BisectionResult(best[0], best[2], best[1], True, steps, criterion, doubled, history)
