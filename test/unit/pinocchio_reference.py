"""
An independent reference for the forced, damped dynamics: Pinocchio's rigid-body algorithms.

The double pendulum is built as the serial chain a robotics user would write: two
revolute joints about (0, -1, 0), links along -z with their centres of mass r from their
joints and their rotational inertia about the centre of mass (the inertia I about the
joint less m r^2, by the parallel-axis theorem), and the elbow joint measured relative to
link 1. Then x and z of the chain are x and y of physics.positions, q = (phi1,
phi2 - phi1), and the joint torques are the motor torques less damping and friction at
each joint. Nothing here comes from dpend_ros.core.model.physics.

The motor inertia Ir behind gear ratio gr enters the dfki plant's mass matrix on q as
gr^2 Ir on both diagonal entries (Pinocchio's armature) plus the constant
((Ir, -gr Ir), (-gr Ir, 0)), which no armature expresses and is added here as it is.
"""

import numpy as np
import pinocchio
from scipy.integrate import solve_ivp

AXIS = np.array([0.0, -1.0, 0.0])
#: The relative joint angles q from the absolute angles: q = A^-1 phi.
A = np.array([[1.0, 0.0], [1.0, 1.0]])


def build_model(m, length, r, inertia, g, armature):
    """
    Return the Pinocchio model of the chain; its gravity is g (m/s^2) along -z.

    :param m: link masses (kg); length: lengths (m); r: joint to centre-of-mass distances (m);
        inertia: inertias about the joints (kg m^2); armature: per joint (kg m^2)
    """
    model = pinocchio.Model()
    model.gravity.linear = np.array([0.0, 0.0, -g])
    shoulder = model.addJoint(0, pinocchio.JointModelRevoluteUnaligned(AXIS),
                              pinocchio.SE3.Identity(), 'joint1')
    model.appendBodyToJoint(shoulder, link(m[0], r[0], inertia[0]), pinocchio.SE3.Identity())
    elbow_at = pinocchio.SE3(np.eye(3), np.array([0.0, 0.0, -length[0]]))
    elbow = model.addJoint(shoulder, pinocchio.JointModelRevoluteUnaligned(AXIS), elbow_at,
                           'joint2')
    model.appendBodyToJoint(elbow, link(m[1], r[1], inertia[1]), pinocchio.SE3.Identity())
    model.armature = np.asarray(armature, dtype=float)
    return model


def link(mass, com, inertia):
    """Return a link's spatial inertia: centre of mass com (m) down -z, I about the joint."""
    about_com = inertia - mass * com * com  # the parallel-axis theorem
    return pinocchio.Inertia(mass, np.array([0.0, 0.0, -com]), about_com * np.eye(3))


class Reference:
    """Forced dynamics of the chain with joint damping and smoothed Coulomb friction."""

    def __init__(self, m1, m2, l1, l2, g, r=None, inertia=None, ir=0.0, gr=6.0,
                 b=(0.0, 0.0), cf=(0.0, 0.0), v_f=0.01, shape=np.tanh):
        r = (l1, l2) if r is None else r
        if inertia is None:
            inertia = (m1 * r[0] ** 2, m2 * r[1] ** 2)
        self.model = build_model((m1, m2), (l1, l2), r, inertia, g,
                                 (gr * gr * ir, gr * gr * ir))
        self.data = self.model.createData()
        self.extra = np.array([[ir, -gr * ir], [-gr * ir, 0.0]])
        self.b = np.asarray(b, dtype=float)
        self.cf = np.asarray(cf, dtype=float)
        self.v_f = v_f
        self.shape = shape

    def joint_torques(self, v, tau):
        """Motor torques less damping and friction, at joint velocities v (rad/s)."""
        return (np.asarray(tau, dtype=float) - self.b * v
                - self.cf * self.shape(v / self.v_f))

    def mass_matrix(self, q):
        """Return the mass matrix on q (kg m^2): Pinocchio's, armature included, + extra."""
        mass = pinocchio.crba(self.model, self.data, q)
        return np.triu(mass) + np.triu(mass, 1).T + self.extra

    def acceleration(self, q, v, tau):
        """Return ddq (rad/s^2): the articulated-body algorithm, or M^-1 (tau - h) with Ir."""
        torques = self.joint_torques(v, tau)
        if not self.extra.any():
            return pinocchio.aba(self.model, self.data, q, v, torques)
        bias = pinocchio.nonLinearEffects(self.model, self.data, q, v)
        return np.linalg.solve(self.mass_matrix(q), torques - bias)

    def canonical_rates(self, phi, p, tau):
        """
        Hamilton's (dphi/dt, dp/dt) in absolute angles, from Pinocchio's quantities.

        The momenta conjugate to q are p_q = M(q) v = A^T p. Their rate is
        M ddq + Mdot v, with Mdot = C + C^T for Pinocchio's Coriolis matrix C.
        """
        q = np.linalg.solve(A, phi)
        p_q = A.T @ p
        mass = self.mass_matrix(q)
        v = np.linalg.solve(mass, p_q)
        ddq = self.acceleration(q, v, tau)
        coriolis = pinocchio.computeCoriolisMatrix(self.model, self.data, q, v)
        dp_q = mass @ ddq + (coriolis + coriolis.T) @ v
        return A @ v, np.linalg.solve(A.T, dp_q)

    def trajectory(self, phi0, omega0, tau, t_eval, rtol=1e-12, atol=1e-12):
        """Absolute angles (rows phi1, phi2) at t_eval (s), by DOP853, torques constant."""
        q0 = np.linalg.solve(A, phi0)
        v0 = np.linalg.solve(A, omega0)

        def rhs(_t, y):
            return np.concatenate([y[2:], self.acceleration(y[:2], y[2:], tau)])

        t_eval = np.asarray(t_eval, dtype=float)
        sol = solve_ivp(rhs, (0.0, float(t_eval[-1])), np.concatenate([q0, v0]),
                        method='DOP853', t_eval=t_eval, rtol=rtol, atol=atol)
        assert sol.success, sol.message
        return A @ sol.y[:2]
