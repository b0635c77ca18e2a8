"""The ``mediapipe`` hand detector: registration without the extra, the landmarks-to-detection conversion, the
adapter's use of the MediaPipe Tasks API through a fake ``mediapipe`` package, and the same calls against the real
package (mediapipe 1.5.0).

The fake stands in for the transport only (``mp.Image``, ``BaseOptions``, ``HandLandmarkerOptions``,
``HandLandmarker``): it records what the adapter hands it and returns canned landmarks, so the adapter's own logic is
what is tested. The ``real_mp`` tests run on the installed mediapipe: the options the adapter builds are MediaPipe's
own classes and go through its C conversion, model files it cannot load are made here, and the frame is a real
``mp.Image``. No model file can be downloaded offline, so the real detections run on a tiny ``hand_landmarker.task``
the tests write (``tiny_hand_landmarker``: two TFLite models whose outputs are constants, one palm and its 21
landmarks at places the test chooses); the expected wrist, box and score are derived from those constants by
MediaPipe's own geometry. They skip only where mediapipe is not installed, with the install line as the reason;
``scripts/setup.sh`` installs it, so CI runs them.
"""

from __future__ import annotations

import enum
import json
import subprocess
import sys
import types
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from tiny_hand_landmarker import TinyHand, write_bundle
from viewil_vision.mediapipe_hand import MODEL_PAGE, MediaPipeHandDetector, detection_from_landmarks

from view_core import prior_extract
from view_core.cli import main
from view_core.errors import ConfigError, ModelFileError, PluginLoadError, ShapeError
from view_core.interfaces import HandDetection
from view_core.registry import INSTALL_HINTS, Registry
from view_core.testing import check_hand_detector, check_plugin


# a fake mediapipe ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Landmark:
    x: float
    y: float
    z: float = 0.0


@dataclass(frozen=True)
class Category:
    score: float
    category_name: str = "Right"
    index: int = 0


@dataclass(frozen=True)
class Result:
    hand_landmarks: list[list[Landmark]] = field(default_factory=list)
    handedness: list[list[Category]] = field(default_factory=list)
    hand_world_landmarks: list[list[Landmark]] = field(default_factory=list)


class ImageFormat(enum.Enum):
    SRGB = 1
    SRGBA = 2
    GRAY8 = 3


class RunningMode(enum.Enum):
    IMAGE = "IMAGE"
    VIDEO = "VIDEO"
    LIVE_STREAM = "LIVE_STREAM"


class FakeImage:
    """``mp.Image(image_format=..., data=...)``; keeps a copy of the pixels, as MediaPipe does."""

    def __init__(self, *, image_format: ImageFormat, data: np.ndarray) -> None:
        self.image_format = image_format
        self.data = np.array(data, copy=True)


@dataclass(frozen=True)
class BaseOptions:
    model_asset_path: str | None = None
    model_asset_buffer: bytes | None = None


@dataclass(frozen=True)
class HandLandmarkerOptions:
    base_options: BaseOptions
    running_mode: RunningMode = RunningMode.IMAGE
    num_hands: int = 1
    min_hand_detection_confidence: float = 0.5
    min_hand_presence_confidence: float = 0.5
    min_tracking_confidence: float = 0.5
    result_callback: Callable[..., None] | None = None


@dataclass
class FakeMediaPipe:
    """What the fake was given (``options``, ``images``, ``closed``) and what it answers (``answer(image)``)."""

    options: list[HandLandmarkerOptions] = field(default_factory=list)
    images: list[FakeImage] = field(default_factory=list)
    closed: int = 0
    answer: Callable[[FakeImage], Result] = lambda image: Result()
    create_error: Exception | None = None


