"""The view's WebSocket as a script (or another web page) meets it: no browser needed."""

import asyncio
import json
import re
import socket
import subprocess
import sys
import time

import aiohttp
from needs import need
import netns
import pytest
from sim_helpers import get_parameter_values, wait_until
from view_helpers import start_stack, start_view


def run(coroutine):
    return asyncio.run(asyncio.wait_for(coroutine, 30.0))


async def next_of(ws, kind):
    """Return the next message of type ``kind``, skipping the others."""
    async for message in ws:
        data = json.loads(message.data)
        if data['type'] == kind:
            return data
    raise AssertionError(f'the socket closed before a {kind!r} message')


def test_foreign_origin_and_foreign_host_are_refused(launch, namespace):
    _view, url = start_view(launch, namespace)
    own = url.rstrip('/')

    async def attempt(headers):
        async with aiohttp.ClientSession() as session:
            try:
                async with session.ws_connect(url + 'ws', headers=headers) as ws:
                    await next_of(ws, 'hello')
                    return 101
            except aiohttp.WSServerHandshakeError as error:
                return error.status

    assert run(attempt({'Origin': own})) == 101
    assert run(attempt({})) == 101  # a script, not a page: no Origin at all
    assert run(attempt({'Origin': 'http://evil.example'})) == 403
    assert run(attempt({'Origin': own.replace('127.0.0.1', 'localhost')})) == 403
    # DNS rebinding: the foreign page's own name as Host, with a matching Origin.
    port = own.rsplit(':', 1)[1]
    assert run(attempt({'Host': f'evil.example:{port}',
                        'Origin': f'http://evil.example:{port}'})) == 403


def test_bad_messages_get_an_error_and_the_view_carries_on(ros, launch, namespace):
    sim, _recorder, view, url = start_stack(launch, namespace)
    bad = ['not json', '[1, 2]', '{"op": "launch"}', '{"op": "set", "name": "dt", "value": 1}',
           '{"op": "set", "name": "m2", "value": "heavy"}',
           '{"op": "set", "name": "m2", "value": 1e999}',
           '{"op": "effort", "tau": [1]}', '{"op": "reset", "id": "one"}',
           '{"op": "set", "name": "paused", "value": 1}', 'x' * 5000,
           # Each of these two once killed the handler with a traceback and no reply.
           '{"op": "set", "name": "m2", "value": ' + '9' * 400 + '}', '[' * 2000]

    async def session():
        async with aiohttp.ClientSession() as client:
            async with client.ws_connect(url + 'ws') as ws:
                reasons = []
                for text in bad:
                    await ws.send_str(text)
                    reasons.append((await next_of(ws, 'error'))['reason'])
                await ws.send_bytes(b'\x00\x01')
                reasons.append((await next_of(ws, 'error'))['reason'])
                # Still serving: frames come, and a good request is carried out.
                await next_of(ws, 'frame')
                await ws.send_str('{"op": "set", "name": "m2", "value": 2.5, "id": 7}')
                result = await next_of(ws, 'result')
                return reasons, result

    reasons, result = run(session())
    assert len(reasons) == len(bad) + 1
    assert 'finite number' in reasons[10] and 'nested too deeply' in reasons[11]
    assert 'not JSON' in reasons[0] and 'object' in reasons[1] and "'launch'" in reasons[2]
    assert "'dt'" in reasons[3] and 'finite number' in reasons[4]
    assert 'two finite numbers' in reasons[6] and 'id' in reasons[7]
    assert 'true or false' in reasons[8] and '5000 bytes' in reasons[9]
    assert 'text' in reasons[12]
    assert result == {'type': 'result', 'op': 'set', 'id': 7, 'name': 'm2', 'ok': True,
                      'reason': '', 'value': 2.5}
    assert get_parameter_values(ros, f'{namespace}/dpend_sim', 'm2') == {'m2': 2.5}
    assert 'Traceback' not in view.output() and 'Traceback' not in sim.output()


