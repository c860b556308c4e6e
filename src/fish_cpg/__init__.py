"""The general kinematic model (CPG oscillator, body wave, Table I, chain fit) + the cpg node.

The core modules (:mod:`oscillator`, :mod:`body_wave`, :mod:`motions`, :mod:`chain`,
:mod:`generator`) never import rclpy; :mod:`fish_cpg.node` is the ROS wrapper.
"""

import importlib

#: The names this package offers -> the module of each, imported on first use (PEP 562): a
#: tool that needs only Table I (`fish gait`'s classify) does not import the generator with
#: numpy and numba.
_LAZY = {
    'GaitGenerator': 'fish_cpg.generator',
    'MOTIONS': 'fish_cpg.motions',
    'UNCLASSIFIED': 'fish_cpg.motions',
    'classify': 'fish_cpg.motions',
    'CpgState': 'fish_cpg.oscillator',
    'Oscillator': 'fish_cpg.oscillator',
}

__all__ = ['MOTIONS', 'UNCLASSIFIED', 'CpgState', 'GaitGenerator', 'Oscillator', 'classify']


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