@pytest.fixture
def fake_mp(monkeypatch: pytest.MonkeyPatch) -> FakeMediaPipe:
    """A ``mediapipe`` package in ``sys.modules`` with the Tasks API parts the adapter uses."""
    state = FakeMediaPipe()

    class HandLandmarker:
        @classmethod
        def create_from_options(cls, options: HandLandmarkerOptions) -> HandLandmarker:
            if state.create_error is not None:
                raise state.create_error
            state.options.append(options)
            return cls()

        def detect(self, image: FakeImage) -> Result:
            state.images.append(image)
            return state.answer(image)

        def close(self) -> None:
            state.closed += 1

    mp = types.ModuleType("mediapipe")
    tasks = types.ModuleType("mediapipe.tasks")
    python = types.ModuleType("mediapipe.tasks.python")
    vision = types.ModuleType("mediapipe.tasks.python.vision")
    mp.Image = FakeImage  # type: ignore[attr-defined]
    mp.ImageFormat = ImageFormat  # type: ignore[attr-defined]
    mp.tasks = tasks  # type: ignore[attr-defined]
    tasks.python = python  # type: ignore[attr-defined]
    python.BaseOptions = BaseOptions  # type: ignore[attr-defined]
    python.vision = vision  # type: ignore[attr-defined]
    vision.RunningMode = RunningMode  # type: ignore[attr-defined]
    vision.HandLandmarkerOptions = HandLandmarkerOptions  # type: ignore[attr-defined]
    vision.HandLandmarker = HandLandmarker  # type: ignore[attr-defined]
    for module in (mp, tasks, python, vision):
        monkeypatch.setitem(sys.modules, module.__name__, module)
    return state


@pytest.fixture
def model(tmp_path: Path) -> Path:
    """A stand-in model file (the fake never reads it)."""
    path = tmp_path / "hand_landmarker.task"
    path.write_bytes(b"not a real model")
    return path


def landmarks(box_norm: tuple[float, float, float, float], wrist_norm: tuple[float, float]) -> np.ndarray:
    """(21, 2) normalised landmarks: the wrist, then 20 spread over ``box_norm`` (x0, y0, x1, y1) with both
    corners among them.
    """
    x0, y0, x1, y1 = box_norm
    t = np.linspace(0.0, 1.0, 20)
    rest = np.stack([x0 + t * (x1 - x0), y1 - t * (y1 - y0)], axis=1)
    rest[1] = (x1, y1)
    rest[2] = (x0, y0)
    return np.vstack([np.asarray(wrist_norm, dtype=np.float64), rest])


def hand(xy: np.ndarray, score: float) -> tuple[list[Landmark], list[Category]]:
    return [Landmark(float(x), float(y)) for x, y in xy], [Category(score)]


def result(*hands: tuple[list[Landmark], list[Category]]) -> Result:
    return Result(hand_landmarks=[h[0] for h in hands], handedness=[h[1] for h in hands])


# without mediapipe --------------------------------------------------------------------------------------------------
def test_creating_it_without_mediapipe_fails_with_the_install_hint(monkeypatch, model):
    monkeypatch.setitem(sys.modules, "mediapipe", None)  # `import mediapipe` raises ImportError, installed or not
    assert INSTALL_HINTS["mediapipe"] == "viewil[mediapipe]"
    with pytest.raises(PluginLoadError, match=r"pip install 'viewil\[mediapipe\]'") as err:
        MediaPipeHandDetector(model_path=str(model))
    assert (err.value.group, err.value.name) == ("hand_detectors", "mediapipe")
    with pytest.raises(PluginLoadError, match=r"pip install 'viewil\[mediapipe\]'"):
        Registry().create("hand_detectors", "mediapipe", model_path=str(model))


def test_the_registry_lists_and_loads_it_without_mediapipe(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "mediapipe", None)
    registry = Registry()
    assert "mediapipe" in registry.names("hand_detectors")
    assert registry.load("hand_detectors", "mediapipe") is MediaPipeHandDetector
    report = registry.report(schemas=True)
    assert "mediapipe" in report["plugins"]["hand_detectors"]  # loadable: only creating it needs the package
    assert "mediapipe" not in report["broken"].get("hand_detectors", {})
    schema = report["params"]["hand_detectors"]["mediapipe"]
    assert {"model_path", "min_detection_confidence", "min_presence_confidence", "box_margin"} <= set(
        schema["properties"]
    )
    assert main(["plugins", "list"]) == 0
    assert "mediapipe" in capsys.readouterr().out


