"""``LearnConfig``: strict, finite and bounded values, and a config hash that did not change for valid configs."""

import hashlib
import json
import math

import numpy as np
import pytest
from pydantic import ValidationError

from view_core.config import LATER_FIELDS, MAX_BUDGET, MAX_NOISE_STD_M, LearnConfig

#: digests computed with the lax LearnConfig this strict one replaced: the hash keys stored results
PINNED = {
    "default-pick": ({"task": "pick"}, "edb2e675856cae38"),
    "default-push": ({"task": "push"}, "3b019ff07296c043"),
    "default-move": ({"task": "move"}, "088863c214f2f242"),
    "ints-for-floats": (
        {"task": "pick", "noise_std_m": 0, "object_noise_std_m": 0, "budget": 30},
        "dfaaf231c6c28b8e",
    ),
    "residual": (
        {
            "task": "move",
            "residual": "mlp",
            "residual_path": "/x/y.model",
            "explorer_params": {"n_regions": 5},
        },
        "55946a31e0f908c9",
    ),
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_the_digest_of_valid_configs_is_unchanged(name):
    fields, digest = PINNED[name]
    config = LearnConfig(**fields)
    assert config.digest() == digest
    # the documented scheme, recomputed: sha256 of the sorted JSON dump without the later fields at their
    # defaults, 16 hex digits
    blob = json.dumps(config.model_dump(mode="json", exclude=set(LATER_FIELDS)), sort_keys=True).encode()
    assert hashlib.sha256(blob).hexdigest()[:16] == digest


@pytest.mark.parametrize(
    "later", [{"prior": "video"}, {"clutter": 3}, {"observer": "camera"}, {"extraction_params": {"still_px": 1.0}}]
)
def test_a_later_field_off_its_default_is_part_of_the_digest(later):
    base = LearnConfig(task="pick")
    changed = LearnConfig(task="pick", **later)
    assert changed.digest() != base.digest()
    data = changed.model_dump(mode="json")
    for key in LATER_FIELDS:
        if key not in later:
            del data[key]
    assert hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16] == changed.digest()


def test_ints_for_float_fields_and_numpy_scalars_give_the_same_config():
    plain = LearnConfig(task="pick", noise_std_m=0.0, budget=30)
    assert LearnConfig(task="pick", noise_std_m=0, budget=30) == plain
    assert LearnConfig(task="pick", noise_std_m=np.float64(0.0), budget=np.int64(30)) == plain
    assert isinstance(LearnConfig(task="pick", budget=np.int64(30)).budget, int)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("noise_std_m", True),  # a bool is not a number
        ("noise_std_m", "0.1"),
        ("noise_std_m", math.inf),
        ("noise_std_m", math.nan),
        ("noise_std_m", -0.1),
        ("noise_std_m", MAX_NOISE_STD_M * 2),
        ("object_noise_std_m", math.inf),
        ("object_noise_std_m", np.float64("nan")),
        ("budget", "5"),  # a string is not an int
        ("budget", 5.0),
        ("budget", 1e9),
        ("budget", True),
        ("budget", np.bool_(True)),
        ("budget", 0),
        ("budget", MAX_BUDGET + 1),
        ("task", "pik"),
        ("robot", ""),
        ("robot", 3),
        ("explorer", None),
        ("explorer_params", [("n_regions", 5)]),
        ("residual", ""),
        ("residual_path", 7),
        ("reward_unit", "cm"),
        ("noise_model", True),
    ],
)
def test_wrong_type_sign_size_or_finiteness_is_refused(field, value):
    with pytest.raises(ValidationError) as info:
        LearnConfig(**{"task": "pick", field: value})
    assert info.value.errors()[0]["loc"][0] == field


def test_model_validate_of_a_stored_config_still_works():
    config = LearnConfig(task="push", noise_std_m=0.05, explorer_params={"sampler": "uniform"})
    stored = json.loads(json.dumps(config.model_dump(mode="json")))
    assert LearnConfig.model_validate(stored) == config
