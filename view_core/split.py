"""Cut a compressed prior at its contact changes (paper section 4.3 and 4.5).

Each contact interval is one single-object subtask: it runs from where the previous subtask released its object
(or the start) to the last contact frame of its own interval; trailing waypoints after the last release join the
last subtask. Inside a subtask the first contact waypoint is omega_grasp: rows [0, g+1] are the grasp phase and
rows [g+1, end] the task phase.
"""

from __future__ import annotations

import numpy as np

from view_core.errors import ShapeError
from view_core.model import Prior, Subtask

__all__ = ["contact_intervals", "split_prior"]


def contact_intervals(contact: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) row of every run of True in ``contact``: (N,) bool."""
    c = np.asarray(contact, dtype=bool)
    edges = np.diff(np.concatenate([[False], c, [False]]).astype(np.int8))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return [(int(s), int(e)) for s, e in zip(starts, ends, strict=False)]


def split_prior(prior: Prior) -> list[Subtask]:
    """Split a compressed prior into subtasks, one per contact interval.

    Raises ShapeError when there is no contact at all, or a contact interval starts at the first waypoint or
    ends the prior with nothing after its grasp (there must be a waypoint to approach from and one to move to).
    """
    intervals = contact_intervals(prior.hand.contact)
    if not intervals:
        raise ShapeError("split_prior: the prior has no contact waypoint, so there is no grasp to learn")
    n = len(prior)
    subtasks: list[Subtask] = []
    begin = 0
    for k, (first, last) in enumerate(intervals):
        end = n - 1 if k == len(intervals) - 1 else last
        if first == begin:
            raise ShapeError(
                f"split_prior: contact interval {k} starts at waypoint {first}, leaving no approach waypoint before it"
            )
        if end <= first:
            raise ShapeError(
                f"split_prior: contact interval {k} (waypoints {first}-{last}) has no waypoint after its grasp; "
                "compress with the contact changes kept, or record past the grasp"
            )
        rows = np.arange(begin, end + 1)
        subtasks.append(Subtask(prior=prior.take(rows), grasp_index=first - begin, offset=begin))
        begin = end
    return subtasks
