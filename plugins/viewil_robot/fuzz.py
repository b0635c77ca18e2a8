"""Hostile requests for a robot host, and the driver that throws them at one: what the fuzz test and
``benchmarks/robot_fuzz.py`` use.

``hostile_requests(limits, seed=, n=)`` yields ``Hostile(kind, payload, expect)``: ``payload`` is sent to the
queryable of request ``kind`` and must be answered with an ``ErrorReply`` of code ``expect`` ("invalid": the bytes or
the schema; "limit": a well-formed plan that breaks ``limits``; "state": a reset-done with no reset waiting), or,
for ``expect`` "done", with a ``DoneReply`` (a valid ``stop``: ``stopped`` False while nothing moves). None of them
may move the arm. The families, drawn uniformly: random bytes, msgpack values that are not messages, wrong versions
and kinds, wrong field types, unknown fields, NaN and infinity, oversized and lying arrays, forbidden dtypes,
out-of-workspace and forbidden-zone waypoints, over-speed and over-acceleration, plans over the waypoint limit, bad
seeds and scenes, bad client ids, extension types, oversized messages, hostile stops and valid stops.

``fuzz_host(session, name, limits, seed=, n=, motion_plan=)`` sends the ``n`` requests to robot ``name`` and checks
every reply. With ``motion_plan`` (a plan inside the limits that takes a while: the host should pace its sim
backend), every ``moving_every`` requests it also runs a motion episode: a legitimate client (with a liveliness token)
starts ``motion_plan``; while it moves, a second execute, a home and a reset (each must be refused as busy), hostile
stops (refused as invalid: the motion goes on) and the next ``burst`` hostile requests of the stream (refused as
when idle; a valid stop among them is the one that stops the motion); then, if none was, a valid stop. The first
valid stop must find the motion (``stopped`` True), a later one nothing, and the motion's own reply must be
"aborted" by that stop. Only these legitimate plans may reach the backend (the caller counts them against ``motions``).
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import msgpack
import numpy as np
import zenoh

from view_core.checks import Seed, seed_sequence
from view_core.model import Plan
from viewil_robot import wire
from viewil_robot.limits import Limits, check_plan
from viewil_robot.transport import client_token, key
from viewil_robot.wire import MAX_REQUEST_BYTES, MAX_WIRE_WAYPOINTS, array_to_wire

__all__ = ["Hostile", "hostile_requests", "FAMILIES", "FuzzReport", "fuzz_host", "LEGIT_CLIENT"]

#: the client id of the fuzzer's legitimate motions (it holds a liveliness token)
LEGIT_CLIENT = "fuzz-operator"


@dataclass(frozen=True)
class Hostile:
    """kind: the queryable; expect: an ErrorReply code, or "done" for a DoneReply whose ``stopped`` is ``stopped``
    (None: either).
    """

    kind: str
    payload: bytes
    expect: str
    family: str
    stopped: bool | None = None


def _pack(obj: Any) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


class _Maker:
    def __init__(self, limits: Limits, rng: np.random.Generator) -> None:
        self.limits = limits
        self.rng = rng
        self.lo = np.array(limits.workspace_lower_m)
        self.hi = np.array(limits.workspace_upper_m)

    def inside(self, m: int) -> np.ndarray:
        """(m, 3) waypoints inside the workspace, clear of every forbidden zone."""
        out = np.empty((m, 3))
        for i in range(m):
            for _ in range(1000):
                p = self.rng.uniform(self.lo, self.hi)
                if not any(np.all(p >= z.lower_m) and np.all(p <= z.upper_m) for z in self.limits.forbidden_zones):
                    break
            out[i] = p
        return out

    def plan(self, positions: np.ndarray | None = None, **over: Any) -> dict[str, Any]:
        p = self.inside(int(self.rng.integers(1, 5))) if positions is None else positions
        m = p.shape[0]
        plan = {"positions_m": array_to_wire(p), "gripper": array_to_wire(np.zeros(m)), "index": list(range(m))}
        plan.update(over)
        return plan

    def execute(self, **over: Any) -> dict[str, Any]:
        msg: dict[str, Any] = {"v": 1, "kind": "execute", "client_id": "fuzzer", "plan": self.plan()}
        msg.update(over)
        return msg


def _random_bytes(mk: _Maker) -> Hostile:
    n = int(mk.rng.integers(0, 300))
    kind = str(mk.rng.choice(["execute", "home", "reset", "state", "info", "reset-done", "stop"]))
    return Hostile(kind, mk.rng.bytes(n), "invalid", "random-bytes")


def _not_a_map(mk: _Maker) -> Hostile:
    values: list[Any] = [None, 1, -5, 3.5, "execute", b"\x00\x01", [1, 2, 3], [{"v": 1}], True]
    return Hostile("execute", _pack(values[int(mk.rng.integers(len(values)))]), "invalid", "not-a-map")


def _wrong_version(mk: _Maker) -> Hostile:
    choices: list[Any] = [0, 2, -1, "1", True, 1.0, None, [1], 2**40]
    msg = mk.execute(v=choices[int(mk.rng.integers(len(choices)))])
    if mk.rng.random() < 0.2:
        del msg["v"]
    return Hostile("execute", _pack(msg), "invalid", "wrong-version")


def _wrong_kind(mk: _Maker) -> Hostile:
    msg = mk.execute(kind=str(mk.rng.choice(["home", "reset", "EXECUTE", "", "execute "])))
    return Hostile("execute", _pack(msg), "invalid", "wrong-kind")


def _wrong_types(mk: _Maker) -> Hostile:
    field, value = [
        ("client_id", 7),
        ("client_id", "../../etc"),
        ("client_id", ""),
        ("render", "yes"),
        ("render", 1),
        ("speed_mps", "0.1"),
        ("speed_mps", True),
        ("accel_mps2", [1.0]),
        ("plan", [[0.4, 0.0, 0.2]]),
        ("plan", None),
    ][int(mk.rng.integers(10))]
    return Hostile("execute", _pack(mk.execute(**{field: value})), "invalid", "wrong-types")


def _unknown_field(mk: _Maker) -> Hostile:
    msg = mk.execute()
    if mk.rng.random() < 0.5:
        msg["__reduce__"] = "os.system"
    else:
        msg["plan"]["velocity"] = 3.0
    return Hostile("execute", _pack(msg), "invalid", "unknown-field")


def _non_finite(mk: _Maker) -> Hostile:
    bad = float(mk.rng.choice([np.nan, np.inf, -np.inf]))
    where = int(mk.rng.integers(4))
    if where == 0:
        p = mk.inside(3)
        p[int(mk.rng.integers(3)), int(mk.rng.integers(3))] = bad
        msg = mk.execute(plan=mk.plan(p))
    elif where == 1:
        msg = mk.execute()
        msg["plan"]["gripper"] = array_to_wire(np.array([bad] * len(msg["plan"]["index"])))
    else:
        msg = mk.execute(**{("speed_mps" if where == 2 else "accel_mps2"): bad})
    return Hostile("execute", _pack(msg), "invalid", "non-finite")


def _huge_arrays(mk: _Maker) -> Hostile:
    case = int(mk.rng.integers(4))
    msg = mk.execute()
    if case == 0:  # a shape that claims far more than the data holds
        msg["plan"]["positions_m"] = {"dtype": "float64", "shape": [10**9, 3], "data": b"\x00" * 24}
    elif case == 1:  # more rows than the wire allows, data and all
        m = MAX_WIRE_WAYPOINTS + 1
        msg["plan"] = mk.plan(np.full((m, 3), (mk.lo + mk.hi) / 2))
    elif case == 2:  # an enormous shape product
        msg["plan"]["positions_m"] = {"dtype": "float64", "shape": [2**62, 2**62, 3], "data": b""}
    else:  # the data length lies
        arr = array_to_wire(mk.inside(2))
        arr["data"] = arr["data"][:-1]
        msg["plan"] = {"positions_m": arr, "gripper": array_to_wire(np.zeros(2)), "index": [0, 1]}
    return Hostile("execute", _pack(msg), "invalid", "huge-arrays")


def _bad_dtype(mk: _Maker) -> Hostile:
    msg = mk.execute()
    m = len(msg["plan"]["index"])
    case = int(mk.rng.integers(5))
    if case == 0:
        msg["plan"]["positions_m"] = {"dtype": "int64", "shape": [m, 3], "data": b"\x00" * (24 * m)}
    elif case == 1:
        msg["plan"]["positions_m"] = {"dtype": "object", "shape": [m, 3], "data": b"\x00" * (24 * m)}
    elif case == 2:
        msg["plan"]["positions_m"] = array_to_wire(mk.inside(m).astype(np.float32))
    elif case == 3:
        msg["plan"]["positions_m"] = {"dtype": "float64", "shape": [m, 2], "data": b"\x00" * (16 * m)}
    else:
        msg["plan"]["positions_m"] = {"dtype": "float64", "shape": [m, -3], "data": b""}
    return Hostile("execute", _pack(msg), "invalid", "bad-dtype-or-shape")


def _bad_plan_rows(mk: _Maker) -> Hostile:
    msg = mk.execute()
    m = len(msg["plan"]["index"])
    case = int(mk.rng.integers(4))
    if case == 0:
        msg["plan"]["gripper"] = array_to_wire(np.full(m, 1.5))
    elif case == 1:
        msg["plan"]["index"] = [-1] * m
    elif case == 2:
        msg["plan"]["index"] = list(range(m + 1))
    else:
        msg["plan"] = mk.plan(np.zeros((0, 3)))
    return Hostile("execute", _pack(msg), "invalid", "bad-plan-rows")


def _outside_workspace(mk: _Maker) -> Hostile:
    p = mk.inside(3)
    i, k = int(mk.rng.integers(3)), int(mk.rng.integers(3))
    span = mk.hi[k] - mk.lo[k]
    p[i, k] = mk.hi[k] + mk.rng.uniform(0.001, 1.0) * span if mk.rng.random() < 0.5 else mk.lo[k] - 0.01
    return Hostile("execute", _pack(mk.execute(plan=mk.plan(p))), "limit", "outside-workspace")


def _forbidden_zone(mk: _Maker) -> Hostile:
    zones = [z for z in mk.limits.forbidden_zones if np.all(np.array(z.upper_m) >= mk.lo)]
    if not zones:
        return _outside_workspace(mk)
    z = zones[int(mk.rng.integers(len(zones)))]
    zlo = np.maximum(np.array(z.lower_m), mk.lo)
    zhi = np.minimum(np.array(z.upper_m), mk.hi)
    if np.any(zhi < zlo):
        return _outside_workspace(mk)
    p = mk.inside(3)
    p[int(mk.rng.integers(3))] = mk.rng.uniform(zlo, zhi)
    return Hostile("execute", _pack(mk.execute(plan=mk.plan(p))), "limit", "forbidden-zone")


def _over_speed(mk: _Maker) -> Hostile:
    if mk.rng.random() < 0.5:
        msg = mk.execute(speed_mps=mk.limits.max_tcp_speed_mps * float(mk.rng.uniform(1.01, 100)))
    else:
        msg = mk.execute(accel_mps2=mk.limits.max_tcp_accel_mps2 * float(mk.rng.uniform(1.01, 100)))
    return Hostile("execute", _pack(msg), "limit", "over-speed")


def _too_long(mk: _Maker) -> Hostile:
    m = min(mk.limits.max_plan_waypoints + 1 + int(mk.rng.integers(0, 10)), MAX_WIRE_WAYPOINTS)
    if m <= mk.limits.max_plan_waypoints:
        return _over_speed(mk)
    return Hostile("execute", _pack(mk.execute(plan=mk.plan(mk.inside(m)))), "limit", "plan-too-long")


def _bad_reset(mk: _Maker) -> Hostile:
    msg: dict[str, Any] = {"v": 1, "kind": "reset", "client_id": "fuzzer"}
    case = int(mk.rng.integers(5))
    if case == 0:
        msg["seed"] = 2**64 - 1
    elif case == 1:
        msg["seed"] = 1.5
    elif case == 2:
        msg["scene"] = {"object_position_m": array_to_wire(np.array([np.nan, 0.0, 0.0]))}
    elif case == 3:
        msg["scene"] = {"object_position_m": array_to_wire(np.zeros(4))}
    else:
        msg["scene"] = {"object_position_m": array_to_wire(np.zeros(3)), "object_yaw_rad": "north"}
    return Hostile("reset", _pack(msg), "invalid", "bad-reset")


def _bad_ids(mk: _Maker) -> Hostile:
    kind = str(mk.rng.choice(["home", "reset-done"]))
    field = "client_id" if kind == "home" else "who"
    value = str(mk.rng.choice(["", "a/b", "*", "$(reboot)", "x" * 200, "-lead"]))
    return Hostile(kind, _pack({"v": 1, "kind": kind, field: value}), "invalid", "bad-ids")


def _no_reset_pending(mk: _Maker) -> Hostile:
    return Hostile("reset-done", _pack({"v": 1, "kind": "reset-done", "who": "fuzzer"}), "state", "no-reset-pending")


def _msgpack_tricks(mk: _Maker) -> Hostile:
    case = int(mk.rng.integers(4))
    if case == 0:
        payload = msgpack.packb(msgpack.ExtType(42, b"boom"))
    elif case == 1:
        payload = msgpack.packb({1: 2, "v": 1}, strict_types=False)
    elif case == 2:
        depth = int(mk.rng.integers(500, 5000))
        payload = b"\x91" * depth + b"\xc0"  # [[[[...[nil]...]]]]
    else:
        payload = msgpack.packb(msgpack.Timestamp(0, 0))
    return Hostile("execute", payload, "invalid", "msgpack-tricks")


def _oversized(mk: _Maker) -> Hostile:
    msg = mk.execute()
    msg["padding"] = b"\x00" * (MAX_REQUEST_BYTES + 1)
    return Hostile("execute", _pack(msg), "invalid", "oversized")


def _hostile_stop(mk: _Maker) -> Hostile:
    """A stop that is not one: it must be refused, and must stop nothing."""
    msg: dict[str, Any] = {"v": 1, "kind": "stop", "client_id": "fuzzer"}
    case = int(mk.rng.integers(7))
    if case == 0:
        msg["client_id"] = [7, "", "a/b", "*", "$(halt)", None, "x" * 200][int(mk.rng.integers(7))]
    elif case == 1:
        del msg["client_id"]
    elif case == 2:
        msg["now"] = True
    elif case == 3:
        msg["v"] = [0, 2, "1", None][int(mk.rng.integers(4))]
    elif case == 4:
        msg["kind"] = str(mk.rng.choice(["execute", "STOP", "", "halt"]))
    elif case == 5:
        msg = mk.execute(kind="stop")  # a plan in a stop
    else:
        return Hostile("stop", _pack([msg]), "invalid", "hostile-stop")
    return Hostile("stop", _pack(msg), "invalid", "hostile-stop")


def _idle_stop(mk: _Maker) -> Hostile:
    """A valid stop while nothing moves: answered at once, nothing stopped."""
    who = str(mk.rng.choice(["fuzzer", "phone", LEGIT_CLIENT]))
    return Hostile("stop", _pack({"v": 1, "kind": "stop", "client_id": who}), "done", "idle-stop", stopped=False)


FAMILIES: tuple[Callable[[_Maker], Hostile], ...] = (
    _random_bytes,
    _not_a_map,
    _wrong_version,
    _wrong_kind,
    _wrong_types,
    _unknown_field,
    _non_finite,
    _huge_arrays,
    _bad_dtype,
    _bad_plan_rows,
    _outside_workspace,
    _forbidden_zone,
    _over_speed,
    _too_long,
    _bad_reset,
    _bad_ids,
    _no_reset_pending,
    _msgpack_tricks,
    _oversized,
    _hostile_stop,
    _idle_stop,
)


def hostile_requests(limits: Limits, *, seed: Seed, n: int) -> Iterator[Hostile]:
    """``n`` hostile requests for a host with ``limits``, drawn from ``seed`` (the same seed, the same requests)."""
    rng = np.random.default_rng(seed_sequence(seed, owner="hostile_requests"))
    mk = _Maker(limits, rng)
    for _ in range(n):
        yield FAMILIES[int(rng.integers(len(FAMILIES)))](mk)


# the driver ---
@dataclass(kw_only=True)
class FuzzReport:
    """What ``fuzz_host`` saw. sent: requests sent; as_expected: answered as expected; unexpected: by family, with
    the first ``examples``; motions: legitimate plans started (the only plans allowed to reach the backend);
    stopped_motions: those a stop found moving and that ended "aborted"; host_still_answers: a state request after
    the last one was answered.
    """

    sent: int = 0
    as_expected: int = 0
    unexpected: Counter[str] = field(default_factory=Counter)
    examples: list[str] = field(default_factory=list)
    families: Counter[str] = field(default_factory=Counter)
    motions: int = 0
    stopped_motions: int = 0
    host_still_answers: bool = False
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.unexpected and self.host_still_answers and self.stopped_motions == self.motions

    def as_dict(self) -> dict[str, Any]:
        return {
            "sent": self.sent,
            "as_expected": self.as_expected,
            "unexpected": dict(self.unexpected),
            "examples": self.examples,
            "families": dict(sorted(self.families.items())),
            "motions": self.motions,
            "stopped_motions": self.stopped_motions,
            "host_still_answers": self.host_still_answers,
            "wall_s": round(self.wall_s, 2),
        }


class _Driver:
    def __init__(self, session: zenoh.Session, name: str, timeout_s: float, report: FuzzReport) -> None:
        self.session, self.name, self.timeout_s, self.report = session, name, timeout_s, report

    def ask(self, kind: str, payload: bytes) -> wire.Msg | str:
        """The one reply's message, or what went wrong (no reply, several, undecodable)."""
        replies = list(self.session.get(key(self.name, kind), payload=payload, timeout=self.timeout_s))
        if len(replies) != 1:
            return f"{len(replies)} replies"
        r = replies[0]
        data = r.ok.payload.to_bytes() if r.ok is not None else r.err.payload.to_bytes()  # type: ignore[union-attr]
        try:
            msg = wire.decode_reply(data, kind)
        except wire.WireError as exc:
            return f"undecodable reply: {exc}"
        if (r.err is not None) != isinstance(msg, wire.ErrorReply):
            return f"an {type(msg).__name__} sent as {'an error' if r.err is not None else 'a success'}"
        return msg

    def send(self, h: Hostile, *, stopped: bool | None = None) -> wire.Msg | str:
        """Send ``h`` and count whether its reply is the expected one (``stopped`` overrides ``h.stopped``)."""
        want = h.stopped if stopped is None else stopped
        self.report.sent += 1
        self.report.families[h.family] += 1
        got = self.ask(h.kind, h.payload)
        if h.expect == "done":
            good = isinstance(got, wire.DoneReply) and (want is None or got.stopped == want)
        else:
            good = isinstance(got, wire.ErrorReply) and got.code == h.expect
        if good:
            self.report.as_expected += 1
        else:
            self.report.unexpected[h.family] += 1
            if len(self.report.examples) < 10:
                self.report.examples.append(f"{h.family} ({h.kind}, expected {h.expect}): {str(got)[:300]}")
        return got

    def state(self) -> wire.StateReply | None:
        got = self.ask("state", wire.pack("state"))
        return got if isinstance(got, wire.StateReply) else None


