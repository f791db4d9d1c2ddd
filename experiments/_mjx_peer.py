"""MuJoCo MJX as a batched inverse-dynamics peer of ``trajax.dynamics.rnea`` (``bench_throughput.py``).

The robot goes to MuJoCo through URDF: ``trajax.urdf.robot_to_urdf`` writes it (root link ``world`` = the
routes' frame, joint offsets folded into the origins, so MuJoCo's qpos is trajax's q), with a ``<mujoco>``
block fixing the compiler options that could change the model: ``fusestatic`` (merges the massless
``base_link`` and ``tool0`` into their parents, which carry no inertia of their own here, so nothing changes),
``discardvisual``, ``balanceinertia="false"`` (an inertia is never altered) and ``inertiafromgeom="false"``
(the URDF's <inertial> only). After loading, every setting that adds torque beyond the rigid-body dynamics is
set explicitly: armature, damping, frictionloss and springs 0, gravity the robot's (in the world), the Euler
integrator (mj_inverse then gives M qacc + c(q, qd); the implicit integrators fold damping into M), no
contacts or constraints. ``model_check`` compares MuJoCo's compiled masses, centres of mass and inertia
tensors (body_inertia is principal, rotated by body_iquat) with the robot's.

Import this module only when ``mujoco`` is importable (``bench_throughput`` checks first).
"""

from __future__ import annotations

import jax
import mujoco
import numpy as np
from mujoco import mjx

from trajax.urdf import robot_to_urdf

COMPILER = ('  <mujoco><compiler fusestatic="true" discardvisual="true" balanceinertia="false" '
            'inertiafromgeom="false" angle="radian"/></mujoco>')


def mujoco_model(robot) -> mujoco.MjModel:
    """The robot as an MjModel with every non-rigid-body term switched off (see the module docstring)."""
    text = robot_to_urdf(robot)
    head, sep, rest = text.partition(">\n  <link")  # after the opening <robot ...> tag
    model = mujoco.MjModel.from_xml_string(head + ">\n" + COMPILER + "\n  <link" + rest)
    model.dof_armature[:] = 0.0
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.jnt_stiffness[:] = 0.0
    model.opt.gravity[:] = np.asarray(robot.base_rot) @ np.asarray(robot.gravity)  # {0} -> world
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    return model


def model_check(model: mujoco.MjModel, robot) -> dict:
    """MuJoCo's compiled inertial data of the moving bodies against the robot's (max abs differences)."""
    n = robot.n_joints
    bodies = [int(model.jnt_bodyid[j]) for j in range(model.njnt)]
    mass = np.asarray(model.body_mass)[bodies]
    com = np.asarray(model.body_ipos)[bodies]
    inertia = []
    for b in bodies:
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.body_iquat[b])
        rot = rot.reshape(3, 3)
        inertia.append(rot @ np.diag(model.body_inertia[b]) @ rot.T)
    inertia = np.array(inertia)
    return {"nbody": int(model.nbody), "njnt": int(model.njnt), "nv": int(model.nv), "n_joints": n,
            "mass_max_abs_diff_kg": float(np.max(np.abs(mass - np.asarray(robot.mass)))),
            "com_max_abs_diff_m": float(np.max(np.abs(com - np.asarray(robot.com)))),
            "inertia_max_abs_diff_kg_m2": float(np.max(np.abs(inertia - np.asarray(robot.inertia)))),
            "total_mass_kg": float(np.sum(model.body_mass)), "robot_total_mass_kg": float(np.sum(robot.mass)),
            "armature": float(np.max(np.abs(model.dof_armature))), "damping": float(np.max(np.abs(model.dof_damping))),
            "frictionloss": float(np.max(np.abs(model.dof_frictionloss))),
            "gravity": [float(x) for x in model.opt.gravity], "integrator": "Euler"}


def batched_inverse(model: mujoco.MjModel):
    """jit(vmap(mjx.inverse)): (q [B, nv], qd [B, nv], qdd [B, nv]) -> qfrc_inverse [B, nv]."""
    mx = mjx.put_model(model)
    dx = mjx.make_data(mx)

    def one(q, qd, qdd):
        return mjx.inverse(mx, dx.replace(qpos=q, qvel=qd, qacc=qdd)).qfrc_inverse

    return jax.jit(jax.vmap(one))


def cpu_inverse(model: mujoco.MjModel, q, qd, qdd) -> np.ndarray:
    """MuJoCo's C mj_inverse, one state at a time (the agreement of MJX with its own C engine)."""
    data = mujoco.MjData(model)
    out = np.empty_like(np.asarray(q))
    for i in range(len(out)):
        data.qpos[:], data.qvel[:], data.qacc[:] = q[i], qd[i], qdd[i]
        mujoco.mj_inverse(model, data)
        out[i] = data.qfrc_inverse
    return out


def versions() -> dict:
    import importlib.metadata as md

    out = {"mujoco": mujoco.__version__}
    try:
        out["mujoco_mjx"] = md.version("mujoco-mjx")
    except md.PackageNotFoundError:
        pass
    return out
