"""Path-dynamics evaluator against the direct evaluator (IK + RNEA at every sample) and against identities."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trajax.compiled import path_points
from trajax.dynamics import kinetic_energy, potential_energy
from trajax.evaluators.direct import evaluate_jit
from trajax.evaluators.path_tables import DEFAULT_GRID, path_summary, tf_min
from trajax.evaluators.population import make_population_evaluator

# Requirements of the issue: energy within 1e-8 relative, ratios within 1e-9 absolute (N = 1001). The tables
# reach ~1e-13 at DEFAULT_GRID; the tolerances are the requirement itself.
ENERGY_RTOL = 1e-8
RATIO_ATOL = 1e-9
BATCH = 16  # one compiled population shape (the conftest's direct_summary pads to it too)
N_REFERENCE = 1001
N_FAST = 201
# robot, paths, tables (DEFAULT_GRID nodes, one set per route and session), path_evaluator: conftest.py


def _pairs(seed, count):
    rng = np.random.default_rng(seed)
    m = rng.uniform(35 / 24, 35 / 16, count)
    tf = rng.uniform(0.3, 1.5, count)
    return jnp.asarray(m), jnp.asarray(tf)


@pytest.mark.parametrize("number", [1, 2, 3])
def test_summary_matches_direct_at_1001_samples(robot, paths, tables, direct_summary, number):
    m, tf = _pairs(number, BATCH)  # 16 random (index_m, tf) per route; the report has 50 per route
    direct = direct_summary(robot, paths[number], m, tf, samples=N_REFERENCE)
    path = path_summary(tables[number], robot, m, tf, samples=N_REFERENCE)
    np.testing.assert_allclose(path.energy, direct.energy, rtol=ENERGY_RTOL)
    np.testing.assert_allclose(path.work, direct.work, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(path.max_torque_ratio, direct.max_torque_ratio, rtol=0, atol=RATIO_ATOL)
    np.testing.assert_allclose(path.max_speed_ratio, direct.max_speed_ratio, rtol=0, atol=RATIO_ATOL)
    np.testing.assert_array_equal(path.max_torque_joint, direct.max_torque_joint)
    np.testing.assert_array_equal(path.max_speed_joint, direct.max_speed_joint)
    np.testing.assert_array_equal(path.feasible, direct.feasible)
    assert bool(np.all(path.ok))


def test_per_sample_arrays_match_direct_on_singular_route(robot, paths, tables, path_evaluator):
    """Route 2 crosses the wrist singularity twice: q4 and the torques stay continuous and equal."""
    ev = path_evaluator(2, N_REFERENCE)
    assert tables[2].s.shape == (DEFAULT_GRID,)
    full = evaluate_jit(robot, paths[2], 1.8, 0.9, samples=N_REFERENCE)
    traj = ev.trajectory(1.8, 0.9)
    np.testing.assert_allclose(traj.s, full.s, atol=1e-15)
    np.testing.assert_allclose(traj.qd, full.qd, rtol=0, atol=1e-9 * float(np.max(np.abs(full.qd))))
    np.testing.assert_allclose(traj.tau, full.tau, rtol=0, atol=1e-10)


def _lagrange_rows(robot, q, q1, q2):
    """The table columns a, b, g at one point of a path from the Euler-Lagrange equations of the energies
    (``kinetic_energy`` and ``potential_energy``: forward kinematics alone, no RNEA): with L = KE - PE and the
    path at s_dot = 1, s_ddot = 0 (qd = q', qdd = q''), a = dKE/dqd (q, q') = M q', g = dPE/dq and
    b = tau - g = d/ds [dKE/dqd (q, q')] - dKE/dq (q, q') = M q'' + C q'."""
    momentum = lambda qq, v: jax.grad(kinetic_energy, argnums=2)(robot, qq, v)
    a, along = jax.jvp(momentum, (q, q1), (q1, q2))
    b = along - jax.grad(kinetic_energy, argnums=1)(robot, q, q1)
    return a, b, jax.grad(potential_energy, argnums=1)(robot, q)


_lagrange = jax.jit(jax.vmap(_lagrange_rows, in_axes=(None, 0, 0, 0)))


def test_tables_hold_the_lagrangian_dynamics_of_the_path(robot, paths, tables):
    """The node rows [q', a, b, g] of route 3's tables against an oracle that reads the joint path, not the
    tables: q' from the path itself, a, b and g from the Euler-Lagrange equations of the kinetic and potential
    energies (``_lagrange_rows``), at a few nodes."""
    tb = tables[3]
    j = np.array([0, 1000, 2048, 4096])
    pts = path_points(paths[3], np.asarray(tb.s)[j])  # the path's own program (the table build's): no compile
    a, b, g = (np.asarray(x) for x in _lagrange(robot, jnp.asarray(pts.q), jnp.asarray(pts.dq), jnp.asarray(pts.ddq)))
    nodes = np.asarray(tb.nodes)[j]
    np.testing.assert_allclose(nodes[:, 0:6], pts.dq, rtol=1e-12, atol=1e-13)
    for got, want, name in ((nodes[:, 6:12], a, "a"), (nodes[:, 12:18], b, "b"), (nodes[:, 18:24], g, "g")):
        # two formulations of the same dynamics: measured 3e-15 of each column's largest value
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * float(np.max(np.abs(want))), err_msg=name)
    assert float(np.max(np.abs(b))) > 1e-3 * float(np.max(np.abs(g)))  # the velocity terms are really there


