"""An analytic stand-in for the simulated world, for the exploration tests: plans in, Feedback out.

It fakes the world, not the explorer's logic. A cup stands at a hidden position; a grasp (the row where the gripper
closes) holds it when the hand lies in a thin slab around the cup like SIM-NOTES' measured success region (6.5 cm
along the finger pads, 1.5 cm across, 9.5 cm tall). A near miss knocks the cup sideways, less the farther it is
(reward variation); a far miss leaves it. A held cup follows the hand with the grasp's offset and is put down on the
table where the gripper opens. Rewards are minus the cup's distance to the demonstration's object track (metres).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from view_core.interfaces import ExplorationProblem, Optimizer
from view_core.model import Box, Feedback, ObjectTrack, Plan, Prior, RolloutResult, Subtask, Trajectory
from view_core.registry import Registry, family_of

WORKSPACE = Box(lower=np.array([0.1, -0.5, 0.63]), upper=np.array([0.8, 0.5, 1.4]))
HOME_M = np.array([0.31, 0.0, 1.11])
#: half-extents of the grasp success slab, metres: along the pads (x), closing direction (y), height (z)
SLAB_HALF_M = np.array([0.0325, 0.0075, 0.0475])
#: a miss knocks the cup when the hand comes within this horizontal distance, at the cup's height
KNOCK_RADIUS_M = 0.07
#: how far the closest miss pushes the cup (SIM-NOTES: with the guarded descent a knocked cup barely moves)
KNOCK_MAX_M = 0.04
#: distance bound of the reward, as view_core.reward bounds it
MAX_M = 0.5


@dataclass
class FakeWorld:
    """task: "pick" (home, grasp, lift) or "move" (home, grasp, lift, place); cup_m: the hidden cup centre.

    px_per_m: when set, rewards are in "pixels" (minus the error times this scale), else metres.
    """

    task: str
    cup_m: np.ndarray
    goal_m: np.ndarray | None = None
    px_per_m: float | None = None

    def __post_init__(self) -> None:
        self.cup_m = np.asarray(self.cup_m, dtype=np.float64)
        lift = self.cup_m + np.array([0.0, 0.0, 0.15])
        if self.task == "pick":
            self.true_m = np.stack([HOME_M, self.cup_m, lift])
            self.gripper = np.array([0.0, 1.0, 1.0])
        elif self.task == "move":
            default_goal = self.cup_m + np.array([0.0, 0.2, 0.0])
            goal = np.asarray(self.goal_m if self.goal_m is not None else default_goal, dtype=float)
            self.true_m = np.stack([HOME_M, self.cup_m, lift, goal])
            self.gripper = np.array([0.0, 1.0, 1.0, 0.0])
        else:
            raise ValueError(self.task)
        self.grasp_index = 1
        self.demo_obj_m, _ = self.simulate(self.true_m, self.gripper)

    def simulate(self, positions: np.ndarray, gripper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M, 3) cup positions and (M,) holding, sampled on arrival at each waypoint."""
        cup = self.cup_m.copy()
        held, offset = False, np.zeros(3)
        out, holding = np.empty((len(positions), 3)), np.zeros(len(positions), dtype=bool)
        prev = 0.0
        for t, (p, g) in enumerate(zip(positions, gripper, strict=True)):
            if g >= 0.5 and prev < 0.5 and not held:
                d = p - cup
                if np.all(np.abs(d) <= SLAB_HALF_M):
                    held, offset = True, d
                else:
                    r = float(np.linalg.norm(d[:2]))
                    if r < KNOCK_RADIUS_M and -0.10 < d[2] < SLAB_HALF_M[2] + 0.03:
                        away = -d[:2] / r if r > 0 else np.array([1.0, 0.0])
                        cup[:2] += KNOCK_MAX_M * (1.0 - r / KNOCK_RADIUS_M) * away
            if held:
                cup = p - offset
                if g < 0.5:  # released: the cup stands on the table where it was let go
                    held = False
                    cup[2] = self.cup_m[2]
            out[t], holding[t] = cup, held
            prev = g
        return out, holding

    def problem(self, *, noise_m: float, object_noise_m: float, rng: np.random.Generator) -> ExplorationProblem:
        """A noisy prior like the learn loop's: hand rows after the start off by N(0, noise^2) per axis, the
        object track off by one N(0, object_noise^2) offset."""
        n = self.true_m.shape[0]
        hand = self.true_m.copy()
        hand[1:] += rng.normal(0.0, noise_m, size=(n - 1, 3))
        self.obj_track_m = self.demo_obj_m + rng.normal(0.0, object_noise_m, size=3)
        t = np.arange(n, dtype=float)
        contact = np.arange(n) >= self.grasp_index
        prior = Prior(
            hand=Trajectory(times_s=t, positions_m=hand, contact=contact, gripper=self.gripper),
            obj=ObjectTrack(tag="cup", times_s=t, positions_m=self.obj_track_m),
        )
        sub = Subtask(prior=prior, grasp_index=self.grasp_index)
        return ExplorationProblem(subtask=sub, workspace=WORKSPACE, reward_unit="m" if self.px_per_m is None else "px")

    def feedback(self, plan: Plan) -> Feedback:
        cup, holding = self.simulate(plan.positions_m, plan.gripper)
        err = np.minimum(np.linalg.norm(cup - self.obj_track_m[plan.index], axis=1), MAX_M)
        rollout = RolloutResult(
            ee_positions_m=plan.positions_m,
            object_positions_m=cup,
            holding=holding,
            object_start_m=self.cup_m,
            object_final_m=cup[-1],
            object_upright=True,
        )
        rewards = -err if self.px_per_m is None else -err * self.px_per_m
        return Feedback(
            plan=plan, rewards=rewards, object_error_m=err, holding=holding, object_lost=False, rollout=rollout
        )


