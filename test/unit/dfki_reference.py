"""
An independent reference: the equations of the dfki double_pendulum plant, on its angles.

Written here from the equations that the dfki-ric-underactuated-lab/double_pendulum
project's plant (src/python/double_pendulum/model/plant.py, its "UnderactuatedLecture"
formulas) states, not from its code. Its second angle q2 is relative to link 1, and
its velocities are joint velocities. Nothing here comes from dpend_ros.core.model.physics.

M(q) ddq + C(q, dq) dq = G(q) + tau - F(dq), with
  M11 = I1 + I2 + m2 l1^2 + 2 m2 l1 r2 cos q2 + gr^2 Ir + Ir
  M12 = M21 = I2 + m2 l1 r2 cos q2 - gr Ir
  M22 = I2 + gr^2 Ir
  C = ((-2 m2 l1 r2 sin q2 dq2, -m2 l1 r2 sin q2 dq2), (m2 l1 r2 sin q2 dq1, 0))
  G = (-m1 g r1 sin q1 - m2 g (l1 sin q1 + r2 sin(q1 + q2)), -m2 g r2 sin(q1 + q2))
  F_i = b_i dq_i + cf_i atan(100 dq_i)
"""

import numpy as np


class DfkiPlant:
    """The dfki plant's dynamics for one design (SI units, its parameter names)."""

    def __init__(self, m, length, r, inertia, ir, gr, b, cf, g, friction=None):
        self.m, self.l, self.r, self.inertia = m, length, r, inertia
        self.ir, self.gr, self.b, self.cf, self.g = ir, gr, b, cf, g
        self.friction = friction or (lambda v: np.arctan(100.0 * v))

    def mass_matrix(self, q):
        m2, l1, r2, (i1, i2) = self.m[1], self.l[0], self.r[1], self.inertia
        ir, gr = self.ir, self.gr
        c2 = np.cos(q[1])
        m11 = i1 + i2 + m2 * l1 ** 2 + 2 * m2 * l1 * r2 * c2 + gr ** 2 * ir + ir
        m12 = i2 + m2 * l1 * r2 * c2 - gr * ir
        m22 = i2 + gr ** 2 * ir
        return np.array([[m11, m12], [m12, m22]])

    def coriolis(self, q, dq):
        m2, l1, r2 = self.m[1], self.l[0], self.r[1]
        h = m2 * l1 * r2 * np.sin(q[1])
        return np.array([[-2 * h * dq[1], -h * dq[1]], [h * dq[0], 0.0]])

    def gravity(self, q):
        (m1, m2), l1, (r1, r2), g = self.m, self.l[0], self.r, self.g
        return np.array([
            -m1 * g * r1 * np.sin(q[0]) - m2 * g * (l1 * np.sin(q[0]) + r2 * np.sin(q[0] + q[1])),
            -m2 * g * r2 * np.sin(q[0] + q[1])])

    def losses(self, dq):
        return np.asarray(self.b) * dq + np.asarray(self.cf) * self.friction(np.asarray(dq))

    def acceleration(self, q, dq, tau):
        """Return ddq (rad/s^2) for joint torques tau (N m)."""
        force = self.gravity(q) + np.asarray(tau) - self.coriolis(q, dq) @ dq - self.losses(dq)
        return np.linalg.solve(self.mass_matrix(q), force)

    def energy(self, q, dq):
        """Return T + V in J, the potential zero at the shoulder."""
        (m1, m2), l1, (r1, r2), g = self.m, self.l[0], self.r, self.g
        kinetic = 0.5 * dq @ self.mass_matrix(q) @ dq
        potential = (-m1 * g * r1 * np.cos(q[0])
                     - m2 * g * (l1 * np.cos(q[0]) + r2 * np.cos(q[0] + q[1])))
        return kinetic + potential
