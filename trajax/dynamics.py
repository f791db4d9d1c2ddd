"""Inverse dynamics by the recursive Newton–Euler algorithm (thesis section 2.2, eq. 2.19–2.27; Craig 1986
section 6.5), written for the general chain of ``trajax.robot`` (joint i turns about the unit axis u_i of its
own frame {i}; Craig's modified-DH form is the case u_i = z), and the energies used to check it.

Frames and units: every link quantity is expressed in its own frame {i}; omega rad/s, torques N m. Gravity
(``robot.gravity``, in the base frame {0}) enters as the base acceleration dv_0 = -g (eq. 2.27's usual
trick), so ``rnea(robot, q, 0, 0)`` is the gravity torque. Single-sample functions; batch with ``jax.vmap``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from trajax.kinematics import joint_transform, link_frames
from trajax.robot import Robot


def rnea(robot: Robot, q, qd, qdd):
    """Joint torques tau [n] (N m) for q [n] rad, qd [n] rad/s, qdd [n] rad/s^2 (eq. 2.19–2.27).

    Outward (i = 0..n-1, R = ^{i}R_{i+1}, P = ^{i}P_{i+1}, u = axis of joint i+1 in {i+1}; u = z in the
    thesis's equations):
      w_{i+1}  = R^T w_i + qd_{i+1} u                                       (2.19)
      dw_{i+1} = R^T dw_i + (R^T w_i) x qd_{i+1} u + qdd_{i+1} u            (2.20)
      dv_{i+1} = R^T (dw_i x P + w_i x (w_i x P) + dv_i)                    (2.21)
      dv_c     = dw x P_c + w x (w x P_c) + dv                              (2.22)
      F = m dv_c,  N = I_c dw + w x I_c w                                   (2.23, 2.24)
    Inward: f_i = R f_{i+1} + F_i, n_i = N_i + R n_{i+1} + P_c x F_i + P x (R f_{i+1}); tau_i = n_i . u
    (2.25–2.27). With every axis +z (static ``robot.z_axes``) u is the constant z and tau_i = n_i[2]: the
    same operations as the modified-DH recursion.
    """
    n = robot.n_joints
    theta = q + robot.theta_offset
    dtype = q.dtype
    z = jnp.array([0.0, 0.0, 1.0], dtype)
    axes = [z if robot.z_axes else robot.axis[i].astype(dtype) for i in range(n)]
    w = jnp.zeros(3, dtype)
    dw = jnp.zeros(3, dtype)
    dv = -robot.gravity.astype(dtype)
    rots, poss, forces, moments = [], [], [], []
    for i in range(n):
        rot, pos = joint_transform(robot, i, theta[i])
        rt = rot.T
        u = axes[i]
        dv = rt @ (jnp.cross(dw, pos) + jnp.cross(w, jnp.cross(w, pos)) + dv)
        w_in = rt @ w
        w = w_in + qd[i] * u
        dw = rt @ dw + jnp.cross(w_in, qd[i] * u) + qdd[i] * u
        pc = robot.com[i]
        dvc = jnp.cross(dw, pc) + jnp.cross(w, jnp.cross(w, pc)) + dv
        inertia = robot.inertia[i]
        forces.append(robot.mass[i] * dvc)
        moments.append(inertia @ dw + jnp.cross(w, inertia @ w))
        rots.append(rot)
        poss.append(pos)
    f = jnp.zeros(3, dtype)
    m = jnp.zeros(3, dtype)
    tau = [None] * n
    for i in reversed(range(n)):
        if i + 1 < n:
            rot_next, pos_next = rots[i + 1], poss[i + 1]
            f_next = rot_next @ f
            m_next = rot_next @ m + jnp.cross(pos_next, f_next)
        else:
            f_next = jnp.zeros(3, dtype)
            m_next = jnp.zeros(3, dtype)
        f = f_next + forces[i]
        m = moments[i] + m_next + jnp.cross(robot.com[i], forces[i])
        tau[i] = m[2] if robot.z_axes else m @ axes[i]
    return jnp.stack(tau)


def gravity_torque(robot: Robot, q):
    """g(q) = rnea(q, 0, 0) [n] N m."""
    zero = jnp.zeros_like(q)
    return rnea(robot, q, zero, zero)


def mass_matrix(robot: Robot, q):
    """M(q) [n, n] from n RNEA calls: column j = rnea(q, 0, e_j) - g(q)."""
    zero = jnp.zeros_like(q)
    g = gravity_torque(robot, q)
    eye = jnp.eye(q.shape[0], dtype=q.dtype)
    return jax.vmap(lambda e: rnea(robot, q, zero, e) - g, out_axes=1)(eye)


def com_positions(robot: Robot, q):
    """Centres of mass of the links in the base frame {0}: [n, 3] m."""
    rots, poss = link_frames(robot, q)
    return poss + jnp.einsum("nij,nj->ni", rots, robot.com)


def potential_energy(robot: Robot, q):
    """PE = -sum_i m_i g . p_ci (J), zero at the base frame's origin."""
    return -jnp.sum(robot.mass * (com_positions(robot, q) @ robot.gravity))


def kinetic_energy(robot: Robot, q, qd):
    """KE = 1/2 sum_i (m_i |v_ci|^2 + w_i^T R_i I_ci R_i^T w_i) (J), from the forward kinematics alone.

    Written independently of RNEA (velocities by forward-mode differentiation of the link frames), so that it
    can serve as the Lagrangian oracle for ``rnea``.
    """
    def frames(qq):
        rots, poss = link_frames(robot, qq)
        return rots, poss + jnp.einsum("nij,nj->ni", rots, robot.com)

    (rots, _), (drots, vcs) = jax.jvp(frames, (q,), (qd,))
    # Angular velocity in {0}: [w]x = dR R^T.
    skew = jnp.einsum("nij,nkj->nik", drots, rots)
    w = jnp.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=-1)
    inertia_world = jnp.einsum("nij,njk,nlk->nil", rots, robot.inertia, rots)
    rot_ke = 0.5 * jnp.einsum("ni,nij,nj->", w, inertia_world, w)
    lin_ke = 0.5 * jnp.sum(robot.mass * jnp.sum(vcs**2, axis=-1))
    return lin_ke + rot_ke
