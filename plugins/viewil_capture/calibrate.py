"""Camera-to-base extrinsics from a ChArUco board, written into a recording's ``recording.json``.

Two set-ups, both with the camera fixed in the robot base frame:

- ``board_pose``: the board lies still at a known pose ``base_from_board`` (measured, or placed against fixtures).
  The board's corners from every given frame are stacked into one ``solvePnP`` (the camera and the board do not
  move, so more frames only add points), giving ``camera_from_board``; then
  ``base_from_camera = base_from_board @ inv(camera_from_board)``.
- ``hand_eye``: the gripper holds the board, and each frame comes with the robot's TCP pose ``base_from_gripper``
  (at least three, with rotations about different axes). ``solvePnP`` per frame gives ``camera_from_board_i``;
  ``cv2.calibrateHandEye`` in its eye-to-hand form (the inverted TCP poses in place of gripper-to-base) returns
  ``base_from_camera``. The board's pose in the gripper is then the mean of the per-frame estimates.

The reprojection error is the RMS distance, in pixels, between the detected ChArUco corners and the board's corners
projected through the *final* estimate (for ``hand_eye``: through ``base_from_camera``, the TCP pose and the board's
pose in the gripper), so it measures the whole chain, not only each frame's fit.

Board frame (OpenCV's ``CharucoBoard``): origin at the board's top-left outer corner, x along the squares' rows,
y down the columns, z into the board; corners at multiples of ``square_m``. Pixels: OpenCV's detector and
``solvePnP`` put a pixel's centre at integer coordinates, viewil's ``Camera`` at +0.5 (pixel edges on integers);
the intrinsics are converted (``cx_cv = cx_px - 0.5``). Lens distortion is taken as none, as the recording format
(a pinhole model) has it.

Writing (``write_extrinsics``): the sidecar is copied to ``recording.json.orig`` the first time (later backups:
``recording.json.orig.1``, ...), the new one is written to a temporary file and moved over it (atomic on one file
system), and the result is reopened with ``open_recording`` before the function returns.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any, Literal

import numpy as np

from view_core.errors import ConfigError, RecordingError, ShapeError
from view_core.model import Camera
from view_core.recording import SIDECAR, open_recording
from viewil_capture.common import check_rigid

__all__ = [
    "BoardSpec",
    "BoardView",
    "Calibration",
    "cv2_module",
    "make_board",
    "board_image",
    "detect_board",
    "calibrate_board_pose",
    "calibrate_hand_eye",
    "calibrate_recording",
    "write_extrinsics",
    "rotation_angle_deg",
]

#: fewest ChArUco corners a frame must show to give a pose (solvePnP needs 4; 6 keeps out a sliver of the board)
MIN_CORNERS = 6
#: fewest TCP poses for hand-eye calibration (cv2.calibrateHandEye needs two motions, so three poses)
MIN_HAND_EYE_POSES = 3


def cv2_module() -> ModuleType:
    """OpenCV with its aruco module, imported on first use."""
    try:
        import cv2
    except ImportError as exc:  # pragma: no cover - opencv comes with the vision extra
        raise ImportError("opencv is needed to detect calibration boards: pip install 'viewil[vision]'") from exc
    if not hasattr(cv2, "aruco") or not hasattr(cv2.aruco, "CharucoDetector"):  # pragma: no cover - opencv < 4.7
        raise ImportError("opencv >= 4.7 (cv2.aruco.CharucoDetector) is needed: pip install -U 'viewil[vision]'")
    return cv2


@dataclass(frozen=True, kw_only=True)
class BoardSpec:
    """A ChArUco board: squares_x x squares_y chessboard squares of ``square_m`` metres, ArUco markers of
    ``marker_m`` metres in the white ones, from OpenCV's predefined ``dictionary`` (e.g. ``DICT_5X5_100``).
    """

    squares_x: int = 5
    squares_y: int = 7
    square_m: float = 0.04
    marker_m: float = 0.03
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        if self.squares_x < 2 or self.squares_y < 2:
            raise ConfigError(f"board: needs at least 2 x 2 squares, got {self.squares_x} x {self.squares_y}")
        if not 0 < self.marker_m < self.square_m:
            raise ConfigError(f"board: expected 0 < marker_m < square_m, got {self.marker_m} and {self.square_m}")
        if not self.dictionary.startswith("DICT_"):
            raise ConfigError(f"board: dictionary {self.dictionary!r} is not an OpenCV DICT_... name")

    @classmethod
    def parse(cls, text: str) -> BoardSpec:
        """``"SX,SY,SQUARE_M,MARKER_M[,DICT]"``, e.g. ``"5,7,0.04,0.03,DICT_5X5_100"``."""
        parts = [p.strip() for p in text.split(",")]
        if len(parts) not in (4, 5):
            raise ConfigError(f"--board {text!r}: expected SX,SY,SQUARE_M,MARKER_M[,DICT]", key="board")
        try:
            sx, sy, sq, mk = int(parts[0]), int(parts[1]), float(parts[2]), float(parts[3])
        except ValueError as exc:
            raise ConfigError(f"--board {text!r}: {exc}", key="board") from None
        return cls(
            squares_x=sx,
            squares_y=sy,
            square_m=sq,
            marker_m=mk,
            dictionary=parts[4] if len(parts) == 5 else cls.dictionary,
        )


def make_board(spec: BoardSpec) -> Any:
    """The ``cv2.aruco.CharucoBoard`` of ``spec``."""
    cv2 = cv2_module()
    code = getattr(cv2.aruco, spec.dictionary, None)
    if not isinstance(code, int):
        raise ConfigError(f"board: OpenCV has no ArUco dictionary {spec.dictionary!r}", key="board")
    dictionary = cv2.aruco.getPredefinedDictionary(code)
    return cv2.aruco.CharucoBoard((spec.squares_x, spec.squares_y), spec.square_m, spec.marker_m, dictionary)


def board_image(spec: BoardSpec, *, px_per_m: float) -> np.ndarray:
    """The board drawn at ``px_per_m``: (H, W) uint8, no margin. Board point (X, Y) metres is at OpenCV pixel
    (X * px_per_m - 0.5, Y * px_per_m - 0.5) (pixel centres on integers), the mapping a renderer needs.
    """
    size = (round(spec.squares_x * spec.square_m * px_per_m), round(spec.squares_y * spec.square_m * px_per_m))
    return np.asarray(make_board(spec).generateImage(size, marginSize=0, borderBits=1))


@dataclass(frozen=True, kw_only=True)
class BoardView:
    """One frame's board: image_px (N, 2) corner pixels (viewil convention, edges on integers); object_m (N, 3) the
    same corners in the board frame, metres; camera_from_board (4, 4) from ``solvePnP``; rms_px its own fit.
    """

    frame: int
    image_px: np.ndarray
    object_m: np.ndarray
    camera_from_board: np.ndarray
    rms_px: float


@dataclass(frozen=True, kw_only=True)
class Calibration:
    """base_from_camera (4, 4) metres; rms_px the reprojection error of the whole chain (module docstring);
    per_frame_rms_px (n_frames,) the same per frame; base_from_board / gripper_from_board: the board's pose found
    or given (4, 4); frames: the frames used.
    """

    method: Literal["board_pose", "hand_eye"]
    base_from_camera: np.ndarray
    rms_px: float
    per_frame_rms_px: np.ndarray
    frames: tuple[int, ...]
    n_corners: int
    board_pose: np.ndarray

    def summary(self) -> dict[str, Any]:
        """JSON-ready: what ``write_extrinsics`` stores in the provenance and the CLI prints."""
        return {
            "method": self.method,
            "rms_px": self.rms_px,
            "per_frame_rms_px": [float(v) for v in self.per_frame_rms_px],
            "frames": list(self.frames),
            "n_corners": self.n_corners,
            "base_from_camera": self.base_from_camera.tolist(),
            ("base_from_board" if self.method == "board_pose" else "gripper_from_board"): self.board_pose.tolist(),
        }


def _k(camera: Camera) -> np.ndarray:
    return np.array([[camera.fx_px, 0.0, camera.cx_px - 0.5], [0.0, camera.fy_px, camera.cy_px - 0.5], [0.0, 0.0, 1.0]])


def _rigid(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    cv2 = cv2_module()
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3))[0]
    T[:3, 3] = np.asarray(tvec, dtype=np.float64).reshape(3)
    return T


def _inv(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _project(camera: Camera, camera_from_board: np.ndarray, object_m: np.ndarray) -> np.ndarray:
    """(N, 3) board points -> (N, 2) viewil pixels through ``camera_from_board`` and the pinhole."""
    pc = object_m @ camera_from_board[:3, :3].T + camera_from_board[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack(
            [camera.fx_px * pc[:, 0] / pc[:, 2] + camera.cx_px, camera.fy_px * pc[:, 1] / pc[:, 2] + camera.cy_px],
            axis=1,
        )


def _rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def _solve(camera: Camera, object_m: np.ndarray, image_px: np.ndarray) -> np.ndarray:
    cv2 = cv2_module()
    cv_px = (image_px - 0.5).astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(object_m.astype(np.float64), cv_px, _k(camera), None, flags=cv2.SOLVEPNP_IPPE)
    if ok:  # IPPE: the planar solution; refined by Levenberg-Marquardt on all points
        rvec, tvec = cv2.solvePnPRefineLM(object_m.astype(np.float64), cv_px, _k(camera), None, rvec, tvec)
    else:  # pragma: no cover - IPPE solves any planar set of >= 4 points in general position
        ok, rvec, tvec = cv2.solvePnP(object_m.astype(np.float64), cv_px, _k(camera), None)
    if not ok:  # pragma: no cover - see above
        raise ShapeError("solvePnP found no board pose")
    return _rigid(rvec, tvec)


def detect_board(rgb: np.ndarray, camera: Camera, spec: BoardSpec, *, frame: int = 0) -> BoardView | None:
    """The board in ``rgb`` (H, W, 3) uint8 (or (H, W) grey), with its pose; None when fewer than ``MIN_CORNERS``
    ChArUco corners are found.
    """
    cv2 = cv2_module()
    image = np.asarray(rgb)
    if image.ndim == 3:
        image = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
    board = make_board(spec)
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(image)
    if ids is None or len(ids) < MIN_CORNERS:
        return None
    ids = np.asarray(ids).reshape(-1)
    object_m = np.asarray(board.getChessboardCorners(), dtype=np.float64)[ids]
    image_px = np.asarray(corners, dtype=np.float64).reshape(-1, 2) + 0.5
    T = _solve(camera, object_m, image_px)
    return BoardView(
        frame=frame,
        image_px=image_px,
        object_m=object_m,
        camera_from_board=T,
        rms_px=_rms(_project(camera, T, object_m), image_px),
    )


def _check_pose(name: str, T: Any) -> np.ndarray:
    return check_rigid(T, where=name)


def calibrate_board_pose(camera: Camera, views: Sequence[BoardView], base_from_board: np.ndarray) -> Calibration:
    """The fixed camera's pose from a still board at ``base_from_board`` (4, 4), seen in ``views``."""
    if not views:
        raise ShapeError("calibrate_board_pose: no frame shows the board")
    base_from_board = _check_pose("base_from_board", base_from_board)
    obj = np.concatenate([v.object_m for v in views])
    img = np.concatenate([v.image_px for v in views])
    camera_from_board = _solve(camera, obj, img)
    per = np.array([_rms(_project(camera, camera_from_board, v.object_m), v.image_px) for v in views])
    return Calibration(
        method="board_pose",
        base_from_camera=base_from_board @ _inv(camera_from_board),
        rms_px=_rms(_project(camera, camera_from_board, obj), img),
        per_frame_rms_px=per,
        frames=tuple(v.frame for v in views),
        n_corners=int(obj.shape[0]),
        board_pose=base_from_board,
    )


