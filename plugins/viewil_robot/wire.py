"""The host's wire format: versioned msgpack messages, validated on arrival against strict pydantic schemas.

Every message is a msgpack map ``{"v": 1, "kind": ..., ...}``; nothing is ever pickled. Arrays travel as
``{"dtype": "float64", "shape": [M, 3], "data": <raw little-endian bytes>}`` with ``dtype`` one of ``DTYPES`` and
each field's shape and size bounded by its schema. Decoding checks, in order: the size of the bytes, that they are
msgpack (no extension types, string keys), the version, the kind, then the schema (``strict``: ``true`` is not a
number, ``"1"`` not an int; unknown keys are refused; float fields of commands must be finite). Any failure raises
``WireError`` naming the field (``plan.positions_m``, ``plan.index[3]``, ``v``, "(message)" for bytes that are not a
message); the host answers it with an ``ErrorReply`` carrying that field.

Requests: ``info``, ``state``, ``execute``, ``home``, ``reset``, ``reset-done``, ``stop``; replies: the request's
kind (``InfoReply``, ``StateReply``, ``ExecuteReply``, ``DoneReply`` for home / reset / reset-done / stop) or
``ErrorReply``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Annotated, Any, ClassVar, Literal

import msgpack
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PlainValidator, ValidationError, model_validator

from view_core.model import Camera, Plan, RolloutResult, Scene, SceneObject
from viewil_robot.config import ID_PATTERN
from viewil_robot.errors import WireError
from viewil_robot.limits import MAX_PLAN_WAYPOINTS, Limits

__all__ = [
    "VERSION",
    "DTYPES",
    "MAX_REQUEST_BYTES",
    "MAX_REPLY_BYTES",
    "MAX_WIRE_WAYPOINTS",
    "ERROR_CODES",
    "pack",
    "unpack",
    "decode_request",
    "decode_reply",
    "error_reply",
    "array_to_wire",
    "plan_to_wire",
    "scene_to_wire",
    "camera_to_wire",
    "rollout_to_wire",
    "PlanMsg",
    "SceneMsg",
    "SceneObjectMsg",
    "CameraMsg",
    "RolloutMsg",
    "InfoRequest",
    "StateRequest",
    "ExecuteRequest",
    "HomeRequest",
    "ResetRequest",
    "ResetDoneRequest",
    "StopRequest",
    "InfoReply",
    "StateReply",
    "ExecuteReply",
    "DoneReply",
    "ErrorReply",
    "REQUESTS",
    "REPLIES",
]

VERSION = 1
#: wire dtype name -> the numpy dtype its bytes are read as (little-endian)
DTYPES: dict[str, str] = {"float64": "<f8", "float32": "<f4", "uint8": "|u1", "uint16": "<u2", "bool": "|b1"}
#: a request (a plan of at most MAX_WIRE_WAYPOINTS rows is ~100 kB) larger than this is refused unread
MAX_REQUEST_BYTES = 1 << 20
#: a reply (an execution's frames included: 640 x 480 RGB at 10 Hz for a minute is ~550 MB) larger than this is refused
MAX_REPLY_BYTES = 1 << 30
#: the most rows a plan may have on the wire (the host's ``Limits.max_plan_waypoints`` is usually far lower)
MAX_WIRE_WAYPOINTS = MAX_PLAN_WAYPOINTS
#: the most bytes of frames one execution may return
MAX_FRAME_BYTES = 1 << 30
MAX_TEXT_CHARS = 2000
#: ErrorReply.code values: invalid (the message), limit (the host's limits), busy (another command runs),
#: aborted (a motion stopped before its end), timeout (a motion ran past its time), state (not now, e.g. a
#: reset-done with no reset pending), fault (the arm is in a protective or emergency stop), internal (the backend
#: failed)
ERROR_CODES = ("invalid", "limit", "busy", "aborted", "timeout", "state", "fault", "internal")
_INT64 = 2**63


def _loc(parts: tuple[int | str, ...]) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "(message)"


# arrays ---
def _array_validator(
    dtypes: tuple[str, ...], shape: tuple[int | None, ...], max_elements: int, finite: bool
) -> Callable[[Any], np.ndarray]:
    expected = "(" + ", ".join("N" if d is None else str(d) for d in shape) + ")"

    def to_array(value: Any) -> np.ndarray:
        if not isinstance(value, dict) or set(value) != {"dtype", "shape", "data"}:
            raise ValueError("expected an array {dtype, shape, data}")
        dtype, dims, data = value["dtype"], value["shape"], value["data"]
        if not isinstance(dtype, str) or dtype not in dtypes:
            raise ValueError(f"dtype must be {' or '.join(dtypes)}, got {str(dtype)[:40]!r}")
        if not isinstance(dims, list) or not all(type(d) is int and 0 <= d < _INT64 for d in dims):
            raise ValueError("shape must be a list of non-negative integers")
        if len(dims) != len(shape) or any(e is not None and e != d for e, d in zip(shape, dims, strict=True)):
            raise ValueError(f"expected shape {expected}, got {tuple(dims)}")
        n = math.prod(dims)
        if n > max_elements:
            raise ValueError(f"{n} elements is more than the {max_elements} allowed")
        if not isinstance(data, bytes):
            raise ValueError("data must be raw bytes")
        dt = np.dtype(DTYPES[dtype])
        if len(data) != n * dt.itemsize:
            raise ValueError(f"{len(data)} bytes of data for shape {tuple(dims)} of {dtype}")
        if dtype == "bool" and any(b > 1 for b in data):
            raise ValueError("bool data must be bytes 0 or 1")
        arr = np.frombuffer(data, dtype=dt).reshape(dims)
        if finite and dt.kind == "f" and not bool(np.all(np.isfinite(arr))):
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
            raise ValueError(f"non-finite value {arr[idx]!r} at index {idx}")
        return arr.astype(dt.newbyteorder("="), copy=False)

    return to_array


W = MAX_WIRE_WAYPOINTS
F64 = ("float64",)
#: the array fields' types: dtype, shape (None = free) and size are checked on arrival
Rows3 = Annotated[np.ndarray, PlainValidator(_array_validator(F64, (None, 3), 3 * W, True))]
Rows = Annotated[np.ndarray, PlainValidator(_array_validator(F64, (None,), W, True))]
RowsBool = Annotated[np.ndarray, PlainValidator(_array_validator(("bool",), (None,), W, True))]
Vec3 = Annotated[np.ndarray, PlainValidator(_array_validator(F64, (3,), 3, True))]
Mat4 = Annotated[np.ndarray, PlainValidator(_array_validator(F64, (4, 4), 16, True))]
#: pixels may be NaN (the object out of view): data, not an error
Pixels = Annotated[np.ndarray, PlainValidator(_array_validator(F64, (None, 2), 2 * W, False))]
#: the camera's view at each waypoint: RGB (M, H, W, 3) uint8, depth (M, H, W) float32 metres (NaN: no reading)
WaypointRgb = Annotated[
    np.ndarray, PlainValidator(_array_validator(("uint8",), (None, None, None, 3), MAX_FRAME_BYTES, True))
]
WaypointDepth = Annotated[
    np.ndarray, PlainValidator(_array_validator(("float32",), (None, None, None), MAX_FRAME_BYTES // 4, False))
]
#: plan rows (a subset to view), at most the wire's waypoints
Rows_ = Annotated[list[Annotated[int, Field(ge=0, lt=2**31)]], Field(max_length=MAX_WIRE_WAYPOINTS)]
Frames = Annotated[
    np.ndarray, PlainValidator(_array_validator(("uint8",), (None, None, None, 3), MAX_FRAME_BYTES, True))
]


def array_to_wire(arr: np.ndarray) -> dict[str, Any]:
    """The wire map of ``arr`` (its dtype must be one of ``DTYPES``), little-endian bytes in C order."""
    a = np.asarray(arr)
    name = a.dtype.name
    if name not in DTYPES:
        raise WireError(f"dtype {name} cannot travel; allowed: {', '.join(DTYPES)}", field="(array)")
    return {"dtype": name, "shape": list(a.shape), "data": np.ascontiguousarray(a, dtype=DTYPES[name]).tobytes()}


def _maybe(arr: np.ndarray | None) -> dict[str, Any] | None:
    return None if arr is None else array_to_wire(arr)


# plain values (a rollout's info) ---
MAX_INFO_NODES = 100_000
MAX_INFO_DEPTH = 6


def _check_plain(value: Any) -> dict[str, Any]:
    """A rollout's ``info``: str keys; None, bool, int, float, str, lists and maps of them; bounded depth and size."""
    count = 0

    def walk(v: Any, depth: int, where: str) -> None:
        nonlocal count
        count += 1
        if count > MAX_INFO_NODES:
            raise ValueError(f"more than {MAX_INFO_NODES} values")
        if depth > MAX_INFO_DEPTH:
            raise ValueError(f"{where}: nested deeper than {MAX_INFO_DEPTH}")
        if v is None or isinstance(v, bool | int | float):
            return
        if isinstance(v, str):
            if len(v) > 10 * MAX_TEXT_CHARS:
                raise ValueError(f"{where}: string longer than {10 * MAX_TEXT_CHARS} characters")
            return
        if isinstance(v, list):
            for i, item in enumerate(v):
                walk(item, depth + 1, f"{where}[{i}]")
            return
        if isinstance(v, dict):
            for k, item in v.items():
                if not isinstance(k, str):
                    raise ValueError(f"{where}: keys must be strings")
                walk(item, depth + 1, f"{where}.{k}")
            return
        raise ValueError(f"{where}: {type(v).__name__} is not a plain value")

    if not isinstance(value, dict):
        raise ValueError("expected a map")
    walk(value, 0, "info")
    return value


