"""``RobotHost``: one robot served over zenoh under ``viewil/robots/<name>/`` (``viewil robot-host --config FILE``,
or ``python -m viewil_robot.host --config FILE``).

Every request is decoded and validated (``viewil_robot.wire``) and every command checked against the limits
(``viewil_robot.limits``) in the zenoh callback, before anything moves; a bad one is answered with an error naming the
field, and the host carries on. Commands that move the arm (execute, home, reset) run one at a time on a worker
thread: one that arrives while another runs is refused as busy; info and state are answered at once, also while the
arm moves.

A client names itself (``client_id``) and holds a liveliness token ``clients/<client_id>``; an execute from a client
without one is refused, and when the token of the client whose plan is running goes (the client exited, crashed, or
froze past the link lease) the motion is stopped and reported. A motion that runs past ``max_plan_duration_s`` on the
clock is stopped too. The host's own token ``host`` lets clients notice at once when the host goes.

A ``stop`` is answered at once (not queued): it stops the running motion, whoever started it (an interrupted
client sends one before it exits). With an ``[access]`` table the session carries Zenoh's ``access_control``
(``viewil_robot.transport.access_control``): only operators reach the commands; observers read info and state.

Resets: ``auto`` (the backend sets the scene: sim) or ``person``: the arm goes home, the host prints what to set up
(the instructions of ``[reset]`` and the scene the client asked for) and the reset is answered once a ``reset-done``
arrives or, with ``reset.prompt`` and a terminal, once Enter is pressed at the host.
"""

from __future__ import annotations

import argparse
import io
import logging
import queue
import signal
import sys
import threading
import time
from collections.abc import Sequence
from typing import IO, Any

import numpy as np
import zenoh

from view_core.errors import ConfigError, ViewilError
from view_core.model import Plan
from view_core.registry import Registry
from viewil_robot import wire
from viewil_robot.backend import Backend, SimBackend, StopSignal
from viewil_robot.config import HostConfig, load_host_config
from viewil_robot.errors import LimitError, MotionAbortedError, WireError
from viewil_robot.limits import PlanCheck, check_plan
from viewil_robot.transport import KINDS, access_control, client_token, clients_glob, host_token, key, open_session

__all__ = ["RobotHost", "make_backend", "main"]

log = logging.getLogger("viewil_robot.host")
#: how long an execute waits for its client's liveliness token to reach the host
TOKEN_WAIT_S = 1.0


