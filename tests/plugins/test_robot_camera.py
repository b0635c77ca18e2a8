"""The ur-rtde host's RealSense camera (``viewil_robot.realsense_camera``) on real librealsense recordings: written
by librealsense's own recorder from a ``software_device`` (no camera here), played back in real time as the camera,
aligned and hole-filled by librealsense; alone, behind ``UrRtdeBackend`` (with the recording fakes of ur_rtde of
``test_robot_ur_rtde``), behind a host over zenoh on loopback, and behind ``viewil robot-host`` in another process.

The recordings: depth 64 x 48 (f 50 px) and colour 80 x 60 (f 62 px), 2 cm apart along x; depth frame i is a plane at
1 m + i mm with a hole (no reading) of 3 x 3 pixels; colour frame i is uniform, ``color_of(i)``
(``realsense_recordings``, the importer's recordings without the near square, sent at the camera's pace). Played once
(``playback_repeat = false``), the 60-frame recording ends 2 s after the camera opens: a camera that stops. Timing
bounds are generous (the machine is shared): each says what it bounds.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from realsense_recordings import (
    BASELINE_M,
    COLOR_F,
    COLOR_H,
    COLOR_W,
    DEPTH_F,
    DEPTH_H,
    DEPTH_W,
    PLANE_M,
    color_of,
    write_recording,
)
from test_robot_ur_rtde import PICK, FakeArm, FakeControl, FakeGripperServer, FakeReceive, ur_config
from viewil_robot import MotionAbortedError, RobotHost, ZenohRobot, load_host_config
from viewil_robot.backend import StopSignal
from viewil_robot.config import CameraSettings, HostConfig
from viewil_robot.errors import CameraError, LimitError, RobotFaultError, WireError
from viewil_robot.realsense_camera import INSTALL_HINT, RealSenseCamera, to_rgb
from viewil_robot.ur_rtde_backend import RobotiqGripper, UrRtdeBackend

from view_core.errors import ConfigError
from view_core.model import Plan

rs = pytest.importorskip("pyrealsense2", reason="pyrealsense2 (viewil[realsense]) and libusb-1.0 are not installed")

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "robot"
TESTS = Path(__file__).resolve().parent
#: a camera pose in the base frame: 1.2 m up, looking down (OpenCV axes: z forward = -z of the base)
BASE_FROM_CAMERA = [[1.0, 0.0, 0.0, 0.5], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 1.2], [0.0, 0.0, 0.0, 1.0]]


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """60 framesets: 2 s of playback before it loops."""
    return write_recording(tmp_path_factory.mktemp("rs") / "scene.db3", 60, near=False, paced=True)


@pytest.fixture(scope="module")
def calibration(tmp_path_factory) -> Path:
    """What ``viewil calibrate`` leaves: a recording's sidecar holding ``base_from_camera`` among its other keys."""
    path = tmp_path_factory.mktemp("calib") / "recording.json"
    path.write_text(json.dumps({"format": "viewil-rgbd", "version": 1, "base_from_camera": BASE_FROM_CAMERA}))
    return path


def settings(playback: Path, calibration: Path, **over: Any) -> CameraSettings:
    values: dict[str, Any] = {
        "playback": str(playback),
        "extrinsics_file": str(calibration),
        "width_px": COLOR_W,
        "height_px": COLOR_H,
        "warmup_frames": 2,
        "frame_timeout_s": 0.5,
        **over,
    }
    return CameraSettings.model_validate(values)


def hole_in_colour(plane_m: float) -> tuple[int, int]:
    """Where the depth hole's centre (depth pixel 51.5, 7.5 in viewil's pixel centres) lands in the colour image."""
    u = COLOR_F * ((51.5 - DEPTH_W / 2) / DEPTH_F * plane_m + BASELINE_M) / plane_m + COLOR_W / 2
    v = COLOR_F * (7.5 - DEPTH_H / 2) / DEPTH_F + COLOR_H / 2
    return int(v), int(u)


