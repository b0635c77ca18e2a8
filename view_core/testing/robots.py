"""``check_robot``: the lifecycle and contract of ``view_core.interfaces.Robot`` (and ``Demonstrator``).

Rules: ``construct`` (``factory()``, no I/O); ``lifecycle.connect`` (connect twice is fine); ``props.workspace``
(a 3-D ``Box``); ``props.camera`` (a ``Camera`` or None); ``props.home`` ((3,) finite); ``lifecycle.run``
(reset, execute, home succeed); ``result.shapes`` (a ``RolloutResult`` with (M, ...) arrays for an M-row plan and
no frames unless asked); ``determinism.reset`` (the same scene and plan after a reset give the same arrays, bit for
bit); ``execute.rejects_non_plan`` (a plan's dict is refused with a TypeError or ValueError, not an error from
deep inside); ``demonstrator.sample_scene`` and ``demonstrator.demonstrate`` (for a Demonstrator: a ``Scene`` and a
``Demonstration`` for each task); ``lifecycle.close_twice``; ``lifecycle.after_close`` and
``lifecycle.not_connected`` (reset, execute and home raise RobotNotConnectedError; close before connect is fine);
``context_manager`` (``with`` connects and closes); and the ``params.*`` rules. Three plans are executed in all,
each of three waypoints inside the robot's workspace.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from view_core.errors import RobotNotConnectedError
from view_core.model import Box, Camera, Demonstration, Plan, RolloutResult, Scene
from view_core.testing.common import check_params, class_name, construct
from view_core.testing.results import CheckReport, Rules, Violation, ensure, expect_raises

__all__ = ["check_robot", "robot_plan"]

_TASKS = ("pick", "push", "move")


def robot_plan(workspace: Box, scene: Scene | None) -> Plan:
    """Three waypoints inside ``workspace``: a start high up, a grasp just above the scene's object (or the
    workspace's lower middle), and a lift 15 cm above the grasp.
    """
    lo, hi = workspace.lower, workspace.upper
    start = lo + (hi - lo) * np.array([0.3, 0.6, 0.8])
    target = lo + (hi - lo) * np.array([0.5, 0.5, 0.2]) if scene is None else scene.object_position_m + [0, 0, 0.02]
    grasp = workspace.clip(target)
    lift = workspace.clip(grasp + np.array([0.0, 0.0, 0.15]))
    return Plan(positions_m=np.stack([start, grasp, lift]), gripper=np.array([0.0, 1.0, 1.0]), index=np.arange(3))


def _same(a: RolloutResult, b: RolloutResult) -> str | None:
    """None when the two rollouts agree bit for bit, else the first field that differs."""
    for name in ("ee_positions_m", "object_positions_m", "holding", "object_start_m", "object_final_m"):
        if not np.array_equal(getattr(a, name), getattr(b, name)):
            return name
    pa, pb = a.object_pixels, b.object_pixels
    if (pa is None) != (pb is None) or (
        pa is not None and pb is not None and not np.array_equal(pa, pb, equal_nan=True)
    ):
        return "object_pixels"
    for name in ("object_upright", "object_lost", "sim_steps"):
        if getattr(a, name) != getattr(b, name):
            return name
    return None


def _refuses_use(robot: Any, plan: Plan, when: str) -> None:
    for what, call in (
        ("reset()", lambda: robot.reset(seed=0)),
        ("execute(plan)", lambda: robot.execute(plan)),
        ("home()", robot.home),
    ):
        expect_raises((RobotNotConnectedError,), call, f"{what} {when}")


def _is_demonstrator(robot: Any) -> bool:
    return callable(getattr(robot, "sample_scene", None)) and callable(getattr(robot, "demonstrate", None))


def check_robot(factory: Callable[[], Any], *, subject: str | None = None, seed: int = 0) -> CheckReport:
    """Check the robot ``factory()`` builds (a class, or any zero-argument callable returning one)."""
    rules = Rules(subject or class_name(factory), "robots")
    robot = construct(rules, factory)
    if robot is None:
        return rules.report()
    check_params(rules, type(robot), "robots")
    try:
        return _check_connected(rules, factory, robot, seed)
    finally:
        try:
            robot.close()
        except Exception:  # lifecycle.close_twice reports a close that raises
            pass


def _check_connected(rules: Rules, factory: Callable[[], Any], robot: Any, seed: int) -> CheckReport:
    def connect() -> None:
        robot.connect()
        robot.connect()

    if not rules.check("lifecycle.connect", connect):
        return rules.report()

    def workspace() -> None:
        ws = robot.workspace
        ensure(isinstance(ws, Box), f"workspace is a {type(ws).__name__}, not a view_core Box")
        ensure(ws.dim == 3, f"workspace has {ws.dim} dimensions, expected 3 (x, y, z metres)")

    ws_ok = rules.check("props.workspace", workspace)

    def camera() -> None:
        cam = robot.camera
        ensure(cam is None or isinstance(cam, Camera), f"camera is a {type(cam).__name__}, not a Camera or None")

    rules.check("props.camera", camera)

    def home() -> None:
        h = robot.home_position_m
        ensure(
            isinstance(h, np.ndarray) and h.shape == (3,) and bool(np.all(np.isfinite(h))),
            f"home_position_m is {h!r}, expected a finite (3,) array",
        )

    rules.check("props.home", home)
    demonstrator = _is_demonstrator(robot)
    scenes: dict[str, Scene] = {}
    if demonstrator:

        def sample_scene() -> None:
            for i, task in enumerate(_TASKS):
                scene = robot.sample_scene(task, np.random.default_rng(seed + i))
                ensure(isinstance(scene, Scene), f"sample_scene({task!r}) returned a {type(scene).__name__}")
                scenes[task] = scene

        rules.check("demonstrator.sample_scene", sample_scene)
    else:
        rules.skip("demonstrator.sample_scene", "not checked: not a Demonstrator")
    if not ws_ok:
        return rules.report()
    ws = robot.workspace
    scene = scenes.get("pick")
    if scene is None:
        x, y = (ws.lower[:2] + ws.upper[:2]) / 2
        scene = Scene(object_position_m=np.array([x, y, ws.lower[2]]))
    plan = robot_plan(ws, scene)
    results: list[Any] = []

    def run() -> None:
        robot.reset(seed=seed, scene=scene)
        results.append(robot.execute(plan))
        robot.home()

    if rules.check("lifecycle.run", run):

        def shapes() -> None:
            r = results[0]
            ensure(isinstance(r, RolloutResult), f"execute returned a {type(r).__name__}, not a RolloutResult")
            m = len(plan)
            ensure(len(r) == m, f"a {m}-row plan gave a rollout of {len(r)} rows")
            for name, shape in (("ee_positions_m", (m, 3)), ("object_positions_m", (m, 3)), ("holding", (m,))):
                got = getattr(r, name).shape
                ensure(got == shape, f"{name} has shape {got}, expected {shape}")
            px = r.object_pixels
            if px is not None:
                ensure(px.shape == (m, 2), f"object_pixels has shape {px.shape}, expected {(m, 2)} or None")
            ensure(r.frames is None, "execute(render=False) returned frames")

        rules.check("result.shapes", shapes)

        def determinism() -> None:
            robot.reset(seed=seed, scene=scene)
            again = robot.execute(plan)
            ensure(isinstance(again, RolloutResult), f"execute returned a {type(again).__name__}")
            differs = _same(results[0], again)
            ensure(differs is None, f"the same scene and plan after reset(seed={seed}) gave a different {differs}")

        rules.check("determinism.reset", determinism)
    else:
        for rule in ("result.shapes", "determinism.reset"):
            rules.skip(rule, "not checked: lifecycle.run failed")

    def rejects() -> None:
        robot.reset(seed=seed, scene=scene)
        expect_raises((TypeError, ValueError), lambda: robot.execute(plan.to_dict()), "execute(a dict, not a Plan)")

    rules.check("execute.rejects_non_plan", rejects)
    if demonstrator and scenes:

        def demonstrate() -> None:
            for i, task in enumerate(_TASKS):
                demo = robot.demonstrate(task, scenes[task], np.random.default_rng(seed + 10 + i))
                ensure(isinstance(demo, Demonstration), f"demonstrate({task!r}) returned a {type(demo).__name__}")

        rules.check("demonstrator.demonstrate", demonstrate)
    else:
        why = "not a Demonstrator" if not demonstrator else "demonstrator.sample_scene failed"
        rules.skip("demonstrator.demonstrate", f"not checked: {why}")

    def close_twice() -> None:
        robot.close()
        robot.close()

    if rules.check("lifecycle.close_twice", close_twice):
        rules.check("lifecycle.after_close", lambda: _refuses_use(robot, plan, "after close()"))
    else:
        rules.skip("lifecycle.after_close", "not checked: lifecycle.close_twice failed")

    def not_connected() -> None:
        fresh = factory()
        _refuses_use(fresh, plan, "before connect()")
        try:
            fresh.close()
        except Exception as exc:
            raise Violation(f"close() before connect() raised {type(exc).__name__}: {exc}") from None

    rules.check("lifecycle.not_connected", not_connected)

    def context_manager() -> None:
        fresh = factory()
        with fresh as entered:
            ensure(entered is fresh, f"__enter__ returned {entered!r}, not the robot")
            fresh.reset(seed=seed, scene=scene)
        expect_raises((RobotNotConnectedError,), lambda: fresh.reset(seed=seed), "reset() after the with block")

    rules.check("context_manager", context_manager)
    return rules.report()
