"""Controller-ready trajectory files: trajectory.csv's header (units, the robot's joint names, the tool pose),
``[output] rate_hz`` (rows at that period, each the direct evaluator at its time, the last one on the end),
and the ROS 2 JointTrajectory YAML and JSON parsed back against the CSV.

Oracles: ``evaluate`` (the direct evaluator at its own samples, whose times a rate can be chosen to hit);
the forward kinematics of each row's q for the tool pose, the quaternion turned back into a matrix by SciPy;
the message's field layout as trajectory_msgs/msg/JointTrajectory declares it (ROS 2 interface definitions), and
ROS 2's own definitions of it (Humble and Jazzy, rosbags' type stores): the YAML built into the message class
field for field, through CDR and back.
"""

from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest
import yaml

from trajax.run import main

ROUTE = '[route]\nstart = [0.4, 0.0, 0.5]\nend = [0.15, 0.0, 0.5]\nrpy_deg = [180.0, 0.0, 0.0]\n'
EVALUATE = ('[robot]\nmodel = "thesis"\n' + ROUTE + '[trajectory]\nsamples = 51\nindex_m = 1.8\ntf = {tf}\n'
            '[objective]\nkind = "evaluate"\n')
# the fields of trajectory_msgs/msg/JointTrajectory and its points (trajectory_msgs/msg/JointTrajectoryPoint)
MESSAGE_FIELDS = {"header", "joint_names", "points"}
POINT_FIELDS = {"positions", "velocities", "accelerations", "effort", "time_from_start"}
CSV_DIGITS = 1e-11  # trajectory.csv keeps 12 significant digits


def read_trajectory(path) -> dict[str, np.ndarray]:
    """trajectory.csv's columns by name, and the short aliases older tests read: t, s, P, x, y, z and q1, qd1,
    qdd1, tau1, ... by joint number (the header's joint columns in their order)."""
    with open(path) as fh:
        rows = list(csv.reader(fh))
    header, data = rows[0], np.array(rows[1:], float)
    cols = {name: data[:, i] for i, name in enumerate(header)}
    for new, old in (("t_s", "t"), ("s_path", "s"), ("P_W", "P"), ("tool_x_m", "x"), ("tool_y_m", "y"),
                     ("tool_z_m", "z")):
        cols[old] = cols[new]
    for prefix, unit in (("q", "rad"), ("qd", "rad_s"), ("qdd", "rad_s2"), ("tau", "Nm")):
        names = [h for h in header if re.fullmatch(f"{prefix}_.+_{unit}", h)]
        for j, name in enumerate(names, start=1):
            cols[f"{prefix}{j}"] = cols[name]
    return cols


def stack(cols, prefix, n):
    return np.column_stack([cols[f"{prefix}{j}"] for j in range(1, n + 1)])


def _run(tmp_path, name, text):
    cfg = tmp_path / f"{name}.toml"
    cfg.write_text(text)
    out = tmp_path / name
    assert main([str(cfg), "--out", str(out), "--no-animation"]) == 0
    return out


@pytest.fixture(scope="module")
def rate_run(tmp_path_factory):
    """tf = 1 s at 50 Hz: the rows at t = k / 50, the times of evaluate's 51 samples."""
    tmp = tmp_path_factory.mktemp("rate")
    text = EVALUATE.format(tf=1.0) + '[output]\nrate_hz = 50\nformats = ["csv", "ros2_yaml", "json"]\n'
    return _run(tmp, "rate", text)


def test_rate_rows_are_the_direct_evaluator_at_those_times(rate_run, robot, paths):
    from trajax.evaluators.direct import evaluate_jit

    cols = read_trajectory(rate_run / "trajectory.csv")
    np.testing.assert_allclose(cols["t"], np.arange(51) / 50.0, rtol=0, atol=1e-15)
    ref = evaluate_jit(robot, paths[1], 1.8, 1.0, samples=51)
    for prefix, field in (("q", "q"), ("qd", "qd"), ("qdd", "qdd"), ("tau", "tau")):
        got, want = stack(cols, prefix, 6), np.asarray(getattr(ref, field))
        np.testing.assert_allclose(got, want, rtol=CSV_DIGITS, atol=CSV_DIGITS * np.abs(want).max(), err_msg=field)
    np.testing.assert_allclose(cols["P"], ref.power, rtol=CSV_DIGITS, atol=CSV_DIGITS * np.abs(ref.power).max())
    assert not any(v in ("-0", "-0.0") for line in (rate_run / "trajectory.csv").read_text().splitlines()[1:]
                   for v in line.split(","))