def check_view(rgb: np.ndarray, depth_m: np.ndarray, *, filled: bool) -> None:
    """One view: colour and aligned depth at the colour's size, depth in metres on the plane, the hole as asked."""
    assert rgb.shape == (COLOR_H, COLOR_W, 3) and rgb.dtype == np.uint8
    assert depth_m.shape == (COLOR_H, COLOR_W) and depth_m.dtype == np.float32
    k = 200 - int(rgb[30, 40, 2])
    assert 0 <= k < 60 and tuple(rgb[30, 40]) == color_of(k)  # a recorded colour frame
    plane = float(depth_m[30, 40])
    # metres (not millimetres), of one of the recorded depth frames: (1000 + j) * 0.001 in float32. (Which j goes
    # with which colour frame is the syncer's business: where the playback loops it pairs across the loop.)
    j = round((plane - PLANE_M) * 1000)
    assert 0 <= j < 60 and abs(plane - (PLANE_M + j / 1000)) < 2e-6
    assert not np.any(depth_m == 0)  # no reading is NaN, never 0 m
    hole = depth_m[hole_in_colour(plane)]
    assert (hole == pytest.approx(plane)) if filled else np.isnan(hole)


# the camera alone ---
def test_the_camera_streams_aligned_hole_filled_views_with_the_streams_intrinsics(recording, calibration):
    with RealSenseCamera(settings(recording, calibration)) as cam:
        c = cam.camera
        # the colour stream's intrinsics, at viewil's pixel centres (+0.5); the calibrated extrinsics
        assert (c.width_px, c.height_px, c.fx_px, c.fy_px) == (COLOR_W, COLOR_H, COLOR_F, COLOR_F)
        assert (c.cx_px, c.cy_px) == (COLOR_W / 2, COLOR_H / 2)
        np.testing.assert_array_equal(c.world_from_camera, BASE_FROM_CAMERA)
        assert cam.depth_scale_m == pytest.approx(0.001)
        stop = StopSignal()
        cam.begin(stop=stop, video=True)
        for row in range(3):
            cam.request(row)
            time.sleep(0.1)
        capture = cam.end()
        assert sorted(capture.views) == [0, 1, 2] and not stop.is_set()
        for row, view in capture.views.items():
            check_view(view.rgb, view.depth_m, filled=True)
            # the first frameset after the request: a frame period (33 ms) plus processing, well under the timeout
            assert 0 <= capture.delays_s[row] < 0.5
        assert capture.views[0].received_s < capture.views[1].received_s < capture.views[2].received_s
        # ~0.3 s of video at 10 frames/s: 3 frames, give or take a late one on a busy machine
        assert capture.video is not None and capture.video.shape[1:] == (COLOR_H, COLOR_W, 3)
        assert 1 <= len(capture.video) <= 8


def test_without_hole_filling_a_hole_is_nan(recording, calibration):
    with RealSenseCamera(settings(recording, calibration, hole_filling="none")) as cam:
        cam.begin(stop=StopSignal(), video=False)
        cam.request(0)
        view = cam.end().views[0]
    check_view(view.rgb, view.depth_m, filled=False)


def test_inline_extrinsics_and_a_bare_matrix_file(recording, tmp_path):
    bare = tmp_path / "T.json"
    bare.write_text(json.dumps(BASE_FROM_CAMERA))
    for extra in ({"extrinsics_file": str(bare)}, {"base_from_camera": BASE_FROM_CAMERA}):
        s = CameraSettings.model_validate(
            {"playback": str(recording), "width_px": COLOR_W, "height_px": COLOR_H, "warmup_frames": 0, **extra}
        )
        np.testing.assert_array_equal(s.extrinsics(), BASE_FROM_CAMERA)


