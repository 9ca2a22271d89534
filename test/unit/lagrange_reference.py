"""
An independent reference: the Newton/Lagrange form in (phi, omega), solved by DOP853.

It shares no code with dpend_ros.core.model.physics: the mass-matrix equations are written out here
from the Lagrangian L = T - U and solved with numpy, so an error in the Hamiltonian
derivation cannot hide in both.
"""

import numpy as np
from scipy.integrate import solve_ivp

TIGHT = 1e-12


def lagrange_rhs(m1, m2, l1, l2, g):
    """Return f(t, y) for y = (phi1, phi2, omega1, omega2)."""
    total = m1 + m2

    def rhs(_t, y):
        phi1, phi2, w1, w2 = y
        s = np.sin(phi1 - phi2)
        c = np.cos(phi1 - phi2)
        mass = np.array([[total * l1 * l1, m2 * l1 * l2 * c],
                         [m2 * l1 * l2 * c, m2 * l2 * l2]])
        force = np.array([-m2 * l1 * l2 * s * w2 * w2 - total * g * l1 * np.sin(phi1),
                          m2 * l1 * l2 * s * w1 * w1 - m2 * g * l2 * np.sin(phi2)])
        dw1, dw2 = np.linalg.solve(mass, force)
        return [w1, w2, dw1, dw2]

    return rhs


def reference_solution(y0, t_eval, m1, m2, l1, l2, g, rtol=TIGHT, atol=TIGHT):
    """Angles and velocities (rows phi1, phi2, omega1, omega2) at the times t_eval (s)."""
    t_eval = np.asarray(t_eval, dtype=float)
    sol = solve_ivp(lagrange_rhs(m1, m2, l1, l2, g), (0.0, float(t_eval[-1])), y0,
                    method='DOP853', t_eval=t_eval, rtol=rtol, atol=atol)
    assert sol.success, sol.message
    return sol.y


def lagrange_energy(y, m1, m2, l1, l2, g):
    """T + U (J) from (phi1, phi2, omega1, omega2), written out from the Lagrangian."""
    phi1, phi2, w1, w2 = y
    t = (0.5 * (m1 + m2) * l1 ** 2 * w1 ** 2 + 0.5 * m2 * l2 ** 2 * w2 ** 2
         + m2 * l1 * l2 * w1 * w2 * np.cos(phi1 - phi2))
    u = -(m1 + m2) * g * l1 * np.cos(phi1) - m2 * g * l2 * np.cos(phi2)
    return t + u