def test_header_names_units_joints_and_the_tool_pose(rate_run, robot):
    from scipy.spatial.transform import Rotation

    from trajax.kinematics import fk

    header = (rate_run / "trajectory.csv").read_text().splitlines()[0].split(",")
    names = [f"joint{j}" for j in range(1, 7)]  # the thesis's robot file names no joints
    assert header == (["t_s", "s_path"] + [f"q_{n}_rad" for n in names] + [f"qd_{n}_rad_s" for n in names]
                      + [f"qdd_{n}_rad_s2" for n in names] + [f"tau_{n}_Nm" for n in names]
                      + ["P_W", "tool_x_m", "tool_y_m", "tool_z_m", "tool_qx", "tool_qy", "tool_qz", "tool_qw"])
    cols = read_trajectory(rate_run / "trajectory.csv")
    quat = np.column_stack([cols[f"tool_q{c}"] for c in "xyzw"])
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-11)
    assert quat[0, 3] >= 0 and np.all(np.sum(quat[1:] * quat[:-1], axis=1) > 0)  # no sign flips
    for i in (0, 17, 50):
        pose = fk(robot, stack(cols, "q", 6)[i])
        np.testing.assert_allclose([cols["x"][i], cols["y"][i], cols["z"][i]], pose.position, atol=1e-11)
        np.testing.assert_allclose(Rotation.from_quat(quat[i]).as_matrix(), pose.rotation, atol=1e-10)


