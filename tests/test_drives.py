"""The drive model (issue 10): robot-file drive tables, the drive torques and electrical energy in both
evaluators, the energy identity, monotonicity, tf_min with drives, the electrical objective and the command
line's errors. One drive robot (the thesis arm with drives) and N = 201 samples throughout, so that every
program compiles once for the module."""
import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trajax.compiled import trajectory_breakdown
from trajax.drives import coulomb_sign
from trajax.errors import ModelError
from trajax.evaluators.direct import evaluate_jit
from trajax.evaluators.path_tables import (DEFAULT_GRID, build_tables, largest_feasible, path_summary,
                                           path_trajectory, tf_min)
from trajax.objectives import energy_terms
from trajax.optimisers.trajectory_ga import OBJECTIVES
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN, octic
from trajax.robot import with_drives
from trajax.parsers import robot_from_dict
from trajax.run import main

N_FULL = 1001  # samples everywhere (evaluate_jit's reference count in the suite: one drive program for all)
BATCH = 16
PUBLISHED = {1: 10.284188916386968, 2: 16.83544762482628, 3: 31.647855515218392}
# Drive data for the thesis arm (PUMA-class: ratios of the PUMA 560; friction and rotor inertia sized to each
# joint's torque limit). Any positive numbers would do for the identities below.
DRIVES = dict(gear_ratio=[62.6, 107.8, 53.7, 76.0, 71.9, 76.7],
              rotor_inertia=[4.1e-5, 2.7e-5, 1.6e-5, 4.4e-7, 1.8e-6, 5.0e-7],
              viscous=[1.19, 1.27, 0.31, 5.4e-3, 2.3e-2, 3.2e-3], coulomb=[5.3, 1.4, 0.50, 1.4e-2, 4.7e-2, 8.3e-3],
              resistance=[0.43, 0.28, 0.16, 0.088, 0.37, 0.10], torque_constant=[0.045, 0.030, 0.017, 1e-3, 4e-3, 1e-3],
              regen_efficiency=0.5)


@pytest.fixture(scope="module")
def drive_robot(robot):
    return with_drives(robot, **DRIVES)


@pytest.fixture(scope="module")
def drive_tables(drive_robot, paths):
    return {n: build_tables(drive_robot, paths[n], grid=DEFAULT_GRID) for n in (1, 3)}


def _pairs(seed, count=BATCH, tf=(0.6, 2.0)):
    rng = np.random.default_rng(seed)
    return rng.uniform(INDEX_M_MIN, INDEX_M_MAX, count), rng.uniform(*tf, count)


# ----------------------------------------------------------------------------------------------------------
# Robot files
# ----------------------------------------------------------------------------------------------------------

def _robot_dict(drive2=None, **top):
    joint = dict(alpha_deg=0.0, a=0.1, d=0.0, tau_max=10.0, qd_max=5.0, mass=1.0, com=[0.05, 0.0, 0.0],
                 inertia=[[1e-3, 0, 0], [0, 1e-3, 0], [0, 0, 1e-3]])
    joints = [dict(joint), dict(joint)]
    if drive2 is not None:
        joints[1]["drive"] = drive2
    return dict(name="two", convention="modified-dh", gravity=[0, 0, -9.81], base_xyz=[0, 0, 0], joints=joints,
                **top)


def test_drive_tables_parse_with_defaults():
    plain = robot_from_dict(_robot_dict())
    assert not plain.has_drives and float(plain.regen_efficiency) == 0.0
    np.testing.assert_array_equal(plain.gear_ratio, [1.0, 1.0])
    np.testing.assert_array_equal(plain.coulomb, [0.0, 0.0])
    r = robot_from_dict(_robot_dict(dict(gear_ratio=50, rotor_inertia=1e-4, viscous=0.5, coulomb=2.0,
                                         resistance=1.5, torque_constant=0.2), regen_efficiency=0.7))
    assert r.has_drives and float(r.regen_efficiency) == 0.7
    np.testing.assert_array_equal(r.gear_ratio, [1.0, 50.0])
    np.testing.assert_array_equal(r.resistance, [0.0, 1.5])
    np.testing.assert_array_equal(r.torque_constant, [1.0, 0.2])
    # N and k_t alone change no torque and no energy: still the rigid-body model
    assert not robot_from_dict(_robot_dict(dict(gear_ratio=50, torque_constant=0.3))).has_drives


