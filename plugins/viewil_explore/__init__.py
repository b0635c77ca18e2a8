"""Exploration: how VIEW corrects a prior's waypoints from rollouts (paper section 4.3, Algorithms 3 and 4).

Optimizers (``viewil.optimizers``): ``BayesianOptimizer`` (``bo``, GP-BO via bayesian-optimization) and
``RandomSearch`` (``random``). Samplers (``viewil.samplers``) over the grasp box's CVT centroids: ``ViewSampler``
(``view``, eq. 3) and ``UniformSampler`` (``uniform``, the CMA-ME-style baseline). Explorers (``viewil.explorers``):
``ViewExplorer`` (``view``: VIEW as published, CVT quality-diversity grasp search, then one optimizer per task
waypoint), ``ViewilExplorer`` (``viewil``: viewil's method, the same explorer with ``VIEWIL_DEPARTURES``),
``SplitBOExplorer`` (``ours-bo``: the same split with one optimizer for the grasp), ``PriorReplay`` (``prior``) and
``UnifiedBO`` (``unified-bo``: one optimizer over all waypoints). Explorers create optimizers and samplers by name
through the registry, so a third-party plugin can be configured in.

Explorer parameters are pydantic models in ``viewil_explore.params``: ``SplitParams`` (shared by ``view``,
``viewil`` and ``ours-bo``), ``ViewParams``, ``ViewilParams`` (``departed(ViewParams, VIEWIL_DEPARTURES)``),
``SplitBOParams`` and ``UnifiedBOParams``. Why each default is what it is: the
``split.*``, ``view.*``, ``ours-bo.*``, ``unified-bo.*``, ``grasp.*``, ``task.*``, ``sampler.*`` and ``bo.*``
entries of docs/decisions.md.

Building blocks: ``grasp_box``, ``local_box``, ``cvt_centroids``, ``view_scores``, ``explore_probability``,
``exploit_weights``; the grasp searches ``CVTGraspSearch`` and ``BoxGraspSearch`` and the task search ``TaskSearch``.
The optimizers, the explorers and these searches all speak ``ask()`` / ``tell()``, with the order rules of
``view_core.asktell`` (a second ``ask`` before its ``tell``, or a ``tell`` without an ``ask``, raises
``AskTellOrderError``).
"""

from viewil_explore.baselines import PriorReplay, UnifiedBO
from viewil_explore.grasp import BoxGraspSearch, CVTGraspSearch, GraspSearch, exploit_weights, explore_probability
from viewil_explore.optimizers import BayesianOptimizer, BOParams, RandomSearch
from viewil_explore.params import (
    VIEWIL_DEPARTURES,
    SplitBOParams,
    SplitParams,
    UnifiedBOParams,
    ViewilParams,
    ViewParams,
    departed,
)
from viewil_explore.regions import cvt_centroids, grasp_box, local_box
from viewil_explore.samplers import UniformSampler, ViewSampler, ViewSamplerParams, view_scores
from viewil_explore.split import SplitExplorer
from viewil_explore.task import TaskSearch
from viewil_explore.view import SplitBOExplorer, ViewExplorer, ViewilExplorer

__all__ = [
    "BOParams",
    "GraspSearch",
    "SplitBOParams",
    "SplitParams",
    "UnifiedBOParams",
    "ViewParams",
    "ViewilParams",
    "VIEWIL_DEPARTURES",
    "ViewSamplerParams",
    "BayesianOptimizer",
    "BoxGraspSearch",
    "CVTGraspSearch",
    "PriorReplay",
    "RandomSearch",
    "SplitBOExplorer",
    "SplitExplorer",
    "TaskSearch",
    "UniformSampler",
    "UnifiedBO",
    "ViewExplorer",
    "ViewilExplorer",
    "ViewSampler",
    "cvt_centroids",
    "departed",
    "exploit_weights",
    "explore_probability",
    "grasp_box",
    "local_box",
    "view_scores",
]