def test_ros2_yaml_and_json_are_the_csv(rate_run):
    cols = read_trajectory(rate_run / "trajectory.csv")
    msg = yaml.safe_load((rate_run / "trajectory_ros2.yaml").read_text())
    assert json.loads((rate_run / "trajectory.json").read_text()) == msg
    assert set(msg) == MESSAGE_FIELDS
    assert msg["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
    assert msg["joint_names"] == [f"joint{j}" for j in range(1, 7)]
    assert len(msg["points"]) == cols["t"].size
    for i, p in enumerate(msg["points"]):
        assert set(p) == POINT_FIELDS and set(p["time_from_start"]) == {"sec", "nanosec"}
        d = p["time_from_start"]
        assert isinstance(d["sec"], int) and isinstance(d["nanosec"], int) and 0 <= d["nanosec"] < 10**9
        assert d["sec"] + 1e-9 * d["nanosec"] == pytest.approx(cols["t"][i], abs=1e-9)
        for field, prefix in (("positions", "q"), ("velocities", "qd"), ("accelerations", "qdd"), ("effort", "tau")):
            want = [cols[f"{prefix}{j}"][i] for j in range(1, 7)]
            assert all(isinstance(v, float) for v in p[field])
            np.testing.assert_allclose(p[field], want, rtol=CSV_DIGITS, atol=1e-12, err_msg=f"{field} {i}")
    assert msg["points"][-1]["time_from_start"] == {"sec": 1, "nanosec": 0}


def test_rate_times_end_on_the_end():
    from trajax.app.exports import rate_times

    t = rate_times(0.7, 30.0)  # 0.7 s is not a multiple of 1/30 s: a last, shorter step
    assert t[0] == 0.0 and t[-1] == 0.7 and np.all(np.diff(t) > 0)
    np.testing.assert_allclose(np.diff(t)[:-1], 1 / 30, rtol=1e-12)
    assert 0 < t[-1] - t[-2] < 1 / 30
    t = rate_times(1.0, 500.0)  # on the grid: no extra row
    assert t.size == 501 and t[-1] == 1.0


def test_cycle_at_a_rate_is_strictly_timed_with_dwell_rows(tmp_path, robot):
    """A cycle of two lines with dwells at 40 Hz: one period everywhere, the dwells as rows holding the end
    configuration, the second move's rows the direct evaluator at its own times."""
    from trajax.app.modes.cycle import build_paths
    from trajax.evaluators.direct import evaluate_at

    text = ('[robot]\nmodel = "thesis"\n[objective]\nkind = "evaluate"\n[trajectory]\nsamples = 51\n'
            '[output]\nrate_hz = 40\n'
            '[[moves]]\nstart = [0.4, 0.0, 0.5]\nend = [0.15, 0.0, 0.5]\nindex_m = 1.8\ntf = 1.0\ndwell_s = 0.25\n'
            '[[moves]]\nend = [0.15, 0.2, 0.5]\nindex_m = 1.7\ntf = 0.9\ndwell_s = 0.1\n')
    out = _run(tmp_path, "cycle", text)
    cols = read_trajectory(out / "trajectory.csv")
    t, move = cols["t"], cols["move"]
    np.testing.assert_allclose(np.diff(t), 0.025, rtol=1e-9)
    assert t[-1] == pytest.approx(2.25, abs=1e-12)
    qd = stack(cols, "qd", 6)
    dwell1 = (t > 1.0 + 1e-9) & (t <= 1.25 + 1e-9)
    assert dwell1.sum() == 10 and np.all(move[dwell1] == 1) and np.all(qd[dwell1] == 0)
    assert np.ptp(stack(cols, "q", 6)[dwell1], axis=0).max() == 0.0
    m2 = (move == 2) & (t <= 2.15 + 1e-9)
    from trajax.app.config import load_config

    paths, _ = build_paths(load_config(tmp_path / "cycle.toml"))
    ref, valid = evaluate_at(robot, paths[1], 1.7, 0.9, t[m2] - 1.25)
    assert bool(valid)
    np.testing.assert_allclose(stack(cols, "q", 6)[m2], ref.q, rtol=CSV_DIGITS, atol=1e-11)
    np.testing.assert_allclose(stack(cols, "tau", 6)[m2], ref.tau, rtol=CSV_DIGITS, atol=1e-10)


@pytest.mark.parametrize("table, message", [
    ('[output]\nformats = ["csv", "ros2"]\n', "output.formats: unknown format 'ros2'"),
    ('[output]\nformats = ["csv", "ros2"]\n', "did you mean 'ros2_yaml'?"),
    ('[output]\nformats = []\n', "output.formats: expected a non-empty list"),
    ('[output]\nrate_hz = 0\n', "output.rate_hz: must be > 0.0"),
    ('[output]\nrate_hz = 500\nrate = 2\n', "output.rate: unknown key; did you mean rate_hz?"),
])
def test_output_table_errors_name_the_key(table, message):
    from trajax.app.config import parse_config
    from trajax.app.errors import ConfigError

    with pytest.raises(ConfigError, match=re.escape(message)):
        parse_config(EVALUATE.format(tf=1.0) + table)


def test_output_table_is_refused_by_a_sweep_and_resolved_in_result_json():
    from trajax.app.config import parse_config
    from trajax.app.errors import ConfigError

    sweep = ('[robot]\nmodel = "thesis"\n' + ROUTE + '[objective]\nkind = "sweep"\n[sweep]\n'
             'index_m = { start = 1.5, stop = 2.0, num = 2 }\ntf = { start = 1.0, stop = 2.0, num = 2 }\n')
    with pytest.raises(ConfigError, match="output: this table is not used by kind = \"sweep\""):
        parse_config(sweep + '[output]\nrate_hz = 250\n')
    cfg = parse_config(EVALUATE.format(tf=1.0) + '[output]\nrate_hz = 250\nformats = ["json"]\n')
    assert cfg.resolved()["output"] == {"rate_hz": 250.0, "formats": ["json"]}
    assert parse_config(EVALUATE.format(tf=1.0)).resolved()["output"] == {"rate_hz": None, "formats": ["csv"]}


def test_robot_file_joint_names(tmp_path):
    """[[joints]] name in a robot file labels the joint (columns, joint_names); default joint1..jointN."""
    import tomllib

    from trajax.errors import ModelError
    from trajax.parsers import BUILTIN_DIR, robot_from_dict

    data = tomllib.loads((BUILTIN_DIR / "thesis.toml").read_text())
    assert robot_from_dict(data).joint_names == tuple(f"joint{j}" for j in range(1, 7))
    for j, joint in enumerate(data["joints"], start=1):
        joint["name"] = f"axis {j}"
    robot = robot_from_dict(data)
    assert robot.joint_names == tuple(f"axis {j}" for j in range(1, 7))
    from trajax.app.exports import joint_labels

    assert joint_labels(robot) == [f"axis_{j}" for j in range(1, 7)]
    data["joints"][1]["name"] = "axis 1"
    with pytest.raises(ModelError, match="names must be distinct"):
        robot_from_dict(data)


def test_without_drives_the_electrical_energy_is_explained_as_positive_work(rate_run):
    """The thesis arm has no drive model: result.json says what energy_electrical_J is, and it is the positive
    mechanical work, the trapezoid rule of max(P, 0) over the CSV's rows (the run's own 51 samples)."""
    r = json.loads((rate_run / "result.json").read_text())
    assert "no drive model" in r["energy_electrical_note"]
    cols = read_trajectory(rate_run / "trajectory.csv")
    positive = np.maximum(cols["P"], 0.0)
    work = float(np.sum(0.5 * (positive[1:] + positive[:-1]) * np.diff(cols["t"])))
    assert r["energy_electrical_J"] == pytest.approx(work, rel=1e-9)
    assert r["energy_electrical_J"] < r["energy_J"]


# ----------------------------------------------------------------------------------------------- ROS 2 oracle
# trajectory_ros2.yaml against ROS's own message definitions: rosbags' type stores carry the .msg definitions
# of each ROS 2 distribution (no ROS install needed), and their classes serialise to CDR, the wire format.
ROS2_STORES = ("ROS2_HUMBLE", "ROS2_JAZZY")
_INT_RANGES = {"int8": (-2**7, 2**7), "uint8": (0, 2**8), "int16": (-2**15, 2**15), "uint16": (0, 2**16),
               "int32": (-2**31, 2**31), "uint32": (0, 2**32), "int64": (-2**63, 2**63), "uint64": (0, 2**64)}
_FLOATS = {"float32": np.float32, "float64": np.float64}


def _typestore(store: str):
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # a failure, not a skip: the test extra installs rosbags
        pytest.fail(f"rosbags is not importable ({exc}): pip install -e \".[test]\"")
    return get_typestore(getattr(Stores, store))


def _ros_value(ts, node, value, where: str):
    """``value`` (as the YAML loads it) as the type store's value of field type ``node``; a field the
    definition lacks or misses, or a value of the wrong type or range, fails the test naming where."""
    from rosbags.typesys.store import Nodetype

    kind, detail = node
    if kind == Nodetype.NAME:
        return _ros_message(ts, detail, value, where)
    if kind == Nodetype.BASE:
        name = detail[0]
        if name == "string":
            assert isinstance(value, str), f"{where}: {value!r} is not a string"
        elif name in _INT_RANGES:
            lo, hi = _INT_RANGES[name]
            assert isinstance(value, int) and not isinstance(value, bool) and lo <= value < hi, \
                f"{where}: {value!r} is not of type {name}"
        elif name in _FLOATS:
            assert isinstance(value, float), f"{where}: {value!r} is not of type {name}"
        else:
            pytest.fail(f"{where}: the check knows no base type {name}")
        return value
    (sub_kind, sub_detail), bound = detail
    assert isinstance(value, list), f"{where}: {type(value).__name__} where the message has a sequence"
    if kind == Nodetype.ARRAY:
        assert len(value) == bound, f"{where}: {len(value)} values where the message has {bound}"
    elif bound:
        assert len(value) <= bound, f"{where}: {len(value)} values, more than the bound {bound}"
    items = [_ros_value(ts, (sub_kind, sub_detail), v, f"{where}[{i}]") for i, v in enumerate(value)]
    if sub_kind == Nodetype.BASE and sub_detail[0] in _FLOATS:  # rosbags holds numeric sequences as arrays
        return np.asarray(items, dtype=_FLOATS[sub_detail[0]])
    return items


def _ros_message(ts, typename: str, value, where: str = ""):
    """The message ``typename`` built field for field from a dict through the type store's class."""
    _, fields = ts.fielddefs[typename]
    names = [name for name, _ in fields]
    assert isinstance(value, dict), f"{where or typename}: {type(value).__name__} where {typename} is a message"
    extra, missing = set(value) - set(names), set(names) - set(value)
    assert not extra, f"{where or typename}: fields {sorted(extra)} are not in {typename} ({names})"
    assert not missing, f"{where or typename}: fields {sorted(missing)} of {typename} are missing"
    built = {name: _ros_value(ts, node, value[name], f"{where}.{name}".lstrip(".")) for name, node in fields}
    if typename in ("builtin_interfaces/msg/Duration", "builtin_interfaces/msg/Time"):  # their normal form
        assert built["nanosec"] < 10**9, f"{where}.nanosec: {built['nanosec']} is not below 10^9"
    return ts.types[typename](**built)


JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"


@pytest.mark.parametrize("store", ROS2_STORES)
def test_ros2_yaml_is_a_joint_trajectory_message_of_ros2(rate_run, store):
    """trajectory_ros2.yaml built into ROS 2's own JointTrajectory class, serialised to CDR and read back,
    is the CSV: every field the export writes is the message's, of its type."""
    ts = _typestore(store)
    assert JOINT_TRAJECTORY in ts.fielddefs, f"{store} has no {JOINT_TRAJECTORY}"
    msg = _ros_message(ts, JOINT_TRAJECTORY, yaml.safe_load((rate_run / "trajectory_ros2.yaml").read_text()))
    back = ts.deserialize_cdr(ts.serialize_cdr(msg, JOINT_TRAJECTORY), JOINT_TRAJECTORY)
    cols = read_trajectory(rate_run / "trajectory.csv")
    assert (back.header.stamp.sec, back.header.stamp.nanosec, back.header.frame_id) == (0, 0, "")
    assert back.joint_names == [f"joint{j}" for j in range(1, 7)]
    assert len(back.points) == cols["t"].size
    for field, prefix in (("positions", "q"), ("velocities", "qd"), ("accelerations", "qdd"), ("effort", "tau")):
        got = np.array([getattr(p, field) for p in back.points])
        assert got.dtype == np.float64 and got.shape == (cols["t"].size, 6), field
        np.testing.assert_allclose(got, stack(cols, prefix, 6), rtol=CSV_DIGITS, atol=1e-12, err_msg=field)
    t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in back.points])
    np.testing.assert_allclose(t, cols["t"], rtol=0, atol=1e-9)


