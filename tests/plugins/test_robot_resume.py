"""Resumable real-robot runs, Ctrl-C, and the person-reset prompt, over real zenoh on loopback with the sim backend.

A learn trial interrupted after a few rollouts and resumed from its run directory gives the uninterrupted trial's
result exactly, and the host executes only the rollouts the log did not hold. Ctrl-C (SIGINT to the main thread)
during an execute stops the arm before ``KeyboardInterrupt`` reaches the caller. A person-mode reset prints what to
set up and is confirmed by Enter at the host's terminal (a pipe here). One learner per run directory: a second one,
in another process, is refused naming the lock file and the holder; a lock whose holder died is taken over.
"""

from __future__ import annotations

import io
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from viewil_robot import RobotHost, ZenohRobot, load_host_config
from viewil_robot.errors import RunLockedError, RunLogError
from viewil_robot.runlog import LOCK_NAME, RolloutLog
from viewil_sim import PandaWorld

from view_core.config import LearnConfig
from view_core.demo_record import HumanDemo
from view_core.learn import run_trial
from view_core.model import Plan, Scene, SceneObject

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "robot" / "host-sim.toml"
#: ~7 s of simulated motion (four crossings of the workspace)
LONG_PLAN = Plan(
    positions_m=np.array([[0.35, 0.28, 0.35], [0.62, -0.28, 0.35], [0.35, 0.28, 0.35], [0.62, -0.28, 0.35]]),
    gripper=np.zeros(4),
    index=np.arange(4),
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def make_host(*, pace: bool = False, reset: dict | None = None, **kw) -> tuple[RobotHost, int]:
    port = free_port()
    values = load_host_config(EXAMPLE).model_dump()
    values["zenoh"]["listen"] = [f"tcp/127.0.0.1:{port}"]
    values["backend"]["pace_real_time"] = pace
    if reset is not None:
        values["reset"] = reset
    from viewil_robot.config import HostConfig

    return RobotHost(HostConfig.model_validate(values), **kw), port


@pytest.fixture(scope="module")
def host() -> Iterator[tuple[RobotHost, int]]:
    h, port = make_host()
    with h:
        yield h, port


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    return PandaWorld().record_human(
        HumanDemo(task="pick", width_px=320, height_px=240), tmp_path_factory.mktemp("video") / "pick"
    )


def _comparable(result) -> dict:
    out = result.to_dict()
    out.pop("wall_s")
    for rec in out["log"]:
        rec.pop("wall_s")
    return out


class Interrupt(KeyboardInterrupt):
    """What Ctrl-C raises, raised by the test after a given rollout."""


def test_an_interrupted_run_resumes_where_it_stopped_with_the_same_result(host, recording, tmp_path):
    h, port = host
    config = LearnConfig(
        task="pick",
        prior="video-truth",
        video=str(recording),
        explorer="view",
        noise_model="gaussian",
        noise_std_m=0.15,
        object_noise_std_m=0.0,
        reward_unit="m",
        budget=12,
    )
    endpoint = (f"tcp/127.0.0.1:{port}",)
    with ZenohRobot(connect=endpoint) as robot:
        whole = run_trial(config, 3, robot=robot)
    assert whole.rollouts > 4

    run_dir = tmp_path / "run"

    def stop_after_three(rec) -> None:
        if rec.index == 2:
            raise Interrupt

    with ZenohRobot(connect=endpoint, run_dir=str(run_dir)) as robot, pytest.raises(Interrupt):
        run_trial(config, 3, robot=robot, on_rollout=stop_after_three)
    # without --resume, a run directory with rollouts is not reused
    with pytest.raises(RunLogError, match="--resume"), ZenohRobot(connect=endpoint, run_dir=str(run_dir)) as robot:
        pass
    # another seed asks for another plan than the log's first: refused before anything moves
    before = h._executions
    with ZenohRobot(connect=endpoint, run_dir=str(run_dir), resume=True) as robot, pytest.raises(RunLogError):
        run_trial(config, 4, robot=robot)
    assert h._executions == before

    with ZenohRobot(connect=endpoint, run_dir=str(run_dir), resume=True) as robot:
        resumed = run_trial(config, 3, robot=robot)
    assert _comparable(resumed) == _comparable(whole)
    assert h._executions - before == whole.rollouts - 3  # the three logged rollouts did not move the arm
    # and a finished run resumed again replays everything, moving nothing
    with ZenohRobot(connect=endpoint, run_dir=str(run_dir), resume=True) as robot:
        again = run_trial(config, 3, robot=robot)
    assert _comparable(again) == _comparable(whole) and h._executions - before == whole.rollouts - 3


@pytest.fixture
def default_ctrl_c():
    """Python's own SIGINT handler, as a command-line process has it: a test run started in the background by a
    shell without job control (``cmd &``) inherits SIGINT ignored, and the test's Ctrl-C would never arrive."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_ctrl_c_during_an_execute_stops_the_arm_first(default_ctrl_c):
    h, port = make_host(pace=True)
    with h, ZenohRobot(connect=(f"tcp/127.0.0.1:{port}",)) as robot:
        robot.reset(seed=0)
        main = threading.main_thread().ident
        assert main == threading.get_ident()

        def interrupt() -> None:
            while not h._command:
                time.sleep(0.01)
            time.sleep(0.3)
            signal.pthread_kill(main, signal.SIGINT)

        threading.Thread(target=interrupt, daemon=True).start()
        t0 = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            robot.execute(LONG_PLAN)
        assert time.monotonic() - t0 < 3.0  # the stop was confirmed; the plan alone takes ~7 s
        while robot.state().busy:  # the simulated arm goes home after a stop
            assert time.monotonic() - t0 < 5.0
            time.sleep(0.02)
        assert "asked to stop" in (robot.state().last_abort or "")


def test_a_person_reset_prompts_at_the_host_and_enter_confirms_it(caplog):
    read_fd, write_fd = os.pipe()
    prompt_in, out = os.fdopen(read_fd, "r"), io.StringIO()
    reset = {"mode": "person", "instructions": "put the red cube on the cross"}
    h, port = make_host(reset=reset, prompt_in=prompt_in, prompt_out=out)
    with h, ZenohRobot(connect=(f"tcp/127.0.0.1:{port}",)) as robot, caplog.at_level(logging.WARNING):
        done = threading.Event()
        box = SceneObject(
            name="blue-box",
            shape="box",
            size_m=(0.04, 0.05, 0.06),
            rgba=(0.1, 0.2, 0.8, 1.0),
            position_m=np.array([0.42, -0.1, 0.03]),
            yaw_rad=np.pi / 2,
        )
        scene = Scene(object_position_m=np.array([0.5, 0.05, 0.02]), object_yaw_rad=0.0, others=(box,))
        th = threading.Thread(target=lambda: (robot.reset(seed=1, scene=scene), done.set()), daemon=True)
        th.start()
        t0 = time.monotonic()
        while not robot.state().waiting_for_reset:
            assert time.monotonic() - t0 < 10
            time.sleep(0.02)
        assert not done.is_set()
        text = out.getvalue()
        assert "put the red cube on the cross" in text and "x 0.500 y 0.050 z 0.020" in text
        # the recording's other objects are set up too: the robot camera sees them
        assert "and the other 1 as recorded:" in text
        assert "blue-box (distractor, box 0.040 x 0.050 x 0.060 m) at x 0.420 y -0.100 z 0.030 m, yaw 90 deg" in text
        assert "press Enter here" in text
        os.write(write_fd, b"\n")
        th.join(10)
        assert done.is_set()
    os.close(write_fd)  # the prompt thread reads the end of the pipe and ends
    for th in threading.enumerate():
        if th.name.endswith("-prompt"):
            th.join(5)
    prompt_in.close()
    assert any("waiting for a person" in r.getMessage() for r in caplog.records)  # the learn side shows it


# one learner per run directory ---
_HOLDER = """
import sys
from viewil_robot.runlog import RolloutLog
log = RolloutLog(sys.argv[1], resume=True, robot_name="sim")
print("holding", flush=True)
sys.stdin.readline()  # until the test says so (or kills it)
log.close()
print("released", flush=True)
"""


@contextmanager
def holder_process(run_dir: Path) -> Iterator[subprocess.Popen]:
    """Another process holding ``run_dir``'s lock (a learner that is running)."""
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(run_dir)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.strip() == "holding", (line, proc.stderr.read() if proc.poll() is not None else "")
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        for stream in (proc.stdin, proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()


def test_a_second_learner_on_a_run_directory_is_refused_with_the_holder(tmp_path):
    run_dir = tmp_path / "run"
    with holder_process(run_dir) as proc:
        for resume in (False, True):
            with pytest.raises(RunLockedError, match="another learner is using this run directory") as err:
                RolloutLog(run_dir, resume=resume, robot_name="sim")
            text = str(err.value)
            assert str(run_dir / LOCK_NAME) in text and f"pid {proc.pid}" in text and socket.gethostname() in text
            assert err.value.holder["pid"] == proc.pid and err.value.lock_path == str(run_dir / LOCK_NAME)
        # through the robot plugin: refused in connect(), before any host is reached (none runs here)
        robot = ZenohRobot(connect=(f"tcp/127.0.0.1:{free_port()}",), run_dir=str(run_dir), connect_timeout_s=30.0)
        t0 = time.monotonic()
        with pytest.raises(RunLockedError, match=f"pid {proc.pid}"):
            robot.connect()
        assert time.monotonic() - t0 < 5.0  # not after the 30 s connect timeout
        robot.close()
        # a clean release clears the record: the next learner takes the lock without a stale warning
        assert proc.stdin is not None
        proc.stdin.write("\n")
        proc.stdin.flush()
        assert proc.stdout is not None and proc.stdout.readline().strip() == "released"
    assert (run_dir / LOCK_NAME).read_text() == ""
    RolloutLog(run_dir, resume=True, robot_name="sim").close()


def test_viewil_learn_refuses_a_second_learner_on_the_run_directory(tmp_path):
    run_dir = tmp_path / "run"
    client = EXAMPLE.parent / "client.toml"
    with holder_process(run_dir) as proc:
        run = subprocess.run(
            [str(Path(sys.executable).parent / "viewil"), "learn", "--task", "pick", "--robot", "ur10-zenoh"]
            + ["--robot-config", str(client), "--run-dir", str(run_dir), "--resume"],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.poll() is None  # the first learner is untouched
    assert run.returncode != 0 and "Traceback" not in run.stderr, run.stderr
    assert "another learner is using this run directory" in run.stderr and f"pid {proc.pid}" in run.stderr
    assert str(run_dir / LOCK_NAME) in run.stderr


def test_a_lock_whose_holder_died_is_taken_over_with_a_warning(tmp_path, caplog):
    run_dir = tmp_path / "run"
    with holder_process(run_dir) as proc:
        proc.send_signal(signal.SIGKILL)  # a learner killed outright: the OS drops its lock, its record stays
        proc.wait()
    assert f'"pid": {proc.pid}' in (run_dir / LOCK_NAME).read_text()
    with caplog.at_level(logging.WARNING, logger="viewil_robot.runlog"):
        log = RolloutLog(run_dir, resume=True, robot_name="sim")
    try:
        assert any(
            "taking over the stale lock" in r.getMessage() and f"pid {proc.pid}" in r.getMessage()
            for r in caplog.records
        )
        assert json.loads((run_dir / LOCK_NAME).read_text())["pid"] == os.getpid()
        # and it is held again: a second learner (here, in this process: a lock is per open file) is refused
        with pytest.raises(RunLockedError, match=f"pid {os.getpid()}"):
            RolloutLog(run_dir, resume=True, robot_name="sim")
    finally:
        log.close()


def test_a_stale_lock_from_another_host_is_refused(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / LOCK_NAME).write_text(json.dumps({"pid": 4242, "host": "other-machine"}) + "\n")
    with pytest.raises(RunLockedError, match="host 'other-machine'.*delete the lock file"):
        RolloutLog(run_dir, resume=True, robot_name="sim")
    assert not (run_dir / "rollouts.sqlite").exists()  # nothing was opened
