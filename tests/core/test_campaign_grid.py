import collections
import hashlib
import itertools
import tracemalloc

import numpy as np
import pytest

from view_core.campaign import cells, count_trials, expand, expand_training, parse_spec, trial_seed
from view_core.campaign.grid import cell_at, iter_cells, iter_training, iter_trials
from view_core.errors import ConfigError

SPEC = """
[campaign]
name = "g"
seed = 7
trials = 3
{seed_by}

[base]
noise_model = "gaussian"

[axes]
{axes}

[variants.view]
explorer = "view"

[variants.uniform]
explorer = "view"
explorer_params = {{ sampler = "uniform" }}

[residual]
train_variant = "view"
train_trials = 5

[variants.view-residual]
use_residual = true
"""
AXES = 'task = ["pick", "push", "move"]\nnoise_std_m = [0.05, 0.15]'
AXES_REORDERED = 'noise_std_m = [0.05, 0.15]\ntask = ["pick", "push", "move"]'


def spec(axes=AXES, seed_by=""):
    return parse_spec(SPEC.format(axes=axes, seed_by=seed_by))


def test_trial_seed_is_a_stable_function_of_campaign_seed_and_key():
    # the scheme is part of the results' meaning: pin it (SeedSequence(7, spawn_key=sha256 words), 31 bits)
    assert trial_seed(7, "main|task=pick|0") == trial_seed(7, "main|task=pick|0")
    assert trial_seed(7, "main|task=pick|0") != trial_seed(8, "main|task=pick|0")
    assert trial_seed(7, "main|task=pick|0") != trial_seed(7, "main|task=pick|1")
    assert 0 <= trial_seed(7, "x") < 2**31
    # the documented scheme, recomputed independently, and a pinned value to catch accidental changes
    words = np.frombuffer(hashlib.sha256(b"main|-|0").digest()[:16], dtype="<u4")
    expected = int(np.random.SeedSequence(0, spawn_key=tuple(int(w) for w in words)).generate_state(1)[0]) & 0x7FFFFFFF
    assert trial_seed(0, "main|-|0") == expected == 1194176745


def test_expansion_is_deterministic_and_complete():
    s = spec()
    a, b = expand(s, residual_path="/r.model"), expand(s, residual_path="/r.model")
    assert [(t.key, t.seed, t.config) for t in a] == [(t.key, t.seed, t.config) for t in b]
    assert len(a) == count_trials(s)["main"] == 3 * 6 * 3
    assert len({t.key for t in a}) == len(a)
    assert a[0].key == "main/view/noise_std_m=0.05,task=pick/0000"


def test_index_major_order_fills_every_cell_first():
    trials = expand(spec(), residual_path="/r.model")
    first = trials[: 6 * 3]
    assert {t.index for t in first} == {0}
    assert len({(t.variant, t.cell) for t in first}) == 18


def test_every_variant_of_a_trial_shares_its_seed():
    by_slot = {}
    for t in expand(spec(), residual_path="/r.model"):
        by_slot.setdefault((t.cell, t.index), set()).add(t.seed)
    assert all(len(seeds) == 1 for seeds in by_slot.values())
    assert len({next(iter(s)) for s in by_slot.values()}) == len(by_slot)  # distinct across cells and indices


def test_seed_by_shares_seeds_across_the_other_axes():
    trials = expand(spec(seed_by='seed_by = ["task"]'), residual_path="/r.model")
    seeds = {}
    for t in trials:
        seeds.setdefault((t.cell_dict["task"], t.index), set()).add(t.seed)
    assert all(len(v) == 1 for v in seeds.values())  # both noise levels share the seed
    assert len({next(iter(v)) for v in seeds.values()}) == len(seeds)


def test_axis_order_in_the_file_changes_neither_keys_nor_seeds():
    a = {t.key: t.seed for t in expand(spec(AXES), residual_path="/r")}
    b = {t.key: t.seed for t in expand(spec(AXES_REORDERED), residual_path="/r")}
    assert a == b


def test_more_trials_keep_the_first_trials_identical():
    s = spec()
    small = {t.key: (t.seed, t.config) for t in expand(s.with_trials(2), residual_path="/r")}
    big = {t.key: (t.seed, t.config) for t in expand(s.with_trials(4), residual_path="/r")}
    assert set(small) < set(big)
    assert all(big[k] == v for k, v in small.items())


