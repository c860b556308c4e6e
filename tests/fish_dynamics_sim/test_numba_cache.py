"""Filling numba's cache: one compile per kernel however many processes ask at once."""

import os
import subprocess
import sys
import threading
import time

import pytest

from fish_dynamics_sim import dynamics_numba as D

if D.numba is None:
    pytest.skip('numba is not installed', allow_module_level=True)


class FakeChild:
    def __init__(self, log, kernel, seconds=0.3, filled=None):
        self.log, self.kernel, self.seconds = log, kernel, seconds
        self.filled = set() if filled is None else filled

    def wait(self):
        self.log.append(('start', self.kernel))
        time.sleep(self.seconds)  # a compile
        self.filled.add(self.kernel)  # the child wrote the cache before it ended
        self.log.append(('end', self.kernel))
        return 0


def test_processes_that_ask_together_compile_a_kernel_once(monkeypatch):
    log, filled = [], set()
    monkeypatch.setattr(D, '_compile_in_child', lambda k: FakeChild(log, k, filled=filled))

    def ask():
        D._fill_cache('serial', lambda: 'code' if 'serial' in filled else None)

    threads = [threading.Thread(target=ask) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    # the lock held the others until the first had compiled; then they found it cached
    assert log == [('start', 'serial'), ('end', 'serial')]


def test_a_kernel_already_cached_is_not_compiled(monkeypatch):
    monkeypatch.setattr(D, '_compile_in_child', lambda k: pytest.fail('compiled'))
    D._fill_cache('parallel', lambda: 'code')


def test_the_command_fills_the_cache_and_refuses_an_unknown_kernel():
    out = subprocess.run(
        [sys.executable, '-m', 'fish_dynamics_sim.dynamics_numba', 'serial'],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0 and 'numba kernels serial in the cache' in out.stdout
    out = subprocess.run(
        [sys.executable, '-m', 'fish_dynamics_sim.dynamics_numba', 'fast'],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2 and 'unknown kernel fast; the kernels are serial, parallel' in (
        out.stderr
    )


def test_an_empty_cache_reads_as_a_compile_to_come(tmp_path):
    # a fresh process with an empty NUMBA_CACHE_DIR: a first start (nothing is compiled here)
    code = (
        'from fish_dynamics_sim import dynamics_numba as D; '
        'from fish_dynamics_sim.simulator import Simulator; '
        "print(D.in_cache('serial'), D.in_cache('parallel'), Simulator().needs_compile(), "
        "Simulator(backend='numpy').needs_compile())"
    )
    out = subprocess.run(
        [sys.executable, '-c', code],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, 'NUMBA_CACHE_DIR': str(tmp_path)},
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ['False', 'False', 'True', 'False']


def test_a_kernel_warmed_up_reads_as_in_the_cache():
    from fish_dynamics_sim.simulator import Simulator

    sim = Simulator()
    sim.warm_up()  # loads the serial kernel from the cache, or compiles it into it first
    assert sim.kernel_to_run == 'serial'
    assert D.in_cache('serial') is True
    assert sim.needs_compile() is False


def test_a_warm_cache_is_loaded_without_a_child_process():
    # the kernels into the cache (loaded, or compiled into it), then a fresh process that
    # counts the compile children it starts: none, each kernel loaded from the cache
    warm = (
        'from fish_dynamics_sim.model import FishModel; '
        'from fish_dynamics_sim.simulator import Simulator; '
        'Simulator().warm_up(); Simulator([FishModel()] * 2).warm_up()'
    )
    out = subprocess.run([sys.executable, '-c', warm], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    counted = (
        'from fish_dynamics_sim import dynamics_numba as D; children = []; '
        'D._compile_in_child = lambda k: children.append(k) or D.subprocess.Popen('
        "['true']); " + warm + '; print(children, D.FROM_CACHE)'
    )
    out = subprocess.run(
        [sys.executable, '-c', counted], capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[] {'serial': True, 'parallel': True}"
