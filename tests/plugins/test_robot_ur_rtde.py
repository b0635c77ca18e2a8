"""The ``ur-rtde`` backend against recording fakes of ur_rtde's two interfaces and a fake Robotiq URCap socket server
(the only fakes in the robot tests: no arm or URSim runs here), alone and behind a real host over zenoh on loopback.

The fake control interface runs a moveL path one row per ``STEP_S`` of wall time (``getAsyncOperationProgress``
gives the row being run, -1 once done), or never finishes (``stuck``), and can trip a protective stop at a row.
"""

from __future__ import annotations

import socket
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from viewil_robot import MotionAbortedError, RequestRefusedError, RobotHost, ZenohRobot, load_host_config
from viewil_robot.backend import StopSignal
from viewil_robot.config import HostConfig, UrRtdeBackendConfig
from viewil_robot.errors import LimitError, RobotFaultError
from viewil_robot.ur_rtde_backend import INSTALL_HINT, RobotiqGripper, UrRtdeBackend, blend_radii, pieces

from view_core.errors import ConfigError
from view_core.model import Plan

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "robot" / "host-sim.toml"
STEP_S = 0.05
ROT = (3.14159, 0.0, 0.0)
HOME = (0.45, 0.0, 0.30)


class FakeArm:
    """What the two fake interfaces share: the TCP, the motion in progress, the safety flags."""

    def __init__(self) -> None:
        self.tcp = [*HOME, *ROT]
        self.path: list[list[float]] | None = None
        self.start = list(self.tcp)
        self.t_start = 0.0
        self.stuck = False
        self.protective_at_row: int | None = None
        self.protective = False
        self.lock = threading.Lock()

    def progress(self) -> int:
        """The row being run (the arm moves in a straight line from the previous row to it), -1 when done."""
        with self.lock:
            if self.path is None:
                return -1
            t = 0.0 if self.stuck else (time.monotonic() - self.t_start) / STEP_S
            row = min(int(t), len(self.path))
            if self.protective_at_row is not None and row >= self.protective_at_row:
                self.protective = True
                self.path = None
                return -1
            if row >= len(self.path):
                self.tcp = list(self.path[-1][:6])
                self.path = None
                return -1
            a = np.array(self.start[:3] if row == 0 else self.path[row - 1][:3])
            b = np.array(self.path[row][:3])
            self.tcp = [*(a + (t - row) * (b - a)), *self.path[row][3:6]]
            return row


class FakeControl:
    """Records every call; runs paths on the FakeArm."""

    def __init__(self, arm: FakeArm) -> None:
        self.arm = arm
        self.calls: list[tuple[str, Any]] = []
        self.kicks = 0

    def setWatchdog(self, min_hz: float) -> None:
        self.calls.append(("setWatchdog", min_hz))

    def kickWatchdog(self) -> None:
        self.kicks += 1

    def moveL(self, path: list[list[float]], asynchronous: bool) -> bool:
        self.calls.append(("moveL", [list(r) for r in path]))
        assert asynchronous
        with self.arm.lock:
            self.arm.path, self.arm.t_start = [list(r) for r in path], time.monotonic()
            self.arm.start = list(self.arm.tcp)
        return True

    def stopL(self, decel: float) -> None:
        self.calls.append(("stopL", decel))
        with self.arm.lock:
            self.arm.path = None

    def getAsyncOperationProgress(self) -> int:
        return self.arm.progress()

    def isProgramRunning(self) -> bool:
        return True

    def stopScript(self) -> None:
        self.calls.append(("stopScript", None))

    def disconnect(self) -> None:
        self.calls.append(("disconnect", None))

    def names(self) -> list[str]:
        return [c[0] for c in self.calls]


class FakeReceive:
    def __init__(self, arm: FakeArm) -> None:
        self.arm = arm

    def getActualTCPPose(self) -> list[float]:
        return list(self.arm.tcp)

    def isProtectiveStopped(self) -> bool:
        return self.arm.protective

    def isEmergencyStopped(self) -> bool:
        return False

    def getSafetyMode(self) -> int:
        return 3 if self.arm.protective else 1

    def disconnect(self) -> None:
        pass