def test_importing_the_module_does_not_import_mediapipe():
    code = (
        "import sys; sys.modules['mediapipe'] = None\n"  # any `import mediapipe` would now raise
        "import viewil_vision.mediapipe_hand as m\n"
        "assert m.MediaPipeHandDetector.Params().model_path == 'hand_landmarker.task'\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr


# detection_from_landmarks -------------------------------------------------------------------------------------------
def test_the_wrist_is_landmark_0_and_the_box_the_extent_plus_the_margin():
    xy = landmarks((0.2, 0.3, 0.4, 0.6), (0.3, 0.55))
    d = detection_from_landmarks(xy, 0.875, 200, 100, 0.25)
    assert isinstance(d, HandDetection)
    np.testing.assert_allclose(d.wrist_px, [60.0, 55.0])  # (0.3 * 200, 0.55 * 100)
    # extent x 40..80 (40 px), y 30..60 (30 px); 0.25 of each added on both sides
    np.testing.assert_allclose(d.box_px, [30.0, 22.5, 90.0, 67.5])
    assert d.score == 0.875 and d.contact is False
    no_margin = detection_from_landmarks(xy, 0.875, 200, 100, 0.0)
    np.testing.assert_allclose(no_margin.box_px, [40.0, 30.0, 80.0, 60.0])


def test_a_hand_cut_by_the_border_is_clipped_to_the_image():
    # MediaPipe puts the landmarks of a hand leaving the frame outside [0, 1]
    xy = landmarks((0.8, -0.1, 1.2, 0.3), (1.1, -0.05))
    d = detection_from_landmarks(xy, 1.5, 100, 50, 0.1)
    np.testing.assert_allclose(d.box_px, [76.0, 0.0, 100.0, 17.0])  # x 80..120 -> 76..124; y -5..15 -> -7..17
    np.testing.assert_allclose(d.wrist_px, [100.0, 0.0])
    assert d.score == 1.0  # scores are kept in [0, 1]


def test_bad_landmarks_are_refused():
    with pytest.raises(ShapeError, match=r"expected shape \(21, 2\), got \(20, 2\)"):
        detection_from_landmarks(np.zeros((20, 2)), 0.5, 10, 10, 0.1)
    with pytest.raises(ShapeError):
        detection_from_landmarks(np.full((21, 2), np.nan), 0.5, 10, 10, 0.1)
    with pytest.raises(ShapeError, match="at least 1 x 1"):
        detection_from_landmarks(np.zeros((21, 2)), 0.5, 0, 10, 0.1)


# the adapter, on the fake -------------------------------------------------------------------------------------------
def test_the_options_given_to_mediapipe(fake_mp, model):
    MediaPipeHandDetector(
        model_path=str(model), num_hands=3, min_detection_confidence=0.7, min_presence_confidence=0.25
    )
    (options,) = fake_mp.options
    assert options.base_options.model_asset_path == str(model)
    assert options.running_mode is RunningMode.IMAGE
    assert options.num_hands == 3
    assert options.min_hand_detection_confidence == 0.7
    assert options.min_hand_presence_confidence == 0.25


def test_a_relative_model_path_is_given_to_mediapipe_as_an_absolute_one(fake_mp, model, monkeypatch):
    monkeypatch.chdir(model.parent)
    MediaPipeHandDetector()  # the default: hand_landmarker.task in the working folder
    assert fake_mp.options[0].base_options.model_asset_path == str(model)


def test_the_frame_is_handed_over_as_an_srgb_image_and_left_unchanged(fake_mp, model):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    before = rgb.copy()
    MediaPipeHandDetector(model_path=str(model)).detect(rgb)
    (image,) = fake_mp.images
    assert isinstance(image, FakeImage)
    assert image.image_format is ImageFormat.SRGB
    assert image.data.dtype == np.uint8 and image.data.shape == (48, 64, 3)
    np.testing.assert_array_equal(image.data, before)
    np.testing.assert_array_equal(rgb, before)


def test_no_hand_gives_none(fake_mp, model):
    assert MediaPipeHandDetector(model_path=str(model)).detect(np.zeros((20, 30, 3), np.uint8)) is None


def test_the_most_confident_of_several_hands_is_returned(fake_mp, model):
    weak = landmarks((0.1, 0.1, 0.2, 0.2), (0.15, 0.2))
    strong = landmarks((0.5, 0.4, 0.9, 0.8), (0.7, 0.8))
    fake_mp.answer = lambda image: result(hand(weak, 0.6), hand(strong, 0.9), hand(weak, 0.3))
    d = MediaPipeHandDetector(model_path=str(model), box_margin=0.05).detect(np.zeros((100, 200, 3), np.uint8))
    assert d is not None and d.score == pytest.approx(0.9)
    expected = detection_from_landmarks(strong, 0.9, 200, 100, 0.05)
    np.testing.assert_allclose(d.box_px, expected.box_px)
    np.testing.assert_allclose(d.wrist_px, [140.0, 80.0])
    assert d.contact is False


def test_a_bad_frame_is_refused_before_mediapipe_sees_it(fake_mp, model):
    with pytest.raises(ShapeError, match=r"\(H, W, 3\) uint8"):
        MediaPipeHandDetector(model_path=str(model)).detect(np.zeros((10, 10), np.uint8))
    assert fake_mp.images == []


def test_close_is_safe_twice_and_detect_after_it_says_so(fake_mp, model):
    with MediaPipeHandDetector(model_path=str(model)) as detector:
        pass
    detector.close()
    assert fake_mp.closed == 1
    with pytest.raises(RuntimeError, match="closed"):
        detector.detect(np.zeros((4, 4, 3), np.uint8))


# the model file -----------------------------------------------------------------------------------------------------
def test_a_missing_model_file_is_named_with_where_to_get_one(fake_mp, tmp_path):
    missing = tmp_path / "models" / "hand_landmarker.task"
    with pytest.raises(ConfigError) as err:
        MediaPipeHandDetector(model_path=str(missing))
    message = str(err.value)
    assert str(missing) in message and "no such file" in message
    assert "hand_landmarker.task" in message and "Hand landmark detection" in message and MODEL_PAGE in message
    assert err.value.key == "model_path"
    assert fake_mp.options == []


def test_an_unreadable_model_file_is_named(fake_mp, tmp_path, model):
    folder = tmp_path / "folder.task"
    folder.mkdir()
    with pytest.raises(ModelFileError, match="is not a file") as err:
        MediaPipeHandDetector(model_path=str(folder))
    assert err.value.path == folder
    fake_mp.create_error = RuntimeError("Unable to open zip archive.")
    with pytest.raises(ModelFileError, match="cannot load .*hand_landmarker.task.*Unable to open zip") as err:
        MediaPipeHandDetector(model_path=str(model))
    assert err.value.path == model


def test_parameters_are_validated_through_the_registry():
    registry = Registry()
    with pytest.raises(ConfigError, match=r"model_path: .*\.task model file"):
        registry.validate("hand_detectors", "mediapipe", {"model_path": "hand.tflite"})
    with pytest.raises(ConfigError, match="min_detection_confidence"):
        registry.validate("hand_detectors", "mediapipe", {"min_detection_confidence": 1.5})
    with pytest.raises(ConfigError, match="unknown parameter"):
        registry.validate("hand_detectors", "mediapipe", {"model": "hand_landmarker.task"})


# conformance ----------------------------------------------------------------------------------------------------------
def test_it_passes_the_hand_detector_checker_on_the_fake(fake_mp, model, monkeypatch):
    def answer(image: FakeImage) -> Result:
        if not image.data.any():
            return Result()
        return result(
            hand(landmarks((0.2, 0.3, 0.7, 0.9), (0.45, 0.9)), 0.8), hand(landmarks((0, 0, 1, 1), (0, 0)), 0.4)
        )

    fake_mp.answer = answer
    monkeypatch.chdir(model.parent)  # the default model_path, as the checker creates it with no parameters
    report = check_plugin(Registry(), "hand_detectors", "mediapipe")
    assert report.ok, report.summary()
    assert not any(r.skipped for r in report.results)
    direct = check_hand_detector(lambda: MediaPipeHandDetector(model_path=str(model)))
    assert direct.ok, direct.summary()


# viewil prior extract --hand-detector-params ------------------------------------------------------------------------
class Stop(Exception):
    pass


def test_prior_extract_passes_the_hand_detector_params(monkeypatch, tmp_path, model):
    seen: dict[str, Any] = {}

    def fake_extract(recording: Any, **kwargs: Any) -> Any:
        seen.update(kwargs, recording=recording)
        raise Stop

    monkeypatch.setattr(prior_extract, "extract_prior", fake_extract)
    params = {"model_path": str(model), "min_detection_confidence": 0.6}
    argv = ["prior", "extract", str(tmp_path), "--hand-detector", "mediapipe"]
    with pytest.raises(Stop):
        main([*argv, "--hand-detector-params", json.dumps(params)])
    assert seen["hand_detector"] == "mediapipe" and seen["hand_params"] == params
    assert isinstance(seen["registry"], Registry)


@pytest.mark.parametrize(
    ("given", "message"),
    [
        ("{model_path: x}", "--hand-detector-params: not JSON"),
        ('["hand_landmarker.task"]', "--hand-detector-params: expected a JSON object"),
        ('{"model": "x.task"}', "--hand-detector-params: hand_detector 'mediapipe'.model: unknown parameter"),
        ('{"box_margin": -1}', "--hand-detector-params: hand_detector 'mediapipe'.box_margin"),
    ],
)
def test_bad_hand_detector_params_fail_in_one_line_before_the_recording_is_read(given, message, tmp_path, capsys):
    argv = ["prior", "extract", str(tmp_path / "nothing"), "--hand-detector", "mediapipe"]
    rc = main([*argv, "--hand-detector-params", given])
    err = capsys.readouterr().err
    assert rc == 2 and message in err, err


# the real mediapipe ---------------------------------------------------------------------------------------------------
#: how CI gets it (scripts/setup.sh): mediapipe 1.5.0 declares opencv-contrib-python, which would replace viewil's
#: opencv-python-headless, so it is installed without its declared dependencies and the ones it uses are named
REAL_MEDIAPIPE = (
    "mediapipe is not installed; install it beside opencv-python-headless with: pip install --no-deps "
    "mediapipe==1.5.0 'absl-py~=2.3' 'flatbuffers~=25.9' 'sounddevice~=0.5' certifi (scripts/setup.sh does)"
)


@pytest.fixture
def real_mp() -> tuple[types.ModuleType, types.ModuleType, types.ModuleType]:
    """(mediapipe, mediapipe.tasks.python, mediapipe.tasks.python.vision): the installed package."""
    vision = pytest.importorskip("mediapipe.tasks.python.vision", reason=REAL_MEDIAPIPE)
    import mediapipe as mp
    from mediapipe.tasks import python as tasks

    return mp, tasks, vision


def _zip(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return path


#: a flatbuffer with TensorFlow Lite's file identifier and nothing valid after it
_TFL3_HEADER = b"\x1c\x00\x00\x00TFL3" + bytes(200)

#: model files MediaPipe 1.5.0 refuses, and (part of) what it says about each
BAD_MODELS: dict[str, tuple[Callable[[Path], Path], str]] = {
    "not a zip": (lambda p: (p.write_bytes(b"garbage, not a model" * 8), p)[1], "Unable to open zip archive"),
    "empty": (lambda p: (p.write_bytes(b""), p)[1], "Unable to"),
    "a zip without the models": (lambda p: _zip(p, {"readme.txt": b"hello"}), "hand_detector.tflite"),
    "models that are not flatbuffers": (
        lambda p: _zip(p, {"hand_detector.tflite": b"x" * 100, "hand_landmarks_detector.tflite": b"y" * 100}),
        "not a valid Flatbuffer",
    ),
    "models with only a TFLite header": (
        lambda p: _zip(p, {"hand_detector.tflite": _TFL3_HEADER, "hand_landmarks_detector.tflite": _TFL3_HEADER}),
        "Could not build model",
    ),
}


@pytest.mark.parametrize("kind", list(BAD_MODELS))
def test_real_mediapipe_refuses_a_bad_model_file_with_our_error_naming_it(real_mp, tmp_path, kind):
    make, says = BAD_MODELS[kind]
    path = make(tmp_path / "hand_landmarker.task")
    with pytest.raises(ModelFileError) as err:
        MediaPipeHandDetector(model_path=str(path))
    message = str(err.value)
    assert err.value.path == path and str(path) in message
    assert "cannot load" in message and "Hand Landmarker model" in message and MODEL_PAGE in message
    assert says in message, message  # MediaPipe's own reason is kept


def test_real_mediapipe_is_given_its_own_option_classes(real_mp, tmp_path, monkeypatch):
    _mp, tasks, vision = real_mp
    seen: list[Any] = []
    create = vision.HandLandmarker.create_from_options

    def recorded(options: Any) -> Any:
        seen.append(options)
        return create(options)  # the real one: converts the options to its C structs, then fails on the file

    monkeypatch.setattr(vision.HandLandmarker, "create_from_options", recorded)
    path = BAD_MODELS["not a zip"][0](tmp_path / "hand_landmarker.task")
    with pytest.raises(ModelFileError):
        MediaPipeHandDetector(
            model_path=str(path), num_hands=3, min_detection_confidence=0.7, min_presence_confidence=0.25
        )
    (options,) = seen
    assert isinstance(options, vision.HandLandmarkerOptions)
    assert isinstance(options.base_options, tasks.BaseOptions)
    assert options.base_options.model_asset_path == str(path) and options.base_options.model_asset_buffer is None
    assert options.running_mode is vision.RunningMode.IMAGE and options.result_callback is None
    assert (options.num_hands, options.min_hand_detection_confidence, options.min_hand_presence_confidence) == (
        3,
        0.7,
        0.25,
    )
    assert options.base_options.to_ctypes().model_asset_path == str(path).encode()


def test_real_mediapipe_a_missing_model_file_is_named_with_where_to_get_one(real_mp, tmp_path, monkeypatch):
    _mp, _tasks, vision = real_mp
    seen: list[Any] = []
    monkeypatch.setattr(vision.HandLandmarker, "create_from_options", lambda options: seen.append(options))
    missing = tmp_path / "models" / "hand_landmarker.task"
    with pytest.raises(ConfigError) as err:
        MediaPipeHandDetector(model_path=str(missing))
    message = str(err.value)
    assert str(missing) in message and "no such file" in message and MODEL_PAGE in message
    assert err.value.key == "model_path" and seen == []  # refused before MediaPipe is asked


def test_real_mediapipe_gets_an_srgb_image_and_its_result_is_read(real_mp, tmp_path, monkeypatch):
    mp, _tasks, vision = real_mp
    from mediapipe.tasks.python.components.containers import Category as MpCategory
    from mediapipe.tasks.python.components.containers import NormalizedLandmark

    images: list[Any] = []
    strong = landmarks((0.5, 0.4, 0.9, 0.8), (0.7, 0.8))
    weak = landmarks((0.1, 0.1, 0.2, 0.2), (0.15, 0.2))
    unset = [NormalizedLandmark() for _ in range(21)]  # a hand whose coordinates MediaPipe left unset

    def hand_result(xy: np.ndarray) -> list[Any]:
        return [NormalizedLandmark(x=float(x), y=float(y), z=0.0) for x, y in xy]

    answer = vision.HandLandmarkerResult(
        handedness=[[MpCategory(index=0, score=0.6, category_name="Left")], [MpCategory(score=0.9)], [MpCategory()]],
        hand_landmarks=[hand_result(weak), hand_result(strong), unset],
        hand_world_landmarks=[],
    )

    class Landmarker:
        """Stands in for the C landmarker only: the model cannot be had offline."""

        def detect(self, image: Any) -> Any:
            images.append(image)
            return answer

        def close(self) -> None:
            pass

    monkeypatch.setattr(vision.HandLandmarker, "create_from_options", lambda options: Landmarker())
    model = tmp_path / "hand_landmarker.task"
    model.write_bytes(b"never read")
    rgb = np.random.default_rng(1).integers(0, 256, (100, 200, 3), dtype=np.uint8)
    with MediaPipeHandDetector(model_path=str(model), box_margin=0.05) as detector:
        d = detector.detect(rgb)
    (image,) = images
    assert isinstance(image, mp.Image) and image.image_format == mp.ImageFormat.SRGB
    assert (image.width, image.height) == (200, 100)
    np.testing.assert_array_equal(image.numpy_view(), rgb)
    assert d is not None and d.score == pytest.approx(0.9)
    np.testing.assert_allclose(d.box_px, detection_from_landmarks(strong, 0.9, 200, 100, 0.05).box_px)
    np.testing.assert_allclose(d.wrist_px, [140.0, 80.0])


# the real mediapipe on a model the test makes -------------------------------------------------------------------------
#: MediaPipe computes in float32; measured agreement with the derived geometry is ~1e-4 px on a 160 x 120 frame
PX_TOL = 1e-3
TINY_W, TINY_H = 160, 120


@pytest.fixture
def tiny(real_mp, tmp_path: Path) -> tuple[TinyHand, Path]:
    """A tiny hand_landmarker.task for a 160 x 120 frame, and the constants it was made from."""
    hand = TinyHand(frame_w_px=TINY_W, frame_h_px=TINY_H)
    return hand, write_bundle(tmp_path / "hand_landmarker.task", hand)


def noise(width: int = TINY_W, height: int = TINY_H, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)


def expected_box(landmarks_px: np.ndarray, margin: float) -> np.ndarray:
    """The landmarks' extent widened by ``margin`` of its width (height) on each side (inside the frame here)."""
    lo, hi = landmarks_px.min(axis=0), landmarks_px.max(axis=0)
    pad = margin * (hi - lo)
    return np.concatenate([lo - pad, hi + pad])


def test_real_mediapipe_finds_the_hand_a_tiny_model_places(tiny):
    hand, path = tiny
    registry = Registry()
    with registry.create("hand_detectors", "mediapipe", model_path=str(path)) as detector:
        assert isinstance(detector, MediaPipeHandDetector)
        d = detector.detect(noise())
    assert d is not None and d.contact is False
    marks = hand.landmarks_frame_px()
    box = expected_box(marks, MediaPipeHandDetector.Params().box_margin)
    assert np.all(box >= 0) and np.all(box[2:] <= (TINY_W, TINY_H))  # no clipping: the box is the formula's
    np.testing.assert_allclose(d.wrist_px, marks[0], rtol=0, atol=PX_TOL)
    np.testing.assert_allclose(d.box_px, box, rtol=0, atol=PX_TOL)
    # the score is the handedness one, not the palm's or the presence's (three different constants)
    assert len({round(hand.handedness_score, 3), round(hand.palm_score, 3), round(hand.presence, 3)}) == 3
    assert d.score == pytest.approx(hand.handedness_score, abs=1e-6)


def test_real_mediapipe_places_the_wrist_by_the_frame_it_was_made_for(real_mp, tmp_path):
    # a portrait frame and a palm elsewhere: x scales by the width and y by the height, never swapped
    hand = TinyHand(frame_w_px=90, frame_h_px=200, palm_centre_norm=(0.6, 0.4), palm_px=24.0, handedness=0.2)
    path = write_bundle(tmp_path / "portrait.task", hand)
    with MediaPipeHandDetector(model_path=str(path), box_margin=0.0) as detector:
        d = detector.detect(noise(90, 200, seed=1))
    assert d is not None
    marks = hand.landmarks_frame_px()
    np.testing.assert_allclose(d.wrist_px, marks[0], rtol=0, atol=PX_TOL)
    np.testing.assert_allclose(d.box_px, np.clip(expected_box(marks, 0.0), 0, [90, 200, 90, 200]), atol=PX_TOL)
    assert d.score == pytest.approx(0.8, abs=1e-6)  # handedness 0.2: MediaPipe reports the other category's 0.8


@pytest.mark.parametrize(
    ("param", "value", "found"),
    [
        ("min_detection_confidence", "below palm", True),
        ("min_detection_confidence", "above palm", False),
        ("min_presence_confidence", "below presence", True),
        ("min_presence_confidence", "above presence", False),
    ],
)
def test_real_mediapipe_applies_our_confidence_thresholds(tiny, param, value, found):
    hand, path = tiny
    level = hand.palm_score if "palm" in value else hand.presence
    threshold = level - 0.02 if value.startswith("below") else level + 0.02
    with MediaPipeHandDetector(model_path=str(path), **{param: threshold}) as detector:
        d = detector.detect(noise())
    assert (d is not None) is found


def test_real_mediapipe_a_black_frame_has_no_hand_and_the_checker_passes(tiny, monkeypatch):
    _hand, path = tiny
    with MediaPipeHandDetector(model_path=str(path)) as detector:
        assert detector.detect(np.zeros((TINY_H, TINY_W, 3), np.uint8)) is None  # the model's gate: mean 0
        assert detector.detect(noise()) is not None
    monkeypatch.chdir(path.parent)  # the default model_path, as the checker creates it with no parameters
    report = check_plugin(Registry(), "hand_detectors", "mediapipe")  # its frames include a 1 x 1 one
    assert report.ok, report.summary()
    assert not any(r.skipped for r in report.results)


# viewil prior extract --hand-detector mediapipe, for real -------------------------------------------------------------
def _camera() -> Any:
    from view_core.model import Camera

    T = np.eye(4)
    T[:3, :3] = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]  # 1 m above the table, looking straight down
    T[:3, 3] = [0.5, 0.0, 1.0]
    return Camera(
        width_px=TINY_W, height_px=TINY_H, fx_px=150.0, fy_px=150.0, cx_px=80.0, cy_px=60.0, world_from_camera=T
    )


def write_slide(path: Path, wrist_px: np.ndarray) -> Any:
    """A recording: a flat red disc (the color detector's ``cup``) slides 6 cm under the wrist pixel on a grey table
    (still for 4 frames, moving for 10, still for 6); the hand itself is not drawn: the tiny model reports it
    wherever it is told to. Returns the camera.
    """
    from view_core.recording import RecordingWriter

    cam = _camera()
    on_table = cam.deproject(wrist_px[None, :], np.array([1.0]))[0]
    start = on_table + np.array([-0.03, 0.0, 0.0])
    radius_m, top_m = 0.04, 0.01
    vv, uu = np.mgrid[0:TINY_H, 0:TINY_W] + 0.5
    with RecordingWriter(path=path, camera=cam, provenance={"source": "test_vision_mediapipe"}) as writer:
        for i in range(20):
            centre = start + np.array([0.06 * min(max(i - 3, 0), 10) / 10, 0.0, top_m])
            rgb = np.full((TINY_H, TINY_W, 3), 110, dtype=np.uint8)
            depth = np.full((TINY_H, TINY_W), 1.0)
            d = float(cam.depth(centre[None, :])[0])
            uc, vc = cam.project(centre[None, :])[0]
            inside = (uu - uc) ** 2 + (vv - vc) ** 2 <= (cam.fx_px * radius_m / d) ** 2
            rgb[inside], depth[inside] = (217, 20, 20), d
            writer.write(i / 20.0, rgb, depth)
    return cam


def test_prior_extract_runs_the_real_mediapipe_detector(tiny, tmp_path, capsys):
    hand, path = tiny
    wrist_px = hand.landmarks_frame_px()[0]
    cam = write_slide(tmp_path / "slide", wrist_px)
    params = json.dumps({"model_path": str(path)})
    argv = ["prior", "extract", str(tmp_path / "slide"), "--hand-detector", "mediapipe", "--json"]
    assert main([*argv, "--hand-detector-params", params]) == 0
    data = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert data["tag"] == "cup" and any(w["contact"] for w in data["waypoints"])
    positions = np.array([w["position_m"] for w in data["waypoints"]])
    # the wrist is MediaPipe's landmark 0 in every frame, deprojected along its viewing ray
    np.testing.assert_allclose(cam.project(positions), np.tile(wrist_px, (len(positions), 1)), rtol=0, atol=PX_TOL)
