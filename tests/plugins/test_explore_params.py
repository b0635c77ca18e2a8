"""The explorers' defaults: ``view`` is VIEW as published, ``viewil`` is it with ``VIEWIL_DEPARTURES`` turned."""

import numpy as np
import pytest
from explore_fakes import FakeWorld
from pydantic import ValidationError
from viewil_explore.params import (
    VIEWIL_DEPARTURES,
    SplitBOParams,
    SplitParams,
    UnifiedBOParams,
    ViewilParams,
    ViewParams,
    departed,
)
from viewil_explore.view import ViewExplorer, ViewilExplorer

from view_core.errors import ConfigError
from view_core.model import Box
from view_core.registry import Registry

#: the paper's values (section 4.3, Algorithms 3-4), written out here on purpose: the test is that the code says so
PAPER = {
    "object_first": False,
    "replay_grasp": "prior",
    "probe_steps_m": (),
    "probe_side_steps_m": (),
    "correct_start": False,
    "direct_approach": False,
    "end_at_release": False,
    "local_objective": "reward",
    "task_objective": "reward",
    "regrasp_after": 0,
    "regrasp_on_tip_m": 0.0,
    "object_margin_m": 0.0,
    "variation_scale": "max",
    "alpha": 0.1,
}


def problem():
    cup = np.array([0.45, 0.05, 0.675])
    world = FakeWorld(task="move", cup_m=cup, goal_m=cup + [0.0, 0.2, 0.0])
    return world.problem(noise_m=0.1, object_noise_m=0.01, rng=np.random.default_rng(0))


def test_view_defaults_are_the_papers():
    assert {k: ViewParams.model_fields[k].default for k in PAPER} == PAPER
    assert ViewExplorer.Params is ViewParams
    reg = Registry()
    ex = reg.create("explorers", "view", problem(), registry=reg, seed=0)
    assert type(ex) is ViewExplorer and {k: getattr(ex.params, k) for k in PAPER} == PAPER
    # the other explorers that share the split or box B take the paper's values too
    split_fields = set(PAPER) & set(SplitParams.model_fields)
    assert {k: SplitBOParams.model_fields[k].default for k in split_fields} == {k: PAPER[k] for k in split_fields}
    assert UnifiedBOParams.model_fields["object_margin_m"].default == 0.0
    assert UnifiedBOParams.model_fields["objective"].default == "reward"


def test_viewil_defaults_are_views_with_the_departures_field_by_field():
    assert ViewilExplorer.Params is ViewilParams and issubclass(ViewilParams, ViewParams)
    assert set(ViewilParams.model_fields) == set(ViewParams.model_fields)
    assert set(VIEWIL_DEPARTURES) <= set(PAPER)  # every departure is from a value of the paper's listed above
    for name, info in ViewParams.model_fields.items():
        want = VIEWIL_DEPARTURES.get(name, info.default)
        assert ViewilParams.model_fields[name].default == want, name
    for name, value in VIEWIL_DEPARTURES.items():
        assert value != ViewParams.model_fields[name].default, name  # each entry really departs
    assert ViewilParams().model_dump() == ViewParams(**VIEWIL_DEPARTURES).model_dump()
    reg = Registry()
    ex = reg.create("explorers", "viewil", problem(), registry=reg, seed=0)
    assert type(ex) is ViewilExplorer and ex.params.model_dump() == ViewilParams().model_dump()


def test_probes_lie_either_side_of_the_object_probe_along_the_closing_axis_then_across_it():
    reg = Registry()
    small = {"probe_steps_m": (0.015, 0.03), "probe_side_steps_m": (0.025,), "replay_grasp": "prior"}
    il = reg.create("explorers", "viewil", problem(), registry=reg, seed=0, **small)
    first = il.first_probe
    # along y (closing) and across it (z x y = -x), in rings outward: ring 1 is the first steps, alone and together,
    # across-major; ring 2 adds the second closing step, with and without the side step
    want = [
        [0.0, 0.0, 0.0],
        [0.0, 0.015, 0.0], [0.0, -0.015, 0.0],
        [-0.025, 0.0, 0.0], [-0.025, 0.015, 0.0], [-0.025, -0.015, 0.0],
        [0.025, 0.0, 0.0], [0.025, 0.015, 0.0], [0.025, -0.015, 0.0],
        [0.0, 0.03, 0.0], [0.0, -0.03, 0.0],
        [-0.025, 0.03, 0.0], [-0.025, -0.03, 0.0],
        [0.025, 0.03, 0.0], [0.025, -0.03, 0.0],
    ]  # fmt: skip
    assert il.probes.shape == (15, 3) and np.array_equal(il.probes[0], first)
    assert np.allclose(il.probes - first, want)
    # viewil's own grid: 3 closing steps x 2 side steps = 35 points; rollout 1 grasped at the object probe
    # (replay_grasp = "object"), so the 34 around it follow, ring by ring
    ours = reg.create("explorers", "viewil", problem(), registry=reg, seed=0)
    d = ours.probes - first
    assert ours.probes.shape == (34, 3) and np.allclose(d[:, 2], 0.0)
    rings = np.maximum(np.round(np.abs(d[:, 0]) / 0.025), np.round(np.abs(d[:, 1]) / 0.015))
    assert np.all(np.diff(rings) >= 0) and rings.tolist().count(3) == 10  # +-4.5 cm with each of 5 side offsets
    tilted = reg.create(
        "explorers",
        "viewil",
        problem(),
        registry=reg,
        seed=0,
        probe_steps_m=(0.02,),
        probe_side_steps_m=(),
        probe_axis=(1.0, 1.0, 0.5),
    )
    along = np.array([1.0, 1.0, 0.5]) / 1.5
    assert np.allclose(tilted.probes - first, [0.02 * along, -0.02 * along])
    assert reg.create("explorers", "view", problem(), registry=reg, seed=0).probes.shape == (0, 3)
    assert reg.create("explorers", "viewil", problem(), registry=reg, seed=0, object_first=False).probes.shape == (0, 3)
    with pytest.raises(ValidationError, match=r"probe_steps_m: every step must be in \(0, 0.1\] m"):
        ViewilParams(probe_steps_m=(0.01, 0.0))
    with pytest.raises(ValidationError, match="probe_side_steps_m: every step must be in"):
        ViewilParams(probe_side_steps_m=(-0.01,))
    with pytest.raises(ValidationError, match="probe_steps_m: every step must be in"):
        ViewilParams(probe_steps_m=(1.5,))  # centimetres given as metres
    with pytest.raises(ValidationError, match="horizontal enough"):
        ViewilParams(probe_axis=(1e-300, 0.0, 1.0))
    with pytest.raises(ConfigError, match="probe_steps_m: unknown parameter"):  # ours-bo has no probes
        reg.create("explorers", "ours-bo", problem(), registry=reg, seed=0, object_first=True, probe_steps_m=(0.02,))


