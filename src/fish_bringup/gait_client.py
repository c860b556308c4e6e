"""`fish gait`: apply a gait to the running cpg node atomically, over its parameter services."""

import sys
import time

from fish_bringup.errors import BringupError
from fish_msgs_py import contract
from fish_msgs_py.errors import GaitCommandError
from fish_msgs_py.gait import FIELDS, Gait, GaitCommand

EXIT_REFUSED = 1
EXIT_UNREACHABLE = 2


class GaitClientError(BringupError, RuntimeError):
    """The cpg node could not be reached or did not answer."""


def command_parameters(command):
    """The parameters a command sets: every field when it names a preset, else only its own
    (the node keeps its current values for the rest)."""
    if command.motion is not None:
        return command.resolve().as_dict()
    return dict(command.fields)


def apply_gait(text, node_path=f'{contract.NAMESPACE}/cpg', timeout=10.0, context=None):
    """Parse ``text``, set its parameters on ``node_path`` atomically, return the gait.

    Returns:
        The :class:`Gait` the node runs afterwards.

    Raises:
        GaitCommandError: the command was refused (locally or by the node), with the reason.
        GaitClientError: the node did not answer within ``timeout`` s.
    """
    from fish_msgs_py.dds import use_suite_profile

    use_suite_profile()
    import rclpy
    from rcl_interfaces.srv import GetParameters, SetParametersAtomically
    from rclpy.parameter import Parameter, parameter_value_to_python

    command = GaitCommand.parse(text)
    values = command_parameters(command)
    own_context = context is None
    if own_context:
        context = rclpy.Context()
        rclpy.init(context=context)
    node = rclpy.create_node('fish_gait_client', context=context, start_parameter_services=False)
    try:
        set_client = node.create_client(
            SetParametersAtomically, f'{node_path}/set_parameters_atomically'
        )
        get_client = node.create_client(GetParameters, f'{node_path}/get_parameters')
        if not wait_for_services([set_client, get_client], timeout, context.ok):
            raise GaitClientError(
                f'no cpg node answered at {node_path} within {timeout:g} s: start it with '
                '`fish-cpg` (or `fish up`), and check that ROS_DOMAIN_ID and '
                'ROS_AUTOMATIC_DISCOVERY_RANGE match'
            )
        request = SetParametersAtomically.Request(
            parameters=[
                Parameter(name, value=value).to_parameter_msg() for name, value in values.items()
            ]
        )
        result = _call(node, set_client, request, timeout, context).result
        if not result.successful:
            raise GaitCommandError(result.reason or 'refused by the cpg node (no reason given)')
        names = list(FIELDS)
        response = _call(node, get_client, GetParameters.Request(names=names), timeout, context)
        return Gait.from_dict(
            {n: parameter_value_to_python(v) for n, v in zip(names, response.values, strict=True)}
        )
    finally:
        node.destroy_node()
        if own_context:
            rclpy.try_shutdown(context=context)


#: How often :func:`wait_for_services` looks, s (rclpy's wait_for_service sleeps 0.25 s
#: between looks, one service after the other: up to half a second lost per command).
POLL_S = 0.005


def wait_for_services(clients, timeout, ok=lambda: True, clock=time.monotonic, sleep=time.sleep):
    """Wait until every client's service is ready (discovered with its reply path), looking
    every :data:`POLL_S` s; True once they all are, False after ``timeout`` s or once ``ok()``
    turns False (the context shut down)."""
    deadline = clock() + timeout
    while ok():
        if all(client.service_is_ready() for client in clients):
            return True
        if clock() >= deadline:
            return False
        sleep(POLL_S)
    return False


def _call(node, client, request, timeout, context):
    import rclpy

    future = client.call_async(request)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.spin_until_future_complete(future, timeout_sec=timeout)
    executor.remove_node(node)
    if not future.done():
        raise GaitClientError(f'the cpg node did not answer within {timeout:g} s')
    return future.result()


def main(args):
    """Run ``fish gait`` with parsed arguments; returns the exit code."""
    from fish_cpg.motions import classify
    from fish_msgs_py.gait import read_gait_text

    if (args.gait is None) == (args.file is None):
        print('fish gait: give a gait (PRESET|YAML) or --file FILE, one of them', file=sys.stderr)
        return EXIT_REFUSED
    try:
        text = read_gait_text(args.file or args.gait)
        if args.file and text == args.file:
            raise GaitCommandError(f'--file {args.file}: no such YAML file')
        gait = apply_gait(text, node_path=args.node, timeout=args.timeout)
    except GaitCommandError as exc:
        print(f'fish gait: refused: {exc}', file=sys.stderr)
        return EXIT_REFUSED
    except GaitClientError as exc:
        print(f'fish gait: {exc}', file=sys.stderr)
        return EXIT_UNREACHABLE
    print(gait.to_yaml(motion_class=classify(gait)), end='')
    return 0
