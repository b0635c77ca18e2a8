"""Exploration: how VIEW corrects a prior's waypoints from rollouts (paper section 4.3, Algorithms 3 and 4).

Optimizers (``viewil.optimizers``): ``BayesianOptimizer`` (``bo``, GP-BO via bayesian-optimization) and
``RandomSearch`` (``random``). Samplers (``viewil.samplers``) over the grasp box's CVT centroids: ``ViewSampler``
(``view``, eq. 3) and ``UniformSampler`` (``uniform``, the CMA-ME-style baseline). Explorers (``viewil.explorers``):
``ViewExplorer`` (``view``: CVT quality-diversity grasp search, then one optimizer per task waypoint),
``SplitBOExplorer`` (``ours-bo``: the same split with one optimizer for the grasp), ``PriorReplay`` (``prior``) and
``UnifiedBO`` (``unified-bo``: one optimizer over all waypoints). Explorers create optimizers and samplers by name
through the registry, so a third-party plugin can be configured in.

Building blocks: ``grasp_box``, ``local_box``, ``cvt_centroids``, ``view_scores``, ``explore_probability``,
``exploit_weights``, ``CVTGraspSearch``, ``BoxGraspSearch``, ``TaskSearch``.
"""

from viewil_explore.baselines import PriorReplay, UnifiedBO
from viewil_explore.grasp import BoxGraspSearch, CVTGraspSearch, exploit_weights, explore_probability
from viewil_explore.optimizers import BayesianOptimizer, RandomSearch
from viewil_explore.regions import cvt_centroids, grasp_box, local_box
from viewil_explore.samplers import UniformSampler, ViewSampler, view_scores
from viewil_explore.split import SplitExplorer
from viewil_explore.task import TaskSearch
from viewil_explore.view import SplitBOExplorer, ViewExplorer

__all__ = [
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
    "ViewSampler",
    "cvt_centroids",
    "exploit_weights",
    "explore_probability",
    "grasp_box",
    "local_box",
    "view_scores",
]
