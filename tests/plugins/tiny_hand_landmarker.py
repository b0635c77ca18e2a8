"""A tiny ``hand_landmarker.task`` that the real MediaPipe loads and runs: one hand at a place the test chooses.

No Hand Landmarker model can be downloaded offline, so the tests write one. A ``.task`` file is a zip of two TFLite
models, ``hand_detector.tflite`` (the palm detector) and ``hand_landmarks_detector.tflite``, which MediaPipe's
HandLandmarkerGraph runs as its C++ source says (mediapipe/tasks/cc/vision/hand_detector/hand_detector_graph.cc,
hand_landmarker/hand_landmarks_detector_graph.cc, vision/utils/image_tensor_specs.cc):

- palm detector: one image input (1, 192, 192, 3); outputs, in this order, the SSD regressors (1, 2016, 18) and
  scores (1, 2016, 1) for MediaPipe's fixed 2016 anchors (anchor 0 is centred on (0.5, 0.5) / 24 of the input, with
  unit size), decoded as value / 192 + anchor centre (box x, y, w, h, then 7 keypoints x, y) and score =
  sigmoid(raw);
- landmarks detector: one image input (1, 224, 224, 3); outputs, in this order, landmarks (1, 63) (x, y, z in input
  pixels), hand presence (1, 1), handedness (1, 1) and world landmarks (1, 63);
- a float32 image input needs NormalizationOptions in the model's TFLite metadata: both carry mean 0, std 255.

The models are a few builtin ops (MEAN, MUL, ADD, MINIMUM): every output is a constant plus 0 * mean(image), except
the palm scores, min(constant, -100 + 1e9 * mean(image)): a black frame (mean 0) shows no palm, as
``check_hand_detector`` requires, and any other frame shows the one palm at anchor 0. The flatbuffers are written
with the TFLite and metadata schemas MediaPipe ships (``mediapipe.tasks.metadata``) and bundled by its own
``create_model_asset_bundle``: no TensorFlow.

``TinyHand`` holds the constants and derives what MediaPipe reports for them on a W x H frame by those graphs'
geometry: the frame fitted into the palm input (aspect ratio kept, centred); the palm box turned into the hand's
region (DetectionsToRectsCalculator: rotation = NormalizeRadians(target - atan2(-(y2 - y0), x2 - x0)) over the
palm's keypoints 0 and 2 in pixels; RectTransformationCalculator: shifted by -0.5 palm heights along the rotated y
axis, squared on the long side in pixels, scaled by 2.6); landmark (x, y) in input pixels mapped back as centre +
R(rotation) (x / 224 - 0.5, y / 224 - 0.5) * size. The palm's keypoints 0 (wrist centre) and 2 (middle finger's MCP)
are placed one above the other, which would give rotation 0 with a target of pi / 2; hand_detector_graph.cc sets
``rotation_vector_target_angle(90)``, a field in radians (``rotation_vector_target_angle_degrees`` is the one in
degrees), so MediaPipe 1.5.0 turns every hand region by 90 - pi / 2 - 14 * 2 pi = 0.4646 rad (26.6 degrees); the
expectation follows MediaPipe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

PALM_INPUT_PX = 192
LANDMARKS_INPUT_PX = 224
N_ANCHORS = 2016
N_PALM_KEYPOINTS = 7
N_PALM_COORDS = 4 + 2 * N_PALM_KEYPOINTS  # box x, y, w, h, then the keypoints' x, y
N_LANDMARKS = 21
#: anchor 0: the first cell of MediaPipe's stride-8 layer (24 x 24 cells over the 192 px input)
ANCHOR0_CENTRE = 0.5 / 24
#: hand_detector_graph.cc: DetectionsToRectsCalculator's target angle (radians, as the field is read) ...
TARGET_ANGLE_RAD = 90.0
#: ... and RectTransformationCalculator's options
HAND_SCALE, HAND_SHIFT_Y = 2.6, -0.5
#: a palm score below this is "no palm" whatever min_detection_confidence is (sigmoid(-100) ~ 4e-44)
NO_PALM_LOGIT = -100.0
#: the palm scores' gate: NO_PALM_LOGIT + GATE_GAIN * mean(image), so any frame but a black one passes
GATE_GAIN = 1e9


def normalize_radians(angle: float) -> float:
    """MediaPipe's NormalizeRadians: the angle in [-pi, pi)."""
    return angle - 2 * math.pi * math.floor((angle + math.pi) / (2 * math.pi))


