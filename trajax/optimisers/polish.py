"""Gradient polishing of the octic shape index_m: refine an answer (a GA's, or any x0) of a smooth or
piecewise-smooth scalar objective f(index_m) using JAX derivatives (forward mode), inside [lo, hi] =
[35/24, 35/16].

Method (one compiled ``lax.scan`` of ``steps`` iterations): a safeguarded Newton iteration on f' = 0.
  * Proposals come from an optax transformation fed with df/dm; the default, ``secant_newton``, takes the
    Newton step -f'/f'' with f'' from the secant of the last two gradients (a fixed small step along -f' when
    that curvature is not positive). Any optax optimiser (``optax.adam(...)``) may be passed instead.
  * A bracket [a, b] with f' < 0 at a and f' > 0 at b (initially [lo, hi], whose end gradients are evaluated)
    always holds a local minimum (or the kink of a max of smooth functions, where f' changes sign without
    vanishing: tf_min(index_m) is such a max, non-smooth at its minimum). A proposal outside (a, b), a
    non-finite value, or a bracket that has not halved over the last two steps gives the bisection midpoint
    instead, so the bracket shrinks at least 2x every two steps whatever the objective's smoothness, and
    Newton's quadratic convergence is kept where f is smooth.
  * The best point seen (x0 and the interval ends included) is returned: polishing never makes x0 worse.
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple, Optional

import jax
import jax.numpy as jnp
import optax

from trajax.aot import persistent_jit
from trajax.evaluators.path_tables import PathTables, path_summary, tf_min
from trajax.objectives import energy_value
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN
from trajax.robot import Robot
from trajax.xla_options import ELEMENTAL
from trajax.xla_options import jit as xla_jit

__all__ = ["PolishHistory", "PolishResult", "polish", "polish_energy", "polish_time", "secant_newton"]


class SecantState(NamedTuple):
    """State of ``secant_newton``."""

    x_prev: jax.Array  # () float64, the previous parameter
    g_prev: jax.Array  # () float64, the gradient there
    count: jax.Array  # () int32, updates done


def secant_newton(fallback_step: float) -> optax.GradientTransformation:
    """Newton steps -g / h with h = (g - g_prev) / (x - x_prev) (secant curvature); -fallback_step sign(g) on
    the first call or when h is not positive and finite. Needs ``params`` in ``update``."""

    def init(params):
        return SecantState(jnp.zeros_like(params), jnp.zeros_like(params), jnp.zeros((), jnp.int32))

    def update(updates, state, params=None):
        g = updates
        dx = params - state.x_prev
        curvature = (g - state.g_prev) / jnp.where(dx == 0, 1.0, dx)
        newton = (state.count > 0) & (dx != 0) & (curvature > 0) & jnp.isfinite(curvature)
        step = jnp.where(newton, -g / jnp.where(newton, curvature, 1.0), -fallback_step * jnp.sign(g))
        return step, SecantState(params, g, state.count + 1)

    return optax.GradientTransformation(init, update)


class PolishHistory(NamedTuple):
    """Per iteration (S = steps)."""

    x: jax.Array  # [S] index_m evaluated
    value: jax.Array  # [S] f there
    grad: jax.Array  # [S] df/dm there
    best: jax.Array  # [S] best value so far
    width: jax.Array  # [S] bracket width b - a after the step


class PolishResult(NamedTuple):
    x: jax.Array  # () best index_m found
    value: jax.Array  # () f(x) <= value0
    x0: jax.Array  # () the start
    value0: jax.Array  # () f(x0)
    history: PolishHistory


class _State(NamedTuple):
    x: jax.Array  # () next point to evaluate
    a: jax.Array  # () bracket: f' < 0 at a (or a = lo)
    b: jax.Array  # () f' > 0 at b (or b = hi)
    width_1: jax.Array  # () bracket width one step ago
    width_2: jax.Array  # () two steps ago
    best_x: jax.Array
    best_v: jax.Array
    opt_state: optax.OptState


def _value_and_grad(objective, x):
    """f(x) and df/dm by forward mode: one jvp through the objective's scan carries the derivative along the
    samples, where reverse mode stores the scan's residuals and runs it backwards: forward mode runs and
    needs no stored residuals for this one-parameter objective, with the same answers."""
    v, g = jax.jvp(objective, (x,), (jnp.ones_like(x),))
    good = jnp.isfinite(v) & jnp.isfinite(g)
    return jnp.where(good, v, jnp.inf), jnp.where(good, g, 0.0), good


def _iterate(objective, x0, lo, hi, steps: int, optimiser) -> PolishResult:
    """The polish iteration (traced inside a compiled caller): ``objective`` maps index_m () -> ()."""
    x0 = jnp.clip(jnp.asarray(x0, jnp.float64), lo, hi)
    v0, g0, _ = _value_and_grad(objective, x0)
    v_lo, g_lo, _ = _value_and_grad(objective, lo)
    v_hi, g_hi, _ = _value_and_grad(objective, hi)
    # The ends are candidates too (a minimum on the boundary is reached exactly).
    best_x, best_v = x0, v0
    for xe, ve in ((lo, v_lo), (hi, v_hi)):
        take = ve < best_v
        best_x, best_v = jnp.where(take, xe, best_x), jnp.where(take, ve, best_v)
    a, b = jnp.asarray(lo, jnp.float64), jnp.asarray(hi, jnp.float64)
    # Bracket from x0's gradient: f' > 0 -> minimum to the left.
    b = jnp.where(g0 > 0, x0, b)
    a = jnp.where(g0 < 0, x0, a)
    opt_state = optimiser.init(x0)
    step0, opt_state = optimiser.update(g0, opt_state, x0)
    x1 = x0 + step0
    x1 = jnp.where((x1 > a) & (x1 < b), x1, 0.5 * (a + b))
    width = b - a
    state = _State(x1, a, b, width, width, best_x, best_v, opt_state)

    def body(st: _State, _):
        x = st.x
        v, g, good = _value_and_grad(objective, x)
        take = v < st.best_v
        best_x = jnp.where(take, x, st.best_x)
        best_v = jnp.where(take, v, st.best_v)
        b = jnp.where(good & (g > 0), jnp.minimum(st.b, x), st.b)
        a = jnp.where(good & (g < 0), jnp.maximum(st.a, x), st.a)
        step, opt_state = optimiser.update(g, st.opt_state, x)
        proposal = x + step
        width = b - a
        stalled = width > 0.5 * st.width_2
        accept = good & (proposal > a) & (proposal < b) & ~stalled
        x_next = jnp.where(accept, proposal, 0.5 * (a + b))
        new = _State(x_next, a, b, width, st.width_1, best_x, best_v, opt_state)
        return new, (x, v, g, best_v, width)

    final, (xs, vs, gs, bests, widths) = jax.lax.scan(body, state, None, length=steps)
    return PolishResult(final.best_x, final.best_v, x0, v0, PolishHistory(xs, vs, gs, bests, widths))


@xla_jit(static_argnames=("objective", "steps", "optimiser"), compiler_options=ELEMENTAL)
def _polish(objective, x0, lo, hi, args, *, steps: int, optimiser) -> PolishResult:
    return _iterate(lambda m: objective(m, *args), x0, lo, hi, steps, optimiser)


def polish(objective: Callable, x0, *, args: tuple = (), steps: int = 50, lo: float = INDEX_M_MIN,
           hi: float = INDEX_M_MAX, optimiser: Optional[optax.GradientTransformation] = None) -> PolishResult:
    """Refine index_m from x0 on ``objective(index_m, *args)`` (forward-differentiable, ``jax.jvp``, and scalar
    in index_m, e.g. energy at a fixed tf or ``tf_min``; ``args``: a tuple of pytrees, traced) within [lo, hi].
    One compiled scan of ``steps`` gradient evaluations (plus three at the start: x0, lo, hi). Compiled once per
    (objective, steps, optimiser) and the shapes of ``args``: pass the same function object, with the data it
    needs in ``args`` rather than in a closure, to reuse the program (a closure's arrays are compiled in as
    constants). ``optimiser`` defaults to ``secant_newton(1e-3 (hi - lo))``.
    Returns the best point seen, never worse than x0. ``polish_energy`` and ``polish_time`` are the path
    evaluator's two objectives, compiled once per shape and kept on disk with the executable cache.
    """
    if optimiser is None:
        optimiser = _default_optimiser(float(hi - lo))
    return _polish(objective, jnp.asarray(x0, jnp.float64), jnp.asarray(lo, jnp.float64),
                   jnp.asarray(hi, jnp.float64), tuple(args), steps=steps, optimiser=optimiser)


def _iterate_on_index_m(objective, x0, steps: int) -> PolishResult:
    """``_iterate`` over [35/24, 35/16] with ``polish``'s default optimiser."""
    return _iterate(objective, x0, jnp.asarray(INDEX_M_MIN, jnp.float64), jnp.asarray(INDEX_M_MAX, jnp.float64),
                    steps, _default_optimiser(float(INDEX_M_MAX - INDEX_M_MIN)))


