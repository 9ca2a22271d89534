"""
The web view's HTTP and WebSocket server, in an asyncio loop of its own thread.

ROS-free: the view node hands in where the page's files are, a ``frame()`` function that
returns the next frame's text (or None), and ``on_message(client, data)`` (str for a
text message, bytes for a binary one) and
``on_close(client)`` callbacks. Everything a browser does reaches ROS only through them.

aiohttp serves both the static page and the WebSocket from one asyncio server, with
per-connection heartbeats and a message size limit; the `websockets` library would need
a second server (or its own HTTP handling) for the page.

Each browser's task sends it the newest frame when one falls due (made once for all, by
:class:`Frames`): a browser that draws slowly gets the newest frame when it is ready and
misses the ones in between, so nothing queues and no browser can slow the sim, the view
or another browser. Replies (results, errors, parameters) are few and queued, so none is
lost. One task a browser and no ticker between them: a frame costs one wake-up of the
loop, not two, which took about 8 % off the view's CPU (A/B rounds beside the old one).
"""

import asyncio
import collections
import hmac
import ipaddress
import itertools
import math
import os
import socket
import threading

from aiohttp import web, WSMsgType

#: Largest WebSocket message (bytes) read from a browser; the connection closes beyond.
MAX_MESSAGE = 65536
#: Seconds between pings; a browser that answers none within half of it is dropped. A
#: busy browser or a loaded machine answers late (5 s, its pong due in 2.5 s, dropped
#: live test clients beside CPU-bound processes), a gone one never.
HEARTBEAT = 20.0
#: Replies waiting for a browser that reads nothing; beyond this it is dropped.
MAX_REPLIES = 1000
#: Seconds a start-up may take.
START_TIMEOUT = 10.0
LOOPBACK_NAMES = frozenset(('localhost', '127.0.0.1', '::1'))
#: Browsers served at once; one more is refused (503) rather than slowing the rest.
DEFAULT_MAX_CLIENTS = 32


def is_address(host):
    """Return True if ``host`` is an IP address literal (no name to rebind)."""
    try:
        ipaddress.ip_address(host)
    except ValueError:
        return False
    return True


def is_loopback(host):
    """Return True if ``host`` (a name or an address) is this machine only."""
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def host_name(host_header):
    """Return the host part of an HTTP Host header (``[::1]:8080`` gives ``::1``)."""
    if host_header.startswith('['):
        return host_header[1:].split(']', 1)[0]
    return host_header.rsplit(':', 1)[0] if host_header.count(':') == 1 else host_header


class Frames:
    """
    The frames, one each 1 / ``rate`` s of loop time, each made once for every browser.

    :param make: ``make()`` returns the next frame's text, or None when there is none
    """

    def __init__(self, make, rate):
        self._make = make
        self.rate = float(rate)
        #: The loop time (s) at which the next frame falls due.
        self.due = -math.inf
        self._number = 0
        self._text = None

    def current(self, now):
        """
        Return ``(number, text)`` of the newest frame at loop time ``now`` (s).

        A frame due by ``now`` is made first; ``number`` counts the frames made, so
        that a browser sends each one once.
        """
        if now >= self.due:
            period = 1.0 / self.rate
            if now - self.due > period:
                self.due = now  # no one asked for a while: count afresh
            # Paced from the deadline, so that jitter does not add up.
            self.due = max(self.due + period, now)
            self._number += 1
            self._text = self._make()
        return self._number, self._text


