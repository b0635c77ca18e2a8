"""Host and client configuration: frozen pydantic models (``view_core.params.Params``: strict, finite, no unknown
keys), read from TOML files.

``ZenohSettings`` is the ``[zenoh]`` table both sides share: peer (default) or client mode, the endpoints to listen on
and connect to ("tcp/127.0.0.1:7447"; a router's address in client mode), multicast scouting (off by default, so a
host is only reached where its endpoints say) and the link lease: a peer that stops answering for ``lease_ms`` is
dropped, so a vanished or frozen client stops the arm within about that time.

Authentication (both optional, both may be on): ``[zenoh.auth]``, Zenoh's user/password (``transport/auth/usrpwd``:
the host holds a ``dictionary_file`` of ``user:password`` lines, a client its ``user`` and ``password_file``), and
``[zenoh.tls]``, mutual TLS (``transport/link/tls``: one root CA, the host's listen certificate and key, a client's
connect certificate and key, ``enable_mtls``; endpoints then are ``tls/...``). The host's ``[access]`` table names
who may command the arm (``operators``) and who may only read its info and state (``observers``); the host turns it
into Zenoh's ``access_control`` policy (``viewil_robot.transport.access_control``), matching an identity by its
certificate's common name and/or its user name, whichever authentication is on. ``python -m viewil_robot.certs DIR``
writes test credentials. The host's ``[camera]`` table (``CameraSettings``) configures an ``ur-rtde`` host's RealSense
camera. Relative file paths in a config file are relative to that file's folder.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from view_core.errors import ConfigError
from view_core.params import Params, parse_params
from viewil_robot.limits import Limits

__all__ = [
    "ZenohSettings",
    "UserPasswordSettings",
    "TlsSettings",
    "AccessSettings",
    "SimBackendConfig",
    "UrRtdeBackendConfig",
    "ResetSettings",
    "CameraSettings",
    "HostConfig",
    "ClientConfig",
    "read_toml",
    "check_files",
    "load_host_config",
    "load_client_config",
    "ID_PATTERN",
]

#: an id: what a robot, a client or a person is called (also part of zenoh key expressions)
ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"
#: a zenoh locator: protocol/address (tcp/127.0.0.1:7447, tcp/[::1]:7447, tls/host:7447, udp/..., quic/...)
ENDPOINT_PATTERN = r"^(tcp|udp|tls|quic|ws|unixsock-stream)/[^\s]{1,250}$"
Endpoint = Annotated[str, Field(pattern=ENDPOINT_PATTERN)]


Path_ = Annotated[str, Field(min_length=1, max_length=4096)]


def _resolved(path: str | None, base: Path | None) -> str | None:
    if path is None or base is None:
        return path
    p = Path(path).expanduser()
    return str(p if p.is_absolute() else (base / p).resolve())


class UserPasswordSettings(Params):
    """Zenoh user/password authentication (``transport/auth/usrpwd``).

    A client sets ``user`` and ``password_file`` (a file holding the password alone; ``password`` inline is accepted
    for tests) and is admitted only by a host whose ``dictionary_file`` (``user:password`` lines, or
    ``user:<sha256 hex of the password>``) lists it; a peer that presents nothing or a wrong password gets no session.
    """

    user: str | None = Field(None, pattern=ID_PATTERN, description="this side's user name (a client's identity)")
    password_file: Path_ | None = Field(None, description="file holding this side's password")
    password: str | None = Field(None, min_length=1, max_length=1024, description="the password inline (tests)")
    dictionary_file: Path_ | None = Field(None, description="the host's file of accepted user:password lines")

    @model_validator(mode="after")
    def _complete(self) -> UserPasswordSettings:
        if self.password is not None and self.password_file is not None:
            raise ValueError("give password or password_file, not both")
        has_password = self.password is not None or self.password_file is not None
        if (self.user is None) != (not has_password):
            raise ValueError("user and a password (password_file) come together")
        if self.user is None and self.dictionary_file is None:
            raise ValueError("set user and password_file (a client), dictionary_file (a host), or both")
        return self

    def secret(self) -> str | None:
        """The password (read from ``password_file``, its surrounding whitespace stripped)."""
        if self.password_file is None:
            return self.password
        text = _read_text(self.password_file, "zenoh.auth.password_file").strip()
        if not text:
            raise ConfigError(f"zenoh.auth.password_file: {self.password_file} is empty", key="password_file")
        return text

    def resolve(self, base: Path | None) -> UserPasswordSettings:
        return self.model_copy(
            update={
                "password_file": _resolved(self.password_file, base),
                "dictionary_file": _resolved(self.dictionary_file, base),
            }
        )


class TlsSettings(Params):
    """Mutual TLS (``transport/link/tls``): PEM files. The host sets ``listen_certificate`` / ``listen_private_key``,
    a client ``connect_certificate`` / ``connect_private_key``; both the ``root_ca_certificate`` that signed the
    other side's certificate. With ``enable_mtls`` (the default) a peer without a certificate from that CA gets no
    session; ``verify_name_on_connect``: a client checks that the host's certificate names the address it dials.
    """

    root_ca_certificate: Path_ = Field(description="the CA certificate both sides' certificates are signed by")
    listen_certificate: Path_ | None = Field(None, description="the host's certificate")
    listen_private_key: Path_ | None = Field(None, description="the host's private key")
    connect_certificate: Path_ | None = Field(None, description="a client's certificate")
    connect_private_key: Path_ | None = Field(None, description="a client's private key")
    enable_mtls: bool = Field(True, description="each side must present a certificate from the CA")
    verify_name_on_connect: bool = Field(True, description="the host's certificate must name the dialled address")

    @model_validator(mode="after")
    def _pairs(self) -> TlsSettings:
        for side in ("listen", "connect"):
            cert, key = getattr(self, f"{side}_certificate"), getattr(self, f"{side}_private_key")
            if (cert is None) != (key is None):
                raise ValueError(f"{side}_certificate and {side}_private_key come together")
        return self

    def resolve(self, base: Path | None) -> TlsSettings:
        names = ("root_ca_certificate", "listen_certificate", "listen_private_key", "connect_certificate")
        return self.model_copy(update={k: _resolved(getattr(self, k), base) for k in (*names, "connect_private_key")})


class ZenohSettings(Params):
    """The zenoh session: ``mode``, ``listen`` / ``connect`` endpoints, ``multicast_scouting``, ``lease_ms``, and
    the optional ``auth`` (user/password) and ``tls`` (mutual TLS) of the module docstring.
    """

    mode: Literal["peer", "client"] = Field("peer", description="peer-to-peer, or client of a zenoh router")
    listen: tuple[Endpoint, ...] = Field((), max_length=16, description="endpoints to listen on")
    connect: tuple[Endpoint, ...] = Field((), max_length=16, description="endpoints to connect to")
    multicast_scouting: bool = Field(False, description="find peers by UDP multicast (off: only the endpoints)")
    lease_ms: int = Field(1000, ge=100, le=60_000, description="a silent peer is dropped after this long")
    auth: UserPasswordSettings | None = Field(None, description="user/password authentication")
    tls: TlsSettings | None = Field(None, description="mutual TLS")

    @model_validator(mode="after")
    def _tls_endpoints(self) -> ZenohSettings:
        secure = ("tls/", "quic/")
        for side in ("listen", "connect"):
            for ep in getattr(self, side):
                if self.tls is not None and not ep.startswith(secure):
                    raise ValueError(f"{side}: {ep!r} is not a tls/ (or quic/) endpoint, but [zenoh.tls] is set")
                if self.tls is None and ep.startswith(secure):
                    raise ValueError(f"{side}: {ep!r} needs a [zenoh.tls] table (certificates)")
        if self.tls is not None and self.tls.enable_mtls:
            if self.listen and self.tls.listen_certificate is None:
                raise ValueError("tls: listening with mutual TLS needs listen_certificate and listen_private_key")
            if self.connect and self.tls.connect_certificate is None:
                raise ValueError("tls: connecting with mutual TLS needs connect_certificate and connect_private_key")
        return self

    def resolve(self, base: Path | None) -> ZenohSettings:
        """A copy whose relative file paths are taken relative to ``base`` (a config file's folder)."""
        return self.model_copy(
            update={
                "auth": None if self.auth is None else self.auth.resolve(base),
                "tls": None if self.tls is None else self.tls.resolve(base),
            }
        )

    def files(self) -> dict[str, str]:
        """The files this session reads, by config field (checked before zenoh opens, for a clear message)."""
        out: dict[str, str] = {}
        for table, obj in (("auth", self.auth), ("tls", self.tls)):
            if obj is None:
                continue
            for k in type(obj).model_fields:
                value = getattr(obj, k)
                if k.endswith(("_file", "_certificate", "_private_key")) and isinstance(value, str):
                    out[f"zenoh.{table}.{k}"] = value
        return out

    def zenoh_json(self) -> dict[str, str]:
        """The zenoh config keys and their JSON5 values (``zenoh.Config.insert_json5``)."""
        out = {
            "mode": json.dumps(self.mode),
            "listen/endpoints": json.dumps(list(self.listen)),
            "connect/endpoints": json.dumps(list(self.connect)),
            "scouting/multicast/enabled": json.dumps(self.multicast_scouting),
            "transport/link/tx/lease": json.dumps(self.lease_ms),
        }
        if self.auth is not None:
            usrpwd = "transport/auth/usrpwd"
            secret = self.auth.secret()
            if self.auth.user is not None and secret is not None:
                out[f"{usrpwd}/user"] = json.dumps(self.auth.user)
                out[f"{usrpwd}/password"] = json.dumps(secret)
            if self.auth.dictionary_file is not None:
                out[f"{usrpwd}/dictionary_file"] = json.dumps(self.auth.dictionary_file)
        if self.tls is not None:
            tls = "transport/link/tls"
            for k in type(self.tls).model_fields:
                value = getattr(self.tls, k)
                if value is not None:
                    out[f"{tls}/{k}"] = json.dumps(value)
        return out


class AccessSettings(Params):
    """``[access]``: who may do what on this host (Zenoh ``access_control``, default deny).

    operators: the identities that may send execute, home, reset, reset-done and stop (and read); observers: the
    identities that may only read info and state. An identity is a certificate common name (with ``[zenoh.tls]``)
    and/or a user name (with ``[zenoh.auth]``): with both on, a peer must match on both. Anyone else that gets a
    session is denied everything.
    """

    enabled: bool = Field(True, description="apply the policy (off: every authenticated peer may do everything)")
    operators: tuple[Annotated[str, Field(pattern=ID_PATTERN)], ...] = Field(
        (), max_length=64, description="identities that may command the arm"
    )
    observers: tuple[Annotated[str, Field(pattern=ID_PATTERN)], ...] = Field(
        (), max_length=64, description="identities that may read info and state only"
    )

    @model_validator(mode="after")
    def _disjoint(self) -> AccessSettings:
        both = sorted(set(self.operators) & set(self.observers))
        if both:
            raise ValueError(f"{', '.join(both)} listed both as operator and as observer")
        if self.enabled and not self.operators:
            raise ValueError("operators: at least one identity may command the arm when access control is on")
        return self


class SimBackendConfig(Params):
    """The ``sim`` backend: a Robot created through the registry by name, with its parameters.

    pace_real_time: hold each execution's reply until its simulated duration has passed on the clock, in 20 ms
    steps, so a client sees the timing of a real arm and a stop (client lost, time exceeded) lands mid-motion.
    """

    kind: Literal["sim"] = "sim"
    robot: str = Field("pybullet-panda", min_length=1, max_length=200, description="a registered robot plugin")
    robot_params: dict[str, Any] = Field(default_factory=dict, description="its parameters")
    pace_real_time: bool = Field(False, description="deliver results no faster than the simulated motion")


class UrRtdeBackendConfig(Params):
    """The ``ur-rtde`` backend: a UR arm through ur_rtde's RTDE interfaces, a Robotiq gripper through its URCap
    socket (``viewil_robot.ur_rtde_backend``; ``examples/robot/host-ur10.toml`` documents each field).
    """

    kind: Literal["ur-rtde"]
    robot_ip: str = Field(min_length=1, max_length=253, description="the UR controller's address")
    rtde_frequency_hz: float = Field(500.0, gt=0, le=500, description="RTDE update rate (UR10e: up to 500)")
    home_position_m: tuple[float, float, float] = Field(description="the TCP at home, metres, base frame")
    tool_rotvec_rad: tuple[float, float, float] = Field(
        description="the TCP's fixed orientation for every waypoint, a rotation vector (radians, base frame)"
    )
    workspace_lower_m: tuple[float, float, float] = Field(description="where the arm may go, lower corner")
    workspace_upper_m: tuple[float, float, float] = Field(description="upper corner")
    blend_m: float = Field(0.01, ge=0, le=0.1, description="blend radius between waypoints (capped per segment)")
    home_speed_mps: float = Field(0.1, gt=0, le=1.0, description="TCP speed of the move home (within the limits)")
    home_accel_mps2: float = Field(0.5, gt=0, le=5.0, description="TCP acceleration of the move home")
    watchdog_min_hz: float = Field(10.0, gt=0, le=500, description="ur_rtde watchdog: stop without kicks this often")
    poll_s: float = Field(0.008, gt=0, le=0.1, description="how often a motion checks its stop and the arm's state")
    stop_decel_mps2: float = Field(2.0, gt=0, le=10, description="stopL's deceleration, m/s^2")
    gripper: Literal["robotiq", "none"] = Field("robotiq", description="the gripper (Robotiq over the URCap socket)")
    gripper_port: int = Field(63352, ge=1, le=65535, description="the Robotiq URCap's socket port")
    gripper_open_pos: int = Field(0, ge=0, le=255, description="Robotiq position of command 0 (open)")
    gripper_closed_pos: int = Field(255, ge=0, le=255, description="Robotiq position of command 1 (closed)")
    gripper_speed: int = Field(255, ge=0, le=255, description="Robotiq speed (0-255)")
    gripper_force: int = Field(100, ge=0, le=255, description="Robotiq force (0-255)")
    gripper_timeout_s: float = Field(5.0, gt=0, le=60, description="the longest one gripper motion may take")
    connect_timeout_s: float = Field(5.0, gt=0, le=120, description="gripper socket connect / reply timeout")
    grasp_check_m: float = Field(
        0.03,
        ge=0,
        le=0.2,
        description="with waypoint views, a closed grasp is lifted this far (within the workspace) before its view, "
        "so the camera sees whether the object came with the hand (as the sim's grasp_check_m)",
    )


#: the recording files librealsense plays back as a device: ROS 1 bags and (librealsense 2.59) ROS 2 sqlite bags
PLAYBACK_SUFFIXES = (".bag", ".db3")
#: ``[camera].hole_filling`` -> librealsense's ``holes_fill`` option (None: no filter)
HOLE_FILLING = {"none": None, "fill_from_left": 0, "farthest": 1, "nearest": 2}
Row4 = Annotated[list[float], Field(min_length=4, max_length=4)]


class CameraSettings(Params):
    """``[camera]``: the RealSense camera of an ``ur-rtde`` host (``viewil_robot.realsense_camera``).

    serial: the device's serial number, or "first" (the only one connected). width_px / height_px / fps: the colour
    stream, which is also the views' size (depth is aligned to it); depth_width_px / depth_height_px: the depth
    stream's (default: the colour's). The camera-to-base extrinsics come from ``extrinsics_file`` (what ``viewil
    calibrate`` writes: a recording's ``recording.json``, whose ``base_from_camera`` is read, or a JSON file holding
    that key or a bare 4 x 4 list) or inline as ``base_from_camera``; exactly one of the two. hole_filling: the
    librealsense hole-filling filter's mode on the aligned depth ("none": holes stay NaN). warmup_frames: framesets
    dropped after the stream starts (auto-exposure settles). frame_timeout_s: a camera that delivers no frameset
    with depth and colour for this long has failed (a motion that needs it is stopped). video_hz: the rate of an
    execution's video (``render``). playback: a ``.bag`` / ``.db3`` recording played back in real time in place of
    the device (a dry run of the host; the tests); playback_repeat: loop it (off: it plays once, then the camera
    times out).
    """

    serial: str = Field("first", pattern=r"^(first|[A-Za-z0-9_-]{1,64})$", description='serial number or "first"')
    width_px: int = Field(640, ge=16, le=4096, description="colour stream (and views) width")
    height_px: int = Field(480, ge=16, le=4096, description="colour stream (and views) height")
    fps: int = Field(30, ge=1, le=300, description="frame rate of both streams")
    depth_width_px: int | None = Field(None, ge=16, le=4096, description="depth stream width (None: width_px)")
    depth_height_px: int | None = Field(None, ge=16, le=4096, description="depth stream height (None: height_px)")
    extrinsics_file: Path_ | None = Field(None, description="camera-to-base transform: viewil calibrate's output")
    base_from_camera: Annotated[list[Row4], Field(min_length=4, max_length=4)] | None = Field(
        None, description="or the 4 x 4 inline (rows)"
    )
    hole_filling: Literal["none", "fill_from_left", "farthest", "nearest"] = Field(
        "farthest", description="librealsense hole filling on the aligned depth"
    )
    warmup_frames: int = Field(30, ge=0, le=10_000, description="framesets dropped after the stream starts")
    frame_timeout_s: float = Field(1.0, gt=0, le=60, description="no frameset this long: the camera failed")
    video_hz: float = Field(10.0, gt=0, le=300, description="frame rate of an execution's video")
    playback: Path_ | None = Field(None, description="a .bag / .db3 recording played back in place of the device")
    playback_repeat: bool = Field(True, description="loop the playback")

    @model_validator(mode="after")
    def _complete(self) -> CameraSettings:
        if (self.extrinsics_file is None) == (self.base_from_camera is None):
            raise ValueError(
                "extrinsics_file: give the camera-to-base extrinsics as extrinsics_file (viewil calibrate's "
                "recording.json) or as base_from_camera, exactly one of them"
            )
        if self.playback is not None and not self.playback.lower().endswith(PLAYBACK_SUFFIXES):
            raise ValueError(f"playback: expected a RealSense recording ({' or '.join(PLAYBACK_SUFFIXES)})")
        if self.playback is not None and self.serial != "first":
            raise ValueError('serial: a playback stands in for the device; leave serial out (or "first")')
        return self

    def resolve(self, base: Path | None) -> CameraSettings:
        return self.model_copy(
            update={
                "extrinsics_file": _resolved(self.extrinsics_file, base),
                "playback": _resolved(self.playback, base),
            }
        )

    def extrinsics(self) -> np.ndarray:
        """(4, 4) float64 base_from_camera (Camera.world_from_camera), read and checked to be rigid; ConfigError
        naming ``camera.extrinsics_file`` (or ``camera.base_from_camera``) otherwise.
        """
        if self.extrinsics_file is None:
            return _rigid(self.base_from_camera, "camera.base_from_camera")
        field = "camera.extrinsics_file"
        text = _read_text(self.extrinsics_file, field)
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise ConfigError(f"{field}: {self.extrinsics_file} is not JSON: {exc}", key="extrinsics_file") from None
        if isinstance(data, dict):
            if "base_from_camera" not in data:
                raise ConfigError(
                    f"{field}: {self.extrinsics_file} has no base_from_camera (keys: {', '.join(sorted(data))}); "
                    "run viewil calibrate on a recording of this camera",
                    key="extrinsics_file",
                )
            data = data["base_from_camera"]
        return _rigid(data, f"{field} ({self.extrinsics_file})")


def _rigid(value: Any, field: str) -> np.ndarray:
    """``value`` as a (4, 4) rigid transform (a rotation and a translation), or ConfigError naming ``field``."""
    key = field.split(" ", 1)[0].rsplit(".", 1)[-1]
    try:
        T = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        T = np.zeros(0)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ConfigError(f"{field}: expected a 4 x 4 transform of finite numbers, got {str(value)[:200]}", key=key)
    R = T[:3, :3]
    if not (np.allclose(T[3], [0, 0, 0, 1]) and np.allclose(R.T @ R, np.eye(3), atol=1e-4) and np.linalg.det(R) > 0):
        raise ConfigError(f"{field}: not a rigid transform (a rotation and a translation): {T.tolist()}", key=key)
    return T


class ResetSettings(Params):
    """auto: the backend sets the scene itself (sim); person: the host homes the arm and waits for a person's
    ``reset-done`` (at most ``wait_s``), which may come as a message or, with ``prompt`` and a terminal, as Enter
    pressed at the host; ``instructions``: what the person is told to set up (shown by the host and the client).
    """

    mode: Literal["auto", "person"] = "auto"
    wait_s: float = Field(900.0, gt=0, le=86_400)
    prompt: bool = Field(True, description="person mode: also ask on the host's terminal (when it has one)")
    instructions: str | None = Field(None, max_length=1000, description="what the person sets up between rollouts")


class HostConfig(Params):
    """``viewil robot-host --config host.toml``: the robot's ``name`` (key prefix ``viewil/robots/<name>``), the
    zenoh session, the backend, the limits, the reset mode, who may do what, and (``ur-rtde``) the camera.
    """

    name: str = Field(pattern=ID_PATTERN)
    zenoh: ZenohSettings = Field(default_factory=lambda: ZenohSettings(listen=("tcp/127.0.0.1:7447",)))
    backend: Annotated[SimBackendConfig | UrRtdeBackendConfig, Field(discriminator="kind")] = Field(
        default_factory=SimBackendConfig
    )
    limits: Limits
    reset: ResetSettings = Field(default_factory=ResetSettings)
    access: AccessSettings | None = Field(None, description="who may command, who may only read")
    camera: CameraSettings | None = Field(None, description="the ur-rtde backend's RealSense camera")

    @model_validator(mode="after")
    def _real_arm(self) -> HostConfig:
        b = self.backend
        if isinstance(b, UrRtdeBackendConfig):
            if self.reset.mode != "person":
                raise ValueError('reset.mode: a real arm cannot set its scene: use "person"')
            if b.home_speed_mps > self.limits.max_tcp_speed_mps or b.home_accel_mps2 > self.limits.max_tcp_accel_mps2:
                raise ValueError("backend.home_speed_mps / home_accel_mps2: above the limits' maxima")
            lo, hi = np.array(self.limits.workspace_lower_m), np.array(self.limits.workspace_upper_m)
            if np.any(np.array(b.home_position_m) < lo) or np.any(np.array(b.home_position_m) > hi):
                raise ValueError(f"backend.home_position_m {b.home_position_m} lies outside the limits' workspace")
        return self

    @model_validator(mode="after")
    def _camera(self) -> HostConfig:
        if self.camera is not None and not isinstance(self.backend, UrRtdeBackendConfig):
            raise ValueError(
                "camera: [camera] is the ur-rtde backend's RealSense camera; the sim backend renders its own"
            )
        return self

    @model_validator(mode="after")
    def _authenticated(self) -> HostConfig:
        if self.access is not None and self.access.enabled:
            z = self.zenoh
            if not (z.tls is not None and z.tls.enable_mtls) and not (z.auth and z.auth.dictionary_file):
                raise ValueError(
                    "access: an access policy needs authenticated identities: [zenoh.tls] with enable_mtls "
                    "(certificate common names) and/or [zenoh.auth] with a dictionary_file (user names)"
                )
        return self


class ClientConfig(Params):
    """The ``ur10-zenoh`` client: which robot, how to reach it, how long to wait.

    connect_timeout_s: for the host's first answer in ``connect()``; request_timeout_s: state, info, home;
    execute_timeout_s: one plan's execution; reset_timeout_s: a reset (a person may take minutes).
    speed_mps / accel_mps2: asked of the host for every plan (None: the host's defaults).
    """

    robot_name: str = Field("sim", pattern=ID_PATTERN)
    zenoh: ZenohSettings = Field(default_factory=lambda: ZenohSettings(connect=("tcp/127.0.0.1:7447",)))
    connect_timeout_s: float = Field(10.0, gt=0, le=3600)
    request_timeout_s: float = Field(5.0, gt=0, le=3600)
    execute_timeout_s: float = Field(300.0, gt=0, le=86_400)
    reset_timeout_s: float = Field(900.0, gt=0, le=86_400)
    speed_mps: float | None = Field(None, gt=0)
    accel_mps2: float | None = Field(None, gt=0)


def _read_text(path: str, field: str) -> str:
    try:
        return Path(path).read_text()
    except OSError as exc:
        raise ConfigError(f"{field}: cannot read {path}: {exc.strerror or exc}", key=field.rsplit(".", 1)[-1]) from exc


def check_files(settings: ZenohSettings) -> None:
    """ConfigError naming the field when a credential file the session needs is missing."""
    for field, path in settings.files().items():
        if not Path(path).is_file():
            raise ConfigError(
                f"{field}: no such file {path} (test credentials: python -m viewil_robot.certs DIR)",
                key=field.rsplit(".", 1)[-1],
            )


def read_toml(path: str | Path) -> dict[str, Any]:
    """The TOML file's table; ConfigError naming the file when it is missing or not TOML."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}", source=str(p)) from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}", source=str(p)) from exc


def load_host_config(path: str | Path) -> HostConfig:
    """The host config in ``path``; ConfigError naming the file and the field."""
    config = parse_params(str(path), HostConfig, read_toml(path), source=str(path))
    base = Path(path).resolve().parent
    camera = None if config.camera is None else config.camera.resolve(base)
    return config.model_copy(update={"zenoh": config.zenoh.resolve(base), "camera": camera})


def load_client_config(path: str | Path | None, overrides: dict[str, Any] | None = None) -> ClientConfig:
    """The client config in ``path`` (None: the defaults) with ``overrides`` (top-level keys) applied."""
    values = read_toml(path) if path is not None else {}
    values.update(overrides or {})
    config = parse_params(
        str(path) if path else "ClientConfig", ClientConfig, values, source=str(path) if path else None
    )
    if path is None:
        return config
    return config.model_copy(update={"zenoh": config.zenoh.resolve(Path(path).resolve().parent)})
