"""``viewil recording show``: a recording's frames with the detectors' findings drawn, to tune a palette or a glove.

The hand and object detectors are plugins, created through the registry by name with their parameters (the same
ones ``viewil prior extract`` and ``viewil learn --video`` take), and run on each frame exactly as prior extraction
runs them (``detect_in_frame``). Drawn: the hand's box and wrist (green), each object's box, mask outline and
``tag score`` label (red), and the frame's index and time. Written as a video (PyAV: .mp4, .mkv, .avi) or, for
single frames, as PNGs. Nothing here knows whether the recording came from a simulator or a camera.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from view_core.errors import ConfigError
from view_core.interfaces import HandDetection, ObjectDetection, detect_in_frame
from view_core.recording import Recording, open_recording
from view_core.registry import Registry
from view_core.video_file import frame_rate, write_video

__all__ = ["FrameDetections", "frame_detections", "draw_detections", "write_show_video", "write_show_pngs"]

HAND_RGB = (40, 220, 60)
OBJECT_RGB = (255, 40, 40)
TEXT_RGB = (255, 255, 255)
VIDEO_SUFFIXES = (".mp4", ".mkv", ".avi", ".mov")


def _cv2() -> ModuleType:
    try:
        import cv2
    except ImportError as exc:  # pragma: no cover - opencv comes with the vision extra
        raise ImportError("opencv is needed to draw detections: pip install 'viewil[vision]'") from exc
    return cv2


@dataclass(frozen=True, kw_only=True)
class FrameDetections:
    """One frame's findings: hand (or None) and objects (most confident first)."""

    index: int
    time_s: float
    hand: HandDetection | None
    objects: list[ObjectDetection]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: pixels rounded to 0.1."""

        def r(a: np.ndarray | None) -> list[float] | None:
            return None if a is None else [round(float(v), 1) for v in np.asarray(a)]

        hand = None
        if self.hand is not None:
            hand = {
                "box_px": r(self.hand.box_px),
                "wrist_px": r(self.hand.wrist_px),
                "score": round(self.hand.score, 3),
            }
        objects = [
            {"tag": o.tag, "box_px": r(o.box_px), "centroid_px": r(o.centroid_px), "score": round(o.score, 3)}
            for o in self.objects
        ]
        return {"frame": self.index, "time_s": self.time_s, "hand": hand, "objects": objects}


def make_detectors(
    *,
    hand_detector: str,
    object_detector: str,
    hand_params: Mapping[str, Any] | None = None,
    object_params: Mapping[str, Any] | None = None,
    registry: Registry | None = None,
) -> tuple[Any, Any]:
    """The two detectors, created (and their parameters validated) through the registry."""
    reg = registry or Registry()
    hand = reg.create("hand_detectors", hand_detector, **dict(hand_params or {}))
    objects = reg.create("object_detectors", object_detector, **dict(object_params or {}))
    return hand, objects


def _detected(
    recording: Recording, hand: Any, objects: Any, frames: Sequence[int] | None
) -> Iterator[tuple[np.ndarray, FrameDetections]]:
    for i in range(len(recording)) if frames is None else frames:
        frame = recording.frame(i)
        det = FrameDetections(
            index=frame.index,
            time_s=frame.time_s,
            hand=detect_in_frame(hand, frame),
            objects=list(detect_in_frame(objects, frame)),
        )
        yield frame.rgb, det


def frame_detections(
    recording: Recording, hand: Any, objects: Any, *, frames: Sequence[int] | None = None
) -> Iterator[FrameDetections]:
    """Run both detectors on ``frames`` of ``recording`` (all when None), one frame in memory at a time."""
    for _, det in _detected(recording, hand, objects, frames):
        yield det


def _ipt(x: float, y: float) -> tuple[int, int]:
    return round(float(x)), round(float(y))


def draw_detections(rgb: np.ndarray, det: FrameDetections) -> np.ndarray:
    """A copy of ``rgb`` (H, W, 3) uint8 with ``det`` drawn on it (module docstring)."""
    cv2 = _cv2()
    img = np.ascontiguousarray(np.array(rgb, dtype=np.uint8, copy=True))
    for obj in det.objects:
        if obj.mask is not None and obj.mask.any():
            contours, _ = cv2.findContours(obj.mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(img, contours, -1, OBJECT_RGB, 1)
        x0, y0, x1, y1 = (float(v) for v in obj.box_px)
        cv2.rectangle(img, _ipt(x0, y0), _ipt(x1 - 1, y1 - 1), OBJECT_RGB, 1)
        label = f"{obj.tag} {obj.score:.2f}"
        cv2.putText(img, label, _ipt(x0, max(8.0, y0 - 2)), cv2.FONT_HERSHEY_SIMPLEX, 0.3, OBJECT_RGB, 1, cv2.LINE_AA)
    if det.hand is not None:
        x0, y0, x1, y1 = (float(v) for v in det.hand.box_px)
        cv2.rectangle(img, _ipt(x0, y0), _ipt(x1 - 1, y1 - 1), HAND_RGB, 1)
        u, v = (float(c) for c in det.hand.wrist_px)
        cv2.drawMarker(img, _ipt(u - 0.5, v - 0.5), HAND_RGB, cv2.MARKER_CROSS, 7, 1)
    text = f"{det.index}  {det.time_s:.3f} s" + ("" if det.hand is not None else "  no hand")
    cv2.putText(img, text, (2, 10), cv2.FONT_HERSHEY_SIMPLEX, 0.3, TEXT_RGB, 1, cv2.LINE_AA)
    return img


def write_show_video(
    path: str | Path,
    out: str | Path,
    hand: Any,
    objects: Any,
    *,
    frames: Sequence[int] | None = None,
    on_frame: Any = None,
) -> int:
    """Write the frames of the recording at ``path`` with the detections drawn to the video ``out`` (its suffix
    picks the container), at the recording's frame rate; ``on_frame(FrameDetections)`` sees each. Returns the count.
    """
    out = Path(out)
    if out.suffix.lower() not in VIDEO_SUFFIXES:
        raise ConfigError(f"--out {out}: a video ends in {', '.join(VIDEO_SUFFIXES)} (or use .png)", key="out")
    rec = open_recording(path)

    def drawn() -> Iterator[np.ndarray]:
        for rgb, det in _detected(rec, hand, objects, frames):
            if on_frame is not None:
                on_frame(det)
            yield draw_detections(rgb, det)

    cam = rec.camera
    return write_video(
        out, drawn(), width_px=cam.width_px, height_px=cam.height_px, rate=frame_rate(rec.times_s), option="--out"
    )


def write_show_pngs(
    path: str | Path, out: str | Path, hand: Any, objects: Any, *, frames: Sequence[int], on_frame: Any = None
) -> list[Path]:
    """Write each of ``frames`` with its detections drawn as a PNG: ``out`` itself for one frame, else
    ``out``'s stem + ``_{frame:06d}.png`` beside it. Returns the files written.
    """
    cv2 = _cv2()
    out = Path(out)
    rec = open_recording(path)
    written = []
    for rgb, det in _detected(rec, hand, objects, frames):
        if on_frame is not None:
            on_frame(det)
        target = out if len(frames) == 1 else out.with_name(f"{out.stem}_{det.index:06d}.png")
        img = draw_detections(rgb, det)
        if not cv2.imwrite(str(target), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
            raise ConfigError(f"--out {target}: cannot write a PNG there", key="out")
        written.append(target)
    return written