class Client:
    """One browser's WebSocket: its queue of replies, and the task that sends."""

    def __init__(self, number, ws, loop):
        self.number = number
        self.ws = ws
        self._loop = loop
        self._replies = collections.deque()
        #: The future the task sleeps on, resolved by a reply or the next frame's time.
        self._waiter = None

    def send(self, text):
        """Queue a reply to this browser; callable from any thread."""
        self._loop.call_soon_threadsafe(self._queue_reply, text)

    def _queue_reply(self, text):
        if len(self._replies) >= MAX_REPLIES:
            self._loop.create_task(self.ws.close(message=b'too many unread replies'))
            return
        self._replies.append(text)
        self._wake()

    def _wake(self):
        waiter = self._waiter
        if waiter is not None and not waiter.done():
            waiter.set_result(None)

    async def pump(self, frames):
        """
        Send replies as they come, and each new frame of ``frames`` once it falls due.

        A frame made while this browser was still taking the last one is skipped for
        the newest: only the frame of the moment is ever sent.
        """
        loop = self._loop
        sent = None  # the number of the last frame sent
        try:
            while not self.ws.closed:
                while self._replies:
                    await self.ws.send_str(self._replies.popleft())
                number, text = frames.current(loop.time())
                if number != sent:
                    sent = number
                    if text is not None:
                        await self.ws.send_str(text)
                        continue
                self._waiter = loop.create_future()
                timer = loop.call_at(frames.due, self._wake)
                try:
                    await self._waiter
                finally:
                    timer.cancel()
                    self._waiter = None
        except ConnectionError:
            pass  # the browser went away; the handler cleans up


