"""
The sim and the recorder on two hosts: network namespaces joined by a veth pair.

The test makes its own namespaces, with private addresses that exist only on that veth
pair, runs DDS with SUBNET discovery inside them alone (over UDP, so that the loss applies),
and deletes them afterwards. No packet leaves them.
"""

import os
import shutil
import subprocess

import pytest
from test_recorder import check_file_against_physics, read_csv, UNEQUAL, wait_for_rows

from sim_helpers import sim_args  # noqa: I100

#: Addresses of the two test hosts; they exist only inside the namespaces.
ADDRESSES = ('10.231.77.1/30', '10.231.77.2/30')


def ip(*args):
    return subprocess.run(['ip', *args], capture_output=True, text=True)


@pytest.fixture
def hosts():
    """Yield (prefix_a, prefix_b): commands that run a program on host A or host B."""
    if os.geteuid() != 0:
        pytest.skip('network namespaces need root')
    if shutil.which('ip') is None:
        pytest.skip('no ip command: apt-get install iproute2')
    tag = f'{os.getpid() % 100000}'
    names = (f'dpa{tag}', f'dpb{tag}')
    links = (f'dva{tag}', f'dvb{tag}')
    made = []
    try:
        for name in names:
            done = ip('netns', 'add', name)
            if done.returncode != 0:
                pytest.skip(f'cannot create a network namespace: {done.stderr.strip()}')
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
    done = subprocess.run(
        ['ip', 'netns', 'exec', namespace, 'iptables', '-A', 'INPUT', '-i', link, '-p', 'udp',
         '-m', 'statistic', '--mode', 'random', '--probability', str(probability),
         '-j', 'DROP'], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize('loss', [0.0, 0.2], ids=['clean', '20pc_loss'])
def test_every_sample_crosses_from_sample_0(launch, hosts, tmp_path, loss):
    (on_a, on_b), names, links = hosts
    if loss:
        if shutil.which('iptables') is None:
            pytest.skip('no iptables: apt-get install iptables')
        for name, link in zip(names, links):
            drop(name, link, loss)
    path = tmp_path / 'remote.csv'
    launch('sim', *sim_args('/remote', **UNEQUAL), prefix=on_a)
    recorder = launch('recorder', '--ros-args', '-r', '__ns:=/remote', '-p',
                      f'output_path:={path}', prefix=on_b)
    wait_for_rows(path, 800)
    assert recorder.stop() == 0
    _, rows = read_csv(path)
    assert rows[0]['sample'] == 0.0 and rows[0]['t'] == 0.0
    check_file_against_physics(rows)
    assert 'from sample 0, no gaps' in recorder.output(), recorder.output()
    if loss:
        for name in names:
            assert dropped(name) > 0, f'no packet was dropped in {name}: the loss was not real'


def dropped(namespace):
    """Return how many packets the DROP rules in ``namespace`` have dropped."""
    done = subprocess.run(['ip', 'netns', 'exec', namespace, 'iptables', '-L', 'INPUT', '-v',
                           '-n', '-x'], capture_output=True, text=True, check=True)
    return sum(int(line.split()[0]) for line in done.stdout.splitlines()
               if 'DROP' in line and line.split()[0].isdigit())