@pytest.mark.parametrize("drive, top, message", [
    (dict(gear_ratio=0.0), {}, "joint 2: drive.gear_ratio: must be > 0"),
    (dict(rotor_inertia=-1e-4), {}, "joint 2: drive.rotor_inertia: must be >= 0"),
    (dict(viscous=-0.1), {}, "joint 2: drive.viscous: must be >= 0"),
    (dict(coulomb=-1), {}, "joint 2: drive.coulomb: must be >= 0"),
    (dict(resistance=-1, torque_constant=0.1), {}, "joint 2: drive.resistance: must be >= 0"),
    (dict(torque_constant=0.0), {}, "joint 2: drive.torque_constant: must be > 0"),
    (dict(resistance=1.0), {}, "joint 2: drive.torque_constant: required when drive.resistance > 0"),
    (dict(viscous=float("nan")), {}, "joint 2: drive.viscous: must be finite"),
    (dict(coulomb="high"), {}, "joint 2: drive.coulomb: expected a number"),
    (dict(friction=1.0), {}, "joint 2: drive: unknown key 'friction'"),
    ([1, 2], {}, "joint 2: drive: expected a table"),
    (None, {"regen_efficiency": 1.5}, "regen_efficiency: must be in [0, 1]"),
])
def test_bad_drive_values_name_joint_and_key(drive, top, message):
    with pytest.raises(ModelError) as exc:
        robot_from_dict(_robot_dict(drive, **top))
    assert message in str(exc.value)


