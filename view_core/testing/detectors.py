"""``check_hand_detector`` and ``check_object_detector``: the contracts of ``HandDetector`` and ``ObjectDetector``.

Both run on the frames of ``synthetic.detector_frames``: the images of ``synthetic.detector_images`` (coloured
shapes on a table, shapes cut by the border, noise, a black frame, a 1 x 1 frame; non-square, so swapped axes show)
as recording ``Frame``s that also carry the segmentation a simulator would give them, so a detector that reads the
image and one that reads the simulator's truth (``sim-truth``) see the same scene. Each frame goes to
``detect_frame`` (``view_core.interfaces.detect_in_frame``), as prior extraction passes it.

Rules: ``construct`` (``factory()``); ``detect.type`` (a ``HandDetection`` or None / a list of ``ObjectDetection``);
``detect.boxes`` (every box_px is (4,) finite with x0 <= x1 and y0 <= y1 inside the W x H frame; a hand's wrist_px
is (2,) inside it; an object's tag is a non-empty str); ``detect.score`` (finite, in [0, 1]; objects most confident
first); ``detect.empty`` (the black frame gives no detection and no error); ``input.unchanged`` (the frame's arrays
are left as they were); ``determinism.repeat`` (the same frame twice gives the same detections); and the
``params.*`` rules.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from view_core.interfaces import HandDetection, ObjectDetection, detect_in_frame
from view_core.recording import Frame
from view_core.testing.common import check_params, class_name, construct
from view_core.testing.results import CheckReport, Rules, Violation, ensure
from view_core.testing.synthetic import detector_frames

__all__ = ["check_hand_detector", "check_object_detector"]


def _detect(detector: Any, name: str, frame: Frame) -> Any:
    try:
        return detect_in_frame(detector, frame)
    except Exception as exc:
        raise Violation(f"{name} frame: detect_frame raised {type(exc).__name__}: {exc}") from None


def _copy(frame: Frame) -> Frame:
    """The frame with copies of its arrays (so a detector that writes into them changes only the copy)."""
    seg = frame.segmentation
    return Frame(
        index=frame.index,
        time_s=frame.time_s,
        rgb=frame.rgb.copy(),
        depth_m=frame.depth_m.copy(),
        segmentation=None if seg is None else seg.copy(),
        segmentation_labels=frame.segmentation_labels,
    )


def _changed(before: Frame, after: Frame) -> list[str]:
    """The arrays of ``after`` that differ from ``before``'s."""
    out = []
    if not np.array_equal(before.rgb, after.rgb):
        out.append("rgb")
    if not np.array_equal(before.depth_m, after.depth_m, equal_nan=True):
        out.append("depth_m")
    if not np.array_equal(np.asarray(before.segmentation), np.asarray(after.segmentation)):
        out.append("segmentation")
    return out


def _as_list(out: Any) -> list[Any]:
    if out is None:
        return []
    return list(out) if isinstance(out, list) else [out]


def _box(name: str, box: Any, width: int, height: int) -> None:
    b = np.asarray(box, dtype=np.float64) if isinstance(box, np.ndarray | list | tuple) else None
    ensure(b is not None and b.shape == (4,), f"{name} frame: box_px is {box!r}, expected (4,) x0, y0, x1, y1")
    assert b is not None
    ensure(bool(np.all(np.isfinite(b))), f"{name} frame: box_px {b.tolist()} is not finite")
    x0, y0, x1, y1 = b.tolist()
    ensure(x0 <= x1 and y0 <= y1, f"{name} frame: box_px {b.tolist()} has x0 > x1 or y0 > y1")
    ensure(
        0 <= x0 and x1 <= width and 0 <= y0 and y1 <= height,
        f"{name} frame: box_px {b.tolist()} is outside the {width} x {height} (W x H) frame",
    )


def _score(name: str, score: Any) -> float:
    ok = isinstance(score, float | int | np.floating | np.integer) and not isinstance(score, bool | np.bool_)
    ensure(
        ok and bool(np.isfinite(score)) and 0.0 <= float(score) <= 1.0, f"{name} frame: score {score!r} not in [0, 1]"
    )
    return float(score)


def _fields(detection: Any) -> dict[str, Any]:
    if dataclasses.is_dataclass(detection) and not isinstance(detection, type):
        return {f.name: getattr(detection, f.name) for f in dataclasses.fields(detection)}
    return dict(vars(detection)) if hasattr(detection, "__dict__") else {"value": detection}


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b))
    try:
        return bool(a == b)
    except Exception:  # a value whose == does not give a bool: compare what it prints as
        return repr(a) == repr(b)


