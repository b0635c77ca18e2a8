"""``check_explorer``: the contract of ``view_core.interfaces.Explorer``, driven in the analytic fake world.

The problem is built as the learn loop builds one (``synthetic.exploration_bench``: a fake-world pick, a noisy
prior, ``prepare_prior`` and ``split_prior``), and every plan is scored by the learn loop's ``RewardModel``.

Rules: ``construct`` (``factory(problem, registry=..., seed=0)``); ``run`` (ask/tell until done or the budget
without an error, on a scene whose object estimate misses the grasp); ``run.exact_prior`` (the same on a prior
without noise, which a replay solves at once); ``phase`` ("grasp" or "task" before every ask); ``plans.rows``
(every plan is a ``Plan`` whose index are strictly increasing subtask rows); ``plans.workspace`` (its waypoints
lie in the problem's workspace); ``solution.rows`` (once done, ``solution`` is a Plan over every subtask row);
``order.ask_after_done``, ``order.tell_without_ask``, ``order.ask_twice``, ``order.tell_other_plan`` (each raises
AskTellOrderError, and a refused tell leaves the pending ask to be told); ``tell.not_feedback`` (ShapeError);
``seed.sequence``; ``determinism.seed`` (same seed, same plans and phases); and the ``params.*`` rules. The rules
about being done are checked on the first run that reported done, and skipped, saying so, when neither did within
the budget.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from view_core.errors import AskTellOrderError, ShapeError
from view_core.model import Plan
from view_core.registry import Registry
from view_core.testing.common import check_params, class_name, construct
from view_core.testing.results import CheckReport, Rules, Violation, ensure, expect_raises
from view_core.testing.synthetic import ExplorationBench, exploration_bench

__all__ = ["check_explorer"]

#: rollouts one drive may take; the fake world's pick is solved in a few by the built-in explorers
DEFAULT_BUDGET = 30
#: the fake-world scene of the default bench: its object estimate misses the grasp, so the grasp search runs
BENCH_SEED = 1
_PHASES = ("grasp", "task")
#: how far a plan's waypoint may lie outside the workspace (float rounding of a clip), metres
_TOL_M = 1e-9


@dataclass
class _Trace:
    phases: list[Any] = field(default_factory=list)
    plans: list[Any] = field(default_factory=list)
    done: bool = False


def _drive(explorer: Any, bench: ExplorationBench, budget: int, trace: _Trace) -> None:
    """ask/tell until done or ``budget`` rollouts, recording into ``trace``; Violation at the step that raised."""
    for step in range(budget):
        if bool(explorer.done):
            trace.done = True
            return
        trace.phases.append(explorer.phase)
        try:
            plan = explorer.ask()
        except Exception as exc:
            raise Violation(f"ask {step + 1} raised {type(exc).__name__}: {exc}") from None
        trace.plans.append(plan)
        ensure(isinstance(plan, Plan), f"ask {step + 1} returned a {type(plan).__name__}, not a Plan")
        try:
            feedback = bench.feedback(plan)
        except Exception as exc:
            raise Violation(f"plan {step + 1} cannot be executed and scored: {type(exc).__name__}: {exc}") from None
        try:
            explorer.tell(feedback)
        except Exception as exc:
            raise Violation(
                f"tell {step + 1} of the asked plan's feedback raised {type(exc).__name__}: {exc}"
            ) from None
    trace.done = bool(explorer.done)


def _shifted(plan: Plan, bench: ExplorationBench) -> Plan:
    """``plan`` with every waypoint moved 1 cm in x, towards the workspace's middle (so it stays inside)."""
    ws = bench.problem.workspace
    step = np.where(plan.positions_m[:, 0] < (ws.lower[0] + ws.upper[0]) / 2, 0.01, -0.01)
    pos = np.array(plan.positions_m, copy=True)
    pos[:, 0] += step
    return Plan(positions_m=pos, gripper=plan.gripper, index=plan.index)


