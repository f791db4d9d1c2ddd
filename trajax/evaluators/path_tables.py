"""Path-dynamics evaluator: inverse dynamics along a fixed joint path, tabulated once per route (thesis
section 2.2 specialised to a path, in the Bobrow / Shin–McKay form; objectives as in section 5.3, eq. 5.2
and 5.7).

Notation: s in [0, L] the path parameter (arc length in m on a Cartesian line); q(s) the joint path of
``trajax.joint_path`` (whatever its source); q' = dq/ds (rad/m), q'' = d^2 q/ds^2. Along the path the RNEA factors exactly:
  tau(s, s_dot, s_ddot) = a(s) s_ddot + b(s) s_dot^2 + g(s),   qd = q'(s) s_dot,
  a = M(q) q' = rnea(q, 0, q') - g,  b = M(q) q'' + C(q, q') q' = rnea(q, q', q'') - g,  g = rnea(q, 0, 0).
``build_tables`` evaluates f = [q', a, b, g] (4 n numbers for n joints) and df/ds (the joint path's derivatives to third
order and one jvp of the RNEA; no finite differences) on G nodes uniform in s in one batched call. Between
nodes f is the cubic Hermite interpolant of (f, df/ds), stored per interval as the coefficients of a cubic in
the local coordinate t in [0, 1): an evaluation at any s is one gather of one contiguous 16 n-number row and a
Horner step. The interpolation error is O(h^4 f''''), h = L / (G - 1).

A trajectory (index_m, tf) is sampled at the direct evaluator's N points u_i = i / (N - 1), u = t / tf; the
population loop runs over the samples (``lax.scan``) and is vectorised over the trajectories. For the octic
profile sigma(u) = sigma_0(u) + m sigma_1(u) is linear in m and independent of tf, so the per-sample profile
terms are precomputed. In normalised time the torque is tau(u) = A(u) / tf^2 + g(s(u)) with
A = a L sigma'' + b (L sigma')^2 and qd(u) = q' L sigma' / tf, which gives the minimum feasible travel time in
closed form (``tf_min``).

Drives (``trajax.drives``; a static switch on ``robot.has_drives``, so a robot without drives runs the
thesis's arithmetic bit for bit). With qd = q' s_dot and qdd = q' s_ddot + q'' s_dot^2 the drive torque is
  tau_d = (a + N^2 J_m q') s_ddot + (b + N^2 J_m q'') s_dot^2 + b_visc q' s_dot + g + f sign(q' s_dot):
the tables hold a_d = a + N^2 J_m q' and b_d = b + N^2 J_m q'' in the a and b columns and one more column per
joint, c = b_visc q' (``drive_column``); the Coulomb term needs no table. s_dot >= 0 over the whole index_m range
[35/24, 35/16]: sigma'(u) = u^2 (1 - u)^2 (210 - 96 m - (840 - 448 m) u (1 - u)), and the last factor, linear in
u (1 - u) in [0, 1/4], is 210 - 96 m >= 0 at the ends (equality at m = 35/16: the range ends exactly where
s_dot would turn negative near u = 0 and 1) and 16 m > 0 in the middle (tests/test_drives.py). So sign(q' s_dot)
= sign(q'), independent of tf; the evaluators compute it from qd itself either way.

Units: metres, radians, seconds, N m, J. Joint indices in ``Summary`` are 1-based as in ``trajax.evaluators.direct``.
"""

from __future__ import annotations

import dataclasses
import functools
import operator
from typing import NamedTuple

import jax
import jax.numpy as jnp

from trajax.precision import require_float64
from trajax.aot import persistent_jit, persistent_value
from trajax.batching import pad_rows
from trajax.compiled import path_points
from trajax.drives import bus_power, coulomb_sign
from trajax.dynamics import rnea
from trajax.evaluators.common import DEFAULT_SAMPLES, TOTALS, Summary, check_totals, make_summary, unit_samples
from trajax.profiles import octic
from trajax.profiles import profile as profile_fn
from trajax.robot import Robot
from trajax.xla_options import FUSION, ONE_SHOT
from trajax.xla_options import jit as xla_jit

# Nodes per route: the accuracy study (3 thesis routes x 50 random (index_m, tf), tf in [0.3, 1.5] s, N = 1001)
# gives, against the direct evaluator, energy within 1.2e-13 relative and ratios within 7e-14 at G = 4097,
# and 1.5e-12 / 5e-13 at G = 2049 (route 3 the worst). 4097 keeps four orders of magnitude below the
# 1e-8 / 1e-9 requirement; the [G - 1, 96] float64 table of a 6-joint arm is 3 MB.
DEFAULT_GRID = 4097

def columns(n: int):
    """Slices of q', a, b, g (n each) in a row f [4 n] (or [5 n] with drives) of the tables, for n joints."""
    return slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n), slice(3 * n, 4 * n)


def drive_column(n: int):
    """Slice of the s_dot-linear column c = b_visc q' in a row f [5 n] of the tables of a robot with drives."""
    return slice(4 * n, 5 * n)


def torques_of(a, b, g, sdd, sd2, *, c=None, sd=None, coulomb=None, mul=operator.mul, add=operator.add):
    """The path-dynamics torque of the module's docstring, written once for every kernel:
      tau = a s_ddot + b s_dot^2 [+ c s_dot] [+ g] [+ coulomb],
    summed in that order (the kernels' results depend on it to the last bit). a, b, g (and c, the drive
    column, with ``sd``) are table functions at the samples, [..., n] or one joint's [...]; sdd = s_ddot and
    sd2 = s_dot^2 broadcast against them (m/s^2, m^2/s^2, or the normalised L sigma'', (L sigma')^2); coulomb
    the drive's f_c sign(qd) (N m). g None: the s_dot-dependent part alone (``tf_min``'s A). ``mul`` and
    ``add`` are the arithmetic: the elementwise operators, or the dense grid's on polynomials in mu."""
    tau = add(mul(a, sdd), mul(b, sd2))
    if c is not None:
        tau = add(tau, mul(c, sd))
    if g is not None:
        tau = add(tau, g)
    if coulomb is not None:
        tau = add(tau, coulomb)
    return tau


def row_torques(robot: Robot, f, sd, sdd):
    """The gather kernel's arithmetic: tau (``torques_of``; the drive torque with drives: + c s_dot + f_c
    sign(qd)) and qd = q' s_dot, [..., n] each, from interpolated rows f [..., 4 n] ([..., 5 n] with drives)
    and s_dot, s_ddot [..., 1]. Every kernel's row-major path calls it, so they compute the same bits."""
    n = robot.n_joints
    qp_, a_, b_, g_ = columns(n)
    qd = f[..., qp_] * sd
    if robot.has_drives:
        tau = torques_of(f[..., a_], f[..., b_], f[..., g_], sdd, sd * sd, c=f[..., drive_column(n)], sd=sd,
                         coulomb=robot.coulomb * coulomb_sign(robot, qd))
    else:
        tau = torques_of(f[..., a_], f[..., b_], f[..., g_], sdd, sd * sd)
    return tau, qd


class PathTables(NamedTuple):
    """Per-route tables on G nodes uniform in s. A pytree: pass it to jitted functions as an argument."""

    s: jnp.ndarray  # [G] m, node arc lengths s_j = j h, h = L / (G - 1)
    q: jnp.ndarray  # [G, 6] rad, the joint path (unwrapped, starting in (-pi, pi])
    nodes: jnp.ndarray  # [G, 8 n] rows [q', a, b, g, q'', a', b', g'], (') = d/ds (n joints)
    coeffs: jnp.ndarray  # [G - 1, 16 n] rows [c0, c1, c2, c3] (4 n each): f(s_j + t h) = sum_k c_k t^k
    length: jnp.ndarray  # () m, L
    reachable: jnp.ndarray  # () bool, every node reachable


