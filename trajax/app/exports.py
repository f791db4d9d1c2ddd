"""The answer's trajectory as a controller takes it: trajectory.csv, and on request a ROS 2
``trajectory_msgs/msg/JointTrajectory`` as YAML and the same message as plain JSON.

Rows (one per time): t [s], the move (cycles), the path parameter, for each joint (named as in the robot file or
URDF) q [rad], qd [rad/s], qdd [rad/s^2], tau [N m] (the drive torque where the robot has drives), the bus
power [W], and the tool pose from the forward kinematics of q: position [m] and unit quaternion (x, y, z, w;
w >= 0 at the first row, sign continuous along the rows), world frame.

Times: ``[output] rate_hz`` absent, a move's own samples (tf / (samples - 1) apart); a cycle's moves follow one
another without repeating the boundary time, and a dwell is rows at its move's sample spacing. ``rate_hz``
given, one time grid t_k = k / rate_hz over the whole move or cycle, the end time appended when it is not on
the grid (a last step shorter than the period); every row is the direct evaluator at that time
(``trajax.evaluators.direct.evaluate_at``: the profile, the joint path, RNEA, not interpolated), a dwell's rows
the end configuration held (qd = qdd = 0, the holding torque and bus power). Time is strictly increasing.
"""

from __future__ import annotations

import io
import json
import re
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import yaml
from jax.scipy.spatial.transform import Rotation

from trajax.app.outputs import NonFiniteOutput, atomic_write_bytes, write_csv
from trajax.evaluators.direct import evaluate_at, trajectory_at
from trajax.kinematics import fk
from trajax.scaling import Trajectory

FILES = {"csv": "trajectory.csv", "ros2_yaml": "trajectory_ros2.yaml", "json": "trajectory.json"}
GRID_SLACK_S = 1e-9  # an end time within this of a grid time is that grid time (rounding of k / rate)


class Rows(NamedTuple):
    """A trajectory's rows: M times, n joints."""

    t: np.ndarray  # [M] s, strictly increasing
    s: np.ndarray  # [M] path parameter (m along a Cartesian line, 0..1 along a joint move)
    q: np.ndarray  # [M, n] rad
    qd: np.ndarray  # [M, n] rad/s
    qdd: np.ndarray  # [M, n] rad/s^2
    tau: np.ndarray  # [M, n] N m
    power: np.ndarray  # [M] W
    move: np.ndarray | None = None  # [M] 1-based move number (cycles)


def rate_times(t_end: float, rate_hz: float) -> np.ndarray:
    """k / rate_hz for k = 0, 1, ... up to t_end, and t_end itself when it is not on that grid: [M] s."""
    period = 1.0 / rate_hz
    k = int(np.floor(t_end * rate_hz + GRID_SLACK_S * rate_hz))
    t = np.arange(k + 1) * period
    if t_end - t[-1] > GRID_SLACK_S:
        t = np.append(t, t_end)
    else:
        t[-1] = t_end
    return t


def joint_labels(robot) -> list[str]:
    """Column-safe joint names: the robot's (URDF or robot file), other characters than letters, digits and
    underscores replaced by underscores; made unique by the joint number where two coincide."""
    names = [re.sub(r"[^A-Za-z0-9_]", "_", n) or f"joint{i + 1}" for i, n in enumerate(robot.joint_names)]
    if not names:
        names = [f"joint{i + 1}" for i in range(robot.n_joints)]
    if len(set(names)) != len(names):
        names = [f"{n}_{i + 1}" for i, n in enumerate(names)]
    return names


def _held(q_end, tau_hold, power_hold, s_end, t):
    m = t.size
    zeros = np.zeros((m, q_end.size))
    return Rows(t, np.full(m, s_end), np.tile(q_end, (m, 1)), zeros, zeros.copy(), np.tile(tau_hold, (m, 1)),
                np.full(m, power_hold))


def _of_result(res, t_offset=0.0) -> Rows:
    return Rows(np.asarray(res.t) + t_offset, np.asarray(res.s), np.asarray(res.q), np.asarray(res.qd),
                np.asarray(res.qdd), np.asarray(res.tau), np.asarray(res.power))


