"""Residual learners: correct a new prior with the systematic error learned from solved tasks.

- ``MLPResidual`` (entry point ``mlp``): the paper's two-hidden-layer ReLU MLP mapping a prior waypoint (3,) to
  its correction eta (3,); ``fit(priors_m, solved_m)``, ``predict(waypoints_m)``, ``save(path)``,
  ``MLPResidual.load(path)``.
- ``NotFittedError``, ``ModelFileError`` (from ``view_core.errors``): what ``predict``/``save`` before training and
  ``load`` of a bad file raise.
"""

from view_core.errors import ModelFileError, NotFittedError
from viewil_residual.mlp import MLPParams, MLPResidual

__all__ = ["MLPParams", "MLPResidual", "ModelFileError", "NotFittedError"]
