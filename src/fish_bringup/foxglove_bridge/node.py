"""`fish-foxglove`: the ROS graph live in Foxglove and Lichtblick (imports rclpy; the node).

Every topic of the graph is advertised as it appears (polled every ``discovery_period``):
a channel of ``cdr`` messages with the type's ``ros2msg`` schema text. A topic is subscribed
in ROS (raw: the wire bytes are forwarded untouched) only while a client subscribes to it;
a transient-local topic (``/fish/gait``, ``/fish/estop``, ...) is subscribed from the start
and its last message is sent to each client that subscribes. A client may publish only the
topics of :mod:`.policy`; it may get and set every node's parameters (through the nodes'
own parameter services: their validation, their refusals) and call the services named in
``services``. How a slow client is handled: :mod:`.compat` (the SDK's per-client backlog,
``client_buffer_frames``).
"""

import importlib
import queue
import sys
import threading
import time

import foxglove
from foxglove import (
    MessageSchema,
    Parameter,
    ParameterType,
    Schema,
    Service,
    ServiceSchema,
    StatusLevel,
)
from foxglove.websocket import Capability
from rcl_interfaces.msg import Parameter as RosParameter
from rcl_interfaces.msg import ParameterEvent, ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

from fish_bringup.errors import BridgeError
from fish_bringup.foxglove_bridge import parameters as pv
from fish_bringup.foxglove_bridge.compat import UPSTREAM, FrontServer
from fish_bringup.foxglove_bridge.gate import ClientGate, cdr_payload_check
from fish_bringup.foxglove_bridge.policy import ClientPublishPolicy, canonical_type
from fish_bringup.foxglove_bridge.schema import (
    SchemaError,
    message_definition,
    service_definitions,
)
from fish_msgs_py import contract, diagnostics, qos
from fish_msgs_py.diagnostics import REFUSAL_WARN_S, Refusals
from fish_msgs_py.params import (
    FishNode,
    declare_read_only,
    float_range,
    int_range,
    parameter_lines,
)
from fish_msgs_py.runner import run_node

NODE_NAME = 'foxglove'
DEFAULT_PORT = 8765
#: How long a client's message may wait for a new publisher of the bridge to match, s.
MATCH_WAIT_S = 5.0
#: Messages waiting for one client in the SDK's backlog (its message_backlog_size), by default:
#: with 640 x 480 rgb8 camera frames alone, 59 MB for a client that stops reading.
DEFAULT_BACKLOG = 64
#: Topics never advertised (the graph's own bookkeeping).
ALWAYS_EXCLUDED = ('/parameter_events', '/rosout')

PARAMETERS = {
    'port': (
        DEFAULT_PORT,
        'TCP port of the WebSocket server (0: any free one, logged)',
        int_range(0, 65535),
    ),
    'host': (
        '127.0.0.1',
        "address to listen on: '127.0.0.1' this host only, '0.0.0.0' "
        'every interface (fish up --network)',
        None,
    ),
    'discovery_period': (
        0.5,
        'period of the look at the ROS graph for new topics, services and nodes [s]',
        float_range(0.05, 60.0),
    ),
    'client_buffer_frames': (
        DEFAULT_BACKLOG,
        "messages waiting for one client (the SDK's message_backlog_size); past it its "
        'oldest data message is dropped, and a client whose control messages fill it is '
        'disconnected',
        int_range(1, 1 << 20),
    ),
    'client_publish_topics': (
        '',
        'comma-separated topics a client may publish besides '
        '/fish/gait_command, /fish/estop and (with the pilot) its goal '
        'topics',
        None,
    ),
    'services': (
        'sim/reset,servo_driver/neutral',
        'comma-separated services offered to clients (relative: in the namespace), '
        'when they are in the graph',
        None,
    ),
    'exclude_topics': ('', 'comma-separated topics not to advertise', None),
    'ros_timeout': (
        3.0,
        'how long a parameter or service call to a node may take [s]',
        float_range(0.1, 60.0),
    ),
    'diagnostics_period': (1.0, 'period of /diagnostics [s]', float_range(0.1, 60.0)),
}


