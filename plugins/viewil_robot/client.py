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

A command the host's access control hides from this client's identity (an observer sending execute) finds no
queryable while the host's token is there: ``RequestDeniedError``, at once, and nothing moved. Ctrl-C while a
command waits sends the host a ``stop`` first (the arm stops), then raises ``KeyboardInterrupt``.

Resumable runs: with ``run_dir``, every executed rollout is stored there as it arrives (``viewil_robot.runlog``;
one learner per run directory: a second one is refused with ``RunLockedError`` in ``connect()``, before it reaches
the host);
with ``resume`` as well, the rollouts already stored are handed back, in order and checked against the plans the
learner asks for, without moving the arm (their resets are skipped too), and the arm takes over at the first plan
past the log.

Parameters (``ZenohRobotParams``): ``robot_config``, the path of a TOML file holding a ``ClientConfig``
(examples/robot/client.toml), any of its fields to override it, ``run_dir`` and ``resume``; reading that file is
the only thing construction does.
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

from view_core.errors import ConfigError, RobotNotConnectedError, ShapeError
from view_core.interfaces import Robot
from view_core.model import Box, Camera, Plan, RolloutResult, Scene
from view_core.params import Params
from viewil_robot import wire
from viewil_robot.config import ID_PATTERN, ClientConfig, load_client_config
from viewil_robot.errors import (
    MotionAbortedError,
    RemoteRobotError,
    RequestDeniedError,
    RequestRefusedError,
    RobotBusyError,
    RobotFaultError,
    RobotHostLostError,
    RobotHostUnreachableError,
    RobotRequestTimeoutError,
    RunLogError,
    WireError,
)
from viewil_robot.runlog import RolloutLog
from viewil_robot.transport import COMMAND_KINDS, client_token, host_token, key, open_session

__all__ = ["ZenohRobot", "ZenohRobotParams"]

log = logging.getLogger("viewil_robot.client")
#: how long one attempt to reach the host waits in connect() before it tries again
PROBE_S = 0.5
#: a reply may arrive this long after zenoh's own query timeout
GRACE_S = 0.5
#: how often a waiting command looks at the host's liveliness
POLL_S = 0.05
#: how long an interrupted client waits for the host to confirm its stop
STOP_TIMEOUT_S = 2.0
#: a command that ends unanswered this soon after it was sent, with the host up, was hidden by access control
DENIED_WITHIN_S = 0.5
#: how long the host's token must stay after such an ending for the client to call it a denial
HOST_GRACE_S = 0.3
#: how often a reset that waits for a person says it still waits
WAIT_NOTICE_S = 30.0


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
    run_dir: str | None = Field(None, max_length=4096, description="store every executed rollout here")
    resume: bool = Field(False, description="continue the run stored in run_dir (its rollouts are not re-run)")


_ERRORS: dict[str, type[RemoteRobotError]] = {
    "invalid": RequestRefusedError,
    "limit": RequestRefusedError,
    "busy": RobotBusyError,
    "aborted": MotionAbortedError,
    "timeout": MotionAbortedError,
    "fault": RobotFaultError,
}