def check_explorer(
    factory: Callable[..., Any],
    *,
    registry: Registry | None = None,
    subject: str | None = None,
    seed: int = 0,
    budget: int = DEFAULT_BUDGET,
    bench: ExplorationBench | None = None,
) -> CheckReport:
    """Check the explorer ``factory(problem, registry=..., seed=...)`` builds (a class, or a callable taking those).

    registry: what the explorer creates its optimizers and samplers with (default: the installed plugins);
    budget: the most rollouts of the main drive; bench: the problem and world (default ``exploration_bench()``).
    """
    rules = Rules(subject or class_name(factory), "explorers")
    reg = registry if registry is not None else Registry()
    bench = bench if bench is not None else exploration_bench(seed=BENCH_SEED)
    problem = bench.problem

    def make(s: Any) -> Any:
        return factory(problem, registry=reg, seed=s)

    explorer = construct(rules, factory, problem, registry=reg, seed=seed)
    if explorer is None:
        return rules.report()
    check_params(rules, type(explorer), "explorers", problem, registry=reg, seed=seed)
    exact = exploration_bench(noise_std_m=0.0, object_noise_std_m=0.0, seed=BENCH_SEED)
    runs: list[tuple[str, Any, ExplorationBench, _Trace]] = [
        ("the noisy prior", explorer, bench, _Trace()),
        ("the exact prior", None, exact, _Trace()),
    ]
    ran = rules.check("run", lambda: _drive(explorer, bench, budget, runs[0][3]))

    def run_exact() -> None:
        fresh = factory(exact.problem, registry=reg, seed=seed)
        runs[1] = ("the exact prior", fresh, exact, runs[1][3])
        _drive(fresh, exact, budget, runs[1][3])

    ran_exact = rules.check("run.exact_prior", run_exact)

    def phases() -> None:
        for what, _, _, trace in runs:
            for i, phase in enumerate(trace.phases):
                ensure(phase in _PHASES, f"{what}: before ask {i + 1} phase was {phase!r}, expected 'grasp' or 'task'")

    rules.check("phase", phases)

    def rows() -> None:
        for what, _, b, trace in runs:
            n = b.problem.subtask.n_waypoints
            for i, plan in enumerate(trace.plans):
                if not isinstance(plan, Plan):
                    continue  # reported by "run"
                idx = plan.index
                ensure(
                    bool(np.all(np.diff(idx) > 0)) and int(idx.min()) >= 0 and int(idx.max()) < n,
                    f"{what}: plan {i + 1} has index {idx.tolist()}: expected strictly increasing rows of the "
                    f"{n}-row subtask",
                )

    rules.check("plans.rows", rows)

    def inside() -> None:
        for what, _, b, trace in runs:
            ws = b.problem.workspace
            for i, plan in enumerate(trace.plans):
                if isinstance(plan, Plan) and not bool(np.all(ws.contains(plan.positions_m, tol=_TOL_M))):
                    bad = plan.positions_m[~ws.contains(plan.positions_m, tol=_TOL_M)]
                    raise Violation(
                        f"{what}: plan {i + 1} has waypoints {bad.tolist()} outside the workspace "
                        f"[{ws.lower.tolist()}, {ws.upper.tolist()}]"
                    )

    rules.check("plans.workspace", inside)
    finished = [
        (what, e, b) for (what, e, b, trace), ok in zip(runs, (ran, ran_exact), strict=True) if ok and trace.done
    ]
    if finished:
        what, done_explorer, done_bench = finished[0]
        n_done = done_bench.problem.subtask.n_waypoints

        def solution() -> None:
            sol = done_explorer.solution
            ensure(isinstance(sol, Plan), f"{what}: done, but solution is {type(sol).__name__}, not a Plan")
            ensure(
                np.array_equal(sol.index, np.arange(n_done)),
                f"{what}: the solution's index is {sol.index.tolist()}: expected every subtask row 0..{n_done - 1}",
            )

        rules.check("solution.rows", solution)
        rules.check(
            "order.ask_after_done",
            lambda: expect_raises((AskTellOrderError,), done_explorer.ask, f"{what}: ask() once done"),
        )
    else:
        why = f"the explorer was not done after {budget} rollouts on the noisy or the exact prior"
        rules.skip("solution.rows", f"not checked: {why}")
        rules.skip("order.ask_after_done", f"not checked: {why}")

    prior_feedback = bench.feedback(bench.prior_plan())  # the prior replay's, told before any ask

    def tell_without_ask() -> None:
        fresh = make(seed)
        expect_raises((AskTellOrderError,), lambda: fresh.tell(prior_feedback), "tell() before any ask()")

    rules.check("order.tell_without_ask", tell_without_ask)

    def ask_twice() -> None:
        fresh = make(seed)
        fresh.ask()
        expect_raises((AskTellOrderError,), fresh.ask, "a second ask() before tell()")

    rules.check("order.ask_twice", ask_twice)

    def refused_then_told(bad: Callable[[Any, Plan], Any], expected: type[Exception], what: str) -> None:
        fresh = make(seed)
        plan = fresh.ask()
        expect_raises((expected,), lambda: bad(fresh, plan), what)
        try:
            fresh.tell(bench.feedback(plan))
        except Exception as exc:
            raise Violation(
                f"after a refused tell, telling the pending plan's feedback raised {type(exc).__name__}: {exc}"
            ) from None

    rules.check(
        "order.tell_other_plan",
        lambda: refused_then_told(
            lambda e, p: e.tell(bench.feedback(_shifted(p, bench))), AskTellOrderError, "tell() of another plan"
        ),
    )
    rules.check(
        "tell.not_feedback",
        lambda: refused_then_told(lambda e, p: e.tell(p), ShapeError, "tell(plan) instead of tell(feedback)"),
    )

    def seed_sequence() -> None:
        fresh = make(np.random.SeedSequence(seed))
        _drive(fresh, bench, 2, _Trace())

    rules.check("seed.sequence", seed_sequence)

    def determinism() -> None:
        horizon = min(budget, 12)
        a, b = _Trace(), _Trace()
        _drive(make(seed + 5), bench, horizon, a)
        _drive(make(seed + 5), bench, horizon, b)
        ensure(len(a.plans) == len(b.plans), f"same seed: {len(a.plans)} then {len(b.plans)} plans before done")
        ensure(a.phases == b.phases, f"same seed, phases {a.phases} then {b.phases}")
        for i, (pa, pb) in enumerate(zip(a.plans, b.plans, strict=True)):
            ensure(
                isinstance(pa, Plan) and isinstance(pb, Plan) and _identical(pa, pb),
                f"same seed, plan {i + 1} differs: {_rows(pa)} vs {_rows(pb)}",
            )

    rules.check("determinism.seed", determinism)
    return rules.report()


def _identical(a: Plan, b: Plan) -> bool:
    return (
        np.array_equal(a.positions_m, b.positions_m)
        and np.array_equal(a.gripper, b.gripper)
        and np.array_equal(a.index, b.index)
    )


def _rows(plan: Any) -> Any:
    return plan.positions_m.tolist() if isinstance(plan, Plan) else plan
