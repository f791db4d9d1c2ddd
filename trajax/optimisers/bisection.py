"""Successive bisection on the travel time ``tf`` driven by a GA (thesis section 5.4, eqs. 5.5-5.13).

At each candidate ``tf`` a GA (:mod:`trajax.optimisers.ga`) minimises the
ratio ``r`` (the largest torque/speed demand over its limit; ``r <= 1`` is
feasible) over ``index_m``.  The bracket ``[tf_lo, tf_hi]`` keeps ``tf_hi``
feasible and ``tf_lo`` infeasible (or the user lower bound), and is halved
until it is narrower than ``tol_tf`` and the feasible answer at ``tf_hi``
uses the limits to within ``tol_r`` (``1 - r_hi <= tol_r``).

Two forms of the same algorithm:

* :func:`bisect_min_time`: plain Python over steps, each step one call of ``ratio_ga``, which the caller
  compiles once with ``tf`` traced (see :func:`trajax.optimisers.ga.make_runner`);
* :func:`bisection_loop`: the whole search as one ``lax.while_loop`` whose body runs the GA, so that GA +
  bisection is one compiled program (no Python dispatch per generation or step);
  :func:`trajax.optimisers.trajectory_ga.ga_bisect_min_time` is it on a robot and joint path, and
  :func:`to_bisection_result` turns its arrays into the same :class:`BisectionResult`.
"""
from __future__ import annotations

import math
from typing import Any, Callable, List, NamedTuple, Tuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["BisectionStep", "BisectionResult", "bisect_min_time", "RatioGA", "CompiledBisection",
           "bisection_loop", "check_bisection_args", "max_doublings", "to_bisection_result", "PHASES", "CRITERIA"]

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


def check_bisection_args(tf_init, tf_lo, tol_tf, tol_r, max_steps, tf_max_cap) -> None:
    """Raise ``ValueError`` naming the argument when a bisection setting is invalid."""
    _check_positive("tf_init", tf_init)
    _check_positive("tol_tf", tol_tf)
    _check_positive("tol_r", tol_r)
    _check_positive("tf_max_cap", tf_max_cap)
    if not (isinstance(max_steps, int) and not isinstance(max_steps, bool) and max_steps >= 0):
        raise ValueError(f"bisection.max_steps: must be an integer >= 0, got {max_steps!r}")
    if not (isinstance(tf_lo, (int, float)) and math.isfinite(tf_lo) and tf_lo >= 0):
        raise ValueError(f"objective.tf_lo: must be a finite number >= 0, got {tf_lo!r}")
    if float(tf_lo) >= float(tf_init):
        raise ValueError(f"objective.tf_lo: must be < tf_hi (tf_init), got tf_lo={float(tf_lo)}, "
                         f"tf_hi={float(tf_init)}")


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
    check_bisection_args(tf_init, tf_lo, tol_tf, tol_r, max_steps, tf_max_cap)
    tf_lo = float(tf_lo)
    tf_hi = float(tf_init)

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


# --------------------------------------------------------------------------------------------------------
# The same bisection as one compiled program (a lax.while_loop over GA calls)
# --------------------------------------------------------------------------------------------------------

PHASES = ("initial", "double", "bisect")
CRITERIA = ("converged", "max_steps", INFEASIBLE_REASON)


class RatioGA(NamedTuple):
    """What one GA call inside the compiled bisection returns (all scalars)."""

    index_m: jax.Array      # () float; best index_m
    r: jax.Array            # () float; its ratio (<= 1 feasible; NaN infeasible)
    generations: jax.Array  # () int32; generations the GA ran
    evaluations: jax.Array  # () int32; trajectories it evaluated
    trace: Any = None       # optional pytree of arrays kept per call (e.g. the GA's convergence history)


class CompiledBisection(NamedTuple):
    """Result of :func:`bisection_loop` (arrays; H = 1 + max_doublings + max_steps history slots, the first
    ``calls`` of them used; see :func:`to_bisection_result` for the Python :class:`BisectionResult`)."""

    index_m: jax.Array      # () float; the feasible answer at tf_hi, or the last point tried if infeasible
    tf: jax.Array           # () float; s
    ratio: jax.Array        # () float
    feasible: jax.Array     # () bool; a feasible tf was found
    steps: jax.Array        # () int32; bisection steps (phase "bisect")
    criterion: jax.Array    # () int32; index into CRITERIA
    doubled: jax.Array      # () int32; doublings of tf_hi before bisection
    calls: jax.Array        # () int32; GA calls made (history entries used)
    h_tf: jax.Array         # [H] float; tf of each GA call (unused slots NaN)
    h_index_m: jax.Array    # [H] float; its best index_m
    h_r: jax.Array          # [H] float; its ratio
    h_feasible: jax.Array   # [H] bool; r <= 1
    h_tf_lo: jax.Array      # [H] float; the bracket after the call
    h_tf_hi: jax.Array      # [H] float
    h_phase: jax.Array      # [H] int32; index into PHASES (-1 unused)
    h_generations: jax.Array  # [H] int32; the GA's generations (0 unused)
    h_evaluations: jax.Array  # [H] int32; the GA's evaluations (0 unused)
    h_trace: Any = None       # RatioGA.trace of each call, leaves [H, ...] (zeros unused); None without one