def test_a_stalled_browser_slows_no_one(launch, namespace):
    _sim, _recorder, view, url = start_stack(launch, namespace)
    host, port = url[len('http://'):].rstrip('/').split(':')
    # A client that completes the handshake and then reads nothing at all.
    stalled = socket.create_connection((host, int(port)))
    stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    stalled.sendall(
        f'GET /ws HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n'
        'Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n'
        'Sec-WebSocket-Version: 13\r\n\r\n'.encode())

    async def frames_per_second():
        async with aiohttp.ClientSession() as client:
            async with client.ws_connect(url + 'ws') as ws:
                await next_of(ws, 'frame')
                start, count = time.monotonic(), 0
                while time.monotonic() - start < 3.0:
                    await next_of(ws, 'frame')
                    count += 1
                return count / (time.monotonic() - start)

    try:
        # Of the default 60 frames/s, loosely (19 once beside the suite's other workers): a
        # server held up by its stalled neighbour would stop once the 4 KiB buffer fills.
        assert run(frames_per_second()) > 10.0
    finally:
        stalled.close()
    assert 'Traceback' not in view.output()


def test_effort_is_held_while_the_page_stays_and_released_when_it_goes(ros, launch, namespace):
    # command_timeout 1 s (ten of the view's 0.1 s re-sends, loose on a loaded machine):
    # only the view's re-sending keeps the torque on.
    sim, _recorder, _view, url = start_stack(launch, namespace, command_timeout=1.0)
    from std_msgs.msg import Float64MultiArray
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')

    def tau2():
        return phases.messages[-1].data[16] if phases.messages else None

    async def push_then_leave():
        async with aiohttp.ClientSession() as client:
            async with client.ws_connect(url + 'ws') as ws:
                await ws.send_str(json.dumps({'op': 'effort', 'tau': [0.0, 1.5]}))
                await next_of(ws, 'frame')
                await asyncio.to_thread(wait_until, lambda: tau2() == 1.5, 20.0, 'tau2')
                # Held for 3 s, three times command_timeout.
                deadline = time.monotonic() + 3.0
                while time.monotonic() < deadline:
                    await asyncio.sleep(0.05)
                    assert tau2() == 1.5, 'the held torque lapsed'

    run(push_then_leave())
    wait_until(lambda: tau2() == 0.0, what='the torque to be released')
    assert sim.popen.poll() is None


@pytest.mark.parametrize('args, message', [
    (['-p', 'frame_rate:=0.0'], 'frame_rate out of range Min: 1.0, Max: 240.0'),
    (['-p', 'frame_rate:=.nan'], 'value: nan: frame_rate'),
    (['-p', 'port:=70000'], 'port'),
])
def test_bad_view_parameters_give_one_line(launch, namespace, args, message):
    view = launch('view', '--ros-args', '-r', f'__ns:={namespace}', *args)
    assert view.popen.wait(60) == 1  # a deadline: a start took 20 s under load
    out = view.output()
    assert message in out and 'Traceback' not in out


def test_a_browser_that_connects_the_moment_the_port_opens_gets_its_hello(launch, namespace):
    # The view once opened its port before it knew what the page follows; a client in
    # that window lost its socket before the hello. This one knocks until the port opens.
    spare = socket.socket()
    spare.bind(('127.0.0.1', 0))
    port = spare.getsockname()[1]
    spare.close()
    view = launch('view', '--ros-args', '-r', f'__ns:={namespace}', '-p', f'port:={port}')

    async def first_contact():
        async with aiohttp.ClientSession() as session:
            while True:
                assert view.popen.poll() is None, view.output()
                try:
                    ws = await session.ws_connect(f'http://127.0.0.1:{port}/ws')
                except aiohttp.ClientConnectorError:
                    await asyncio.sleep(0.001)
                    continue
                async with ws:
                    return await next_of(ws, 'hello')

    hello = asyncio.run(asyncio.wait_for(first_contact(), 60.0))
    assert hello['namespace'] == namespace
    assert 'Traceback' not in view.output()