def test_bad_camera_settings_name_the_field(recording, calibration, tmp_path):
    with pytest.raises(ValueError, match="exactly one"):
        CameraSettings(playback=str(recording))
    with pytest.raises(ValueError, match="playback: expected a RealSense recording"):
        CameraSettings(playback="scene.mp4", base_from_camera=BASE_FROM_CAMERA)
    with pytest.raises(ValueError, match="serial"):
        CameraSettings(playback=str(recording), serial="123456789012", base_from_camera=BASE_FROM_CAMERA)
    skew = [row[:] for row in BASE_FROM_CAMERA]
    skew[0][0] = 2.0
    with pytest.raises(ConfigError, match="camera.base_from_camera: not a rigid transform"):
        CameraSettings(base_from_camera=skew).extrinsics()
    other = tmp_path / "recording.json"
    other.write_text(json.dumps({"format": "viewil-rgbd"}))
    with pytest.raises(ConfigError, match="camera.extrinsics_file: .* has no base_from_camera"):
        CameraSettings(extrinsics_file=str(other)).extrinsics()
    with pytest.raises(ConfigError, match="camera.extrinsics_file: cannot read"):
        CameraSettings(extrinsics_file=str(tmp_path / "missing.json")).extrinsics()
    # the playback must stream what the config asks for
    with pytest.raises(
        CameraError, match="camera.width_px: .* streams colour at 80 x 60, the config asks for 640 x 480"
    ):
        RealSenseCamera(settings(recording, calibration, width_px=640, height_px=480)).open()
    # in a host's config file: the file and the field
    text = (EXAMPLES / "host-ur10.toml").read_text()
    bad = tmp_path / "host.toml"
    bad.write_text(text.replace('hole_filling = "farthest"', 'hole_filling = "best"'))
    with pytest.raises(ConfigError, match=r"host\.toml\.camera\.hole_filling: Input should be 'none'"):
        load_host_config(bad)
    bad.write_text(text.replace('extrinsics_file = "calibration/recording.json"', ""))
    with pytest.raises(ConfigError, match=r"host\.toml\.camera: extrinsics_file: give the camera-to-base"):
        load_host_config(bad)
    # a [camera] belongs to the ur-rtde backend
    sim = load_host_config(EXAMPLES / "host-sim.toml").model_dump()
    with pytest.raises(ValueError, match="camera: \\[camera\\] is the ur-rtde backend's"):
        HostConfig.model_validate({**sim, "camera": {"base_from_camera": BASE_FROM_CAMERA}})


def test_colour_formats_convert_to_rgb():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    assert np.array_equal(to_rgb("bgr8", rgb[:, :, ::-1].ravel(), width_px=3, height_px=2), rgb)
    rgba = np.concatenate([rgb, np.full((2, 3, 1), 255, np.uint8)], axis=2)
    assert np.array_equal(to_rgb("rgba8", rgba.ravel(), width_px=3, height_px=2), rgb)
    with pytest.raises(CameraError, match="yuyv"):
        to_rgb("yuyv", rgb.ravel(), width_px=3, height_px=2)


# behind the ur-rtde backend ---
class Rig:
    """A UrRtdeBackend on the recording fakes of ur_rtde, with a camera; ``factories`` counts arm connections."""

    def __init__(self, camera: RealSenseCamera | None, *, gripper: bool = True) -> None:
        self.arm = FakeArm()
        self.control = FakeControl(self.arm)
        self.server = FakeGripperServer() if gripper else None
        self.arm_connections = 0

        def control(ip: str, hz: float) -> FakeControl:
            self.arm_connections += 1
            return self.control

        over = {"gripper_port": self.server.port} if self.server else {"gripper": "none"}
        self.backend = UrRtdeBackend(
            ur_config(**over),
            control_factory=control,
            receive_factory=lambda ip, hz: FakeReceive(self.arm),
            gripper_factory=lambda c: RobotiqGripper("127.0.0.1", c.gripper_port, timeout_s=2.0),
            camera=camera,
        )

    def close(self) -> None:
        self.backend.close()
        if self.server is not None:
            self.server.close()


@pytest.fixture
def rig(recording, calibration) -> Iterator[Rig]:
    r = Rig(RealSenseCamera(settings(recording, calibration)))
    r.backend.connect()
    try:
        yield r
    finally:
        r.close()


def run(rig: Rig, plan: Plan = PICK, **kw: Any) -> Any:
    args = {"render": False, "waypoint_frames": False, "speed_mps": 0.2, "accel_mps2": 0.5, "stop": StopSignal()}
    return rig.backend.execute(plan, **{**args, **kw})


def test_the_backend_returns_a_view_at_each_waypoint_it_is_asked_for(rig):
    assert rig.backend.camera is not None and rig.backend.camera.fx_px == COLOR_F
    result = run(rig, waypoint_frames=True)
    assert result.view_rows.tolist() == [0, 1, 2, 3]
    assert result.waypoint_rgb.shape == (4, COLOR_H, COLOR_W, 3) and result.waypoint_depth_m.shape == (
        4,
        COLOR_H,
        COLOR_W,
    )
    for k in range(4):
        check_view(result.waypoint_rgb[k], result.waypoint_depth_m[k], filled=True)
    info = result.info["camera"]
    assert info["source"].startswith("playback") and len(info["view_delay_s"]) == 4
    assert all(0 <= d < 0.5 for d in info["view_delay_s"])  # within the camera's frame timeout of each arrival
    assert result.frames is None
    some = run(rig, waypoint_frames=[2, 0, 2])
    assert some.view_rows.tolist() == [0, 2] and some.waypoint_rgb.shape[0] == 2
    none = run(rig, waypoint_frames=[])
    assert none.view_rows.tolist() == [] and none.waypoint_rgb.shape == (0, COLOR_H, COLOR_W, 3)