def _mean_pose(poses: Sequence[np.ndarray]) -> np.ndarray:
    """The chordal mean of rigid transforms: the rotation nearest the mean rotation matrix, the mean translation."""
    R = np.mean([p[:3, :3] for p in poses], axis=0)
    u, _, vt = np.linalg.svd(R)
    T = np.eye(4)
    T[:3, :3] = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    T[:3, 3] = np.mean([p[:3, 3] for p in poses], axis=0)
    return T


def calibrate_hand_eye(
    camera: Camera, views: Sequence[BoardView], base_from_gripper: Mapping[int, np.ndarray]
) -> Calibration:
    """The fixed camera's pose from a board held by the gripper: ``views`` and the TCP pose (4, 4) of each view's
    frame in ``base_from_gripper`` (frame -> pose). ``cv2.calibrateHandEye``, Park's method, eye-to-hand form.
    """
    cv2 = cv2_module()
    missing = [v.frame for v in views if v.frame not in base_from_gripper]
    if missing:
        raise ConfigError(f"tcp poses: no pose for frame(s) {missing}", key="tcp_poses")
    if len(views) < MIN_HAND_EYE_POSES:
        raise ShapeError(
            f"calibrate_hand_eye: the board is seen in {len(views)} frame(s); hand-eye needs {MIN_HAND_EYE_POSES} "
            "or more, with rotations about different axes"
        )
    tcp = [_check_pose(f"tcp pose of frame {v.frame}", base_from_gripper[v.frame]) for v in views]
    gripper_from_base = [_inv(T) for T in tcp]  # eye-to-hand: pass base-to-gripper where gripper-to-base is asked
    R_cam2base, t_cam2base = cv2.calibrateHandEye(
        [T[:3, :3] for T in gripper_from_base],
        [T[:3, 3].reshape(3, 1) for T in gripper_from_base],
        [v.camera_from_board[:3, :3] for v in views],
        [v.camera_from_board[:3, 3].reshape(3, 1) for v in views],
        method=cv2.CALIB_HAND_EYE_PARK,
    )
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = np.asarray(R_cam2base), np.asarray(t_cam2base).reshape(3)
    if not np.all(np.isfinite(X)):
        raise ShapeError("calibrateHandEye gave no solution: the TCP poses need rotations about different axes")
    gripper_from_board = _mean_pose([_inv(T) @ X @ v.camera_from_board for T, v in zip(tcp, views, strict=True)])
    predicted = [_inv(X) @ T @ gripper_from_board for T in tcp]
    per = np.array([_rms(_project(camera, P, v.object_m), v.image_px) for P, v in zip(predicted, views, strict=True)])
    obj_img = [(_project(camera, P, v.object_m), v.image_px) for P, v in zip(predicted, views, strict=True)]
    rms = _rms(np.concatenate([a for a, _ in obj_img]), np.concatenate([b for _, b in obj_img]))
    return Calibration(
        method="hand_eye",
        base_from_camera=X,
        rms_px=rms,
        per_frame_rms_px=per,
        frames=tuple(v.frame for v in views),
        n_corners=int(sum(v.object_m.shape[0] for v in views)),
        board_pose=gripper_from_board,
    )


