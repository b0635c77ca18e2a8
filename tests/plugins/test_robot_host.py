"""The robot host and the ``ur10-zenoh`` client over real zenoh on loopback, with the ``sim`` backend
(``pybullet-panda``): the Robot contract, the same trial in process and over zenoh, refusals, and faults (host
killed, client killed or frozen mid-execute, a second execute while moving, no host at all).

Hosts listen on a free tcp/127.0.0.1 port each, peer mode, multicast scouting off; "in another process" hosts are
``python -m viewil_robot.host`` subprocesses. Timing bounds are generous (the machine is shared): each says what it
bounds.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import zenoh
from viewil_robot import (
    RequestRefusedError,
    RobotBusyError,
    RobotHost,
    RobotHostLostError,
    RobotHostUnreachableError,
    SimBackend,
    ZenohRobot,
    load_host_config,
    wire,
)
from viewil_robot.cli import add_parser
from viewil_robot.config import HostConfig, ZenohSettings
from viewil_robot.fuzz import fuzz_host
from viewil_robot.host import make_backend
from viewil_robot.limits import Zone
from viewil_robot.transport import key, open_session
from viewil_sim import PandaWorld
from viewil_sim.renderer import EglUnavailableWarning

from view_core.config import LearnConfig
from view_core.demo_record import HumanDemo
from view_core.errors import ConfigError
from view_core.learn import run_trial
from view_core.model import Plan, Scene
from view_core.testing.robots import check_robot

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "robot" / "host-sim.toml"
#: a corner post inside the workspace, clear of the contract checker's and the trials' plans
POST = Zone(name="post", lower_m=(0.60, 0.25, 0.01), upper_m=(0.68, 0.32, 0.40))
#: a plan of ~7 s simulated motion: four long crossings of the workspace
LONG_PLAN = Plan(
    positions_m=np.array([[0.35, 0.28, 0.35], [0.62, -0.28, 0.35], [0.35, 0.28, 0.35], [0.62, -0.28, 0.35]]),
    gripper=np.zeros(4),
    index=np.arange(4),
)
SHORT_PLAN = Plan(positions_m=np.array([[0.45, 0.0, 0.3]]), gripper=np.zeros(1), index=np.arange(1))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def host_config(port: int, **over: object) -> HostConfig:
    cfg = load_host_config(EXAMPLE)
    return cfg.model_copy(update={"zenoh": cfg.zenoh.model_copy(update={"listen": (endpoint(port),)}), **over})


def client(port: int, **params: object) -> ZenohRobot:
    return ZenohRobot(connect=(endpoint(port),), **params)


@contextmanager
def host_process(tmp_path: Path, *, pace: bool = False, reset: str = "auto") -> Iterator[tuple[subprocess.Popen, int]]:
    """A ``python -m viewil_robot.host`` subprocess serving the example config on a free port."""
    port = free_port()
    text = EXAMPLE.read_text().replace("127.0.0.1:7447", f"127.0.0.1:{port}")
    text = text.replace("pace_real_time = false", f"pace_real_time = {'true' if pace else 'false'}")
    text = text.replace('mode = "auto"', f'mode = "{reset}"')
    path = tmp_path / f"host-{port}.toml"
    path.write_text(text)
    proc = subprocess.Popen(
        [sys.executable, "-m", "viewil_robot.host", "--config", str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    try:
        assert proc.stdout is not None
        lines = []  # pybullet prints to stdout too; the host prints one "serving" line once it serves
        while not lines or ("serving viewil/robots/sim" not in lines[-1] and lines[-1] and len(lines) < 50):
            lines.append(proc.stdout.readline())
        assert "serving viewil/robots/sim" in lines[-1], lines
        yield proc, port
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()


@pytest.fixture(scope="module")
def host() -> Iterator[tuple[RobotHost, int]]:
    """An in-process host with a forbidden post inside its workspace."""
    port = free_port()
    base = host_config(port)
    limits = base.limits.model_copy(update={"forbidden_zones": (*base.limits.forbidden_zones, POST)})
    with RobotHost(base.model_copy(update={"limits": limits})) as h:
        yield h, port


@pytest.fixture(scope="module")
def paced(tmp_path_factory) -> Iterator[tuple[subprocess.Popen, int]]:
    """A host in another process that takes a real arm's time over each plan."""
    with host_process(tmp_path_factory.mktemp("paced"), pace=True) as hp:
        yield hp