def _plain(value: Any, where: str) -> Any:
    """``value`` with numpy scalars and arrays as Python values and lists (what msgpack can carry), else WireError."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, list | tuple):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        return {str(k): _plain(v, f"{where}.{k}") for k, v in value.items()}
    raise WireError(f"{type(value).__name__} cannot travel", field=where)


# schemas ---
Id = Annotated[str, Field(pattern=ID_PATTERN)]
Text = Annotated[str, Field(max_length=MAX_TEXT_CHARS)]
Finite = Annotated[float, Field(allow_inf_nan=False)]


class Msg(BaseModel):
    """Base of every message: strict types, unknown keys refused, frozen, finite floats unless a field says not."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True, arbitrary_types_allowed=True)
    KIND: ClassVar[str] = ""
    v: Literal[1]


class PlanMsg(BaseModel):
    """A ``view_core.model.Plan``: positions_m (M, 3) float64 metres, gripper (M,) float64 in [0, 1], index (M,)."""

    model_config = Msg.model_config
    positions_m: Rows3
    gripper: Rows
    index: list[Annotated[int, Field(ge=0, lt=2**31)]] = Field(max_length=MAX_WIRE_WAYPOINTS)

    @model_validator(mode="after")
    def _rows(self) -> PlanMsg:
        m = self.positions_m.shape[0]
        if m == 0:
            raise ValueError("positions_m: a plan needs at least one waypoint")
        if self.gripper.shape[0] != m:
            raise ValueError(f"gripper: {self.gripper.shape[0]} commands for {m} waypoints")
        if len(self.index) != m:
            raise ValueError(f"index: {len(self.index)} entries for {m} waypoints")
        if np.any((self.gripper < 0) | (self.gripper > 1)):
            raise ValueError("gripper: commands must lie in [0, 1]")
        return self

    def to_plan(self) -> Plan:
        return Plan(positions_m=self.positions_m, gripper=self.gripper, index=np.asarray(self.index, dtype=np.int64))


