import numpy as np
import pytest

from view_core.checks import check_bool, check_int, check_real, seed_sequence
from view_core.errors import ConfigError


def test_check_real_bounds_and_messages():
    assert check_real("X", "a", 2) == 2.0
    with pytest.raises(ConfigError, match=r"X\.a: expected a finite number > 0.0, got 0"):
        check_real("X", "a", 0, low=0.0, strict=True)
    with pytest.raises(ConfigError, match=r"X\.p: expected a finite number >= 0.0 and <= 1.0, got 1.5"):
        check_real("X", "p", 1.5, low=0.0, high=1.0)
    for bad in (float("nan"), float("inf"), True, "1"):
        with pytest.raises(ConfigError, match="X.a"):
            check_real("X", "a", bad)


def test_check_int_bounds_and_messages():
    assert check_int("X", "n", np.int64(3), low=1) == 3
    with pytest.raises(ConfigError, match=r"X\.n: expected an int in \[1, 4\], got 5"):
        check_int("X", "n", 5, low=1, high=4)
    for bad in (0, 2.0, True):
        with pytest.raises(ConfigError, match="X.n"):
            check_int("X", "n", bad, low=1)


def test_seed_sequence_copies_and_rejects():
    seq = np.random.SeedSequence(7)
    seq.spawn(2)
    copy = seed_sequence(seq)
    assert copy is not seq and copy.n_children_spawned == 2
    a = seed_sequence(copy).spawn(1)[0].generate_state(2)
    b = seed_sequence(seq).spawn(1)[0].generate_state(2)
    assert np.array_equal(a, b)
    assert seq.n_children_spawned == 2  # the caller's object is untouched
    assert np.array_equal(seed_sequence(5).generate_state(2), np.random.SeedSequence(5).generate_state(2))
    with pytest.raises(ConfigError, match=r"Whirl\.seed: expected a non-negative int"):
        seed_sequence(-1, owner="Whirl")


def test_check_bool_takes_bools_and_names_anything_else():
    assert check_bool("X", "flag", True) is True and check_bool("X", "flag", np.bool_(False)) is False
    for bad in ("false", 0, 1, None):
        with pytest.raises(ConfigError, match=r"X\.flag: expected true or false"):
            check_bool("X", "flag", bad)
