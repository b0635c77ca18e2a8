import numpy as np
import pytest
from viewil_explore.optimizers import BayesianOptimizer, RandomSearch

from view_core.errors import AskTellOrderError, ConfigError, ShapeError
from view_core.model import Box
from view_core.registry import Registry

UNIT = Box(lower=np.zeros(3), upper=np.ones(3))
BOX = Box(lower=np.array([0.3, -0.2, 0.65]), upper=np.array([0.5, 0.1, 0.8]))


PEAK = np.array([0.3, 0.7, 0.6])


def bump(x, width=0.15):
    """A smooth 3-D test function with one maximum (1.0 at ``PEAK``)."""
    return float(np.exp(-np.sum((x - PEAK) ** 2) / (2 * width**2)))


def drive(opt, f, n):
    xs, ys = [], []
    for _ in range(n):
        x = opt.ask()
        y = f(x)
        opt.tell(x, y)
        xs.append(x)
        ys.append(y)
    return np.array(xs), np.array(ys)


@pytest.mark.parametrize("cls", [BayesianOptimizer, RandomSearch])
def test_ask_tell_order_is_enforced(cls):
    opt = cls(BOX, seed=0)
    with pytest.raises(AskTellOrderError, match=r"tell\(\) was called without calling ask\(\)"):
        opt.tell(BOX.lower, 0.0)
    x = opt.ask()
    with pytest.raises(AskTellOrderError, match=r"ask\(\) was called twice"):
        opt.ask()
    with pytest.raises(AskTellOrderError, match="other than the one the pending ask"):
        opt.tell(x + 0.01, 0.0)
    opt.tell(x, 1.0)  # the pending point is still accepted after the refused calls
    with pytest.raises(AskTellOrderError, match="without calling ask"):
        opt.tell(x, 1.0)


@pytest.mark.parametrize("cls", [BayesianOptimizer, RandomSearch])
def test_first_ask_is_x0_and_every_ask_is_inside_the_box(cls):
    x0 = np.array([0.41, 0.0, 0.7])
    opt = cls(BOX, seed=3, x0=x0)
    xs, _ = drive(opt, lambda x: -float(np.linalg.norm(x - BOX.upper)), 8)
    assert np.array_equal(xs[0], x0)
    assert np.all(BOX.contains(xs))
    assert len({tuple(x) for x in xs}) == len(xs)  # no point repeated
    assert opt.best[1] == max(-float(np.linalg.norm(x - BOX.upper)) for x in xs)


@pytest.mark.parametrize("cls", [BayesianOptimizer, RandomSearch])
def test_x0_outside_the_box_is_refused(cls):
    with pytest.raises(ShapeError, match="x0.*outside the bounds"):
        cls(BOX, seed=0, x0=np.array([0.0, 0.0, 0.0]))


@pytest.mark.parametrize("cls", [BayesianOptimizer, RandomSearch])
def test_same_seed_same_tells_give_bit_identical_asks(cls):
    a, b, c = cls(BOX, seed=11), cls(BOX, seed=11), cls(BOX, seed=12)
    xa, _ = drive(a, bump, 8)
    xb, _ = drive(b, bump, 8)
    xc, _ = drive(c, bump, 8)
    assert np.array_equal(xa, xb)
    assert not np.array_equal(xa, xc)


def test_seed_sequence_is_copied_not_consumed():
    seq = np.random.SeedSequence(5)
    xa, _ = drive(BayesianOptimizer(BOX, seed=seq), bump, 5)
    xb, _ = drive(BayesianOptimizer(BOX, seed=seq), bump, 5)
    assert np.array_equal(xa, xb)
    assert seq.n_children_spawned == 0


def test_bo_random_initial_points_then_gp_suggestions():
    # x0, then n_initial uniform points drawn from the optimizer's own generator, then the GP leads
    opt = BayesianOptimizer(UNIT, seed=0, x0=np.full(3, 0.5), n_initial=2)
    xs, _ = drive(opt, bump, 12)
    assert np.array_equal(xs[0], np.full(3, 0.5))
    init = np.random.default_rng(np.random.SeedSequence(0).spawn(2)[0]).uniform(0, 1, (2, 3))
    assert np.allclose(xs[1:3], init)
    # the GP-led asks find better points than the three it started from
    ys = np.array([bump(x) for x in xs])
    assert ys[3:].max() > ys[:3].max()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bo_beats_random_search_on_a_smooth_function(seed):
    # 25 evaluations of a 3-D bump from the same start: BO's best must beat uniform search's at each fixed seed
    x0 = np.array([0.9, 0.1, 0.1])
    _, y_bo = drive(BayesianOptimizer(UNIT, seed=seed, x0=x0), bump, 25)
    _, y_rs = drive(RandomSearch(UNIT, seed=seed, x0=x0), bump, 25)
    assert y_bo.max() > y_rs.max()
    assert y_bo.max() > 0.9  # within ~0.07 of the maximum


def test_bo_expected_improvement_and_options():
    opt = BayesianOptimizer(BOX, seed=1, acquisition="ei", xi=0.05, nu=1.5, n_initial=1)
    xs, _ = drive(opt, lambda x: -float(np.sum((x - BOX.lower) ** 2)), 6)
    assert np.all(BOX.contains(xs))
    assert opt.params.acquisition == "ei" and opt.params.nu == 1.5


