"""The drive model: gears, rotor inertia, friction, copper losses and a shared DC bus with regeneration
(the thesis's objective eq. 5.2 counts only the joints' mechanical power).

Per joint i (parameters in ``trajax.robot.Robot``; the defaults N = 1, J_m = b = f = R = 0 give the thesis's
rigid-body model exactly):
  drive torque at the joint  tau_d = tau_rnea + N^2 J_m qdd + b qd + f sign(qd)    N m, sign(0) = 0
                             (|qd| <= STANDSTILL qd_max counts as 0: ``coulomb_sign``)
  motor current              i = tau_d / (N k_t)                                 A
  power into drive i         P_i = tau_d qd + R i^2                              W
  bus power                  P = sum_i P_i                                       W (one DC bus)
  electrical energy          E_elec = int max(P, 0) dt - eta int max(-P, 0) dt  J
with N the gear ratio (motor turns per joint turn), J_m the rotor inertia (motor side, kg m^2), b the viscous
coefficient (joint side, N m s/rad), f the Coulomb friction (joint side, N m), R the winding resistance (ohm),
k_t the torque constant (motor side, N m/A), eta the regeneration efficiency in [0, 1] (0: braking energy is
burnt in the brake resistor). Integrals use the evaluators' trapezoid rule over the N uniform samples.

Energy balance (``breakdown``): sum_i tau_d qd = d/dt (KE_links + KE_rotors + PE) + sum_i (b qd^2 + f |qd|), so
rest to rest with eta = 1, E_elec = dPE + friction loss + copper loss (up to the quadrature error). With
eta < 1 the difference, (1 - eta) int max(-P, 0) dt, is burnt in the resistor.

Pure single-trajectory functions of per-sample arrays ([N, n] or [n]); batch with ``jax.vmap``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from trajax.dynamics import kinetic_energy, potential_energy
from trajax.robot import Robot


# A joint speed |qd| <= STANDSTILL qd_max counts as zero in the Coulomb term (sign(0) = 0): the round-off of a
# speed that is zero (the octic profile's sigma'(1) evaluates to ~1e-16, not 0; a joint that does not move has
# q' = +-0) must not switch the full friction torque, and with it a copper loss, on and off at random. Real
# motions are far above it (the first sample after the start of a 1001-sample octic move: ~1e-9 qd_max).
STANDSTILL = 1e-12


def coulomb_sign(robot: Robot, qd):
    """sign(qd) [..., n] with |qd| <= STANDSTILL qd_max counted as 0."""
    return jnp.where(jnp.abs(qd) > STANDSTILL * robot.qd_max, jnp.sign(qd), 0.0)


def drive_torque(robot: Robot, tau, qd, qdd):
    """tau_d [..., n] N m from the rigid-body torque tau [..., n], qd [..., n] rad/s, qdd [..., n] rad/s^2.

    Without drives (``robot.has_drives`` False) tau itself (the thesis's arithmetic bit for bit)."""
    if not robot.has_drives:
        return tau
    n2jm = robot.gear_ratio**2 * robot.rotor_inertia
    return tau + n2jm * qdd + robot.viscous * qd + robot.coulomb * coulomb_sign(robot, qd)


def motor_current(robot: Robot, tau_d):
    """i [..., n] A = tau_d / (N k_t) (motor side)."""
    return tau_d / (robot.gear_ratio * robot.torque_constant)


def copper_power(robot: Robot, tau_d):
    """R i^2 [..., n] W per drive."""
    if not robot.has_drives:
        return jnp.zeros_like(tau_d)
    return robot.resistance * jnp.square(motor_current(robot, tau_d))


def drive_power(robot: Robot, tau_d, qd):
    """P_i [..., n] W = tau_d qd + R i^2."""
    if not robot.has_drives:
        return tau_d * qd
    return tau_d * qd + copper_power(robot, tau_d)


def bus_power(robot: Robot, tau_d, qd):
    """P [...] W = sum_i P_i (the drives share one DC bus)."""
    return jnp.sum(drive_power(robot, tau_d, qd), axis=-1)


def trapezoid(y, dt):
    """Trapezoid rule over uniform samples along axis 0: y [N, ...], dt s -> [...] (the evaluators' rule)."""
    return dt * (jnp.sum(y, axis=0) - 0.5 * (y[0] + y[-1]))


def electrical_energy(robot: Robot, power, dt):
    """E_elec J from bus power samples power [N] W at spacing dt s: int max(P, 0) - eta int max(-P, 0)."""
    drawn = trapezoid(jnp.maximum(power, 0.0), dt)
    returned = trapezoid(jnp.maximum(-power, 0.0), dt)
    return drawn - robot.regen_efficiency * returned


class EnergyBreakdown(NamedTuple):
    """Where one trajectory's energy goes (J; trapezoid rule over the samples)."""

    electrical: jnp.ndarray  # () E_elec = drawn - regenerated
    thesis: jnp.ndarray  # () eq. 5.2 with tau_d: sum_i int |tau_d| |qd| dt
    drawn: jnp.ndarray  # () int max(P, 0) dt, taken from the bus
    returned: jnp.ndarray  # () int max(-P, 0) dt, fed back by braking
    regenerated: jnp.ndarray  # () eta * returned, credited
    resistor: jnp.ndarray  # () (1 - eta) * returned, burnt in the brake resistor
    delta_pe: jnp.ndarray  # () PE(end) - PE(start)
    delta_ke: jnp.ndarray  # () link + rotor kinetic energy, end - start (0 rest to rest)
    friction: jnp.ndarray  # () int sum_i (b qd^2 + f |qd|) dt
    copper: jnp.ndarray  # () int sum_i R i^2 dt


def breakdown(robot: Robot, tau_d, qd, dt, pe_start=0.0, pe_end=0.0, ke_start=0.0, ke_end=0.0):
    """The energy breakdown of one trajectory from per-sample drive torques tau_d [N, n] (``drive_torque``),
    qd [N, n] and the sample spacing dt s. ``pe_*`` / ``ke_*``: potential / link kinetic energies at the ends
    (J), passed in by the caller (``trajax.dynamics``); the rotors' 1/2 N^2 J_m qd^2 is added here."""
    power = bus_power(robot, tau_d, qd)
    drawn = trapezoid(jnp.maximum(power, 0.0), dt)
    returned = trapezoid(jnp.maximum(-power, 0.0), dt)
    eta = robot.regen_efficiency
    rotor = 0.5 * robot.gear_ratio**2 * robot.rotor_inertia
    rotor_ke = jnp.sum(rotor * jnp.square(qd), axis=-1)
    friction = jnp.sum(robot.viscous * jnp.square(qd) + robot.coulomb * coulomb_sign(robot, qd) * qd, axis=-1)
    copper = jnp.sum(copper_power(robot, tau_d), axis=-1)
    thesis = jnp.sum(jnp.abs(tau_d) * jnp.abs(qd), axis=-1)
    return EnergyBreakdown(
        electrical=drawn - eta * returned, thesis=trapezoid(thesis, dt), drawn=drawn, returned=returned,
        regenerated=eta * returned, resistor=(1.0 - eta) * returned, delta_pe=jnp.asarray(pe_end - pe_start),
        delta_ke=jnp.asarray(ke_end - ke_start) + rotor_ke[-1] - rotor_ke[0], friction=trapezoid(friction, dt),
        copper=trapezoid(copper, dt))


def trajectory_breakdown(robot: Robot, q, qd, tau_d, dt) -> EnergyBreakdown:
    """``breakdown`` of one sampled trajectory q, qd, tau_d [N, n] with the end energies from
    ``trajax.dynamics`` (potential and link kinetic energy at the first and last samples); its compiled
    program: ``trajax.compiled.trajectory_breakdown``."""
    return breakdown(robot, tau_d, qd, dt, potential_energy(robot, q[0]), potential_energy(robot, q[-1]),
                     kinetic_energy(robot, q[0], qd[0]), kinetic_energy(robot, q[-1], qd[-1]))
