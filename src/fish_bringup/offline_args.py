"""What the offline commands (simulate, sweep, fit, optimize, their --pilot forms) share:
the model's settings from ``--model`` and ``--set``, and a Ctrl-C that reaches the search.

Both `offline_cli` and `pilot_offline` import it, so neither imports the other.
"""

import contextlib
import signal

from fish_dynamics_sim.offline import parse_assignment


@contextlib.contextmanager
def interruptible():
    """Ctrl-C raises KeyboardInterrupt inside (a search ends with its best so far), whatever
    handler was installed; the handler is put back after."""
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def model_settings(args):
    """The model parameters of ``--model FILE`` (a ROS parameter file, as fish fit writes),
    then ``--set NAME=VALUE`` over them."""
    settings = {}
    if getattr(args, 'model', None):
        from fish_dynamics_sim.fit import read_model_file

        settings.update(read_model_file(args.model))
    settings.update(parse_assignment(s) for s in args.set)
    return settings