def fan_landmarks() -> np.ndarray:
    """(21, 2) landmarks in the 224 px input: the wrist low in the middle, five fingers of four joints above it."""
    xy = [(112.0, 200.0)]
    for finger in range(5):
        xy.extend((40.0 + 36.0 * finger, 160.0 - 30.0 * joint) for joint in range(1, 5))
    return np.array(xy)


@dataclass(frozen=True, kw_only=True)
class TinyHand:
    """The constants the two models output for a ``frame_w_px`` x ``frame_h_px`` frame, and what MediaPipe makes of
    them (module docstring); "normalised" is MediaPipe's: x by the frame's width, y by its height.

    palm_centre_norm: the palm box's centre in the frame; palm_px: its side, pixels (a square palm); palm_logit: the
    palm score before MediaPipe's sigmoid; presence: the hand-presence output; handedness: the handedness output
    (MediaPipe reports the more likely of it and 1 - it); landmarks_px: (21, 2) landmarks in the 224 px landmarks
    input, landmark 0 the wrist.
    """

    frame_w_px: int
    frame_h_px: int
    palm_centre_norm: tuple[float, float] = (0.45, 0.55)
    palm_px: float = 20.0
    palm_logit: float = 1.5
    presence: float = 0.9
    handedness: float = 0.75
    landmarks_px: np.ndarray = field(default_factory=fan_landmarks)

    # what MediaPipe reports ------------------------------------------------------------------------------------------
    @property
    def palm_score(self) -> float:
        return 1.0 / (1.0 + math.exp(-self.palm_logit))

    @property
    def handedness_score(self) -> float:
        """The score of MediaPipe's top handedness category (binary classification, top 1)."""
        return max(self.handedness, 1.0 - self.handedness)

    def keypoints_px(self) -> np.ndarray:
        """(7, 2) the palm's keypoints in the frame, pixels: 0 (wrist centre) below the centre, 2 (middle finger's
        MCP) above it, the others on it.
        """
        centre = np.array(self.palm_centre_norm) * (self.frame_w_px, self.frame_h_px)
        kp = np.repeat(centre[None, :], N_PALM_KEYPOINTS, axis=0)
        kp[0, 1] += 0.5 * self.palm_px
        kp[2, 1] -= 0.5 * self.palm_px
        return kp

    def rotation_rad(self) -> float:
        (x0, y0), (x2, y2) = self.keypoints_px()[[0, 2]]
        return normalize_radians(TARGET_ANGLE_RAD - math.atan2(-(y2 - y0), x2 - x0))

    def hand_region_px(self) -> tuple[np.ndarray, float]:
        """(centre (2,), side): the square (in pixels) crop the landmarks model sees, turned by ``rotation_rad``."""
        theta = self.rotation_rad()
        centre = np.array(self.palm_centre_norm) * (self.frame_w_px, self.frame_h_px)
        shift = HAND_SHIFT_Y * self.palm_px  # along the region's own y axis
        centre = centre + shift * np.array([-math.sin(theta), math.cos(theta)])
        return centre, HAND_SCALE * self.palm_px  # square_long of a square palm

    def landmarks_frame_px(self) -> np.ndarray:
        """(21, 2) the landmarks in the frame, pixels: MediaPipe's normalised landmarks times (W, H)."""
        theta = self.rotation_rad()
        centre, side = self.hand_region_px()
        rel = np.asarray(self.landmarks_px, dtype=np.float64) / LANDMARKS_INPUT_PX - 0.5
        turn = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
        return centre + side * rel @ turn.T

    # the model outputs ---------------------------------------------------------------------------------------------
    def _palm_input(self, xy_px: np.ndarray) -> np.ndarray:
        """Frame pixels -> the palm input's normalised coordinates: the frame fitted into the square input, centred."""
        size = np.array([self.frame_w_px, self.frame_h_px], dtype=np.float64)
        return 0.5 + (np.asarray(xy_px) / size - 0.5) * size / size.max()

    def palm_outputs(self) -> tuple[np.ndarray, np.ndarray]:
        """(regressors (1, 2016, 18), scores (1, 2016, 1)): the palm at anchor 0, every other anchor without one."""
        centre = np.array(self.palm_centre_norm) * (self.frame_w_px, self.frame_h_px)
        raw = np.zeros(N_PALM_COORDS)
        raw[:2] = (self._palm_input(centre) - ANCHOR0_CENTRE) * PALM_INPUT_PX
        raw[2:4] = self.palm_px / max(self.frame_w_px, self.frame_h_px) * PALM_INPUT_PX
        raw[4:] = ((self._palm_input(self.keypoints_px()) - ANCHOR0_CENTRE) * PALM_INPUT_PX).reshape(-1)
        regressors = np.zeros((1, N_ANCHORS, N_PALM_COORDS), dtype=np.float32)
        regressors[0, 0] = raw
        scores = np.full((1, N_ANCHORS, 1), NO_PALM_LOGIT, dtype=np.float32)
        scores[0, 0, 0] = self.palm_logit
        return regressors, scores

    def landmarks_outputs(self) -> dict[str, np.ndarray]:
        """Landmarks (1, 63), presence (1, 1), handedness (1, 1), world landmarks (1, 63), in the model's order."""
        xyz = np.zeros((N_LANDMARKS, 3), dtype=np.float32)
        xyz[:, :2] = self.landmarks_px
        return {
            "landmarks": xyz.reshape(1, -1),
            "presence": np.array([[self.presence]], dtype=np.float32),
            "handedness": np.array([[self.handedness]], dtype=np.float32),
            "world_landmarks": np.zeros((1, 3 * N_LANDMARKS), dtype=np.float32),
        }