def test_bad_drive_value_exits_2_with_one_line(tmp_path, capsys):
    from trajax.parsers import BUILTIN_DIR

    parts = (BUILTIN_DIR / "thesis.toml").read_text().split("[[joints]]")
    parts[2] = parts[2].rstrip("\n") + "\n[joints.drive]\nviscous = -0.5\n\n"
    (tmp_path / "arm.toml").write_text("[[joints]]".join(parts))
    cfg = tmp_path / "run.toml"
    cfg.write_text('[robot]\nmodel = "arm.toml"\n[trajectory]\nsamples = 51\n[objective]\nkind = "evaluate"\n')
    out = tmp_path / "out"
    assert main([str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "robot.model" in err and "joint 2: drive.viscous: must be >= 0" in err, err
    assert not out.exists()


# ----------------------------------------------------------------------------------------------------------
# Evaluators
# ----------------------------------------------------------------------------------------------------------

def test_zero_drive_terms_reproduce_the_published_energies(robot, paths):
    """The drive arithmetic itself with every parameter at its default (has_drives forced on): eq. 5.2 as
    published to 1e-12, and E_elec equal to the rigid-body model's."""
    forced = dataclasses.replace(robot, has_drives=True)
    for n, value in PUBLISHED.items():
        e = evaluate_jit(forced, paths[n], 1.8, 1.0, samples=N_FULL)
        plain = evaluate_jit(robot, paths[n], 1.8, 1.0, samples=N_FULL)
        assert float(e.summary.energy) == pytest.approx(value, rel=1e-12, abs=0)
        assert float(e.summary.energy_electrical) == pytest.approx(float(plain.summary.energy_electrical), rel=1e-12)


@pytest.mark.parametrize("number", [1, 3])
def test_path_evaluator_matches_direct_with_drives(drive_robot, paths, drive_tables, number):
    m, tf = _pairs(number)
    path = path_summary(drive_tables[number], drive_robot, jnp.asarray(m), jnp.asarray(tf), samples=N_FULL)
    for k in range(3):  # the direct evaluator's one-trajectory program (shared by every test here)
        direct = evaluate_jit(drive_robot, paths[number], m[k], tf[k], samples=N_FULL).summary
        for field in ("energy", "energy_electrical", "work", "max_torque_ratio", "max_speed_ratio"):
            assert float(getattr(path, field)[k]) == pytest.approx(float(getattr(direct, field)), rel=1e-9), field
        assert int(path.max_torque_joint[k]) == int(direct.max_torque_joint)
    assert bool(np.all(path.ok))
    # within 1e-12 of the gather kernel: the window kernel on these random pairs (its gather fallback) and on
    # a sorted grid (its window branch); the gather kernel 16 samples per step (a GA population's tile: its
    # padding repeats the last sample, where the holding copper loss is not 0, with weight 0); the
    # sorted-population kernel (blocks of 4, the anchored step at some samples, the per-block fallback at
    # others, one array per joint) on them and on a grid whose blocks span up to 1.5 rows
    sorted_m, spread_m = (jnp.asarray(1.7 + step * np.arange(BATCH)) for step in (1e-5, 1e-3))
    for mm, options in ((jnp.asarray(m), {"kernel": "window"}), (sorted_m, {"kernel": "window"}),
                        (jnp.asarray(m), {"kernel": "sorted"}), (spread_m, {"kernel": "sorted"}),
                        (jnp.asarray(m), {"tile": 16})):
        want = path_summary(drive_tables[number], drive_robot, mm, jnp.asarray(tf), samples=N_FULL)
        got = path_summary(drive_tables[number], drive_robot, mm, jnp.asarray(tf), samples=N_FULL, **options)
        for field in ("energy", "energy_electrical", "work", "max_torque_ratio", "max_speed_ratio"):
            np.testing.assert_allclose(np.asarray(getattr(got, field)), np.asarray(getattr(want, field)),
                                       rtol=1e-12, atol=0, err_msg=field)
        np.testing.assert_array_equal(np.asarray(got.feasible), np.asarray(want.feasible))
    # per sample: tau_d and the bus power
    full = evaluate_jit(drive_robot, paths[number], m[0], tf[0], samples=N_FULL)
    traj = path_trajectory(drive_tables[number], m[0], tf[0], samples=N_FULL, robot=drive_robot)
    scale = float(np.max(np.abs(full.tau)))
    np.testing.assert_allclose(traj.tau, full.tau, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(traj.power, full.power, rtol=0, atol=1e-9 * float(np.max(np.abs(full.power))))
    # the drive terms are really there: tau_d differs from the rigid-body torque by the drive terms
    rigid = evaluate_jit(dataclasses.replace(drive_robot, has_drives=False), paths[number], m[0], tf[0],
                         samples=N_FULL)
    extra = (drive_robot.gear_ratio**2 * drive_robot.rotor_inertia * full.qdd + drive_robot.viscous * full.qd
             + drive_robot.coulomb * coulomb_sign(drive_robot, full.qd))
    np.testing.assert_allclose(full.tau - rigid.tau, extra, rtol=0, atol=1e-12 * scale)
    assert float(np.max(np.abs(extra))) > 0.05 * scale


def test_energy_identity_rest_to_rest(drive_robot, paths):
    """eta = 1, rest to rest: E_elec = dPE + friction + copper (the link and rotor kinetic energies return to
    0), to 1e-9 relative (the trapezoid rule's error: ~5e-10 at 201 samples, ~1e-12 at 1001); with eta < 1
    the difference is what the resistor burnt."""
    full = with_drives(drive_robot, regen_efficiency=1.0)
    half = with_drives(drive_robot, regen_efficiency=0.5)
    returned = []
    for n, (m, tf) in ((1, (1.8, 1.0)), (3, (1.6, 1.4))):
        e = evaluate_jit(full, paths[n], m, tf, samples=N_FULL)
        b = trajectory_breakdown(full, e.q, e.qd, e.tau, tf / (N_FULL - 1))
        assert abs(float(b.delta_ke)) < 1e-20
        rhs = float(b.delta_pe + b.friction + b.copper)
        assert float(b.electrical) == pytest.approx(rhs, rel=1e-9)
        assert float(e.summary.energy_electrical) == pytest.approx(float(b.electrical), rel=1e-12)
        assert float(b.copper) > 0 and float(b.friction) > 0
        returned.append(float(b.returned))
        e_half = evaluate_jit(half, paths[n], m, tf, samples=N_FULL)
        b_half = trajectory_breakdown(half, e_half.q, e_half.qd, e_half.tau, tf / (N_FULL - 1))
        assert float(b_half.electrical) == pytest.approx(rhs + float(b_half.resistor), rel=1e-9)
        assert float(b_half.resistor) == pytest.approx(0.5 * float(b.returned), rel=1e-12)
    assert max(returned) > 0  # some braking energy came back


def test_electrical_energy_monotone_in_the_drive_parameters(drive_robot, paths, drive_tables):
    """Properties on random trajectories and random increases: E_elec rises with R (always), with b and f
    (without copper losses: with R > 0 extra friction can lower the braking current, so E_elec need not
    rise) and falls as eta rises."""
    rng = np.random.default_rng(7)
    m, tf = _pairs(11)
    base = with_drives(drive_robot, resistance=0.0)
    elec = lambda r: np.asarray(path_summary(build_tables(r, paths[1], grid=DEFAULT_GRID), r, jnp.asarray(m),
                                             jnp.asarray(tf), samples=N_FULL).energy_electrical)
    e0 = elec(base)
    for key in ("viscous", "coulomb"):
        bigger = with_drives(base, **{key: np.asarray(getattr(base, key)) * rng.uniform(1.2, 3.0, 6)})
        assert np.all(elec(bigger) > e0), key
    e_r = elec(drive_robot)
    e_r2 = elec(with_drives(drive_robot, resistance=np.asarray(drive_robot.resistance) * rng.uniform(1.2, 3.0, 6)))
    assert np.all(e_r > e0) and np.all(e_r2 > e_r)
    etas = [0.0, 0.3, 0.8, 1.0]
    values = np.stack([elec(with_drives(drive_robot, regen_efficiency=eta)) for eta in etas])
    steps = np.diff(values, axis=0)
    assert np.all(steps <= 0) and np.any(steps < 0)  # strictly where braking returns energy


# ----------------------------------------------------------------------------------------------------------
# tf_min with drives
# ----------------------------------------------------------------------------------------------------------

def test_sdot_is_nonnegative_over_the_whole_index_m_range():
    """sigma'(u) = u^2 (1 - u)^2 p(u), p = 210 - 96 m - (840 - 448 m) u (1 - u) >= 0 for every index_m in
    [35/24, 35/16] (p is linear in v = u (1 - u) in [0, 1/4]: 210 - 96 m >= 0 at v = 0 iff m <= 35/16, 16 m at
    v = 1/4), so s_dot >= 0 over the whole range; just above 35/16, s_dot < 0 near the ends. Dense grid of
    both against the profile as evaluated (its sigma'(1) is round-off, ~3e-13, not 0)."""
    u = np.linspace(0.0, 1.0, 2001)
    v = u * (1.0 - u)
    for m in np.linspace(INDEX_M_MIN, INDEX_M_MAX, 65):
        ds = np.asarray(octic(jnp.asarray(u), m).dsigma)
        p = 210.0 - 96.0 * m - (840.0 - 448.0 * m) * v
        np.testing.assert_allclose(ds, u**2 * (1 - u) ** 2 * p, rtol=0, atol=1e-12)
        assert p.min() >= -1e-12 and ds[1:-1].min() > 0.0 and ds.min() >= -1e-12, m
    beyond = np.asarray(octic(jnp.asarray(u), INDEX_M_MAX + 0.01).dsigma)
    assert beyond[1:-1].min() < 0.0


def test_largest_feasible_against_brute_force():
    """max {y in [0, x]: A y^2 + C y + D <= 0} in closed form against a dense grid, on random quadratics
    (convex, concave with two positive roots: a feasible set that is not an interval, linear)."""
    rng = np.random.default_rng(3)
    k = 200
    a = rng.normal(size=k) * np.where(rng.random(k) < 0.1, 0.0, 1.0)
    c, d = rng.normal(size=k) * 3, rng.normal(size=k)
    x = rng.uniform(0.5, 5.0, k)
    got = np.asarray(largest_feasible(jnp.asarray(a), jnp.asarray(c), jnp.asarray(d), jnp.asarray(x)))
    y = np.linspace(0.0, 1.0, 50001)[None, :] * x[:, None]
    ok = (a[:, None] * y + c[:, None]) * y + d[:, None] <= 0
    want = np.where(ok.any(axis=1), np.max(np.where(ok, y, -1.0), axis=1), 0.0)
    np.testing.assert_allclose(got, want, atol=3e-5 * x.max())
    gaps = np.sum(np.diff(ok.astype(int), axis=1) == 1, axis=1)
    assert np.any(gaps > 0)  # some sets are not intervals (infeasible, then feasible again)


def test_tf_min_with_drives_against_dense_bisection(drive_robot, drive_tables):
    m = jnp.asarray(np.linspace(INDEX_M_MIN, INDEX_M_MAX, BATCH))
    t_min = np.asarray(tf_min(drive_tables[1], drive_robot, m, samples=N_FULL))
    assert np.all(np.isfinite(t_min))
    feasible = lambda mm, tf: np.asarray(path_summary(drive_tables[1], drive_robot, jnp.asarray(mm), jnp.asarray(tf),
                                                      samples=N_FULL).feasible)
    # dense: nothing below tf_min is feasible, everything above on this grid is (one batch shape throughout)
    grid = np.geomspace(0.3, 3.0, 64)
    ok = np.stack([feasible(m, t_min * g) for g in grid], axis=1)
    np.testing.assert_array_equal(ok, np.broadcast_to(grid >= 1.0, ok.shape))
    # bisection of the evaluator's feasibility to 1e-12
    lo, hi = t_min * 0.5, t_min * 2.0
    for _ in range(45):
        mid = 0.5 * (lo + hi)
        f = feasible(m, mid)
        hi, lo = np.where(f, mid, hi), np.where(f, lo, mid)
    np.testing.assert_allclose(t_min, hi, rtol=1e-9)
    s = path_summary(drive_tables[1], drive_robot, m, jnp.asarray(t_min), samples=N_FULL)
    np.testing.assert_allclose(np.maximum(s.max_torque_ratio, s.max_speed_ratio), 1.0, atol=1e-9)
    # differentiable (polish): the gradient matches a central difference
    g = float(jax.grad(lambda x: tf_min(drive_tables[1], drive_robot, x, samples=N_FULL)[0])(m[5:6])[0])
    h = 1e-6
    fd = float(tf_min(drive_tables[1], drive_robot, m.at[5].add(h), samples=N_FULL)[5]
               - tf_min(drive_tables[1], drive_robot, m.at[5].add(-h), samples=N_FULL)[5]) / (2 * h)
    assert g == pytest.approx(fd, rel=1e-4, abs=1e-6)


# ----------------------------------------------------------------------------------------------------------
# Objectives and the command line
# ----------------------------------------------------------------------------------------------------------

def test_objectives_select_the_energy_model(drive_robot, drive_tables):
    m, tf = _pairs(5)
    s = path_summary(drive_tables[1], drive_robot, jnp.asarray(m), jnp.asarray(tf), samples=N_FULL)
    np.testing.assert_array_equal(energy_terms(s, "electrical")[0], np.where(s.ok, s.energy_electrical, np.inf))
    np.testing.assert_array_equal(energy_terms(s)[0], np.where(s.ok, s.energy, np.inf))
    fake = lambda mm, tt: s
    obj, _ = OBJECTIVES["energy_electrical"](fake)(jnp.asarray(m), 1.0)
    np.testing.assert_array_equal(obj, s.energy_electrical)
    assert not np.allclose(s.energy, s.energy_electrical)


def test_evaluate_run_reports_both_energies_and_the_breakdown(tmp_path, drive_robot, paths):
    from trajax.parsers import BUILTIN_DIR

    text = (BUILTIN_DIR / "thesis.toml").read_text()
    parts = text.split("[[joints]]")
    for i in range(6):
        vals = {k: (v[i] if isinstance(v, list) else v) for k, v in DRIVES.items() if k != "regen_efficiency"}
        parts[i + 1] = parts[i + 1].rstrip("\n") + "\n[joints.drive]\n" + "".join(
            f"{k} = {v!r}\n" for k, v in vals.items()) + "\n"
    head = parts[0].replace('convention', f'regen_efficiency = {DRIVES["regen_efficiency"]}\nconvention', 1)
    (tmp_path / "arm.toml").write_text("[[joints]]".join([head] + parts[1:]))
    cfg = tmp_path / "run.toml"
    cfg.write_text('[robot]\nmodel = "arm.toml"\n[route]\nstart = [0.4, 0.0, 0.5]\nend = [0.15, 0.0, 0.5]\n'
                   'rpy_deg = [180.0, 0.0, 0.0]\n[trajectory]\nsamples = 1001\nindex_m = 1.8\ntf = 1.0\n'
                   '[objective]\nkind = "evaluate"\n')
    out = tmp_path / "out"
    assert main([str(cfg), "--out", str(out), "--no-animation"]) == 0
    result = json.loads((out / "result.json").read_text())
    e = evaluate_jit(drive_robot, paths[1], 1.8, 1.0, samples=N_FULL)
    assert result["energy_J"] == pytest.approx(float(e.summary.energy), rel=1e-12)
    assert result["energy_electrical_J"] == pytest.approx(float(e.summary.energy_electrical), rel=1e-12)
    b = result["energy_breakdown"]
    for key in ("electrical", "thesis", "delta_pe", "friction", "copper", "regenerated", "resistor"):
        assert math.isfinite(b[key])
    assert b["electrical"] == pytest.approx(result["energy_electrical_J"], rel=1e-12)
    assert "power.png" in result["files"] and (out / "power.png").stat().st_size > 0
    from tests.test_exports import read_trajectory

    cols = read_trajectory(out / "trajectory.csv")
    np.testing.assert_allclose(cols["tau1"], e.tau[:, 0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(cols["P_W"], e.power, rtol=1e-12, atol=1e-9)


def test_power_plot_shades_regeneration_and_stacks_the_breakdown():
    from trajax.app.plots import build_power

    t = np.linspace(0.0, 1.0, 101)
    p = 50.0 * np.sin(2 * np.pi * t)  # drawn, then fed back
    b = dict(electrical=20.0, thesis=30.0, delta_pe=-3.0, friction=12.0, copper=6.0, regenerated=8.0, resistor=5.0)
    fig = build_power(t, p, b, title="x")
    ax, bar = fig.axes[:2]
    gids = {c.get_gid() for c in ax.collections}
    assert {"drawn", "regeneration"} <= gids
    heights = {r.get_gid(): r.get_height() for r in bar.patches}
    assert heights == {"delta_pe": -3.0, "friction": 12.0, "copper": 6.0, "regenerated": 8.0, "resistor": 5.0}
    with pytest.raises(ValueError):
        build_power(t, p[:-1], b)


def test_power_plot_shows_no_regeneration_where_none_and_no_round_off_bars():
    """Power drawn throughout and a regeneration of round-off size (2.68e-16 J): no P < 0 shading, no bar
    for it; the energy drawn has a bar of its own. Without drives the figure names the mechanical power and
    no electrical energy."""
    from trajax.app.plots import build_power

    t = np.linspace(0.0, 1.0, 101)
    p = 50.0 * np.abs(np.sin(2 * np.pi * t))
    b = dict(electrical=20.0, thesis=30.0, drawn=20.0, returned=2.68e-16, delta_pe=2.0, friction=12.0, copper=6.0,
             regenerated=2.68e-16, resistor=0.0)
    fig = build_power(t, p, b)
    ax, bar = fig.axes[:2]
    assert {c.get_gid() for c in ax.collections} == {"drawn"}
    assert {r.get_gid(): r.get_height() for r in bar.patches} == {"drawn": 20.0, "delta_pe": 2.0, "friction": 12.0,
                                                                  "copper": 6.0}
    texts = " ".join(x.get_text() for a in fig.axes for x in [a.title, *a.texts]) + bar.get_title()
    assert "eq. 5.2" in texts and "thesis objective" in texts
    fig = build_power(t, -p, dict(thesis=3.0, drawn=0.0, returned=20.0, delta_pe=-20.0), drives=False)
    ax, bar = fig.axes[:2]
    assert {c.get_gid() for c in ax.collections} == {"returned"} and "mechanical" in ax.get_ylabel()
    assert "no electrical energy" in bar.get_title()
