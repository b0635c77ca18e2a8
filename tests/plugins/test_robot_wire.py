"""The robot host's wire format, limits and configs (``viewil_robot.wire``, ``.limits``, ``.config``): round trips
bit for bit, and every kind of bad message or command refused with the field named. No zenoh session here.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import replace
from pathlib import Path

import msgpack
import numpy as np
import pytest
from viewil_robot import wire
from viewil_robot.config import ClientConfig, HostConfig, load_client_config, load_host_config
from viewil_robot.errors import LimitError, WireError
from viewil_robot.fuzz import FAMILIES, hostile_requests
from viewil_robot.limits import Limits, Zone, check_plan, segment_enters_box

from view_core.errors import ConfigError, ShapeError
from view_core.model import Camera, Plan, RolloutResult, Scene, SceneObject

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "robot"
HOME_M = np.array([0.30689, 0.0, 0.48528])


@pytest.fixture(scope="module")
def limits() -> Limits:
    base = load_host_config(EXAMPLES / "host-sim.toml").limits
    post = Zone(name="post", lower_m=(0.45, -0.05, 0.01), upper_m=(0.55, 0.05, 0.40))
    return base.model_copy(update={"forbidden_zones": (*base.forbidden_zones, post)})


def _plan(positions, gripper=None) -> Plan:
    p = np.asarray(positions, dtype=np.float64)
    g = np.zeros(len(p)) if gripper is None else np.asarray(gripper, dtype=np.float64)
    return Plan(positions_m=p, gripper=g, index=np.arange(len(p)))


def _execute(plan: Plan, **over) -> bytes:
    return wire.pack("execute", **{"client_id": "c1", "plan": wire.plan_to_wire(plan), **over})


def _refused(data: bytes, kind: str = "execute") -> WireError:
    with pytest.raises(WireError) as info:
        wire.decode_request(data, kind)
    return info.value


# round trips ---
def test_a_plan_and_a_scene_travel_bit_for_bit():
    rng = np.random.default_rng(0)
    plan = Plan(positions_m=rng.random((5, 3)), gripper=np.array([0, 0, 1, 1, 0.5]), index=np.array([0, 2, 3, 7, 9]))
    req = wire.decode_request(_execute(plan, render=True, speed_mps=0.25), "execute")
    assert isinstance(req, wire.ExecuteRequest)
    back = req.plan.to_plan()
    assert back.positions_m.tobytes() == plan.positions_m.tobytes()
    assert np.array_equal(back.gripper, plan.gripper) and np.array_equal(back.index, plan.index)
    assert req.render is True and req.speed_mps == 0.25 and req.accel_mps2 is None
    scene = Scene(object_position_m=np.array([0.5, -0.1, 0.05]), object_yaw_rad=0.3)
    msg = wire.decode_request(wire.pack("reset", client_id="c1", seed=7, scene=wire.scene_to_wire(scene)), "reset")
    assert isinstance(msg, wire.ResetRequest) and msg.seed == 7 and msg.scene is not None
    got = msg.scene.to_scene()
    assert got.object_position_m.tobytes() == scene.object_position_m.tobytes() and got.object_yaw_rad == 0.3


def test_a_scene_with_other_objects_travels_and_one_without_is_the_message_it_was():
    box = SceneObject(
        name="orange_box_0",
        shape="box",
        size_m=(0.05, 0.04, 0.03),
        rgba=(0.95, 0.45, 0.05, 1.0),
        position_m=np.array([0.41, -0.2, 0.015]),
        yaw_rad=0.7,
    )
    cup = SceneObject(
        name="yellow",
        shape="cylinder",
        size_m=(0.025, 0.1),
        rgba=(0.92, 0.8, 0.1, 1.0),
        position_m=np.array([0.6, 0.1, 0.05]),
        role="target",
    )
    scene = Scene(object_position_m=np.array([0.5, -0.1, 0.05]), object_yaw_rad=0.3, others=(box, cup))
    msg = wire.decode_request(wire.pack("reset", client_id="c1", scene=wire.scene_to_wire(scene)), "reset")
    assert isinstance(msg, wire.ResetRequest) and msg.scene is not None
    got = msg.scene.to_scene()
    assert len(got.others) == 2 and all(
        (a.name, a.shape, a.size_m, a.rgba, a.yaw_rad, a.role, a.position_m.tobytes())
        == (b.name, b.shape, b.size_m, b.rgba, b.yaw_rad, b.role, b.position_m.tobytes())
        for a, b in zip(got.others, scene.others, strict=True)
    )
    # no others: the keys an older host knows, nothing more (its messages refuse unknown keys)
    bare = wire.scene_to_wire(Scene(object_position_m=np.array([0.5, -0.1, 0.05])))
    assert set(bare) == {"object_position_m", "object_yaw_rad"}
    assert wire.decode_request(wire.pack("reset", client_id="c1", scene=bare), "reset").scene.to_scene().others == ()


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        ({"shape": "cone"}, "shape"),
        ({"size_m": [0.05, 0.04]}, "size_m"),
        ({"size_m": [0.05, -0.04, 0.03]}, "size_m"),
        ({"rgba": [1.0, 0.0, 0.0]}, "rgba"),
        ({"rgba": [2.0, 0.0, 0.0, 1.0]}, "rgba"),
        ({"role": "prop"}, "role"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_a_bad_scene_object_is_refused(edit, field):
    box = {
        "name": "b",
        "shape": "box",
        "size_m": [0.05, 0.04, 0.03],
        "rgba": [1.0, 0.5, 0.0, 1.0],
        "position_m": wire.array_to_wire(np.array([0.4, 0.0, 0.015])),
        "yaw_rad": 0.0,
        "role": "distractor",
    }
    scene = {**wire.scene_to_wire(Scene(object_position_m=np.array([0.5, 0.0, 0.05]))), "others": [{**box, **edit}]}
    error = _refused(wire.pack("reset", client_id="c1", scene=scene), "reset")
    assert field in str(error)


def test_a_rollout_with_frames_nan_pixels_and_info_travels_bit_for_bit():
    rng = np.random.default_rng(1)
    px = rng.random((4, 2)) * 300
    px[2] = np.nan  # the object out of view: data, not an error
    result = RolloutResult(
        ee_positions_m=rng.random((4, 3)),
        object_positions_m=rng.random((4, 3)),
        holding=np.array([False, True, True, False]),
        object_start_m=rng.random(3),
        object_final_m=rng.random(3),
        object_upright=np.bool_(True),
        object_lost=False,
        object_pixels=px,
        sim_steps=1234,
        duration_s=5.1,
        frames=rng.integers(0, 256, size=(3, 24, 32, 3), dtype=np.uint8),
        waypoint_rgb=rng.integers(0, 256, size=(4, 24, 32, 3), dtype=np.uint8),
        waypoint_depth_m=np.where(rng.random((4, 24, 32)) < 0.1, np.nan, rng.random((4, 24, 32))).astype(np.float32),
        fingers_blocked=np.array([False, True, False, False]),
        info={"clipped": [False, True], "guard_stops": [np.int64(1)], "final_tilt_deg": np.float64(2.5), "ok": True},
    )
    data = wire.pack("execute", result=wire.rollout_to_wire(result), wall_s=0.01)
    reply = wire.decode_reply(data, "execute")
    assert isinstance(reply, wire.ExecuteReply)
    back = reply.result.to_rollout()
    for name in (
        "ee_positions_m",
        "object_positions_m",
        "holding",
        "object_start_m",
        "object_final_m",
        "frames",
        "waypoint_rgb",
        "waypoint_depth_m",  # NaN where there is no reading: compared as bytes
        "fingers_blocked",
    ):
        assert getattr(back, name).tobytes() == np.asarray(getattr(result, name)).tobytes(), name
    assert np.array_equal(back.object_pixels, px, equal_nan=True)
    assert back.object_upright is True and back.sim_steps == 1234 and back.duration_s == 5.1
    assert back.info == {"clipped": [False, True], "guard_stops": [1], "final_tilt_deg": 2.5, "ok": True}
    # a robot that does not report its gripper's sense sends none, and none arrives
    unsensed = wire.rollout_to_wire(replace(result, fingers_blocked=None))
    bare = wire.decode_reply(wire.pack("execute", result=unsensed, wall_s=0.01), "execute")
    assert isinstance(bare, wire.ExecuteReply) and bare.result.to_rollout().fingers_blocked is None
    # one of the wrong length is refused, naming it
    bad = {**wire.rollout_to_wire(result), "fingers_blocked": wire.array_to_wire(np.array([True, False]))}
    with pytest.raises(ShapeError, match="fingers_blocked"):
        wire.decode_reply(wire.pack("execute", result=bad, wall_s=0.01), "execute").result.to_rollout()


def test_a_camera_travels_exactly():
    cam = Camera(
        width_px=320, height_px=240, fx_px=257.3, fy_px=257.3, cx_px=160, cy_px=120, world_from_camera=np.eye(4)
    )
    got = wire.CameraMsg.model_validate(wire.camera_to_wire(cam)).to_camera()
    for name in ("width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px"):
        assert getattr(got, name) == getattr(cam, name), name
    assert got.world_from_camera.tobytes() == cam.world_from_camera.tobytes()


def test_an_error_reply_names_its_field():
    reply = wire.decode_reply(wire.error_reply("limit", "too fast", "speed_mps"), "execute")
    assert isinstance(reply, wire.ErrorReply) and (reply.code, reply.field, reply.message) == (
        "limit",
        "speed_mps",
        "too fast",
    )


def test_arrays_of_other_dtypes_cannot_be_sent():
    with pytest.raises(WireError, match="int64 cannot travel"):
        wire.array_to_wire(np.arange(3))
    with pytest.raises(WireError, match="cannot travel"):
        wire.rollout_to_wire(
            RolloutResult(
                ee_positions_m=np.zeros((1, 3)),
                object_positions_m=np.zeros((1, 3)),
                holding=np.zeros(1, bool),
                object_start_m=np.zeros(3),
                object_final_m=np.zeros(3),
                object_upright=True,
                info={"when": object()},
            )
        )


# refusals, each naming its field ---
def test_random_bytes_and_non_messages_are_refused_as_the_message():
    rng = np.random.default_rng(2)
    for _ in range(300):
        err = _refused(rng.bytes(int(rng.integers(0, 64))))
        assert err.field in ("(message)", "v", "kind")  # a few random byte strings are valid msgpack maps
    assert _refused(msgpack.packb([1, 2, 3])).field == "(message)"
    assert _refused(msgpack.packb(msgpack.ExtType(3, b"x"))).field == "(message)"
    assert _refused(b"\x91" * 5000 + b"\xc0").field == "(message)"  # nested far too deep for msgpack's stack
    assert _refused(msgpack.packb({1: 2})).field == "(message)"  # non-string keys


@pytest.mark.parametrize("version", [0, 2, "1", True, 1.0, None])
def test_a_wrong_version_is_refused_naming_v(version):
    data = msgpack.packb({"v": version, "kind": "state"})
    err = _refused(data, "state")
    assert err.field == "v" and "version" in err.reason


def test_a_request_sent_to_the_wrong_queryable_is_refused_naming_kind():
    assert _refused(wire.pack("home", client_id="c1"), "execute").field == "kind"


@pytest.mark.parametrize(
    ("over", "field"),
    [
        ({"client_id": 7}, "client_id"),
        ({"client_id": "a/b"}, "client_id"),
        ({"render": "yes"}, "render"),
        ({"render": 1}, "render"),
        ({"speed_mps": "0.1"}, "speed_mps"),
        ({"speed_mps": True}, "speed_mps"),
        ({"speed_mps": float("nan")}, "speed_mps"),
        ({"accel_mps2": float("inf")}, "accel_mps2"),
        ({"speed_mps": -1.0}, "speed_mps"),
        ({"surprise": 1}, "surprise"),
    ],
)
def test_wrong_field_types_are_refused_naming_the_field(over, field):
    plan = _plan([[0.4, 0.0, 0.2]])
    err = _refused(_execute(plan, **over))
    assert err.field == field, err


def _with_positions(array: dict) -> bytes:
    return wire.pack(
        "execute",
        client_id="c1",
        plan={"positions_m": array, "gripper": wire.array_to_wire(np.zeros(2)), "index": [0, 1]},
    )


@pytest.mark.parametrize(
    ("array", "why"),
    [
        (
            {"dtype": "float64", "shape": [2, 3], "data": np.array([[0.4, 0, np.nan], [0.4, 0, 0.2]]).tobytes()},
            "non-finite",
        ),
        (
            {"dtype": "float64", "shape": [2, 3], "data": np.array([[0.4, 0, np.inf], [0.4, 0, 0.2]]).tobytes()},
            "non-finite",
        ),
        ({"dtype": "float64", "shape": [10**9, 3], "data": b"\x00" * 48}, "elements"),
        ({"dtype": "float64", "shape": [2**62, 2**62, 3], "data": b""}, "shape"),
        ({"dtype": "float64", "shape": [2, 3], "data": b"\x00" * 47}, "bytes of data"),
        ({"dtype": "int64", "shape": [2, 3], "data": b"\x00" * 48}, "dtype"),
        ({"dtype": "object", "shape": [2, 3], "data": b"\x00" * 48}, "dtype"),
        ({"dtype": "float32", "shape": [2, 3], "data": b"\x00" * 24}, "dtype"),
        ({"dtype": "float64", "shape": [2, 2], "data": b"\x00" * 32}, "shape"),
        ({"dtype": "float64", "shape": [2, -3], "data": b""}, "shape"),
        ({"dtype": "float64", "shape": [True, 3], "data": b"\x00" * 24}, "shape"),
        ({"dtype": "float64", "shape": [2, 3], "data": "text"}, "raw bytes"),
        ({"dtype": "float64", "shape": [2, 3]}, "array"),
    ],
)
def test_bad_arrays_are_refused_naming_the_array(array, why):
    err = _refused(_with_positions(array))
    assert err.field == "plan.positions_m" and why in err.reason, err


def test_bool_arrays_hold_only_zero_or_one():
    bad = {"dtype": "bool", "shape": [2], "data": b"\x00\x02"}
    with pytest.raises(ValueError, match="bool data"):
        wire.RolloutMsg.model_validate(
            {
                "ee_positions_m": wire.array_to_wire(np.zeros((2, 3))),
                "object_positions_m": wire.array_to_wire(np.zeros((2, 3))),
                "holding": bad,
                "object_start_m": wire.array_to_wire(np.zeros(3)),
                "object_final_m": wire.array_to_wire(np.zeros(3)),
                "object_upright": True,
                "object_lost": False,
                "object_pixels": None,
                "sim_steps": 0,
                "duration_s": 0.0,
                "frames": None,
                "info": {},
            }
        )


@pytest.mark.parametrize(
    ("plan", "field", "why"),
    [
        ({"gripper": [1.5, 0.0]}, "plan.gripper", "[0, 1]"),
        ({"index": [0]}, "plan.index", "entries for 2 waypoints"),
        ({"index": [-1, 0]}, "plan.index[0]", "greater than or equal"),
    ],
)
def test_inconsistent_plans_are_refused_naming_the_field(plan, field, why):
    base = {
        "positions_m": wire.array_to_wire(np.full((2, 3), 0.3)),
        "gripper": wire.array_to_wire(np.zeros(2)),
        "index": [0, 1],
    }
    base.update(
        {k: wire.array_to_wire(np.array(v, dtype=np.float64)) if k == "gripper" else v for k, v in plan.items()}
    )
    err = _refused(wire.pack("execute", client_id="c1", plan=base))
    assert err.field == field and why in err.reason, err


def test_an_oversized_request_is_refused_unread():
    data = wire.pack("state", padding=b"\x00" * (wire.MAX_REQUEST_BYTES + 1))
    err = _refused(data, "state")
    assert err.field == "(message)" and "allowed" in err.reason


def test_bad_seeds_and_scenes_are_refused_naming_the_field():
    assert _refused(wire.pack("reset", client_id="c1", seed=2**64 - 1), "reset").field == "seed"
    assert _refused(wire.pack("reset", client_id="c1", seed=1.5), "reset").field == "seed"
    scene = {"object_position_m": wire.array_to_wire(np.zeros(4))}
    assert _refused(wire.pack("reset", client_id="c1", scene=scene), "reset").field == "scene.object_position_m"


# limits ---
def _check(limits: Limits, positions, **kw):
    p = np.asarray(positions, dtype=np.float64)
    return check_plan(limits, p, np.zeros(len(p)), start_m=HOME_M, **kw)


def test_a_plan_inside_the_limits_passes_with_the_default_speed(limits):
    ok = _check(limits, [[0.35, 0.2, 0.3], [0.6, 0.2, 0.05], [0.6, 0.2, 0.2]])
    assert ok.speed_mps == limits.default_speed_mps and ok.accel_mps2 == limits.default_accel_mps2
    assert ok.path_m > 0 and ok.estimated_s == pytest.approx(ok.path_m / ok.speed_mps)


def test_a_waypoint_outside_the_workspace_is_refused_naming_it(limits):
    with pytest.raises(LimitError, match="outside the workspace") as info:
        _check(limits, [[0.35, 0.2, 0.3], [0.35, 0.2, 0.005]])
    assert info.value.field == "plan.positions_m[1]"


def test_a_waypoint_in_a_forbidden_zone_is_refused_naming_the_zone(limits):
    with pytest.raises(LimitError, match="'post'") as info:
        _check(limits, [[0.35, 0.2, 0.3], [0.5, 0.0, 0.2]])
    assert info.value.field == "plan.positions_m[1]"


def test_a_move_through_a_forbidden_zone_is_refused_though_both_ends_are_clear(limits):
    with pytest.raises(LimitError, match="enters forbidden zone 'post'") as info:
        _check(limits, [[0.35, 0.2, 0.3], [0.40, 0.0, 0.2], [0.65, 0.0, 0.2]])
    assert info.value.field == "plan.positions_m[2]"
    assert segment_enters_box(np.zeros(3), np.ones(3), np.full(3, 0.4), np.full(3, 0.6))
    assert not segment_enters_box(np.zeros(3), np.array([1.0, 0, 0]), np.full(3, 0.4), np.full(3, 0.6))


@pytest.mark.parametrize(("field", "factor"), [("speed_mps", 1.01), ("accel_mps2", 2.0)])
def test_over_speed_and_over_acceleration_are_refused(limits, field, factor):
    top = limits.max_tcp_speed_mps if field == "speed_mps" else limits.max_tcp_accel_mps2
    with pytest.raises(LimitError, match="above the host's limit") as info:
        _check(limits, [[0.35, 0.2, 0.3]], **{field: top * factor})
    assert info.value.field == field


def test_a_plan_too_long_or_too_slow_is_refused(limits):
    many = np.tile([[0.35, 0.2, 0.3], [0.35, -0.2, 0.3]], (limits.max_plan_waypoints // 2 + 1, 1))
    with pytest.raises(LimitError, match="max_plan_waypoints") as info:
        _check(limits, many)
    assert info.value.field == "plan.positions_m"
    slow = limits.model_copy(update={"max_plan_duration_s": 1.0})
    with pytest.raises(LimitError, match="max_plan_duration_s"):
        _check(slow, [[0.35, 0.3, 0.3], [0.35, -0.3, 0.3], [0.65, -0.3, 0.3]])


def test_non_finite_numbers_are_refused_by_the_limits_themselves(limits):
    with pytest.raises(LimitError, match="non-finite") as info:
        _check(limits, [[0.35, 0.2, 0.3], [np.nan, 0.2, 0.3]])
    assert info.value.field == "plan.positions_m[1]"


def test_limits_refuse_inconsistent_or_non_finite_settings():
    good = load_host_config(EXAMPLES / "host-sim.toml").limits.model_dump()
    for over, field in (
        ({"default_speed_mps": 9.0}, "default_speed_mps"),
        ({"max_tcp_speed_mps": float("inf")}, "max_tcp_speed_mps"),
        ({"workspace_upper_m": (0.0, 0.0, 0.0)}, "workspace_upper_m"),
        ({"max_plan_waypoints": 10**6}, "max_plan_waypoints"),
    ):
        with pytest.raises(ConfigError, match=field):
            Limits.parse("limits", {**good, **over})


# configs ---
def test_the_example_configs_load():
    host = load_host_config(EXAMPLES / "host-sim.toml")
    assert isinstance(host, HostConfig) and host.backend.robot == "pybullet-panda" and host.reset.mode == "auto"
    assert host.zenoh.listen == ("tcp/127.0.0.1:7447",) and not host.zenoh.multicast_scouting
    client = load_client_config(EXAMPLES / "client.toml")
    assert isinstance(client, ClientConfig) and client.zenoh.connect == host.zenoh.listen
    assert client.robot_name == host.name


def test_a_bad_config_names_its_file_and_field(tmp_path):
    text = (EXAMPLES / "host-sim.toml").read_text().replace('listen = ["tcp/127.0.0.1:7447"]', 'listen = ["7447"]')
    path = tmp_path / "host.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"host\.toml.*zenoh\.listen"):
        load_host_config(path)
    path.write_text("name = ")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_host_config(path)
    with pytest.raises(ConfigError, match="cannot read"):
        load_host_config(tmp_path / "missing.toml")


# the fuzzer's requests, decoded here without a host ---
def test_every_hostile_request_is_refused_as_the_fuzzer_expects(limits):
    seen: Counter[str] = Counter()
    for h in hostile_requests(limits, seed=0, n=1500):
        seen[h.family] += 1
        try:
            req = wire.decode_request(h.payload, h.kind)
            if isinstance(req, wire.ExecuteRequest):
                _ = check_plan(
                    limits,
                    req.plan.positions_m,
                    req.plan.gripper,
                    start_m=HOME_M,
                    speed_mps=req.speed_mps,
                    accel_mps2=req.accel_mps2,
                )
            # decoded alone, a reset-done finds no reset waiting and a valid stop is answered "done"
            got = {wire.ResetDoneRequest: "state", wire.StopRequest: "done"}.get(type(req), "accepted")
        except WireError:
            got = "invalid"
        except LimitError:
            got = "limit"
        assert got == h.expect, (h.family, got)
    assert len(seen) == len(FAMILIES)  # 1500 draws cover every family