@pytest.mark.parametrize("change, message", [
    (lambda m: m["points"][0].update(jerks=[0.0] * 6),
     "'jerks'] are not in trajectory_msgs/msg/JointTrajectoryPoint"),
    (lambda m: m["header"].pop("frame_id"), "'frame_id'] of std_msgs/msg/Header are missing"),
    (lambda m: m["points"][1]["time_from_start"].update(sec=0.02),
     "points[1].time_from_start.sec: 0.02 is not of type int32"),
    (lambda m: m["points"][1]["time_from_start"].update(nanosec=10**9), "is not below 10^9"),
    (lambda m: m["points"][1]["time_from_start"].update(nanosec=-1), "-1 is not of type uint32"),
    (lambda m: m["points"][2]["positions"].__setitem__(0, 1), "points[2].positions[0]: 1 is not of type float64"),
    (lambda m: m.update(joint_names="joint1"), "joint_names: str where the message has a sequence"),
])
def test_the_ros2_check_fails_a_message_ros2_would_refuse(change, message):
    """The check above is not vacuous: a field the message lacks or misses, or a value of the wrong type,
    fails it."""
    ts = _typestore("ROS2_JAZZY")
    point = {"positions": [0.0] * 6, "velocities": [0.0] * 6, "accelerations": [0.0] * 6, "effort": [0.0] * 6,
             "time_from_start": {"sec": 0, "nanosec": 0}}
    msg = {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
           "joint_names": [f"joint{j}" for j in range(1, 7)], "points": [json.loads(json.dumps(point))
                                                                         for _ in range(3)]}
    _ros_message(ts, JOINT_TRAJECTORY, msg)  # the unchanged message passes
    change(msg)
    with pytest.raises(AssertionError, match=re.escape(message)):
        _ros_message(ts, JOINT_TRAJECTORY, msg)
