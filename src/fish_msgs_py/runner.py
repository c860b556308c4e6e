"""The one `main()` of every node of the suite (imports rclpy; nodes only)."""

import contextlib
import signal
import sys
import threading
import time

import rclpy
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
)
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from fish_msgs_py.dds import use_suite_profile
from fish_msgs_py.robot import RobotError


def run_node(factory, prog, help_text, bad_parameter_errors=(), args=None, large_data=False):
    """Init rclpy, build the node, spin until Ctrl-C or SIGTERM, shut down cleanly.

    Args:
        factory: builds the node (called after ``rclpy.init``).
        prog: the executable's name, for messages.
        help_text: printed for ``-h``/``--help`` outside ``--ros-args``.
        bad_parameter_errors: exceptions that mean a bad parameter at start-up; they are
            printed as one line and exit 2 (rclpy's InvalidParameterValueException always is).
        large_data: the node carries camera frames: the shared-memory Fast DDS profile
            (else one without shared memory; see :mod:`fish_msgs_py.dds`).

    Returns:
        The exit code.
    """
    argv = sys.argv if args is None else args
    if any(a in ('-h', '--help') for a in argv[1:]) and '--ros-args' not in argv:
        try:
            print(help_text, flush=True)
        except BrokenPipeError:  # `fish-sim --help | head`
            sys.stdout = None
        return 0
    use_suite_profile(large_data=large_data)  # before rclpy creates the participant
    rclpy.init(args=argv)
    node = None
    try:
        node = factory()
        if hasattr(node, 'forget_unknown_parameters'):
            node.forget_unknown_parameters()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except InvalidParameterTypeException as exc:
        print(
            f'{prog}: bad parameter: {exc}. Give a floating-point parameter a number '
            "(1.5, or a whole 2), a list one [0.1, 0.2], a text one 'text'.",
            file=sys.stderr,
        )
        return 2
    except (InvalidParameterValueException, RobotError, *bad_parameter_errors) as exc:
        print(f'{prog}: bad parameter: {exc}', file=sys.stderr)
        return 2
    except Exception as exc:
        if not _shutting_down():
            raise
        # Ctrl-C or SIGTERM shut the context down while a callback was publishing, or while
        # the executor took a message: that is a clean stop, not a crash.
        print(f'{prog}: stopped during a callback ({type(exc).__name__})', file=sys.stderr)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _shutting_down(wait_s=1.0):
    """Whether the context is down or going down: rclpy's signal handler shuts it down from
    its own thread, so an exception raised by the stop (a take from a subscription being
    torn down, seen in CI) can come a moment before rclpy.ok() turns False."""
    deadline = time.monotonic() + wait_s
    while rclpy.ok():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


@contextlib.contextmanager
def command_node(name, large_data=True):
    """rclpy and one node for a command (``fish bag record``, ``fish bag play``), torn down
    after; yields ``(node, stop)``, ``stop`` a threading.Event that SIGINT and SIGTERM set.

    rclpy's own signal handlers stay out of the way, so a callback is never cut short
    between writing a message and counting it; the command polls ``stop`` instead.
    ``large_data``: the shared-memory Fast DDS profile (bags carry camera frames).
    """
    use_suite_profile(large_data=large_data)  # before rclpy creates the participant
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = None
    try:
        node = rclpy.create_node(name, start_parameter_services=False)
        yield node, stop
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