def raised_at_the_end(world: FakeWorld, plan: Plan, rise_m: float) -> Feedback:
    """The world's feedback for ``plan`` with the object held ``rise_m`` above the demonstration's at the last row
    and 4 mm beside it (a push whose hand rides high), its 3-D errors and rewards recomputed."""
    fb = world.feedback(plan)
    cup = fb.rollout.object_positions_m.copy()
    cup[-1] = world.obj_track_m[plan.index[-1]] + [0.004, 0.0, rise_m]
    holding = fb.holding.copy()
    holding[-1] = True
    rollout = replace(fb.rollout, object_positions_m=cup, object_final_m=cup[-1], holding=holding)
    err = np.linalg.norm(cup - world.obj_track_m[plan.index], axis=1)
    return replace(fb, rewards=-err, object_error_m=err, holding=holding, rollout=rollout)


def run(explorer, world: FakeWorld, *, budget: int = 100) -> dict:
    """Drive ``explorer`` on ``world`` until done or ``budget`` asks: asks in all, asks until the grasp held."""
    asks, grasp_at, plans = 0, None, []
    while not explorer.done and asks < budget:
        plan = explorer.ask()
        fb = world.feedback(plan)
        explorer.tell(fb)
        asks += 1
        plans.append(plan)
        if grasp_at is None and fb.holding[world.grasp_index + 1]:
            grasp_at = asks
    return {"asks": asks, "grasp_at": grasp_at, "done": explorer.done, "plans": plans}


def random_world(task: str, rng: np.random.Generator) -> FakeWorld:
    """A cup somewhere on the reachable table, and (move) a goal 15-25 cm away."""
    cup = np.array([rng.uniform(0.35, 0.6), rng.uniform(-0.25, 0.25), 0.675])
    ang = rng.uniform(0, 2 * np.pi)
    goal = cup + rng.uniform(0.15, 0.25) * np.array([np.cos(ang), np.sin(ang), 0.0])
    goal[:2] = np.clip(goal[:2], [0.3, -0.35], [0.65, 0.35])
    return FakeWorld(task=task, cup_m=cup, goal_m=goal)


class ScriptedOptimizer(Optimizer):
    """A test optimizer: ``x0`` first, then ``x0 + steps[i]`` in turn (cycled, clipped to the bounds).

    Records every tell in ``told`` so tests can check what an explorer taught it.
    """

    def __init__(self, bounds: Box, *, seed, x0=None, steps=None) -> None:
        super().__init__(bounds, seed=seed, x0=x0)
        self.origin = bounds.clip(np.asarray(x0 if x0 is not None else bounds.lower, dtype=float))
        self.steps = [np.asarray(s, dtype=float) for s in (steps or [np.zeros(bounds.dim)])]
        self.told: list[tuple[np.ndarray, float]] = []
        self._i = 0 if x0 is not None else -1  # the core's ask returns x0 itself first

    def _ask(self) -> np.ndarray:
        x = self.origin if self._i < 0 else self.bounds.clip(self.origin + self.steps[self._i % len(self.steps)])
        self._i += 1
        return np.array(x)

    def _tell(self, x: np.ndarray, value: float) -> None:
        self.told.append((np.array(x), float(value)))


class RecordingRegistry(Registry):
    """The real registry plus test-only plugins (``extra``: (family, name) -> class), recording every create."""

    def __init__(self, extra: dict[tuple[str, str], type] | None = None) -> None:
        super().__init__()
        self.extra = dict(extra or {})
        self.created: list[tuple[str, str, tuple, dict, object]] = []

    def load(self, family: str, name: str):
        if (family, name) in self.extra:
            return self.extra[(family, name)]
        return super().load(family, name)

    def create(self, family, name: str, /, *args, **kwargs):
        obj = super().create(family, name, *args, **kwargs)
        self.created.append((family_of(family), name, args, kwargs, obj))
        return obj

    def made(self, family: str, name: str | None = None) -> list:
        return [c for c in self.created if c[0] == family and (name is None or c[1] == name)]
