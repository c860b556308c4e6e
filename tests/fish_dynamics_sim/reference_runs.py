"""Stored trajectories of the simulator before the servo model, to hold it bit for bit.

`python tests/fish_dynamics_sim/reference_runs.py --write` runs :func:`runs` on both backends
and stores the records in ``data/reference_runs.npz`` with the machine and library versions
they were made with. It was run on the commit before the servo model was added (main at
c84bcca); run it again only for a change that is meant to alter the dynamics, and say so
in its commit. test_servos.py runs the same runs with the servo model off and compares.

numba's kernels give results that differ in the last bits (about 1e-13 here) between a
process that compiled them and one that loaded them from numba's cache (the same source,
both deterministic), so the numba records are kept twice, ``numba-fresh`` and
``numba-cached``: run ``--write`` once after deleting ``src/fish_dynamics_sim/__pycache__``
and once more (each run adds the variant it made to the file).
"""

import platform
import sys
from pathlib import Path

import numpy as np

from fish_dynamics_sim import dynamics_numba
from fish_dynamics_sim.model import FishModel
from fish_dynamics_sim.simulator import Simulator
from fish_dynamics_sim.targets import gait_targets
from fish_msgs_py.gait import PRESETS

PATH = Path(__file__).resolve().parent / 'data' / 'reference_runs.npz'
DURATION_S = 1.5
RECORD_DT_S = 0.05
#: Gaits run from the tank's centre (no wall within reach) ...
GAITS = ('cruising_straight', 'cruising_turn', 'c_turn', 's_turn', 'small_radius_turn')
#: ... and one cruising into the wall x = L from 2 cm (a contact on the walls' code path).
NEAR_WALL_POSE = (3.0 - 0.02 - 0.0575 - 0.04, 1.0, 0.0)


def fingerprint():
    """What a bitwise comparison depends on besides the code."""
    cpu = ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    numba = getattr(dynamics_numba.numba, '__version__', 'none')
    return f'{platform.machine()} {cpu} numpy {np.__version__} numba {numba}'


def runs(backend, models=None, names=None):
    """{name: (y, u)} of the reference runs on ``backend`` (``names``: a subset, default
    all); ``models`` (default: the default FishModel) maps a run's name to the model to use,
    for the servo variants."""
    models = models or {}
    names = names or (*GAITS, 'wall', 'batch')
    out = {}
    for name in (g for g in GAITS if g in names):
        model = models.get(name, FishModel())
        times, table = gait_targets(PRESETS[name], DURATION_S + 0.5)
        traj = Simulator(model, backend=backend).run(
            times, table, DURATION_S, record_dt=RECORD_DT_S
        )
        out[name] = (traj.y, traj.u)
    times, table = gait_targets(PRESETS['cruising_straight'], DURATION_S + 0.5)
    if 'wall' in names:
        sim = Simulator(models.get('wall', FishModel()), backend=backend, poses=NEAR_WALL_POSE)
        traj = sim.run(times, table, DURATION_S, record_dt=RECORD_DT_S)
        assert traj.wall_contacts[0] >= 1
        out['wall'] = (traj.y, traj.u)
    if 'batch' in names:  # two different fish on two gaits (numba: the parallel kernel)
        batch = models.get('batch', [FishModel(), FishModel().with_changes(K_p=50.0)])
        tables = np.stack(
            [gait_targets(PRESETS[g], DURATION_S + 0.5)[1] for g in ('c_turn', 's_turn')]
        )
        traj = Simulator(batch, backend=backend).run(
            times, tables, DURATION_S, record_dt=RECORD_DT_S
        )
        out['batch'] = (traj.y, traj.u)
    return out


def backends():
    return ['numpy'] + (['numba'] if dynamics_numba.AVAILABLE else [])


def numba_variant():
    """'numba-cached' when this process loaded the batch kernels from numba's cache,
    'numba-fresh' when it compiled them (call after a run)."""
    stats = [
        k.stats
        for k in (dynamics_numba._integrate_batch_serial, dynamics_numba._integrate_batch_parallel)
    ]
    if any(sum(s.cache_misses.values()) for s in stats):
        return 'numba-fresh'
    return 'numba-cached'


def write():
    arrays = dict(np.load(PATH)) if PATH.exists() else {}
    if arrays and str(arrays['fingerprint']) != fingerprint():
        arrays = {}
    arrays['fingerprint'] = np.array(fingerprint())
    for backend in backends():
        records = runs(backend)
        label = numba_variant() if backend == 'numba' else backend
        for name, (y, u) in records.items():
            arrays[f'{label}/{name}/y'] = y
            arrays[f'{label}/{name}/u'] = u
        print(f'{label}: {len(records)} runs')
    PATH.parent.mkdir(exist_ok=True)
    np.savez_compressed(PATH, **arrays)
    print(f'wrote {PATH} ({len(arrays) - 1} arrays) on {fingerprint()}')


if __name__ == '__main__':
    if sys.argv[1:] != ['--write']:
        sys.exit(__doc__)
    write()