def test_render_returns_a_video_of_the_execution(rig):
    result = run(rig, render=True)
    assert result.frames is not None and result.frames.dtype == np.uint8
    assert result.frames.shape[1:] == (COLOR_H, COLOR_W, 3) and result.view_rows is None
    # at the camera's 10 frames/s over the execution (four 50 ms rows and two gripper motions), at least the first
    assert 1 <= len(result.frames) <= 10 * result.duration_s + 2


def test_a_view_of_a_row_past_the_plan_is_refused_before_anything_moves(rig):
    with pytest.raises(WireError, match="waypoint_frames: rows must lie in \\[0, 4\\)"):
        run(rig, waypoint_frames=[1, 4])
    assert "moveL" not in rig.control.names()


def test_views_are_taken_after_the_gripper_acts(rig, monkeypatch):
    order: list[str] = []
    grip, request = rig.backend._grip, rig.backend._camera.request
    monkeypatch.setattr(rig.backend, "_grip", lambda closed: (order.append(f"grip {closed}"), grip(closed))[1])
    monkeypatch.setattr(rig.backend._camera, "request", lambda row: (order.append(f"view {row}"), request(row))[1])
    run(rig, waypoint_frames=True)
    # PICK closes at row 1 and opens at row 3: their views come after the gripper's motion
    assert order == ["view 0", "grip True", "view 1", "view 2", "grip False", "view 3"]


def test_a_closed_grasp_is_lifted_before_its_view_and_only_when_viewed(rig):
    def lifts() -> list[list[float]]:
        moves = [c[1] for c in rig.control.calls if c[0] == "moveL"]
        return [m[0] for m in moves if len(m) == 1]

    before = len(lifts())
    run(rig, waypoint_frames=[0])  # the grasp row (1) is not viewed: no lift
    assert len(lifts()) == before
    result = run(rig, waypoint_frames=[1])
    (lift,) = lifts()[before:]
    grasp = PICK.positions_m[1]
    assert lift[:2] == pytest.approx(grasp[:2], abs=1e-6)
    assert lift[2] == pytest.approx(grasp[2] + rig.backend.config.grasp_check_m, abs=1e-6)
    # the grasp row's sample is taken where the view was: after the lift
    assert result.ee_positions_m[1][2] == pytest.approx(lift[2], abs=1e-6)
    # never above the plan's highest waypoint (the z range the host checked)
    low_m = np.array([[0.45, 0.0, 0.07], [0.45, 0.0, 0.05], [0.45, 0.0, 0.07], [0.55, 0.1, 0.07]])
    before = len(lifts())
    run(rig, plan=Plan(positions_m=low_m, gripper=PICK.gripper, index=PICK.index), waypoint_frames=[1])
    (capped,) = lifts()[before:]
    assert capped[2] == pytest.approx(0.07, abs=1e-6)
    flat_m = low_m * [1, 1, 0] + [0, 0, 0.05]  # no room to lift: no extra motion
    before = len(lifts())
    run(rig, plan=Plan(positions_m=flat_m, gripper=PICK.gripper, index=PICK.index), waypoint_frames=[1])
    assert len(lifts()) == before


# a camera that fails ---
def test_no_device_is_a_clear_error_and_no_arm_connection(calibration):
    rig = Rig(RealSenseCamera(CameraSettings(extrinsics_file=str(calibration))), gripper=False)
    with pytest.raises(CameraError, match="camera.serial: no RealSense device is connected") as err:
        rig.backend.connect()
    assert "camera.playback" in str(err.value)  # it says how to dry-run without one
    assert rig.arm_connections == 0
    rig.close()


def test_a_missing_playback_file_is_a_clear_error(calibration, tmp_path):
    rig = Rig(RealSenseCamera(settings(tmp_path / "gone.db3", calibration)), gripper=False)
    with pytest.raises(CameraError, match="camera.playback: no such file .*gone.db3"):
        rig.backend.connect()
    assert rig.arm_connections == 0
    junk = tmp_path / "junk.db3"
    junk.write_bytes(b"not a bag" * 10)
    with pytest.raises(CameraError, match="camera.playback: pyrealsense2 .* cannot start playback"):
        RealSenseCamera(settings(junk, calibration)).open()