def _at(robot, path, shape, tf, t, profile, scaling=None) -> Rows:
    """The direct evaluator at the move's own times t [M] s (``evaluate_at``; ``trajectory_at`` of the time
    scaling ``scaling`` where one is given instead of a profile)."""
    if scaling is not None:
        res, valid = trajectory_at(robot, Trajectory(path, scaling), t)
    else:
        res, valid = evaluate_at(robot, path, shape, tf, t, profile=profile)
    if not bool(valid):
        raise NonFiniteOutput("trajectory.csv: a sample at the output rate is unreachable")
    return _of_result(jax.tree_util.tree_map(np.asarray, res))


def move_rows(robot, path, shape: float | None, tf: float, res, *, rate_hz: float | None, profile: str,
              scaling=None) -> Rows:
    """One move's rows: ``res``'s samples (the answer's EvalResult), or the direct evaluator every
    1 / rate_hz s (of the profile at (shape, tf), or of the time scaling ``scaling`` of duration tf)."""
    if rate_hz is None:
        return _of_result(res)
    return _at(robot, path, shape, tf, rate_times(tf, rate_hz), profile, scaling)


def _concat(parts: list[Rows]) -> Rows:
    return Rows(*(np.concatenate([getattr(p, f) for p in parts]) for f in Rows._fields))


def cycle_rows(robot, paths, index_m, tf, dwells, results, hold, *, rate_hz: float | None, profile: str,
               scalings=None) -> Rows:
    """A cycle's rows: each move k (1-based in ``move``) from its start time, then its dwell (the end
    configuration held: qd = qdd = 0, ``hold[k]``'s torque and bus power). ``results``: the moves' EvalResults
    (their samples where rate_hz is None); ``scalings``: the moves' time scalings where they are not the
    profile at (index_m, tf)."""
    parts, t0 = [], 0.0
    grid = None
    if rate_hz is not None:
        grid = rate_times(float(sum(tf) + sum(dwells)), rate_hz)
    first = True
    for k, (path, m, t_k, dwell, res) in enumerate(zip(paths, index_m, tf, dwells, results)):
        t1 = t0 + float(t_k)
        q_end = np.asarray(res.q)[-1]
        s_end = float(np.asarray(res.s)[-1])
        if grid is None:
            rows = _of_result(res, t0)
            if not first:  # the boundary time is the previous part's last row
                rows = Rows(*(a[1:] for a in rows[:-1]), None)
            parts.append(rows._replace(move=np.full(rows.t.size, k + 1.0)))
            if dwell > 0:
                # rows at (at most) the move's sample spacing, the last one on the dwell's end
                n = max(1, int(np.ceil(dwell * (np.asarray(res.t).size - 1) / float(t_k) - 1e-9)))
                t_d = t1 + dwell * np.arange(1, n + 1) / n
                parts.append(_held(q_end, hold[k].torque, hold[k].power, s_end, t_d)._replace(
                    move=np.full(n, k + 1.0)))
        else:
            # the grid's times in (t0, t1] (and t0 itself on the first move) belong to this move
            sel = grid[(grid > t0 + GRID_SLACK_S if not first else grid >= t0) & (grid <= t1 + GRID_SLACK_S)]
            if sel.size:
                rows = _at(robot, path, m, t_k, np.minimum(sel - t0, float(t_k)), profile,
                           None if scalings is None else scalings[k])
                parts.append(rows._replace(t=sel, move=np.full(sel.size, k + 1.0)))
            sel = grid[(grid > t1 + GRID_SLACK_S) & (grid <= t1 + dwell + GRID_SLACK_S)]
            if sel.size:
                parts.append(_held(q_end, hold[k].torque, hold[k].power, s_end, sel)._replace(
                    move=np.full(sel.size, k + 1.0)))
        t0 = t1 + float(dwell)
        first = False
    return _concat(parts)


@jax.jit
def _tool_poses(robot, q):
    pose = jax.vmap(lambda qq: fk(robot, qq))(q)
    quat = Rotation.from_matrix(pose.rotation).as_quat()  # (x, y, z, w)
    return pose.position, quat