@pytest.fixture(scope="module")
def session(host) -> Iterator[zenoh.Session]:
    """A bare zenoh session to the in-process host: what a hostile peer would use."""
    s = open_session(ZenohSettings(connect=(endpoint(host[1]),)))
    yield s
    s.close()


def ask(session: zenoh.Session, kind: str, payload: bytes) -> wire.Msg:
    """Send raw ``payload`` to the ``kind`` queryable of robot "sim"; the one reply, decoded."""
    replies = list(session.get(key("sim", kind), payload=payload, timeout=10.0))
    assert len(replies) == 1, f"{len(replies)} replies to a {kind}"
    r = replies[0]
    data = r.ok.payload.to_bytes() if r.ok is not None else r.err.payload.to_bytes()
    msg = wire.decode_reply(data, kind)
    assert (r.err is not None) == isinstance(msg, wire.ErrorReply)
    return msg


def wait_for(predicate, timeout_s: float, what: str) -> float:
    """Seconds until ``predicate()`` held; fails after ``timeout_s``."""
    t0 = time.monotonic()
    while not predicate():
        assert time.monotonic() - t0 < timeout_s, f"{what} did not happen within {timeout_s} s"
        time.sleep(0.02)
    return time.monotonic() - t0


# the Robot contract ---
def test_the_client_passes_the_robot_contract_against_an_in_process_host(host):
    report = check_robot(lambda: client(host[1]), subject="ur10-zenoh")
    assert report.ok, report.summary()


def test_the_client_passes_the_robot_contract_against_a_host_in_another_process(tmp_path):
    with host_process(tmp_path) as (_, port):
        report = check_robot(lambda: client(port), subject="ur10-zenoh")
    assert report.ok, report.summary()


def test_the_client_reports_the_hosts_robot(host):
    with PandaWorld() as world, client(host[1]) as robot:
        assert np.array_equal(robot.home_position_m, world.home_position_m)
        assert np.array_equal(robot.workspace.lower, world.workspace.lower)
        assert np.array_equal(robot.workspace.upper, world.workspace.upper)
        cam, mine = robot.camera, world.camera
        assert cam is not None and cam.world_from_camera.tobytes() == mine.world_from_camera.tobytes()
        assert (cam.fx_px, cam.cx_px, cam.width_px) == (mine.fx_px, mine.cx_px, mine.width_px)
        assert robot.limits["max_plan_waypoints"] == 64
        scene = Scene(object_position_m=np.array([0.5, 0.05, 0.05]))
        robot.reset(seed=0, scene=scene)
        seen = robot.execute(SHORT_PLAN, render=True, waypoint_frames=True)
        assert seen.frames is not None and seen.frames.shape[1:] == (240, 320, 3) and seen.frames.dtype == np.uint8
        assert seen.waypoint_rgb is not None and seen.waypoint_rgb.shape == (1, 240, 320, 3)
        assert seen.waypoint_depth_m is not None and seen.waypoint_depth_m.dtype == np.float32
        world.reset(seed=0, scene=scene)
        mine = world.execute(SHORT_PLAN, waypoint_frames=True)
        assert seen.waypoint_rgb.tobytes() == mine.waypoint_rgb.tobytes()
        assert seen.waypoint_depth_m.tobytes() == mine.waypoint_depth_m.tobytes()
        st = robot.state()
        assert not st.busy and st.ee_position_m is not None and st.gripper_closed is False


