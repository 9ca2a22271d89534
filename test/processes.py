"""The package's installed executables, run as the user runs them, with their output kept."""

import os
import signal
import subprocess
import tempfile
import time


def executable(name, install=None):
    """
    Path of an executable of dpend_ros, found the way `ros2 run` finds it.

    ``install``: the prefix of another build of the package (install/dpend_ros of another
    tree, as bench_lockstep's A/B run has it), instead of the one on AMENT_PREFIX_PATH.
    """
    from ament_index_python.packages import get_package_prefix
    path = os.path.join(install or get_package_prefix('dpend_ros'), 'lib', 'dpend_ros', name)
    assert os.access(path, os.X_OK), f'{path} is not an installed executable'
    return path


def install_env(install):
    """Return the environment that runs the executables of the build at prefix ``install``."""
    import glob
    site = glob.glob(os.path.join(install, 'lib', 'python3*', 'site-packages'))
    assert site, f'{install} holds no Python packages'
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([site[0]] + [p for p in env.get(
        'PYTHONPATH', '').split(os.pathsep) if p and 'dpend_ros' not in p])
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([install] + [p for p in env.get(
        'AMENT_PREFIX_PATH', '').split(os.pathsep) if p and 'dpend_ros' not in p])
    return env


class RosProcess:
    """One of the package's executables, run as a subprocess with its output in a file."""

    def __init__(self, name, *args, cwd=None, prefix=(), install=None):
        """
        Run ``name`` with ``args``; ``prefix`` (such as `ip netns exec A env ...`) execs it.

        ``install``: run it from another build of the package (:func:`executable`).
        """
        self.log = tempfile.NamedTemporaryFile('w+', prefix=f'dpend_{name}_', suffix='.log')
        self.popen = subprocess.Popen(
            [*prefix, executable(name, install), *args], stdout=self.log,
            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=cwd,
            env=install_env(install) if install else None)

    def output(self):
        self.log.flush()
        with open(self.log.name) as f:
            return f.read()

    def wait_for_output(self, text, timeout=60.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return
            if self.popen.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f'{text!r} not printed; output:\n{self.output()}')

    def rss(self):
        """Return the resident set size (bytes) of the running process, from /proc."""
        with open(f'/proc/{self.popen.pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) * 1024
        raise AssertionError(f'no VmRSS for pid {self.popen.pid}')

    def stop(self, sig=signal.SIGINT, timeout=40.0):
        """
        Send ``sig`` and return the exit code.

        A deadline: a recorder's stop drains for up to its DRAIN_LIMIT (10 s) and then
        writes, which on a loaded machine took more than 15 s.
        """
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait()
            raise AssertionError(f'did not exit on {sig!r}; output:\n{self.output()}')


def run_tool(name, *args, timeout=120, **kwargs):
    """Run an installed executable to its end; return the CompletedProcess (text)."""
    return subprocess.run([executable(name), *args], capture_output=True, text=True,
                          timeout=timeout, **kwargs)
