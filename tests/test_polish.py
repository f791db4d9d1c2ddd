"""Gradient polishing against the exact optima (same N) and its never-worse guarantee."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from trajax.optimisers.polish import polish, polish_energy, polish_time
from trajax.evaluators.path_tables import tf_min

N_FAST = 201  # = conftest N_FAST: the exact optima of the `exact_optimum` fixture use it
STEPS = 50  # the default; one compiled polish program per objective and shape
INDEX_M_TOL = 1e-7  # the requirement on index_m


def time_objective(m, tables, robot):
    return tf_min(tables, robot, m, samples=N_FAST)


@pytest.mark.parametrize("number", [1, 2, 3])
def test_polish_time_reaches_exact_optimum(robot, tables, exact_optimum, number):
    """tf_min is a max of smooth functions (a kink at its interior minimum on routes 1 and 3; the minimum is
    at index_m = 35/24 on route 2): the bracketed Newton iteration reaches the exact optimum from anywhere.
    (``polish_time``: the time mode's polish, one program for the three routes.)"""
    exact = exact_optimum("time", number)
    for x0 in (35 / 24 + 0.01, 1.8, 2.18):
        res = polish_time(tables[number], robot, jnp.asarray(x0), samples=N_FAST, steps=STEPS)
        assert abs(float(res.x) - exact.index_m) < INDEX_M_TOL
        assert float(res.value) <= exact.value * (1 + 1e-12)
        assert float(res.value) <= float(res.value0)


@pytest.mark.parametrize("number", [1, 3])
def test_polish_energy_reaches_exact_optimum(robot, tables, exact_optimum, number):
    exact = exact_optimum("energy", number, 1.0)
    res = polish_energy(tables[number], robot, jnp.asarray(1.9), jnp.asarray(1.0), samples=N_FAST, steps=STEPS)
    assert abs(float(res.x) - exact.index_m) < INDEX_M_TOL
    assert float(res.value) <= exact.value * (1 + 1e-12)


def test_polish_never_worse(robot, tables, exact_optimum):
    """From the optimum itself, with a poor optimiser, and on a multimodal objective: never worse than x0.
    The generic ``polish`` of a function with its data in ``args`` is ``polish_time`` (another compiled
    program of the same iteration: its steps and values to 1e-12)."""
    exact = exact_optimum("time", 1)
    res = polish(time_objective, exact.index_m, args=(tables[1], robot), steps=STEPS)
    assert float(res.value) <= float(res.value0)
    same = polish_time(tables[1], robot, jnp.asarray(exact.index_m), samples=N_FAST, steps=STEPS)
    for a, b in zip(jax.tree.leaves(res), jax.tree.leaves(same)):
        if np.asarray(b).dtype.kind == "f":
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * float(np.max(np.abs(b), initial=0.0)))
        else:
            np.testing.assert_array_equal(a, b)
    res = polish(time_objective, 1.7, args=(tables[1], robot), steps=20, optimiser=optax.adam(0.5))
    assert float(res.value) <= float(res.value0)
    bumpy = lambda m: jnp.sin(40.0 * m) + 0.1 * m
    for x0 in np.linspace(1.46, 2.18, 7):
        res = polish(bumpy, x0, steps=30)
        assert float(res.value) <= float(res.value0)
        assert 35 / 24 <= float(res.x) <= 35 / 16
        # the derivative the iteration used at each point (forward mode) against the closed form
        x = np.asarray(res.history.x)
        np.testing.assert_allclose(res.history.grad, 40.0 * np.cos(40.0 * x) + 0.1, rtol=1e-12, atol=1e-12)
