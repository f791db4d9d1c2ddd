"""trajax.small_linalg (the numerical IK's 6 x 6 solves and smallest singular values without LAPACK) against
NumPy's LAPACK, and the reason it exists: no program of the numerical IK calls jaxlib's LAPACK kernels, whose
batched calls can hang a process on a 2-core machine (two of them at once hold the whole thread pool)."""
import jax
import jax.numpy as jnp
import numpy as np

from trajax import small_linalg
from trajax.compiled import CONTINUATION_CHUNK, continue_path, levenberg_marquardt
from trajax.joint_path import NumericalIKPath
from trajax.parsers import builtin_robot
from trajax.route import thesis_route

solve = jax.jit(jax.vmap(small_linalg.solve))
smallest = jax.jit(jax.vmap(small_linalg.smallest_singular_value))


def _matrices(seed: int, count: int = 300):
    """Random 6 x 6 matrices, and as many with a smallest singular value from 1e-8 to 1e-1."""
    rng = np.random.default_rng(seed)
    plain = rng.normal(size=(count, 6, 6))
    u, s, vt = np.linalg.svd(rng.normal(size=(count, 6, 6)))
    s[:, -1] = 10.0 ** rng.uniform(-8, -1, count)
    return np.concatenate([plain, u @ (s[..., None] * vt)]), rng.normal(size=(2 * count, 6))


def test_solve_matches_lapack():
    a, b = _matrices(0)
    x = np.asarray(solve(a, b))
    want = np.linalg.solve(a, b[..., None])[..., 0]
    cond = np.linalg.cond(a)
    scale = np.linalg.norm(want, axis=1)
    assert np.all(np.linalg.norm(x - want, axis=1) <= 1e-14 * cond * scale)
    # a residual at the rounding level of the data (backward stable: partial pivoting)
    residual = np.linalg.norm(np.einsum("bij,bj->bi", a, x) - b, axis=1)
    assert np.all(residual <= 1e-13 * np.linalg.norm(a, axis=(1, 2)) * scale)


def test_solve_needs_pivoting_and_a_singular_matrix_is_not_finite():
    a = np.array([[0.0, 1.0], [1.0, 1.0]])  # a zero first pivot: elimination without row swaps divides by 0
    np.testing.assert_allclose(np.asarray(small_linalg.solve(jnp.asarray(a), jnp.asarray([2.0, 3.0]))), [1.0, 2.0],
                               rtol=0, atol=1e-15)
    singular = jnp.asarray([[1.0, 2.0], [2.0, 4.0]])
    assert not np.all(np.isfinite(np.asarray(small_linalg.solve(singular, jnp.asarray([1.0, 1.0])))))


def test_smallest_singular_value_matches_lapack():
    a, _ = _matrices(1)
    got = np.asarray(smallest(a))
    full = np.linalg.svd(a, compute_uv=False)
    np.testing.assert_array_less(np.abs(got - full[:, -1]), 1e-14 * full[:, 0])
    rank_deficient = np.outer(np.arange(1.0, 7.0), np.ones(6))
    assert float(small_linalg.smallest_singular_value(jnp.asarray(rank_deficient))) < 1e-14


def test_no_numerical_ik_program_calls_lapack():
    """The continuation, the start-pose solve and a sampling to third order (the table build's) lower to
    plain XLA: no jaxlib LAPACK custom call."""
    robot = builtin_robot()
    route = thesis_route(1)
    path = NumericalIKPath(robot, route, jnp.zeros(6))
    s = jnp.linspace(0.0, 1.0, CONTINUATION_CHUNK) * route.length
    texts = [
        continue_path.lower(path, path.q_start, s).as_text(),
        levenberg_marquardt.lower(robot, route.start, route.rotation, jnp.zeros(6), 1e-10, max_iter=5).as_text(),
        jax.jit(lambda p, x: p.sample(x, 3)).lower(path, s).as_text(),
    ]
    lapack = jax.jit(lambda a, b: jnp.linalg.solve(a, b)).lower(jnp.eye(6), jnp.ones(6)).as_text()
    assert "lapack" in lapack  # what the check looks for is there when LAPACK is called
    for text in texts:
        assert "lapack" not in text
