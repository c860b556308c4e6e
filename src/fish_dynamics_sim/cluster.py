"""Batches of fish spread over Dask: the scheduler behind `fish sweep`, `fish fit` and
`fish optimize` (``--scheduler``, ``--workers``).

A *batch* is what the serial run simulates in one go (a sweep's points, one evaluation's
cases, a population); :class:`Runner` cuts it into tasks of consecutive fish and runs them:

- ``serial`` (the default): in this process, one task of the whole batch, numba over all
  cores; no Dask needed.
- ``processes``: a local Dask cluster of ``--workers N`` processes (default: the cores).
- ``threads``: a local Dask cluster of one process with N threads, its tasks' simulations
  one at a time (numba's parallel loops may not be launched from two threads at once with
  its workqueue layer), so no faster: it checks the plumbing without new processes.
- ``tcp://HOST:PORT`` (or ``tls://``): a running ``dask scheduler`` and its ``dask worker``
  processes (each with the same robofish installed).

Why the results are the same whichever way (bit for bit on one machine): every fish of a
batch is integrated alone (its own state and targets; the batch loop only hands out fish),
and every task runs the same compiled loop the whole batch would have run in the serial
path (:data:`dynamics_numba.KERNELS`), as loaded from numba's on-disk cache in every
process (code just compiled differs from the cached code in the last digits; see
``dynamics_numba._loaded``). The joint targets are made once, here, and sent along; a
task's metrics are computed where it ran, by the same numpy code. On connecting, every
worker runs a short reference swim whose bits are compared with this process's
(:func:`fingerprint`): a worker on another CPU or another numba would differ, and the run
says so (``Runner.identical``) instead of pretending.
"""

import functools
import hashlib
import math
import os
import re
import sys
import threading
from dataclasses import dataclass, fields, is_dataclass

import numpy as np

from fish_dynamics_sim.errors import SchedulerError
from fish_dynamics_sim.model import build_model
from fish_dynamics_sim.simulator import SimulationError, Simulator, backend_name, run_chunked

#: The schedulers besides an address.
LOCAL = ('serial', 'processes', 'threads')
#: The address of a running scheduler: protocol://host:port.
_ADDRESS = re.compile(r'^(tcp|tls)://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$')
#: Seconds to wait for a scheduler to answer, and for a worker to join it.
CONNECT_TIMEOUT_S = 10.0
#: Tasks per worker a batch is cut into (more: finer progress and balance, more overhead).
TASKS_PER_WORKER = 2


def parse_scheduler(scheduler=None, workers=None):
    """Check ``--scheduler`` and ``--workers`` before any work; return (scheduler, workers).

    ``--workers N`` alone means a local cluster of N processes."""
    if workers is not None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise SchedulerError(f'--workers must be a whole number >= 1, received {workers!r}')
    if scheduler is None:
        scheduler = 'processes' if workers is not None else 'serial'
    text = str(scheduler).strip()
    if text in LOCAL:
        if text == 'serial' and workers not in (None, 1):
            raise SchedulerError(
                f'--workers {workers} needs --scheduler processes or threads '
                '(serial runs in this process)'
            )
        return text, workers
    if '://' not in text:
        raise SchedulerError(
            f'--scheduler {text!r}: choose serial, processes, threads or the '
            'address of a Dask scheduler, tcp://HOST:PORT'
        )
    m = _ADDRESS.match(text)
    if not m:
        raise SchedulerError(
            f'--scheduler {text!r}: an address is tcp://HOST:PORT (or '
            'tls://), e.g. tcp://10.0.0.5:8786, as `dask scheduler` prints it'
        )
    port = int(m.group(3))
    if not 1 <= port <= 65535:
        raise SchedulerError(f'--scheduler {text!r}: port {port} is outside 1..65535')
    if workers is not None:
        raise SchedulerError(
            f'--workers {workers} makes a local cluster; with --scheduler '
            f'{text} the workers are those started with `dask worker {text}`'
        )
    return text, None


def _dask():
    try:
        import distributed
    except ImportError:
        raise SchedulerError(
            'the Dask schedulers need dask.distributed, which is not installed: '
            "pip install 'dask[distributed]' (or robofish[dask]), or run with --scheduler "
            'serial'
        ) from None
    return distributed