@pytest.mark.parametrize("number", [1, 2])
def test_table_derivatives_against_finite_differences(tables, number):
    """Forward-mode df/ds at the nodes against central differences of the node values (h = L / 4096)."""
    tb = tables[number]
    nodes = np.asarray(tb.nodes)
    h = float(tb.s[1] - tb.s[0])
    f, df = nodes[:, :24], nodes[:, 24:]
    central = (f[2:] - f[:-2]) / (2 * h)
    scale = np.max(np.abs(df), axis=0)
    # O(h^2 f''') truncation: below 1e-4 of each column's range; 1e-9 absolute for the columns that vanish on a
    # planar route (their differences are rounding noise).
    assert np.all(np.abs(central - df[1:-1]) <= 1e-4 * scale + 1e-9)


def test_population_evaluator_path_branch(robot, paths, direct_summary):
    """The population evaluator with evaluator = "path" (its own tables, built from the joint path) against
    the direct evaluator (IK and RNEA at every sample, no tables): the requirement's tolerances."""
    fn = make_population_evaluator(robot, paths[1], samples=N_FAST, evaluator="path")
    m, tf = _pairs(7, BATCH)
    tf = 0.4 * tf  # 0.12 to 0.6 s: feasible and infeasible trajectories both
    got = fn(m, tf)
    want = direct_summary(robot, paths[1], m, tf, samples=N_FAST)
    np.testing.assert_allclose(got.energy, want.energy, rtol=ENERGY_RTOL)
    np.testing.assert_allclose(got.max_torque_ratio, want.max_torque_ratio, rtol=0, atol=RATIO_ATOL)
    np.testing.assert_allclose(got.max_speed_ratio, want.max_speed_ratio, rtol=0, atol=RATIO_ATOL)
    ratio = np.maximum(want.max_torque_ratio, want.max_speed_ratio)
    decided = np.abs(ratio - 1.0) > RATIO_ATOL  # feasibility within the tolerance of the bound is a coin toss
    assert decided.sum() >= BATCH - 1 and 0 < want.feasible.sum() < BATCH  # both answers occur
    np.testing.assert_array_equal(np.asarray(got.feasible)[decided], np.asarray(want.feasible)[decided])


