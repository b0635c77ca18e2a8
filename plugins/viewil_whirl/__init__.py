"""The WHIRL baseline (Bahl et al., RSS 2022) as the VIEW paper re-implemented it.

Explorer (``viewil.explorers``): ``WhirlExplorer`` (``whirl``): a VAE policy over corrections to the prior's
waypoints, sampled in batches (mostly from the task VAE, sometimes from an exploration VAE fitted to the rollouts
that changed the scene most), ranked by VIEW's object reward and refitted on each batch's elites; no grasp/task
split. Building block: ``CorrectionVAE``, the four-layer MLP VAE with a Gaussian decoder both policies use.
Why each default is what it is: the ``whirl.*`` and ``vae.*`` entries of docs/decisions.md.
"""

from viewil_whirl.vae import CorrectionVAE
from viewil_whirl.whirl import WhirlExplorer

__all__ = ["CorrectionVAE", "WhirlExplorer"]