#: at most this many other objects travel with a scene
MAX_SCENE_OBJECTS = 64
_SIZES = {"box": 3, "cylinder": 2, "sphere": 1}
Unit = Annotated[float, Field(ge=0.0, le=1.0)]
Size = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


class SceneObjectMsg(BaseModel):
    """A ``view_core.model.SceneObject``: size_m per its shape, metres; rgba in [0, 1]; position_m (3,) float64."""

    model_config = Msg.model_config
    name: Text
    shape: Literal["box", "cylinder", "sphere"]
    size_m: list[Size] = Field(min_length=1, max_length=3)
    rgba: list[Unit] = Field(min_length=4, max_length=4)
    position_m: Vec3
    yaw_rad: Finite = 0.0
    role: Literal["distractor", "target"] = "distractor"

    @model_validator(mode="after")
    def _sizes(self) -> SceneObjectMsg:
        if len(self.size_m) != _SIZES[self.shape]:
            raise ValueError(f"size_m: a {self.shape} takes {_SIZES[self.shape]} sizes, got {len(self.size_m)}")
        return self

    def to_object(self) -> SceneObject:
        r, g, b, a = self.rgba
        return SceneObject(
            name=self.name,
            shape=self.shape,
            size_m=tuple(self.size_m),
            rgba=(r, g, b, a),
            position_m=self.position_m,
            yaw_rad=self.yaw_rad,
            role=self.role,
        )