# TFLite flatbuffers ---------------------------------------------------------------------------------------------------
def _schemas() -> tuple[Any, Any]:
    """MediaPipe's generated TFLite and metadata schemas (imported here: only the tests that need mediapipe call)."""
    import mediapipe  # noqa: F401  (sets up mediapipe.tasks before its submodules are imported)
    from mediapipe.tasks.metadata import metadata_schema_py_generated as meta
    from mediapipe.tasks.metadata import schema_py_generated as tfl

    return tfl, meta


def _metadata(meta: Any, name: str, input_name: str, output_names: list[str]) -> bytes:
    """TFLite metadata (identifier M001): the input is an RGB image normalised as (pixel - 0) / 255."""
    import flatbuffers

    norm = meta.ProcessUnitT()
    norm.optionsType = meta.ProcessUnitOptions.NormalizationOptions
    norm.options = meta.NormalizationOptionsT()
    norm.options.mean, norm.options.std = [0.0], [255.0]
    image = meta.TensorMetadataT()
    image.name, image.processUnits = input_name, [norm]
    image.content = meta.ContentT()
    image.content.contentPropertiesType = meta.ContentProperties.ImageProperties
    image.content.contentProperties = meta.ImagePropertiesT()
    image.content.contentProperties.colorSpace = meta.ColorSpaceType.RGB
    outputs = []
    for out in output_names:
        t = meta.TensorMetadataT()
        t.name = out
        outputs.append(t)
    subgraph = meta.SubGraphMetadataT()
    subgraph.inputTensorMetadata, subgraph.outputTensorMetadata = [image], outputs
    model = meta.ModelMetadataT()
    model.name, model.version, model.minParserVersion = name, "1", "1.0.0"
    model.subgraphMetadata = [subgraph]
    b = flatbuffers.Builder(0)
    b.Finish(model.Pack(b), b"M001")
    return bytes(b.Output())