# the same trial in process and over zenoh ---
@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EglUnavailableWarning)
        return PandaWorld().record_human(
            HumanDemo(task="pick", width_px=320, height_px=240), tmp_path_factory.mktemp("video") / "pick"
        )


def _comparable(result) -> dict:
    out = result.to_dict()
    out.pop("wall_s")
    for rec in out["log"]:
        rec.pop("wall_s")
    return out


def test_run_trial_gives_the_same_result_in_process_and_over_zenoh(recording, tmp_path):
    # a noisy prior, so the trial explores for several rollouts rather than replaying a perfect one
    config = LearnConfig(
        task="pick",
        prior="video-truth",
        video=str(recording),
        explorer="viewil",
        noise_model="gaussian",
        noise_std_m=0.05,
        object_noise_std_m=0.0,
        reward_unit="m",
        budget=12,
    )
    with PandaWorld() as world:
        local = run_trial(config, 3, robot=world)
    with host_process(tmp_path) as (_, port), client(port) as robot:
        remote = run_trial(config, 3, robot=robot)
    assert remote.rollouts == local.rollouts and remote.rollouts > 1
    assert _comparable(remote) == _comparable(local)


# refusals ---
def test_bad_requests_are_answered_with_the_field_and_the_host_stays_up(host, session):
    err = ask(session, "execute", b"\xc1garbage")
    assert isinstance(err, wire.ErrorReply) and err.code == "invalid" and err.field == "(message)"
    bad = wire.pack("execute", client_id="c1", plan={"positions_m": 1, "gripper": 2, "index": []})
    err = ask(session, "execute", bad)
    assert isinstance(err, wire.ErrorReply) and err.field == "plan.positions_m"
    err = ask(session, "state", wire.pack("state", extra=True))
    assert isinstance(err, wire.ErrorReply) and err.field == "extra"
    assert isinstance(ask(session, "state", wire.pack("state")), wire.StateReply)


def test_a_plan_outside_the_limits_is_refused_before_anything_moves(host):
    with client(host[1]) as robot:
        before = robot.state().executions
        outside = Plan(
            positions_m=np.array([[0.45, 0.0, 0.3], [0.45, 0.0, 0.5]]), gripper=np.zeros(2), index=np.arange(2)
        )
        with pytest.raises(RequestRefusedError, match="outside the workspace") as info:
            robot.execute(outside)
        assert info.value.field == "plan.positions_m[1]" and info.value.code == "limit"
        in_post = Plan(positions_m=np.array([[0.64, 0.3, 0.2]]), gripper=np.zeros(1), index=np.arange(1))
        with pytest.raises(RequestRefusedError, match="forbidden zone 'post'"):
            robot.execute(in_post)
        fast = ZenohRobot(connect=(endpoint(host[1]),), speed_mps=2.0)
        with fast:
            with pytest.raises(RequestRefusedError, match="above the host's limit") as info:
                fast.execute(SHORT_PLAN)
            assert info.value.field == "speed_mps"
        assert robot.state().executions == before


def test_an_execute_from_a_client_without_a_liveliness_token_is_refused(host, session):
    msg = wire.pack("execute", client_id="no-token", plan=wire.plan_to_wire(SHORT_PLAN))
    err = ask(session, "execute", msg)
    assert isinstance(err, wire.ErrorReply) and err.code == "state" and err.field == "client_id"
    assert "liveliness token" in err.message


