"""Dwells: the drives holding the arm at rest between moves, and what a dwell costs.

Under the thesis's objective (eq. 5.2, |tau| |qd| integrated) a dwell costs nothing; under the drive model
(``trajax.drives``) it costs the copper loss of holding the configuration against gravity.

Units: rad, N m, A, W, s, J.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from trajax.aot import persistent_jit
from trajax.drives import bus_power, drive_torque, motor_current
from trajax.dynamics import gravity_torque
from trajax.xla_options import ONE_SHOT


class Holding(NamedTuple):
    """The drives holding the arm at rest (a dwell after a move)."""

    torque: np.ndarray  # [n] N m, the drive torque tau_d = g(q)
    current: np.ndarray  # [n] A, tau_d / (N k_t) (motor side)
    power: float  # W, the bus power sum_i R_i i_i^2


def holding(robot, q) -> Holding:
    """Holding the configuration q [n] rad at rest: qd = qdd = 0, so the drive torque (``trajax.drives``) is
    the gravity torque g(q) = rnea(q, 0, 0) (the rotor-inertia and viscous terms vanish with qdd and qd, and
    Coulomb friction at standstill counts 0, ``trajax.drives.coulomb_sign``), and the bus power is the copper
    loss sum_i R_i i_i^2 (no motion: no mechanical power, nothing to regenerate). Without drives (the
    thesis's rigid-body model) the power is tau . qd = 0. A dwell of d s costs power * d J of electrical energy
    (``dwell_energy``); under the thesis's objective, eq. 5.2 (|tau| |qd| integrated), it costs nothing."""
    tau, current, power = _holding_terms(robot, jnp.asarray(q, jnp.float64))
    return Holding(np.asarray(tau), np.asarray(current), float(power))


@persistent_jit(compiler_options=ONE_SHOT)
def _holding_terms(robot, q):
    """``holding``'s (torque [n], current [n], power ()) as one compiled program."""
    zero = jnp.zeros_like(q)
    tau = drive_torque(robot, gravity_torque(robot, q), zero, zero)
    return tau, motor_current(robot, tau), bus_power(robot, tau, zero)


def dwell_energy(robot, q, dwell_s: float) -> dict:
    """A dwell of ``dwell_s`` s at q [n] rad: {"thesis": 0.0, "electrical": holding power * dwell_s} (J)."""
    return {"thesis": 0.0, "electrical": holding(robot, q).power * float(dwell_s)}

