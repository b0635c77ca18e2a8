"""The ``ur-rtde`` backend: a Universal Robots arm through ur_rtde, a Robotiq gripper through its URCap socket.

``pip install 'viewil[ur]'`` (ur_rtde is imported when the backend connects, not before). The host has already
checked every plan against its limits; this backend runs it as follows:

- the plan is cut where the gripper command changes: each piece is one ``moveL(path, asynchronous=True)`` with rows
  ``[x, y, z, rx, ry, rz, speed, accel, blend]`` (the fixed tool orientation ``tool_rotvec_rad``; the limits'
  speed and acceleration; ``blend_m``, capped below half of each neighbouring move, and 0 at the piece's end, where
  the arm stops and the gripper acts);
- while a piece runs, every ``poll_s``: the ur_rtde watchdog is kicked, the StopSignal is checked (the client
  vanished, asked to stop, or the plan ran past its time: ``stopL``), the receive interface's protective and
  emergency stop are read (``MotionAbortedError`` code "fault"), and ``getAsyncOperationProgress`` (the index of
  the path row being run) dates the arrival at each waypoint, where the TCP pose is sampled;
- ``setWatchdog(watchdog_min_hz)`` is armed at connect and a keep-alive thread kicks it for the backend's life, so a
  host process that dies or freezes stops the arm within ``1 / watchdog_min_hz`` s.

Every call into the RTDE control interface holds one lock, so ``stop`` (from the host's other threads) and the
motion loop never interleave inside ur_rtde.

The camera (``[camera]`` in the host's config, ``viewil_robot.realsense_camera``; ``pip install 'viewil[realsense]'``):
a RealSense streaming colour and depth, depth aligned to colour and hole-filled, the colour stream's intrinsics and
the configured camera-to-base extrinsics (``camera``, what the host tells its clients). An execution that asks for
``waypoint_frames`` (True: every row; or the rows listed) gets in ``view_rows`` / ``waypoint_rgb`` /
``waypoint_depth_m`` the first frameset after the arm's arrival at each of those rows (after the gripper's action at
a row where it acts; where it closes, after the grasp check's lift of ``grasp_check_m``, as in the sim), as the sim
backend fills them; with ``render``, ``frames`` is a video of the execution at the
camera's ``video_hz``. The camera is checked before the plan (a failing one: nothing moves, code "fault") and
watched while the arm moves: a camera that stops delivering frames, or a view that does not come within the
camera's ``frame_timeout_s``, stops the arm (stopL) and aborts the plan with code "fault". Without a ``[camera]``
the backend refuses ``render`` and ``waypoint_frames``.

What the backend does not measure: the object. ``holding`` and ``fingers_blocked`` are the gripper's own object
detection (Robotiq ``OBJ`` 1 or 2), while the object fields of the result carry the TCP track
(``info["object_measured"] = False``), placeholders that a camera observer (``--observer camera``, on the views
above) replaces. ``reset`` only homes the arm (a person sets the scene: the host's ``reset.mode = "person"``).

``RobotiqGripper`` speaks the URCap's ASCII protocol on port 63352: ``SET VAR VALUE [VAR VALUE ...]`` answered
``ack``, ``GET VAR`` answered ``VAR value``; variables ACT (activate), GTO (go to), POS (requested / actual
position 0-255), SPE, FOR, PRE (the position request echoed), OBJ (0 moving, 1 / 2 object found opening / closing,
3 at position, no object), STA (0 reset, 1 activating, 3 active).
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from view_core.errors import ConfigError
from view_core.model import Box, Camera, Plan, RolloutResult, Scene
from viewil_robot.backend import Backend, BackendState, StopSignal
from viewil_robot.config import UrRtdeBackendConfig
from viewil_robot.errors import CameraError, LimitError, MotionAbortedError, WireError
from viewil_robot.realsense_camera import Capture, RealSenseCamera

__all__ = ["UrRtdeBackend", "RobotiqGripper", "SAFETY_MODES", "INSTALL_HINT", "blend_radii", "pieces", "view_rows"]

INSTALL_HINT = "ur_rtde is needed for the ur-rtde backend: pip install 'viewil[ur]'"
#: UR safety modes (RTDEReceiveInterface.getSafetyMode) by number
SAFETY_MODES = {
    1: "normal",
    2: "reduced",
    3: "protective_stop",
    4: "recovery",
    5: "safeguard_stop",
    6: "system_emergency_stop",
    7: "robot_emergency_stop",
    8: "violation",
    9: "fault",
    10: "validate_joint_id",
    11: "undefined",
    12: "automatic_mode_safeguard_stop",
    13: "system_three_position_enabling_stop",
}


class RobotiqGripper:
    """A Robotiq gripper behind its URCap's socket (``host``:``port``); positions 0 (open) to 255 (closed)."""

    def __init__(self, host: str, port: int = 63352, *, timeout_s: float = 5.0) -> None:
        self.host, self.port, self.timeout_s = host, port, timeout_s
        self._sock: socket.socket | None = None
        self._buf = b""
        self._lock = threading.Lock()

    def connect(self) -> None:
        if self._sock is None:
            self._sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)

    def close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()

    def _ask(self, line: str) -> str:
        if self._sock is None:
            raise ConnectionError("RobotiqGripper: not connected; call connect() first")
        with self._lock:
            self._sock.sendall(line.encode("ascii") + b"\n")
            while b"\n" not in self._buf:
                chunk = self._sock.recv(1024)
                if not chunk:
                    raise ConnectionError(f"the gripper at {self.host}:{self.port} closed the connection")
                self._buf += chunk
            reply, _, self._buf = self._buf.partition(b"\n")
        return reply.decode("ascii", "replace").strip()

    def set(self, **values: int) -> None:
        """``SET`` the variables in one command (the URCap applies them together)."""
        cmd = "SET " + " ".join(f"{k} {int(v)}" for k, v in values.items())
        reply = self._ask(cmd)
        if reply != "ack":
            raise ConnectionError(f"the gripper answered {reply!r} to {cmd!r}")

    def get(self, var: str) -> int:
        reply = self._ask(f"GET {var}")
        name, _, value = reply.partition(" ")
        if name != var or not value.strip().lstrip("-").isdigit():
            raise ConnectionError(f"the gripper answered {reply!r} to 'GET {var}'")
        return int(value)

    def _wait(self, done: Callable[[], bool], what: str, poll_s: float = 0.01) -> None:
        deadline = time.monotonic() + self.timeout_s
        while not done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"the gripper did not {what} within {self.timeout_s} s")
            time.sleep(poll_s)

    def activate(self) -> None:
        """Reset and activate, unless already active (STA 3)."""
        if self.get("STA") == 3:
            return
        self.set(ACT=0)
        self._wait(lambda: self.get("STA") == 0, "reset")
        self.set(ACT=1)
        self._wait(lambda: self.get("STA") == 3, "activate")

    def move(self, position: int, *, speed: int, force: int) -> int:
        """Go to ``position`` and wait until it stops; the final OBJ status (1 or 2: it holds an object)."""
        self.set(POS=position, SPE=speed, FOR=force, GTO=1)
        self._wait(lambda: self.get("PRE") == position, "take the position request")
        status = 0

        def stopped() -> bool:
            nonlocal status
            status = self.get("OBJ")
            return status != 0

        self._wait(stopped, f"reach position {position}")
        return status


