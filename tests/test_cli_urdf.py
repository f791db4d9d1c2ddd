"""The command line on robots a user brings: the UR5 from a URDF file (numerical IK on a Cartesian line with an
orientation change, and a joint-space move) and the 7-joint Panda (a joint-space move).

The experiments' UR5 configs (experiments/ur5_{line,joint}_{energy,time}.toml) run here, as written at the
sizes of tests/test_experiments.py (51 samples, small GAs), and their answers' files are checked; every other
kind runs on the UR5's joint move at 51 samples (the properties do not depend on the count). What ``trajectory.csv`` holds is
checked against oracles: the tool pose of each row against the route (fk of the IK's q), the torques against
``rnea`` of the row's q, qd, qdd, and the work of the torques against the change in potential energy (rest to
rest). Bad input (a missing tip link, a mimic joint, a zero effort limit, an unreachable seed, a route through
the UR5's wrist singularity) is one line and exit status 2, with nothing written.
"""
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trajax.dynamics import potential_energy, rnea
from trajax.parsers import builtin_robot, load_robot
from trajax.route import make_route, orientation, point
from trajax.run import main

from tests.test_experiments import EXPERIMENTS, small

UR5 = Path(__file__).resolve().parent / "data" / "ur5.urdf"
LINE = f"""
[robot]
model = "{UR5.as_posix()}"
[route]
start = [0.5337, 0.3104, 0.1228]
end = [0.40, 0.10, 0.30]
rpy_deg = [180.0, 0.0, -80.0]
rpy_deg_end = [170.0, 15.0, -60.0]
q_seed_deg = [20.0, -60.0, 100.0, -130.0, -90.0, 10.0]
"""
JOINT = f"""
[robot]
model = "{UR5.as_posix()}"
[route]
kind = "joint"
q_start_deg = [0.0, -90.0, 90.0, -90.0, -90.0, 0.0]
q_end_deg = [60.0, -60.0, 45.0, -120.0, -90.0, 30.0]
"""
PANDA = """
[robot]
model = "panda"
[route]
kind = "joint"
q_start_deg = [0.0, -45.0, 0.0, -135.0, 0.0, 90.0, 45.0]
q_end_deg = [60.0, 10.0, -30.0, -90.0, 20.0, 120.0, 0.0]
"""
EVALUATE = """
[trajectory]
samples = 51
tf = 1.0
index_m = 1.8
[objective]
kind = "evaluate"
"""
SMALL = {  # at 51 samples; the exact methods search a 2^12 genome grid
    "energy-exact": '[trajectory]\nsamples = 51\ntf = 1.0\n[objective]\nkind = "energy"\nmethod = "exact"\n'
                    '[ga]\nbits = 12\n',
    "time-exact": '[trajectory]\nsamples = 51\ntf = 1.0\n[objective]\nkind = "time"\nmethod = "exact"\n'
                  '[ga]\nbits = 12\n',
    "exhaustive": '[trajectory]\nsamples = 51\ntf = 1.0\n[objective]\nkind = "exhaustive"\nstep = 0.05\n',
    "sweep": '[trajectory]\nsamples = 51\n[objective]\nkind = "sweep"\n'
             '[sweep]\nindex_m = { start = 1.46, stop = 2.18, num = 3 }\ntf = { start = 0.6, stop = 1.2, num = 2 }\n',
}


def run(tmp: Path, text: str, name: str = "c") -> tuple[Path, dict]:
    cfg = tmp / f"{name}.toml"
    cfg.write_text(text)
    out = tmp / f"{name}-out"
    assert main([str(cfg), "--out", str(out), "--no-animation"]) == 0
    return out, json.loads((out / "result.json").read_text())


def read_csv(out: Path, n: int) -> dict[str, np.ndarray]:
    """trajectory.csv by column (``tests.test_exports.read_trajectory``: q1, tau1, ... by joint number), its
    joint columns named after the URDF's joints."""
    from tests.test_exports import read_trajectory

    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    joints = [h[2:-4] for h in header if h.startswith("q_") and h.endswith("_rad")]
    assert len(joints) == n and header[:2] == ["t_s", "s_path"] and "P_W" in header  # P: the bus power (W)
    return read_trajectory(out / "trajectory.csv")


def stack(cols, name, n):
    return np.column_stack([cols[f"{name}{j}"] for j in range(1, n + 1)])


rnea_rows = jax.jit(jax.vmap(rnea, in_axes=(None, 0, 0, 0)))
pe_rows = jax.jit(jax.vmap(potential_energy, in_axes=(None, 0)))


def check_csv_dynamics(robot, cols, n):
    """tau = rnea(q, qd, qdd) on every row (12-digit CSV), and int tau . qd dt = Delta PE (rest to rest)."""
    q, qd, qdd, tau = (stack(cols, v, n) for v in ("q", "qd", "qdd", "tau"))
    expect = np.asarray(rnea_rows(robot, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd)))
    scale = np.abs(tau).max(axis=0)
    np.testing.assert_allclose(tau, expect, rtol=0, atol=1e-9 * scale.max())
    power = np.sum(tau * qd, axis=1)
    work = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(cols["t"])))
    pe = np.asarray(pe_rows(robot, jnp.asarray(q[[0, -1]])))
    d_pe = float(pe[1] - pe[0])
    assert abs(d_pe) > 0.5  # the property is not trivially 0 = 0
    np.testing.assert_allclose(work, d_pe, rtol=2e-5)  # the trapezoid rule's O(h^4) error: 4e-6 at 51 samples
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-12)


