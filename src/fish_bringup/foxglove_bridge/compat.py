"""The front server: what the foxglove-sdk server (0.30.3) lacks for this bridge, no more.

The SDK server lacks two things here:

* **the legacy subprotocol.** It accepts only ``foxglove.sdk.v1`` and ``foxglove.sdk.v1.1``
  and answers HTTP 400 to ``foxglove.websocket.v1``, the only one that Lichtblick before
  its foxglove.sdk.v1 support (PR lichtblick-suite/lichtblick#819, December 2025; 1.21.0
  and older), Foxglove Studio 1.x and clients on ``@foxglove/ws-protocol`` (0.8.0: its
  FoxgloveClient offers exactly that one) offer. ``foxglove.sdk.v1`` is the same protocol
  under a new name (Foxglove's stance, quoted in that PR), so a client offering only
  ``foxglove.websocket.v1`` is served ``foxglove.sdk.v1`` with nothing changed;
  ``foxglove.sdk.v1.1`` (advertise with a schema table) is relayed as itself.
* **a status to one client, and refusing a client's channel.** Its ``publish_status``
  goes to every client, and its listener cannot refuse a client ``advertise``: the
  :class:`~.gate.ClientGate` of each connection answers that client alone.

So every client connects here, on the one public port, and its connection is relayed
frame by frame to the SDK server on a private localhost port (one connection there per
client). Clients of the SDK's own names are relayed too, not sent to the SDK directly: that
would take a second public port, and would pass the gate.

Queueing and dropping are the SDK's (``message_backlog_size``, the node's
``client_buffer_frames``): a frame from the SDK is sent on before the next one is read, and
each send waits while websockets' write buffer is over its limit (32 KiB), so a client that
reads slowly stops this relay reading, the localhost socket fills, and the SDK's per-client
backlog drops its oldest data messages (or disconnects a client whose control messages fill
it). The relay itself holds at most :data:`RELAY_QUEUE` frames read ahead per client and the
one being sent.
"""

import asyncio
import itertools
import logging
import threading
import time

LOG = logging.getLogger('fish_bringup.foxglove')

SDK_V1 = 'foxglove.sdk.v1'
SDK_V1_1 = 'foxglove.sdk.v1.1'
LEGACY_V1 = 'foxglove.websocket.v1'
#: Served subprotocol -> the one asked of the SDK server for it, in order of preference.
UPSTREAM = {SDK_V1_1: SDK_V1_1, SDK_V1: SDK_V1, LEGACY_V1: SDK_V1}
#: The largest frame a client may send, bytes (its publishes are commands).
MAX_CLIENT_FRAME_BYTES = 16 * 1024 * 1024
#: Frames from the SDK server read ahead of the client, per connection (websockets'
#: max_queue): past it the relay stops reading and the SDK's backlog takes over.
RELAY_QUEUE = 4


def choose_subprotocol(offered):
    """The subprotocol to serve a client offering ``offered`` (the bridge's preference:
    ``foxglove.sdk.v1.1``, ``foxglove.sdk.v1``, ``foxglove.websocket.v1``), or None."""
    offered = [p.strip() for p in offered or () if p and p.strip()]
    for proto in UPSTREAM:
        if proto in offered:
            return proto
    return None


class FrontServer:
    """The public WebSocket server: subprotocols, the relay, the gate (see the module doc).

    Args:
        upstream_port: the port of the foxglove-sdk server on 127.0.0.1.
        host, port: where to listen (port 0: any free one; see :attr:`port`).
        gate_factory: builds the :class:`~.gate.ClientGate` of a new connection.
    """

    def __init__(self, upstream_port, host='127.0.0.1', port=8765, gate_factory=None, log=LOG):
        self.upstream_port = upstream_port
        self.host, self.requested_port = host, port
        self.gate_factory = gate_factory
        self.log = log
        self.port = None
        self.clients = {}  # id -> stats of the connected clients
        self.connections = 0
        self.rejected = 0
        self._ids = itertools.count(1)
        self._loop = None
        self._thread = None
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
            select_subprotocol=lambda _, offered: choose_subprotocol(offered),
            process_request=self._check_request,
            max_size=MAX_CLIENT_FRAME_BYTES,
            compression=None,
            server_header='fish-foxglove',
        ) as server:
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

    # --- one connection -------------------------------------------------------------------

    async def _handle(self, down):
        from websockets.asyncio.client import connect

        cid = next(self._ids)
        self.connections += 1
        gate = self.gate_factory() if self.gate_factory else None
        stats = {
            'id': cid,
            'peer': _peer(down),
            'subprotocol': down.subprotocol,
            'since': time.time(),
            'sent': 0,
            'gate': gate,
        }
        try:
            up = await connect(
                f'ws://127.0.0.1:{self.upstream_port}',
                subprotocols=[UPSTREAM[down.subprotocol]],
                max_size=None,
                max_queue=RELAY_QUEUE,
                compression=None,
                ping_interval=None,
                open_timeout=10,
            )
        except Exception as exc:  # the SDK server is gone: nothing to serve
            self.log.error('client %s: the SDK server did not answer: %s', stats['peer'], exc)
            await down.close(1011, 'the bridge is not serving')
            return
        self.clients[cid] = stats
        self.log.info('client %d connected from %s (%s)', cid, stats['peer'], down.subprotocol)

        async def server_to_client():  # one frame at a time: the backpressure
            async for frame in up:
                await down.send(frame)
                stats['sent'] += 1

        async def client_to_server():
            async for frame in down:
                forward, replies = gate.from_client(frame) if gate else (frame, [])
                for reply in replies:
                    await down.send(reply)
                if forward is not None:
                    await up.send(forward)

        tasks = [asyncio.ensure_future(c()) for c in (server_to_client, client_to_server)]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            await up.close()
            await down.close()
            self.clients.pop(cid, None)
            self.log.info('client %d left (%d frames sent)', cid, stats['sent'])

    # --- figures --------------------------------------------------------------------------

    def snapshot(self):
        """[{id, peer, subprotocol, sent, refused}] of the connected clients."""
        return [
            {
                'id': s['id'],
                'peer': s['peer'],
                'subprotocol': s['subprotocol'],
                'sent': s['sent'],
                'refused': s['gate'].refused if s['gate'] else 0,
            }
            for s in list(self.clients.values())
        ]


def _peer(ws):
    try:
        host, port = ws.remote_address[:2]
        return f'{host}:{port}'
    except (TypeError, ValueError):
        return '?'
