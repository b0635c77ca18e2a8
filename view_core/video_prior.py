"""A trial's demonstration taken from an RGB-D recording of a person (``LearnConfig.prior`` "video" or "video-truth").

A recording folder (``viewil demo record`` writes one) holds the ``viewil-rgbd`` recording (``view_core.recording``),
``scene.json`` (what a person sets up before the robot tries: the objects and their start poses) and, for a
simulated recording, ``truth.json`` (the demonstrator's true motion: evaluation only).

- ``prior = "video"``: the prior is what ``extract_prior`` finds in the video (the hand and object detectors named
  by ``LearnConfig.hand_detector`` / ``object_detector``, thresholds ``extraction_params``): the method sees camera
  frames only.
- ``prior = "video-truth"``: the prior is the recording's truth (the wrist path moved to the robot's equivalent
  grasp point by ``hand_offset_m``, the true contact and the tagged object's true track): a perfect extraction of
  the same scene, the baseline a video prior is measured against (as the paper's simulations use a scripted
  demonstration with a known object track).

What reads ``truth.json`` and why: the judge's goal (``TaskSpec.goal_m``: where the tagged object ended) and the
evaluation fields ``keyframes`` / ``true_waypoints_m`` (the wrist's script corners, robot-equivalent) of the
``Demonstration``; with "video-truth" also the prior. The video prior, the rewards and the explorers never see it.
The simulated robot's reset takes the first target's start pose from ``scene.json`` and every other object there
(distractors, a sequence's second target) as ``Scene.others`` (``scene_from_json``).

A trial with ``prior`` "video" or "video-truth" and no ``LearnConfig.video`` records its own demonstration
(``HumanDemo(task, clutter, seed, labels=True)``) through its robot's ``HumanDemoRecorder``, into a
``RecordingCache``: a folder per (robot configuration, task, clutter, seed) under one root, recorded once and
reused, so every arm of a study (and every later run) learns from the same video.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from view_core.demo_record import HumanDemo, HumanDemoRecorder
from view_core.errors import ConfigError, RecordingError
from view_core.model import (
    Camera,
    Demonstration,
    ObjectTrack,
    Prior,
    Scene,
    SceneObject,
    TaskKind,
    TaskSpec,
    Trajectory,
)

__all__ = [
    "SCENE_FILE",
    "TRUTH_FILE",
    "VideoPriorKind",
    "Truth",
    "RecordingCache",
    "read_truth",
    "recording_task",
    "scene_from_json",
    "video_demonstration",
]

SCENE_FILE = "scene.json"
TRUTH_FILE = "truth.json"
VideoPriorKind = Literal["video", "video-truth"]
#: how many sizes each shape of ``scene.json`` takes (``SceneObject``)
_SIZES = {"box": 3, "cylinder": 2, "sphere": 1}


def _load_json(file: Path, what: str) -> dict[str, Any]:
    try:
        data = json.loads(file.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RecordingError(f"no {what} here (a folder `viewil demo record` wrote has one)", path=file) from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise RecordingError(f"not a readable {what}: {exc}", path=file) from None
    if not isinstance(data, dict):
        raise RecordingError(f"not a {what}: expected a JSON object, got {type(data).__name__}", path=file)
    return data


def _vector(file: Path, key: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise RecordingError(f"{key}: expected numbers of shape {shape}", path=file) from None
    if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape, strict=True)):
        raise RecordingError(f"{key}: expected shape {shape}, got {a.shape}", path=file)
    if not np.all(np.isfinite(a)):
        raise RecordingError(f"{key}: expected finite numbers", path=file)
    return a


def _target(file: Path, data: dict[str, Any]) -> dict[str, Any]:
    objects, targets = data.get("objects"), data.get("targets")
    if not isinstance(objects, list) or not isinstance(targets, list) or not targets:
        raise RecordingError("expected `objects` (a list) and `targets` (a non-empty list of names)", path=file)
    for obj in objects:
        if isinstance(obj, dict) and obj.get("name") == targets[0]:
            return obj
    raise RecordingError(f"objects: no object named {targets[0]!r}, the first of `targets`", path=file)


def scene_from_json(path: str | Path) -> Scene:
    """The ``Scene`` a simulated robot's reset takes from ``scene.json`` (a file, or the recording folder holding
    it): the start position and yaw of the first object in its ``targets``, and every other object in ``others``.
    """
    file = Path(path)
    if file.is_dir():
        file = file / SCENE_FILE
    data = _load_json(file, SCENE_FILE)
    obj = _target(file, data)
    yaw = obj.get("yaw_rad", 0.0)
    if isinstance(yaw, bool) or not isinstance(yaw, int | float) or not np.isfinite(yaw):
        raise RecordingError(f"objects[{obj['name']!r}].yaw_rad: expected a finite number, got {yaw!r}", path=file)
    position = _vector(file, f"objects[{obj['name']!r}].position_m", obj.get("position_m"), (3,))
    others = tuple(_scene_object(file, o) for o in data["objects"] if o is not obj)
    return Scene(object_position_m=position, object_yaw_rad=float(yaw), others=others)


def _scene_object(file: Path, obj: Any) -> SceneObject:
    """One entry of ``objects`` other than the first target, checked (errors name the entry and the field)."""
    if not isinstance(obj, dict) or not isinstance(obj.get("name"), str):
        raise RecordingError(f"objects: expected objects with a string `name`, got {obj!r}", path=file)
    where = f"objects[{obj['name']!r}]"
    shape, role = obj.get("shape"), obj.get("role", "distractor")
    if shape not in _SIZES:
        raise RecordingError(f"{where}.shape: expected one of box, cylinder, sphere; got {shape!r}", path=file)
    if role not in ("distractor", "target"):
        raise RecordingError(f"{where}.role: expected distractor or target; got {role!r}", path=file)
    size = _vector(file, f"{where}.size_m", obj.get("size_m"), (_SIZES[shape],))
    if not np.all(size > 0):
        raise RecordingError(f"{where}.size_m: expected positive sizes, got {size.tolist()}", path=file)
    rgba = _vector(file, f"{where}.rgba", obj.get("rgba"), (4,))
    if not np.all((rgba >= 0) & (rgba <= 1)):
        raise RecordingError(f"{where}.rgba: expected numbers in [0, 1], got {rgba.tolist()}", path=file)
    yaw = obj.get("yaw_rad", 0.0)
    if isinstance(yaw, bool) or not isinstance(yaw, int | float) or not np.isfinite(yaw):
        raise RecordingError(f"{where}.yaw_rad: expected a finite number, got {yaw!r}", path=file)
    return SceneObject(
        name=obj["name"],
        shape=shape,
        size_m=tuple(float(v) for v in size),
        rgba=(float(rgba[0]), float(rgba[1]), float(rgba[2]), float(rgba[3])),
        position_m=_vector(file, f"{where}.position_m", obj.get("position_m"), (3,)),
        yaw_rad=float(yaw),
        role=role,
    )


def recording_task(path: str | Path) -> str:
    """The task ``scene.json`` says the recording shows (pick, push, move or sequence)."""
    file = Path(path) / SCENE_FILE
    task = _load_json(file, SCENE_FILE).get("task")
    if not isinstance(task, str):
        raise RecordingError(f"task: expected a string, got {task!r}", path=file)
    return task


@dataclass(frozen=True, kw_only=True)
class Truth:
    """What ``truth.json`` holds that evaluation reads. times_s: (N,); wrist_m: (N, 3) the palm's centre, base
    frame; contact: (N,) bool; tag: the manipulated object's label; object_m: (N, 3) its centre; waypoints_m:
    (K, 3) the wrist's script corners; hand_offset_m: (3,) wrist minus the robot's equivalent grasp point.
    """

    tag: str
    times_s: np.ndarray
    wrist_m: np.ndarray
    contact: np.ndarray
    object_m: np.ndarray
    waypoints_m: np.ndarray
    hand_offset_m: np.ndarray


def read_truth(path: str | Path) -> Truth:
    """``truth.json`` of a recording folder, checked (RecordingError naming the file and the field). Evaluation only."""
    file = Path(path) / TRUTH_FILE
    data = _load_json(file, TRUTH_FILE)
    tag = data.get("tag")
    if not isinstance(tag, str):
        raise RecordingError(f"tag: expected a string, got {tag!r}", path=file)
    times = _vector(file, "times_s", data.get("times_s"), (None,))
    n = times.shape[0]
    objects = data.get("objects")
    track = None
    if isinstance(objects, list):
        track = next((o for o in objects if isinstance(o, dict) and o.get("label") == tag), None)
    if track is None:
        raise RecordingError(f"objects: no object labelled {tag!r} (the tag)", path=file)
    contact = data.get("contact")
    if not isinstance(contact, list) or len(contact) != n or not all(isinstance(c, bool) for c in contact):
        raise RecordingError(f"contact: expected {n} booleans", path=file)
    return Truth(
        tag=tag,
        times_s=times,
        wrist_m=_vector(file, "wrist_m", data.get("wrist_m"), (n, 3)),
        contact=np.asarray(contact, dtype=bool),
        object_m=_vector(file, f"objects[{tag!r}].positions_m", track.get("positions_m"), (n, 3)),
        waypoints_m=_vector(file, "waypoints_m", data.get("waypoints_m"), (None, 3)),
        hand_offset_m=_vector(file, "hand_offset_m", data.get("hand_offset_m"), (3,)),
    )


def _keyframes(wrist_m: np.ndarray, corners_m: np.ndarray) -> np.ndarray:
    """(K,) the frame where the wrist passes nearest each corner, in order (each at or after the previous one)."""
    out, start = [], 0
    for corner in corners_m:
        d = np.linalg.norm(wrist_m[start:] - corner, axis=1)
        start += int(np.argmin(d))
        out.append(start)
    return np.asarray(out, dtype=np.int64)


def _pixels_for(recorded: Camera, robot: Camera | None, pixels: np.ndarray | None) -> np.ndarray | None:
    """The recording's pixel track in the robot camera's pixels: the same pose and optics at another resolution
    scale linearly; a camera that differs otherwise gets no pixel track (a pixel reward then refuses it).
    """
    if pixels is None or robot is None:
        return pixels
    sx, sy = robot.width_px / recorded.width_px, robot.height_px / recorded.height_px
    same = np.allclose(robot.world_from_camera, recorded.world_from_camera, atol=1e-6) and np.allclose(
        [robot.fx_px, robot.fy_px, robot.cx_px, robot.cy_px],
        [recorded.fx_px * sx, recorded.fy_px * sy, recorded.cx_px * sx, recorded.cy_px * sy],
        rtol=1e-3,
    )
    return pixels * np.array([sx, sy]) if same else None


def video_demonstration(
    path: str | Path,
    kind: VideoPriorKind,
    *,
    task: TaskKind,
    robot_camera: Camera | None,
    extraction: Mapping[str, Any],
    registry: Any = None,
) -> Demonstration:
    """The ``Demonstration`` of the recording at ``path`` with the prior of ``kind`` (module docstring).

    extraction: ``extract_prior``'s keyword arguments (detector names and parameters, ``config``) for "video".
    Raises ConfigError when the recording shows another task than ``task``.
    """
    root = Path(path)
    shown = recording_task(root)
    if shown != task:
        raise ConfigError(
            f"{root / SCENE_FILE}: the recording shows the task {shown!r}, the configuration asks for {task!r}",
            key="task",
            source=str(root),
        )
    truth = read_truth(root)
    scene = scene_from_json(root)
    spec = TaskSpec(kind=task, goal_m=truth.object_m[-1])
    robot_equivalent = truth.waypoints_m - truth.hand_offset_m
    keyframes = _keyframes(truth.wrist_m, truth.waypoints_m)
    if kind == "video":
        from view_core.prior_extract import extract_prior
        from view_core.registry import Registry

        found = extract_prior(root, registry=registry or Registry(), **dict(extraction))
        camera = found.camera
        prior = found.prior
        if len(prior) != truth.times_s.shape[0]:
            raise RecordingError(
                f"truth.json has {truth.times_s.shape[0]} frames, the recording {len(prior)}", path=root / TRUTH_FILE
            )
    elif kind == "video-truth":
        from view_core.recording import open_recording

        camera = open_recording(root).camera
        hand_m = truth.wrist_m - truth.hand_offset_m
        times = truth.times_s
        prior = Prior(
            hand=Trajectory(
                times_s=times, positions_m=hand_m, contact=truth.contact, gripper=truth.contact.astype(np.float64)
            ),
            obj=ObjectTrack(
                tag=truth.tag, times_s=times, positions_m=truth.object_m, pixels=camera.project(truth.object_m)
            ),
        )
    else:
        raise ConfigError(f"prior: expected 'video' or 'video-truth', got {kind!r}", key="prior")
    obj = prior.obj
    prior = Prior(
        hand=prior.hand,
        obj=ObjectTrack(
            tag=obj.tag,
            times_s=obj.times_s,
            positions_m=obj.positions_m,
            pixels=_pixels_for(camera, robot_camera, obj.pixels),
        ),
    )
    return Demonstration(
        prior=prior,
        task=spec,
        scene=scene,
        keyframes=keyframes,
        true_waypoints_m=robot_equivalent,
        camera=robot_camera,
    )


class RecordingCache:
    """Recordings a robot made of simulated human demonstrations, one folder per request, under ``root``.

    A request (the robot's configuration, its ``recording_signature`` and the ``HumanDemo``) is recorded once: into
    a temporary sibling folder,
    renamed into place when complete, so concurrent workers on one machine never read a half-written recording
    (the loser of a race deletes its copy). Default root: ``$TMPDIR/viewil-recordings-<uid>``.
    """

    def __init__(self, root: str | Path | None = None) -> None:
        self.root = Path(root) if root is not None else Path(tempfile.gettempdir()) / f"viewil-recordings-{os.getuid()}"
        self.recorded = 0

    def folder(self, robot_key: str, demo: HumanDemo) -> Path:
        blob = json.dumps(
            [robot_key, demo.task, demo.clutter, demo.seed, demo.fps, demo.width_px, demo.height_px, demo.labels]
        )
        digest = hashlib.sha256(blob.encode()).hexdigest()[:16]
        return self.root / f"{demo.task}-c{demo.clutter}-s{demo.seed}-{digest}"

    def get(self, robot: Any, robot_key: str, demo: HumanDemo) -> Path:
        """The recording of ``demo`` by ``robot`` (a ``HumanDemoRecorder``), recording it if it is not here yet."""
        if not isinstance(robot, HumanDemoRecorder):
            raise ConfigError(
                f"robot {type(robot).__name__} cannot record human demonstrations (view_core.demo_record."
                "HumanDemoRecorder); give the trial a recording (LearnConfig.video)",
                key="video",
            )
        final = self.folder(json.dumps([robot_key, robot.recording_signature()]), demo)
        if (final / SCENE_FILE).is_file() and (final / TRUTH_FILE).is_file():
            return final
        self.root.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=f".{final.name}-", dir=self.root))
        try:
            robot.record_human(demo, work / "rec")
            try:
                os.replace(work / "rec", final)
            except OSError:
                if not (final / TRUTH_FILE).is_file():
                    raise
            self.recorded += 1
        finally:
            shutil.rmtree(work, ignore_errors=True)
        return final