def test_other_profiles_and_scalar_batch(robot, tables, path_evaluator):
    """Non-octic profiles go through the generic profile path (checked against the per-sample arrays and the
    trapezoid rule); a () batch works and is differentiable."""
    m, tf = _pairs(3, BATCH)
    cruise = 1.2 + 0.6 * (m - m.min()) / (m.max() - m.min())
    path = path_summary(tables[1], robot, cruise, tf, samples=N_FAST, profile="trapezoid")
    ev = path_evaluator(1, N_FAST, "trapezoid")
    traj = ev.trajectory(cruise[0], tf[0])
    power = np.sum(np.abs(np.asarray(traj.tau)) * np.abs(np.asarray(traj.qd)), axis=1)
    dt = float(tf[0]) / 200
    np.testing.assert_allclose(path.energy[0], dt * (power.sum() - 0.5 * (power[0] + power[-1])), rtol=1e-12)
    ratio = np.max(np.abs(np.asarray(traj.tau)) / np.asarray(robot.tau_max))
    np.testing.assert_allclose(path.max_torque_ratio[0], ratio, rtol=1e-13)
    one = path_summary(tables[1], robot, m[0], tf[0], samples=N_FAST)
    grad = jax.grad(lambda x: path_summary(tables[1], robot, x, tf[0], samples=N_FAST).energy)(m[0])
    assert one.energy.shape == () and np.isfinite(grad)


def test_tables_robot_keys_robots_of_one_joint_count_alike_with_the_same_values(robot, tables):
    """The searches hand ``tables_robot(robot)`` to the programs that read tables: the thesis arm (closed-form
    IK family, +z axes) and the UR5 (no IK family) then have one pytree structure (one compiled program), and
    the values are the robot's own (to KERNEL_RTOL: another program; a field the tables' programs read would
    move them by far more)."""
    from pathlib import Path

    from trajax.evaluators.path_tables import tables_robot
    from trajax.parsers import load_robot

    ur5 = load_robot(Path(__file__).resolve().parent / "data" / "ur5.urdf")
    assert (robot.ik_family, robot.z_axes) != (ur5.ik_family, ur5.z_axes)
    assert jax.tree_util.tree_structure(tables_robot(robot)) == jax.tree_util.tree_structure(tables_robot(ur5))
    m, tf = _pairs(7, BATCH)
    _summaries_close(path_summary(tables[1], tables_robot(robot), m, tf, samples=N_FAST),
                     path_summary(tables[1], robot, m, tf, samples=N_FAST), KERNEL_RTOL)
    np.testing.assert_allclose(tf_min(tables[1], tables_robot(robot), m, samples=N_FAST),
                               tf_min(tables[1], robot, m, samples=N_FAST), rtol=KERNEL_RTOL, atol=0)


def _summaries_equal(a, b):
    """Every field the same bits: only where they are promised (a block's values are its own)."""
    for field in a._fields:
        x, y = getattr(a, field), getattr(b, field)
        if x is not None:
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=field)


# Two kernels of the same arithmetic (another memory layout or another program): no common last bit is
# promised, so their floats are held to this; a wrong row, sample or sum is off by far more.
KERNEL_RTOL = 1e-12
SORTED_RTOL = 1e-12  # the sorted kernel against the gather kernel (measured: at most 1.6e-13 on route 2, 4,097 nodes)


def _summaries_close(got, want, rtol=SORTED_RTOL):
    """Floats to ``rtol`` (NaN where both are), every other field (joints, feasible, ok) the same."""
    for field in want._fields:
        x, y = getattr(got, field), getattr(want, field)
        if y is None:
            assert x is None, field
        elif np.asarray(y).dtype.kind == "f":
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=rtol, atol=0, err_msg=field)
        else:
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=field)


