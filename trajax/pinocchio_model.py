"""The same chain as a Pinocchio model, for oracles and benchmarks (needs the optional ``pin`` package).

General chain (``trajax.robot``): joint i is placed at SE3(joint_rot_i, joint_xyz_i) relative to the parent
joint frame and turns about its axis (RZ for +z, as every DH robot; RX / RY for the other unit axes;
RevoluteUnaligned otherwise). For a modified-DH robot the placement is SE3(Rx(alpha_{i-1}), [a_{i-1},
-sin(alpha_{i-1}) d_i, cos(alpha_{i-1}) d_i]) (eq. 2.7 factored as Rot_x Trans_x Trans_z Rot_z, where Trans_z
and Rot_z commute). Joint offsets are not modelled in Pinocchio: pass theta = q + theta_offset. The base and
tool poses are not part of the model (gravity is given in frame {0}).
"""

from __future__ import annotations

import numpy as np

from trajax.robot import Robot


def _joint_model(pin, axis: np.ndarray):
    for k, model in enumerate((pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)):
        unit = np.zeros(3)
        unit[k] = 1.0
        if np.array_equal(axis, unit):
            return model()
    return pin.JointModelRevoluteUnaligned(np.asarray(axis, float))


def build_model(robot: Robot):
    """A ``pinocchio.Model`` with the robot's kinematics, inertias and gravity."""
    import pinocchio as pin  # optional (the test and bench extras' pin)

    model = pin.Model()
    model.name = robot.name
    parent = 0
    joint_rot, joint_xyz, axis = (np.asarray(x, float) for x in (robot.joint_rot, robot.joint_xyz, robot.axis))
    for i in range(robot.n_joints):
        placement = pin.SE3(joint_rot[i], joint_xyz[i])
        joint = model.addJoint(parent, _joint_model(pin, axis[i]), placement, f"joint{i + 1}")
        inertia = pin.Inertia(float(robot.mass[i]), np.asarray(robot.com[i], float),
                              np.asarray(robot.inertia[i], float))
        model.appendBodyToJoint(joint, inertia, pin.SE3.Identity())
        parent = joint
    model.gravity.linear = np.asarray(robot.gravity, float)
    return model
