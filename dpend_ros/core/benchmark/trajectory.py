"""
The dfki project's trajectory of a run: its arrays and its CSV format.

A run's rows are in the dfki double_pendulum project's coordinates, pos2 and vel2 relative
to link 1, so that its tools read our runs and ours read theirs
(:data:`TRAJECTORY_COLUMNS`, as utils/csv_trajectory.py's save_trajectory writes them).
Units: s, rad, rad/s, N m.
"""

from dataclasses import dataclass

import numpy as np

#: The dfki trajectory CSV's columns (utils/csv_trajectory.py's save_trajectory).
TRAJECTORY_COLUMNS = ('time', 'pos1', 'pos2', 'vel1', 'vel2', 'tau1', 'tau2', 'pos_meas1',
                      'pos_meas2', 'vel_meas1', 'vel_meas2', 'tau_con1', 'tau_con2')


@dataclass
class Trajectory:
    """
    A run in the dfki project's coordinates: arrays of shape (N,), (N, 4) and (N, 2).

    ``x`` the true states and ``x_meas`` the measured ones, (q1, q2, dq1, dq2) in rad and
    rad/s with q2 relative; ``u`` the torques applied over each step and ``u_con`` the
    controller's, N m; ``t`` the times (s).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    x_meas: np.ndarray
    u_con: np.ndarray
    #: The true state after the last step, at t_final (not a row of the CSV).
    x_final: np.ndarray = None
    #: v3's knocks, (start, end) in s (not in the CSV); None for v1 and v2.
    intervals: list = None

    def rows(self):
        """Return the (N, 13) array of :data:`TRAJECTORY_COLUMNS`."""
        return np.column_stack([self.t, self.x, self.u, self.x_meas, self.u_con])

    def save(self, path):
        """Write the dfki trajectory CSV (full precision, their header, no comment mark)."""
        np.savetxt(path, self.rows(), delimiter=',', header=','.join(TRAJECTORY_COLUMNS),
                   comments='', fmt='%.17g')

    @classmethod
    def load(cls, path):
        """
        Read a dfki trajectory CSV, ours or theirs: the columns are found by name.

        :raises ValueError: naming the file and the missing columns
        """
        with open(path, encoding='utf-8') as f:
            header = f.readline().strip().lstrip('#').strip().split(',')
        missing = [c for c in TRAJECTORY_COLUMNS if c not in header]
        if missing:
            raise ValueError(f"{path} lacks the column(s) {', '.join(missing)} of a dfki "
                             'trajectory CSV')
        data = np.loadtxt(path, delimiter=',', skiprows=1, ndmin=2)
        col = {name: data[:, header.index(name)] for name in TRAJECTORY_COLUMNS}

        def stack(*names):
            return np.column_stack([col[n] for n in names])
        return cls(col['time'], stack('pos1', 'pos2', 'vel1', 'vel2'), stack('tau1', 'tau2'),
                   stack('pos_meas1', 'pos_meas2', 'vel_meas1', 'vel_meas2'),
                   stack('tau_con1', 'tau_con2'))