def test_a_camera_that_stops_delivering_frames_stops_the_arm(recording, calibration):
    # played once, the recording ends 2 s after the camera opens: then no frameset comes
    cam = RealSenseCamera(settings(recording, calibration, playback_repeat=False, warmup_frames=0))
    rig = Rig(cam, gripper=False)
    try:
        rig.backend.connect()
        rig.arm.stuck = True  # the arm would move for ever: only the camera's failure ends this plan
        t0 = time.monotonic()
        with pytest.raises(MotionAbortedError, match="the camera failed: .* no frameset .* for 0.5 s") as err:
            run(rig, waypoint_frames=True)
        # the playback lasts 2 s, then 0.5 s without a frameset; the rest is slack for a busy machine
        assert time.monotonic() - t0 < 2.0 + 0.5 + 2.0
        assert err.value.code == "fault"
        names = rig.control.names()
        assert "stopL" in names[names.index("moveL") :]
        # the failure is a fault in the state, and the next plan that needs the camera does not move
        assert "camera_failed" in rig.backend.state().faults
        moves = names.count("moveL")
        with pytest.raises(MotionAbortedError, match="nothing moved"):
            run(rig, waypoint_frames=[0])
        assert rig.control.names().count("moveL") == moves
        # a plan that asks for no frames does not need the camera
        rig.arm.stuck = False
        assert len(run(rig)) == len(PICK)
    finally:
        rig.close()


def test_a_view_that_never_comes_stops_the_arm(rig, monkeypatch):
    # frames keep coming but are never handed out: end() gives up after frame_timeout_s and the arm is stopped
    monkeypatch.setattr(rig.backend._camera, "_on_frames", lambda frames, now: None)
    t0 = time.monotonic()
    with pytest.raises(MotionAbortedError, match="no view for plan rows \\[0, 1, 2, 3\\]; the arm was stopped"):
        run(rig, waypoint_frames=True)
    assert time.monotonic() - t0 < 0.5 + 2.0  # the motion (~0.3 s) and the 0.5 s timeout, with slack
    assert rig.control.names()[-1] == "stopL"


def test_without_pyrealsense2_the_camera_says_how_to_install_it(monkeypatch, calibration):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    with pytest.raises(CameraError, match="pip install 'viewil\\[realsense\\]'") as err:
        RealSenseCamera(CameraSettings(extrinsics_file=str(calibration))).open()
    assert INSTALL_HINT in str(err.value) and "libusb-1.0-0" in str(err.value)


def test_without_a_camera_frames_are_refused(calibration):
    rig = Rig(None, gripper=False)
    rig.backend.connect()
    try:
        assert rig.backend.camera is None
        with pytest.raises(LimitError, match="no camera") as err:
            run(rig, render=True)
        assert err.value.field == "render"
        assert "moveL" not in rig.control.names()
    finally:
        rig.close()


# behind a host, over zenoh ---
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def ur_host_values(port: int, camera: CameraSettings, **backend: Any) -> dict[str, Any]:
    values = load_host_config(EXAMPLES / "host-sim.toml").model_dump()
    values["zenoh"]["listen"] = [f"tcp/127.0.0.1:{port}"]
    values["backend"] = ur_config(**backend).model_dump()
    values["reset"] = {"mode": "person", "prompt": False}
    values["camera"] = camera.model_dump(exclude_none=True)
    return values


def test_a_host_serves_the_cameras_views_to_the_client(recording, calibration):
    port = free_port()
    camera = settings(recording, calibration)
    rig = Rig(RealSenseCamera(camera))
    config = HostConfig.model_validate(ur_host_values(port, camera, gripper_port=rig.server.port))
    try:
        with RobotHost(config, backend=rig.backend), ZenohRobot(connect=(f"tcp/127.0.0.1:{port}",)) as robot:
            cam = robot.camera
            assert cam is not None and (cam.fx_px, cam.cx_px, cam.width_px) == (COLOR_F, COLOR_W / 2, COLOR_W)
            assert cam.world_from_camera.tolist() == BASE_FROM_CAMERA
            result = robot.execute(PICK, render=True, waypoint_frames=[0, 1, 3])
            assert result.view_rows.tolist() == [0, 1, 3] and result.waypoint_depth_m.dtype == np.float32
            for k in range(3):
                check_view(result.waypoint_rgb[k], result.waypoint_depth_m[k], filled=True)
            assert result.frames is not None and result.frames.shape[1:] == (COLOR_H, COLOR_W, 3)
    finally:
        rig.close()


