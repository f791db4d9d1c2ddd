"""Time profiles along the path (thesis section 2.3.2): octic (eq. 2.89/2.90), quintic (2.67), cubic (2.50),
trapezoidal with a given cruise speed (2.42–2.49).

Every profile is written in normalised form: u = t / t_f in [0, 1] and sigma(u) = p(t) / q_f in [0, 1], where
q_f = L is the route length. Returned are sigma, dsigma/du and d^2 sigma/du^2; physical rates follow as
s = L sigma, s_dot = L sigma' / t_f, s_ddot = L sigma'' / t_f^2.

Octic profile (eq. 2.89 with v_max = index_m q_f / t_f, eq. 2.90):
  sigma(u) = 70u^3 - 315u^4 + 546u^5 - 420u^6 + 120u^7 + m(-32u^3 + 160u^4 - 288u^5 + 224u^6 - 64u^7).
The thesis's eq. 2.85 prints a5 = 546 q_f / t_f^4 - 288 v_max / t_f^4; the q_f term is over t_f^5 (as in
eq. 2.89). a8 = 0: the profile is of degree 7. It meets the nine conditions of Table 2.5: sigma = 0, 1/2, 1
and sigma'' = 0 at u = 0, 1/2, 1, sigma' = 0 at both ends and sigma'(1/2) = m.
Valid shape range: m in [35/24, 35/16]. Below 35/24 the mid-point u = 1/2 turns from the speed's maximum
into a local minimum (the speed profile is no longer unimodal); above 35/16 the speed becomes negative near
the ends (the path would run backwards).

Trapezoid (eq. 2.42–2.49): cruise_ratio c = q_c_dot t_f / q_f in (1, 2] (eq. 2.47); blend time
u_c = (c - 1) / c (eq. 2.48), acceleration c / u_c (eq. 2.49). The thesis's eq. 2.46 prints
q_f + 1/2 q_c_ddot (t_f - t)^2; the deceleration segment is q_f - 1/2 q_c_ddot (t_f - t)^2.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

INDEX_M_MIN = 35.0 / 24.0
INDEX_M_MAX = 35.0 / 16.0
PROFILES = ("octic", "quintic", "cubic", "trapezoid")


class ProfileSample(NamedTuple):
    """Normalised profile at u: sigma [..], dsigma/du [..], d2sigma/du2 [..] (dimensionless)."""

    sigma: jnp.ndarray
    dsigma: jnp.ndarray
    ddsigma: jnp.ndarray


def _poly(coeffs, u):
    """sigma, sigma', sigma'' of sum_k c_k u^k (coeffs lowest degree first)."""
    val = jnp.zeros_like(u)
    d1 = jnp.zeros_like(u)
    d2 = jnp.zeros_like(u)
    for k, c in enumerate(coeffs):
        val = val + c * u**k
        if k >= 1:
            d1 = d1 + k * c * u ** (k - 1)
        if k >= 2:
            d2 = d2 + k * (k - 1) * c * u ** (k - 2)
    return ProfileSample(val, d1, d2)


def octic(u, index_m):
    """Octic profile of eq. 2.89/2.90 (degree 7, a8 = 0) in normalised form. u [..], index_m scalar."""
    m = index_m
    coeffs = (0.0, 0.0, 0.0, 70.0 - 32.0 * m, -315.0 + 160.0 * m, 546.0 - 288.0 * m,
              -420.0 + 224.0 * m, 120.0 - 64.0 * m)
    return _poly(coeffs, u)


def quintic(u):
    """Quintic profile of eq. 2.67: 10u^3 - 15u^4 + 6u^5."""
    return _poly((0.0, 0.0, 0.0, 10.0, -15.0, 6.0), u)


def cubic(u):
    """Cubic profile of eq. 2.50 with zero end speeds: 3u^2 - 2u^3."""
    return _poly((0.0, 0.0, 3.0, -2.0), u)


def trapezoid(u, cruise_ratio):
    """Trapezoidal speed profile with cruise speed ratio c in (1, 2] (eq. 2.42–2.49, 2.46 sign corrected)."""
    c = cruise_ratio
    uc = (c - 1.0) / c
    acc = c / uc
    rise = ProfileSample(0.5 * acc * u**2, acc * u, jnp.full_like(u, acc))
    cruise = ProfileSample(acc * uc * (u - 0.5 * uc), jnp.full_like(u, c), jnp.zeros_like(u))
    w = 1.0 - u
    fall = ProfileSample(1.0 - 0.5 * acc * w**2, acc * w, jnp.full_like(u, -acc))
    first = u <= uc
    last = u > 1.0 - uc
    pick = lambda a, b, cc: jnp.where(first, a, jnp.where(last, cc, b))
    return ProfileSample(*(pick(r, m, f) for r, m, f in zip(rise, cruise, fall)))


def profile(name: str, u, shape):
    """Dispatch on the (static) profile name. ``shape`` is index_m (octic) or cruise_ratio (trapezoid);
    the quintic and cubic profiles ignore it."""
    if name == "octic":
        return octic(u, shape)
    if name == "quintic":
        return quintic(u)
    if name == "cubic":
        return cubic(u)
    if name == "trapezoid":
        return trapezoid(u, shape)
    raise ValueError(f"trajectory.profile: unknown profile {name!r} (expected one of {', '.join(PROFILES)})")
