"""
Two test hosts on one machine: network namespaces joined by a veth pair (root only).

The addresses exist only on that veth pair, DDS runs with SUBNET discovery and over UDP
inside the namespaces alone (UDP, so that a loss rule applies to it), and the
namespaces, with the veth pair, are deleted on leaving.
"""

import contextlib
import os
import shutil
import subprocess

#: Addresses of the two test hosts; they exist only inside the namespaces.
ADDRESSES = ('10.231.77.1/30', '10.231.77.2/30')


class Unavailable(Exception):
    """This machine cannot make the hosts (not root, no ip command, no netns)."""


def ip(*args):
    return subprocess.run(['ip', *args], capture_output=True, text=True)


@contextlib.contextmanager
def two_hosts():
    """Yield ((prefix_a, prefix_b), names, links); a prefix runs a program on that host."""
    if os.geteuid() != 0:
        raise Unavailable('network namespaces need root')
    if shutil.which('ip') is None:
        raise Unavailable('no ip command: apt-get install iproute2')
    tag = f'{os.getpid() % 100000}'
    names = (f'dpa{tag}', f'dpb{tag}')
    links = (f'dva{tag}', f'dvb{tag}')
    made = []
    try:
        for name in names:
            done = ip('netns', 'add', name)
            if done.returncode != 0:
                raise Unavailable(f'cannot create a network namespace: {done.stderr.strip()}')
            made.append(name)
        commands = [('link', 'add', links[0], 'type', 'veth', 'peer', 'name', links[1])]
        for name, link, address in zip(names, links, ADDRESSES):
            commands += [('link', 'set', link, 'netns', name),
                         ('-n', name, 'addr', 'add', address, 'dev', link),
                         ('-n', name, 'link', 'set', link, 'up'),
                         ('-n', name, 'link', 'set', 'lo', 'up'),
                         ('-n', name, 'route', 'add', '224.0.0.0/4', 'dev', link)]
        for command in commands:
            done = ip(*command)
            assert done.returncode == 0, f'ip {" ".join(command)}: {done.stderr}'
        env = ['env', 'ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET',
               'FASTDDS_BUILTIN_TRANSPORTS=UDPv4']
        yield tuple(['ip', 'netns', 'exec', name, *env] for name in names), names, links
    finally:
        for name in made:
            ip('netns', 'del', name)


def drop(namespace, link, probability):
    """Drop ``probability`` of the UDP packets arriving on ``link`` in ``namespace``."""
    if shutil.which('iptables') is None:
        raise Unavailable('no iptables: apt-get install iptables')
    done = subprocess.run(
        ['ip', 'netns', 'exec', namespace, 'iptables', '-A', 'INPUT', '-i', link, '-p', 'udp',
         '-m', 'statistic', '--mode', 'random', '--probability', str(probability),
         '-j', 'DROP'], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def dropped(namespace):
    """Return how many packets the DROP rules in ``namespace`` have dropped."""
    done = subprocess.run(['ip', 'netns', 'exec', namespace, 'iptables', '-L', 'INPUT', '-v',
                           '-n', '-x'], capture_output=True, text=True, check=True)
    return sum(int(line.split()[0]) for line in done.stdout.splitlines()
               if 'DROP' in line and line.split()[0].isdigit())


@contextlib.contextmanager
def sealed_host():
    """
    Yield the prefix that runs a program in a namespace with loopback only (root only).

    A server bound to 0.0.0.0 there has no interface beyond lo, so a test of what a view
    does off loopback exposes nothing; the namespace is deleted on leaving.
    """
    if os.geteuid() != 0:
        raise Unavailable('network namespaces need root')
    if shutil.which('ip') is None:
        raise Unavailable('no ip command: apt-get install iproute2')
    name = f'dps{os.getpid() % 100000}'
    done = ip('netns', 'add', name)
    if done.returncode != 0:
        raise Unavailable(f'cannot create a network namespace: {done.stderr.strip()}')
    try:
        done = ip('-n', name, 'link', 'set', 'lo', 'up')
        assert done.returncode == 0, done.stderr
        yield ['ip', 'netns', 'exec', name]
    finally:
        ip('netns', 'del', name)