class ZenohRobot(Robot):
    """A robot served by ``viewil robot-host`` (``viewil_robot.host``), reached over zenoh."""

    Params = ZenohRobotParams

    def __init__(self, **params: Any) -> None:
        self.params = ZenohRobotParams.parse(self, params)
        p = self.params
        if p.resume and p.run_dir is None:
            raise ConfigError("ZenohRobot.resume: needs run_dir, the run to continue", key="resume")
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
        self._log: RolloutLog | None = None
        self._replayed = 0
        self._reset_args: dict[str, Any] = {"seed": None, "scene": None}
        #: the host's own wall time (validation to result, seconds) of the last execute it ran; the rest of the
        #: round trip is the transport's (None before the first, and for rollouts replayed from a run's log)
        self.last_host_wall_s: float | None = None

    def __repr__(self) -> str:
        c = self.config
        return f"ZenohRobot(robot_name={c.robot_name!r}, connect={list(c.zenoh.connect)!r}, mode={c.zenoh.mode!r})"

    # lifecycle -------------------------------------------------------------------------------------------------
    def connect(self) -> None:
        """Open the session, declare the client's liveliness token, fetch the robot's description. Idempotent."""
        if self._session is not None:
            return
        name = self.config.robot_name
        if self.params.run_dir is not None and self._log is None:
            # first: a second learner on the run directory is refused before it reaches the host
            self._log = RolloutLog(self.params.run_dir, resume=self.params.resume, robot_name=name)
            self._replayed = 0
        try:
            session = open_session(self.config.zenoh)
        except BaseException:
            self.close()
            raise
        self._session = session
        try:
            self._declared.append(session.liveliness().declare_token(client_token(name, self.client_id)))
            self._declared.append(
                session.liveliness().declare_subscriber(host_token(name), self._on_host, history=True)
            )
            self._info = self._fetch_info()
            if self._log is not None and len(self._log):
                log.warning(
                    "robot %s: resuming %s: %d rollouts are replayed from its log, then the arm takes over",
                    name,
                    self._log.path,
                    len(self._log),
                )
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
        run_log, self._log = self._log, None
        if run_log is not None:
            run_log.close()

    @property
    def replaying(self) -> bool:
        """Whether the next execute is handed back from the run's log (no motion) rather than run on the arm."""
        return self._log is not None and self._replayed < len(self._log)

    @property
    def identity(self) -> str:
        """Who this client is to the host: its user name and/or certificate (for messages)."""
        z = self.config.zenoh
        parts = []
        if z.auth is not None and z.auth.user is not None:
            parts.append(f"user {z.auth.user!r}")
        if z.tls is not None and z.tls.connect_certificate is not None:
            parts.append(f"certificate {z.tls.connect_certificate}")
        return ", ".join(parts) or "no credentials"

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
                    f"(zenoh {cfg.zenoh.mode}, connect {', '.join(cfg.zenoh.connect) or '(none)'}, "
                    f"{self.identity}); is `viewil robot-host` running with that robot name and endpoint, and do "
                    "its credentials and access policy admit this client?"
                )
            time.sleep(POLL_S)

    # requests --------------------------------------------------------------------------------------------------
    def _request(self, kind: str, fields: dict[str, Any], *, timeout_s: float, waiting: str | None = None) -> wire.Msg:
        """Send request ``kind`` and wait for its one reply; the errors of the module docstring otherwise.
        ``waiting``: said every ``WAIT_NOTICE_S`` while the reply does not come (a person resetting the scene).
        """
        try:
            return self._request_once(kind, fields, timeout_s=timeout_s, waiting=waiting)
        except KeyboardInterrupt:
            if kind in ("execute", "home", "reset"):
                self._send_stop(kind)
            raise

    def _send_stop(self, kind: str) -> None:
        """Ask the host to stop the arm now (Ctrl-C during ``kind``); a second Ctrl-C gives up waiting."""
        session = self._session
        if session is None:
            return
        try:
            replies = session.get(
                key(self.config.robot_name, "stop"),
                payload=wire.pack("stop", client_id=self.client_id),
                timeout=STOP_TIMEOUT_S,
            )
            for reply in replies:
                msg = self._decode("stop", reply)
                stopped = isinstance(msg, wire.DoneReply) and bool(msg.stopped)
                log.warning(
                    "robot %s: interrupted during the %s: the host %s",
                    self.config.robot_name,
                    kind,
                    "stopped the arm" if stopped else "had nothing moving",
                )
                return
            log.warning("robot %s: interrupted; the host did not confirm the stop", self.config.robot_name)
        except (KeyboardInterrupt, RemoteRobotError, zenoh.ZError):
            log.warning("robot %s: interrupted; the stop request got no confirmation", self.config.robot_name)

    def _request_once(self, kind: str, fields: dict[str, Any], *, timeout_s: float, waiting: str | None) -> wire.Msg:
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
        t0 = time.monotonic()
        deadline = t0 + timeout_s + GRACE_S
        timed_out = False
        notice = t0 + WAIT_NOTICE_S
        if waiting:
            log.warning("robot %s: %s", name, waiting)
        while not done.wait(POLL_S):
            if waiting and time.monotonic() > notice:
                notice += WAIT_NOTICE_S
                log.warning("robot %s: still waiting (%.0f s): %s", name, time.monotonic() - t0, waiting)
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
            if kind in COMMAND_KINDS and time.monotonic() - t0 < DENIED_WITHIN_S and self._still_up(losses):
                raise RequestDeniedError(
                    f"robot host {name!r} is up but does not offer the {kind} to this client ({self.identity}): "
                    "its access control lets only operators command the arm; nothing moved"
                )
            raise RobotHostLostError(f"the robot host {name!r} is not reachable: the {kind} ended without an answer")
        return self._decode(kind, replies[0])

    def _still_up(self, losses: int) -> bool:
        """Whether the host is still there ``HOST_GRACE_S`` from now (a host that just died loses its token)."""
        deadline = time.monotonic() + HOST_GRACE_S
        while time.monotonic() < deadline:
            if self._host_losses != losses or not self._host_alive.is_set():
                return False
            time.sleep(POLL_S)
        return self._host_losses == losses and self._host_alive.is_set()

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
        """Arm home and the scene set up by the host (or by a person at the arm: this then waits for them).
        While a resumed run replays its log, the reset is only remembered (it is part of the next logged request).
        """
        self._live("reset")
        if scene is not None and not isinstance(scene, Scene):
            raise ShapeError(f"ZenohRobot.reset: expected a view_core Scene, got {type(scene).__name__}")
        if seed is not None and not isinstance(seed, int | np.integer):
            raise ShapeError(f"ZenohRobot.reset: seed must be an integer or None, got {seed!r}")
        args = {
            "seed": None if seed is None else int(seed),
            "scene": None if scene is None else wire.scene_to_wire(scene),
        }
        self._reset_args = args
        if self.replaying:
            return
        info = self._described("reset")
        waiting = None
        if info.reset_mode == "person":
            waiting = "waiting for a person to reset the scene at the arm"
            if info.reset_instructions:
                waiting += f" ({info.reset_instructions})"
        self._request(
            "reset", {"client_id": self.client_id, **args}, timeout_s=self.config.reset_timeout_s, waiting=waiting
        )

    def execute(
        self, plan: Plan, *, render: bool = False, waypoint_frames: bool | Sequence[int] = False
    ) -> RolloutResult:
        """Run ``plan`` on the host's arm; its limits are applied there before anything moves. In a resumed run,
        the logged result while the log lasts (``RunLogError`` when the plan is not the logged one).
        """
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
        self.last_host_wall_s = None
        if self._log is None:
            reply = self._request("execute", fields, timeout_s=self.config.execute_timeout_s)
            assert isinstance(reply, wire.ExecuteReply)
            self.last_host_wall_s = reply.wall_s
            return reply.result.to_rollout()
        logged = {k: v for k, v in fields.items() if k != "client_id"}
        request = wire.pack("logged-execute", reset=self._reset_args, **logged)
        if self.replaying:
            i = self._replayed
            expected, result = self._log.entry(i)
            if request != expected:
                raise RunLogError(
                    f"{self._log.path}: rollout {i + 1} of the resumed run asks for another reset or plan than the "
                    "one logged; resume with the settings and seed the run started with"
                )
            self._replayed += 1
            if not self.replaying:
                log.warning("robot %s: %d logged rollouts replayed; the arm takes over", self.config.robot_name, i + 1)
            return result.to_rollout()
        t0 = time.perf_counter()
        reply = self._request("execute", fields, timeout_s=self.config.execute_timeout_s)
        assert isinstance(reply, wire.ExecuteReply)
        self.last_host_wall_s = reply.wall_s
        rollout = reply.result.to_rollout()
        self._log.append(request, wire.rollout_to_wire(rollout), wall_s=time.perf_counter() - t0)
        self._replayed = len(self._log)
        return rollout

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
