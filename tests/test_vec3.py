"""trajax.vec3 (3-vectors and 3 x 3 matrices as tuples of scalars) against numpy's array operations, on numpy
floats (no compiled program)."""
import numpy as np

from trajax import vec3


def test_component_operations_are_numpys():
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b, c = rng.normal(size=(3, 3))
        m, n = rng.normal(size=(2, 3, 3))
        va, vb, vc, mm, mn = vec3.vec(a), vec3.vec(b), vec3.vec(c), vec3.mat(m), vec3.mat(n)
        tol = dict(rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(vec3.cross(va, vb), np.cross(a, b), **tol)
        np.testing.assert_allclose(vec3.dot(va, vb), a @ b, **tol)
        np.testing.assert_allclose(vec3.add(va, vb, vc), a + b + c, **tol)
        np.testing.assert_allclose(vec3.scale(a[0], vb), a[0] * b, **tol)
        np.testing.assert_allclose(vec3.matvec(mm, va), m @ a, **tol)
        np.testing.assert_allclose(vec3.matTvec(mm, va), m.T @ a, **tol)
        np.testing.assert_allclose(vec3.matmul(mm, mn), m @ n, **tol)