def constant_model(name: str, input_px: int, outputs: dict[str, np.ndarray], *, gated: tuple[str, ...] = ()) -> bytes:
    """A TFLite model with one float32 (1, S, S, 3) image input and ``outputs`` (name -> float32 constant, in order):
    constant + 0 * mean(image), or for a name in ``gated`` min(constant, NO_PALM_LOGIT + GATE_GAIN * mean(image)).
    Its metadata names the input an RGB image (mean 0, std 255).
    """
    import flatbuffers

    tfl, meta = _schemas()
    op_codes = [tfl.BuiltinOperator.MEAN, tfl.BuiltinOperator.MUL, tfl.BuiltinOperator.ADD, tfl.BuiltinOperator.MINIMUM]
    buffers = [tfl.BufferT()]  # buffer 0: the empty one that tensors without data point to
    tensors: list[Any] = []
    ops: list[Any] = []

    def tensor(tname: str, shape: tuple[int, ...], data: np.ndarray | None = None, dtype: int = 0) -> int:
        t = tfl.TensorT()
        t.name, t.shape, t.type = tname, list(shape), dtype or tfl.TensorType.FLOAT32
        if data is not None:
            buffers.append(tfl.BufferT())
            buffers[-1].data = np.frombuffer(np.ascontiguousarray(data).tobytes(), dtype=np.uint8)
            t.buffer = len(buffers) - 1
        tensors.append(t)
        return len(tensors) - 1

    def const(tname: str, value: Any) -> int:
        value = np.asarray(value, dtype=np.float32)
        return tensor(tname, value.shape, value)

    def op(code: int, inputs: list[int], output: int) -> int:
        options = {
            tfl.BuiltinOperator.MEAN: (tfl.BuiltinOptions.ReducerOptions, tfl.ReducerOptionsT()),
            tfl.BuiltinOperator.MUL: (tfl.BuiltinOptions.MulOptions, tfl.MulOptionsT()),
            tfl.BuiltinOperator.ADD: (tfl.BuiltinOptions.AddOptions, tfl.AddOptionsT()),
            tfl.BuiltinOperator.MINIMUM: (tfl.BuiltinOptions.MaximumMinimumOptions, tfl.MaximumMinimumOptionsT()),
        }[code]
        o = tfl.OperatorT()
        o.opcodeIndex, o.inputs, o.outputs = op_codes.index(code), inputs, [output]
        o.builtinOptionsType, o.builtinOptions = options
        ops.append(o)
        return output

    image = tensor("image", (1, input_px, input_px, 3))
    axes = tensor("axes", (3,), np.array([1, 2, 3], dtype=np.int32), tfl.TensorType.INT32)
    mean = op(tfl.BuiltinOperator.MEAN, [image, axes], tensor("mean", (1,)))
    nothing = op(tfl.BuiltinOperator.MUL, [mean, const("zero", [0.0])], tensor("zero_times_mean", (1,)))
    gain = op(tfl.BuiltinOperator.MUL, [mean, const("gain", [GATE_GAIN])], tensor("gain_times_mean", (1,)))
    gate = op(tfl.BuiltinOperator.ADD, [gain, const("no_palm", [NO_PALM_LOGIT])], tensor("gate", (1,)))
    out_ids = []
    for oname, value in outputs.items():
        c = const(f"{oname}_constant", value)
        code, other = (tfl.BuiltinOperator.MINIMUM, gate) if oname in gated else (tfl.BuiltinOperator.ADD, nothing)
        out_ids.append(op(code, [c, other], tensor(oname, np.shape(value))))
    subgraph = tfl.SubGraphT()
    subgraph.tensors, subgraph.inputs, subgraph.outputs, subgraph.operators = tensors, [image], out_ids, ops
    subgraph.name = "main"
    codes = []
    for code in op_codes:
        c = tfl.OperatorCodeT()
        c.builtinCode, c.deprecatedBuiltinCode, c.version = code, code, 1
        codes.append(c)
    buffers.append(tfl.BufferT())
    buffers[-1].data = np.frombuffer(_metadata(meta, name, "image", list(outputs)), dtype=np.uint8)
    entry = tfl.MetadataT()
    entry.name, entry.buffer = "TFLITE_METADATA", len(buffers) - 1
    model = tfl.ModelT()
    model.version, model.description = 3, f"viewil test model: {name}"
    model.operatorCodes, model.subgraphs, model.buffers, model.metadata = codes, [subgraph], buffers, [entry]
    b = flatbuffers.Builder(0)
    b.Finish(model.Pack(b), b"TFL3")
    return bytes(b.Output())


def write_bundle(path: Path, hand: TinyHand) -> Path:
    """Write ``hand``'s ``hand_landmarker.task`` to ``path`` with MediaPipe's bundle writer (stored, 4-byte aligned)."""
    regressors, scores = hand.palm_outputs()
    palm = constant_model(
        "hand_detector", PALM_INPUT_PX, {"regressors": regressors, "scores": scores}, gated=("scores",)
    )
    marks = constant_model("hand_landmarks_detector", LANDMARKS_INPUT_PX, hand.landmarks_outputs())
    from mediapipe.tasks.python.metadata.metadata_writers.model_asset_bundle_utils import create_model_asset_bundle

    create_model_asset_bundle({"hand_detector.tflite": palm, "hand_landmarks_detector.tflite": marks}, str(path))
    return path
