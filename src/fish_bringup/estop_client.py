"""`fish estop on|off`: latch or release the e-stop on ``/fish/estop``.

The message is published reliable and transient-local (latched), so a node that starts
later still gets it while this command runs. The command waits until at least one node that
acts on the e-stop (the servo driver, the sim) has matched, holds the message long enough
for it to be delivered, and exits; each node keeps its own e-stop state afterwards.
"""

import sys
import time

from fish_msgs_py import contract

EXIT_NO_LISTENER = 2


def publish_estop(engaged, timeout=10.0, hold=0.5, context=None):
    """Publish the e-stop; return the number of subscribers that matched (0 = nobody)."""
    from fish_msgs_py.dds import use_suite_profile

    use_suite_profile()
    import rclpy
    from std_msgs.msg import Bool

    from fish_msgs_py import qos

    own = context is None
    if own:
        context = rclpy.Context()
        rclpy.init(context=context)
    node = rclpy.create_node(
        'fish_estop', namespace=contract.NAMESPACE, context=context, start_parameter_services=False
    )
    try:
        pub = qos.publisher(node, contract.TOPIC_ESTOP)
        pub.publish(Bool(data=bool(engaged)))
        deadline = time.monotonic() + timeout
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        matched = pub.get_subscription_count()
        if matched:
            time.sleep(hold)  # transient local: delivered to late matches meanwhile
        return matched
    finally:
        node.destroy_node()
        if own:
            rclpy.try_shutdown(context=context)


def main(args):
    engaged = args.state == 'on'
    matched = publish_estop(engaged, timeout=args.timeout)
    topic = f'{contract.NAMESPACE}/{contract.TOPIC_ESTOP}'
    if not matched:
        print(
            f'fish estop: nobody subscribes {topic} within {args.timeout:g} s (is the servo '
            'driver or the sim running, on this ROS_DOMAIN_ID?)',
            file=sys.stderr,
        )
        return EXIT_NO_LISTENER
    print(
        f'e-stop {"engaged" if engaged else "released"} on {topic} ({matched} '
        f'subscriber{"s" if matched != 1 else ""})'
    )
    return 0