def tool_poses(robot, q) -> tuple[np.ndarray, np.ndarray]:
    """The tool's position [M, 3] m and unit quaternion [M, 4] (x, y, z, w) in the world frame, from the
    forward kinematics of q [M, n]; the quaternion's sign is w >= 0 at the first row and continuous after
    (q and -q are one rotation: no sign flips between neighbouring rows)."""
    pos, quat = (np.asarray(a) for a in _tool_poses(robot, jnp.asarray(q)))
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    sign = np.ones(quat.shape[0])
    sign[0] = -1.0 if quat[0, 3] < 0 else 1.0
    flips = np.sum(quat[1:] * quat[:-1], axis=1) < 0
    sign[1:] = sign[0] * np.cumprod(np.where(flips, -1.0, 1.0))
    return pos, quat * sign[:, None]


def columns(robot, rows: Rows) -> dict[str, np.ndarray]:
    """The CSV's columns, units in the names."""
    names = joint_labels(robot)
    cols = {"t_s": rows.t}
    if rows.move is not None:
        cols["move"] = rows.move
    cols["s_path"] = rows.s
    for prefix, unit, arr in (("q", "rad", rows.q), ("qd", "rad_s", rows.qd), ("qdd", "rad_s2", rows.qdd),
                              ("tau", "Nm", rows.tau)):
        for j, name in enumerate(names):
            cols[f"{prefix}_{name}_{unit}"] = arr[:, j]
    cols["P_W"] = rows.power
    pos, quat = tool_poses(robot, rows.q)
    for i, axis in enumerate("xyz"):
        cols[f"tool_{axis}_m"] = pos[:, i]
    for i, comp in enumerate(("qx", "qy", "qz", "qw")):
        cols[f"tool_{comp}"] = quat[:, i]
    return cols


def _time_from_start(t: float) -> dict:
    """{sec, nanosec} of builtin_interfaces/Duration (nanosec in [0, 10^9))."""
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _plain(a) -> list:
    return [float(v) + 0.0 for v in a]  # + 0.0: no -0.0


def joint_trajectory(robot, rows: Rows) -> dict:
    """The rows as a ``trajectory_msgs/msg/JointTrajectory`` in the field layout of ``ros2 topic pub`` and
    rclpy's message-from-dict loading (``rosidl_runtime_py.set_message_fields``): header {stamp {sec,
    nanosec}, frame_id}, joint_names, points [{positions, velocities, accelerations, effort, time_from_start
    {sec, nanosec}}]. Effort is the joint (drive) torque, N m; stamp 0: start on receipt."""
    points = [{"positions": _plain(rows.q[i]), "velocities": _plain(rows.qd[i]),
               "accelerations": _plain(rows.qdd[i]), "effort": _plain(rows.tau[i]),
               "time_from_start": _time_from_start(float(rows.t[i]))} for i in range(rows.t.size)]
    return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
            "joint_names": list(robot.joint_names) or joint_labels(robot), "points": points}


def write_trajectory(files, robot, rows: Rows, formats=("csv",)) -> list[str]:
    """The rows in each of ``formats`` (FILES' keys) into the run's ``OutputDir``; returns the file names."""
    if np.any(np.diff(rows.t) <= 0):
        raise NonFiniteOutput("trajectory.csv: time is not strictly increasing")
    written = []
    if "csv" in formats:
        write_csv(files.path(FILES["csv"]), columns(robot, rows))
        written.append(FILES["csv"])
    if "ros2_yaml" in formats or "json" in formats:
        msg = joint_trajectory(robot, rows)
        if not all(np.all(np.isfinite(a)) for a in (rows.q, rows.qd, rows.qdd, rows.tau)):
            raise NonFiniteOutput("trajectory: non-finite joint values")
        if "ros2_yaml" in formats:
            dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
            buf = io.StringIO()
            yaml.dump(msg, buf, Dumper=dumper, default_flow_style=None, sort_keys=False, width=1 << 20)
            atomic_write_bytes(files.path(FILES["ros2_yaml"]), buf.getvalue().encode())
            written.append(FILES["ros2_yaml"])
        if "json" in formats:
            atomic_write_bytes(files.path(FILES["json"]), (json.dumps(msg, allow_nan=False) + "\n").encode())
            written.append(FILES["json"])
    return written