class SceneMsg(BaseModel):
    """A ``view_core.model.Scene``: object_position_m (3,) float64 metres, object_yaw_rad, and ``others`` (absent
    when there are none, so such a scene is the message it was before others travelled; a real arm ignores them).
    """

    model_config = Msg.model_config
    object_position_m: Vec3
    object_yaw_rad: Finite = 0.0
    others: list[SceneObjectMsg] = Field(default_factory=list, max_length=MAX_SCENE_OBJECTS)

    def to_scene(self) -> Scene:
        return Scene(
            object_position_m=self.object_position_m,
            object_yaw_rad=self.object_yaw_rad,
            others=tuple(o.to_object() for o in self.others),
        )


class CameraMsg(BaseModel):
    """A ``view_core.model.Camera``; world_from_camera (4, 4) float64."""

    model_config = Msg.model_config
    width_px: int = Field(gt=0, le=100_000)
    height_px: int = Field(gt=0, le=100_000)
    fx_px: Finite
    fy_px: Finite
    cx_px: Finite
    cy_px: Finite
    world_from_camera: Mat4

    def to_camera(self) -> Camera:
        return Camera(**{k: getattr(self, k) for k in type(self).model_fields})


class RolloutMsg(BaseModel):
    """A ``view_core.model.RolloutResult``; arrays as there (object_pixels and waypoint_depth_m may hold NaN),
    frames and the waypoint views only when they were asked for.
    """

    model_config = Msg.model_config
    ee_positions_m: Rows3
    object_positions_m: Rows3
    holding: RowsBool
    object_start_m: Vec3
    object_final_m: Vec3
    object_upright: bool
    object_lost: bool
    object_pixels: Pixels | None
    sim_steps: int = Field(ge=0, lt=_INT64)
    duration_s: Finite = Field(ge=0)
    frames: Frames | None
    view_rows: Rows_ | None = None
    waypoint_rgb: WaypointRgb | None = None
    waypoint_depth_m: WaypointDepth | None = None
    fingers_blocked: RowsBool | None = None
    info: Annotated[dict[str, Any], PlainValidator(_check_plain)]

    def to_rollout(self) -> RolloutResult:
        return RolloutResult(
            ee_positions_m=self.ee_positions_m,
            object_positions_m=self.object_positions_m,
            holding=self.holding,
            object_start_m=self.object_start_m,
            object_final_m=self.object_final_m,
            object_upright=self.object_upright,
            object_lost=self.object_lost,
            object_pixels=self.object_pixels,
            sim_steps=self.sim_steps,
            duration_s=self.duration_s,
            frames=self.frames,
            view_rows=None if self.view_rows is None else np.asarray(self.view_rows, dtype=np.int64),
            waypoint_rgb=self.waypoint_rgb,
            waypoint_depth_m=self.waypoint_depth_m,
            fingers_blocked=self.fingers_blocked,
            info=dict(self.info),
        )


