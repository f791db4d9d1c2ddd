"""Linear algebra of the numerical IK's small fixed-size matrices (6 x 6 pose Jacobians) in plain XLA
operations: no LAPACK custom call.

Why: jaxlib 0.10's CPU LAPACK kernels split a batched call into tasks on XLA's intra-op thread pool, the
pool the program itself runs on, and block until the tasks finish. Two batched calls running at once (two
host devices each evaluating their half of a population, or two independent calls in one program) can hold
every thread of a 2-core machine's pool while their tasks wait in its queue: the process hangs for good.
These routines are unrolled over the static size n, vectorise under ``vmap`` like any elementwise
operation and never enter that pool on their own.

``solve``: Gaussian elimination with partial pivoting (LAPACK getrf/getrs's algorithm, so the same
conditioning); ``smallest_singular_value``: one-sided (Hestenes) Jacobi, which computes small singular
values to high relative accuracy.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

#: Sweeps of the one-sided Jacobi method: each pass rotates every column pair once; convergence is quadratic,
#: and 6 x 6 Jacobians reach the rounding level within 6 (tests/test_small_linalg.py checks against LAPACK).
JACOBI_SWEEPS = 8


def solve(a, b):
    """x [n] with a x = b, for a [n, n] and b [n] (n static): Gaussian elimination with partial pivoting,
    then back substitution. A singular a gives non-finite x (as LAPACK's getrs does), never an exception."""
    n = a.shape[-1]
    m = jnp.concatenate([a, b[:, None]], axis=1)  # [n, n + 1]
    rows = jnp.arange(n)
    for k in range(n - 1):
        p = k + jnp.argmax(jnp.abs(m[k:, k]))  # the pivot row
        swap = jnp.where(rows == k, p, jnp.where(rows == p, k, rows))
        m = m[swap]
        factors = m[k + 1:, k] / m[k, k]
        m = m.at[k + 1:].add(-factors[:, None] * m[k][None, :])
    x = [None] * n
    for i in reversed(range(n)):
        acc = m[i, n]
        for j in range(i + 1, n):
            acc = acc - m[i, j] * x[j]
        x[i] = acc / m[i, i]
    return jnp.stack(x)


def singular_values(a, sweeps: int = JACOBI_SWEEPS):
    """The singular values of a [m, n] (m >= n), in no particular order, by one-sided Jacobi: plane rotations
    of column pairs until the columns are orthogonal; the singular values are then the column norms."""
    n = a.shape[1]
    pairs = [(i, j) for i in range(n - 1) for j in range(i + 1, n)]

    def sweep(_, u):
        for i, j in pairs:
            ui, uj = u[:, i], u[:, j]
            alpha, beta, gamma = ui @ ui, uj @ uj, ui @ uj
            done = jnp.abs(gamma) <= 1e-18 * jnp.sqrt(alpha * beta)  # orthogonal to rounding: no rotation
            zeta = (beta - alpha) / jnp.where(done, 1.0, 2.0 * gamma)
            t = jnp.sign(zeta) / (jnp.abs(zeta) + jnp.sqrt(1.0 + zeta * zeta))
            t = jnp.where(zeta == 0.0, 1.0, t)
            c = 1.0 / jnp.sqrt(1.0 + t * t)
            s = c * t
            c, s = jnp.where(done, 1.0, c), jnp.where(done, 0.0, s)
            u = u.at[:, i].set(c * ui - s * uj).at[:, j].set(s * ui + c * uj)
        return u

    u = jax.lax.fori_loop(0, sweeps, sweep, a)
    return jnp.sqrt(jnp.sum(u * u, axis=0))


def smallest_singular_value(a, sweeps: int = JACOBI_SWEEPS):
    """min singular value of a [m, n] (m >= n)."""
    return jnp.min(singular_values(a, sweeps))
