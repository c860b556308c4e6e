"""The one exception family of fish_dynamics_sim: catch :class:`SimError` for any of them."""


class SimError(Exception):
    """Base of every error raised by fish_dynamics_sim."""


class ModelError(SimError, ValueError):
    """A body, fluid or control parameter that the model cannot use."""


class SimulationError(SimError, RuntimeError):
    """The integration cannot go on (a state went non-finite, bad inputs)."""


class TargetError(SimError, ValueError):
    """A joint-target series that cannot drive the simulator."""


class CameraError(SimError, ValueError):
    """A virtual-camera setting outside what the camera can render (names it and its range)."""


class OfflineError(SimError, ValueError):
    """A bad argument of an offline tool, with what to do."""


class FitError(OfflineError):
    """A bad measurement, bound or option of a fit, said with where and what is valid."""


class OptimizeError(OfflineError):
    """A bad objective, bound or option of `fish optimize`."""


class SchedulerError(SimError, ValueError):
    """A bad ``--scheduler`` or ``--workers``, a cluster that cannot be reached or lost a
    worker, or Dask missing: said with what to do."""