# requests ---
class InfoRequest(Msg):
    """What the robot is: workspace, home, camera, limits (a client asks once, on connect)."""

    KIND: ClassVar[str] = "info"
    kind: Literal["info"]


class StateRequest(Msg):
    """What the robot is doing now (answered while it moves)."""

    KIND: ClassVar[str] = "state"
    kind: Literal["state"]


class ExecuteRequest(Msg):
    """Run ``plan`` from home. speed_mps / accel_mps2: the TCP's, None for the host's defaults (each at most the
    host's limit); render: return a video of the execution; waypoint_frames: the camera's RGB-D view at each
    waypoint (True) or at the rows listed.
    """

    KIND: ClassVar[str] = "execute"
    kind: Literal["execute"]
    client_id: Id
    plan: PlanMsg
    render: bool = False
    waypoint_frames: bool | Rows_ = False
    speed_mps: Annotated[Finite, Field(gt=0)] | None = None
    accel_mps2: Annotated[Finite, Field(gt=0)] | None = None


class HomeRequest(Msg):
    KIND: ClassVar[str] = "home"
    kind: Literal["home"]
    client_id: Id


class ResetRequest(Msg):
    """Arm home and the scene set up (by the host itself, or by a person who then sends ``reset-done``)."""

    KIND: ClassVar[str] = "reset"
    kind: Literal["reset"]
    client_id: Id
    seed: Annotated[int, Field(ge=-_INT64, lt=_INT64)] | None = None
    scene: SceneMsg | None = None


class ResetDoneRequest(Msg):
    """A person says the scene is set up (from a phone, a laptop or the host's terminal)."""

    KIND: ClassVar[str] = "reset-done"
    kind: Literal["reset-done"]
    who: Id


class StopRequest(Msg):
    """Stop the running motion now (a client that is interrupted sends it before it exits); answered at once,
    ``DoneReply`` whether or not anything was moving.
    """

    KIND: ClassVar[str] = "stop"
    kind: Literal["stop"]
    client_id: Id


# replies ---
class InfoReply(Msg):
    KIND: ClassVar[str] = "info"
    kind: Literal["info"]
    name: Id
    backend: Text
    workspace_lower_m: Vec3
    workspace_upper_m: Vec3
    home_position_m: Vec3
    camera: CameraMsg | None
    limits: dict[str, Any]
    reset_mode: Literal["auto", "person"]
    #: what a person must set up before sending reset-done (None: the host resets itself)
    reset_instructions: Text | None = None

    @model_validator(mode="after")
    def _limits(self) -> InfoReply:
        Limits.parse("InfoReply.limits", self.limits)
        return self


class StateReply(Msg):
    """busy: a command runs (``command``, for ``client_id``); ee_position_m / gripper_closed: where the arm was
    last known to be (None before the first command); faults, safety_mode: the backend's; last_abort: why the
    last stopped motion stopped.
    """

    KIND: ClassVar[str] = "state"
    kind: Literal["state"]
    busy: bool
    command: Text | None
    client_id: Id | None
    ee_position_m: Vec3 | None
    gripper_closed: bool | None
    faults: list[Text] = Field(max_length=100)
    safety_mode: Text
    waiting_for_reset: bool
    executions: int = Field(ge=0)
    aborts: int = Field(ge=0)
    last_abort: Text | None


class ExecuteReply(Msg):
    """wall_s: the host's wall time for the command, validation to result."""

    KIND: ClassVar[str] = "execute"
    kind: Literal["execute"]
    result: RolloutMsg
    wall_s: Finite = Field(ge=0)