def calibrate_recording(
    path: str | Path,
    spec: BoardSpec,
    *,
    frames: Sequence[int] | None = None,
    base_from_board: np.ndarray | None = None,
    base_from_gripper: Mapping[int, np.ndarray] | None = None,
) -> Calibration:
    """Calibrate from the board in the recording at ``path`` (its intrinsics; ``frames``: all when None). Exactly
    one of ``base_from_board`` (a still board) and ``base_from_gripper`` (frame -> TCP pose, a held board).
    """
    if (base_from_board is None) == (base_from_gripper is None):
        raise ConfigError("give exactly one of a board pose (still board) and TCP poses (board in the gripper)")
    rec = open_recording(path)
    if frames is None:
        chosen = sorted(base_from_gripper) if base_from_gripper is not None else list(range(len(rec)))
    else:
        chosen = list(frames)
    views = []
    for i in chosen:
        view = detect_board(rec.color(i), rec.camera, spec, frame=i)
        if view is not None:
            views.append(view)
        elif frames is not None or base_from_gripper is not None:
            raise RecordingError(
                f"no ChArUco board ({spec.squares_x} x {spec.squares_y}, {spec.dictionary}) found: fewer than "
                f"{MIN_CORNERS} corners",
                path=Path(path) / f"color/{i:06d}.png",
                frame=i,
            )
    if not views:
        raise RecordingError(f"no frame shows the ChArUco board ({spec.dictionary})", path=Path(path))
    if base_from_board is not None:
        return calibrate_board_pose(rec.camera, views, base_from_board)
    assert base_from_gripper is not None
    return calibrate_hand_eye(rec.camera, views, base_from_gripper)


