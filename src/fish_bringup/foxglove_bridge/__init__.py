"""The Foxglove bridge (`fish-foxglove`): the ROS graph served over the Foxglove WebSocket
protocol through the foxglove-sdk server.

The pure parts import no ROS package (tests/test_layering.py): :mod:`.schema` (the
``ros2msg`` schema text of a type), :mod:`.policy` (what a client may publish),
:mod:`.buffer` (the bounded, drop-counting buffer of each client), :mod:`.gate` (the
protocol checks of a client's frames) and :mod:`.compat` (the subprotocols, and the front
server that serves them all). :mod:`.node` is the ROS node on top.
"""