# Run by this module (and not by tests/test_experiments.py, which checks that this list covers them).
UR5_EXPERIMENTS = ("ur5_joint_energy", "ur5_joint_time", "ur5_line_energy", "ur5_line_time", "ur5_waypoints")


def experiment(name: str) -> str:
    """experiments/<name>.toml at the test sizes, its robot file named by absolute path."""
    text = small((EXPERIMENTS / f"{name}.toml").read_text())
    return text.replace('model = "../', f'model = "{EXPERIMENTS.parent.as_posix()}/')


@pytest.fixture(scope="module")
def ur5_line(tmp_path_factory):
    """The minimum-energy answer on the line with a turn (its trajectory.csv from IK + RNEA per sample)."""
    return run(tmp_path_factory.mktemp("line"), experiment("ur5_line_energy"), name="ur5_line_energy")


def test_ur5_line_rows_follow_the_route(ur5_line):
    """fk(q) of every CSV row is the route's pose at the row's path position s (the IK round trip)."""
    from trajax.kinematics import fk

    out, result = ur5_line
    assert result["robot"] == "ur5" and result["route"]["kind"] == "line" and result["feasible"]
    assert result["kind"] == "energy" and result["evaluator"] == "path" and result["answer"] == "polish"
    robot = load_robot(UR5)
    cols = read_csv(out, 6)
    assert {f"q_{n}_rad" for n in ("shoulder_pan_joint", "elbow_joint", "wrist_3_joint")} <= set(cols)  # URDF names
    q = jnp.asarray(stack(cols, "q", 6))
    pose = jax.vmap(lambda qi: fk(robot, qi))(q)
    route = make_route([0.5337, 0.3104, 0.1228], [0.40, 0.10, 0.30], (180.0, 0.0, -80.0), (170.0, 15.0, -60.0))
    s = jnp.asarray(cols["s"])
    np.testing.assert_allclose(pose.position, jax.vmap(lambda x: point(route, x))(s), atol=2e-12)
    np.testing.assert_allclose(pose.rotation, jax.vmap(lambda x: orientation(route, x))(s), atol=2e-11)
    np.testing.assert_allclose(np.column_stack([cols["x"], cols["y"], cols["z"]]), pose.position, atol=1e-11)
    # the tool turned: start and end rotations differ by the requested angle
    rel = np.asarray(pose.rotation[0]).T @ np.asarray(pose.rotation[-1])
    assert np.degrees(np.arccos((np.trace(rel) - 1) / 2)) > 10.0


def test_ur5_line_torques_are_rnea_and_work_is_potential_energy(ur5_line):
    out, _ = ur5_line
    check_csv_dynamics(load_robot(UR5), read_csv(out, 6), 6)


def test_panda_joint_move_torques_are_rnea_and_work_is_potential_energy(tmp_path):
    out, result = run(tmp_path, PANDA + EVALUATE)
    assert result["robot"] == "panda" and result["route"]["kind"] == "joint"
    cols = read_csv(out, 7)
    q = stack(cols, "q", 7)
    q0, q1 = np.radians([0.0, -45.0, 0.0, -135.0, 0.0, 90.0, 45.0]), np.radians([60.0, 10.0, -30.0, -90.0, 20.0,
                                                                                  120.0, 0.0])
    np.testing.assert_allclose(q, q0 + cols["s"][:, None] * (q1 - q0), atol=1e-11)  # q(s) = q0 + s (q1 - q0)
    check_csv_dynamics(builtin_robot("panda"), cols, 7)


@pytest.mark.parametrize("kind", sorted(SMALL))
def test_every_kind_runs_on_a_urdf_robot(tmp_path, kind):
    """The kinds the experiments do not run (exact, exhaustive, sweep) on the UR5 URDF's joint move."""
    out, r = run(tmp_path, JOINT + SMALL[kind], name=kind)
    assert r["robot"] == "ur5" and r["route"]["kind"] == "joint"
    names = {p.name for p in out.iterdir()}
    assert sorted(r["files"]) == sorted(names)
    if kind == "sweep":
        grid = np.load(out / "sweep.npz")
        assert grid["energy_J"].shape == (3, 2) and np.all(np.isfinite(grid["energy_J"])) and grid["ok"].all()
        return
    assert "trajectory.csv" in names and r["feasible"]
    if kind == "exhaustive":
        table = np.load(out / "exhaustive.npz")
        np.testing.assert_allclose(r["energy_J"], np.nanmin(table["values"]), rtol=1e-12)
    if kind == "time-exact":  # a limit binds at the exact minimum time
        assert r["answer"] == "exact" and r["ratio"] == pytest.approx(1.0, abs=1e-6)
    if kind.endswith("exact"):
        assert r["exact"]["bits"] == 12
    read_csv(out, 6)


