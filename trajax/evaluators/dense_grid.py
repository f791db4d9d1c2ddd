"""Energy and feasibility of a dense sorted grid of index_m at one travel time (an exhaustive search's chunk,
thesis section 6.1.1) from one polynomial per block of neighbours instead of one evaluation per trajectory.

The path-dynamics tables (``trajax.evaluators.path_tables``) give, on each table interval, f = [q', a, b, g]
as a cubic in the local coordinate t. At sample u_i the octic profile is linear in index_m:
s = L (sigma0 + m sigma1), s_dot = (L / tf) (sigma0' + m sigma1'), s_ddot = (L / tf^2) (sigma0'' + m
sigma1''), and t is affine in m. So for the trajectories of a block of neighbours m = m0 + mu (mu in [0,
mu_max]) that lie on one table interval at that sample, every per-sample quantity is a polynomial in mu:
  q'_k, a_k, b_k, g_k cubic (the interval's cubic re-expanded about m0), qd_k = q'_k s_dot of degree 4,
  tau_k = a_k s_ddot + b_k s_dot^2 + g_k of degree 5, tau_k qd_k of degree 9.
Where neither tau_k nor qd_k changes sign on [0, mu_max] (checked by a bound on the polynomial's variation),
the energy integrand sum_k |tau_k| |qd_k| (eq. 5.2) is the single degree-9 polynomial
sum_k sign(tau_k) sign(qd_k) tau_k qd_k, and the trapezoid sum of those polynomials over the samples is
accumulated per block (10 numbers), to be evaluated at each trajectory's mu once at the end: the work per
sample is per block, not per trajectory. The same bounds bracket each |tau_k| / tau_max_k and |qd_k| /
qd_max_k over the block.

The other cases are evaluated per trajectory, at that sample only:
* a block on one table interval where a sign is not certain: the joints' polynomials one by one,
  sum_k |tau_k(mu)| |qd_k(mu)| (``MIXED_SLOTS`` blocks per round);
* a block that straddles two table intervals (a row boundary falls inside it; on route 1's default grid about
  17 of the 256 blocks of a 65,536-trajectory chunk at a sample): both intervals' polynomials, each
  trajectory taking those of the interval the gather kernel reads for it (``SPLIT_SLOTS`` blocks per round);
* a block that spans more than two intervals, is not sorted or has more than one tf: the gather kernel's own
  arithmetic, its integrand and its exact ratios (``EXACT_SLOTS`` blocks per round).
Rounds repeat until every such block of the sample is done, so a block's values depend on its own
trajectories only (one and several devices agree bit for bit when each device's share is a whole number of
blocks, as with ``DENSE_CHUNK_PER_DEVICE``).

Feasibility: a trajectory's max ratio lies between the largest lower bound and the largest upper bound of the
block's polynomial samples, joined with the exact ratios of its per-trajectory samples. Where those decide
(with a relative margin ``MARGIN`` for round-off) the answer is the gather kernel's; the trajectories they
leave undecided (a ratio within the bounds' width, or MARGIN, of 1) are evaluated again by the gather kernel
(the peaks alone, ``CHECK_SLOTS`` per round). So ``feasible`` and ``ok`` are those of ``path_summary`` exactly; the energy
differs from its bits by round-off (the same sums in another order: ~1e-15 relative, against the tables'
~1e-13 to the direct evaluator).

A robot with drives, or a profile other than the octic, takes ``path_summary``'s window kernel instead (the
same fields). Units: J, s; index_m dimensionless.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from trajax.evaluators.common import DEFAULT_SAMPLES
from trajax.evaluators.path_tables import PathTables, _profile_at, _sample_powers, _scan_inputs, interpolate
from trajax.evaluators.path_tables import _time_bounds, in_blocks, path_summary, row_torques, tf_min, torques_of
from trajax.robot import Robot
from trajax.xla_options import FUSION
from trajax.xla_options import jit as xla_jit

# Trajectories per block: route 1's default grid (step 1e-6), one host device, 65,536 trajectories: blocks of
# 64 / 256 evaluate the polynomial part in 550 / 96 ms; the straddling blocks per sample are about as many
# either way (one per row boundary inside the chunk's range), so larger blocks cost more per straddle.
DENSE_BLOCK = 256
SPLIT_SLOTS = 32  # straddling blocks per round
MIXED_SLOTS = 16  # blocks per round with a sign not certain
EXACT_SLOTS = 8  # blocks per round of the gather kernel's arithmetic
CHECK_SLOTS = 256  # undecided trajectories per round of the feasibility check
# Trajectories per device and compiled call (``trajax.exact.exhaustive_search``'s chunk for this kernel): its
# per-trajectory state is two numbers, so a chunk can be long; a multiple of DENSE_BLOCK.
DENSE_CHUNK_PER_DEVICE = 65536
MARGIN = 1e-9  # relative: a bound within MARGIN of a limit decides nothing


def grid_chunk(robot: Robot, profile: str = "octic") -> int | None:
    """Trajectories per compiled call for ``grid_energy``, ``grid_ratio`` and ``grid_tf_min`` over all local
    devices: DENSE_CHUNK_PER_DEVICE on each where their polynomial path applies (no drives, the octic
    profile), else None (the caller's default)."""
    if robot.has_drives or profile != "octic":
        return None
    return DENSE_CHUNK_PER_DEVICE * jax.local_device_count()


class GridEnergy(NamedTuple):
    """Per trajectory [B]: the energy of eq. 5.2 (J) and the Summary's feasible and ok (``make_summary``)."""

    energy: jnp.ndarray
    feasible: jnp.ndarray
    ok: jnp.ndarray


def _pmul(p, q):
    """Product of polynomials given as coefficient lists (lowest first) of arrays."""
    out = [None] * (len(p) + len(q) - 1)
    for i, a in enumerate(p):
        for k, b in enumerate(q):
            out[i + k] = a * b if out[i + k] is None else out[i + k] + a * b
    return out


def _padd(*ps):
    """Sum of polynomials as coefficient lists."""
    out = []
    for i in range(max(len(p) for p in ps)):
        terms = [p[i] for p in ps if i < len(p)]
        out.append(sum(terms[1:], terms[0]))
    return out


def _horner(p, mu):
    """p(mu) for coefficient arrays p [...] (lowest first) broadcast against mu."""
    acc = p[-1]
    for c in reversed(p[:-1]):
        acc = acc * mu + c
    return acc


def _variation(p, mu_max):
    """sum_{q >= 1} |p_q| mu_max^q: a bound on |p(mu) - p(0)| for mu in [0, mu_max]."""
    acc = jnp.abs(p[-1])
    for c in reversed(p[1:-1]):
        acc = acc * mu_max + jnp.abs(c)
    return acc * mu_max


def _every(flags):
    """Element-wise AND of a list of boolean arrays."""
    out = flags[0]
    for f in flags[1:]:
        out = out & f
    return out


class _BlockPoly(NamedTuple):
    """One sample of blocks on one table interval each, in powers of mu: the integrand and the ratio bounds."""

    power: list  # 10 arrays [nb]: sum_k sign(tau_k) sign(qd_k) tau_k qd_k (the integrand where ``clean``)
    tau: list  # 6 arrays [nb, n]: tau per joint
    qd: list  # 5 arrays [nb, n]: qd per joint
    high: jnp.ndarray  # [nb] upper bound of every |tau_k| / tau_max_k and |qd_k| / qd_max_k on [0, mu_max]
    low: jnp.ndarray  # [nb] lower bound of the largest of them
    clean: jnp.ndarray  # [nb] no tau_k and no qd_k changes sign on [0, mu_max] (or one of them is 0)

    def take(self, c) -> "_BlockPoly":
        """The blocks c [slots] of it."""
        return jax.tree_util.tree_map(lambda a: a[c], self)

    def integrand(self, mu, clean):
        """The integrand sum_k |tau_k| |qd_k| of eq. 5.2 at mu [nb, b]: the signed polynomial where ``clean``
        [nb] (a bool array or a Python bool), else the joints' polynomials one by one."""
        signed = None if clean is False else _horner([c[:, None] for c in self.power], mu)
        if clean is True:
            return signed
        col = lambda p, k: [c[:, k, None] for c in p]
        parts = [jnp.abs(_horner(col(self.tau, k), mu)) * jnp.abs(_horner(col(self.qd, k), mu))
                 for k in range(self.tau[0].shape[-1])]
        by_joint = sum(parts[1:], parts[0])
        return by_joint if clean is False else jnp.where(clean[:, None], signed, by_joint)


def _row_cubics(robot: Robot, row, t0, kappa):
    """q', a, b, g of table rows ``row`` [nb, 16 n] read at local coordinate t = t0 + kappa mu (t0 [nb], kappa
    ()): each interval's cubic in t re-expanded about t0, in powers of mu, 4 coefficient arrays [nb, n] (the
    joints last) per function."""
    coef = row.reshape(row.shape[0], 4, 4, robot.n_joints)  # [nb, power of t, function (q', a, b, g), joint]
    t0, kappa = jnp.asarray(t0)[..., None], jnp.asarray(kappa)[..., None]

    def expand(f):
        c0, c1, c2, c3 = (coef[:, q, f] for q in range(4))
        return [((c3 * t0 + c2) * t0 + c1) * t0 + c0, kappa * (c1 + t0 * (2.0 * c2 + 3.0 * c3 * t0)),
                (kappa * kappa) * (c2 + 3.0 * c3 * t0), (kappa * kappa * kappa) * c3]

    return tuple(expand(f) for f in range(4))


def _block_poly(robot: Robot, row, t0, kappa, sd, sdd, mu_max) -> _BlockPoly:
    """The polynomials in mu of blocks whose trajectories all read table row ``row`` [nb, 16 n] at local
    coordinate t = t0 + kappa mu; t0, kappa, mu_max [nb]; sd, sdd: s_dot and s_ddot as [c0, c1] in powers of
    mu. The joints are the last axis of every array."""
    qp, a, b, g = _row_cubics(robot, row, t0, kappa)
    mu_max = jnp.asarray(mu_max)[..., None]
    sd, sdd = [c[..., None] for c in sd], [c[..., None] for c in sdd]
    tau = torques_of(a, b, g, sdd, _pmul(sd, sd), mul=_pmul, add=_padd)
    qd = _pmul(qp, sd)
    var_t, var_q = _variation(tau, mu_max), _variation(qd, mu_max)
    zero = lambda p: _every([c == 0 for c in p])
    kept = zero(tau) | zero(qd) | ((jnp.abs(tau[0]) > var_t * (1.0 + MARGIN))
                                   & (jnp.abs(qd[0]) > var_q * (1.0 + MARGIN)))
    sign = jnp.sign(tau[0]) * jnp.sign(qd[0])
    power = [jnp.sum(sign * c, axis=-1) for c in _pmul(tau, qd)]
    high = jnp.maximum((jnp.abs(tau[0]) + var_t) / robot.tau_max, (jnp.abs(qd[0]) + var_q) / robot.qd_max)
    low = jnp.maximum((jnp.abs(tau[0]) - var_t) / robot.tau_max, (jnp.abs(qd[0]) - var_q) / robot.qd_max)
    return _BlockPoly(power, tau, qd, jnp.max(high, axis=-1), jnp.max(low, axis=-1), jnp.all(kept, axis=-1))


class _Blocks(NamedTuple):
    """A population cut into blocks of DENSE_BLOCK consecutive trajectories (``path_tables.in_blocks``)."""

    m: jnp.ndarray  # [nb, b] index_m
    tf: jnp.ndarray  # [nb, b] s
    mu: jnp.ndarray  # [nb, b] index_m - the block's first (exact, Sterbenz, within a factor 2 as in [35/24, 35/16])
    mu_max: jnp.ndarray  # [nb]
    ordered: jnp.ndarray  # [nb] index_m non-decreasing and one tf: what the block polynomials need
    shape: tuple  # the population's

    @property
    def first(self):
        return self.m[:, 0]

    @property
    def last(self):
        return self.m[:, -1]

    def trim(self, a):
        """[nb, b] (or flat, [nb * b]) -> the population's shape, the padding dropped."""
        return a.reshape(-1)[:math.prod(self.shape)].reshape(self.shape)


def _blocks(shape, tf) -> _Blocks:
    m_b, tf_b = in_blocks(DENSE_BLOCK, shape.reshape(-1), tf.reshape(-1))
    mu = m_b - m_b[:, :1]
    ordered = jnp.all(m_b[:, 1:] >= m_b[:, :-1], axis=1) & jnp.all(tf_b == tf_b[:, :1], axis=1)
    return _Blocks(m_b, tf_b, mu, jnp.max(mu, axis=1), ordered, shape.shape)


class _Place(NamedTuple):
    """One sample's blocks against the table's intervals, as ``interpolate`` places a trajectory."""

    x0: jnp.ndarray  # [nb] interpolate's x (intervals) of each block's first trajectory
    j_lo: jnp.ndarray  # [nb] the lowest interval of the block's trajectories (float)
    span: jnp.ndarray  # [nb] how many interval boundaries the block crosses
    kappa: jnp.ndarray  # () dx / d index_m


def _position(tables: PathTables, m, s0, s1):
    """interpolate's x for sigma = s0 + m s1 (the gather kernel's arithmetic)."""
    n_int = tables.coeffs.shape[0]
    return (tables.length * (s0 + m * s1)) * (n_int / tables.length)


def _interval(tables: PathTables, x):
    return jnp.clip(jnp.floor(x), 0, tables.coeffs.shape[0] - 1)


def _place(tables: PathTables, blocks: _Blocks, s0, s1) -> _Place:
    x0 = _position(tables, blocks.first, s0, s1)
    j0, jl = _interval(tables, x0), _interval(tables, _position(tables, blocks.last, s0, s1))
    kappa = (tables.length * s1) * (tables.coeffs.shape[0] / tables.length)
    return _Place(x0, jnp.minimum(j0, jl), jnp.abs(jl - j0), kappa)


def _gather_tau_qd(tables: PathTables, robot: Robot, term_i, m, tf):
    """tau and qd [..., n] by the gather kernel's arithmetic (``path_summary``, octic profile) at one sample,
    term_i its profile terms, for trajectories index_m m and tf [...] (s); materialised by an optimisation
    barrier as there."""
    n = robot.n_joints
    sig, dsig, ddsig = _profile_at("octic", term_i, None, m)
    f = interpolate(tables, tables.length * sig)
    sd_scale = tables.length / tf
    tau, qd = row_torques(robot, f, (sd_scale * dsig)[..., None], ((sd_scale / tf) * ddsig)[..., None])
    both = jax.lax.optimization_barrier(jnp.concatenate([tau, qd], axis=-1))
    return both[..., :n], both[..., n:]


def _rounds(mask, slots: int, body, state):
    """body(idx, valid, state) -> state over the set entries of ``mask`` [nb], ``slots`` at a time (idx [slots]
    int32, entries past the set ones = nb, valid [slots]); no round where none is set."""
    nb = mask.shape[0]
    total = jnp.sum(mask.astype(jnp.int32))
    rank = jnp.cumsum(mask.astype(jnp.int32)) - 1

    def one(carry):
        r, st = carry
        pick = mask & (rank >= r * slots) & (rank < (r + 1) * slots)
        idx = jnp.nonzero(pick, size=slots, fill_value=nb)[0].astype(jnp.int32)
        return r + 1, body(idx, idx < nb, st)

    _, state = jax.lax.while_loop(lambda c: c[0] * slots < total, one, (jnp.asarray(0, jnp.int32), state))
    return state


@xla_jit(static_argnames=("samples", "profile"), compiler_options=FUSION)
def grid_energy(tables: PathTables, robot: Robot, shape, tf, *, samples: int = DEFAULT_SAMPLES,
                profile: str = "octic") -> GridEnergy:
    """Energy (eq. 5.2, J), feasible and ok of a population shape [B] (index_m: the block polynomials are the
    octic's), tf [B] (s), fastest when the shapes are sorted and dense at one tf (an exhaustive search's
    grid); any population gives the right values. Blocks of ``DENSE_BLOCK`` consecutive trajectories (the
    batch padded by repeating its last one); see the module's docstring. feasible and ok equal
    ``path_summary``'s; the energy equals it to round-off."""
    shape = jnp.asarray(shape, tables.coeffs.dtype)
    tf = jnp.broadcast_to(jnp.asarray(tf, shape.dtype), shape.shape)
    if robot.has_drives or profile != "octic":
        s = path_summary(tables, robot, shape, tf, samples=samples, profile=profile, kernel="window",
                         totals=("energy",))
        return GridEnergy(s.energy, s.feasible, s.ok)
    blocks = _blocks(shape, tf)
    m_b, tf_b, mu, mu_max, ordered = blocks.m, blocks.tf, blocks.mu, blocks.mu_max, blocks.ordered
    nb, block = m_b.shape
    m0 = blocks.first
    coeffs, length = tables.coeffs, tables.length
    dtype = m_b.dtype
    u, weight, terms = _scan_inputs(samples, profile, dtype)
    sd_scale0 = length / tf_b[:, 0]
    sdd_scale0 = sd_scale0 / tf_b[:, 0]

    def body(carry, xs):
        poly, high, low, e_dir, r_dir = carry
        _, w_i, term_i = xs
        s0, s1, d0, d1, dd0, dd1 = term_i
        x0, j_lo, span, kappa = _place(tables, blocks, s0, s1)
        sd = [sd_scale0 * (d0 + m0 * d1), sd_scale0 * d1]
        sdd = [sdd_scale0 * (dd0 + m0 * dd1), sdd_scale0 * dd1]
        j_int = j_lo.astype(jnp.int32)
        lower = _block_poly(robot, coeffs.at[j_int].get(mode="promise_in_bounds"), x0 - j_lo, kappa, sd, sdd,
                            mu_max)
        one = ordered & (span == 0)
        regular = one & lower.clean
        keep = lambda c: jnp.where(regular, c, 0.0)
        poly = poly + w_i * jnp.stack([keep(c) for c in lower.power])
        high = jnp.where(one, jnp.maximum(high, lower.high), high)
        low = jnp.where(one, jnp.maximum(low, lower.low), low)

        def mixed(idx, valid, e_dir):  # one interval, a sign not certain: the joints one by one
            c = jnp.minimum(idx, nb - 1)
            value = lower.take(c).integrand(mu[c], False)
            return e_dir.at[idx].add(jnp.where(valid[:, None], w_i * value, 0.0), mode="drop")

        e_dir = _rounds(one & ~lower.clean, MIXED_SLOTS, mixed, e_dir)

        def straddle(idx, valid, st):  # two intervals: each trajectory takes its own one's polynomials
            e_dir, high, low = st
            c = jnp.minimum(idx, nb - 1)
            pick = lambda a: a[c]
            below = lower.take(c)
            above = _block_poly(robot, coeffs.at[j_int[c] + 1].get(mode="promise_in_bounds"),
                                x0[c] - (j_lo[c] + 1.0), kappa, [pick(v) for v in sd], [pick(v) for v in sdd],
                                mu_max[c])
            mu_s = mu[c]
            upper = _interval(tables, _position(tables, m_b[c], s0, s1)) > j_lo[c][:, None]  # the gather's interval
            clean = below.clean & above.clean
            value = jax.lax.cond(
                jnp.all(clean | ~valid),
                lambda: jnp.where(upper, above.integrand(mu_s, True), below.integrand(mu_s, True)),
                lambda: jnp.where(upper, above.integrand(mu_s, clean), below.integrand(mu_s, clean)))
            e_dir = e_dir.at[idx].add(jnp.where(valid[:, None], w_i * value, 0.0), mode="drop")
            high = high.at[idx].max(jnp.where(valid, jnp.maximum(above.high, below.high), 0.0), mode="drop")
            low = low.at[idx].max(jnp.where(valid, jnp.minimum(above.low, below.low), 0.0), mode="drop")
            return e_dir, high, low

        e_dir, high, low = _rounds(ordered & (span == 1), SPLIT_SLOTS, straddle, (e_dir, high, low))

        def exact(idx, valid, st):  # the gather kernel's arithmetic per trajectory
            e_dir, r_dir = st
            c = jnp.minimum(idx, nb - 1)
            tau, qd = _gather_tau_qd(tables, robot, term_i, m_b[c], tf_b[c])
            integrand = _sample_powers(robot, tau, qd, joint_axis=-1)["energy"]
            ratio = jnp.max(jnp.concatenate([jnp.abs(tau) / robot.tau_max, jnp.abs(qd) / robot.qd_max], -1), -1)
            e_dir = e_dir.at[idx].add(jnp.where(valid[:, None], w_i * integrand, 0.0), mode="drop")
            r_dir = r_dir.at[idx].max(jnp.where(valid[:, None], ratio, 0.0), mode="drop")
            return e_dir, r_dir

        e_dir, r_dir = _rounds(~ordered | (span > 1), EXACT_SLOTS, exact, (e_dir, r_dir))
        return (poly, high, low, e_dir, r_dir), None

    zeros = jnp.zeros(nb, dtype)
    init = (jnp.zeros((10, nb), dtype), zeros, zeros, jnp.zeros((nb, block), dtype), jnp.zeros((nb, block), dtype))
    (poly, high, low, e_dir, r_dir), _ = jax.lax.scan(body, init, (u, weight, terms))
    dt = tf_b / (samples - 1)
    energy = (_horner([p[:, None] for p in poly], mu) + e_dir) * dt
    top = jnp.maximum((high * (1.0 + MARGIN))[:, None], r_dir)
    bottom = jnp.maximum((low * (1.0 - MARGIN))[:, None], r_dir)
    ok = tables.reachable & jnp.isfinite(energy) & jnp.isfinite(top)
    feasible = ok & (top <= 1.0)
    undecided = (ok & ~feasible & ~(bottom > 1.0)).reshape(-1)

    m_pad, tf_pad = m_b.reshape(-1), tf_b.reshape(-1)

    def check(idx, valid, feasible):
        c = jnp.minimum(idx, m_pad.shape[0] - 1)
        s = path_summary(tables, robot, m_pad[c], tf_pad[c], samples=samples, profile=profile, kernel="gather",
                         totals=())
        return feasible.at[idx].set(s.feasible, mode="drop")

    feasible = _rounds(undecided, CHECK_SLOTS, check, feasible.reshape(-1))
    return GridEnergy(blocks.trim(energy), blocks.trim(feasible), blocks.trim(ok))


# --------------------------------------------------------------------------------------------------------
# The minimum travel time of a dense sorted grid (``path_tables.tf_min`` by candidate samples)
# --------------------------------------------------------------------------------------------------------

PAIR_SLOTS = 128  # (sample, block) pairs per round of tf_min's exact pass


def _time_bounds_poly(robot: Robot, row, t0, kappa, ld, ldd, mu_max):
    """Bounds (high, low) [nb] on the largest tf^2 bound of ``path_tables._joint_bounds`` over the joints and
    over mu in [0, mu_max], for blocks whose trajectories all read table row ``row`` [nb, 16 n] at t = t0 +
    kappa mu; ld, ldd: L sigma' and L sigma'' as [c0, c1] in powers of mu. high is +inf where a joint's
    gravity torque may reach its limit (tf_min is then +inf for some trajectory: the exact pass decides)."""
    qp, a, b, g = _row_cubics(robot, row, t0, kappa)
    mu_max = jnp.asarray(mu_max)[..., None]
    ld, ldd = [c[..., None] for c in ld], [c[..., None] for c in ldd]
    big_a = torques_of(a, b, None, ldd, _pmul(ld, ld), mul=_pmul, add=_padd)
    speed = _pmul(qp, ld)
    var_a, var_g, var_v = _variation(big_a, mu_max), _variation(g, mu_max), _variation(speed, mu_max)
    a0, g0, v0 = jnp.abs(big_a[0]), g[0], jnp.abs(speed[0])
    g_top = jnp.abs(g0) + var_g
    inside = robot.tau_max - g_top > 0  # |g| < tau_max over the block: every trajectory's bound finite
    certain = a0 > var_a  # the sign of A over the block, hence which limit binds
    side = jnp.sign(big_a[0]) * g0
    room_low = jnp.where(certain, robot.tau_max - side - var_g, robot.tau_max - g_top)
    room_high = jnp.where(certain, robot.tau_max - side + var_g, robot.tau_max + g_top)
    torque_high = jnp.where(inside, (a0 + var_a) / jnp.where(inside, room_low, 1.0), jnp.inf)
    torque_low = jnp.where(inside & certain, (a0 - var_a) / room_high, 0.0)
    speed_high = jnp.square((v0 + var_v) / robot.qd_max)
    speed_low = jnp.square(jnp.maximum(v0 - var_v, 0.0) / robot.qd_max)
    high = jnp.max(jnp.maximum(torque_high, speed_high), axis=-1)
    low = jnp.max(jnp.maximum(torque_low, speed_low), axis=-1)
    return high, low


def _two_row_bounds(tables: PathTables, blocks: _Blocks, place: _Place, bound):
    """(high, low) [nb] of a value over each block at one sample for ``_max_by_candidates``: bound(row [nb, 16 n],
    t0 [nb]) -> (high, low) of the blocks read at that row from local coordinate t0; a block across two
    intervals takes the wider bracket of its two rows', one that is not sorted or spans more none ((+inf, 0):
    every trajectory's value there is evaluated)."""
    rows = place.j_lo.astype(jnp.int32)
    up = jnp.minimum(rows + 1, tables.coeffs.shape[0] - 1)
    high, low = bound(tables.coeffs.at[rows].get(mode="promise_in_bounds"), place.x0 - place.j_lo)
    high2, low2 = bound(tables.coeffs.at[up].get(mode="promise_in_bounds"), place.x0 - (place.j_lo + 1.0))
    two = place.span == 1
    high = jnp.where(two, jnp.maximum(high, high2), high)
    low = jnp.where(two, jnp.minimum(low, low2), low)
    fits = blocks.ordered & (place.span <= 1)
    return jnp.where(fits, high, jnp.inf), jnp.where(fits, low, 0.0)


def _max_by_candidates(bounds, exact, terms, samples: int, nb: int, block: int, dtype):
    """max over the N samples of a per-trajectory value, [nb, block], from per-block bounds and exact values at
    the candidate samples alone. bounds(None, term_i) -> (None, (high [nb], low [nb])) brackets the value over
    each block at one sample (``lax.scan`` over the samples' profile terms); a sample whose high lies below
    the largest low of its block's samples (within MARGIN) is no trajectory's maximum. exact(i [P], c [P],
    term_i of [P, 1]) -> [P, block] evaluates the pairs (sample i, block c) that are left, ``PAIR_SLOTS`` per
    round; the maximum over them is the maximum over all samples, bit for bit."""
    _, (high, low) = jax.lax.scan(bounds, None, terms)  # [N, nb] each
    floor = jnp.max(low, axis=0) * (1.0 - MARGIN)
    candidate = ~(high * (1.0 + MARGIN) < floor[None, :])  # NaN: a candidate

    def pairs(idx, valid, best):  # idx = i nb + c
        pair = jnp.minimum(idx, samples * nb - 1)
        i, c = pair // nb, pair % nb
        value = exact(i, c, tuple(t[i][:, None] for t in terms))
        return best.at[jnp.where(valid, c, nb)].max(value, mode="drop")

    return _rounds(candidate.reshape(-1), PAIR_SLOTS, pairs, jnp.zeros((nb, block), dtype))


@xla_jit(static_argnames=("samples", "profile"), compiler_options=FUSION)
def grid_tf_min(tables: PathTables, robot: Robot, shape, *, samples: int = DEFAULT_SAMPLES,
                profile: str = "octic"):
    """``path_tables.tf_min`` of shape [B] (index_m for the octic) (s), the same values (the gather kernel's
    arithmetic at the samples that decide), fastest when the shapes are sorted and dense (the exact minimum
    time's genome grid and its zoom).

    tf_min^2 is the largest over the samples and joints of a per-sample bound; for a block of DENSE_BLOCK
    neighbours on one table interval (or two: both intervals' polynomials) at a sample, the polynomials of
    A = a L sigma'' + b (L sigma')^2, g and q' L sigma' in mu = index_m - m0 bound it from above and below over
    the block (``_time_bounds_poly``). A sample whose upper bound lies below the largest lower bound of the
    block's samples is no trajectory's maximum; the others (those within MARGIN included, and every sample of
    a block that is not sorted or spans more intervals) are evaluated per trajectory with the gather kernel's
    arithmetic, and the maximum over them is the gather kernel's maximum over all samples, bit for bit (a
    maximum does not depend on the order). A robot with drives, or another profile, takes ``tf_min`` itself."""
    shape = jnp.asarray(shape, tables.coeffs.dtype)
    if robot.has_drives or profile != "octic":
        return tf_min(tables, robot, shape, samples=samples, profile=profile, kernel="window")
    blocks = _blocks(shape, jnp.zeros_like(shape))
    m_b, mu_max, m0 = blocks.m, blocks.mu_max, blocks.first
    nb, block = m_b.shape
    length = tables.length
    _, _, terms = _scan_inputs(samples, profile, m_b.dtype)

    def bounds(_, term_i):
        s0, s1, d0, d1, dd0, dd1 = term_i
        place = _place(tables, blocks, s0, s1)
        ld = [length * (d0 + m0 * d1), jnp.broadcast_to(length * d1, m0.shape)]
        ldd = [length * (dd0 + m0 * dd1), jnp.broadcast_to(length * dd1, m0.shape)]
        bound = lambda row, t0: _time_bounds_poly(robot, row, t0, place.kappa, ld, ldd, mu_max)
        return None, _two_row_bounds(tables, blocks, place, bound)

    def exact(i, c, term_i):  # the gather kernel's bound per trajectory at samples i [P] of blocks c [P]
        s0, s1, d0, d1, dd0, dd1 = term_i
        m = m_b[c]
        f = interpolate(tables, length * (s0 + m * s1))
        worst = _time_bounds(robot, f, d0 + m * d1, dd0 + m * dd1, length)
        top = worst[..., 0]
        for k in range(1, worst.shape[-1]):
            top = jnp.maximum(top, worst[..., k])
        return top

    bound = blocks.trim(_max_by_candidates(bounds, exact, terms, samples, nb, block, m_b.dtype))
    ok = tables.reachable & ~jnp.isnan(bound)
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, bound, 1.0)), jnp.inf)


