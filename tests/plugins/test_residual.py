"""Tests of viewil_residual.MLPResidual: it learns a consistent distortion field, persists exactly, and is seeded."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from viewil_residual import MLPResidual, ModelFileError, NotFittedError

from view_core.errors import ConfigError, ShapeError
from view_core.interfaces import Residual
from view_core.registry import Registry

# the residual study's distortion: eta(x) = scale * tanh((x - centre) / length), per axis, over the reachable workspace
# (constants picked by random search so that distortions span 4.5-29 cm over the box below)
CENTRE_M = np.array([0.62, -0.51, 0.64])
LENGTH_M = np.array([0.44, 0.56, 0.21])
SCALE_M = np.array([0.18, 0.15, 0.24])
LOW_M = np.array([0.3, -0.35, 0.64])
HIGH_M = np.array([0.7, 0.35, 1.05])


def tanh_field(x: np.ndarray) -> np.ndarray:
    return SCALE_M * np.tanh((x - CENTRE_M) / LENGTH_M)


def pairs(rng: np.random.Generator, n: int, solve_noise_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(prior, solved) waypoints: the true waypoint is solved (up to the explorer's noise), the prior is distorted."""
    true = rng.uniform(LOW_M, HIGH_M, size=(n, 3))
    return true + tanh_field(true), true + rng.normal(0.0, solve_noise_m, size=(n, 3))


@pytest.fixture(scope="module")
def trained() -> tuple[MLPResidual, dict, np.random.Generator]:
    rng = np.random.default_rng(2024)
    priors, solved = pairs(rng, 50, solve_noise_m=0.005)
    model = MLPResidual(seed=0)
    stats = model.fit(priors, solved)
    return model, stats, rng


def test_field_matches_the_studys_distortions() -> None:
    # guards the test data itself: distortions of 4-30 cm over the workspace, as the paper's residual study states
    x = np.random.default_rng(1).uniform(LOW_M, HIGH_M, size=(10_000, 3))
    size = np.linalg.norm(tanh_field(x), axis=1)
    assert 0.04 < size.min() < 0.05 and 0.28 < size.max() < 0.30


def test_residual_halves_the_prior_error_on_held_out_waypoints(trained) -> None:
    # statistical check at fixed seeds (model seed 0, data seed 2024): on eight other pairs of seeds the remaining
    # error was 3.0-3.8% of the original (3.3% here), so the 50% threshold leaves a wide margin
    model, stats, rng = trained
    priors, truth = pairs(rng, 50)
    before = np.linalg.norm(truth - priors, axis=1).mean()
    after = np.linalg.norm(truth - (priors + model.predict(priors)), axis=1).mean()
    assert before > 0.05
    assert after <= 0.5 * before
    assert stats["epochs"] == 100 and stats["n_samples"] == 50
    assert stats["train_rmse_m"] < 0.5 * np.sqrt(np.mean(np.sum(tanh_field(priors) ** 2, axis=1)))


def test_save_load_gives_bit_identical_predictions(trained, tmp_path) -> None:
    model, _, _ = trained
    path = tmp_path / "residual.pt"
    model.save(path)
    loaded = MLPResidual.load(path)
    queries = np.random.default_rng(5).uniform(LOW_M, HIGH_M, size=(100, 3))
    np.testing.assert_array_equal(loaded.predict(queries), model.predict(queries))
    assert loaded.hyperparameters() == model.hyperparameters()


def test_the_saved_bytes_do_not_depend_on_the_file_name(trained, tmp_path) -> None:
    # a campaign names a model by its sha256 after saving it under a temporary name that holds its process id
    model, _, _ = trained
    a, b = tmp_path / ".fit-123.tmp", tmp_path / "other" / "residual.model"
    b.parent.mkdir()
    model.save(a)
    model.save(b)
    assert a.read_bytes() == b.read_bytes()
    np.testing.assert_array_equal(MLPResidual.load(b).predict(np.zeros((1, 3))), model.predict(np.zeros((1, 3))))


