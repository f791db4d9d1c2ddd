"""The benchmark's peer: the trajectory pipeline as a user would write it without trajax, with NumPy and
Pinocchio (closed-form IK in NumPy vectorised over the samples, joint rates by central finite differences
``np.gradient``, ``pin.rnea`` per sample, energy by the trapezoid rule).

Only the robot's parameters (a ``trajax.robot.Robot``, converted to NumPy once) and the route's end points
come from trajax. Conventions as in trajax: modified DH (Craig 1986), theta_i = q_i + theta_offset_i, the
tool pose in the world frame, frame {0} at ``base_xyz``. The IK formulas are those of trajax/kinematics.py
(PUMA class), ported line by line.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
import pinocchio as pin


class Chain(NamedTuple):
    """NumPy copy of the robot parameters (modified DH rows i = 0..5: alpha_{i-1}, a_{i-1}, d_i)."""

    alpha: np.ndarray
    a: np.ndarray
    d: np.ndarray
    theta_offset: np.ndarray
    tau_max: np.ndarray
    qd_max: np.ndarray
    base_xyz: np.ndarray
    tool_xyz: np.ndarray


def chain_of(robot) -> Chain:
    f = lambda x: np.asarray(x, np.float64)
    return Chain(f(robot.alpha), f(robot.a), f(robot.d), f(robot.theta_offset), f(robot.tau_max),
                 f(robot.qd_max), f(robot.base_xyz), f(robot.tool_xyz))


def build_model(robot) -> pin.Model:
    """Pinocchio model of the same chain (``trajax.pinocchio_model.build_model``, shared with the tests)."""
    from trajax.pinocchio_model import build_model as _build

    return _build(robot)


def octic(u, m):
    """sigma, sigma', sigma'' of the octic profile (eq. 2.89/2.90) at u [N]."""
    c = np.array([0.0, 0.0, 0.0, 70.0 - 32.0 * m, -315.0 + 160.0 * m, 546.0 - 288.0 * m, -420.0 + 224.0 * m,
                  120.0 - 64.0 * m])
    p = np.polynomial.Polynomial(c)
    return p(u), p.deriv(1)(u), p.deriv(2)(u)


def _sqrt0(x):
    return np.sqrt(np.maximum(x, 0.0))


def arm_solution(ch: Chain, position, rotation, sigma, e):
    """theta_1..3 (DH) and the wrist quantities at positions [N, 3] (world) for one fixed rotation [3, 3]."""
    a1, a2, a3, d4 = ch.a[1], ch.a[2], ch.a[3], ch.d[3]
    d_off = ch.d[1] + ch.d[2]
    p = position - ch.base_xyz - rotation @ ch.tool_xyz - ch.d[5] * rotation[:, 2]
    px, py, pz = p[:, 0], p[:, 1], p[:, 2] - ch.d[0]
    rad1 = px**2 + py**2 - d_off**2
    t1 = np.arctan2(py, px) - np.arctan2(d_off, sigma * _sqrt0(rad1))
    c1, s1 = np.cos(t1), np.sin(t1)
    x = c1 * px + s1 * py - a1
    k = (x**2 + pz**2 - a2**2 - a3**2 - d4**2) / (2.0 * a2)
    rad3 = a3**2 + d4**2 - k**2
    t3 = np.arctan2(a3, d4) - np.arctan2(k, e * _sqrt0(rad3))
    c3, s3 = np.cos(t3), np.sin(t3)
    t2 = np.arctan2(-pz, x) - np.arctan2(a3 * s3 + d4 * c3, a2 + a3 * c3 - d4 * s3)
    c23, s23 = np.cos(t2 + t3), np.sin(t2 + t3)
    x3 = np.stack([c1 * c23, s1 * c23, -s23], axis=1)
    z3 = np.stack([-s1, c1, np.zeros_like(c1)], axis=1)
    y3 = np.stack([-c1 * s23, -s1 * s23, -c23], axis=1)
    appr = rotation[:, 2]
    elbow_x, elbow_z = a2 * np.cos(t2), -a2 * np.sin(t2)
    height = (elbow_z * x - pz * elbow_x) * np.where(x >= 0, 1.0, -1.0)
    return dict(t1=t1, t2=t2, t3=t3, A=z3 @ appr, B=-(x3 @ appr), c5=y3 @ appr, x3=x3, z3=z3, height=height,
                reach=(rad1 >= 0) & (rad3 >= 0))


