"""The same chain as a Pinocchio model, for oracles and benchmarks (needs the optional ``pin`` package).

Modified DH joint i: placement SE3(Rx(alpha_{i-1}), [a_{i-1}, -sin(alpha_{i-1}) d_i, cos(alpha_{i-1}) d_i])
relative to the parent joint frame, then a revolute joint about its z axis (eq. 2.7 factored as
Rot_x Trans_x Trans_z Rot_z, where Trans_z and Rot_z commute). Joint offsets are not modelled in Pinocchio:
pass theta = q + theta_offset.
"""

from __future__ import annotations

import numpy as np

from trajax.robot import Robot


def build_model(robot: Robot):
    """A ``pinocchio.Model`` with the robot's kinematics, inertias and gravity."""
    import pinocchio as pin

    model = pin.Model()
    model.name = robot.name
    parent = 0
    alpha, a, d = (np.asarray(x, float) for x in (robot.alpha, robot.a, robot.d))
    for i in range(robot.n_joints):
        ca, sa = np.cos(alpha[i]), np.sin(alpha[i])
        rot = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
        placement = pin.SE3(rot, np.array([a[i], -sa * d[i], ca * d[i]]))
        joint = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        inertia = pin.Inertia(float(robot.mass[i]), np.asarray(robot.com[i], float),
                              np.asarray(robot.inertia[i], float))
        model.appendBodyToJoint(joint, inertia, pin.SE3.Identity())
        parent = joint
    model.gravity.linear = np.asarray(robot.gravity, float)
    return model
