"""Trajectory compressors: which samples of a dense demonstration become waypoints.

- ``SquishE`` (entry point ``squishe``): SQUISH-E with the synchronized Euclidean distance, keeping grasp and
  release frames; ``squish_e`` is the same algorithm on plain arrays.
- ``UniformRate`` (entry point ``uniform``): fixed-rate down-sampling, the compression ablation's baseline;
  ``uniform_rate`` on plain arrays.
- ``sed`` / ``polyline_sed``: the error measure both are judged by.

Why each default is what it is: the ``squishe.*``, ``uniform.*`` and ``sed.*`` entries of docs/decisions.md.
"""

from viewil_compress.sed import polyline_sed, sed
from viewil_compress.squishe import SquishE, SquishEParams, contact_change_indices, squish_e
from viewil_compress.uniform import UniformRate, UniformRateParams, uniform_rate

__all__ = [
    "SquishE",
    "SquishEParams",
    "UniformRate",
    "UniformRateParams",
    "contact_change_indices",
    "polyline_sed",
    "sed",
    "squish_e",
    "uniform_rate",
]