def _same(a: Any, b: Any) -> bool:
    """The same detections (every field equal, arrays bit for bit)."""
    la, lb = _as_list(a), _as_list(b)
    if type(a) is not type(b) or len(la) != len(lb):
        return False
    for da, db in zip(la, lb, strict=True):
        fa, fb = _fields(da), _fields(db)
        if fa.keys() != fb.keys() or not all(_equal(fa[k], fb[k]) for k in fa):
            return False
    return True


def _check(factory: Callable[[], Any], group: str, subject: str | None, hand: bool, seed: int) -> CheckReport:
    rules = Rules(subject or class_name(factory), group)
    detector = construct(rules, factory)
    if detector is None:
        return rules.report()
    check_params(rules, type(detector), group)
    frames = detector_frames(seed)
    outputs: dict[str, Any] = {}

    def types() -> None:
        for name, frame in frames.items():
            out = _detect(detector, name, _copy(frame))
            if hand:
                ensure(
                    out is None or isinstance(out, HandDetection),
                    f"{name} frame: detect returned a {type(out).__name__}, expected a HandDetection or None",
                )
            else:
                ensure(isinstance(out, list), f"{name} frame: detect returned a {type(out).__name__}, not a list")
                for d in out:
                    ensure(isinstance(d, ObjectDetection), f"{name} frame: a {type(d).__name__} in the list")
            outputs[name] = out

    if not rules.check("detect.type", types):
        for rule in ("detect.boxes", "detect.score"):
            rules.skip(rule, "not checked: detect.type failed")
    else:

        def boxes() -> None:
            for name, out in outputs.items():
                height, width = frames[name].height_px, frames[name].width_px
                for d in _as_list(out):
                    _box(name, d.box_px, width, height)
                    if hand:
                        w = np.asarray(d.wrist_px, dtype=np.float64)
                        ensure(w.shape == (2,), f"{name} frame: wrist_px has shape {w.shape}, expected (2,)")
                        u, v = w.tolist()
                        ensure(
                            0 <= u <= width and 0 <= v <= height,
                            f"{name} frame: wrist_px {w.tolist()} is outside the {width} x {height} frame",
                        )
                        ensure(isinstance(d.contact, bool | np.bool_), f"{name} frame: contact is {d.contact!r}")
                    else:
                        ensure(isinstance(d.tag, str) and d.tag != "", f"{name} frame: tag is {d.tag!r}")

        rules.check("detect.boxes", boxes)

        def scores() -> None:
            for name, out in outputs.items():
                values = [_score(name, d.score) for d in _as_list(out)]
                ensure(
                    values == sorted(values, reverse=True),
                    f"{name} frame: detections are not most confident first: scores {values}",
                )

        rules.check("detect.score", scores)

    def empty() -> None:
        out = _detect(detector, "black", _copy(frames["black"]))
        ensure(
            (out is None) if hand else (isinstance(out, list) and not out),
            f"black frame: expected {'None' if hand else '[]'}, got {out!r}",
        )

    rules.check("detect.empty", empty)

    def unchanged() -> None:
        for name, original in frames.items():
            frame = _copy(original)
            _detect(detector, name, frame)
            changed = _changed(original, frame)
            ensure(not changed, f"{name} frame: detect_frame changed the frame's {', '.join(changed)}")

    rules.check("input.unchanged", unchanged)

    def repeat() -> None:
        for name, frame in frames.items():
            a, b = _detect(detector, name, _copy(frame)), _detect(detector, name, _copy(frame))
            ensure(_same(a, b), f"{name} frame: the same image twice gave {a!r} then {b!r}")

    rules.check("determinism.repeat", repeat)
    return rules.report()


def check_hand_detector(factory: Callable[[], Any], *, subject: str | None = None, seed: int = 0) -> CheckReport:
    """Check the hand detector ``factory()`` builds (a class, or any zero-argument callable returning one)."""
    return _check(factory, "hand_detectors", subject, True, seed)


def check_object_detector(factory: Callable[[], Any], *, subject: str | None = None, seed: int = 0) -> CheckReport:
    """Check the object detector ``factory()`` builds (a class, or any zero-argument callable returning one)."""
    return _check(factory, "object_detectors", subject, False, seed)