class Refusal(Exception):
    """A command the worker declines without moving (``code`` and ``field`` as in ``wire.ErrorReply``)."""

    def __init__(self, code: str, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.field = field


def make_backend(config: HostConfig, *, registry: Registry | None = None) -> Backend:
    """The backend ``config.backend`` names; ConfigError when the simulated robot is faster than the limits allow."""
    if config.backend.kind == "ur-rtde":
        from viewil_robot.realsense_camera import RealSenseCamera
        from viewil_robot.ur_rtde_backend import UrRtdeBackend

        camera = None if config.camera is None else RealSenseCamera(config.camera)
        return UrRtdeBackend(config.backend, camera=camera)
    backend = SimBackend(config.backend, registry=registry)
    top = config.limits.max_tcp_speed_mps
    if backend.speed_mps is not None and backend.speed_mps > top:
        raise ConfigError(
            f"backend.robot_params.speed_mps: the simulated robot moves at {backend.speed_mps} m/s, above "
            f"limits.max_tcp_speed_mps = {top}",
            key="robot_params",
        )
    return backend


class RobotHost:
    """Serves ``backend`` (by default the one ``config.backend`` names) under ``viewil/robots/<config.name>``.

    Lifecycle: ``start()`` (connects the backend, opens the session, declares the queryables and the host's
    liveliness token), ``close()`` (safe twice); a context manager. ``serve_forever()`` blocks until ``stop()``.
    """

    def __init__(
        self,
        config: HostConfig,
        *,
        backend: Backend | None = None,
        registry: Registry | None = None,
        prompt_in: IO[str] | None = None,
        prompt_out: IO[str] | None = None,
    ) -> None:
        """prompt_in / prompt_out: where a person-mode reset asks and hears Enter (default: the host's terminal,
        when ``reset.prompt`` is on and stdin is one).
        """
        self.config = config
        if prompt_in is None and config.reset.mode == "person" and config.reset.prompt and _is_tty(sys.stdin):
            prompt_in = sys.stdin
        self._prompt_in = prompt_in
        self._prompt_out: IO[str] = prompt_out if prompt_out is not None else sys.stdout
        self.backend = backend if backend is not None else make_backend(config, registry=registry)
        self._session: zenoh.Session | None = None
        self._declared: list[Any] = []
        self._jobs: queue.Queue[tuple[str, Any, Any, float] | None] = queue.Queue()
        self._worker: threading.Thread | None = None
        self._busy = threading.Lock()
        self._lock = threading.Lock()  # guards the fields below
        self._alive: set[str] = set()
        self._alive_changed = threading.Condition(self._lock)
        self._command: str | None = None
        self._client: str | None = None
        self._stop: StopSignal | None = None
        self._ee_m: np.ndarray | None = None
        self._gripper_closed: bool | None = None
        self._waiting_for_reset = False
        self._reset_done = threading.Event()
        self._executions = 0
        self._aborts = 0
        self._last_abort: str | None = None
        self._closed = threading.Event()
        self._watchdog = threading.Condition()
        self._watched: tuple[StopSignal, float] | None = None
        self._info = b""
        self._home_m = np.zeros(3)

    # lifecycle -----------------------------------------------------------------------------------------------------
    def start(self) -> RobotHost:
        if self._session is not None:
            return self
        name = self.config.name
        self.backend.connect()
        self._home_m = np.asarray(self.backend.home_position_m, dtype=np.float64)
        ws = self.config.limits.workspace.intersect(self.backend.workspace)
        camera = self.backend.camera
        self._info = wire.pack(
            "info",
            name=name,
            backend=self.backend.name,
            workspace_lower_m=wire.array_to_wire(ws.lower),
            workspace_upper_m=wire.array_to_wire(ws.upper),
            home_position_m=wire.array_to_wire(self._home_m),
            camera=None if camera is None else wire.camera_to_wire(camera),
            limits=self.config.limits.model_dump(mode="python"),
            reset_mode=self.config.reset.mode,
            reset_instructions=self.config.reset.instructions,
        )
        self._worker = threading.Thread(target=self._work, name=f"robot-host-{name}", daemon=True)
        self._worker.start()
        threading.Thread(target=self._watchdog_loop, name=f"robot-host-{name}-watchdog", daemon=True).start()
        access = self.config.access
        acl = None if access is None else access_control(name, access, self.config.zenoh)
        session = open_session(self.config.zenoh, acl=acl)
        self._session = session
        if self._prompt_in is not None:
            threading.Thread(target=self._prompt_loop, name=f"robot-host-{name}-prompt", daemon=True).start()
        self._declared.append(
            session.liveliness().declare_subscriber(clients_glob(name), self._on_client, history=True)
        )
        for kind in KINDS:
            self._declared.append(session.declare_queryable(key(name, kind), self._handler(kind)))
        self._declared.append(session.liveliness().declare_token(host_token(name)))
        log.info("serving %s (%s) on %s", key(name, "*"), self.backend.name, ", ".join(self.config.zenoh.listen))
        return self

    def stop(self) -> None:
        """Make ``serve_forever`` return."""
        self._closed.set()

    def serve_forever(self) -> None:
        self.start()
        self._closed.wait()

    def close(self) -> None:
        """Stop any motion, undeclare everything, close the session and the backend. Safe twice."""
        self._closed.set()
        with self._lock:
            stop = self._stop
        if stop is not None and stop.set("aborted", "the host is shutting down"):
            self.backend.stop()
        session, self._session = self._session, None
        declared, self._declared = self._declared, []
        for obj in reversed(declared):
            try:
                obj.undeclare()
            except Exception:  # already gone with its session
                pass
        if session is not None:
            session.close()
        worker, self._worker = self._worker, None
        if worker is not None:
            self._jobs.put(None)
            worker.join(timeout=30)
        self.backend.close()

    def __enter__(self) -> RobotHost:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # liveliness ------------------------------------------------------------------------------------------------------
    def _on_client(self, sample: zenoh.Sample) -> None:
        client = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(client)
                self._alive_changed.notify_all()
                return
            self._alive.discard(client)
            stop = self._stop if self._client == client else None
        if stop is not None and stop.set("aborted", f"client {client} vanished during the {self._command}"):
            log.warning("client %s vanished during the %s: stopping", client, self._command)
            self.backend.stop()

    def _wait_for_token(self, client: str) -> bool:
        deadline = time.monotonic() + TOKEN_WAIT_S
        with self._alive_changed:
            while client not in self._alive:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._alive_changed.wait(left)
            return True

    # requests --------------------------------------------------------------------------------------------------------
    def _handler(self, kind: str) -> Any:
        def on_query(query: zenoh.Query) -> None:
            queued = False
            try:
                queued = self._on_query(kind, query)
            except Exception as exc:  # the host stays up whatever arrives
                log.exception("unexpected error on a %s request", kind)
                _reply_error(query, "internal", f"{type(exc).__name__}: {exc}")
            finally:
                if not queued:
                    _finish(query)

        return on_query

    def _on_query(self, kind: str, query: zenoh.Query) -> bool:
        """Answer ``query`` now, or queue it for the worker (True: the worker answers and finalises it)."""
        t0 = time.perf_counter()
        payload = query.payload
        try:
            req = wire.decode_request(payload.to_bytes() if payload is not None else b"", kind)
            check = None
            if isinstance(req, wire.ExecuteRequest):
                check = check_plan(
                    self.config.limits,
                    req.plan.positions_m,
                    req.plan.gripper,
                    start_m=self._home_m,
                    speed_mps=req.speed_mps,
                    accel_mps2=req.accel_mps2,
                )
        except WireError as exc:
            _reply_error(query, "invalid", exc.reason, exc.field)
            return False
        except LimitError as exc:
            _reply_error(query, "limit", exc.reason, exc.field)
            return False
        if kind == "info":
            query.reply(query.key_expr, self._info)
        elif kind == "state":
            query.reply(query.key_expr, self._state_bytes())
        elif kind == "reset-done":
            self._on_reset_done(query, req)
        elif isinstance(req, wire.StopRequest):
            query.reply(query.key_expr, wire.pack("done", what="stop", stopped=self.stop_motion(req.client_id)))
        elif not self._busy.acquire(blocking=False):
            with self._lock:
                running, client = self._command, self._client
            _reply_error(
                query, "busy", f"the robot is busy with a {running} for client {client}; one command at a time"
            )
        else:
            with self._lock:
                self._command, self._client = kind, getattr(req, "client_id", None)
            self._jobs.put((kind, (req, check), query, t0))
            return True
        return False

    def stop_motion(self, who: str) -> bool:
        """Stop the running command (a motion, a reset waiting for a person) at once; False when none runs."""
        with self._lock:
            stop, command, client = self._stop, self._command, self._client
        if stop is None or not stop.set("aborted", f"client {who} asked to stop the {command} (for client {client})"):
            return False
        log.warning("%s asked to stop the %s: stopping", who, command)
        self.backend.stop()
        return True

    def _prompt_loop(self) -> None:
        """Read lines from the terminal for the host's life: Enter while a person-mode reset waits confirms it."""
        assert self._prompt_in is not None
        while not self._closed.is_set():
            try:
                line = self._prompt_in.readline()
            except (OSError, ValueError):  # the terminal closed
                return
            if line == "":
                return
            with self._lock:
                waiting = self._waiting_for_reset
            if waiting:
                log.info("reset done (at the host's terminal)")
                self._reset_done.set()
            else:
                self._say("robot-host: no reset is waiting; Enter confirms a reset when the host asks for one")

    def _say(self, text: str) -> None:
        try:
            self._prompt_out.write(text + "\n")
            self._prompt_out.flush()
        except (OSError, ValueError):
            pass

    def _on_reset_done(self, query: zenoh.Query, req: Any) -> None:
        with self._lock:
            waiting = self._waiting_for_reset
        if not waiting:
            _reply_error(query, "state", "no reset is waiting for a person")
            return
        log.info("reset done (%s)", req.who)
        self._reset_done.set()
        query.reply(query.key_expr, wire.pack("done", what="reset-done"))

    def _state_bytes(self) -> bytes:
        st = self.backend.state()
        with self._lock:
            return wire.pack(
                "state",
                busy=self._command is not None,
                command=self._command,
                client_id=self._client,
                ee_position_m=None if self._ee_m is None else wire.array_to_wire(self._ee_m),
                gripper_closed=self._gripper_closed,
                faults=list(st.faults),
                safety_mode=st.safety_mode,
                waiting_for_reset=self._waiting_for_reset,
                executions=self._executions,
                aborts=self._aborts,
                last_abort=self._last_abort,
            )

    # the worker ------------------------------------------------------------------------------------------------------
    def _work(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            kind, req, query, t0 = job
            job = None  # the query is finalised (its client unblocked) once no reference to it is left
            try:
                reply = self._run(kind, req, t0)
            except MotionAbortedError as exc:
                with self._lock:
                    self._aborts += 1
                    self._last_abort = str(exc)
                log.warning("%s stopped: %s", kind, exc)
                _reply_error(query, exc.code, str(exc))
            except Refusal as exc:
                _reply_error(query, exc.code, str(exc), exc.field)
            except (WireError, LimitError) as exc:
                _reply_error(query, "invalid" if isinstance(exc, WireError) else "limit", exc.reason, exc.field)
            except Exception as exc:  # a backend failure is reported, never fatal
                log.exception("%s failed", kind)
                _reply_error(query, "internal", f"{type(exc).__name__}: {exc}")
            else:
                try:
                    query.reply(query.key_expr, reply)
                except Exception:  # the client may be gone
                    log.warning("could not deliver the %s reply", kind)
            finally:
                with self._lock:
                    self._command = self._client = None
                    self._stop = None
                    self._waiting_for_reset = False
                self._busy.release()
                _finish(query)
                del query

    def _new_stop(self, client: str) -> StopSignal:
        stop = StopSignal()
        with self._lock:
            self._stop = stop
            gone = client not in self._alive
        if gone:
            stop.set("aborted", f"client {client} vanished before the command started")
        return stop

    def _watch(self, stop: StopSignal | None, deadline: float) -> None:
        """Arm the watchdog for the running plan (``stop`` is set at ``deadline``, monotonic seconds), or disarm it."""
        with self._watchdog:
            self._watched = (stop, deadline) if stop is not None else None
            self._watchdog.notify()

    def _watchdog_loop(self) -> None:
        """One thread for the host's life: it stops a plan that runs past max_plan_duration_s on the clock."""
        limit = self.config.limits.max_plan_duration_s
        with self._watchdog:
            while not self._closed.is_set():
                if self._watched is None:
                    self._watchdog.wait(0.5)
                    continue
                stop, deadline = self._watched
                left = deadline - time.monotonic()
                if left > 0:
                    self._watchdog.wait(left)
                    continue
                self._watched = None
                if stop.set("timeout", f"the plan ran past max_plan_duration_s = {limit} s on the clock"):
                    log.warning("a plan ran past max_plan_duration_s = %s s: stopping", limit)
                    self.backend.stop()

    def _run(self, kind: str, req: Any, t0: float) -> bytes:
        if kind == "execute":
            return self._execute(req[0], req[1], t0)
        req = req[0]
        if kind == "home":
            self.backend.home()
            self._at_home()
            return wire.pack("done", what="home")
        return self._reset(req)

    def _at_home(self) -> None:
        with self._lock:
            self._ee_m = self._home_m.copy()
            self._gripper_closed = False

    def _reset(self, req: wire.ResetRequest) -> bytes:
        scene = None if req.scene is None else req.scene.to_scene()
        if self.config.reset.mode == "person":
            stop = self._new_stop(req.client_id)
            self.backend.home()
            self._at_home()
            self._reset_done.clear()
            with self._lock:
                self._waiting_for_reset = True
            self._say(self._reset_prompt(req))
            deadline = time.monotonic() + self.config.reset.wait_s
            while not self._reset_done.wait(0.05):
                if stop.is_set():
                    raise stop.error()
                if time.monotonic() > deadline:
                    raise Refusal("timeout", f"no reset-done within reset.wait_s = {self.config.reset.wait_s} s")
        self.backend.reset(seed=req.seed, scene=scene)
        self._at_home()
        return wire.pack("done", what="reset")

    def _execute(self, req: wire.ExecuteRequest, check: PlanCheck, t0: float) -> bytes:
        """Run a plan whose limits the callback checked (``check``); stopped if its client goes or its time runs out."""
        if not self._wait_for_token(req.client_id):
            raise Refusal(
                "state",
                f"client {req.client_id!r} holds no liveliness token "
                f"{client_token(self.config.name, req.client_id)}; a client must declare one before it sends a plan, "
                "so that the host can stop the arm if the client vanishes",
                "client_id",
            )
        stop = self._new_stop(req.client_id)
        self._watch(stop, time.monotonic() + self.config.limits.max_plan_duration_s)
        plan: Plan = req.plan.to_plan()
        try:
            result = self.backend.execute(
                plan,
                render=req.render,
                waypoint_frames=req.waypoint_frames,
                speed_mps=check.speed_mps,
                accel_mps2=check.accel_mps2,
                stop=stop,
            )
        finally:
            self._watch(None, 0.0)
        with self._lock:
            self._executions += 1
            self._ee_m = np.asarray(result.ee_positions_m[-1], dtype=np.float64).copy()
            self._gripper_closed = bool(plan.gripper[-1] >= 0.5)
        return wire.pack("execute", result=wire.rollout_to_wire(result), wall_s=time.perf_counter() - t0)

    def _reset_prompt(self, req: wire.ResetRequest) -> str:
        """What the person at the arm is asked to do for this reset."""
        lines = [f"robot-host: reset {self.config.name} for client {req.client_id}: the arm is home."]
        if self.config.reset.instructions:
            lines.append(f"  {self.config.reset.instructions}")
        if req.scene is not None:
            x, y, z = (float(v) for v in req.scene.object_position_m)
            lines.append(
                f"  place the object at x {x:.3f} y {y:.3f} z {z:.3f} m (base frame), yaw "
                f"{np.degrees(req.scene.object_yaw_rad):.0f} deg"
            )
            if req.scene.others:
                # the recording's other objects: the robot camera sees them and the arm may touch them
                lines.append(f"  and the other {len(req.scene.others)} as recorded:")
            for other in req.scene.others:
                ox, oy, oz = (float(v) for v in other.position_m)
                size = " x ".join(f"{v:.3f}" for v in other.size_m)
                lines.append(
                    f"    {other.name} ({other.role}, {other.shape} {size} m) at x {ox:.3f} y {oy:.3f} z {oz:.3f} m, "
                    f"yaw {np.degrees(other.yaw_rad):.0f} deg"
                )
        how = f"send reset-done to {key(self.config.name, 'reset-done')}"
        if self._prompt_in is not None:
            how = f"press Enter here, or {how}"
        lines.append(f"  then {how} (waiting up to {self.config.reset.wait_s:.0f} s)")
        return "\n".join(lines)


def _is_tty(stream: IO[str] | None) -> bool:
    try:
        return stream is not None and stream.isatty()
    except (ValueError, io.UnsupportedOperation):
        return False


def _finish(query: zenoh.Query) -> None:
    """Finalise ``query`` now, so its querier is not left waiting for the zenoh timeout (Python finalisers are late)."""
    try:
        query.drop()
    except Exception:  # already dropped
        pass


def _reply_error(query: zenoh.Query, code: str, message: str, field: str | None = None) -> None:
    try:
        query.reply_err(wire.error_reply(code, message, field))
    except Exception:  # the querier may be gone; nothing else to do
        log.debug("could not deliver an error reply (%s: %s)", code, message)


# command line ---
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config", required=True, metavar="TOML", help="the host's config (examples/robot/host-sim.toml)"
    )
    parser.add_argument("--verbose", action="store_true", help="log every command")


def run(args: argparse.Namespace) -> int:
    """Serve until Ctrl-C or SIGTERM; the arm is stopped and the session closed on the way out."""
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="robot-host: %(levelname)s %(message)s"
    )
    config = load_host_config(args.config)
    host = RobotHost(config)
    previous = signal.signal(signal.SIGTERM, lambda *_: host.stop())
    try:
        host.start()
        sys.stdout.write(
            f"robot-host: serving viewil/robots/{config.name} ({host.backend.name}) on "
            f"{', '.join(config.zenoh.listen) or '(no listen endpoint)'}\n"
        )
        sys.stdout.flush()
        host.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        host.close()
        signal.signal(signal.SIGTERM, previous)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m viewil_robot.host", description="serve one robot over zenoh")
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except (ViewilError, OSError) as exc:
        sys.stderr.write(f"robot-host: {exc}\n")
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
