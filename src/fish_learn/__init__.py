"""The learned pilot's training side: gymnasium environments (:mod:`fish_learn.envs`) and
``fish learn`` (:mod:`fish_learn.train`, stable-baselines3 on torch: the ``learn`` extra).

Importing the package registers FishGoto-v0, FishHeading-v0 and FishPath-v0 with gymnasium
(when gymnasium is installed); flying a trained policy needs neither (see
:mod:`fish_pilot.learned`).
"""

try:
    import gymnasium as _gym
except ImportError:  # the pilot flies policies without it
    _gym = None

if _gym is not None:
    for _id, _cls, _vector in (
        ('FishGoto-v0', 'FishGoto', 'goto_vector'),
        ('FishHeading-v0', 'FishHeading', 'heading_vector'),
        ('FishPath-v0', 'FishPath', 'path_vector'),
    ):
        if _id not in _gym.registry:
            _gym.register(
                id=_id,
                entry_point=f'fish_learn.envs:{_cls}',
                vector_entry_point=f'fish_learn.envs:{_vector}',
                kwargs={},
            )