def blend_radii(points_m: np.ndarray, blend_m: float) -> np.ndarray:
    """(N,) blend radius per row of ``points_m`` (N, 3): ``blend_m`` capped at 0.45 of the shorter neighbouring
    move (ur_rtde refuses blends that overlap), 0 at the last row (the arm stops there).
    """
    n = len(points_m)
    out = np.zeros(n)
    if n < 2 or blend_m <= 0:
        return out
    seg = np.linalg.norm(np.diff(points_m, axis=0), axis=1)
    for i in range(n - 1):
        before = seg[i - 1] if i > 0 else np.inf
        out[i] = min(blend_m, 0.45 * min(before, seg[i]))
    return out


def pieces(gripper: np.ndarray, start_closed: bool) -> list[tuple[int, int]]:
    """Row ranges [a, b) run as one blended path: a piece ends at a row whose gripper command differs from the
    state the gripper is in when the arm gets there (the arm stops, the gripper acts).
    """
    out, a = [], 0
    state = start_closed
    for i, g in enumerate(np.asarray(gripper) >= 0.5):
        if bool(g) != state or i == len(gripper) - 1:
            out.append((a, i + 1))
            a = i + 1
            state = bool(g)
    return out


def view_rows(waypoint_frames: bool | Sequence[int], n: int) -> list[int] | None:
    """The plan rows to view, increasing: None for False, every row for True, else the rows listed (duplicates
    once); WireError naming ``waypoint_frames`` for a row outside [0, n).
    """
    if waypoint_frames is False:
        return None
    if waypoint_frames is True:
        return list(range(n))
    rows = sorted({int(r) for r in waypoint_frames})
    if rows and (rows[0] < 0 or rows[-1] >= n):
        raise WireError(f"rows must lie in [0, {n}) for a plan of {n} waypoints, got {rows}", field="waypoint_frames")
    return rows