def test_window_kernel_matches_the_gather_kernel(robot, tables):
    """The sorted-population kernel (two table rows per block of WINDOW_BLOCK neighbours) gives the gather
    kernel's values (to KERNEL_RTOL; the same joints, feasibility and ok): on a sorted grid, where every
    block of every step is within two rows (checked) and the steps take each of its paths (checked: one row
    per block, one row per block with the blocks that span two evaluated again, and a gather where more
    blocks than the slots span two), and on a random population, where its steps fall back to a gather (with
    drives: tests/test_drives.py); so does tf_min's window kernel."""
    from trajax.evaluators.path_tables import SPARE_PER, WINDOW_BLOCK, _window_fits, octic_terms

    count = 4 * WINDOW_BLOCK
    grid = jnp.asarray(1.6 + 1e-5 * np.arange(count))  # sorted, as a sweep's or an exhaustive search's chunk
    tf = jnp.asarray(np.linspace(0.5, 1.4, count))
    terms = octic_terms(N_FAST)
    n_int = tables[2].coeffs.shape[0]
    spare, spanning = -(-4 // SPARE_PER), []
    for k in range(N_FAST):  # every step of this grid reads two rows per block
        x = (terms.sigma0[k] + grid * terms.sigma1[k]) * n_int
        j = jnp.clip(jnp.floor(x), 0, n_int - 1).astype(jnp.int32).reshape(-1, WINDOW_BLOCK)
        assert bool(_window_fits(j)[1]), k
        spanning.append(int(jnp.sum(jnp.max(j, axis=1) != jnp.min(j, axis=1))))
    spanning = np.asarray(spanning)
    assert (spanning == 0).any() and ((spanning > 0) & (spanning <= spare)).any() and (spanning > spare).any()
    m_random, tf_random = _pairs(11, count)
    x = (terms.sigma0[N_FAST // 4] + m_random * terms.sigma1[N_FAST // 4]) * n_int  # (sigma1(1/2) = 0)
    assert not bool(_window_fits(jnp.floor(x).astype(jnp.int32).reshape(-1, WINDOW_BLOCK))[1])
    for m, t in ((grid, tf), (m_random, tf_random)):
        want = path_summary(tables[2], robot, m, t, samples=N_FAST)
        _summaries_close(path_summary(tables[2], robot, m, t, samples=N_FAST, kernel="window"), want, KERNEL_RTOL)
        np.testing.assert_allclose(tf_min(tables[2], robot, m, samples=N_FAST, kernel="window"),
                                   tf_min(tables[2], robot, m, samples=N_FAST), rtol=KERNEL_RTOL, atol=0)
    with pytest.raises(ValueError, match="kernel"):
        path_summary(tables[2], robot, grid, tf, samples=N_FAST, kernel="scalar")


def test_sorted_kernel_blocks_are_their_own_and_near_the_gather_kernel(robot, tables):
    """kernel="sorted" (sort by index_m, blocks of sorted_block(B) neighbours in passes of at most WINDOW_PASS,
    the anchored step, results put back) on a random population longer than one pass whose steps take the
    anchored branch at some samples and the per-block fallback at others (checked: all but 40 of it in
    index_m [1.5, 2], blocks of a fraction of a row, the 40 in [2.02, 2.18]): in the caller's order, its
    totals and ratios within SORTED_RTOL of the gather kernel's, the same feasibility, ok and joints; a
    block's values are its own (the population's dense blocks alone, whose steps never fall back, give the
    same bits: what makes its values the same on any device count); blocks of one trajectory (one table row
    per block at every sample) give the gather kernel's values (KERNEL_RTOL); "auto" picks it from SORTED_MIN
    trajectories. (One population shape: two compiled programs.)"""
    from trajax.evaluators.path_tables import SORTED_MIN, WINDOW_PASS, _window_fits, octic_terms, sorted_block

    count = SORTED_MIN  # longer than one pass; "auto"'s program of this shape is tests/test_parallel.py's too
    assert count > WINDOW_PASS
    m, tf = _pairs(5, count)
    rng = np.random.default_rng(5)
    m = jnp.asarray(np.concatenate([rng.uniform(1.5, 2.0, count - 40), rng.uniform(2.02, 2.18, 40)]))[
        rng.permutation(count)]  # blocks of a quarter of a row in [1.5, 2], several rows wide above
    block = sorted_block(count)
    terms = octic_terms(N_FAST)
    n_int = tables[1].coeffs.shape[0]
    order = np.argsort(np.asarray(m), kind="stable")
    ordered = m[order]

    def steps_fit(part):  # [N_FAST]: every block of this part within two rows, sample by sample
        j = jnp.floor((terms.sigma0[:, None] + part * terms.sigma1[:, None]) * n_int).astype(jnp.int32)
        return np.asarray(jax.vmap(lambda jk: _window_fits(jk.reshape(-1, block))[1])(j))

    whole = count // block * block
    fits = steps_fit(ordered[:whole])
    assert fits.any() and not fits.all(), "the sorted population's steps do not take both branches"
    got = path_summary(tables[1], robot, m, tf, samples=N_FAST, kernel="sorted")
    want = path_summary(tables[1], robot, m, tf, samples=N_FAST)
    _summaries_close(got, want)
    # the dense part's blocks alone: the same bits, though every one of its steps takes the anchored branch
    dense = np.flatnonzero(np.asarray(ordered) <= 2.0)
    lo, hi = -(-dense[0] // block) * block, dense[-1] // block * block
    assert hi - lo > WINDOW_PASS // 2 and steps_fit(ordered[lo:hi]).all()
    # (padded to the population's shape by copies of its last trajectory: blocks of one trajectory, whose
    # values are the gather kernel's)
    part = np.concatenate([order[lo:hi], np.repeat(order[hi - 1], count - (hi - lo))])
    alone = path_summary(tables[1], robot, m[part], tf[part], samples=N_FAST, kernel="sorted")
    at = lambda summary, rows: jax.tree_util.tree_map(lambda a: a[rows], summary)
    _summaries_equal(at(alone, np.arange(hi - lo)), at(got, part[:hi - lo]))
    _summaries_close(at(alone, np.arange(hi - lo, count)), at(want, part[hi - lo:]), KERNEL_RTOL)
    traced = lambda kernel, b: str(jax.make_jaxpr(lambda x, y: path_summary(  # traced only: no compile
        tables[1], robot, x, y, samples=N_FAST, kernel=kernel))(jnp.full(b, 1.8), jnp.ones(b)))
    assert " sort[" in traced("auto", SORTED_MIN) and " sort[" not in traced("auto", SORTED_MIN - 1)


def test_summaries_of_some_totals_are_the_full_ones_without_the_others(robot, tables):
    """totals (an objective asks for the integrals it reads: the minimum-time GA's ratio none, the energy GA
    the energy) gives the full summary's ratios and kept totals (the window kernel's full summary, to
    KERNEL_RTOL; a sum skipped or mixed up is off by far more), its joints, feasibility and ok, the others
    None, for the gather kernel at one sample
    and tile samples per step and for the window kernel; a NaN in the tables still makes every trajectory
    that reads it not ok; names outside TOTALS are an error."""
    from trajax.evaluators.common import TOTALS

    m, tf = _pairs(13, BATCH)
    grid = jnp.sort(m)
    nan_row = tables[2]._replace(coeffs=tables[2].coeffs.at[tables[2].coeffs.shape[0] // 2].set(jnp.nan))
    cases = ((tables[2], m, (), dict(tile=1)), (tables[2], m, (), dict(tile=16)),
             (tables[2], grid, (), dict(kernel="window")), (nan_row, m, (), dict(tile=16)),
             (tables[2], m, ("energy",), dict(tile=16)), (nan_row, m, ("energy",), dict(tile=16)),
             (tables[2], grid, ("energy_electrical",), dict(kernel="window")))
    for t, mm, totals, kw in cases:
        some = path_summary(t, robot, mm, tf, samples=N_FAST, totals=totals, **kw)
        full = path_summary(t, robot, mm, tf, samples=N_FAST, kernel="window")  # every total
        for field in some._fields:
            if field in TOTALS and field not in totals:
                assert getattr(some, field) is None, (totals, kw, field)
                continue
            x, y = np.asarray(getattr(some, field)), np.asarray(getattr(full, field))
            if y.dtype.kind == "f":
                np.testing.assert_allclose(x, y, rtol=KERNEL_RTOL, atol=0, err_msg=f"{totals} {kw} {field}")
            else:
                np.testing.assert_array_equal(x, y, err_msg=f"{totals} {kw} {field}")
        assert bool(some.ok.all()) == (t is tables[2]) and bool(some.ok.any()) == (t is tables[2])
    with pytest.raises(ValueError, match="totals"):
        path_summary(tables[2], robot, m, tf, samples=N_FAST, totals=("power",))
