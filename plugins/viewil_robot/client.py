"""``ZenohRobot``, the ``ur10-zenoh`` robot plugin: a ``view_core`` Robot whose arm is behind a ``RobotHost``.

``viewil learn --robot ur10-zenoh`` and campaigns use it exactly as they use ``pybullet-panda``: ``connect()`` opens a
zenoh session, declares the client's liveliness token (the host stops the arm when it goes) and fetches what the
robot is (workspace, home, camera, limits) from the host; ``reset`` / ``execute`` / ``home`` are requests to it;
``close()`` is safe twice. The results are the backend's, bit for bit (arrays travel as raw bytes).

A host that does not answer makes ``connect()`` raise ``RobotHostUnreachableError`` within ``connect_timeout_s``; a
host that goes away while a command waits (its liveliness token vanishes: it exited, crashed, or its link lease
expired) makes the command raise ``RobotHostLostError`` at once, and any command that gets no answer within its
timeout raises ``RobotRequestTimeoutError``: never a hang. The host's refusals arrive as ``RequestRefusedError``
(malformed or outside the limits: nothing moved), ``RobotBusyError`` and ``MotionAbortedError``.

Parameters (``ZenohRobotParams``): ``robot_config``, the path of a TOML file holding a ``ClientConfig``
(examples/robot/client.toml), and any of its fields to override it; reading that file is the only thing
construction does.
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import zenoh
from pydantic import Field

from view_core.errors import RobotNotConnectedError, ShapeError
from view_core.interfaces import Robot
from view_core.model import Box, Camera, Plan, RolloutResult, Scene
from view_core.params import Params
from viewil_robot import wire
from viewil_robot.config import ID_PATTERN, ClientConfig, load_client_config
from viewil_robot.errors import (
    MotionAbortedError,
    RemoteRobotError,
    RequestRefusedError,
    RobotBusyError,
    RobotHostLostError,
    RobotHostUnreachableError,
    RobotRequestTimeoutError,
    WireError,
)
from viewil_robot.transport import client_token, host_token, key, open_session

__all__ = ["ZenohRobot", "ZenohRobotParams"]

log = logging.getLogger("viewil_robot.client")
#: how long one attempt to reach the host waits in connect() before it tries again
PROBE_S = 0.5
#: a reply may arrive this long after zenoh's own query timeout
GRACE_S = 0.5
#: how often a waiting command looks at the host's liveliness
POLL_S = 0.05


class ZenohRobotParams(Params):
    """robot_config: a client TOML file (None: the defaults); every other field, when set, overrides the file."""

    robot_config: str | None = Field(None, max_length=4096, description="path of the client's TOML config")
    robot_name: str | None = Field(None, pattern=ID_PATTERN, description="the host's robot name")
    connect: tuple[str, ...] | None = Field(None, max_length=16, description="zenoh endpoints of the host or router")
    mode: Literal["peer", "client"] | None = Field(None, description="zenoh peer, or client of a router")
    connect_timeout_s: float | None = Field(None, gt=0, le=3600, description="wait this long for the host")
    request_timeout_s: float | None = Field(None, gt=0, le=3600, description="state, info, home")
    execute_timeout_s: float | None = Field(None, gt=0, le=86_400, description="one plan's execution")
    reset_timeout_s: float | None = Field(None, gt=0, le=86_400, description="a reset (a person may take minutes)")
    speed_mps: float | None = Field(None, gt=0, description="TCP speed asked for every plan (None: the host's)")
    accel_mps2: float | None = Field(None, gt=0, description="TCP acceleration asked for every plan")


_ERRORS: dict[str, type[RemoteRobotError]] = {
    "invalid": RequestRefusedError,
    "limit": RequestRefusedError,
    "busy": RobotBusyError,
    "aborted": MotionAbortedError,
    "timeout": MotionAbortedError,
}


class ZenohRobot(Robot):
    """A robot served by ``viewil robot-host`` (``viewil_robot.host``), reached over zenoh."""

    Params = ZenohRobotParams

    def __init__(self, **params: Any) -> None:
        self.params = ZenohRobotParams.parse(self, params)
        p = self.params
        overrides: dict[str, Any] = {
            k: getattr(p, k) for k in ClientConfig.model_fields if k != "zenoh" and getattr(p, k, None) is not None
        }
        self.config: ClientConfig = load_client_config(p.robot_config, overrides)
        zenoh_over = {k: getattr(p, k) for k in ("connect", "mode") if getattr(p, k) is not None}
        if zenoh_over:
            self.config = self.config.model_copy(update={"zenoh": self.config.zenoh.model_copy(update=zenoh_over)})
        self.client_id = f"client-{uuid.uuid4().hex[:16]}"
        self._session: zenoh.Session | None = None
        self._declared: list[Any] = []
        self._info: wire.InfoReply | None = None
        self._host_alive = threading.Event()
        self._host_losses = 0

    def __repr__(self) -> str:
        c = self.config
        return f"ZenohRobot(robot_name={c.robot_name!r}, connect={list(c.zenoh.connect)!r}, mode={c.zenoh.mode!r})"

    # lifecycle -------------------------------------------------------------------------------------------------
    def connect(self) -> None:
        """Open the session, declare the client's liveliness token, fetch the robot's description. Idempotent."""
        if self._session is not None:
            return
        name = self.config.robot_name
        session = open_session(self.config.zenoh)
        self._session = session
        try:
            self._declared.append(session.liveliness().declare_token(client_token(name, self.client_id)))
            self._declared.append(
                session.liveliness().declare_subscriber(host_token(name), self._on_host, history=True)
            )
            self._info = self._fetch_info()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Undeclare the token (the host sees the client go) and close the session. Safe to call twice."""
        session, self._session = self._session, None
        declared, self._declared = self._declared, []
        for obj in reversed(declared):
            try:
                obj.undeclare()
            except Exception:  # gone with the session already
                pass
        if session is not None:
            session.close()

    def _live(self, what: str) -> zenoh.Session:
        if self._session is None:
            raise RobotNotConnectedError(f"ZenohRobot.{what}: not connected to the robot host; call connect() first")
        return self._session

    def _described(self, what: str) -> wire.InfoReply:
        if self._info is None:
            raise RobotNotConnectedError(f"ZenohRobot.{what}: the host describes the robot; call connect() first")
        return self._info

    # the host's liveliness -------------------------------------------------------------------------------------
    def _on_host(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._host_alive.set()
        else:
            self._host_losses += 1
            self._host_alive.clear()

    def _fetch_info(self) -> wire.InfoReply:
        cfg = self.config
        deadline = time.monotonic() + cfg.connect_timeout_s
        while True:
            left = deadline - time.monotonic()
            try:
                reply = self._request("info", {}, timeout_s=max(0.05, min(PROBE_S, left)))
            except (RobotRequestTimeoutError, RobotHostLostError):
                reply = None
            if isinstance(reply, wire.InfoReply):
                return reply
            if time.monotonic() >= deadline:
                raise RobotHostUnreachableError(
                    f"no robot host answered on {key(cfg.robot_name, 'info')} within {cfg.connect_timeout_s} s "
                    f"(zenoh {cfg.zenoh.mode}, connect {', '.join(cfg.zenoh.connect) or '(none)'}); "
                    "is `viewil robot-host` running with that robot name and endpoint?"
                )
            time.sleep(POLL_S)

    # requests --------------------------------------------------------------------------------------------------
    def _request(self, kind: str, fields: dict[str, Any], *, timeout_s: float) -> wire.Msg:
        """Send request ``kind`` and wait for its one reply; the errors of the module docstring otherwise."""
        session = self._live(kind)
        name = self.config.robot_name
        payload = wire.pack(kind, **fields)
        replies: list[zenoh.Reply] = []
        done = threading.Event()

        def on_reply(reply: zenoh.Reply) -> None:
            replies.append(reply)
            done.set()

        losses = self._host_losses
        # run in zenoh's own thread (indirect=False): the callback only stores the reply, and a hop to a Python
        # thread costs ~0.25 ms per request
        handler = zenoh.handlers.Callback(on_reply, done.set, indirect=False)
        session.get(key(name, kind), handler, payload=payload, timeout=timeout_s)
        deadline = time.monotonic() + timeout_s + GRACE_S
        timed_out = False
        while not done.wait(POLL_S):
            if self._host_losses != losses:
                raise RobotHostLostError(
                    f"the robot host {name!r} went away during the {kind} (its liveliness token vanished)"
                )
            if time.monotonic() > deadline:
                timed_out = True
                break
        if not replies:
            if timed_out or time.monotonic() >= deadline - GRACE_S:
                raise RobotRequestTimeoutError(
                    f"the robot host {name!r} did not answer the {kind} within {timeout_s} s"
                )
            # zenoh ended the query early without an answer: no queryable of that robot is (any longer) reachable
            raise RobotHostLostError(f"the robot host {name!r} is not reachable: the {kind} ended without an answer")
        return self._decode(kind, replies[0])

    def _decode(self, kind: str, reply: zenoh.Reply) -> wire.Msg:
        ok = reply.ok
        data = ok.payload.to_bytes() if ok is not None else reply.err.payload.to_bytes()  # type: ignore[union-attr]
        try:
            msg = wire.decode_reply(data, kind)
        except WireError as exc:
            raise RemoteRobotError(f"the host's answer to the {kind} is not valid: {exc}", code="internal") from None
        if isinstance(msg, wire.ErrorReply):
            where = f" ({msg.field})" if msg.field else ""
            cls = _ERRORS.get(msg.code, RemoteRobotError)
            raise cls(f"robot host refused the {kind}{where}: {msg.message}", code=msg.code, field=msg.field)
        return msg

    # the Robot interface -----------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, scene: Scene | None = None) -> None:
        """Arm home and the scene set up by the host (or by a person at the arm: this then waits for them)."""
        self._live("reset")
        if scene is not None and not isinstance(scene, Scene):
            raise ShapeError(f"ZenohRobot.reset: expected a view_core Scene, got {type(scene).__name__}")
        if seed is not None and not isinstance(seed, int | np.integer):
            raise ShapeError(f"ZenohRobot.reset: seed must be an integer or None, got {seed!r}")
        if self._described("reset").reset_mode == "person":
            log.warning("robot %s: waiting for a person to reset the scene", self.config.robot_name)
        self._request(
            "reset",
            {
                "client_id": self.client_id,
                "seed": None if seed is None else int(seed),
                "scene": None if scene is None else wire.scene_to_wire(scene),
            },
            timeout_s=self.config.reset_timeout_s,
        )

    def execute(
        self, plan: Plan, *, render: bool = False, waypoint_frames: bool | Sequence[int] = False
    ) -> RolloutResult:
        """Run ``plan`` on the host's arm; its limits are applied there before anything moves."""
        self._live("execute")
        if not isinstance(plan, Plan):
            raise ShapeError(f"ZenohRobot.execute: expected a view_core Plan, got {type(plan).__name__}")
        fields: dict[str, Any] = {
            "client_id": self.client_id,
            "plan": wire.plan_to_wire(plan),
            "render": bool(render),
            "waypoint_frames": waypoint_frames
            if isinstance(waypoint_frames, bool)
            else [int(r) for r in waypoint_frames],
            "speed_mps": self.config.speed_mps,
            "accel_mps2": self.config.accel_mps2,
        }
        reply = self._request("execute", fields, timeout_s=self.config.execute_timeout_s)
        assert isinstance(reply, wire.ExecuteReply)
        return reply.result.to_rollout()

    def home(self) -> None:
        self._live("home")
        self._request("home", {"client_id": self.client_id}, timeout_s=self.config.request_timeout_s)

    def state(self) -> wire.StateReply:
        """What the host reports now: busy, pose, gripper, faults, safety mode, aborts (answered while moving)."""
        reply = self._request("state", {}, timeout_s=self.config.request_timeout_s)
        assert isinstance(reply, wire.StateReply)
        return reply

    @property
    def camera(self) -> Camera | None:
        cam = self._described("camera").camera
        return None if cam is None else cam.to_camera()

    @property
    def home_position_m(self) -> np.ndarray:
        """(3,) the TCP at home, metres, as the host reports it."""
        return np.array(self._described("home_position_m").home_position_m, dtype=np.float64)

    @property
    def workspace(self) -> Box:
        """The host's limits' workspace intersected with its arm's (metres, base frame)."""
        info = self._described("workspace")
        return Box(lower=np.array(info.workspace_lower_m), upper=np.array(info.workspace_upper_m))

    @property
    def limits(self) -> dict[str, Any]:
        """The host's ``[limits]`` table."""
        return dict(self._described("limits").limits)
