"""Which WebSocket subprotocols the bridge serves, and the front server that serves them.

The foxglove-sdk server (0.30.3) accepts only ``foxglove.sdk.v1`` and ``foxglove.sdk.v1.1``
and answers HTTP 400 to ``foxglove.websocket.v1``, the only one that Lichtblick before its
foxglove.sdk.v1 support (PR lichtblick-suite/lichtblick#819, December 2025; 1.21.0 and older),
Foxglove Studio 1.x and clients on ``@foxglove/ws-protocol`` (0.8.0: its FoxgloveClient
offers exactly that one) offer. ``foxglove.sdk.v1`` is the same protocol under a new name
(Foxglove's stance, quoted in that PR), so a client that offers only
``foxglove.websocket.v1`` is served ``foxglove.sdk.v1`` with nothing changed: the front
server accepts the name, and relays every frame between the client and the SDK server
(which listens on a private localhost port). ``foxglove.sdk.v1.1`` (advertise with a
schema table) is relayed as itself to a client that offers it.

The front server is also where each client's outgoing frames wait: in a
:class:`~.buffer.DropBuffer`, so a slow client loses data frames (counted) instead of
holding memory or slowing the bridge, and where the :class:`~.gate.ClientGate` checks what a
client sends.
"""

import asyncio
import itertools
import logging
import threading
import time

from fish_bringup.foxglove_bridge.buffer import (
    DEFAULT_MAX_BYTES,
    DEFAULT_MAX_FRAMES,
    ClientTooSlow,
    DropBuffer,
)

LOG = logging.getLogger('fish_bringup.foxglove')

SDK_V1 = 'foxglove.sdk.v1'
SDK_V1_1 = 'foxglove.sdk.v1.1'
LEGACY_V1 = 'foxglove.websocket.v1'
#: Served subprotocol -> the one asked of the SDK server for it, in order of preference.
UPSTREAM = {SDK_V1_1: SDK_V1_1, SDK_V1: SDK_V1, LEGACY_V1: SDK_V1}
#: The largest frame a client may send, bytes (its publishes are commands).
MAX_CLIENT_FRAME_BYTES = 16 * 1024 * 1024


def choose_subprotocol(offered):
    """The subprotocol to serve a client offering ``offered`` (the bridge's preference:
    ``foxglove.sdk.v1.1``, ``foxglove.sdk.v1``, ``foxglove.websocket.v1``), or None."""
    offered = [p.strip() for p in offered or () if p and p.strip()]
    for proto in UPSTREAM:
        if proto in offered:
            return proto
    return None