def test_variant_overrides_reach_the_config():
    trials = expand(spec(), residual_path="/runs/g/residual/mlp.model")
    uniform = next(t for t in trials if t.variant == "uniform")
    assert uniform.config.explorer_params == {"sampler": "uniform"}
    with_res = next(t for t in trials if t.variant == "view-residual")
    assert with_res.config.residual == "mlp" and with_res.config.residual_path == "/runs/g/residual/mlp.model"
    plain = next(t for t in trials if t.variant == "view")
    assert plain.config.residual is None
    assert plain.config.digest() != with_res.config.digest()


def test_params_tables_merge_one_level_deep():
    s = parse_spec(
        """
[campaign]
name = "m"
[base]
task = "pick"
explorer_params = { n_regions = 50, sampler = "view" }
[variants.a]
explorer_params = { sampler = "uniform" }
"""
    )
    (t,) = expand(s.with_trials(1))
    assert t.config.explorer_params == {"n_regions": 50, "sampler": "uniform"}


def test_residual_variants_need_the_trained_model():
    with pytest.raises(ConfigError, match="run the training stage first"):
        expand(spec())


def test_training_stage_cycles_over_cells_with_its_own_seeds():
    s = spec()
    train = expand_training(s)
    assert len(train) == count_trials(s)["train"] == 5
    assert all(t.stage == "train" and t.variant == "view" for t in train)
    assert [t.cell_dict["task"] for t in train] == ["pick", "pick", "push", "push", "move"]
    main_seeds = {t.seed for t in expand(s, residual_path="/r")}
    assert not main_seeds & {t.seed for t in train}


# counting and streaming -----------------------------------------------------------------------------------------------
def test_iterators_give_exactly_what_expand_gives_in_the_same_order():
    s = spec()
    assert [(t.key, t.seed, t.config) for t in iter_trials(s, residual_path="/r")] == [
        (t.key, t.seed, t.config) for t in expand(s, residual_path="/r")
    ]
    assert list(iter_training(s)) == expand_training(s)
    assert list(iter_cells(s)) == cells(s)
    assert [cell_at(s, i) for i in range(s.n_cells())] == cells(s)
    with pytest.raises(IndexError):
        cell_at(s, s.n_cells())


def test_a_pinned_expansion_is_unchanged():
    # keys, seeds and config digests of the whole expansion, computed before the grid streamed
    h = hashlib.sha256()
    s = spec(seed_by='seed_by = ["task"]')
    for t in expand_training(s) + expand(s, residual_path="/r.model"):
        h.update(f"{t.key}|{t.seed}|{t.config.digest()}\n".encode())
    assert h.hexdigest()[:16] == "aa333de24eb802f4"  # LearnConfig.explorer default "viewil" since 2026-12-18


def _huge(trials: int, values: int, limit: int | None = None):
    """A spec of ``trials`` per cell over two axes of ``values`` values each, built in code past parse_spec."""
    s = parse_spec(
        f'[campaign]\nname = "h"\ntrials = 1\n[base]\ntask = "pick"\n[axes]\n'
        f"noise_std_m = [{', '.join(str(i / values) for i in range(values))}]\n"
        f"object_noise_std_m = [{', '.join(str(i / values) for i in range(values))}]\n"
        + (f"[limits]\ntotal_trials = {limit}\n" if limit else "")
        + "[variants.v]\n"
    ).with_trials(1)
    return s.model_copy(update={"campaign": s.campaign.model_copy(update={"trials": trials})})


def test_a_huge_grid_is_counted_and_refused_without_building_it():
    s = _huge(10**9, 1000, limit=10**8)  # 10^15 trials
    tracemalloc.start()
    try:
        assert count_trials(s) == {"train": 0, "main": 10**15}
        for build in (expand, iter_trials, lambda x: list(itertools.islice(iter_trials(x), 1))):
            with pytest.raises(ConfigError, match=r"1,000,000,000,000,000 trials, over the limit of 100,000,000"):
                build(s)
        grown = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert grown < 2**20  # bytes: nothing proportional to the grid was allocated


def test_a_large_grid_streams_in_constant_memory():
    s = _huge(1, 1000, limit=10**8)  # a million trials, within a deliberately raised limit
    assert count_trials(s)["main"] == 10**6
    trials = iter_trials(s)
    assert [t.key for t in itertools.islice(trials, 2)] == [
        "main/v/noise_std_m=0.0,object_noise_std_m=0.0/0000",
        "main/v/noise_std_m=0.0,object_noise_std_m=0.001/0000",
    ]
    tracemalloc.start()
    try:
        last = collections.deque(itertools.islice(trials, 3000), maxlen=1).pop()  # one trial kept at a time
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert last.key == "main/v/noise_std_m=0.003,object_noise_std_m=0.001/0000"
    # a bounded config cache (~1 KB a config) and one trial at a time; a list of the grid would take ~2 GB
    assert peak < 8 * 2**20
