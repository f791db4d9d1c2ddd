"""Profiles against their defining boundary conditions (thesis Table 2.5, eq. 2.67, 2.50, 2.42-2.49)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN, cubic, octic, quintic, trapezoid

_EXACT = 1e-12  # polynomial evaluation in float64


@pytest.mark.parametrize("m", [INDEX_M_MIN, 1.6, 1.8, 2.0, INDEX_M_MAX])
def test_octic_table_2_5(m):
    u = jnp.array([0.0, 0.5, 1.0])
    p = octic(u, m)
    np.testing.assert_allclose(p.sigma, [0.0, 0.5, 1.0], atol=_EXACT)
    np.testing.assert_allclose(p.dsigma, [0.0, m, 0.0], atol=_EXACT)  # v_max = index_m q_f / t_f, eq. 2.90
    np.testing.assert_allclose(p.ddsigma, [0.0, 0.0, 0.0], atol=1e-10)


def test_octic_derivatives_are_derivatives():
    u = jnp.linspace(0.05, 0.95, 7)
    m = 1.7
    d1 = jax.vmap(jax.grad(lambda x: octic(x, m).sigma))(u)
    d2 = jax.vmap(jax.grad(lambda x: octic(x, m).dsigma))(u)
    np.testing.assert_allclose(octic(u, m).dsigma, d1, rtol=1e-12)
    np.testing.assert_allclose(octic(u, m).ddsigma, d2, rtol=1e-12, atol=1e-11)


def test_octic_matches_eq_2_89_with_physical_units():
    """eq. 2.89 written out in t, q_f, t_f, v_max (with the corrected a5 coefficient q_f / t_f^5)."""
    qf, tf, m = 0.6, 1.3, 1.9
    vmax = m * qf / tf
    t = np.linspace(0, tf, 11)
    q = qf * (70 * t**3 / tf**3 - 315 * t**4 / tf**4 + 546 * t**5 / tf**5 - 420 * t**6 / tf**6 + 120 * t**7 / tf**7) \
        + vmax * (-32 * t**3 / tf**2 + 160 * t**4 / tf**3 - 288 * t**5 / tf**4 + 224 * t**6 / tf**5 - 64 * t**7 / tf**6)
    np.testing.assert_allclose(qf * octic(jnp.asarray(t / tf), m).sigma, q, atol=1e-12)


def _speed_maxima(m):
    u = np.linspace(0, 1, 20001)
    d = np.asarray(octic(jnp.asarray(u), m).dsigma)
    return np.sum((d[1:-1] > d[:-2]) & (d[1:-1] > d[2:])), d.min()


def test_octic_range_ends():
    """Inside [35/24, 35/16] the speed is unimodal and non-negative; just outside, one property fails."""
    for m in (INDEX_M_MIN + 1e-3, 1.8, INDEX_M_MAX - 1e-3):
        maxima, vmin = _speed_maxima(m)
        assert maxima == 1 and vmin >= -1e-12
    maxima, _ = _speed_maxima(INDEX_M_MIN - 1e-2)
    assert maxima == 2  # speed dips at mid-time: no longer unimodal
    _, vmin = _speed_maxima(INDEX_M_MAX + 1e-2)
    assert vmin < -1e-6  # runs backwards near the ends


def test_quintic_and_cubic_boundaries():
    u = jnp.array([0.0, 1.0])
    for prof in (quintic(u), cubic(u)):
        np.testing.assert_allclose(prof.sigma, [0, 1], atol=_EXACT)
        np.testing.assert_allclose(prof.dsigma, [0, 0], atol=_EXACT)
    np.testing.assert_allclose(quintic(u).ddsigma, [0, 0], atol=_EXACT)
    np.testing.assert_allclose(quintic(jnp.array(0.5)).dsigma, 15 / 8, rtol=1e-12)
    np.testing.assert_allclose(cubic(jnp.array(0.5)).dsigma, 1.5, rtol=1e-12)


@pytest.mark.parametrize("c", [1.2, 1.5, 2.0])
def test_trapezoid(c):
    u = jnp.linspace(0, 1, 100001)
    p = trapezoid(u, c)
    assert abs(float(p.sigma[0])) < _EXACT and abs(float(p.sigma[-1]) - 1) < 1e-12
    assert float(jnp.max(p.dsigma)) == pytest.approx(c, rel=1e-12)  # cruise speed q_c t_f / q_f
    # the position is continuous and its derivative integrates to it (trapezoid rule)
    integral = np.cumsum(np.asarray(p.dsigma)[1:] + np.asarray(p.dsigma)[:-1]) * 0.5 * float(u[1])
    np.testing.assert_allclose(integral, np.asarray(p.sigma)[1:], atol=1e-8)
    assert float(jnp.min(p.dsigma)) >= 0.0