class DoneReply(Msg):
    """A home, reset, reset-done or stop finished; ``what`` names it; ``stopped``: a stop found a motion to stop."""

    KIND: ClassVar[str] = "done"
    kind: Literal["done"]
    what: Literal["home", "reset", "reset-done", "stop"]
    stopped: bool | None = None


class ErrorReply(Msg):
    """code: one of ``ERROR_CODES``; field: what the error is about (a message field, a limit), or None."""

    KIND: ClassVar[str] = "error"
    kind: Literal["error"]
    code: Literal["invalid", "limit", "busy", "aborted", "timeout", "state", "fault", "internal"]
    field: Text | None
    message: Text


REQUESTS: dict[str, type[Msg]] = {
    m.KIND: m
    for m in (InfoRequest, StateRequest, ExecuteRequest, HomeRequest, ResetRequest, ResetDoneRequest, StopRequest)
}
#: the reply kind expected for each request kind
REPLIES: dict[str, type[Msg]] = {
    "info": InfoReply,
    "state": StateReply,
    "execute": ExecuteReply,
    "home": DoneReply,
    "reset": DoneReply,
    "reset-done": DoneReply,
    "stop": DoneReply,
}


# encoding and decoding ---
def _no_ext(code: int, data: bytes) -> Any:
    raise WireError(f"msgpack extension type {code} is not allowed", field="(message)")


def pack(kind: str, **fields: Any) -> bytes:
    """The msgpack bytes of message ``kind`` with ``fields`` (already wire values: arrays as ``array_to_wire``)."""
    return msgpack.packb({"v": VERSION, "kind": kind, **fields}, use_bin_type=True)


def unpack(data: bytes, *, max_bytes: int) -> dict[str, Any]:
    """The message map in ``data`` with its version checked; WireError naming what is wrong."""
    if not isinstance(data, bytes | bytearray | memoryview):
        raise WireError(f"expected bytes, got {type(data).__name__}", field="(message)")
    if len(data) > max_bytes:
        raise WireError(f"{len(data)} bytes is more than the {max_bytes} allowed", field="(message)")
    try:
        msg = msgpack.unpackb(bytes(data), raw=False, strict_map_key=True, ext_hook=_no_ext, use_list=True)
    except WireError:
        raise
    except Exception as exc:  # msgpack raises several types (ExtraData, FormatError, StackError, ValueError...)
        raise WireError(f"not a msgpack message ({type(exc).__name__}: {str(exc)[:200]})", field="(message)") from None
    if not isinstance(msg, dict):
        raise WireError(f"expected a map, got {type(msg).__name__}", field="(message)")
    v = msg.get("v")
    if type(v) is not int or v != VERSION:
        raise WireError(f"unsupported version {str(v)[:40]!r}; this host speaks version {VERSION}", field="v")
    return msg


def _validate(model: type[Msg], msg: dict[str, Any]) -> Msg:
    try:
        return model.model_validate(msg)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = list(first["loc"])
        text = str(first["msg"]).removeprefix("Value error, ")
        # a model-level check names its field first ("gripper: 2 commands for 3 waypoints")
        head, _, rest = text.partition(": ")
        if first["type"] == "value_error" and rest and head.isidentifier():
            loc.append(head)
            text = rest
        if first["type"] == "extra_forbidden":
            text = "unknown field"
        raise WireError(text[:MAX_TEXT_CHARS], field=_loc(tuple(loc))) from None


def _decode(data: bytes, kind: str, table: dict[str, type[Msg]], max_bytes: int) -> Msg:
    msg = unpack(data, max_bytes=max_bytes)
    got = msg.get("kind")
    if got == "error" and table is REPLIES:
        return _validate(ErrorReply, msg)
    expected = table[kind].KIND
    if got != expected:
        raise WireError(f"expected kind {expected!r}, got {str(got)[:40]!r}", field="kind")
    return _validate(table[kind], msg)