class _Loop(NamedTuple):
    i: jax.Array          # () int32; GA calls done
    phase: jax.Array      # () int32; 0 = making tf_hi feasible (initial, doubling), 1 = bisection
    done: jax.Array       # () bool
    tf_lo: jax.Array      # () float
    tf_hi: jax.Array      # () float
    best: tuple           # (index_m, r, tf) () float each: the feasible answer at tf_hi (phase 1)
    last: tuple           # (index_m, r) () float each: the last GA answer
    steps: jax.Array      # () int32
    doubled: jax.Array    # () int32
    criterion: jax.Array  # () int32
    feasible: jax.Array   # () bool
    history: tuple        # the h_* arrays of CompiledBisection, [H] each
    trace: Any            # RatioGA.trace per call, leaves [H, ...] (None without one)


def max_doublings(tf_init: float, tf_max_cap: float) -> int:
    """How many doublings of ``tf_init`` (the last clamped to ``tf_max_cap``) reach the cap, as
    :func:`bisect_min_time` does them."""
    n, t = 0, float(tf_init)
    while t < tf_max_cap:
        t = min(2.0 * t, float(tf_max_cap))
        n += 1
    return n


def bisection_loop(ratio_ga: Callable[[jax.Array, jax.Array], RatioGA], key, tf_init, *, tf_lo, tol_tf,
                   tol_r, tf_max_cap, max_steps: int, max_doublings: int, trace_like=None) -> CompiledBisection:
    """:func:`bisect_min_time` (thesis 5.4, eqs. 5.5-5.13) as one ``lax.while_loop``, one GA call per
    iteration: traceable, so the whole search compiles into one program.

    ratio_ga(key, tf) -> :class:`RatioGA`, traceable (e.g. a GA run minimising r at tf). Call number i
    (0 = the initial tf, then the doublings, then the bisection steps) gets ``jax.random.fold_in(key, i)``,
    the keys the time mode gives the Python bisection. tf_init, tf_lo, tol_tf, tol_r, tf_max_cap: traced
    scalars (s); max_steps, max_doublings: static ints (the history length; ``max_doublings(tf_init,
    tf_max_cap)`` is enough). The arithmetic (midpoint ``(tf_hi - tf_lo) / 2 + tf_lo``, doubling clamped to
    the cap, the feasibility test ``r <= 1``, the stopping rules and their order) is that of
    :func:`bisect_min_time`, so with the same GA answers the brackets, the answer and the history are the
    same numbers. Arguments are not validated here (see :func:`bisect_min_time` for the rules).
    trace_like: a pytree of arrays (or ``jax.ShapeDtypeStruct``) shaped like ``RatioGA.trace``, kept per call
    in ``h_trace``; None when ratio_ga returns no trace.
    """
    dt = jnp.result_type(float)
    H = 1 + int(max_doublings) + int(max_steps)
    f = lambda x: jnp.asarray(x, dt)
    tf_init, tf_lo, tol_tf, tol_r, cap = map(f, (tf_init, tf_lo, tol_tf, tol_r, tf_max_cap))
    nan = jnp.full((H,), jnp.nan, dt)
    zero_i = jnp.zeros((), jnp.int32)
    history = (nan, nan, nan, jnp.zeros((H,), bool), nan, nan, jnp.full((H,), -1, jnp.int32),
               jnp.zeros((H,), jnp.int32), jnp.zeros((H,), jnp.int32))
    trace = jax.tree_util.tree_map(lambda a: jnp.zeros((H,) + tuple(a.shape), a.dtype), trace_like)
    init = _Loop(i=zero_i, phase=zero_i, done=jnp.zeros((), bool), tf_lo=tf_lo, tf_hi=tf_init,
                 best=(f(jnp.nan), f(jnp.nan), f(jnp.nan)), last=(f(jnp.nan), f(jnp.nan)), steps=zero_i,
                 doubled=zero_i, criterion=zero_i, feasible=jnp.zeros((), bool), history=history, trace=trace)

    def stop_rule(tf_lo, tf_hi, best_r, steps):
        """(done, criterion) of the bisection phase, checked before each step as bisect_min_time does."""
        conv = (tf_hi - tf_lo <= tol_tf) & (1.0 - best_r <= tol_r)
        return conv | (steps >= max_steps), jnp.where(conv, 0, 1).astype(jnp.int32)

    def body(c: _Loop) -> _Loop:
        bisecting = c.phase == 1
        tf = jnp.where(bisecting, (c.tf_hi - c.tf_lo) / 2.0 + c.tf_lo, c.tf_hi)
        res = ratio_ga(jax.random.fold_in(key, c.i), tf)
        m, r = f(res.index_m), f(res.r)
        ok = r <= 1.0  # NaN -> infeasible

        # phase 0 (initial / doubling): tf = tf_hi
        at_cap = c.tf_hi >= cap
        p0_infeasible_end = ~ok & at_cap
        p0_lo = jnp.where(ok | at_cap, c.tf_lo, c.tf_hi)
        p0_hi = jnp.where(ok | at_cap, c.tf_hi, jnp.minimum(2.0 * c.tf_hi, cap))
        # phase 1 (bisection): tf the midpoint
        p1_lo = jnp.where(ok, c.tf_lo, tf)
        p1_hi = jnp.where(ok, tf, c.tf_hi)

        tf_lo = jnp.where(bisecting, p1_lo, p0_lo)
        tf_hi = jnp.where(bisecting, p1_hi, p0_hi)
        steps = c.steps + bisecting.astype(jnp.int32)
        doubled = c.doubled + (~bisecting & ~ok & ~at_cap).astype(jnp.int32)
        take = ok  # a feasible answer becomes the best in both phases (phase 0: tf = tf_hi)
        best = tuple(jnp.where(take, new, old) for new, old in zip((m, r, tf), c.best))
        phase = jnp.where(bisecting | ok, 1, 0).astype(jnp.int32)
        stop, crit = stop_rule(tf_lo, tf_hi, best[1], steps)
        in_bisection = phase == 1
        done = jnp.where(in_bisection, stop, p0_infeasible_end)
        criterion = jnp.where(in_bisection, crit, 2).astype(jnp.int32)

        # the history records the bracket after the call; phase 0 records the bracket it evaluated
        rec_lo = jnp.where(bisecting, tf_lo, c.tf_lo)
        rec_hi = jnp.where(bisecting, tf_hi, c.tf_hi)
        label = jnp.where(bisecting, 2, jnp.where(c.i == 0, 0, 1)).astype(jnp.int32)
        values = (tf, m, r, ok, rec_lo, rec_hi, label, jnp.asarray(res.generations, jnp.int32),
                  jnp.asarray(res.evaluations, jnp.int32))
        history = tuple(h.at[c.i].set(v) for h, v in zip(c.history, values))
        trace = jax.tree_util.tree_map(lambda h, v: h.at[c.i].set(v), c.trace, res.trace)
        return _Loop(i=c.i + 1, phase=phase, done=done, tf_lo=tf_lo, tf_hi=tf_hi, best=best, last=(m, r),
                     steps=steps, doubled=doubled, criterion=criterion, feasible=in_bisection, history=history,
                     trace=trace)

    def cond(c: _Loop):
        return ~c.done & (c.i < H)

    # max_steps = 0 with a feasible tf_init stops right after the first call: the stop rule sees steps >= 0
    c = jax.lax.while_loop(cond, body, init)
    feasible = c.feasible
    index_m = jnp.where(feasible, c.best[0], c.last[0])
    ratio = jnp.where(feasible, c.best[1], c.last[1])
    tf = jnp.where(feasible, c.best[2], c.tf_hi)
    return CompiledBisection(index_m, tf, ratio, feasible, jnp.where(feasible, c.steps, 0), c.criterion,
                             c.doubled, c.i, *c.history, c.trace)


def to_bisection_result(res: CompiledBisection) -> BisectionResult:
    """The Python :class:`BisectionResult` of a compiled bisection (host values, the history as steps)."""
    n = int(res.calls)
    h = [np.asarray(x)[:n] for x in (res.h_tf, res.h_index_m, res.h_r, res.h_feasible, res.h_tf_lo,
                                     res.h_tf_hi, res.h_phase)]
    history = [BisectionStep(float(tf), float(m), float(r), bool(ok), float(lo), float(hi), PHASES[int(p)])
               for tf, m, r, ok, lo, hi, p in zip(*h)]
    return BisectionResult(float(res.index_m), float(res.tf), float(res.ratio), bool(res.feasible),
                           int(res.steps), CRITERIA[int(res.criterion)], int(res.doubled), history)