def broken_urdf(tmp: Path, old: str, new: str) -> Path:
    text = UR5.read_text()
    assert old in text
    path = tmp / "arm.urdf"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize("case, key, message", [
    ("tip", "robot.tip_link", "ur5.urdf: tip_link 'gripper': no such link"),
    ("mimic", "robot.model", "arm.urdf: joint 'wrist_2_joint' mimics joint 'wrist_1_joint': mimic joints are not"),
    ("effort", "robot.limits", "arm.urdf: joint 'elbow_joint': <limit effort> is zero: give limits['elbow_joint']"),
    ("seed", "route.q_seed_deg", "the numerical IK found no solution at the route's start from this seed"),
    # the seed's solution meets the singularity; the multi-start IK finds one that follows and names it
    ("singular", "route.q_seed_deg", "the numerical IK cannot follow the route at s = 0.049"),
])
def test_bad_input_on_a_urdf_robot_is_one_line(tmp_path, capsys, case, key, message):
    text = LINE + EVALUATE
    if case == "tip":
        text = text.replace("[route]", 'tip_link = "gripper"\n[route]')
    elif case == "mimic":
        arm = broken_urdf(tmp_path, '<joint name="wrist_2_joint" type="revolute">',
                          '<joint name="wrist_2_joint" type="revolute">\n    <mimic joint="wrist_1_joint"/>')
        text = text.replace(UR5.as_posix(), arm.as_posix())
    elif case == "effort":
        arm = broken_urdf(tmp_path, '<limit effort="150.0" velocity="3.141592653589793" lower="-3.14',
                          '<limit effort="0" velocity="3.141592653589793" lower="-3.14')
        text = text.replace(UR5.as_posix(), arm.as_posix())
    elif case == "seed":
        text = text.replace("start = [0.5337, 0.3104, 0.1228]", "start = [1.2, 0.3104, 0.1228]")
    elif case == "singular":  # through q5 = 0 (wrist 1 and wrist 3 axes aligned) at the line's middle
        text = text.replace(LINE.split("[route]")[1], """
start = [0.53892442, 0.31710945, 0.37212155]
end = [0.53892442, 0.41710945, 0.37212155]
rpy_deg = [90.0, 68.75493542, -162.81126615]
q_seed_deg = [17.0, -69.0, 86.0, -109.0, 10.0, 23.0]
""")
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    assert main([str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"trajax: error: {key}: ") and message in err, err
    if case == "singular":
        assert "; q_seed_deg = [" in err and "follows the route" in err
    assert not out.exists()


def test_ur5_line_path_evaluator_equals_the_direct_one(ur5_line, tmp_path):
    """The path-dynamics tables of the numerical IK's path against IK + RNEA at every sample: evaluate mode
    with the path evaluator at the energy run's answer, against the answer's files (the direct evaluator)."""
    out, direct = ur5_line
    text = LINE + EVALUATE.replace("index_m = 1.8", f'index_m = {direct["index_m"]!r}\nevaluator = "path"')
    tables_out, tables = run(tmp_path, text, name="path")
    assert tables["evaluator"] == "path" and tables["index_m"] == direct["index_m"] and tables["tf"] == 1.0
    for key in ("energy_J", "work_J", "max_torque_ratio", "max_speed_ratio"):
        np.testing.assert_allclose(tables[key], direct[key], rtol=1e-9, err_msg=key)
    a, b = read_csv(out, 6), read_csv(tables_out, 6)
    for name in ("q1", "q4", "qd2", "qd6", "tau2", "tau3"):
        scale = max(np.abs(a[name]).max(), 1e-3)
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-9 * scale, err_msg=name)


@pytest.mark.parametrize("name", UR5_EXPERIMENTS[:2] + UR5_EXPERIMENTS[3:])
def test_ur5_experiments_answer(tmp_path, name):
    """The other three experiments: a feasible answer, the files of its kind; at the minimum time a limit
    binds (r = 1 at the polished answer); the joint move's minimum time certified on the GA's grid."""
    text = experiment(name)
    if name == "ur5_joint_time":  # certify on a 2^12 genome grid
        text = text.replace('kind = "time"', 'kind = "time"\ncertify = true').replace("[ga]\n", "[ga]\nbits = 12\n")
    out, r = run(tmp_path, text, name=name)
    assert r["robot"] == "ur5" and r["feasible"] and r["samples"] == 51
    assert sorted(r["files"]) == sorted(p.name for p in out.iterdir())
    cols = read_csv(out, 6)
    assert np.all(np.isfinite(cols["tau1"]))
    if name.endswith("time"):
        assert r["answer"] == "polish" and r["ratio"] == pytest.approx(1.0, abs=1e-6)
        assert r["binding"] == "speed"  # the UR5's 3.14 rad/s limits, not its torques (README)
    if name == "ur5_joint_time":  # certify: the exact optimum of the GA's own grid; GA + bisection cannot beat it
        assert r["certificate"]["exact"]["bits"] == 12 and r["certificate"]["ga_gaps"]["value_gap"] >= 0.0