def _node_row(robot: Robot, q, q1, q2, q3):
    """[f, df/ds] [48] at one node from the joint path's derivatives q, q', q'', q''' [6].

    Three RNEA calls batched as one: rnea(q, 0, 0) = g, rnea(q, 0, q') = a + g, rnea(q, q', q'') = b + g; their
    s-derivatives by one jvp along the path (tangents (q', 0, 0), (q', 0, q''), (q', q'', q''')).
    """
    zero = jnp.zeros_like(q)
    qd = jnp.stack([zero, zero, q1])
    qdd = jnp.stack([zero, q1, q2])
    dqd = jnp.stack([zero, zero, q2])
    dqdd = jnp.stack([zero, q2, q3])
    fn = lambda a, b, c: rnea(robot, a, b, c)
    call = lambda v, w, dv, dw: jax.jvp(fn, (q, v, w), (q1, dv, dw))
    tau, dtau = jax.vmap(call)(qd, qdd, dqd, dqdd)
    g, dg = tau[0], dtau[0]
    return jnp.concatenate([q1, tau[1] - g, tau[2] - g, g, q2, dtau[1] - dg, dtau[2] - dg, dg])


def _drive_nodes(robot: Robot, nodes, q3):
    """Rows [q', a, b, g, q'', a', b', g'] [G, 8 n] -> [q', a_d, b_d, g, c, q'', a_d', b_d', g', c'] [G, 10 n]
    for a robot with drives: a_d = a + N^2 J_m q', b_d = b + N^2 J_m q'', c = b_visc q' (the s_dot-linear
    term); the Coulomb term f sign(q' s_dot) is added at evaluation (it needs no table)."""
    n = robot.n_joints
    q1, a, b, g, q2, da, db, dg = (nodes[:, k * n:(k + 1) * n] for k in range(8))
    n2jm = robot.gear_ratio**2 * robot.rotor_inertia
    return jnp.concatenate([q1, a + n2jm * q1, b + n2jm * q2, g, robot.viscous * q1,
                            q2, da + n2jm * q2, db + n2jm * q3, dg, robot.viscous * q2], axis=1)


def hermite_coefficients(nodes, h):
    """Cubic Hermite coefficients per interval: nodes [G, 2W] ([f, df/ds]) -> [G - 1, 4W] ([c0, c1, c2, c3]),
    f(s_j + t h) = c0 + c1 t + c2 t^2 + c3 t^3 for t in [0, 1]."""
    width = nodes.shape[1] // 2
    f, df = nodes[:, :width], nodes[:, width:] * h
    f0, f1, d0, d1 = f[:-1], f[1:], df[:-1], df[1:]
    c2 = 3.0 * (f1 - f0) - 2.0 * d0 - d1
    c3 = 2.0 * (f0 - f1) + d0 + d1
    return jnp.concatenate([f0, d0, c2, c3], axis=1)


def node_positions(length, grid: int):
    """s_j = j L / (G - 1) [G], the nodes of the tables."""
    return jnp.linspace(0.0, 1.0, grid, dtype=jnp.result_type(length)) * length


@persistent_jit(compiler_options=ONE_SHOT)
def _rigid_rows(robot: Robot, pts):
    """The rigid-body rows [G, 8 n] at the joint path's points to third order ``pts`` (compiled once per
    rigid-body robot structure and node count, with or without drives, whatever the path)."""
    return jax.vmap(lambda q, q1, q2, q3: _node_row(robot, q, q1, q2, q3))(pts.q, pts.dq, pts.ddq, pts.dddq)


@persistent_jit(compiler_options=ONE_SHOT)
def _finish_tables(robot: Robot, s, pts, nodes, length) -> PathTables:
    if robot.has_drives:
        nodes = _drive_nodes(robot, nodes, pts.dddq)
    coeffs = hermite_coefficients(nodes, length / (s.shape[0] - 1))
    return PathTables(s, pts.q, nodes, coeffs, length, pts.valid)


def tables_robot(robot: Robot) -> Robot:
    """The robot as the programs that evaluate tables read it: its limits, drive arrays, joint count and drive
    switch. Its IK family and axis flag (static metadata) and its DH parameters (absent from a URDF robot),
    which only the kinematics and the RNEA use, are set to fixed values, so that robots of one joint count and
    drive switch (the thesis arm and a UR5) share those compiled programs; the values are the same."""
    return dataclasses.replace(robot, ik_family="none", z_axes=False, alpha=None, a=None, d=None)


def build_tables(robot: Robot, path, *, grid: int = DEFAULT_GRID) -> PathTables:
    """The tables of a joint path on ``grid`` nodes uniform in s: one batched call of the path (to third
    order) and of the RNEA. The path is sampled at the node parameters, so the joint path is the one the
    direct evaluator samples at its own points. Three compiled calls: the joint path to third order
    (``trajax.compiled.path_points``, the program an answer's joint states share; before it, for a path that
    solves its IK per sample, its continuation at the nodes), the rigid-body rows (the robot's drive switch
    cleared, so a robot with drives shares that program with its rigid body) and the drive columns and
    Hermite coefficients. With ``trajax.aot``'s cache on, the tables of a robot and
    path already built under the same library and platform are read back instead (``persistent_value``:
    the same bits; a warm start then loads none of these programs)."""
    require_float64("build_tables")
    return _build_tables(robot, path, grid=grid)


@persistent_value(static_argnames=("grid",))
def _build_tables(robot: Robot, path, *, grid: int) -> PathTables:
    rigid = dataclasses.replace(robot, has_drives=False) if robot.has_drives else robot
    pts = path_points(path, node_positions(path.length, grid))
    return _finish_tables(robot, pts.s, pts, _rigid_rows(rigid, pts), path.length)


def interpolate(tables: PathTables, s):
    """f = [q', a, b, g] at arc lengths s [...] -> [..., 4 n] (cubic Hermite; s outside [0, L] extrapolates)."""
    n_int = tables.coeffs.shape[0]
    x = s * (n_int / tables.length)
    j = jnp.clip(jnp.floor(x), 0, n_int - 1)
    t = (x - j)[..., None]
    row = tables.coeffs.at[j.astype(jnp.int32)].get(mode="promise_in_bounds")
    width = tables.coeffs.shape[1] // 4
    c0, c1, c2, c3 = (row[..., k * width:(k + 1) * width] for k in range(4))
    return ((c3 * t + c2) * t + c1) * t + c0


class ProfileTerms(NamedTuple):
    """Octic profile terms at the N samples, split by linearity in m: sigma = sigma0 + m sigma1 etc. [N] each."""

    sigma0: jnp.ndarray
    sigma1: jnp.ndarray
    dsigma0: jnp.ndarray
    dsigma1: jnp.ndarray
    ddsigma0: jnp.ndarray
    ddsigma1: jnp.ndarray


def octic_terms(samples: int, dtype=jnp.float64) -> ProfileTerms:
    """The octic profile at u_i = i / (N - 1) as sigma0(u) + m sigma1(u) (and the u-derivatives)."""
    u = jnp.linspace(0.0, 1.0, samples, dtype=dtype)
    p0, p1 = octic(u, 0.0), octic(u, 1.0)
    return ProfileTerms(p0.sigma, p1.sigma - p0.sigma, p0.dsigma, p1.dsigma - p0.dsigma,
                        p0.ddsigma, p1.ddsigma - p0.ddsigma)