def ik_path(ch: Chain, positions, rotation, branch=(1, 1, 1)):
    """q [N, 6] (rad) along the positions, branch (shoulder, elbow, wrist) at the first one; theta_4 follows
    a continuous reference so that the wrist singularity is passed by a sign change of theta_5."""
    sigma = float(branch[0])
    up = arm_solution(ch, positions[:1], rotation, sigma, 1.0)["height"][0] > 0
    e = 1.0 if up == (branch[1] > 0) else -1.0
    arm = arm_solution(ch, positions, rotation, sigma, e)
    singular = arm["A"] ** 2 + arm["B"] ** 2 < 1e-24
    phi = np.arctan2(np.where(singular, 0.0, arm["A"]), np.where(singular, 1.0, arm["B"]))
    start = 0.0 if singular[0] else (phi[0] if branch[2] > 0 else phi[0] + np.pi)
    start = np.pi - np.mod(np.pi - start, 2 * np.pi)
    idx = np.maximum.accumulate(np.where(singular, 0, np.arange(len(phi))))
    ref = np.where(singular[idx], start, phi[idx])
    ref = np.unwrap(ref, period=np.pi)
    ref = ref + np.pi * np.round((start - ref[0]) / np.pi)
    t4 = np.where(singular, ref, phi + np.pi * np.round((ref - phi) / np.pi))
    s4, c4 = np.sin(t4), np.cos(t4)
    t5 = np.arctan2(s4 * arm["A"] + c4 * arm["B"], arm["c5"])
    n, o = rotation[:, 0], rotation[:, 1]
    t6 = np.arctan2(-s4 * (arm["x3"] @ n) - c4 * (arm["z3"] @ n), -s4 * (arm["x3"] @ o) - c4 * (arm["z3"] @ o))
    q = np.stack([arm["t1"], arm["t2"], arm["t3"], t4, t5, t6], axis=1) - ch.theta_offset
    q = np.unwrap(q, axis=0)
    q0 = np.pi - np.mod(np.pi - q[0], 2 * np.pi)
    return q - (q[0] - q0), bool(np.all(arm["reach"]))


class PeerResult(NamedTuple):
    energy: float
    max_torque_ratio: float
    max_speed_ratio: float
    feasible: bool
    times: dict  # s per stage: ik, derivatives, rnea, energy


def evaluate(model, data, ch: Chain, start, end, rotation, index_m: float, tf: float, samples: int,
             branch=(1, 1, 1)) -> PeerResult:
    """One trajectory: octic profile along the segment start -> end, IK, finite differences, RNEA, energy."""
    t0 = time.perf_counter()
    u = np.linspace(0.0, 1.0, samples)
    sigma, _, _ = octic(u, index_m)
    t = u * tf
    positions = start + np.outer(sigma, end - start)
    q, reach = ik_path(ch, positions, rotation, branch)
    t1 = time.perf_counter()
    qd = np.gradient(q, t, axis=0)
    qdd = np.gradient(qd, t, axis=0)
    t2 = time.perf_counter()
    theta = q + ch.theta_offset
    tau = np.empty_like(q)
    for i in range(samples):
        tau[i] = pin.rnea(model, data, theta[i], qd[i], qdd[i])
    t3 = time.perf_counter()
    power = np.sum(np.abs(tau) * np.abs(qd), axis=1)
    dt = tf / (samples - 1)
    energy = float(dt * (power.sum() - 0.5 * (power[0] + power[-1])))
    torque = float(np.max(np.abs(tau) / ch.tau_max))
    speed = float(np.max(np.abs(qd) / ch.qd_max))
    t4 = time.perf_counter()
    feasible = reach and np.isfinite(energy) and torque <= 1.0 and speed <= 1.0
    return PeerResult(energy, torque, speed, bool(feasible),
                      {"ik": t1 - t0, "derivatives": t2 - t1, "rnea": t3 - t2, "energy": t4 - t3})
