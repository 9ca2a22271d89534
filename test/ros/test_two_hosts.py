"""The sim and the recorder on two hosts: network namespaces joined by a veth pair."""

from bags import phase_rows_of, read_with_mcap
from needs import need
import netns
import pytest
from sim_helpers import sim_args
from test_recorder import check_file_against_physics, read_csv, UNEQUAL, wait_for_rows


@pytest.fixture
def hosts():
    """Yield the two hosts of :func:`netns.two_hosts`, or skip saying why there are none."""
    try:
        with netns.two_hosts() as made:
            yield made
    except netns.Unavailable as reason:
        need(False, str(reason))


@pytest.mark.parametrize('loss', [0.0, 0.2], ids=['clean', '20pc_loss'])
def test_every_sample_crosses_from_sample_0(launch, hosts, tmp_path, loss):
    (on_a, on_b), names, links = hosts
    if loss:
        try:
            for name, link in zip(names, links):
                netns.drop(name, link, loss)
        except netns.Unavailable as reason:
            need(False, str(reason))
    path = tmp_path / 'remote.csv'
    launch('sim', *sim_args('/remote', **UNEQUAL), prefix=on_a)
    recorder = launch('recorder', '--ros-args', '-r', '__ns:=/remote', '-p',
                      f'output_path:={path}', '-p', 'format:=both', prefix=on_b)
    # Discovery through a lossy link takes seconds, more on a loaded machine.
    wait_for_rows(path, 800, timeout=90.0)
    assert recorder.stop() == 0
    _, rows = read_csv(path)
    assert rows[0]['sample'] == 0.0 and rows[0]['t'] == 0.0
    check_file_against_physics(rows)
    assert 'from sample 0, no gaps' in recorder.output(), recorder.output()
    # The bag beside the CSV holds the same samples, as they crossed the link.
    in_bag = phase_rows_of(m for name, m, _s, _r in read_with_mcap(tmp_path / 'remote')
                           if name == '/remote/phase_state')
    assert [{k: float(v) for k, v in r.items()} for r in in_bag] == rows
    if loss:
        for name in names:
            assert netns.dropped(name) > 0, f'no packet was dropped in {name}: not a real loss'