def _energy_at(m, tables, robot, tf, samples, profile, energy):
    summary = path_summary(tables, robot, m[None], tf[None], samples=samples, profile=profile)
    return energy_value(summary, energy)[0]


@persistent_jit(static_argnames=("samples", "profile", "energy", "steps"), compiler_options=ELEMENTAL)
def polish_energy(tables: PathTables, robot: Robot, x0, tf, *, samples: int, profile: str = "octic",
                  energy: str = "thesis", steps: int = 50) -> PolishResult:
    """``polish`` of the path evaluator's energy (``energy_value``: "thesis", eq. 5.2, or "electrical") at
    travel time tf (s) over index_m in [35/24, 35/16], from x0, with the default optimiser."""
    tf = jnp.asarray(tf, jnp.float64)
    return _iterate_on_index_m(lambda m: _energy_at(m, tables, robot, tf, samples, profile, energy), x0, steps)


@persistent_jit(static_argnames=("samples", "profile", "steps"), compiler_options=ELEMENTAL)
def polish_time(tables: PathTables, robot: Robot, x0, *, samples: int, profile: str = "octic",
                steps: int = 50) -> PolishResult:
    """``polish`` of the minimum travel time ``tf_min`` (s, eq. 5.7's limits) over index_m in [35/24, 35/16],
    from x0, with the default optimiser."""
    return _iterate_on_index_m(lambda m: tf_min(tables, robot, m, samples=samples, profile=profile), x0, steps)


@functools.lru_cache(maxsize=None)
def _default_optimiser(span: float) -> optax.GradientTransformation:
    return secant_newton(1e-3 * span)  # cached so that repeated calls hit the jit cache