def decode_request(data: bytes, kind: str) -> Msg:
    """The request of ``kind`` ("execute", ...) in ``data``, validated; WireError naming the field otherwise."""
    return _decode(data, kind, REQUESTS, MAX_REQUEST_BYTES)


def decode_reply(data: bytes, kind: str) -> Msg:
    """The reply to a request of ``kind`` in ``data`` (or an ErrorReply), validated; WireError otherwise."""
    return _decode(data, kind, REPLIES, MAX_REPLY_BYTES)


def error_reply(code: str, message: str, field: str | None = None) -> bytes:
    """An ErrorReply's bytes (the message cut to ``MAX_TEXT_CHARS``)."""
    return pack(
        "error", code=code, field=None if field is None else field[:MAX_TEXT_CHARS], message=message[:MAX_TEXT_CHARS]
    )


# domain objects -> wire values ---
def plan_to_wire(plan: Plan) -> dict[str, Any]:
    return {
        "positions_m": array_to_wire(np.asarray(plan.positions_m, dtype=np.float64)),
        "gripper": array_to_wire(np.asarray(plan.gripper, dtype=np.float64)),
        "index": [int(i) for i in plan.index],
    }


def scene_to_wire(scene: Scene) -> dict[str, Any]:
    out: dict[str, Any] = {
        "object_position_m": array_to_wire(np.asarray(scene.object_position_m, dtype=np.float64)),
        "object_yaw_rad": float(scene.object_yaw_rad),
    }
    if scene.others:
        out["others"] = [
            {
                "name": o.name,
                "shape": o.shape,
                "size_m": [float(v) for v in o.size_m],
                "rgba": [float(v) for v in o.rgba],
                "position_m": array_to_wire(np.asarray(o.position_m, dtype=np.float64)),
                "yaw_rad": float(o.yaw_rad),
                "role": o.role,
            }
            for o in scene.others
        ]
    return out


def camera_to_wire(camera: Camera) -> dict[str, Any]:
    return {
        "width_px": int(camera.width_px),
        "height_px": int(camera.height_px),
        "fx_px": float(camera.fx_px),
        "fy_px": float(camera.fy_px),
        "cx_px": float(camera.cx_px),
        "cy_px": float(camera.cy_px),
        "world_from_camera": array_to_wire(np.asarray(camera.world_from_camera, dtype=np.float64)),
    }


def rollout_to_wire(result: RolloutResult) -> dict[str, Any]:
    frames = None if result.frames is None else np.asarray(result.frames, dtype=np.uint8)
    return {
        "ee_positions_m": array_to_wire(np.asarray(result.ee_positions_m, dtype=np.float64)),
        "object_positions_m": array_to_wire(np.asarray(result.object_positions_m, dtype=np.float64)),
        "holding": array_to_wire(np.asarray(result.holding, dtype=bool)),
        "object_start_m": array_to_wire(np.asarray(result.object_start_m, dtype=np.float64)),
        "object_final_m": array_to_wire(np.asarray(result.object_final_m, dtype=np.float64)),
        "object_upright": bool(result.object_upright),
        "object_lost": bool(result.object_lost),
        "object_pixels": _maybe(None if result.object_pixels is None else np.asarray(result.object_pixels, float)),
        "sim_steps": int(result.sim_steps),
        "duration_s": float(result.duration_s),
        "frames": _maybe(frames),
        "view_rows": None if result.view_rows is None else [int(r) for r in result.view_rows],
        "waypoint_rgb": _maybe(None if result.waypoint_rgb is None else np.asarray(result.waypoint_rgb, np.uint8)),
        "waypoint_depth_m": _maybe(
            None if result.waypoint_depth_m is None else np.asarray(result.waypoint_depth_m, np.float32)
        ),
        "fingers_blocked": _maybe(
            None if result.fingers_blocked is None else np.asarray(result.fingers_blocked, dtype=bool)
        ),
        "info": _plain(dict(result.info), "result.info"),
    }