def _scan_inputs(samples: int, profile: str, dtype):
    """Per-sample scan inputs: (u [N], trapezoid weight [N], octic terms or an empty [N, 0] placeholder)."""
    u = unit_samples(samples, dtype)
    weight = jnp.ones(samples, dtype).at[0].set(0.5).at[-1].set(0.5)
    terms = tuple(octic_terms(samples, dtype)) if profile == "octic" else jnp.zeros((samples, 0), dtype)
    return u, weight, terms


def _profile_at(profile: str, terms, u_i, shape):
    """sigma, sigma', sigma'' at one sample u_i for shapes [...] (index_m or cruise_ratio)."""
    if profile == "octic":
        s0, s1, d0, d1, dd0, dd1 = terms
        return s0 + shape * s1, d0 + shape * d1, dd0 + shape * dd1
    prof = profile_fn(profile, jnp.full_like(shape, u_i), shape)
    return prof.sigma, prof.dsigma, prof.ddsigma


def _as_population(tables: PathTables, shape, tf=None):
    dtype = tables.coeffs.dtype
    shape = jnp.asarray(shape, dtype)
    if tf is None:
        return shape
    return shape, jnp.broadcast_to(jnp.asarray(tf, dtype), shape.shape)


def _sample_powers(robot: Robot, tau, qd, *, joint_axis: int) -> dict:
    """Per sample, from tau and qd with the joints along ``joint_axis`` (-1: [..., n]; 0: [n, ...]; or tuples
    of n arrays, one per joint), the integrands of TOTALS by name: of the energy sum_k |tau_k| |qd_k| (eq.
    5.2), of the work sum_k tau_k qd_k, and of the electrical energy, the bus power (``trajax.drives``: +
    sum_k R_k i_k^2 with drives) with braking power recovered at ``robot.regen_efficiency``. Both kernels use
    it, so they compute the same bits; those a kernel does not accumulate are dead code."""
    if isinstance(tau, tuple):  # one array per joint: the same elementwise arithmetic joint by joint
        n = len(tau)
        power = [jnp.abs(tau[k]) * jnp.abs(qd[k]) for k in range(n)]
        rate = [tau[k] * qd[k] for k in range(n)]
        if robot.has_drives:
            scale = robot.gear_ratio * robot.torque_constant
            copper = [robot.resistance[k] * jnp.square(tau[k] / scale[k]) for k in range(n)]
        pick = lambda a, k: a[k]
    else:
        n = tau.shape[joint_axis]
        if joint_axis == 0:
            pick, along = (lambda a, k: a[k]), (lambda v: v.reshape((n,) + (1,) * (tau.ndim - 1)))
        else:
            pick, along = (lambda a, k: a[..., k]), (lambda v: v)
        power, rate = jnp.abs(tau) * jnp.abs(qd), tau * qd
        if robot.has_drives:
            copper = along(robot.resistance) * jnp.square(tau / along(robot.gear_ratio * robot.torque_constant))
    # Joint sums written out: a reduce here would be a separate (slower) kernel.
    power = sum(pick(power, k) for k in range(n))
    rate = sum(pick(rate, k) for k in range(n))
    bus = rate
    if robot.has_drives:
        bus = rate + sum(pick(copper, k) for k in range(n))
    eta = robot.regen_efficiency
    return dict(zip(TOTALS, (power, rate, jnp.maximum(bus, 0.0) - eta * jnp.maximum(-bus, 0.0))))


def _totals_summary(robot: Robot, acc: dict, dt, tau_peak, qd_peak, valid) -> Summary:
    """``make_summary`` from the kernels' accumulated sums ``acc`` (by name, of TOTALS) times dt (s) and the
    peaks; the totals not in ``acc`` are None."""
    acc = {k: v * dt for k, v in acc.items()}
    return make_summary(robot, acc.get("energy"), acc.get("work"), tau_peak, qd_peak, valid,
                        acc.get("energy_electrical"))


def tile_for(population: int) -> int:
    """Samples per scan step of the gather kernel for a population of this size (the whole population, not a
    device's share, so that one and several devices run the same per-element program): small populations
    take several samples per step, so that a step's work outweighs its fixed cost (one kernel launch per fusion)."""
    return 16 if population <= 256 else 1