def _backup_name(sidecar: Path) -> Path:
    candidate = sidecar.with_name(sidecar.name + ".orig")
    k = 1
    while candidate.exists():
        candidate = sidecar.with_name(f"{sidecar.name}.orig.{k}")
        k += 1
    return candidate


def write_extrinsics(path: str | Path, base_from_camera: np.ndarray, *, calibration: Mapping[str, Any]) -> Path:
    """Set the recording's ``base_from_camera`` (4, 4) and record ``calibration`` (JSON-ready) under its
    provenance's ``calibration`` key; returns the backup of the previous sidecar (module docstring).
    """
    root = Path(path)
    open_recording(root)  # a valid recording before it is touched
    sidecar = root / SIDECAR
    T = _check_pose("base_from_camera", base_from_camera)
    data = json.loads(sidecar.read_text(encoding="utf-8"))
    data["base_from_camera"] = T.tolist()
    provenance = data.get("provenance") or {}
    provenance["calibration"] = dict(calibration)
    data["provenance"] = provenance
    text = json.dumps(data, indent=1, allow_nan=False) + "\n"
    backup = _backup_name(sidecar)
    shutil.copy2(sidecar, backup)
    tmp = root / (SIDECAR + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, sidecar)
    open_recording(root)
    return backup


def rotation_angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """The angle of the rotation taking ``R_a`` (3, 3) to ``R_b``, degrees."""
    c = (np.trace(np.asarray(R_a).T @ np.asarray(R_b)) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