# --------------------------------------------------------------------------------------------------------
# The max ratio of a dense sorted grid at one tf (an exhaustive search of the ratio)
# --------------------------------------------------------------------------------------------------------

class GridRatio(NamedTuple):
    """Per trajectory [B]: r = max(max torque ratio, max speed ratio) of eq. 5.7 and the Summary's feasible
    (r <= 1 and ok) and ok (``make_summary``)."""

    ratio: jnp.ndarray
    feasible: jnp.ndarray
    ok: jnp.ndarray


@xla_jit(static_argnames=("samples", "profile"), compiler_options=FUSION)
def grid_ratio(tables: PathTables, robot: Robot, shape, tf, *, samples: int = DEFAULT_SAMPLES,
               profile: str = "octic") -> GridRatio:
    """max(max_torque_ratio, max_speed_ratio), feasible and ok of ``path_summary`` for shape [B] (index_m for
    the octic), tf [B] (s), the same values (the gather kernel's arithmetic at the samples that decide),
    fastest on a dense sorted grid at one tf: the ratios' bounds of ``grid_energy``'s block polynomials (both
    intervals' for a block across two) pick the candidate samples (``_max_by_candidates``), where the gather
    kernel's arithmetic gives |tau_k| / tau_max_k and |qd_k| / qd_max_k per trajectory (the maximum of the
    quotients is the quotient of the maximum: a division by a positive number is monotone). A block that is
    not sorted, has several tf or spans more intervals has every sample a candidate. A robot with drives, or
    another profile, takes ``path_summary``'s window kernel."""
    shape = jnp.asarray(shape, tables.coeffs.dtype)
    tf = jnp.broadcast_to(jnp.asarray(tf, shape.dtype), shape.shape)
    if robot.has_drives or profile != "octic":
        s = path_summary(tables, robot, shape, tf, samples=samples, profile=profile, kernel="window", totals=())
        return GridRatio(jnp.maximum(s.max_torque_ratio, s.max_speed_ratio), s.feasible, s.ok)
    blocks = _blocks(shape, tf)
    m_b, tf_b, mu_max, m0 = blocks.m, blocks.tf, blocks.mu_max, blocks.first
    nb, block = m_b.shape
    n = robot.n_joints
    length = tables.length
    _, _, terms = _scan_inputs(samples, profile, m_b.dtype)
    sd_scale0 = length / tf_b[:, 0]
    sdd_scale0 = sd_scale0 / tf_b[:, 0]

    def bounds(_, term_i):
        s0, s1, d0, d1, dd0, dd1 = term_i
        place = _place(tables, blocks, s0, s1)
        sd = [sd_scale0 * (d0 + m0 * d1), sd_scale0 * d1]
        sdd = [sdd_scale0 * (dd0 + m0 * dd1), sdd_scale0 * dd1]

        def bound(row, t0):
            poly = _block_poly(robot, row, t0, place.kappa, sd, sdd, mu_max)
            return poly.high, poly.low

        return None, _two_row_bounds(tables, blocks, place, bound)

    def exact(i, c, term_i):  # the gather kernel's torque and speed per trajectory, as ratios
        both = jnp.concatenate(_gather_tau_qd(tables, robot, term_i, m_b[c], tf_b[c]), axis=-1)
        ratios = jnp.abs(both) / jnp.concatenate([robot.tau_max, robot.qd_max])
        top = ratios[..., 0]
        for k in range(1, 2 * n):
            top = jnp.maximum(top, ratios[..., k])
        return top

    ratio = blocks.trim(_max_by_candidates(bounds, exact, terms, samples, nb, block, m_b.dtype))
    ok = tables.reachable & jnp.isfinite(ratio)
    return GridRatio(ratio, ok & (ratio <= 1.0), ok)


# The exhaustive search's kernel per target ("energy": GridEnergy, "ratio": GridRatio).
GRID_KERNELS = {"energy": grid_energy, "ratio": grid_ratio}
