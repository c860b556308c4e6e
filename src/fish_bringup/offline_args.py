"""What the offline commands (simulate, sweep, fit, optimize, their --pilot forms) share:
the model's settings from ``--model`` and ``--set``, and a Ctrl-C that reaches the search.

Both `offline_cli` and `pilot_offline` import it, so neither imports the other.
"""

import contextlib
import signal
import sys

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


def evaluation_progress(total, lines, says, first=False):
    """A search's ``progress(evaluations, best)`` callback: a line on stderr about ``lines``
    times over ``total`` evaluations (and at the first, with ``first``), as ``says(evaluations,
    best)`` words it."""
    state = {'last': 0}

    def progress(evaluations, best):
        if evaluations - state['last'] >= max(1, total // lines) or (first and evaluations == 1):
            state['last'] = evaluations
            print(f'  {says(evaluations, best)}', file=sys.stderr, flush=True)

    return progress