@xla_jit(static_argnames=("samples", "profile", "kernel", "tile", "totals", "block"), compiler_options=FUSION)
def path_summary(tables: PathTables, robot: Robot, shape, tf, *, samples: int = DEFAULT_SAMPLES,
                 profile: str = "octic", kernel: str = "gather", tile: int = 1,
                 totals: tuple[str, ...] = TOTALS, block: int = 0) -> Summary:
    """Summaries of a population from the path tables: shape [B] (the profile's shape parameter: index_m for
    the octic, cruise_ratio for the trapezoid), tf [B] -> Summary of [B] arrays.

    Same samples, trapezoid rule and definitions as ``trajax.evaluators.direct.evaluate`` (any batch shape,
    () included, so that it can be differentiated for one trajectory).

    Layout: per sample, one fusion gathers the rows and produces tau and qd [B, 2 n]; an optimisation barrier
    materialises them so that XLA does not recompute the interpolation in each of the four accumulator updates
    (max |tau|, max |qd|, energy and work).

    kernel: "gather" (any population), "window" (``_window_summary``: the same values, several times faster
    when the shapes are sorted, as on a sweep's or an exhaustive search's grid), "sorted" (``_sorted_summary``:
    the population sorted by its shapes, the window kernel's anchored step on blocks of ``block`` neighbours
    (0: ``sorted_block(B)``), the results put back in the caller's order; faster for large unsorted
    populations, its values within ~2e-13 relative of the others' and its own for a given population and
    block, whatever the device count) or "auto" ("sorted" where the batch is at least SORTED_MIN
    trajectories, else "gather" with ``tile``). tile (gather kernel): samples per
    scan step, vectorised together ([tile, B] per step; the samples padded to a multiple of tile by repeating
    the last one with weight 0, which adds exactly nothing); the sums still run sample by sample in order
    (``tile_for`` picks 16 or 1: the same values, tests/test_path_dynamics.py; other tiles can move the last
    bit of the work and the electrical energy, where XLA fuses their sums otherwise). block
    ("sorted", "auto"): the trajectories per block, 0 for ``sorted_block(B)``; the population evaluator gives
    each device a slice of whole blocks of a population it sorted before splitting it, with the block of the
    whole population, so that every block is the one device's.

    totals: the integrals to compute, of ``TOTALS`` ("energy", "work", "energy_electrical"); the others are
    None in the Summary and not part of ``ok`` (``make_summary``: a reachable path, finite peaks, finite kept
    totals; a NaN or Inf at any sample reaches the peaks). An objective asks for what it reads: the GA's
    energy and an exhaustive search's ("energy",), the minimum-time GA's ratio r of eq. 5.7 nothing, ().
    Every kernel skips the sums not asked for (each about a tenth of a GA population's evaluation); what it
    computes is the same arithmetic.

    The kernels share their arithmetic (``torques_of``, ``_sample_powers``): "gather" and "window" give the
    same values but for the last bit, which no kernel promises another (tests/test_path_dynamics.py holds
    them to 1e-12 relative); a kernel's own values are the same on one device or several.
    """
    totals = check_totals(totals)
    shape, tf = _as_population(tables, shape, tf)
    if kernel == "auto":
        kernel = "sorted" if shape.size >= SORTED_MIN else "gather"
    if kernel == "window":
        return _window_summary(tables, robot, shape, tf, samples=samples, profile=profile, totals=totals)
    if kernel == "sorted":
        return _sorted_summary(tables, robot, shape, tf, samples=samples, profile=profile, totals=totals,
                               block=block)
    if kernel != "gather":
        raise ValueError(f"path_summary: kernel must be one of {KERNELS}, got {kernel!r}")
    n = tables.q.shape[1]
    dtype = shape.dtype
    u, weight, terms = _scan_inputs(samples, profile, dtype)
    length = tables.length
    sd_scale = length / tf
    sdd_scale = sd_scale / tf

    if tile < 1:
        raise ValueError(f"path_summary: tile must be >= 1, got {tile}")
    if tile > 1:  # [steps, tile] scan inputs; the extra samples repeat the last one with weight 0
        steps = -(-samples // tile)
        extend = lambda a, fill=None: jnp.concatenate(
            [a, jnp.broadcast_to(a[-1:] if fill is None else jnp.asarray([fill], a.dtype),
                                 (steps * tile - samples,) + a.shape[1:])]).reshape((steps, tile) + a.shape[1:])
        u, weight = extend(u), extend(weight, 0.0)
        terms = jax.tree_util.tree_map(extend, terms)
        shape_t, sd_scale_t, sdd_scale_t = shape[None], sd_scale[None], sdd_scale[None]
    else:
        shape_t, sd_scale_t, sdd_scale_t = shape, sd_scale, sdd_scale

    def body(carry, xs):
        tmax, smax, acc = carry
        u_i, w_i, term_i = xs
        if tile > 1:  # [tile] per step -> [tile, 1] against the population
            u_i, term_i = u_i[:, None], jax.tree_util.tree_map(lambda a: a[:, None], term_i)
        sig, dsig, ddsig = _profile_at(profile, term_i, u_i, shape_t)
        f = interpolate(tables, length * sig)
        tau, qd = row_torques(robot, f, (sd_scale_t * dsig)[..., None], (sdd_scale_t * ddsig)[..., None])
        both = jax.lax.optimization_barrier(jnp.concatenate([tau, qd], axis=-1))
        tau, qd = both[..., :n], both[..., n:]
        tau_abs, qd_abs = jnp.abs(tau), jnp.abs(qd)
        if acc:
            integrand = _sample_powers(robot, tau, qd, joint_axis=-1)
            if tile == 1:
                acc = {k: acc[k] + w_i * integrand[k] for k in acc}
            else:
                for i in range(tile):  # the sums sample by sample, in order
                    acc = {k: acc[k] + w_i[i] * integrand[k][i] for k in acc}
        if tile > 1:
            tau_abs, qd_abs = jnp.max(tau_abs, axis=0), jnp.max(qd_abs, axis=0)
        return (jnp.maximum(tmax, tau_abs), jnp.maximum(smax, qd_abs), acc), None

    zeros_n = jnp.zeros(shape.shape + (n,), dtype)
    acc = {k: jnp.zeros(shape.shape, dtype) for k in totals}
    (tmax, smax, acc), _ = jax.lax.scan(body, (zeros_n, zeros_n, acc), (u, weight, terms))
    return _totals_summary(robot, acc, tf / (samples - 1), tmax, smax, tables.reachable)


# Sorted populations (``kernel="window"``): trajectories per block and table rows per block and sample.
WINDOW_BLOCK = 64
_WINDOW_ROWS = 2
KERNELS = ("gather", "window", "sorted", "auto")
# Unsorted populations (``kernel="sorted"``): sorted, a random population of B trajectories has neighbours
# ~0.73 / B apart in index_m, and a block of b spans ~4096 * 0.119 * 0.73 b / B = 356 b / B table rows at the
# worst sample (sigma1 <= 0.119); a step takes the window branch only if every block fits two rows, so the
# block is the largest power of 2 in [4, 64] with b <= B / 625 (~0.6 rows): a longer block rarely fits and
# falls back to the gather. SORTED_MIN: the smallest population sorted by "auto", where the blocks reach 8;
# blocks of 4 are no faster than the gather kernel, so smaller populations keep it (bench_throughput's
# kernel table compares the two kernels at 10,000 and 100,000 trajectories).
SORTED_MIN = 5000


def sorted_block(count: int) -> int:
    """Trajectories per block of the window kernel for a sorted random population of ``count``."""
    block = 4
    while block < 64 and 2 * block * 625 <= count:
        block *= 2
    return block

# Trajectories per pass of the window kernel: a longer batch runs as consecutive passes (``lax.map``), so that
# a pass's carries and per-step arrays stay in a core's L2 (``trajax.exact.CHUNK_PER_DEVICE``).
WINDOW_PASS = 4096
# Blocks per slot of the window kernel's one-row step for the blocks that span two rows (``_window_pass``):
# a pass of 64 blocks has 8 slots.
SPARE_PER = 8


def in_blocks(block: int, *flat):
    """Flat arrays [count] -> arrays [nb, b] of consecutive elements, b = min(block, count), nb = ceil(count /
    b), the last block padded by repeating the last element (a valid input: the padding computes nothing
    undefined)."""
    count = flat[0].shape[0]
    block = min(block, count)
    n_blocks = -(-count // block)
    return tuple(pad_rows(x, n_blocks * block).reshape(n_blocks, block) for x in flat)


def _window_fits(j, rows: int = _WINDOW_ROWS):
    """Row indices j [nb, b] (int32) -> (lowest row per block [nb], every block within ``rows`` rows)."""
    j_lo = jnp.min(j, axis=1)
    return j_lo, jnp.all(jnp.max(j, axis=1) - j_lo < rows)


class _WindowView(NamedTuple):
    """One sample of blocks of sorted trajectories, sigma [nb, b], against the table's intervals."""

    j: jnp.ndarray  # [nb, b] int32, each trajectory's interval (``interpolate``'s)
    t: jnp.ndarray  # [nb, b] its local coordinate in [0, 1)
    j_lo: jnp.ndarray  # [nb] int32, each block's lowest interval
    t_lo: jnp.ndarray  # [nb, b] the local coordinate against the block's lowest interval (= t where j = j_lo)
    fits: jnp.ndarray  # () every block within two intervals
    split: jnp.ndarray  # [nb] the blocks that span two (or more) intervals
    wide: jnp.ndarray  # [nb] the blocks that span more than two intervals


def _window_view(tables: PathTables, sig) -> _WindowView:
    n_int = tables.coeffs.shape[0]
    x = (tables.length * sig) * (n_int / tables.length)
    j = jnp.clip(jnp.floor(x), 0, n_int - 1)
    t = x - j
    j = j.astype(jnp.int32)
    j_lo, fits = _window_fits(j)
    span = jnp.max(j, axis=1) - j_lo
    return _WindowView(j, t, j_lo, x - j_lo[:, None].astype(x.dtype), fits, span != 0, span >= _WINDOW_ROWS)


def _two_rows(coeffs, j, j_lo, t):
    """f, f(k) [nb, b] the cubic Hermite of table function k for blocks within two intervals (rows j_lo and
    j_lo + 1 read once per block, the coefficient picked per trajectory by one select, then the gather
    kernel's Horner step: the same bits as ``interpolate``)."""
    n_int, width = coeffs.shape[0], coeffs.shape[1] // 4
    first = jnp.minimum(j_lo, n_int - _WINDOW_ROWS)
    rows = coeffs.at[first[:, None] + jnp.arange(_WINDOW_ROWS)].get(mode="promise_in_bounds")
    upper = (j - first[:, None]) == 1

    def f(k):
        c = [jnp.where(upper, rows[:, 1, q * width + k][:, None], rows[:, 0, q * width + k][:, None])
             for q in range(4)]
        return ((c[3] * t + c[2]) * t + c[1]) * t + c[0]
    return f


def _one_row(coeffs, j_lo, t):
    """The cubic of row j_lo [nb] (read once per block, broadcast over it, no select) at t [nb, b]: for blocks
    within one interval at their local coordinate, ``_two_rows``'s values bit for bit (the row it picks for
    them); at ``t_lo``, the anchored step of sorted random populations (``_window_pass``)."""
    width = coeffs.shape[1] // 4
    row = coeffs.at[j_lo].get(mode="promise_in_bounds")

    def f(k):
        c = [row[:, q * width + k][:, None] for q in range(4)]
        return ((c[3] * t + c[2]) * t + c[1]) * t + c[0]
    return f


def _window_sample(tables: PathTables, sig):
    """The window kernels' view of one sample, sigma [nb, b] of blocks of sorted trajectories -> (fits,
    functions): fits, every block within two table rows; functions(), to be called inside the branch taken
    when they fit, returns ``_two_rows``'s f."""
    view = _window_view(tables, sig)
    return view.fits, lambda: _two_rows(tables.coeffs, view.j, view.j_lo, view.t)


def _by_passes(run, inputs: tuple, block: int):
    """run(*inputs) for a sorted batch, inputs [count] each: one call up to WINDOW_PASS trajectories, else the
    fewest passes of at most WINDOW_PASS (a whole number of blocks; ``lax.map`` over consecutive slices, the
    last padded by repeating the batch's last trajectory). Returns run's pytree of [count, ...] arrays. Each
    trajectory's values do not depend on the passes."""
    count = inputs[0].shape[0]
    if count <= WINDOW_PASS:
        return run(*inputs)
    passes = -(-count // WINDOW_PASS)
    size = -(-count // (passes * block)) * block
    out = jax.lax.map(lambda xs: run(*xs), tuple(pad_rows(x, passes * size).reshape(passes, size) for x in inputs))
    return jax.tree_util.tree_map(lambda a: a.reshape((passes * size,) + a.shape[2:])[:count], out)


def sort_order(values):
    """values [B] -> (order, inverse) [B] int: the stable ascending order (values[order] is sorted) and its
    inverse permutation (values[order][inverse] is values)."""
    order = jnp.argsort(values, stable=True)
    return order, jnp.zeros_like(order).at[order].set(jnp.arange(order.shape[0], dtype=order.dtype))


def _sorted_summary(tables: PathTables, robot: Robot, shape, tf, *, samples: int, profile: str,
                    totals: tuple[str, ...] = TOTALS, block: int = 0) -> Summary:
    """``path_summary`` of any population through the window kernel's anchored step: sorted by its shapes
    (stable), evaluated in blocks of ``block`` consecutive trajectories of that order (0: ``sorted_block(B)``),
    and every output put back in the caller's order. A trajectory's values depend on its block (the anchored
    step, ``_window_pass``), so on the population and the block size, never on the device count (the
    population evaluator splits a sorted population between blocks)."""
    batch_shape = shape.shape
    m_flat, tf_flat = shape.reshape(-1), tf.reshape(-1)
    order, inverse = sort_order(m_flat)
    out = _window_summary(tables, robot, m_flat[order], tf_flat[order], samples=samples, profile=profile,
                          block=block or sorted_block(m_flat.shape[0]), totals=totals, anchored=True)
    back = lambda a: None if a is None else a[inverse].reshape(batch_shape + a.shape[1:])
    return Summary(*(back(a) for a in out))


def _window_summary(tables: PathTables, robot: Robot, shape, tf, *, samples: int, profile: str,
                    block: int = WINDOW_BLOCK, totals: tuple[str, ...] = TOTALS,
                    anchored: bool = False) -> Summary:
    """``_window_pass`` over a sorted batch of any length (``_by_passes``); anchored: ``_window_pass``'s."""
    batch_shape = shape.shape
    run = lambda m, t: _window_pass(tables, robot, m, t, samples=samples, profile=profile, block=block,
                                    totals=totals, anchored=anchored)
    out = _by_passes(run, (shape.reshape(-1), tf.reshape(-1)), block)
    return jax.tree_util.tree_map(lambda a: a.reshape(batch_shape + a.shape[1:]), out)


def _window_pass(tables: PathTables, robot: Robot, shape, tf, *, samples: int, profile: str,
                 block: int, totals: tuple[str, ...] = TOTALS, anchored: bool = False) -> Summary:
    """``path_summary`` for a population whose shapes [B] are sorted (a sweep's or an exhaustive search's
    grid): same samples, trapezoid rule and per-sample formulas, another memory layout.

    Trajectories are cut into blocks of ``block`` neighbours (the batch padded by repeating its last one).
    At one sample u_i, s = L (sigma0(u_i) + m sigma1(u_i)) is linear in m, so the trajectories of a block lie
    within a few table intervals, and a step reads a row or two per block (broadcast over the block) instead
    of gathering one 16 n-number row per trajectory, which is what bounds the gather kernel on a CPU. The
    block axis is contiguous. totals: as ``path_summary``'s.

    Without ``anchored`` (the "window" kernel: sweeps, exhaustive searches, exact methods): when every block's
    rows j_lo, j_lo + 1 cover all of its trajectories, the step picks each trajectory's coefficients from the
    two rows by one select each, the gather kernel's values bit for bit; otherwise (an unsorted or sparse
    population) that step gathers a row per trajectory: the answer never depends on the order, only the speed
    does. A step where at most ``spare`` blocks span two rows reads one row per block with no select (the row
    the two-row step would pick for every trajectory of such a block) and evaluates the blocks that span two
    again as the two-row step does, in a compacted batch of ``spare`` (blocks of 64 on route 1's exhaustive
    grid at step 1e-6 span at most 0.03 rows; at most 2 of a pass's 64 span two at any sample): 1.16x the
    two-row step's speed for 0.5 s more compile (route 1, 4,096 trajectories, one device), the same bits. tau
    and qd are one joint-major array [2 n, nb, b] per step, materialised by an optimisation barrier as in the
    gather kernel.

    anchored (the "sorted" kernel: large random populations, sorted): a block within two intervals at a
    sample evaluates all of its trajectories with the cubic of its lowest interval j_lo, read once and
    broadcast, at t = x - j_lo in [0, 2): in [0, 1) the gather kernel's value bit for bit (its row and local
    coordinate), in [1, 2) that cubic continued over the next interval instead of the next interval's own, so
    no select. Its error bound there is the Hermite remainder |f^(4)| h^4 t^2 (t - 1)^2 / 4!, at most 1/6 of
    |f^(4)| h^4 against 1/384 within the interval: on route 2's 4,097-node tables the energy, work and peaks
    stay within 2e-13 relative of the gather kernel's (measured on 10,000 random trajectories: the energy
    2.2e-14, the electrical energy 4.9e-14, the max torque ratio 1.6e-13, the work 2.2e-14 of the energy). A block
    that spans more than two intervals at a sample takes the gather kernel's values there (a step where some
    block does computes both and picks per block), so a trajectory's values depend on its block alone: on the
    population and the block size, not on the passes, the other blocks or the device count. The 96
    per-trajectory selects of the two-row step were over a third of its time: route 2, one device, 5,000 of
    a sorted random 10,000 (a device's share), blocks of 16: 129-139 -> 81-88 ms. tau and qd are one array
    [nb, b] per joint, each the output of the step's conditional, so that each is computed once by a loop of
    its own (1.3x faster there than one stacked array).
    """
    batch_shape = shape.shape
    m_flat, tf_flat = shape.reshape(-1), tf.reshape(-1)
    count = m_flat.shape[0]
    m_b, tf_b = in_blocks(block, m_flat, tf_flat)
    n_blocks = m_b.shape[0]
    n = tables.q.shape[1]
    drives = robot.has_drives
    dtype = m_b.dtype
    u, weight, terms = _scan_inputs(samples, profile, dtype)
    length = tables.length
    sd_scale = length / tf_b
    sdd_scale = sd_scale / tf_b

    spare = 0 if anchored else -(-n_blocks // SPARE_PER)

    def tau_qd(f, sd, sdd):
        """(tau, qd), tuples of n arrays [nb, b]: tau (drive torque with drives) and qd from f(k), table
        function k."""
        qd = [f(k) * sd for k in range(n)]
        if drives:
            sign = jnp.moveaxis(coulomb_sign(robot, jnp.stack(qd, axis=-1)), -1, 0)
            tau = [torques_of(f(n + k), f(2 * n + k), f(3 * n + k), sdd, sd * sd, c=f(4 * n + k), sd=sd,
                              coulomb=robot.coulomb[k] * sign[k]) for k in range(n)]
        else:
            tau = [torques_of(f(n + k), f(2 * n + k), f(3 * n + k), sdd, sd * sd) for k in range(n)]
        return tuple(tau), tuple(qd)

    def body(carry, xs):
        tmax, smax, acc = carry
        u_i, w_i, term_i = xs
        sig, dsig, ddsig = _profile_at(profile, term_i, u_i, m_b)
        view = _window_view(tables, sig)
        sd = sd_scale * dsig
        sdd = sdd_scale * ddsig

        def single(_):
            out = jnp.stack(sum(tau_qd(_one_row(tables.coeffs, view.j_lo, view.t), sd, sdd), ()))
            # the blocks that span two rows (at most ``spare``; the slots left over name block 0, whose two-row
            # values are its one-row values bit for bit) evaluated again as the window branch does
            idx = jnp.nonzero(view.split, size=spare, fill_value=0)[0]
            fix = tau_qd(_two_rows(tables.coeffs, view.j[idx], view.j_lo[idx], view.t[idx]), sd[idx], sdd[idx])
            return out.at[:, idx].set(jnp.stack(sum(fix, ())), unique_indices=False)

        def anchor(_):  # every block within two rows: the cubic of its lowest row, continued over the next
            return tau_qd(_one_row(tables.coeffs, view.j_lo, view.t_lo), sd, sdd)

        def gather(_):  # the gather kernel's row-major arithmetic (the same bits as the window branch)
            tau, qd = row_torques(robot, interpolate(tables, length * sig), sd[..., None], sdd[..., None])
            if spare:
                return jnp.moveaxis(jnp.concatenate([tau, qd], axis=-1), -1, 0)
            return tuple(tau[..., k] for k in range(n)), tuple(qd[..., k] for k in range(n))

        def mixed(_):  # some block spans more than two rows: those blocks' values from the gather, per block
            wide = view.wide[:, None]
            return jax.tree_util.tree_map(lambda a, g: jnp.where(wide, g, a), anchor(_), gather(_))

        if spare:  # one array [2 n, nb, b], materialised by an optimisation barrier
            both = jax.lax.cond(view.fits & (jnp.sum(view.split) <= spare), single, gather, None)
            both = jax.lax.optimization_barrier(both)
            tau, qd = both[:n], both[n:]
        else:
            # one array [nb, b] per joint: the conditional's outputs are buffers, so each is computed once, by
            # a loop of its own, and the accumulators below read them. (A stacked [2 n, nb, b] output was one
            # loop over a concatenation: 1.3x slower on sorted random populations; the one-row branch above
            # is 1.6x slower with one array per joint.)
            tau, qd = jax.lax.cond(view.fits, anchor, mixed, None)
        if acc:
            integrand = _sample_powers(robot, tau, qd, joint_axis=0)
            acc = {k: acc[k] + w_i * integrand[k] for k in acc}
        peak = lambda carry, x: jax.tree_util.tree_map(lambda c, v: jnp.maximum(c, jnp.abs(v)), carry, x)
        return (peak(tmax, tau), peak(smax, qd), acc), None

    zeros_n = jnp.zeros((n,) + m_b.shape, dtype) if spare else tuple(jnp.zeros(m_b.shape, dtype) for _ in range(n))
    acc = {k: jnp.zeros(m_b.shape, dtype) for k in totals}
    (tmax, smax, acc), _ = jax.lax.scan(body, (zeros_n, zeros_n, acc), (u, weight, terms))
    flat = lambda a: a.reshape(-1)[:count].reshape(batch_shape)
    per_joint = lambda a: jnp.stack([flat(a[k]) for k in range(n)], axis=-1)
    return _totals_summary(robot, {k: flat(v) for k, v in acc.items()}, tf / (samples - 1), per_joint(tmax),
                           per_joint(smax), tables.reachable)


@functools.partial(jax.jit, static_argnames=("samples", "profile", "kernel"))
def tf_min(tables: PathTables, robot: Robot, shape, *, samples: int = DEFAULT_SAMPLES, profile: str = "octic",
           kernel: str = "gather"):
    """Smallest travel time meeting every torque and speed limit at the N samples: shape [...] -> tf [...] s.

    With x = 1 / tf^2 > 0, tau_i = A_i x + g_i at each sample, and |tau_i| <= tau_max_i reads
    -(tau_max + g) <= A x <= tau_max - g. Where |g_i| < tau_max_i both bounds are positive, so
      tf^2 >= A / (tau_max - g) if A > 0,  -A / (tau_max + g) if A < 0  (A = 0: no bound),
    and where |g_i| >= tau_max_i no tf works (+inf: gravity alone saturates the joint). Speed:
      tf^2 >= (q' L sigma')^2 / qd_max^2.
    tf_min is the square root of the largest bound over samples and joints (+inf when unreachable or not
    finite). At tf_min the evaluators' max ratio is 1 (the binding constraint active), above it <= 1.
    Piecewise smooth in shape (a max of smooth functions); differentiable almost everywhere.

    kernel: "gather" (any shapes) or "window" (sorted shapes, as the exact method's genome grid: the table
    rows read once per block of WINDOW_BLOCK as in ``path_summary``; the same values, the same arithmetic).
    A robot with drives takes its own (gather) path either way.
    """
    shape = _as_population(tables, shape)
    if robot.has_drives:
        return _tf_min_drives(tables, robot, shape, samples=samples, profile=profile)
    if kernel not in ("gather", "window"):
        raise ValueError(f"tf_min: kernel must be 'gather' or 'window', got {kernel!r}")
    dtype = shape.dtype
    if kernel == "window":
        bound = _tf_min_bound_window(tables, robot, shape, samples=samples, profile=profile)
    else:
        u, _, terms = _scan_inputs(samples, profile, dtype)

        def body(bound, xs):
            u_i, term_i = xs
            sig, dsig, ddsig = _profile_at(profile, term_i, u_i, shape)
            f = interpolate(tables, tables.length * sig)
            worst = _time_bounds(robot, f, dsig, ddsig, tables.length)
            for k in range(worst.shape[-1]):  # written out: a reduce here would be a separate (slower) kernel
                bound = jnp.maximum(bound, worst[..., k])
            return bound, None

        bound, _ = jax.lax.scan(body, jnp.zeros(shape.shape, dtype), (u, terms))
    ok = tables.reachable & ~jnp.isnan(bound)
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, bound, 1.0)), jnp.inf)


def _time_bounds(robot: Robot, f, dsig, ddsig, length):
    """Per joint at one sample, the lower bound on tf^2 of ``tf_min`` [..., n] from the interpolated rows f
    [..., 4 n] (q', a, b, g) and sigma', sigma'' [...]."""
    n = f.shape[-1] // 4
    col = lambda k: f[..., k * n:(k + 1) * n]
    ld, ldd = (length * dsig)[..., None], (length * ddsig)[..., None]
    return _joint_bounds(col(0), col(1), col(2), col(3), ld, ldd, robot.tau_max, robot.qd_max)


def _joint_bounds(qp, a, b, g, ld, ldd, tau_max, qd_max):
    """The bound of ``_time_bounds`` from q', a, b, g and L sigma', L sigma'' (broadcasting: one joint or all)."""
    big_a = torques_of(a, b, None, ldd, ld * ld)
    up, down = tau_max - g, tau_max + g
    inside = (up > 0) & (down > 0)
    # A > 0 binds against tau_max - g, A < 0 against tau_max + g: one division.
    room = jnp.where(inside, jnp.where(big_a > 0, up, down), 1.0)  # NaN-safe gradients
    torque = jnp.where(inside, jnp.abs(big_a) / room, jnp.inf)
    speed = jnp.square(qp * ld * (1.0 / qd_max))
    return jnp.maximum(torque, speed)


def _tf_min_bound_window(tables: PathTables, robot: Robot, shape, *, samples: int, profile: str):
    """The largest tf^2 bound over samples and joints of ``tf_min`` for sorted shapes [...]: the window
    kernel's layout (blocks of WINDOW_BLOCK, two rows per block and step, a gather where a block does not
    fit; ``_by_passes``), the same values as the gather loop."""
    run = lambda m: _tf_min_window_pass(tables, robot, m, samples=samples, profile=profile, block=WINDOW_BLOCK)
    return _by_passes(run, (shape.reshape(-1),), WINDOW_BLOCK).reshape(shape.shape)


def _tf_min_window_pass(tables: PathTables, robot: Robot, m_flat, *, samples: int, profile: str, block: int):
    """``_tf_min_bound_window`` for one pass, m_flat [count] sorted, in blocks of ``block`` (the batch padded
    by repeating its last trajectory)."""
    count = m_flat.shape[0]
    (m_b,) = in_blocks(block, m_flat)
    n = tables.q.shape[1]
    u, _, terms = _scan_inputs(samples, profile, m_b.dtype)
    length = tables.length

    def body(bound, xs):
        u_i, term_i = xs
        sig, dsig, ddsig = _profile_at(profile, term_i, u_i, m_b)
        fits, functions = _window_sample(tables, sig)

        def window(_):
            f = functions()
            ld, ldd = length * dsig, length * ddsig
            return jnp.stack([_joint_bounds(f(k), f(n + k), f(2 * n + k), f(3 * n + k), ld, ldd,
                                            robot.tau_max[k], robot.qd_max[k]) for k in range(n)])

        def gather(_):
            f = interpolate(tables, length * sig)
            return jnp.moveaxis(_time_bounds(robot, f, dsig, ddsig, length), -1, 0)

        worst = jax.lax.optimization_barrier(jax.lax.cond(fits, window, gather, None))
        for k in range(n):
            bound = jnp.maximum(bound, worst[k])
        return bound, None

    bound, _ = jax.lax.scan(body, jnp.zeros(m_b.shape, m_b.dtype), (u, terms))
    return bound.reshape(-1)[:count]


# x = 1 / tf passes of the fixed-point iteration of ``_tf_min_drives`` (2 when the binding constraint's feasible
# set is an interval, as on every route measured; each further pass steps down one gap of a non-interval set).
_TF_MIN_PASSES = 64
# A quadratic constraint h(x) <= 0 counts as met where h(x) <= _TF_MIN_TOL (|A| x^2 + |C| x + |D|): round-off
# at a computed root, ~1e-16 relative, is met; the evaluators' ratio there is 1 within ~1e-12.
_TF_MIN_TOL = 1e-12
_X_CAP = 1e6  # 1/s: tf >= 1 microsecond (only binds when no joint moves)


def largest_feasible(alpha, beta, gamma, x):
    """max {y in [0, x]: alpha y^2 + beta y + gamma <= 0} (element-wise; 0 where there is none).

    x itself where h(x) <= tol (see _TF_MIN_TOL), else the largest real root below x (h is continuous, so
    going down from x the first point with h <= 0 is a root), roots by the cancellation-free formula
    r1 = qq / alpha, r2 = gamma / qq, qq = -(beta + sign(beta) sqrt(beta^2 - 4 alpha gamma)) / 2."""
    hx = (alpha * x + beta) * x + gamma
    scale = (jnp.abs(alpha) * x + jnp.abs(beta)) * x + jnp.abs(gamma)
    met = hx <= _TF_MIN_TOL * scale
    disc = beta * beta - 4.0 * alpha * gamma
    sq = jnp.where(disc > 0, jnp.sqrt(jnp.where(disc > 0, disc, 1.0)), 0.0)  # NaN-free gradients
    qq = -0.5 * (beta + jnp.where(beta >= 0, sq, -sq))
    safe = lambda d: jnp.where(d == 0, 1.0, d)
    quad = alpha != 0
    r1 = jnp.where(quad & (disc >= 0), qq / safe(alpha), -1.0)
    r2 = jnp.where(disc >= 0, jnp.where(quad, gamma / safe(qq), -gamma / safe(beta)), -1.0)
    r2 = jnp.where((~quad & (beta == 0)) | (quad & (qq == 0)), jnp.where(quad & (gamma == 0), 0.0, -1.0), r2)
    below = lambda r: jnp.where((r >= 0) & (r <= x), r, -1.0)
    best = jnp.maximum(below(r1), below(r2))
    return jnp.where(met, x, jnp.maximum(best, 0.0))


def _nearest_root(alpha, beta, gamma, x):
    """The real root of alpha y^2 + beta y + gamma nearest to x (inf where none): the active constraint's
    root, through which tf_min is differentiated."""
    disc = beta * beta - 4.0 * alpha * gamma
    sq = jnp.where(disc > 0, jnp.sqrt(jnp.where(disc > 0, disc, 1.0)), 0.0)  # NaN-free gradients
    qq = -0.5 * (beta + jnp.where(beta >= 0, sq, -sq))
    safe = lambda d: jnp.where(d == 0, 1.0, d)
    quad = alpha != 0
    r1 = jnp.where(quad & (disc >= 0), qq / safe(alpha), jnp.inf)
    r2 = jnp.where((disc >= 0) & (qq != 0), jnp.where(quad, gamma / safe(qq), -gamma / safe(beta)), jnp.inf)
    r2 = jnp.where(~quad & (beta == 0), jnp.inf, r2)
    return jnp.where(jnp.abs(r1 - x) < jnp.abs(r2 - x), r1, r2)


def _drive_constraints(tables, robot, profile, term_i, u_i, shape):
    """At one sample, per joint: tau_d = A x^2 + C x + G with x = 1 / tf, and the speed |qd| = V x.

    A = a_d L sigma'' + b_d (L sigma')^2, C = c L sigma', G = g + f sign(q' sigma') (sign(q' s_dot) does not
    depend on tf > 0; the standstill threshold of ``trajax.drives.coulomb_sign`` is applied to the speed at
    tf = 1 s, which differs from the evaluators' only for speeds within a factor tf of 1e-12 qd_max: none
    but round-off), V = |q' L sigma'|; each [..., n]."""
    n = tables.q.shape[1]
    qp_, a_, b_, g_ = columns(n)
    length = tables.length
    sig, dsig, ddsig = _profile_at(profile, term_i, u_i, shape)
    f = interpolate(tables, length * sig)
    ld = (length * dsig)[..., None]
    big_a = torques_of(f[..., a_], f[..., b_], None, (length * ddsig)[..., None], ld * ld)
    big_c = f[..., drive_column(n)] * ld
    big_g = f[..., g_] + robot.coulomb * coulomb_sign(robot, f[..., qp_] * ld)  # the speed at tf = 1 s
    return big_a, big_c, big_g, jnp.abs(f[..., qp_] * ld)


def _tf_min_drives(tables: PathTables, robot: Robot, shape, *, samples: int, profile: str):
    """tf_min where the robot has drives: exact over the N samples, as 1 / x* with x* = sup F, F the set of
    x = 1 / tf > 0 meeting every constraint.

    Per sample and joint, tau_d = A x^2 + C x + G (``_drive_constraints``) and each limit is one quadratic
    inequality in x: A x^2 + C x + (G - tau_max) <= 0, -A x^2 - C x - (G + tau_max) <= 0, V x - qd_max <= 0.
    The set of one inequality is not always an interval (concave with two positive roots: feasible slow, not
    at a middle speed, feasible again faster, e.g. where viscous friction cancels an inertial torque), so
    neither is F, and F need not contain slow motions (tf -> inf) when gravity and friction alone exceed a
    limit. x* is the fixed point of x <- min_k P_k(x), P_k(x) = max {y <= x: constraint k holds at y}
    (``largest_feasible``, closed form), started at the speed bound (every x above it is infeasible): the
    iterates never pass below sup F (sup F lies in every F_k), decrease through right ends of components, and
    stop where every constraint holds, i.e. at sup F itself. tf_min = 1 / x* is therefore the smallest
    feasible tf even where the feasible set in tf is not an interval; it is checked, constraint by
    constraint, at the point returned (the fixed point's test). Slightly above tf_min is feasible again
    (inside the component), so the TF_MARGIN of ``trajax.exact`` applies unchanged. +inf where no x > 0 is
    feasible. Gradients (``polish``) flow through the active constraint's root at x*.
    """
    dtype = shape.dtype
    u, _, terms = _scan_inputs(samples, profile, dtype)
    tau_max, qd_max = robot.tau_max, robot.qd_max

    def speed_body(x, xs):
        _, _, _, v = _drive_constraints(tables, robot, profile, xs[1], xs[0], shape)
        bound = jnp.where(v > 0, qd_max / jnp.where(v > 0, v, 1.0), _X_CAP)
        return jnp.minimum(x, jnp.min(bound, axis=-1)), None

    x0, _ = jax.lax.scan(speed_body, jnp.full(shape.shape, _X_CAP, dtype), (u, terms))

    def step_body(x, xs):
        big_a, big_c, big_g, _ = _drive_constraints(tables, robot, profile, xs[1], xs[0], shape)
        xk = x[..., None]
        up = largest_feasible(big_a, big_c, big_g - tau_max, xk)
        down = largest_feasible(-big_a, -big_c, -(big_g + tau_max), xk)
        return jnp.minimum(x, jnp.min(jnp.minimum(up, down), axis=-1)), None

    def one_pass(x):
        new, _ = jax.lax.scan(step_body, x, (u, terms))
        return new

    def cond(state):
        x, prev, k = state
        return (k < _TF_MIN_PASSES) & jnp.any(x != prev)

    def loop(state):
        x, _, k = state
        return one_pass(x), x, k + 1

    x_start = jax.lax.stop_gradient(x0)
    x_star, _, _ = jax.lax.while_loop(cond, loop, (one_pass(x_start), x_start, jnp.asarray(1)))
    x_star = jax.lax.stop_gradient(x_star)

    # The active constraint's root at x* (differentiable in shape): the root nearest to x* over all.
    def root_body(carry, xs):
        best_d, best_r = carry
        big_a, big_c, big_g, v = _drive_constraints(tables, robot, profile, xs[1], xs[0], shape)
        xk = x_star[..., None]
        cands = (_nearest_root(big_a, big_c, big_g - tau_max, xk), _nearest_root(big_a, big_c, big_g + tau_max, xk),
                 jnp.where(v > 0, qd_max / jnp.where(v > 0, v, 1.0), jnp.inf))
        for r in cands:
            d = jnp.abs(r - xk)
            for k in range(r.shape[-1]):
                take = d[..., k] < best_d
                best_d = jnp.where(take, d[..., k], best_d)
                best_r = jnp.where(take, r[..., k], best_r)
        return (best_d, best_r), None

    init = (jnp.full(shape.shape, jnp.inf, dtype), x_star)
    (best_d, best_r), _ = jax.lax.scan(root_body, init, (u, terms))
    x = jnp.where(best_d <= 1e-9 * x_star, best_r, x_star)
    ok = tables.reachable & (x_star > 0) & jnp.isfinite(x)
    return jnp.where(ok, 1.0 / jnp.where(ok, x, 1.0), jnp.inf)


class PathTrajectory(NamedTuple):
    """One trajectory in full from the tables (N samples)."""

    t: jnp.ndarray  # [N] s
    s: jnp.ndarray  # [N] m
    qd: jnp.ndarray  # [N, 6] rad/s
    tau: jnp.ndarray  # [N, 6] N m (tau_d with drives)
    power: jnp.ndarray | None = None  # [N] W, bus power (trajax.drives)


@functools.partial(jax.jit, static_argnames=("samples", "profile"))
def path_trajectory(tables: PathTables, shape, tf, *, samples: int = DEFAULT_SAMPLES,
                    profile: str = "octic", robot: Robot | None = None) -> PathTrajectory:
    """Per-sample arrays of one trajectory (scalar shape, tf), vectorised over the samples. ``robot``: the
    robot the tables were built for, needed when it has drives (Coulomb term, bus power); None: no power."""
    dtype = tables.coeffs.dtype
    u = unit_samples(samples, dtype)
    prof = profile_fn(profile, u, jnp.asarray(shape, dtype))
    length = tables.length
    s = length * prof.sigma
    sd = (length * prof.dsigma / tf)[:, None]
    sdd = (length * prof.ddsigma / tf**2)[:, None]
    f = interpolate(tables, s)
    if robot is None:
        qp_, a_, b_, g_ = columns(tables.q.shape[1])
        qd, tau = f[:, qp_] * sd, torques_of(f[:, a_], f[:, b_], f[:, g_], sdd, sd * sd)
    else:
        tau, qd = row_torques(robot, f, sd, sdd)
    power = None if robot is None else bus_power(robot, tau, qd)
    return PathTrajectory(u * tf, s, qd, tau, power)


@dataclasses.dataclass(frozen=True)
class PathEvaluator:
    """A population evaluator on prebuilt tables: ``evaluator(shape [B], tf [B]) -> Summary [B]`` (shape: the
    profile's shape parameter, index_m for the octic)."""

    tables: PathTables
    robot: Robot
    samples: int = DEFAULT_SAMPLES
    profile: str = "octic"
    kernel: str = "gather"  # ``path_summary``'s kernel: "window" for sorted populations

    def __call__(self, shape, tf) -> Summary:
        return path_summary(self.tables, self.robot, shape, tf, samples=self.samples, profile=self.profile,
                            kernel=self.kernel)

    def tf_min(self, shape):
        """``tf_min`` on these tables: shape [...] -> [...] s."""
        return tf_min(self.tables, self.robot, shape, samples=self.samples, profile=self.profile)

    def trajectory(self, shape, tf) -> PathTrajectory:
        return path_trajectory(self.tables, shape, tf, samples=self.samples, profile=self.profile,
                               robot=self.robot)


def make_path_evaluator(robot: Robot, path, *, samples: int = DEFAULT_SAMPLES, profile: str = "octic",
                        grid: int = DEFAULT_GRID) -> PathEvaluator:
    """Build the joint path's tables once and return the population evaluator on them."""
    require_float64("make_path_evaluator")
    return PathEvaluator(build_tables(robot, path, grid=grid), robot, samples, profile)
