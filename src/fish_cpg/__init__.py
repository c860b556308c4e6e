"""The general kinematic model (CPG oscillator, body wave, Table I, chain fit) + the cpg node.

The core modules (:mod:`oscillator`, :mod:`body_wave`, :mod:`motions`, :mod:`chain`,
:mod:`generator`) never import rclpy; :mod:`fish_cpg.node` is the ROS wrapper.
"""

from fish_cpg.generator import GaitGenerator
from fish_cpg.motions import MOTIONS, UNCLASSIFIED, classify
from fish_cpg.oscillator import CpgState, Oscillator

__all__ = ['MOTIONS', 'UNCLASSIFIED', 'CpgState', 'GaitGenerator', 'Oscillator', 'classify']