class WebServer:
    """Serve ``static_dir`` at / and the WebSocket at /ws on ``host``:``port``."""

    def __init__(self, host, port, static_dir, frame, on_message, on_connect, on_close,
                 frame_rate=60.0, token='', max_clients=DEFAULT_MAX_CLIENTS):
        """
        Serve on ``host``:``port`` (0: any free port).

        :param token: when not empty, a WebSocket must carry it as ``?token=``
        :param max_clients: browsers at once; one more gets 503
        """
        self.host = host
        self.port = port
        self.token = token
        self.max_clients = max_clients
        # The names this server answers to beyond loopback: a Host of another name is a
        # DNS-rebinding page's, whatever the Origin says. No name is looked up (getfqdn
        # would ask a resolver, off this machine).
        self._names = LOOPBACK_NAMES | {host, socket.gethostname()}
        self._static_dir = static_dir
        self._on_message = on_message
        self._on_connect = on_connect
        self._on_close = on_close
        self._frames = Frames(frame, frame_rate)
        self._clients = {}
        self._admitted = 0
        self._numbers = itertools.count(1)
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name='dpend_view_web',
                                        daemon=True)
        self._runner = None

    @property
    def url(self):
        """Return the page's address, with the token when there is one."""
        host = f'[{self.host}]' if ':' in self.host else self.host
        query = f'?token={self.token}' if self.token else ''
        return f'http://{host}:{self.port}/{query}'

    @property
    def frame_rate(self):
        """Return the frames a second (Hz) sent to each browser."""
        return self._frames.rate

    def set_frame_rate(self, value):
        """Send frames at ``value`` Hz from the next one on."""
        self._frames.rate = float(value)  # read once a frame, on the loop's thread

    def start(self):
        """Bind and serve; raise OSError (port in use, bad address) without leaving a thread."""
        self._thread.start()
        future = asyncio.run_coroutine_threadsafe(self._start(), self._loop)
        try:
            future.result(START_TIMEOUT)
        except BaseException:
            self._stop_loop()
            raise

    def stop(self):
        """Close every WebSocket and the server, and end the thread."""
        if not self._thread.is_alive():
            return
        future = asyncio.run_coroutine_threadsafe(self._shutdown(), self._loop)
        try:
            future.result(START_TIMEOUT)
        finally:
            self._stop_loop()

    def every(self, period, function):
        """
        Call ``function()`` on the loop's thread every ``period`` s from now on.

        For a look (at the ROS graph, say) that needs no executor: an executor's timer
        wakes it to rebuild its wait set each time, which cost the view about ten times
        the look itself (a graph query, some 0.1 ms cold). An exception is logged by the
        loop, and the calls go on.
        """
        def call():
            try:
                function()
            finally:
                self._loop.call_later(period, call)
        self._loop.call_soon_threadsafe(call)

    def broadcast(self, text):
        """Queue ``text`` to every browser (parameters, from any thread)."""
        self._loop.call_soon_threadsafe(self._broadcast, text)

    def _broadcast(self, text):
        for client in list(self._clients.values()):
            client._queue_reply(text)

    def _stop_loop(self):
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(START_TIMEOUT)
        if not self._thread.is_alive():
            self._loop.close()

    async def _start(self):
        app = web.Application()
        app.router.add_get('/', self._index)
        app.router.add_get('/ws', self._websocket)
        app.router.add_static('/static/', self._static_dir)
        self._runner = web.AppRunner(app, access_log=None, handle_signals=False)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port)
        try:
            await site.start()
        except BaseException:
            await self._runner.cleanup()
            raise
        # Port 0 asks for any free port: report the one the system gave.
        self.port = self._runner.addresses[0][1]

    async def _shutdown(self):
        for client in list(self._clients.values()):
            await client.ws.close(code=1001, message=b'the view is shutting down')
        if self._runner is not None:
            await self._runner.cleanup()

    async def _index(self, _request):
        return web.FileResponse(os.path.join(self._static_dir, 'index.html'))

    def _refusal(self, request):
        """Return why a WebSocket request is refused, or None to accept it."""
        host = request.host
        name = host_name(host)
        # DNS rebinding: a foreign page whose name resolves to this server comes with its
        # own name as Host (and a matching Origin). Served on loopback, only loopback
        # names are this server; beyond it, an address or one of this machine's names.
        if is_loopback(self.host) and not is_loopback(name):
            return f'Host {host!r} is not this loopback server'
        if not is_loopback(self.host) and not (is_address(name) or name in self._names):
            return f'Host {host!r} is not a name of this server'
        if self.token and not hmac.compare_digest(
                request.query.get('token', '').encode(), self.token.encode()):
            return 'no valid token (open the URL the view printed, which carries it)'
        origin = request.headers.get('Origin')
        # Browsers always send Origin with a WebSocket; scripts and ROS tools send none.
        if origin is not None and origin != f'{request.scheme}://{host}':
            return f'Origin {origin!r} is not this page ({request.scheme}://{host})'
        return None

    async def _websocket(self, request):
        refusal = self._refusal(request)
        if refusal is not None:
            raise web.HTTPForbidden(text=f'WebSocket refused: {refusal}\n')
        if self._admitted >= self.max_clients:
            raise web.HTTPServiceUnavailable(
                text=f'WebSocket refused: {self.max_clients} browsers are connected, the '
                'most this view serves\n')
        # Counted before the first await, so that two at once cannot both take the last.
        self._admitted += 1
        try:
            return await self._serve(request)
        finally:
            self._admitted -= 1

    async def _serve(self, request):
        # No permessage-deflate, which aiohttp grants a browser by default: it would
        # compress every frame (about 1 kB, some 60 kB/s) for each browser, CPU spent to
        # save bandwidth that even a slow network has (bench_view).
        ws = web.WebSocketResponse(heartbeat=HEARTBEAT, max_msg_size=MAX_MESSAGE,
                                   compress=False)
        await ws.prepare(request)
        client = Client(next(self._numbers), ws, self._loop)
        self._clients[client.number] = client
        pump = None
        try:
            self._on_connect(client)
            # After on_connect's replies are queued (call_soon, in order): a browser
            # hears its hello before its first frame.
            pump = self._loop.create_task(client.pump(self._frames))
            async for message in ws:
                if message.type in (WSMsgType.TEXT, WSMsgType.BINARY):
                    # bytes for a binary message: the protocol's owner answers it.
                    self._on_message(client, message.data)
        finally:
            del self._clients[client.number]
            if pump is not None:
                pump.cancel()
            self._on_close(client)
        return ws
