"""The view's web server in this process: its frames' pacing, and one frame for all."""

import asyncio
import itertools
import json
import threading

import aiohttp
from dpend_ros.web.server import Frames, WebServer
import pytest

pytestmark = pytest.mark.in_process


def test_a_frame_is_made_once_for_every_browser_that_asks_by_its_time():
    made = itertools.count(1)
    frames = Frames(lambda: f'frame {next(made)}', 50.0)
    assert frames.current(10.0) == (1, 'frame 1')
    assert frames.due == pytest.approx(10.02)
    # A second browser asking before the next one is due gets the same frame.
    assert frames.current(10.0) == (1, 'frame 1')
    assert frames.current(10.019) == (1, 'frame 1')
    # Paced from the deadline: a late ask does not push the frames after it back.
    assert frames.current(10.025) == (2, 'frame 2')
    assert frames.due == pytest.approx(10.04)
    assert frames.current(10.04) == (3, 'frame 3')
    assert frames.due == pytest.approx(10.06)


def test_after_a_while_with_no_browser_the_frames_count_afresh():
    frames = Frames(lambda: 'x', 10.0)
    frames.current(0.0)
    number, _text = frames.current(5.0)
    assert number == 2
    # Not a burst of the 50 frames that fell due meanwhile: the next is one period on.
    assert frames.due == pytest.approx(5.1)
    assert frames.current(5.05)[0] == 2


def test_a_new_rate_applies_from_the_next_frame():
    frames = Frames(lambda: 'x', 10.0)
    frames.current(0.0)
    frames.rate = 100.0
    frames.current(0.1)
    assert frames.due == pytest.approx(0.11)


def test_no_frame_is_sent_when_there_is_none_but_the_next_one_is():
    texts = iter([None, 'second'])
    frames = Frames(lambda: next(texts), 10.0)
    assert frames.current(0.0) == (1, None)
    assert frames.current(0.1) == (2, 'second')


def test_two_browsers_get_the_same_frames_each_made_once(tmp_path):
    (tmp_path / 'index.html').write_text('<html></html>')
    made = []
    lock = threading.Lock()

    def frame():
        with lock:
            made.append(len(made) + 1)
            return json.dumps({'type': 'frame', 'number': made[-1]})

    def on_connect(client):
        client.send(json.dumps({'type': 'hello'}))  # a reply, from the loop's thread

    server = WebServer('127.0.0.1', 0, str(tmp_path), frame, lambda client, data: None,
                       on_connect, lambda client: None, frame_rate=50.0)
    server.start()
    try:
        got = asyncio.run(asyncio.wait_for(_two_browsers(server.url + 'ws', 25), 30.0))
    finally:
        server.stop()
    for messages in got:
        assert messages[0] == {'type': 'hello'}
        numbers = [m['number'] for m in messages[1:]]
        assert numbers == sorted(set(numbers)), 'each frame once, in order'
    # Both browsers were sent from one run of frames: the numbers they share are most of
    # them, and none was made for one browser alone.
    first, second = ({m['number'] for m in messages[1:]} for messages in got)
    assert len(first & second) >= 20
    assert len(made) <= max(max(first), max(second)) + 1


async def _two_browsers(url, count):
    async with aiohttp.ClientSession() as session:
        async with session.ws_connect(url) as a, session.ws_connect(url) as b:
            return await asyncio.gather(_read(a, count), _read(b, count))


async def _read(ws, count):
    messages = []
    async for message in ws:
        messages.append(json.loads(message.data))
        if len(messages) > count:
            return messages
    raise AssertionError(f'the socket closed after {len(messages)} messages')


def test_every_calls_on_the_loops_thread_and_goes_on_after_an_exception(tmp_path):
    calls = []
    done = threading.Event()

    def job():
        calls.append(threading.current_thread().name)
        if len(calls) == 2:
            raise RuntimeError('a bug in the job')  # logged by the loop
        if len(calls) >= 4:
            done.set()

    server = WebServer('127.0.0.1', 0, str(tmp_path), lambda: None, lambda c, d: None,
                       lambda c: None, lambda c: None)
    server.start()
    try:
        server.every(0.01, job)
        assert done.wait(10.0), f'{len(calls)} calls'
    finally:
        server.stop()
    assert set(calls) == {'dpend_view_web'}


def test_frames_go_uncompressed_to_a_browser_that_offers_deflate(tmp_path):
    """Chromium offers permessage-deflate; each frame compressed costs CPU for nothing."""
    server = WebServer('127.0.0.1', 0, str(tmp_path), lambda: '{"type":"frame"}',
                       lambda c, d: None, lambda c: None, lambda c: None)
    server.start()
    try:
        compress, message = asyncio.run(asyncio.wait_for(_offer_deflate(server.url + 'ws'),
                                                         30.0))
    finally:
        server.stop()
    assert compress == 0, 'the server took permessage-deflate'
    assert json.loads(message) == {'type': 'frame'}


async def _offer_deflate(url):
    async with aiohttp.ClientSession() as session:
        async with session.ws_connect(url, compress=15) as ws:
            return ws.compress, (await ws.receive_str())
