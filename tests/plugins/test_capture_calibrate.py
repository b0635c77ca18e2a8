"""``viewil calibrate``: ChArUco boards rendered at known poses through a known camera, then the extrinsics found.

Rendering: the board image (``board_image``) is warped by the homography that the pinhole camera induces on the
board's plane, at 4x the resolution, then averaged down 4 x 4 (box filter: the pixel's area, as a sensor
integrates it), with Gaussian noise of 2 grey levels at a fixed seed. Targets (issue 12): translation error
<= 5 mm, rotation error <= 0.5 degrees.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from viewil_capture.calibrate import (
    BoardSpec,
    board_image,
    calibrate_hand_eye,
    calibrate_recording,
    detect_board,
    rotation_angle_deg,
    write_extrinsics,
)

from view_core.errors import ConfigError, RecordingError
from view_core.model import Camera
from view_core.recording import RecordingWriter, open_recording

SPEC = BoardSpec(squares_x=5, squares_y=7, square_m=0.04, marker_m=0.03, dictionary="DICT_5X5_100")
SUPER = 4  # supersampling factor of the renderer
TRANS_TOL_M = 0.005
ROT_TOL_DEG = 0.5


def rot(axis: str, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def pose(R: np.ndarray, t: tuple[float, float, float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    f = (target - eye) / np.linalg.norm(target - eye)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    d = np.cross(f, r)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = r, d, f, eye
    return T


CAMERA = Camera(
    width_px=640,
    height_px=480,
    fx_px=610.0,
    fy_px=612.0,
    cx_px=322.5,
    cy_px=238.0,
    world_from_camera=look_at(np.array([0.85, -0.12, 0.62]), np.array([0.45, 0.05, 0.0])),
)
BOARD_PX_PER_M = 4000.0
BOARD = board_image(SPEC, px_per_m=BOARD_PX_PER_M)


def render(camera_from_board: np.ndarray, rng: np.random.Generator, camera: Camera = CAMERA) -> np.ndarray:
    """(H, W, 3) uint8: the board seen from ``camera_from_board`` on a light grey background."""
    s = BOARD_PX_PER_M
    # board image pixel (x, y) -> board metres ((x + 0.5) / s, (y + 0.5) / s, 0)
    A = np.array([[1 / s, 0, 0.5 / s], [0, 1 / s, 0.5 / s], [0, 0, 1]])
    Rt = camera_from_board[:3, [0, 1, 3]]
    # the supersampled camera's OpenCV matrix: its pixel centre (x + 0.5) * SUPER - 0.5 per viewil pixel edge x
    K = np.array(
        [
            [camera.fx_px * SUPER, 0, camera.cx_px * SUPER - 0.5],
            [0, camera.fy_px * SUPER, camera.cy_px * SUPER - 0.5],
            [0, 0, 1],
        ]
    )
    size = (camera.width_px * SUPER, camera.height_px * SUPER)
    big = cv2.warpPerspective(BOARD, K @ Rt @ A, size, flags=cv2.INTER_LINEAR, borderValue=210)
    small = cv2.resize(big, (camera.width_px, camera.height_px), interpolation=cv2.INTER_AREA).astype(np.float64)
    small += rng.normal(0.0, 2.0, small.shape)
    grey = np.clip(np.rint(small), 0, 255).astype(np.uint8)
    return np.repeat(grey[:, :, None], 3, axis=2)


def inv(T: np.ndarray) -> np.ndarray:
    return np.linalg.inv(T)


def record(tmp_path, images: list[np.ndarray], name: str = "rec") -> object:
    cam = Camera(**{**CAMERA.__dict__, "world_from_camera": np.eye(4)})  # extrinsics unknown before calibration
    path = tmp_path / name
    with RecordingWriter(path=path, camera=cam, provenance={"test": "calibrate"}) as w:
        for i, img in enumerate(images):
            w.write(i / 30, img, np.full(img.shape[:2], 1.0))
    return path


def errors(found: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    return float(np.linalg.norm(found[:3, 3] - truth[:3, 3])), rotation_angle_deg(found[:3, :3], truth[:3, :3])


# board z points into the board: on the table it points down, so the camera above sees the printed side
BASE_FROM_BOARD = pose(rot("z", 25.0) @ rot("x", 180.0), (0.36, 0.12, 0.0))


def test_board_is_detected_with_subpixel_corners():
    rng = np.random.default_rng(0)
    cam_from_board = inv(CAMERA.world_from_camera) @ BASE_FROM_BOARD
    view = detect_board(render(cam_from_board, rng), CAMERA, SPEC)
    assert view is not None
    assert view.object_m.shape[0] == (SPEC.squares_x - 1) * (SPEC.squares_y - 1)
    # the corners against their true projection: the detector's sub-pixel refinement on a noisy, box-filtered image
    pc = view.object_m @ cam_from_board[:3, :3].T + cam_from_board[:3, 3]
    truth = np.stack(
        [CAMERA.fx_px * pc[:, 0] / pc[:, 2] + CAMERA.cx_px, CAMERA.fy_px * pc[:, 1] / pc[:, 2] + CAMERA.cy_px], 1
    )
    assert float(np.max(np.linalg.norm(view.image_px - truth, axis=1))) < 0.3
    assert view.rms_px < 0.3


def test_still_board_at_known_pose_meets_the_targets(tmp_path):
    rng = np.random.default_rng(1)
    cam_from_board = inv(CAMERA.world_from_camera) @ BASE_FROM_BOARD
    path = record(tmp_path, [render(cam_from_board, rng) for _ in range(3)])
    cal = calibrate_recording(path, SPEC, base_from_board=BASE_FROM_BOARD)
    dt, dr = errors(cal.base_from_camera, CAMERA.world_from_camera)
    assert dt <= TRANS_TOL_M and dr <= ROT_TOL_DEG, (dt, dr)
    assert cal.frames == (0, 1, 2) and cal.n_corners == 3 * 24
    assert 0 < cal.rms_px < 0.5


def test_board_held_by_gripper_hand_eye_meets_the_targets(tmp_path):
    rng = np.random.default_rng(2)
    gripper_from_board = pose(rot("z", 90.0), (0.07, -0.10, 0.03))  # z along the TCP's: away from the camera
    tcps = {}
    images = []
    for i, (axis, deg, t) in enumerate(
        [
            ("x", 0.0, (0.45, 0.05, 0.30)),
            ("x", 20.0, (0.50, 0.00, 0.32)),
            ("y", -18.0, (0.42, 0.10, 0.28)),
            ("z", 30.0, (0.47, -0.02, 0.35)),
            ("x", -15.0, (0.40, 0.06, 0.30)),
            ("y", 15.0, (0.52, 0.04, 0.26)),
        ]
    ):
        # the TCP points down (z to the table), tilted, so the held board faces the camera
        tcp = pose(rot("x", 180.0) @ rot(axis, deg) @ rot("z", 180.0 + 10.0 * i), t)
        tcps[i] = tcp
        images.append(render(inv(CAMERA.world_from_camera) @ tcp @ gripper_from_board, rng))
    path = record(tmp_path, images)
    cal = calibrate_recording(path, SPEC, base_from_gripper=tcps)
    dt, dr = errors(cal.base_from_camera, CAMERA.world_from_camera)
    assert dt <= TRANS_TOL_M and dr <= ROT_TOL_DEG, (dt, dr)
    bt, br = errors(cal.board_pose, gripper_from_board)
    assert bt <= TRANS_TOL_M and br <= ROT_TOL_DEG, (bt, br)
    assert cal.rms_px < 1.0 and cal.per_frame_rms_px.shape == (6,)


def test_hand_eye_needs_three_poses_and_a_pose_per_frame(tmp_path):
    rng = np.random.default_rng(3)
    view = detect_board(render(inv(CAMERA.world_from_camera) @ BASE_FROM_BOARD, rng), CAMERA, SPEC)
    assert view is not None
    with pytest.raises(ConfigError, match=r"no pose for frame\(s\) \[0\]"):
        calibrate_hand_eye(CAMERA, [view], {})
    with pytest.raises(ValueError, match="needs 3 or more"):
        calibrate_hand_eye(CAMERA, [view], {0: np.eye(4)})


def test_frame_without_board_is_named(tmp_path):
    path = record(tmp_path, [np.full((480, 640, 3), 200, np.uint8)])
    with pytest.raises(RecordingError, match=r"color/000000.png \(frame 0\): no ChArUco board"):
        calibrate_recording(path, SPEC, frames=[0], base_from_board=BASE_FROM_BOARD)
    with pytest.raises(ConfigError, match="exactly one"):
        calibrate_recording(path, SPEC)


def test_write_extrinsics_keeps_a_backup_and_reopens(tmp_path):
    rng = np.random.default_rng(4)
    path = record(tmp_path, [render(inv(CAMERA.world_from_camera) @ BASE_FROM_BOARD, rng)])
    before = (path / "recording.json").read_text()
    cal = calibrate_recording(path, SPEC, base_from_board=BASE_FROM_BOARD)
    backup = write_extrinsics(path, cal.base_from_camera, calibration=cal.summary())
    assert backup.name == "recording.json.orig" and backup.read_text() == before
    rec = open_recording(path)
    np.testing.assert_allclose(rec.camera.world_from_camera, cal.base_from_camera)
    prov = json.loads((path / "recording.json").read_text())["provenance"]
    assert prov["test"] == "calibrate" and prov["calibration"]["method"] == "board_pose"
    second = write_extrinsics(path, cal.base_from_camera, calibration=cal.summary())
    assert second.name == "recording.json.orig.1"
    with pytest.raises(ValueError, match="not a rigid transform"):
        write_extrinsics(path, np.diag([1.0, 2.0, 1.0, 1.0]), calibration={})


def test_board_spec_parse_and_checks():
    assert BoardSpec.parse("6,8,0.03,0.022,DICT_4X4_50") == BoardSpec(
        squares_x=6, squares_y=8, square_m=0.03, marker_m=0.022, dictionary="DICT_4X4_50"
    )
    with pytest.raises(ConfigError, match="SX,SY"):
        BoardSpec.parse("6,8")
    with pytest.raises(ConfigError, match="marker_m < square_m"):
        BoardSpec(square_m=0.03, marker_m=0.04)