def test_probes_that_box_b_clips_onto_an_earlier_one_or_the_priors_grasp_are_left_out():
    reg = Registry()
    steps = {"probe_steps_m": (0.09, 0.1), "probe_side_steps_m": ()}
    ex = reg.create("explorers", "view", problem(), registry=reg, seed=0, object_first=True, **steps)
    first, box = ex.first_probe, ex.box
    assert box.upper[1] - first[1] < 0.09 and first[1] - box.lower[1] < 0.09  # both steps reach past B's y faces
    # so +9 and +10 cm clip onto the same face, as do -9 and -10 cm: three points, in their order
    assert np.allclose(ex.probes, [first, [first[0], box.upper[1], first[2]], [first[0], box.lower[1], first[2]]])
    prior_grasp = ex._prior[ex._g]
    on_prior = reg.create(
        "explorers", "view", problem(), registry=reg, seed=0, object_first=True, probe_steps_m=(0.02,)
    )
    on_prior.box = Box(lower=prior_grasp, upper=prior_grasp)  # B shrunk onto the prior's grasp point
    assert on_prior.probes.shape == (0, 3)  # every probe clips onto it, and rollout 1 tried it


def test_departed_keeps_each_fields_description_and_bounds():
    for name in VIEWIL_DEPARTURES:
        base, made = ViewParams.model_fields[name], ViewilParams.model_fields[name]
        assert made.description == base.description and made.description, name
        assert made.annotation == base.annotation and made.metadata == base.metadata, name
    with pytest.raises(ValidationError, match="alpha"):
        ViewilParams(alpha=-1)
    with pytest.raises(ValidationError, match="regrasp_after"):
        ViewilParams(regrasp_after=-1)
    with pytest.raises(ValidationError, match="variation_scale"):
        ViewilParams(variation_scale="pixels")
    with pytest.raises(ValidationError, match=r"n_samples \(10\) must be >= n_regions \(20\)"):
        ViewilParams(n_regions=20, n_samples=10)  # the base model's validators are kept too
    with pytest.raises(ConfigError, match=r"ViewilExplorer\.alpha: Input should be greater than or equal to 0"):
        ViewilExplorer(problem(), registry=Registry(), seed=0, alpha=-1)
    # the base model is left as it was
    assert ViewParams.model_fields["alpha"].default == PAPER["alpha"]


def test_departed_refuses_an_unknown_field():
    with pytest.raises(KeyError, match="departed: ViewParams has no field 'alhpa'"):
        departed(ViewParams, {"alhpa": 0.5}, "Typo")
    made = departed(SplitParams, {"freeze_m": 0.01}, "Tight")
    assert made.__name__ == "Tight" and made().freeze_m == 0.01 and made().delta_m == SplitParams().delta_m
    with pytest.raises(ValidationError, match="freeze_m"):
        made(freeze_m=0.0)  # gt=0 kept


def test_task_rows_get_a_bo_with_kappa_1_and_a_length_scale_floor_unless_told_otherwise():
    # where the paper is silent (docs/decisions.md#split.task_optimizer_params, #bo.length_scale_min)
    assert SplitParams().task_optimizer_settings() == {"kappa": 1.0, "length_scale_min": 0.1}
    assert ViewilParams().task_optimizer_settings() == ViewParams().task_optimizer_settings()
    assert SplitParams(task_optimizer_params={"kappa": 2.0}).task_optimizer_settings() == {"kappa": 2.0}
    assert SplitParams(task_optimizer="random").task_optimizer_settings() == {}