class FrontServer:
    """The public WebSocket server: subprotocol compatibility, per-client buffers, the gate.

    Args:
        upstream_port: the port of the foxglove-sdk server on 127.0.0.1.
        host, port: where to listen (port 0: any free one; see :attr:`port`).
        gate_factory: builds the :class:`~.gate.ClientGate` of a new connection.
        max_bytes, max_frames: each client's buffer (see :class:`~.buffer.DropBuffer`).
    """

    def __init__(
        self,
        upstream_port,
        host='127.0.0.1',
        port=8765,
        gate_factory=None,
        max_bytes=DEFAULT_MAX_BYTES,
        max_frames=DEFAULT_MAX_FRAMES,
        log=LOG,
    ):
        self.upstream_port = upstream_port
        self.host, self.requested_port = host, port
        self.gate_factory = gate_factory
        self.max_bytes, self.max_frames = max_bytes, max_frames
        self.log = log
        self.port = None
        self.clients = {}  # id -> stats of the connected clients
        self.closed_dropped = 0  # data frames dropped for clients that have left
        self.connections = 0
        self.rejected = 0
        self._ids = itertools.count(1)
        self._loop = None
        self._thread = None
        self._server = None
        self._stop = None
        self._error = None

    # --- life cycle -----------------------------------------------------------------------

    def start(self, timeout=10.0):
        """Listen from a thread of its own; returns the bound port."""
        ready = threading.Event()
        self._thread = threading.Thread(
            target=self._run, args=(ready,), daemon=True, name='foxglove front server'
        )
        self._thread.start()
        if not ready.wait(timeout):
            raise RuntimeError('the Foxglove front server did not start')
        if self._error is not None:
            raise self._error
        return self.port

    def _run(self, ready):
        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(self._serve(ready))
        except OSError as exc:
            self._error = exc
            ready.set()
        finally:
            self._loop.close()

    async def _serve(self, ready):
        from websockets.asyncio.server import serve

        self._stop = asyncio.Event()
        async with serve(
            self._handle,
            self.host,
            self.requested_port,
            select_subprotocol=self._select,
            process_request=self._check_request,
            max_size=MAX_CLIENT_FRAME_BYTES,
            compression=None,
            server_header='fish-foxglove',
        ) as server:
            self._server = server
            self.port = server.sockets[0].getsockname()[1]
            ready.set()
            await self._stop.wait()

    def stop(self):
        if self._loop is not None and self._stop is not None and not self._loop.is_closed():
            try:
                self._loop.call_soon_threadsafe(self._stop.set)
            except RuntimeError:
                pass
        if self._thread is not None:
            self._thread.join(5.0)

    # --- the handshake --------------------------------------------------------------------

    def _check_request(self, connection, request):
        from http import HTTPStatus

        offered = [
            p.strip()
            for value in request.headers.get_all('Sec-WebSocket-Protocol')
            for p in value.split(',')
        ]
        if choose_subprotocol(offered) is None:
            self.rejected += 1
            return connection.respond(
                HTTPStatus.BAD_REQUEST,
                f'fish-foxglove serves the subprotocols {", ".join(UPSTREAM)}; the client '
                f'offered {", ".join(offered) or "none"}\n',
            )
        return None

    def _select(self, connection, subprotocols):
        return choose_subprotocol(subprotocols)

    # --- one connection -------------------------------------------------------------------

    async def _handle(self, down):
        from websockets.asyncio.client import connect

        cid = next(self._ids)
        self.connections += 1
        served = down.subprotocol
        gate = self.gate_factory() if self.gate_factory else None
        buf = DropBuffer(self.max_bytes, self.max_frames)
        stats = {
            'id': cid,
            'peer': _peer(down),
            'subprotocol': served,
            'since': time.time(),
            'buffer': buf,
            'gate': gate,
        }
        try:
            up = await connect(
                f'ws://127.0.0.1:{self.upstream_port}',
                subprotocols=[UPSTREAM[served]],
                max_size=None,
                compression=None,
                ping_interval=None,
                open_timeout=10,
            )
        except Exception as exc:  # the SDK server is gone: nothing to serve
            self.log.error('client %s: the SDK server did not answer: %s', stats['peer'], exc)
            await down.close(1011, 'the bridge is not serving')
            return
        self.clients[cid] = stats
        self.log.info('client %d connected from %s (%s)', cid, stats['peer'], served)
        wake = asyncio.Event()

        async def server_to_client():
            async for frame in up:
                is_data, key = (
                    gate.from_server(frame)
                    if gate
                    else (isinstance(frame, bytes) and frame[:1] == b'\x01', None)
                )
                buf.push(frame, key=key, data=is_data)
                wake.set()

        async def writer():
            while True:
                while not len(buf):
                    wake.clear()
                    await wake.wait()
                await down.send(buf.pop())

        async def client_to_server():
            async for frame in down:
                forward, replies = gate.from_client(frame) if gate else (frame, [])
                for reply in replies:
                    buf.push(reply)
                    wake.set()
                if forward is not None:
                    await up.send(forward)

        tasks = [asyncio.ensure_future(c()) for c in (server_to_client, writer, client_to_server)]
        try:
            done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
            for task in done:
                exc = task.exception()
                if isinstance(exc, ClientTooSlow):
                    self.log.warning('client %d: %s; closing it', cid, exc)
                    await down.close(1008, 'client too slow')
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            await up.close()
            await down.close()
            self.clients.pop(cid, None)
            self.closed_dropped += buf.dropped
            self.log.info(
                'client %d left (%d frames sent, %d data frames dropped)',
                cid,
                buf.sent,
                buf.dropped,
            )

    # --- figures --------------------------------------------------------------------------

    def snapshot(self):
        """[{id, peer, subprotocol, sent, dropped, dropped_by_topic, buffered_bytes,
        refused}] of the connected clients."""
        out = []
        for stats in list(self.clients.values()):
            buf, gate = stats['buffer'], stats['gate']
            by_topic = {}
            for key, n in list(buf.dropped_by_key.items()):
                topic = gate.topic_of_subscription(key) if gate else str(key)
                by_topic[topic] = by_topic.get(topic, 0) + n
            out.append(
                {
                    'id': stats['id'],
                    'peer': stats['peer'],
                    'subprotocol': stats['subprotocol'],
                    'sent': buf.sent,
                    'dropped': buf.dropped,
                    'dropped_by_topic': by_topic,
                    'buffered_bytes': buf.bytes,
                    'refused': gate.refused if gate else 0,
                }
            )
        return out

    def dropped_total(self):
        return self.closed_dropped + sum(s['buffer'].dropped for s in list(self.clients.values()))


def _peer(ws):
    try:
        host, port = ws.remote_address[:2]
        return f'{host}:{port}'
    except (TypeError, ValueError):
        return '?'
