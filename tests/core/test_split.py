import numpy as np
import pytest

from view_core.errors import ShapeError
from view_core.model import ObjectTrack, Prior, Trajectory
from view_core.split import contact_intervals, split_prior


def prior(contact):
    n = len(contact)
    t = np.arange(n, dtype=float)
    pos = np.stack([t, t * 2, t * 3], axis=1)
    g = np.asarray(contact, dtype=float)
    hand = Trajectory(times_s=t, positions_m=pos, contact=contact, gripper=g)
    return Prior(hand=hand, obj=ObjectTrack(tag="cup", times_s=t, positions_m=pos + 1))


def test_contact_intervals():
    assert contact_intervals(np.array([0, 1, 1, 0, 1, 0, 1, 1], bool)) == [(1, 2), (4, 4), (6, 7)]
    assert contact_intervals(np.zeros(3, bool)) == []


def test_pick_splits_into_grasp_and_task():
    (sub,) = split_prior(prior([0, 1, 1]))
    assert sub.grasp_index == 1 and sub.offset == 0
    assert sub.grasp_rows.tolist() == [0, 1, 2]
    assert sub.task_rows.tolist() == [2]
    assert np.allclose(sub.object_grasp_m, [2, 3, 4])


def test_move_has_two_task_waypoints():
    (sub,) = split_prior(prior([0, 1, 1, 1]))
    assert sub.task_rows.tolist() == [2, 3]


def test_long_prior_becomes_subtasks():
    # cup: approach 0, grasp 1, carry 2 (released at 2); kettle: approach 3, grasp 4, pour 5, end 6
    subs = split_prior(prior([0, 1, 1, 0, 1, 1, 0]))
    assert len(subs) == 2
    a, b = subs
    assert a.offset == 0 and a.n_waypoints == 3 and a.grasp_index == 1
    assert b.offset == 2 and b.grasp_index == 2 and b.n_waypoints == 5
    # consecutive subtasks share the release waypoint: the second starts where the first ended
    assert np.allclose(a.prior.hand.positions_m[-1], b.prior.hand.positions_m[0])


def test_bad_priors_are_rejected_with_reason():
    with pytest.raises(ShapeError, match="no contact"):
        split_prior(prior([0, 0, 0]))
    with pytest.raises(ShapeError, match="no approach waypoint"):
        split_prior(prior([1, 1, 0]))
    with pytest.raises(ShapeError, match="no waypoint after its grasp"):
        split_prior(prior([0, 0, 1]))