class Runner:
    """Runs the tasks of a batch on the chosen scheduler (a context manager: a local cluster
    it started is stopped at the end).

    Args:
        scheduler: as :func:`parse_scheduler` takes it.
        workers: as :func:`parse_scheduler` takes it.
        log: callable(str) for a line of news (connection, a fingerprint that differs).
    """

    def __init__(self, scheduler='serial', workers=None, log=None):
        self.scheduler, self.workers = parse_scheduler(scheduler, workers)
        self.log = log or (lambda text: print(text, file=sys.stderr, flush=True))
        self.client = self.cluster = None
        self.identical = True
        self.n_workers = 1
        self.numba_threads = None
        if self.scheduler != 'serial':
            self._connect()

    @property
    def serial(self):
        return self.client is None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None

    def _connect(self):
        distributed = _dask()
        cores = os.cpu_count() or 1
        try:
            if self.scheduler == 'processes':
                n = self.workers or cores
                # each worker's numba gets its share of the cores (no oversubscription)
                self.numba_threads = max(1, cores // n)
                self.cluster = distributed.LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=':0',
                    silence_logs=40,
                )
            elif self.scheduler == 'threads':
                n = self.workers or cores
                self.cluster = distributed.LocalCluster(
                    n_workers=1,
                    threads_per_worker=n,
                    processes=False,
                    dashboard_address=':0',
                    silence_logs=40,
                )
            if self.cluster is not None:
                self.client = distributed.Client(self.cluster, timeout=CONNECT_TIMEOUT_S)
            else:
                self.client = distributed.Client(self.scheduler, timeout=CONNECT_TIMEOUT_S)
        except RuntimeError as exc:  # a local cluster that could not start
            self.close()
            raise SchedulerError(
                f'could not start a local Dask cluster ({self.scheduler}, '
                f'{self.workers or cores} workers): {exc}. A script that makes one needs '
                "the `if __name__ == '__main__':` guard (its workers re-import it)"
            ) from None
        except (OSError, TimeoutError) as exc:
            self.close()
            raise SchedulerError(
                f'cannot reach the Dask scheduler at {self.scheduler}: {exc}. Start one '
                f'(`dask scheduler`, then `dask worker {self.scheduler}` on each machine), '
                'or use --workers N for a local cluster'
            ) from None
        try:
            self.client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError):
            self.close()
            raise SchedulerError(
                f'the Dask scheduler at {self.scheduler} has no workers after '
                f'{CONNECT_TIMEOUT_S:g} s: start some with `dask worker {self.scheduler}`'
            ) from None
        self.n_workers = sum(
            w['nthreads'] for w in self.client.scheduler_info()['workers'].values()
        )
        self._check_fingerprints()

    def _check_fingerprints(self):
        mine = fingerprint()
        theirs = self.client.run(fingerprint, self.numba_threads)
        odd = sorted(w for w, f in theirs.items() if f != mine)
        self.identical = not odd
        if odd:
            self.log(
                f'fish: the Dask worker(s) {", ".join(odd)} integrate a reference swim '
                'differently from this process (another CPU, numba or numpy?): results '
                'may differ from the serial run in the last digits'
            )

    def split(self, n_fish):
        """Consecutive (start, stop) slices of a batch of ``n_fish``: one for serial, else
        about TASKS_PER_WORKER per worker."""
        parts = 1 if self.serial else min(n_fish, TASKS_PER_WORKER * self.n_workers)
        edges = np.linspace(0, n_fish, parts + 1).round().astype(int)
        return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]

    def share(self, value):
        """``value`` sent once to every worker (a future to pass to :meth:`map`), or itself
        in serial."""
        return value if self.serial else self.client.scatter(value, broadcast=True)

    def map(self, function, jobs, progress=None):
        """[function(job) for job in jobs], in order; ``progress(done, total)`` after each
        task ends (serial: none, the task reports its own)."""
        if self.serial:
            return [function(job) for job in jobs]
        distributed = _dask()
        if self.scheduler == 'threads':
            # one process: numba's workqueue threading layer aborts on parallel loops
            # launched from two threads at once
            function = functools.partial(_one_at_a_time, function)
        # Dask sends a future's value in place of the future (a shared table) only when
        # it sits in a dict, list or tuple: a job goes as the dict of its fields
        futures = self.client.map(
            functools.partial(_unpacked, function), [_packed(job) for job in jobs], pure=False
        )
        where = {f.key: i for i, f in enumerate(futures)}
        out = [None] * len(futures)
        try:
            for done, future in enumerate(distributed.as_completed(futures), 1):
                out[where[future.key]] = future.result()
                if progress:
                    progress(done, len(futures))
        except distributed.KilledWorker as exc:
            raise SchedulerError(
                f'a Dask worker died running a batch of fish ({exc}); Dask retried it on '
                'others and gave up: check the workers (memory, killed processes), then '
                'run again'
            ) from None
        except (OSError, distributed.client.FutureCancelledError) as exc:
            raise SchedulerError(
                f'lost the Dask scheduler at {self.scheduler} ({type(exc).__name__}: {exc}): '
                'check it is still running, then run again'
            ) from None
        except BaseException:
            self.client.cancel(futures)
            raise
        return out


