"""3-vectors and 3 x 3 matrices as tuples of scalars (structure of arrays under ``vmap``).

A vector is a tuple (x, y, z) and a matrix a tuple of three row tuples; every entry is a scalar: a traced
value, a leaf of the robot, a Python or numpy float. Written on one sample, a function of such tuples
batches under ``jax.vmap`` into elementwise operations on one array per component, which XLA runs as plain
vector loops over the batch. The same function on [3] and [3, 3] arrays batches into arrays whose innermost
axis has 3 entries, read and written by strided slices, concatenations and small dots. RNEA
(``trajax.dynamics``) and the closed-form IK's frame-{3} axes use this form: the direct evaluator runs
1.2-1.4x faster for it on a 2-core CPU (README, Throughput).
"""

from __future__ import annotations


def vec(x) -> tuple:
    """The components of an array x [3]."""
    return (x[0], x[1], x[2])


def mat(m) -> tuple:
    """The rows of an array m [3, 3] as component tuples."""
    return tuple(vec(m[i]) for i in range(3))


def add(*vs) -> tuple:
    """The sum of vectors, left to right."""
    out = vs[0]
    for v in vs[1:]:
        out = (out[0] + v[0], out[1] + v[1], out[2] + v[2])
    return out


def scale(s, v) -> tuple:
    """s v for a scalar s."""
    return (s * v[0], s * v[1], s * v[2])


def dot(a, b):
    """a . b."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b) -> tuple:
    """a x b."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def matvec(m, v) -> tuple:
    """m v."""
    return (dot(m[0], v), dot(m[1], v), dot(m[2], v))


def matTvec(m, v) -> tuple:
    """m^T v."""
    return tuple(m[0][j] * v[0] + m[1][j] * v[1] + m[2][j] * v[2] for j in range(3))


def matmul(a, b) -> tuple:
    """a b."""
    return tuple(tuple(a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j] for j in range(3))
                 for i in range(3))