class RecordingSim(SimBackend):
    """The sim backend, recording every plan that reaches it (the fuzzer must not get one through)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.plans: list[Plan] = []

    def execute(self, plan, **kwargs):
        self.plans.append(plan)
        return super().execute(plan, **kwargs)


def test_two_thousand_hostile_requests_each_get_their_reply_and_only_legitimate_plans_move():
    port = free_port()
    base = host_config(port)
    cfg = base.model_copy(
        update={
            "limits": base.limits.model_copy(update={"forbidden_zones": (POST,)}),
            # paced like a real arm, so that the fuzzer's stops land while its legitimate motions move
            "backend": base.backend.model_copy(update={"pace_real_time": True}),
        }
    )
    backend = RecordingSim(cfg.backend)
    with RobotHost(cfg, backend=backend) as h:
        s = open_session(ZenohSettings(connect=(endpoint(port),)))
        try:
            report = fuzz_host(
                s, "sim", cfg.limits, seed=1, n=2000, motion_plan=LONG_PLAN, home_m=h._home_m, moving_every=500
            )
        finally:
            s.close()
    assert report.examples == [] and report.ok, report.as_dict()
    # four motion episodes: busy refusals, hostile stops that stop nothing, then a stop that finds the motion
    assert report.motions == 4 and report.stopped_motions == 4
    for family in (
        "hostile-stop",
        "idle-stop",
        "hostile-stop-while-moving",
        "second-execute-while-moving",
        "second-home-while-moving",
    ):
        assert report.families[family] > 0, family
    assert report.sent >= 2000 and report.as_expected == report.sent
    # the only plans that reached the arm are the legitimate ones
    assert len(backend.plans) == 4 and all(
        p.positions_m.tobytes() == LONG_PLAN.positions_m.tobytes() for p in backend.plans
    )


# one command at a time, and faults ---
def _execute_in_thread(robot: ZenohRobot, plan: Plan) -> tuple[threading.Thread, dict]:
    out: dict = {}

    def run() -> None:
        t0 = time.monotonic()
        try:
            out["result"] = robot.execute(plan)
        except Exception as exc:
            out["error"] = exc
        out["s"] = time.monotonic() - t0

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th, out


def test_a_second_execute_while_moving_is_refused(paced):
    _, port = paced
    with client(port) as a, client(port) as b:
        a.reset(seed=0)
        th, out = _execute_in_thread(a, LONG_PLAN)
        wait_for(lambda: b.state().busy, 20, "the first execute starting")
        with pytest.raises(RobotBusyError, match="busy with a execute"):
            b.execute(SHORT_PLAN)
        with pytest.raises(RobotBusyError):
            b.home()
        assert b.state().client_id == a.client_id
        th.join(timeout=60)
        assert "result" in out, out
        assert len(out["result"]) == len(LONG_PLAN) and out["s"] >= out["result"].duration_s  # paced to real time
        b.reset(seed=0)
        assert len(b.execute(SHORT_PLAN)) == 1  # free again


_CHILD = """
import sys
import numpy as np
from view_core.model import Plan
from viewil_robot import ZenohRobot
plan = Plan(positions_m=np.array({positions}), gripper=np.zeros({n}), index=np.arange({n}))
robot = ZenohRobot(connect=(sys.argv[1],))
robot.connect()
robot.reset(seed=0)
print(robot.client_id, flush=True)
robot.execute(plan)
print("finished", flush=True)
"""


@contextmanager
def child_client(port: int) -> Iterator[tuple[subprocess.Popen, str]]:
    code = _CHILD.format(positions=LONG_PLAN.positions_m.tolist(), n=len(LONG_PLAN))
    proc = subprocess.Popen(
        [sys.executable, "-c", code, endpoint(port)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
    )
    try:
        assert proc.stdout is not None
        client_id = proc.stdout.readline().strip()
        assert client_id.startswith("client-"), client_id
        yield proc, client_id
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()


@pytest.mark.parametrize("how", ["killed", "frozen"])
def test_a_client_lost_mid_execute_stops_the_motion_and_the_host_serves_the_next(paced, how):
    _, port = paced
    with client(port) as watcher:
        aborts = watcher.state().aborts
        with child_client(port) as (proc, client_id):
            wait_for(lambda: watcher.state().client_id == client_id, 20, "the child's execute starting")
            os.kill(proc.pid, signal.SIGKILL if how == "killed" else signal.SIGSTOP)
            # killed: the socket closes at once; frozen: the 1 s link lease runs out first. The plan alone takes ~7 s
            took = wait_for(lambda: not watcher.state().busy, 6.0, "the host stopping the motion")
            st = watcher.state()
            assert st.aborts == aborts + 1 and client_id in (st.last_abort or "") and "vanished" in st.last_abort
            assert took < 4.0, f"stopped {took:.1f} s after the client was {how}"
        watcher.reset(seed=0)
        assert len(watcher.execute(SHORT_PLAN)) == 1


def test_a_host_killed_mid_execute_fails_the_client_at_once_not_at_its_timeout(tmp_path):
    with host_process(tmp_path, pace=True) as (proc, port), client(port, execute_timeout_s=120.0) as robot:
        robot.reset(seed=0)
        th, out = _execute_in_thread(robot, LONG_PLAN)
        with client(port) as watcher:
            wait_for(lambda: watcher.state().busy, 20, "the execute starting")
        t0 = time.monotonic()
        proc.kill()
        th.join(timeout=30)
        took = time.monotonic() - t0
        assert not th.is_alive(), "the client hung after its host died"
        assert isinstance(out.get("error"), RobotHostLostError), out
        assert took < 5.0, f"the client noticed {took:.1f} s after the host died (lease 1 s; timeout 120 s)"


def test_connect_without_a_host_fails_within_its_timeout():
    robot = client(free_port(), connect_timeout_s=1.0)
    t0 = time.monotonic()
    with pytest.raises(RobotHostUnreachableError, match="no robot host answered"):
        robot.connect()
    assert time.monotonic() - t0 < 4.0
    robot.close()


def test_a_person_reset_waits_for_reset_done(tmp_path):
    with host_process(tmp_path, reset="person") as (_, port), client(port) as robot, client(port) as phone:
        done: dict = {}
        scene = Scene(object_position_m=np.array([0.5, 0.1, 0.05]))
        th = threading.Thread(target=lambda: done.update(ok=robot.reset(seed=0, scene=scene) is None), daemon=True)
        th.start()
        wait_for(lambda: phone.state().waiting_for_reset, 20, "the host waiting for a person")
        assert th.is_alive()
        session = phone._session
        assert session is not None
        replies = list(session.get(key("sim", "reset-done"), payload=wire.pack("reset-done", who="phone"), timeout=5))
        assert isinstance(wire.decode_reply(replies[0].ok.payload.to_bytes(), "reset-done"), wire.DoneReply)
        th.join(timeout=20)
        assert done == {"ok": True}
        r = robot.execute(SHORT_PLAN)
        np.testing.assert_allclose(r.object_start_m[:2], [0.5, 0.1], atol=0.01)  # the scene the reset asked for


# configuration and the command line ---
def test_a_sim_robot_faster_than_the_limits_is_refused_at_start():
    cfg = host_config(free_port())
    fast = cfg.model_copy(update={"backend": cfg.backend.model_copy(update={"robot_params": {"speed_mps": 0.9}})})
    with pytest.raises(ConfigError, match="above limits.max_tcp_speed_mps"):
        make_backend(fast)


def test_the_robot_host_command_parses_its_arguments():
    import argparse

    parser = argparse.ArgumentParser(prog="viewil")
    add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["robot-host", "--config", "host.toml"])
    assert args.config == "host.toml" and callable(args.func)


def test_the_host_module_reports_a_bad_config_in_one_line(tmp_path):
    path = tmp_path / "host.toml"
    path.write_text('name = "sim"\n')
    run = subprocess.run(
        [sys.executable, "-m", "viewil_robot.host", "--config", str(path)], capture_output=True, text=True, timeout=60
    )
    assert run.returncode == 2 and "limits" in run.stderr and "Traceback" not in run.stderr