# --- what a task runs --------------------------------------------------------------------


@dataclass(kw_only=True)
class BatchJob:
    """One task of a batch: its fish, their targets, how to run them and what to bring back.

    Attributes:
        models: the FishModel of each fish of the task.
        poses: the initial (x, y, yaw) of every fish, or one for all (as Simulator takes).
        times: (T,) the joint targets' times, s.
        tables: the joint-target tables (or a future of them, :meth:`Runner.share`).
        table_index: which table each fish follows.
        duration: simulated time, s.
        dt: integration step, s.
        backend: ``'auto'``, ``'numba'`` or ``'numpy'``.
        kernel: the numba loop of the whole batch (:func:`kernel_of`), so a task runs the
            loop the serial run would.
        record_dt: the trajectory's sample interval, s.
        reduce: callable(traj, *reduce_args), run where the task ran; its value is the
            task's.
        reduce_args: the rest of ``reduce``'s arguments.
        chunk_s: None: one run; else :func:`~fish_dynamics_sim.simulator.run_chunked`'s
            chunks, s.
        raise_on_error: a fish that goes non-finite raises (else it is marked failed).
        catch_simulation_error: a batch the simulator refuses gives a
            :class:`SimulationFailed` instead of raising.
        progress: a progress bar of the chunks (serial only), or None.
        numba_threads: numba's threads in the task (None: numba's default).
    """

    models: list
    poses: object
    times: object
    tables: object
    table_index: object
    duration: float
    dt: float
    backend: str
    kernel: str | None
    record_dt: float
    reduce: object
    reduce_args: tuple = ()
    chunk_s: float | None = None
    raise_on_error: bool = True
    catch_simulation_error: bool = False
    progress: object = None
    numba_threads: int | None = None


def simulate(job):
    """One task: the fish of a :class:`BatchJob` simulated as the serial batch would (same
    kernel, same chunks), then ``job.reduce(traj, *job.reduce_args)`` where the task ran."""
    _set_numba_threads(job.numba_threads)
    try:
        sim = Simulator(
            job.models, dt=job.dt, backend=job.backend, poses=job.poses, kernel=job.kernel
        )
        traj = run_chunked(  # chunk_s None: in one run
            sim,
            job.times,
            job.tables,
            job.duration,
            job.record_dt,
            job.progress,
            chunk_s=job.chunk_s,
            table_index=job.table_index,
            raise_on_error=job.raise_on_error,
        )
    except SimulationError as exc:
        if job.catch_simulation_error:
            return SimulationFailed(str(exc))
        raise
    return job.reduce(traj, *job.reduce_args)


def _packed(job):
    """(type, {field: value}) of a dataclass job (shallow), else (None, job)."""
    if is_dataclass(job):
        return type(job), {f.name: getattr(job, f.name) for f in fields(job)}
    return None, job


def _unpacked(function, packed):
    cls, job = packed
    return function(job if cls is None else cls(**job))


_KERNEL_LOCK = threading.Lock()


def _one_at_a_time(function, job):
    with _KERNEL_LOCK:
        return function(job)


class SimulationFailed:
    """A task whose batch the simulator refused (what the serial run would have raised)."""

    def __init__(self, message):
        self.message = message


def kernel_of(n_fish):
    """The numba loop the serial path runs for a batch of ``n_fish`` (Simulator's
    default: parallel for several)."""
    return 'parallel' if n_fish > 1 else 'serial'


def _set_numba_threads(n):
    if n is None:
        return
    try:
        import numba
    except ImportError:
        return
    numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))


def fingerprint(numba_threads=None):
    """A hash of the bits of a short reference swim (two fish on the parallel loop, the one a
    batch of several runs; walls and a servo limit on): equal in two processes when they
    integrate alike. (Loading a kernel from the cache takes seconds, so the serial loop, for
    batches of one, is loaded only where one is run.)"""
    _set_numba_threads(numba_threads)
    models = [build_model({'C_D': c, 'servo_max_speed_rad_s': 8.0}) for c in (0.3, 0.6)]
    times = np.linspace(0.0, 0.3, 31)
    table = 0.4 * np.sin(2 * math.pi * 1.5 * times)[:, None] * np.linspace(0.3, 1.0, 5)
    traj = Simulator(models, kernel=kernel_of(2) if backend_name('auto') == 'numba' else None).run(
        times, table, 0.25, record_dt=0.05
    )
    digest = hashlib.sha1(np.ascontiguousarray(traj.y).tobytes())
    return f'{backend_name("auto")}:{digest.hexdigest()[:16]}'