def test_bo_holds_a_zero_width_axis_fixed():
    flat = Box(lower=np.array([0.0, 0.0, 0.7]), upper=np.array([1.0, 1.0, 0.7]))
    xs, _ = drive(BayesianOptimizer(flat, seed=0), lambda x: -float(np.sum(x[:2] ** 2)), 6)
    assert np.all(xs[:, 2] == 0.7)
    point = Box(lower=np.full(3, 0.2), upper=np.full(3, 0.2))
    xs, _ = drive(BayesianOptimizer(point, seed=0), lambda x: 0.0, 3)
    assert np.all(xs == 0.2)


def test_bo_registers_a_repeated_point_once():
    opt = BayesianOptimizer(UNIT, seed=0, x0=np.full(3, 0.5), n_initial=0)
    x = opt.ask()
    opt.tell(x, 1.0)
    # the GP then suggests freely; a later value at x0 itself would be ignored, not crash the GP
    opt._tell(x, 2.0)
    assert len(opt._bo.space) == 1


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"acquisition": "poi"}, "acquisition"),
        ({"kappa": -1.0}, "kappa"),
        ({"nu": 2.0}, "nu"),
        ({"n_initial": 0}, "n_initial"),
        ({"n_warmup": 0}, "n_warmup"),
        ({"length_scale": 0.0}, "length_scale"),
        ({"length_scale_min": 0.5}, "length_scale_min"),
    ],
)
def test_bo_bad_parameters_name_the_field(params, match):
    with pytest.raises(ConfigError, match=match):
        BayesianOptimizer(UNIT, seed=0, **params)


def test_tell_refuses_non_finite_values():
    opt = RandomSearch(UNIT, seed=0)
    x = opt.ask()
    with pytest.raises(ShapeError, match="finite"):
        opt.tell(x, float("nan"))


def test_random_search_is_uniform_in_the_box():
    xs, _ = drive(RandomSearch(BOX, seed=0), lambda x: 0.0, 2000)
    assert np.all(BOX.contains(xs))
    # mean within 4 standard errors of the centre on every axis (uniform: sd = width / sqrt(12))
    se = (BOX.upper - BOX.lower) / np.sqrt(12) / np.sqrt(len(xs))
    assert np.all(np.abs(xs.mean(axis=0) - (BOX.lower + BOX.upper) / 2) < 4 * se)


def test_optimizers_are_registered_by_name():
    reg = Registry()
    assert isinstance(reg.create("optimizers", "bo", BOX, seed=0, x0=BOX.lower, kappa=1.0), BayesianOptimizer)
    assert isinstance(reg.create("optimizers", "random", BOX, seed=0), RandomSearch)


# the noise-free GP chases the noise down to its shortest length scale, and sklearn says so
@pytest.mark.filterwarnings("ignore:The optimal value found:sklearn.exceptions.ConvergenceWarning")
def test_bo_noise_lets_the_gp_average_noisy_values_instead_of_interpolating_them():
    box = Box(lower=np.zeros(1), upper=np.ones(1))
    xs = np.linspace(0.0, 1.0, 12)
    noisy = np.where(np.arange(12) % 2 == 0, 1.0, -1.0)  # a flat function seen through +-1 noise

    def fitted(**params):
        opt = BayesianOptimizer(box, seed=0, n_initial=0, x0=np.array([0.5]), **params)
        for x, v in zip(xs, noisy, strict=True):
            opt._tell(np.array([x]), float(v))  # registered as if asked and told
        gp = opt._bo._gp
        gp.fit(opt._bo.space.params, opt._bo.space.target)
        return gp.predict(xs.reshape(-1, 1))

    exact, smooth = fitted(), fitted(noise=1.0)
    assert np.allclose(exact, noisy, atol=1e-3)  # the default interpolates every told value
    assert np.max(np.abs(smooth)) < 0.5  # with noise the posterior mean stays near the flat truth
    with pytest.raises(ConfigError, match="noise"):
        BayesianOptimizer(box, seed=0, noise=0.0)


ROOM = Box(lower=np.array([0.2, -0.3, 0.0]), upper=np.array([0.8, 0.3, 0.4]))
GOAL = np.array([0.62, 0.13, 0.05])


def rough_cone(x):
    """Minus the horizontal distance to ``GOAL`` with up to 3 cm of roughness that changes every centimetre: a
    task row's reward where the cup lands a little differently for nearby waypoints (flat in height)."""
    cell = np.floor(np.asarray(x) / 0.01).astype(np.int64) + 1000
    rough = np.random.default_rng(int(cell[0] * 1_000_000 + cell[1] * 1000 + cell[2])).uniform()
    return -float(np.linalg.norm(x[:2] - GOAL[:2])) - 0.03 * rough


def asks_to_reach(seed, **params):
    opt = BayesianOptimizer(ROOM, seed=seed, x0=np.array([0.45, -0.1, 0.3]), kappa=1.0, **params)
    for n in range(1, 61):
        x = opt.ask()
        opt.tell(x, rough_cone(x))
        if np.linalg.norm(x[:2] - GOAL[:2]) < 0.025:
            return n
    return 61


def test_a_length_scale_floor_keeps_the_gp_from_creeping_on_a_rough_reward():
    # without a floor the GP's fit shrinks its length scale to the roughness and UCB creeps around the incumbent
    # (docs/decisions.md#bo.length_scale_min)
    floored = [asks_to_reach(seed, length_scale_min=0.1) for seed in range(8)]
    free = [asks_to_reach(seed) for seed in range(8)]
    assert max(floored) <= 15
    assert sum(floored) < sum(free)
    opt = BayesianOptimizer(ROOM, seed=0, length_scale_min=0.1)
    assert opt._bo is not None and opt._bo._gp.kernel.length_scale_bounds == (0.1, 10.0)