def _wait(predicate: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def fuzz_host(
    session: zenoh.Session,
    name: str,
    limits: Limits,
    *,
    seed: Seed,
    n: int,
    motion_plan: Plan | None = None,
    home_m: np.ndarray | None = None,
    moving_every: int = 500,
    burst: int = 20,
    timeout_s: float = 10.0,
    motion_timeout_s: float = 120.0,
) -> FuzzReport:
    """Send ``n`` hostile requests (and, with ``motion_plan``, the motion episodes of the module docstring) to robot
    ``name`` over ``session``; the report of what came back. ``home_m``: the arm's home (3,), where the limits'
    path check of ``motion_plan`` starts (ValueError when it breaks the limits).
    """
    report = FuzzReport()
    drv = _Driver(session, name, timeout_s, report)
    t0 = time.perf_counter()
    token = None
    if motion_plan is not None:
        check_plan(
            limits,
            motion_plan.positions_m,
            motion_plan.gripper,
            start_m=np.zeros(3) if home_m is None else home_m,
        )  # a LimitError (a ValueError) here is the caller's mistake, not the host's
        token = session.liveliness().declare_token(client_token(name, LEGIT_CLIENT))
        time.sleep(0.2)  # the host sees the token before the first motion
    stream = hostile_requests(limits, seed=seed, n=n)
    try:
        for i, h in enumerate(stream):
            if motion_plan is not None and i % moving_every == moving_every // 2:
                _episode(drv, motion_plan, h, stream, burst, motion_timeout_s)
                continue
            drv.send(h)
        report.host_still_answers = drv.state() is not None
    finally:
        if token is not None:
            token.undeclare()
        report.wall_s = time.perf_counter() - t0
    return report


def _episode(
    drv: _Driver, plan: Plan, first: Hostile, stream: Iterator[Hostile], burst: int, motion_timeout_s: float
) -> None:
    """One motion, and hostile requests while it moves (module docstring); ``first`` and ``burst`` - 1 more of the
    stream are sent during it.
    """
    report = drv.report
    replies: list[zenoh.Reply] = []
    ended = threading.Event()
    execute = wire.pack("execute", client_id=LEGIT_CLIENT, plan=wire.plan_to_wire(plan))
    handler = zenoh.handlers.Callback(replies.append, ended.set, indirect=False)
    drv.session.get(key(drv.name, "execute"), handler, payload=execute, timeout=motion_timeout_s)
    report.motions += 1

    def busy() -> bool:
        st = drv.state()
        return st is not None and st.busy and st.client_id == LEGIT_CLIENT

    if not _wait(busy, drv.timeout_s):
        report.unexpected["motion-start"] += 1
        report.examples.append("motion-start: the legitimate execute did not start")
        ended.wait(motion_timeout_s)
        return
    time.sleep(0.1)  # the worker has armed the motion's stop (busy is reported from the moment it is queued)
    other = "fuzzer-2"
    for kind, fields in (
        ("execute", {"client_id": other, "plan": wire.plan_to_wire(plan)}),
        ("home", {"client_id": other}),
        ("reset", {"client_id": other, "seed": 0}),
    ):
        drv.send(Hostile(kind, wire.pack(kind, **fields), "busy", f"second-{kind}-while-moving"))
    for bad in (
        {"v": 1, "kind": "stop", "client_id": "a/b"},
        {"v": 1, "kind": "stop"},
        {"v": 2, "kind": "stop", "client_id": other},
        {"v": 1, "kind": "stop", "client_id": other, "all": True},
    ):
        drv.send(Hostile("stop", _pack(bad), "invalid", "hostile-stop-while-moving"))
    stopped_once = False
    pending = [first, *(h for _, h in zip(range(burst - 1), stream, strict=False))]
    for h in pending:
        if h.expect == "done":  # a valid stop: the first finds the motion
            family = "stop-after-stop" if stopped_once else "stop-while-moving"
            drv.send(replace(h, family=family), stopped=not stopped_once)
            stopped_once = True
        else:
            drv.send(h)
    if not stopped_once:
        drv.send(Hostile("stop", wire.pack("stop", client_id=other), "done", "stop-while-moving"), stopped=True)
    if not ended.wait(motion_timeout_s) or not replies:
        report.unexpected["motion-reply"] += 1
        report.examples.append(f"motion-reply: no reply within {motion_timeout_s} s")
        return
    r = replies[0]
    data = r.ok.payload.to_bytes() if r.ok is not None else r.err.payload.to_bytes()  # type: ignore[union-attr]
    msg = wire.decode_reply(data, "execute")
    if isinstance(msg, wire.ErrorReply) and msg.code == "aborted" and "asked to stop" in msg.message:
        report.stopped_motions += 1
    else:
        report.unexpected["motion-reply"] += 1
        report.examples.append(f"motion-reply: expected aborted by the stop, got {str(msg)[:300]}")
    if not _wait(lambda: (st := drv.state()) is not None and not st.busy, motion_timeout_s):
        report.unexpected["motion-end"] += 1
        report.examples.append("motion-end: the host stayed busy after the stopped motion")
