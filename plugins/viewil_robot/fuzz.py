"""Hostile requests for a robot host: what the fuzz test and ``benchmarks/robot_fuzz.py`` throw at it.

``hostile_requests(limits, seed=, n=)`` yields ``Hostile(kind, payload, expect)``: ``payload`` is sent to the
queryable of request ``kind`` and must be answered with an ``ErrorReply`` of code ``expect`` ("invalid": the bytes or
the schema; "limit": a well-formed plan that breaks ``limits``; "state": a reset-done with no reset waiting). None of
them may move the arm. The families, drawn uniformly: random bytes, msgpack values that are not messages, wrong
versions and kinds, wrong field types, unknown fields, NaN and infinity, oversized and lying arrays, forbidden dtypes,
out-of-workspace and forbidden-zone waypoints, over-speed and over-acceleration, plans over the waypoint limit, bad
seeds and scenes, bad client ids, extension types, oversized messages.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

from view_core.checks import Seed, seed_sequence
from viewil_robot.limits import Limits
from viewil_robot.wire import MAX_REQUEST_BYTES, MAX_WIRE_WAYPOINTS, array_to_wire

__all__ = ["Hostile", "hostile_requests", "FAMILIES"]


@dataclass(frozen=True)
class Hostile:
    kind: str
    payload: bytes
    expect: str
    family: str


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
    kind = str(mk.rng.choice(["execute", "home", "reset", "state", "info", "reset-done"]))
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
)


def hostile_requests(limits: Limits, *, seed: Seed, n: int) -> Iterator[Hostile]:
    """``n`` hostile requests for a host with ``limits``, drawn from ``seed`` (the same seed, the same requests)."""
    rng = np.random.default_rng(seed_sequence(seed, owner="hostile_requests"))
    mk = _Maker(limits, rng)
    for _ in range(n):
        yield FAMILIES[int(rng.integers(len(FAMILIES)))](mk)