def test_same_seed_same_weights_and_other_seed_differs() -> None:
    priors, solved = pairs(np.random.default_rng(3), 20)

    def weights(seed: int) -> list[torch.Tensor]:
        model = MLPResidual(seed=seed, epochs=5)
        model.fit(priors, solved)
        assert model._net is not None
        return [p.detach().clone() for p in model._net.parameters()]

    first, second, other = weights(7), weights(7), weights(8)
    assert all(torch.equal(a, b) for a, b in zip(first, second, strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(first, other, strict=True))


def test_seed_sequence_round_trips(tmp_path) -> None:
    seq = np.random.SeedSequence(2**100 + 12345).spawn(3)[2]  # big entropy and a spawn key survive weights_only
    priors, solved = pairs(np.random.default_rng(4), 8)
    model = MLPResidual(seed=seq, epochs=3, hidden=8)
    model.fit(priors, solved)
    model.save(tmp_path / "m.pt")
    loaded = MLPResidual.load(tmp_path / "m.pt")
    refit_a, refit_b = MLPResidual(seed=seq, epochs=3, hidden=8), loaded
    refit_a.fit(priors, solved)
    refit_b.fit(priors, solved)
    np.testing.assert_array_equal(refit_a.predict(priors), refit_b.predict(priors))


def test_fit_leaves_global_torch_state_alone() -> None:
    rng_state, threads = torch.get_rng_state(), torch.get_num_threads()
    MLPResidual(seed=1, epochs=2).fit(*pairs(np.random.default_rng(6), 10))
    assert torch.equal(torch.get_rng_state(), rng_state)
    assert torch.get_num_threads() == threads


def test_single_pair_learns_its_offset() -> None:
    prior = np.array([[0.5, 0.0, 0.8]])
    model = MLPResidual(seed=0)
    model.fit(prior, prior + np.array([0.05, -0.02, 0.1]))
    np.testing.assert_allclose(model.predict(prior), [[0.05, -0.02, 0.1]], atol=1e-3)


def test_bad_shapes_are_rejected() -> None:
    model = MLPResidual(seed=0, epochs=1)
    good = np.zeros((4, 3))
    with pytest.raises(ShapeError, match=r"priors_m: expected shape \(N, 3\), got \(4, 2\)"):
        model.fit(np.zeros((4, 2)), good)
    with pytest.raises(ShapeError, match=r"solved_m: expected shape \(4, 3\), got \(5, 3\)"):
        model.fit(good, np.zeros((5, 3)))
    with pytest.raises(ShapeError, match="at least one"):
        model.fit(np.zeros((0, 3)), np.zeros((0, 3)))
    with pytest.raises(ShapeError, match="non-finite"):
        model.fit(np.full((4, 3), np.nan), good)
    model.fit(good, good)
    with pytest.raises(ShapeError, match="waypoints_m"):
        model.predict(np.zeros(3))
    assert model.predict(np.zeros((0, 3))).shape == (0, 3)


def test_use_before_training_is_refused(tmp_path) -> None:
    model = MLPResidual(seed=0)
    with pytest.raises(NotFittedError, match="fit"):
        model.predict(np.zeros((1, 3)))
    with pytest.raises(NotFittedError, match="fit"):
        model.save(tmp_path / "m.pt")


class _Payload:
    """An arbitrary object: loading it would run a constructor from the file, which weights_only forbids."""


@pytest.mark.parametrize(
    "content",
    [
        b"not a torch file at all",
        {"format": "something-else"},
        {"format": "viewil_residual.mlp", "version": 1},
        _Payload(),
    ],
    ids=["garbage", "other-format", "truncated-payload", "pickled-object"],
)
def test_bad_files_name_the_file(tmp_path, content: object) -> None:
    path = tmp_path / "bad.pt"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        torch.save(content, path)
    with pytest.raises(ModelFileError, match="bad.pt") as err:
        MLPResidual.load(path)
    assert err.value.path == path


def test_wrong_architecture_in_file_is_rejected(trained, tmp_path) -> None:
    model, _, _ = trained
    path = tmp_path / "m.pt"
    model.save(path)
    payload = torch.load(path, weights_only=True)
    payload["hyperparameters"]["hidden"] = 32
    torch.save(payload, path)
    with pytest.raises(ModelFileError, match="m.pt"):
        MLPResidual.load(path)


def test_missing_file_names_the_file(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="nowhere.pt"):
        MLPResidual.load(tmp_path / "nowhere.pt")


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"seed": -1}, "seed"),
        ({"seed": 0, "hidden": 0}, "hidden"),
        ({"seed": 0, "epochs": 0}, "epochs"),
        ({"seed": 0, "lr": 0.0}, "lr"),
        ({"seed": 0, "lr_decay": 1.5}, "lr_decay"),
        ({"seed": 0, "lr_decay_every": 0}, "lr_decay_every"),
        ({"seed": 0, "batch_size": 0}, "batch_size"),
        ({"seed": 0, "weight_decay": -1.0}, "weight_decay"),
    ],
)
def test_bad_hyperparameters_are_named(kwargs: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=rf"MLPResidual\.{field}:") as err:
        MLPResidual(**kwargs)
    assert err.value.key == field


def test_entry_point_loads() -> None:
    registry = Registry()
    assert registry.load("residuals", "mlp") is MLPResidual
    assert isinstance(registry.create("residuals", "mlp", seed=0), Residual)