def _stack(arrays: list[np.ndarray], empty: tuple[int, ...], dtype: type) -> np.ndarray:
    return np.stack(arrays) if arrays else np.zeros(empty, dtype=dtype)


class UrRtdeBackend(Backend):
    """A UR arm behind the host (``config``: ``UrRtdeBackendConfig``).

    control_factory / receive_factory / gripper_factory: make the two RTDE interfaces (called with the robot's
    address and frequency) and the gripper; by default ur_rtde's ``RTDEControlInterface`` / ``RTDEReceiveInterface``
    and ``RobotiqGripper``. Tests pass recording fakes of the transports here. camera: the scene camera (opened on
    connect, before the arm), or None.
    """

    def __init__(
        self,
        config: UrRtdeBackendConfig,
        *,
        control_factory: Callable[[str, float], Any] | None = None,
        receive_factory: Callable[[str, float], Any] | None = None,
        gripper_factory: Callable[[UrRtdeBackendConfig], RobotiqGripper] | None = None,
        camera: RealSenseCamera | None = None,
    ) -> None:
        self.config = config
        self._camera = camera
        self.name = f"ur-rtde:{config.robot_ip}"
        self._control_factory = control_factory
        self._receive_factory = receive_factory
        self._gripper_factory = gripper_factory
        self._control: Any = None
        self._receive: Any = None
        self._gripper: RobotiqGripper | None = None
        self._rtde = threading.RLock()  # every call into the control interface holds it
        self._alive = threading.Event()
        self._keepalive: threading.Thread | None = None
        self._closed_gripper = False  # the gripper's state, as last commanded
        self._holding = False

    # lifecycle -------------------------------------------------------------------------------------------------
    def connect(self) -> None:
        if self._control is not None:
            return
        if self._camera is not None:
            self._camera.open()  # first: a camera that cannot stream leaves no arm connection behind
        try:
            self._connect_arm()
        except BaseException:
            self.close()
            raise

    def _connect_arm(self) -> None:
        c = self.config
        control_factory, receive_factory = self._control_factory, self._receive_factory
        if control_factory is None or receive_factory is None:
            try:
                import rtde_control
                import rtde_receive
            except ImportError as exc:
                raise ConfigError(INSTALL_HINT, key="backend") from exc
            control_factory = control_factory or rtde_control.RTDEControlInterface
            receive_factory = receive_factory or rtde_receive.RTDEReceiveInterface
        self._receive = receive_factory(c.robot_ip, c.rtde_frequency_hz)
        self._control = control_factory(c.robot_ip, c.rtde_frequency_hz)
        with self._rtde:
            self._control.setWatchdog(c.watchdog_min_hz)
            self._control.kickWatchdog()
        self._alive.set()
        self._keepalive = threading.Thread(target=self._kick_loop, name="ur-rtde-watchdog", daemon=True)
        self._keepalive.start()
        if c.gripper == "robotiq":
            make = self._gripper_factory or (
                lambda cfg: RobotiqGripper(cfg.robot_ip, cfg.gripper_port, timeout_s=cfg.connect_timeout_s)
            )
            self._gripper = make(c)
            self._gripper.connect()
            self._gripper.activate()

    def close(self) -> None:
        self._alive.clear()
        keepalive, self._keepalive = self._keepalive, None
        if keepalive is not None:
            keepalive.join(timeout=2)
        control, self._control = self._control, None
        receive, self._receive = self._receive, None
        gripper, self._gripper = self._gripper, None
        try:
            if control is not None:
                with self._rtde:
                    try:
                        control.stopL(self.config.stop_decel_mps2)
                    finally:
                        control.stopScript()
                        control.disconnect()
            if receive is not None:
                receive.disconnect()
            if gripper is not None:
                gripper.close()
        finally:
            if self._camera is not None:
                self._camera.close()

    def _kick_loop(self) -> None:
        """Kick the watchdog at 2.5 times its minimum rate while connected (the motion loop kicks it too)."""
        period = 1.0 / (2.5 * self.config.watchdog_min_hz)
        while self._alive.is_set():
            time.sleep(period)
            with self._rtde:
                if self._control is not None and self._alive.is_set():
                    self._control.kickWatchdog()

    def _ctl(self, what: str) -> Any:
        if self._control is None or self._receive is None:
            raise ConnectionError(f"UrRtdeBackend.{what}: not connected; call connect() first")
        return self._control

    # what the arm is --------------------------------------------------------------------------------------------
    @property
    def workspace(self) -> Box:
        return Box(lower=np.array(self.config.workspace_lower_m), upper=np.array(self.config.workspace_upper_m))

    @property
    def home_position_m(self) -> np.ndarray:
        return np.array(self.config.home_position_m, dtype=np.float64)

    @property
    def camera(self) -> Camera | None:
        """The RealSense's camera once connected (intrinsics from its stream), None without a ``[camera]``."""
        if self._camera is None:
            return None
        try:
            return self._camera.camera
        except CameraError:  # not connected yet
            return None

    def state(self) -> BackendState:
        if self._receive is None:
            return BackendState(faults=("not_connected",), safety_mode="unknown")
        faults = []
        if self._receive.isProtectiveStopped():
            faults.append("protective_stop")
        if self._receive.isEmergencyStopped():
            faults.append("emergency_stop")
        with self._rtde:
            if self._control is not None and not self._control.isProgramRunning():
                faults.append("control_script_stopped")
        if self._camera is not None and self._camera.failure is not None:
            faults.append("camera_failed")
        mode = int(self._receive.getSafetyMode())
        return BackendState(faults=tuple(faults), safety_mode=SAFETY_MODES.get(mode, f"mode_{mode}"))

    def _check_fault(self, doing: str) -> None:
        st = self.state()
        arm_faults = [f for f in st.faults if f not in ("control_script_stopped", "camera_failed")]
        if arm_faults:
            raise MotionAbortedError(
                f"the arm is in {' and '.join(arm_faults)} (safety mode {st.safety_mode}) {doing}; clear it at "
                "the teach pendant first",
                code="fault",
            )
        if "control_script_stopped" in st.faults:
            raise MotionAbortedError(f"ur_rtde's control script is not running {doing}", code="fault")

    # motions ---------------------------------------------------------------------------------------------------
    def stop(self) -> None:
        """Call stopL now (from another thread; the motion loop also sees the StopSignal and stops)."""
        with self._rtde:
            if self._control is not None:
                self._control.stopL(self.config.stop_decel_mps2)

    def reset(self, *, seed: int | None, scene: Scene | None) -> None:
        """Home only: the scene is set by a person (the host waits for them)."""
        self.home()

    def home(self) -> None:
        self._check_fault("before going home")
        c = self.config
        row = [*c.home_position_m, *c.tool_rotvec_rad, c.home_speed_mps, c.home_accel_mps2, 0.0]
        self._run_path([row], StopSignal(), on_arrival=lambda i: None)
        if self._gripper is not None and self._closed_gripper:
            self._grip(False)

    def execute(
        self,
        plan: Plan,
        *,
        render: bool,
        waypoint_frames: bool | Sequence[int],
        speed_mps: float,
        accel_mps2: float,
        stop: StopSignal,
    ) -> RolloutResult:
        m = len(plan)
        rows = view_rows(waypoint_frames, m)
        camera = self._camera
        if camera is None and (render or rows):
            raise LimitError(
                "this ur-rtde host has no camera (no [camera] in its config); ask for no frames",
                field="render" if render else "waypoint_frames",
            )
        self._check_fault("before the plan")
        capturing = camera is not None and (render or bool(rows))
        if capturing:
            assert camera is not None
            try:
                camera.begin(stop=stop, video=render)
            except CameraError as exc:
                raise MotionAbortedError(str(exc), code="fault") from exc
        capture: Capture | None = None
        try:
            ee, holding, t0 = self._run_plan(plan, rows or (), speed_mps, accel_mps2, stop)
            if capturing:
                assert camera is not None
                capture = camera.end()
        except CameraError as exc:
            self.stop()
            raise MotionAbortedError(f"{exc}; the arm was stopped", code="fault") from exc
        finally:
            if capturing and capture is None:
                assert camera is not None
                camera.abort()
        info: dict[str, Any] = {"object_measured": False, "backend": self.name}
        views: dict[str, Any] = {}
        if rows is not None and camera is not None:
            size = (camera.camera.height_px, camera.camera.width_px)
            got = [capture.views[r] for r in rows] if capture is not None else []
            views = {
                "view_rows": np.asarray(rows, dtype=np.int64),
                "waypoint_rgb": _stack([v.rgb for v in got], (0, *size, 3), np.uint8),
                "waypoint_depth_m": _stack([v.depth_m for v in got], (0, *size), np.float32),
            }
        if capture is not None and camera is not None:
            info["camera"] = {
                "source": camera.description,
                "view_frame_numbers": [capture.views[r].frame_number for r in rows or ()],
                "view_delay_s": [round(capture.delays_s[r], 6) for r in rows or ()],
                "video_truncated": capture.video_truncated,
            }
        return RolloutResult(
            ee_positions_m=ee,
            object_positions_m=ee.copy(),
            holding=holding,
            fingers_blocked=holding.copy(),  # the gripper's own object detection is all it knows of holding
            object_start_m=ee[0].copy(),
            object_final_m=ee[-1].copy(),
            object_upright=True,
            object_lost=False,
            duration_s=time.monotonic() - t0,
            frames=capture.video if capture is not None and render else None,
            info=info,
            **views,
        )

    def _run_plan(
        self, plan: Plan, rows: Sequence[int], speed_mps: float, accel_mps2: float, stop: StopSignal
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Move through ``plan`` piece by piece; the TCP (M, 3) and holding (M,) on arrival at each row, and the
        start time. The camera is asked for the view of each of ``rows`` on arrival (after the gripper acts there).
        """
        c = self.config
        t0 = time.monotonic()
        p = np.asarray(plan.positions_m, dtype=np.float64)
        g = np.asarray(plan.gripper, dtype=np.float64)
        m = len(p)
        ee = np.full((m, 3), np.nan)
        holding = np.zeros(m, dtype=bool)
        wanted = frozenset(rows)
        for a, b in pieces(g, self._closed_gripper):
            if stop.is_set():
                raise self._stopped(stop)
            last = b - 1
            want = bool(g[last] >= 0.5)
            acts = self._gripper is not None and want != self._closed_gripper
            blends = blend_radii(p[a:b], c.blend_m)
            path = [[*p[i], *c.tool_rotvec_rad, speed_mps, accel_mps2, float(blends[i - a])] for i in range(a, b)]

            def arrived(k: int, a: int = a, last: int = last, acts: bool = acts) -> None:
                row = a + k
                ee[row] = self._tcp_m()
                holding[row] = self._holding
                if row in wanted and not (row == last and acts):
                    self._view(row)

            self._run_path(path, stop, on_arrival=arrived)
            if acts:
                self._grip(want)
                holding[last] = self._holding
                if want and last in wanted and c.grasp_check_m > 0:
                    self._lift_for_grasp_check(float(p[:, 2].max()), speed_mps, accel_mps2, stop)
                    ee[last] = self._tcp_m()
                if last in wanted:
                    self._view(last)
        return ee, holding, t0

    def _lift_for_grasp_check(self, top_z_m: float, speed_mps: float, accel_mps2: float, stop: StopSignal) -> None:
        """The grasp check a camera needs (as the sim's): the closed hand rises ``grasp_check_m`` straight up before
        the grasp row's view; the next piece starts from there. Capped at ``top_z_m`` (the plan's highest waypoint,
        which the host checked against its limits) and the workspace's top, so the lift stays in the checked z range.
        """
        c = self.config
        up = self._tcp_m()
        z = min(up[2] + c.grasp_check_m, top_z_m, c.workspace_upper_m[2])
        if z <= up[2] + 1e-4:
            return  # no room to lift within the checked range
        up[2] = z
        row = [*up, *c.tool_rotvec_rad, speed_mps, accel_mps2, 0.0]
        self._run_path([row], stop, on_arrival=lambda k: None)

    def _view(self, row: int) -> None:
        if self._camera is not None:
            self._camera.request(row)

    def _stopped(self, stop: StopSignal) -> MotionAbortedError:
        self.stop()
        return stop.error()

    def _tcp_m(self) -> np.ndarray:
        return np.asarray(self._receive.getActualTCPPose()[:3], dtype=np.float64)

    def _run_path(self, path: list[list[float]], stop: StopSignal, *, on_arrival: Callable[[int], None]) -> None:
        """One asynchronous moveL through ``path``, watched every ``poll_s`` until it ends; ``on_arrival(k)`` when
        row k has been passed (the controller works on a later row) or, for the last row, reached.
        """
        control = self._ctl("moveL")
        with self._rtde:
            if not control.moveL(path, True):
                raise MotionAbortedError("ur_rtde refused the moveL path", code="fault")
        passed = 0
        while True:
            if stop.is_set():
                raise self._stopped(stop)
            if self._receive.isProtectiveStopped() or self._receive.isEmergencyStopped():
                self.stop()
                which = "protective" if self._receive.isProtectiveStopped() else "emergency"
                raise MotionAbortedError(
                    f"the arm's {which} stop tripped during the motion (before waypoint {passed} of this piece)",
                    code="fault",
                )
            with self._rtde:
                control.kickWatchdog()
                progress = int(control.getAsyncOperationProgress())
                running = control.isProgramRunning()
            if not running:
                raise MotionAbortedError("ur_rtde's control script stopped during the motion", code="fault")
            if progress < 0:  # the path is done
                break
            while passed < min(progress, len(path)):
                on_arrival(passed)
                passed += 1
            if stop.wait(self.config.poll_s):
                continue
        while passed < len(path):
            on_arrival(passed)
            passed += 1

    def _grip(self, closed: bool) -> None:
        assert self._gripper is not None
        c = self.config
        target = c.gripper_closed_pos if closed else c.gripper_open_pos
        status = self._gripper.move(target, speed=c.gripper_speed, force=c.gripper_force)
        self._closed_gripper = closed
        self._holding = closed and status in (1, 2)