def test_a_camera_failure_reaches_the_client_as_a_fault(recording, calibration):
    port = free_port()
    camera = settings(recording, calibration, playback_repeat=False, warmup_frames=0)
    rig = Rig(RealSenseCamera(camera), gripper=False)
    config = HostConfig.model_validate(ur_host_values(port, camera, gripper="none"))
    try:
        with RobotHost(config, backend=rig.backend), ZenohRobot(connect=(f"tcp/127.0.0.1:{port}",)) as robot:
            rig.arm.stuck = True
            with pytest.raises(RobotFaultError, match="camera"):
                robot.execute(PICK, waypoint_frames=True)
            assert "camera_failed" in robot.state().faults
            assert "stopL" in rig.control.names()
    finally:
        rig.close()


#: fake ur_rtde modules for a host process: the recording fakes of test_robot_ur_rtde behind ur_rtde's names
_FAKE_RTDE = """
from test_robot_ur_rtde import FakeArm, FakeControl, FakeReceive
ARM = FakeArm()
def RTDEControlInterface(ip, hz):
    return FakeControl(ARM)
def RTDEReceiveInterface(ip, hz):
    return FakeReceive(ARM)
"""


def test_viewil_robot_host_with_the_ur_rtde_backend_and_a_playback_camera(recording, calibration, tmp_path):
    """The command a user dry-runs a UR host with: ``viewil robot-host`` on a config with ``[camera] playback``."""
    fakes = tmp_path / "fakes"
    fakes.mkdir()
    (fakes / "fake_ur.py").write_text(_FAKE_RTDE)
    (fakes / "rtde_control.py").write_text("from fake_ur import RTDEControlInterface\n")
    (fakes / "rtde_receive.py").write_text("from fake_ur import RTDEReceiveInterface\n")
    port = free_port()
    text = (EXAMPLES / "host-ur10.toml").read_text()
    text = text[: text.index("[zenoh]")] + (
        f'[zenoh]\nlisten = ["tcp/127.0.0.1:{port}"]\n' + text[text.index("[backend]") :]
    ).replace('robot_ip = "192.168.1.10"', 'robot_ip = "127.0.0.1"').replace('gripper = "robotiq"', 'gripper = "none"')
    text = text[: text.index("[camera]")] if "[camera]" in text else text
    text += (
        f'\n[camera]\nplayback = "{recording}"\nextrinsics_file = "{calibration}"\n'
        f"width_px = {COLOR_W}\nheight_px = {COLOR_H}\nwarmup_frames = 2\n"
    )
    path = tmp_path / "host.toml"
    path.write_text(text)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(fakes), str(TESTS), os.environ.get("PYTHONPATH", "")])}
    viewil = Path(sys.executable).parent / "viewil"
    proc = subprocess.Popen(
        [str(viewil), "robot-host", "--config", str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
        env=env,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert "serving viewil/robots/ur10 (ur-rtde:127.0.0.1)" in line, (
            line,
            proc.stderr.read() if proc.poll() else "",
        )
        with ZenohRobot(connect=(f"tcp/127.0.0.1:{port}",), robot_name="ur10") as robot:
            cam = robot.camera
            assert cam is not None and cam.world_from_camera.tolist() == BASE_FROM_CAMERA
            done = threading.Event()
            reset = threading.Thread(target=lambda: (robot.reset(seed=0), done.set()), daemon=True)
            reset.start()  # a person-mode host: the arm goes home, then a person confirms
            t0 = time.monotonic()
            while not robot.state().waiting_for_reset:
                assert time.monotonic() - t0 < 20
                time.sleep(0.05)
            assert robot._session is not None
            from viewil_robot import wire
            from viewil_robot.transport import key

            list(robot._session.get(key("ur10", "reset-done"), payload=wire.pack("reset-done", who="test"), timeout=5))
            reset.join(10)
            assert done.is_set()
            plan = Plan(
                positions_m=np.array([[0.45, 0.0, 0.2], [0.5, 0.05, 0.1]]), gripper=np.zeros(2), index=np.arange(2)
            )
            result = robot.execute(plan, waypoint_frames=True)
            assert result.view_rows.tolist() == [0, 1]
            for k in range(2):
                check_view(result.waypoint_rgb[k], result.waypoint_depth_m[k], filled=True)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()
