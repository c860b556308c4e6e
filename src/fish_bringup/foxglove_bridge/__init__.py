"""The Foxglove bridge (`fish-foxglove`): the ROS graph served over the Foxglove WebSocket
protocol through the foxglove-sdk server.

The pure parts import no ROS package (tests/test_layering.py): :mod:`.schema` (the
``ros2msg`` schema text of a type), :mod:`.policy` (what a client may publish),
:mod:`.gate` (the checks of a client's frames, answered to that client alone) and
:mod:`.compat` (the subprotocols, and the front server relaying every client to the SDK's,
whose per-client backlog does the queueing and dropping). :mod:`.node` is the ROS node on
top.
"""

import sys

#: What to run when the bridge's own dependencies are missing (no rosdep key for the SDK).
INSTALL_HINT = (
    'python3 -m pip install foxglove-sdk websockets (or pip install '
    "'robofish[foxglove]'); the module foxglove comes from the distribution "
    'foxglove-sdk, not from the unrelated project foxglove on PyPI'
)


def main(args=None):
    """Entry point of ``fish-foxglove``: the node's, or one line naming what to install
    when foxglove-sdk or websockets is missing (exit 1)."""
    try:
        from fish_bringup.foxglove_bridge.node import main as node_main
    except ModuleNotFoundError as exc:
        if exc.name not in ('foxglove', 'websockets'):
            raise
        print(
            f'fish-foxglove: the Foxglove bridge needs the Python module {exc.name}, '
            f'which {sys.executable} cannot import: {INSTALL_HINT}',
            file=sys.stderr,
        )
        return 1
    return node_main(args)