class FakeGripperServer:
    """The Robotiq URCap's socket protocol on a free loopback port; an object is found when closing past 100."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(4)
        self.port = int(self.sock.getsockname()[1])
        self.lines: list[str] = []
        self.vars = {"ACT": 0, "STA": 0, "POS": 0, "PRE": 0, "OBJ": 3, "GTO": 0, "SPE": 0, "FOR": 0}
        self._moving = 0
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            threading.Thread(target=self._talk, args=(conn,), daemon=True).start()

    def _talk(self, conn: socket.socket) -> None:
        buf = b""
        with conn:
            while True:
                data = conn.recv(1024)
                if not data:
                    return
                buf += data
                while b"\n" in buf:
                    line, _, buf = buf.partition(b"\n")
                    conn.sendall((self._answer(line.decode().strip()) + "\n").encode())

    def _answer(self, line: str) -> str:
        self.lines.append(line)
        words = line.split()
        if words[0] == "SET":
            for var, value in zip(words[1::2], words[2::2], strict=True):
                self.vars[var] = int(value)
            if "ACT" in words:
                self.vars["STA"] = 3 if self.vars["ACT"] == 1 else 0
            if "GTO" in words and self.vars["GTO"] == 1:
                self.vars["PRE"] = self.vars["POS"]
                self._moving = 2
            return "ack"
        var = words[1]
        if var == "OBJ":
            if self._moving:
                self._moving -= 1
                return "OBJ 0"
            return f"OBJ {2 if self.vars['PRE'] > 100 else 3}"
        return f"{var} {self.vars[var]}"

    def close(self) -> None:
        self.sock.close()


def ur_config(**over: Any) -> UrRtdeBackendConfig:
    values = {
        "kind": "ur-rtde",
        "robot_ip": "127.0.0.1",
        "home_position_m": HOME,
        "tool_rotvec_rad": ROT,
        "workspace_lower_m": (0.30, -0.32, 0.01),
        "workspace_upper_m": (0.68, 0.32, 0.40),
        "blend_m": 0.02,
        "poll_s": 0.005,
        **over,
    }
    return UrRtdeBackendConfig.model_validate(values)


@pytest.fixture
def rig() -> Iterator[tuple[UrRtdeBackend, FakeArm, FakeControl, FakeGripperServer]]:
    arm, server = FakeArm(), FakeGripperServer()
    control = FakeControl(arm)
    config = ur_config(gripper_port=server.port)
    backend = UrRtdeBackend(
        config,
        control_factory=lambda ip, hz: control,
        receive_factory=lambda ip, hz: FakeReceive(arm),
        gripper_factory=lambda c: RobotiqGripper("127.0.0.1", c.gripper_port, timeout_s=2.0),
    )
    backend.connect()
    try:
        yield backend, arm, control, server
    finally:
        backend.close()
        server.close()


PICK = Plan(
    positions_m=np.array([[0.45, 0.0, 0.2], [0.45, 0.0, 0.05], [0.45, 0.0, 0.2], [0.55, 0.1, 0.2]]),
    gripper=np.array([0.0, 1.0, 1.0, 0.0]),
    index=np.arange(4),
)


def test_a_plan_runs_as_blended_movel_pieces_cut_where_the_gripper_acts(rig):
    backend, _, control, server = rig
    assert ("setWatchdog", 10.0) in control.calls and control.kicks > 0
    result = backend.execute(
        PICK, render=False, waypoint_frames=False, speed_mps=0.25, accel_mps2=0.8, stop=StopSignal()
    )
    moves = [c[1] for c in control.calls if c[0] == "moveL"]
    # row 1 closes the gripper, row 3 opens it: pieces [0, 1], [2, 3]
    assert [len(m) for m in moves] == [2, 2]
    for m in moves:
        for row in m:
            assert row[3:6] == list(ROT) and row[6] == 0.25 and row[7] == 0.8
        assert m[-1][8] == 0.0  # the arm stops where the gripper acts
    assert moves[0][0][8] == pytest.approx(0.02)  # the configured blend, below half the 0.15 m moves
    assert "SET POS 255 SPE 255 FOR 100 GTO 1" in server.lines and "SET POS 0 SPE 255 FOR 100 GTO 1" in server.lines
    # a passed row's pose is sampled within one poll (5 ms of a 50 ms move here) of passing it, as on the arm
    np.testing.assert_allclose(result.ee_positions_m, PICK.positions_m, atol=0.02)
    assert result.holding.tolist() == [False, True, True, False]  # the gripper's own object detection
    assert result.fingers_blocked.tolist() == result.holding.tolist()
    assert result.info["object_measured"] is False


def test_blends_are_capped_below_half_of_each_move():
    pts = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.2, 0, 0]])
    np.testing.assert_allclose(blend_radii(pts, 0.05), [0.0045, 0.0045, 0.0])
    assert pieces(np.array([0.0, 0.0, 1.0, 1.0]), start_closed=False) == [(0, 3), (3, 4)]


def test_a_stop_signal_mid_motion_calls_stopl_and_aborts(rig):
    backend, arm, control, _ = rig
    arm.stuck = True
    stop = StopSignal()
    threading.Timer(0.1, lambda: stop.set("aborted", "client c vanished")).start()
    with pytest.raises(MotionAbortedError, match="vanished"):
        backend.execute(PICK, render=False, waypoint_frames=False, speed_mps=0.2, accel_mps2=0.5, stop=stop)
    assert "stopL" in control.names()


def test_a_protective_stop_is_reported_and_blocks_the_next_plan(rig):
    backend, arm, control, _ = rig
    arm.protective_at_row = 1
    with pytest.raises(MotionAbortedError, match="protective stop") as err:
        backend.execute(PICK, render=False, waypoint_frames=False, speed_mps=0.2, accel_mps2=0.5, stop=StopSignal())
    assert err.value.code == "fault"
    st = backend.state()
    assert "protective_stop" in st.faults and st.safety_mode == "protective_stop"
    moves = control.names().count("moveL")
    with pytest.raises(MotionAbortedError, match="protective_stop"):
        backend.execute(PICK, render=False, waypoint_frames=False, speed_mps=0.2, accel_mps2=0.5, stop=StopSignal())
    assert control.names().count("moveL") == moves  # nothing was sent to the arm


def test_frames_are_refused_without_a_camera(rig):
    backend, _, control, _ = rig
    with pytest.raises(LimitError, match="no camera \\(no \\[camera\\] in its config\\)") as err:
        backend.execute(PICK, render=False, waypoint_frames=True, speed_mps=0.2, accel_mps2=0.5, stop=StopSignal())
    assert err.value.field == "waypoint_frames"
    assert "moveL" not in control.names()


def test_without_ur_rtde_the_backend_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "rtde_control", None)
    with pytest.raises(ConfigError, match="pip install 'viewil\\[ur\\]'") as err:
        UrRtdeBackend(ur_config()).connect()
    assert INSTALL_HINT in str(err.value)


# behind a host, over zenoh ---
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def served(rig) -> Iterator[tuple[FakeArm, FakeControl, int]]:
    backend, arm, control, _ = rig
    port = free_port()
    base = load_host_config(EXAMPLE)
    values = base.model_dump()
    values["zenoh"]["listen"] = [f"tcp/127.0.0.1:{port}"]
    values["backend"] = backend.config.model_dump()
    values["reset"] = {"mode": "person", "prompt": False}
    values["limits"]["max_plan_duration_s"] = 2.0
    with RobotHost(HostConfig.model_validate(values), backend=backend):
        yield arm, control, port


def test_limits_are_applied_before_movel(served):
    _, control, port = served
    with ZenohRobot(connect=(f"tcp/127.0.0.1:{port}",)) as robot:
        outside = Plan(positions_m=np.array([[0.45, 0.0, 0.6]]), gripper=np.zeros(1), index=np.arange(1))
        with pytest.raises(RequestRefusedError, match="outside the workspace"):
            robot.execute(outside)
        table = Plan(positions_m=np.array([[0.45, 0.0, 0.004]]), gripper=np.zeros(1), index=np.arange(1))
        with pytest.raises(RequestRefusedError):
            robot.execute(table)
        assert "moveL" not in control.names()
        fast = ZenohRobot(connect=(f"tcp/127.0.0.1:{port}",), speed_mps=2.0)
        with fast, pytest.raises(RequestRefusedError, match="speed_mps"):
            fast.execute(PICK)
        assert "moveL" not in control.names()
        robot.execute(PICK)
    rows = [r for c in control.calls if c[0] == "moveL" for r in c[1]]
    # no speed asked: the host's default speed and acceleration (host-sim.toml) reach moveL
    assert {r[6] for r in rows} == {0.4} and {r[7] for r in rows} == {1.0}


def test_stopl_on_a_stop_request_a_timeout_and_a_lost_client(served):
    arm, control, port = served
    arm.stuck = True
    endpoint = (f"tcp/127.0.0.1:{port}",)
    # a plan that runs past max_plan_duration_s (2 s) on the clock
    with ZenohRobot(connect=endpoint) as robot:
        t0 = time.monotonic()
        with pytest.raises(MotionAbortedError, match="max_plan_duration_s"):
            robot.execute(PICK)
        assert time.monotonic() - t0 < 4.0
    # the host's watchdog calls stopL, and the motion loop once more on seeing the stop (stopL is idempotent)
    names = control.names()
    assert "stopL" in names[names.index("moveL") :]
    # another client asks to stop the running motion
    stops = control.names().count("stopL")
    with ZenohRobot(connect=endpoint) as robot, ZenohRobot(connect=endpoint) as other:
        out: dict[str, Any] = {}
        th = threading.Thread(target=lambda: _catch(out, robot.execute, PICK), daemon=True)
        th.start()
        _wait(lambda: other.state().busy)
        other._request("stop", {"client_id": other.client_id}, timeout_s=2.0)
        th.join(5)
        assert isinstance(out.get("error"), MotionAbortedError) and "asked to stop" in str(out["error"])
    assert control.names().count("stopL") > stops
    # the commanding client's liveliness token goes mid-motion
    stops = control.names().count("stopL")
    with ZenohRobot(connect=endpoint) as watcher:
        robot = ZenohRobot(connect=endpoint, execute_timeout_s=3.0)
        robot.connect()
        th = threading.Thread(target=lambda: _catch(out, robot.execute, PICK), daemon=True)
        th.start()
        _wait(lambda: watcher.state().busy)
        robot._declared[0].undeclare()  # the client's token, as when its process dies
        _wait(lambda: not watcher.state().busy)
        assert "vanished" in (watcher.state().last_abort or "")
        th.join(5)
        robot.close()
    assert control.names().count("stopL") > stops


def test_a_protective_stop_reaches_the_client_as_a_fault(served):
    arm, _, port = served
    arm.protective_at_row = 1
    with ZenohRobot(connect=(f"tcp/127.0.0.1:{port}",)) as robot:
        with pytest.raises(RobotFaultError, match="protective stop"):
            robot.execute(PICK)
        st = robot.state()
        assert "protective_stop" in st.faults and st.safety_mode == "protective_stop"


def _catch(out: dict[str, Any], fn: Any, *args: Any) -> None:
    try:
        out["result"] = fn(*args)
    except Exception as exc:
        out["error"] = exc


def _wait(predicate: Any, timeout_s: float = 10.0) -> None:
    t0 = time.monotonic()
    while not predicate():
        assert time.monotonic() - t0 < timeout_s
        time.sleep(0.02)


def test_the_ur10_example_configs_parse():
    folder = EXAMPLE.parent
    host = load_host_config(folder / "host-ur10.toml")
    assert host.backend.kind == "ur-rtde" and host.reset.mode == "person" and host.access is not None
    assert host.zenoh.tls is not None and Path(host.zenoh.tls.root_ca_certificate).is_absolute()
    # the camera's extrinsics file is taken relative to the config's folder, read when the camera opens
    assert host.camera is not None and host.camera.extrinsics_file == str(folder / "calibration" / "recording.json")
    assert host.camera.playback is None and host.camera.hole_filling == "farthest"
    from viewil_robot.config import load_client_config

    for who in ("operator", "observer"):
        client = load_client_config(folder / f"client-{who}.toml")
        assert client.zenoh.auth is not None and client.zenoh.auth.user == who