def _csv(text):
    return [t.strip() for t in (text or '').split(',') if t.strip()]


def import_type(name):
    """The Python class of ``pkg/msg/Type`` or ``pkg/srv/Type``."""
    pkg, kind, base = name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), base)


class _Topic:
    """A ROS topic advertised as a Foxglove channel."""

    def __init__(self, name, type_name, channel):
        self.name, self.type_name, self.channel = name, type_name, channel
        self.subscription = None
        self.clients = set()
        self.latched = False
        self.matched = False  # subscribed with the QoS of publishers (not a guess)
        self.last = None
        self.received = 0


class FoxgloveBridge(FishNode):
    """The Foxglove bridge node (see the module doc)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, namespace=contract.NAMESPACE, **kwargs)
        self.p = declare_read_only(self, PARAMETERS)
        ns = self.get_namespace().rstrip('/')
        self._ns = ns
        self._lock = threading.RLock()
        self._topics = {}  # topic -> _Topic
        self._by_channel = {}  # channel id -> _Topic
        self._schemas = {}  # type -> text or None (no definition)
        self._client_pubs = {}  # topic -> rclpy publisher
        self._client_channels = {}  # (client id, client channel id) -> (topic, publisher)
        self._created = {}  # topic -> when the bridge's publisher of it was created
        # client messages are published from a thread of the bridge's own, in order: the
        # wait for a new publisher's matching must not hold the SDK's thread
        self._outbox = queue.Queue()
        threading.Thread(
            target=self._publish_client_messages, daemon=True, name='client-publish'
        ).start()
        self._offered_services = {}  # name -> type, offered to clients
        self._service_clients = {}
        self._param_clients = {}
        self._param_subscribed = set()
        self._node_names = set()
        self.refusals = Refusals()
        self.client_messages = 0
        self._excluded = set(ALWAYS_EXCLUDED) | set(_csv(self.p['exclude_topics']))
        self.policy = ClientPublishPolicy(
            ns or '/',
            [self._absolute(t) for t in _csv(self.p['client_publish_topics'])],
            pilot_present=lambda: f'{ns}/pilot' in self._node_names,
            graph_type=self._graph_type,
        )

        self.fx_context = foxglove.Context()
        try:
            self.sdk = foxglove.start_server(
                name='fish-foxglove',
                host='127.0.0.1',
                port=0,
                context=self.fx_context,
                server_listener=self,
                capabilities=[
                    Capability.ClientPublish,
                    Capability.Parameters,
                    Capability.Services,
                ],
                supported_encodings=['cdr'],
                message_backlog_size=self.p['client_buffer_frames'],
            )
        except Exception as exc:
            raise BridgeError(f'the foxglove-sdk server did not start: {exc}') from None
        self.front = FrontServer(
            self.sdk.port, self.p['host'], self.p['port'], gate_factory=self._new_gate
        )
        try:
            self.port = self.front.start()
        except OSError as exc:
            self.sdk.stop()
            raise BridgeError(
                f'cannot listen on {self.p["host"]}:{self.p["port"]}: '
                f'{exc.strerror or exc} (another bridge running? give another '
                'port: -p port:=8766, or fish up --foxglove 8766)'
            ) from None

        for topic, type_name in self.policy.fixed.items():  # matched before a client comes
            self._publisher(topic, type_name)
        self.pub_diag = qos.publisher(self, contract.TOPIC_DIAGNOSTICS)
        self.create_subscription(
            ParameterEvent, '/parameter_events', self._on_parameter_event, QoSProfile(depth=100)
        )
        self._discover()
        self.create_timer(self.p['discovery_period'], self._discover)
        self.create_timer(self.p['diagnostics_period'], self._publish_diagnostics)
        self.get_logger().info(
            f'serving ws://{self.p["host"]}:{self.port} (subprotocols '
            f'{", ".join(UPSTREAM)}); open it in Foxglove or Lichtblick: Open connection, '
            f'Foxglove WebSocket, ws://localhost:{self.port}'
        )

    def _absolute(self, topic):
        return topic if topic.startswith('/') else f'{self._ns}/{topic}'

    def _new_gate(self):
        return ClientGate(self.policy, cdr_payload_check)

    # --- the graph ------------------------------------------------------------------------

    def _graph_type(self, topic):
        with self._lock:
            rec = self._topics.get(topic)
        return rec.type_name if rec else None

    def _discover(self):
        names = self.get_topic_names_and_types()
        self._node_names = {
            (ns.rstrip('/') + '/' + n) for n, ns in self.get_node_names_and_namespaces()
        }
        present = set()
        for topic, types in names:
            if topic in self._excluded or len(types) != 1:
                continue
            present.add(topic)
            with self._lock:
                rec = self._topics.get(topic)
            if rec is None:
                rec = self._advertise(topic, types[0])
            if rec is not None and not rec.latched and rec.subscription is None:
                self._check_latched(rec)
            elif rec is not None and rec.subscription is not None and not rec.matched:
                self._resubscribe_when_published(rec)
        with self._lock:
            gone = [rec for t, rec in self._topics.items() if t not in present]
        for rec in gone:
            self._unadvertise(rec)
        self._discover_services()

    def _advertise(self, topic, type_name):
        if type_name not in self._schemas:
            try:
                self._schemas[type_name] = message_definition(type_name)
                import_type(type_name)
            except (SchemaError, ImportError, AttributeError, ValueError) as exc:
                self._schemas[type_name] = None
                self.get_logger().warn(f'{type_name} is not advertised: {exc}')
        text = self._schemas[type_name]
        if text is None:
            return None
        channel = foxglove.Channel(
            topic,
            message_encoding='cdr',
            schema=Schema(name=type_name, encoding='ros2msg', data=text.encode()),
            context=self.fx_context,
        )
        rec = _Topic(topic, type_name, channel)
        with self._lock:
            self._topics[topic] = rec
            self._by_channel[channel.id()] = rec
        return rec

    def _unadvertise(self, rec):
        with self._lock:
            self._topics.pop(rec.name, None)
            self._by_channel.pop(rec.channel.id(), None)
            sub, rec.subscription = rec.subscription, None
        if sub is not None:
            self.destroy_subscription(sub)
        rec.channel.close()

    def _publisher_qos(self, topic):
        """(QoS matching what the publishers offer, whether they all latch)."""
        infos = [
            i
            for i in self.get_publishers_info_by_topic(topic)
            if i.node_name != NODE_NAME or i.node_namespace.rstrip('/') != self._ns
        ]
        if not infos:
            return None, False
        reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        profile = QoSProfile(
            depth=10 if reliable else 5,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        return profile, latched

    def _check_latched(self, rec):
        profile, latched = self._publisher_qos(rec.name)
        if latched:  # subscribed from the start: its last message for late clients
            with self._lock:
                rec.latched = True
                self._subscribe_ros(rec, profile)

    def _resubscribe_when_published(self, rec):
        """A topic subscribed before it had a publisher got a guessed QoS: once publishers
        appear, subscribe again with theirs (a reliable guess misses best-effort ones)."""
        profile, latched = self._publisher_qos(rec.name)
        if profile is None:
            return
        with self._lock:
            sub, rec.subscription = rec.subscription, None
            rec.latched = rec.latched or latched
            self._subscribe_ros(rec, profile)
        if sub is not None:
            self.destroy_subscription(sub)

    def _subscribe_ros(self, rec, profile=None):
        """Subscribe ``rec`` in ROS (raw) with the QoS its publishers offer (under the lock)."""
        if rec.subscription is not None:
            return
        if profile is None:
            profile, latched = self._publisher_qos(rec.name)
            rec.latched = rec.latched or latched
        rec.matched = profile is not None
        profile = profile or QoSProfile(depth=10)

        def forward(data, rec=rec):
            rec.received += 1
            if rec.latched:
                rec.last = data
            rec.channel.log(data, log_time=time.time_ns())

        rec.subscription = self.create_subscription(
            import_type(rec.type_name), rec.name, forward, profile, raw=True
        )

    # --- the SDK's callbacks (its threads) ------------------------------------------------

    def on_subscribe(self, client, channel):
        with self._lock:
            rec = self._by_channel.get(channel.id)
            if rec is None:
                return
            rec.clients.add(client.id)
            if rec.subscription is None:
                self._subscribe_ros(rec)
            last = rec.last
        if last is not None:
            # client.id is the SDK's ClientId, not its SinkId: the SDK (0.30.3) does not
            # expose a client's sink id to Python. The two coincide only because both are
            # process-wide counters from 1 and each connected client takes one of each, and
            # this process makes no other sink: an MCAP writer or a second server opened
            # here would shift the sink ids, and the last message would go to another
            # client or to none
            rec.channel.log(last, log_time=time.time_ns(), sink_id=client.id)

    def on_unsubscribe(self, client, channel):
        with self._lock:
            rec = self._by_channel.get(channel.id)
            if rec is None:
                return
            rec.clients.discard(client.id)
            sub = None
            if not rec.clients and not rec.latched:
                sub, rec.subscription = rec.subscription, None
        if sub is not None:
            self.destroy_subscription(sub)

    def on_client_advertise(self, client, channel):
        reason = self.policy.check(channel.topic, channel.encoding, channel.schema_name)
        if reason:  # the front server's gate refused it already; this is the second line
            self.refusals.note(reason)
            return
        topic = channel.topic
        pub = self._publisher(topic, canonical_type(channel.schema_name))
        with self._lock:
            self._client_channels[(client.id, channel.id)] = (topic, pub)
        self.get_logger().info(f'client {client.id} publishes {topic}')

    def _publisher(self, topic, type_name):
        """The bridge's publisher of ``topic`` (the contract's QoS for a contract topic)."""
        with self._lock:
            pub = self._client_pubs.get(topic)
            if pub is None:
                short = topic[len(self._ns) + 1 :] if topic.startswith(self._ns + '/') else topic
                profile = (
                    qos.for_topic(short) if short in contract.TOPICS else QoSProfile(depth=10)
                )
                pub = self.create_publisher(import_type(type_name), topic, profile)
                self._client_pubs[topic] = pub
                self._created[topic] = time.monotonic()
            return pub

    def on_client_unadvertise(self, client, client_channel_id):
        with self._lock:
            self._client_channels.pop((client.id, client_channel_id), None)

    def on_message_data(self, client, client_channel_id, data):
        with self._lock:
            entry = self._client_channels.get((client.id, client_channel_id))
        if entry is None or len(data) < 4:
            return
        self._outbox.put((entry, bytes(data)))

    def _publish_client_messages(self):
        while True:
            item = self._outbox.get()
            if item is None:
                return
            (topic, pub), data = item
            # a publisher created for this client matches its subscribers after discovery
            # (up to seconds): a volatile message sent before that would be lost, so wait
            # until it has matched every subscription the graph shows (or MATCH_WAIT_S)
            deadline = self._created.get(topic, 0.0) + MATCH_WAIT_S
            try:
                while time.monotonic() < deadline and pub.get_subscription_count() < max(
                    1, self.count_subscribers(topic)
                ):
                    time.sleep(0.05)
                pub.publish(data)
            except Exception as exc:  # the node is shutting down
                self.get_logger().warn(f'client message on {topic} not published: {exc}')
                continue
            self.client_messages += 1

    # --- parameters -----------------------------------------------------------------------

    def _call(self, cache, srv_type, name, request, tries=1):
        """Call service ``name`` and wait (from an SDK thread: the executor answers).

        ``tries`` > 1 for a call that may be repeated (a get or a list): a new client's
        first request can reach a node before the node's reply writer has matched the
        client, and that reply is lost (ROS 2 checks only the request side on
        wait_for_service), so a call that timed out is sent again."""
        with self._lock:
            cli = cache.get(name)
            if cli is None:
                cli = cache[name] = self.create_client(srv_type, name)
        if not cli.wait_for_service(timeout_sec=self.p['ros_timeout']):
            raise TimeoutError(f'{name} is not available')
        for _ in range(tries):
            done = threading.Event()
            future = cli.call_async(request)
            future.add_done_callback(lambda _, d=done: d.set())
            if done.wait(self.p['ros_timeout']):
                return future.result()
            future.cancel()
        raise TimeoutError(
            f'{name} did not answer within {self.p["ros_timeout"]:g} s'
            + (f' ({tries} tries)' if tries > 1 else '')
        )

    def _parameter_nodes(self):
        services = {name for name, _ in self.get_service_names_and_types()}
        return sorted(n for n in self._node_names if f'{n}/get_parameters' in services)

    def _get(self, node, names=None):
        if names is None:
            listed = self._call(
                self._param_clients,
                ListParameters,
                f'{node}/list_parameters',
                ListParameters.Request(),
                tries=3,
            )
            names = list(listed.result.names)
        if not names:
            return []
        got = self._call(
            self._param_clients,
            GetParameters,
            f'{node}/get_parameters',
            GetParameters.Request(names=names),
            tries=3,
        )
        out = []
        for name, value in zip(names, got.values, strict=False):
            out.append(_to_foxglove(f'{node}.{name}', value))
        return out

    def on_get_parameters(self, client, param_names, request_id=None):
        wanted = {}
        for full in param_names or ():
            try:
                node, param = pv.split_name(full)
            except pv.ParameterValueError as exc:
                self._status(str(exc))
                continue
            wanted.setdefault(node, []).append(param)
        nodes = wanted or dict.fromkeys(self._parameter_nodes())
        out = []
        for node, names in nodes.items():
            try:
                out += self._get(node, names)
            except Exception as exc:
                self.get_logger().warn(f'parameters of {node}: {exc}')
        return out

    def on_set_parameters(self, client, parameters, request_id=None):
        by_node = {}
        for p in parameters:
            try:
                node, name = pv.split_name(p.name)
                hint = (
                    'float64'
                    if p.type == ParameterType.Float64
                    else 'float64_array'
                    if p.type == ParameterType.Float64Array
                    else None
                )
                code, value = pv.from_plain(p.get_value(), hint, p.name)
            except pv.ParameterValueError as exc:
                self._status(f'parameter not set: {exc}')
                continue
            msg = ParameterValue(type=code)
            setattr(msg, pv.FIELDS[code], value)
            by_node.setdefault(node, []).append(RosParameter(name=name, value=msg))
        out = []
        for node, params in by_node.items():
            try:
                result = self._call(
                    self._param_clients,
                    SetParameters,
                    f'{node}/set_parameters',
                    SetParameters.Request(parameters=params),
                )
                for param, res in zip(params, result.results, strict=False):
                    if not res.successful:
                        self._status(f'{node}.{param.name} not set: {res.reason}')
                out += self._get(node, [p.name for p in params])
            except Exception as exc:
                self._status(f'parameters of {node} not set: {exc}')
        return out

    def on_parameters_subscribe(self, param_names):
        with self._lock:
            self._param_subscribed |= set(param_names)

    def on_parameters_unsubscribe(self, param_names):
        with self._lock:
            self._param_subscribed -= set(param_names)

    def _on_parameter_event(self, event):
        node = event.node.rstrip('/')
        changed = [
            _to_foxglove(f'{node}.{p.name}', p.value)
            for p in (*event.new_parameters, *event.changed_parameters)
        ]
        with self._lock:
            wanted = [p for p in changed if p.name in self._param_subscribed]
        if wanted:
            self.sdk.publish_parameter_values(wanted)

    def _status(self, message, level=StatusLevel.Error):
        self.refusals.note(message)
        self.get_logger().warn(message)
        self.sdk.publish_status(message, level)

    # --- services -------------------------------------------------------------------------

    def _discover_services(self):
        wanted = {self._absolute(s) for s in _csv(self.p['services'])}
        present = {
            n: t[0] for n, t in self.get_service_names_and_types() if n in wanted and len(t) == 1
        }
        for name in [n for n in self._offered_services if n not in present]:
            self.sdk.remove_services([name])
            del self._offered_services[name]
        for name, type_name in present.items():
            if name in self._offered_services:
                continue
            try:
                self.sdk.add_services([self._service(name, type_name)])
            except Exception as exc:
                self.get_logger().warn(f'service {name} not offered: {exc}')
                continue
            self._offered_services[name] = type_name

    def _service(self, name, type_name):
        srv = import_type(type_name)
        request_text, response_text = service_definitions(type_name)

        def schema(suffix, text):
            return MessageSchema(
                encoding='cdr',
                schema=Schema(name=f'{type_name}{suffix}', encoding='ros2msg', data=text.encode()),
            )

        def handler(request):
            message = deserialize_message(bytes(request.payload), srv.Request)
            response = self._call(self._service_clients, srv, name, message)
            return serialize_message(response)

        return Service(
            name,
            schema=ServiceSchema(
                type_name,
                request=schema('_Request', request_text),
                response=schema('_Response', response_text),
            ),
            handler=handler,
        )

    # --- diagnostics ----------------------------------------------------------------------

    def _publish_diagnostics(self):
        clients = self.front.snapshot()
        with self._lock:
            subscribed = sorted(t for t, r in self._topics.items() if r.clients)
            channels = len(self._topics)
        values = {
            'url': f'ws://{self.p["host"]}:{self.port}',
            'clients': len(clients),
            'channels': channels,
            'subscribed_topics': ', '.join(subscribed),
            'client_buffer_frames': self.p['client_buffer_frames'],
            'client_messages_published': self.client_messages,
            'refused': self.refusals.count + sum(c['refused'] for c in clients),
            'last_refusal': self.refusals.last,
        }
        for c in clients:  # what the SDK drops for a slow client it does not tell
            values[f'client {c["id"]}'] = (
                f'{c["peer"]} {c["subprotocol"]}: sent {c["sent"]}, refused {c["refused"]}'
            )
        refusal = self.refusals.recent()
        if refusal:
            level, message = (
                diagnostics.WARN,
                (f'refused (shown for {REFUSAL_WARN_S:g} s): {refusal}'),
            )
        else:
            level, message = diagnostics.OK, f'serving {len(clients)} clients'
        self.publish_status('bridge', 'foxglove', level, message, values)

    def destroy_node(self):
        self.front.stop()
        self.sdk.stop()
        self._outbox.put(None)
        super().destroy_node()


def _to_foxglove(name, value):
    """A foxglove Parameter of a rcl_interfaces ParameterValue."""
    plain, hint = pv.to_plain(value.type, getattr(value, pv.FIELDS.get(value.type, 'type')))
    if plain is None:
        return Parameter(name)
    kind = {
        'float64': ParameterType.Float64,
        'float64_array': ParameterType.Float64Array,
        'byte_array': ParameterType.ByteArray,
    }.get(hint)
    return Parameter(name, value=plain, type=kind) if kind else Parameter(name, value=plain)


def main(args=None):
    """Entry point of ``fish-foxglove`` (takes ``--ros-args`` like any ROS node)."""
    return run_node(
        FoxgloveBridge, 'fish-foxglove', _help(), (BridgeError,), args, large_data=True
    )


def _help():
    lines = [
        'usage: fish-foxglove [--ros-args -p port:=8765 -p host:=127.0.0.1 ...]',
        '',
        'The Foxglove bridge: every topic of the ROS graph over the Foxglove WebSocket',
        'protocol (foxglove-sdk), for Foxglove and Lichtblick (subprotocols '
        + ', '.join(UPSTREAM)
        + ').',
        'Clients may publish /fish/gait_command, /fish/estop and the pilot goal topics,',
        "get and set the nodes' parameters and call /fish/sim/reset and",
        '/fish/servo_driver/neutral. `fish up --foxglove [PORT]` starts it with the fish.',
        '',
        'parameters (read-only):',
    ]
    return '\n'.join(lines + parameter_lines(PARAMETERS))


if __name__ == '__main__':
    sys.exit(main())