def test_a_port_in_use_is_named(launch, namespace):
    busy = socket.socket()
    busy.bind(('127.0.0.1', 0))
    busy.listen()
    try:
        port = busy.getsockname()[1]
        view = launch('view', '--ros-args', '-r', f'__ns:={namespace}', '-p', f'port:={port}')
        assert view.popen.wait(60) == 1  # a deadline: a start took 20 s under load
        out = view.output()
        assert f'cannot serve on 127.0.0.1:{port}' in out and 'Traceback' not in out
    finally:
        busy.close()


def test_past_the_cap_a_browser_is_refused_with_503(launch, namespace):
    _view, url = start_view(launch, namespace, '-p', 'max_clients:=2')

    async def three():
        async with aiohttp.ClientSession() as client:
            first = await client.ws_connect(url + 'ws')
            second = await client.ws_connect(url + 'ws')
            await next_of(first, 'hello')
            await next_of(second, 'hello')
            try:
                await client.ws_connect(url + 'ws')
                return None
            except aiohttp.WSServerHandshakeError as error:
                status = error.status
            await first.close()
            # One left: there is room again.
            fourth = await client.ws_connect(url + 'ws')
            await next_of(fourth, 'hello')
            await second.close()
            await fourth.close()
            return status

    assert run(three()) == 503


def test_the_page_sends_no_torque_to_a_sim_in_lockstep(ros, launch, namespace):
    sim, _recorder, view, url = start_stack(launch, namespace, lockstep=True,
                                            lockstep_timeout=100.0)

    async def push():
        async with aiohttp.ClientSession() as client:
            async with client.ws_connect(url + 'ws') as ws:
                params = await next_of(ws, 'params')
                await ws.send_str(json.dumps({'op': 'effort', 'tau': [1.0, 0.0]}))
                return params, await next_of(ws, 'error')

    params, error = run(push())
    assert params['values']['lockstep'] is True, 'the page learns it, to disable its sliders'
    assert 'lockstep' in error['reason']
    assert 'more than one node publishes' not in sim.output()


#: A client run inside the sealed host: the status of each attempt, one per line.
ATTEMPTS = """
import asyncio, sys
import aiohttp
port, token = sys.argv[1], sys.argv[2]

async def attempt(query, host):
    url = f'http://127.0.0.1:{port}/ws' + query
    async with aiohttp.ClientSession() as session:
        try:
            async with session.ws_connect(url, headers={'Host': f'{host}:{port}'}) as ws:
                message = await ws.receive(timeout=10)
                return 101 if 'hello' in message.data else 0
        except aiohttp.WSServerHandshakeError as error:
            return error.status

for query, host in (('', '127.0.0.1'), ('?token=wrong', '127.0.0.1'),
                    ('?token=' + token, '127.0.0.1'), ('?token=' + token, 'evil.example'),
                    ('?token=' + token, '10.1.2.3')):
    print(asyncio.run(attempt(query, host)))
"""


def test_off_loopback_a_token_is_needed_and_the_host_is_checked(launch, namespace):
    try:
        with netns.sealed_host() as inside:
            view = launch('view', '--ros-args', '-r', f'__ns:={namespace}', '-p',
                          'host:=0.0.0.0', '-p', 'port:=0', prefix=inside)
            view.wait_for_output('open http://')
            found = re.search(r'open http://0\.0\.0\.0:(\d+)/\?token=([\w-]+)', view.output())
            assert found, view.output()
            port, token = found.groups()
            assert len(token) >= 24 and 'token' in view.output()
            done = subprocess.run([*inside, sys.executable, '-c', ATTEMPTS, port, token],
                                  capture_output=True, text=True, timeout=60)
            assert done.returncode == 0, done.stderr
            # No token, a wrong one, the right one, a rebinding name, an address.
            assert done.stdout.split() == ['403', '403', '101', '403', '101']
    except netns.Unavailable as reason:
        need(False, str(reason))
