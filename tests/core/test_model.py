import numpy as np
import pytest

from view_core.errors import ShapeError
from view_core.model import Box, Camera, ObjectTrack, Plan, Prior, RolloutResult, Scene, SceneObject, Trajectory


def look_at_camera() -> Camera:
    # camera 1 m above the origin looking straight down: camera z = world -z, camera x = world x, camera y = world -y
    R = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [0, 0, 1.0]
    return Camera(width_px=640, height_px=480, fx_px=500, fy_px=500, cx_px=320, cy_px=240, world_from_camera=T)


def test_camera_projection_round_trip():
    cam = look_at_camera()
    pts = np.array([[0.0, 0.0, 0.0], [0.1, 0.2, 0.3], [-0.2, 0.1, 0.5]])
    uv = cam.project(pts)
    assert np.allclose(uv[0], [320, 240])
    # +x world -> +u; +y world -> -v (camera y is world -y)
    assert uv[1, 0] > 320 and uv[1, 1] < 240
    back = cam.deproject(uv, cam.depth(pts))
    assert np.allclose(back, pts, atol=1e-12)


def test_camera_behind_gives_nan():
    uv = look_at_camera().project(np.array([[0.0, 0.0, 2.0]]))
    assert np.isnan(uv).all()


def test_trajectory_validation_names_the_field():
    with pytest.raises(ShapeError, match=r"Trajectory.positions_m: expected shape \(3, 3\), got \(3, 2\)"):
        Trajectory(times_s=[0, 1, 2], positions_m=np.zeros((3, 2)), contact=[0, 0, 0], gripper=[0, 0, 0])
    with pytest.raises(ShapeError, match="strictly increasing"):
        Trajectory(times_s=[0, 1, 1], positions_m=np.zeros((3, 3)), contact=[0, 0, 0], gripper=[0, 0, 0])
    with pytest.raises(ShapeError, match="non-finite"):
        Trajectory(times_s=[0, 1, 2], positions_m=[[0, 0, np.nan]] * 3, contact=[0, 0, 0], gripper=[0, 0, 0])
    with pytest.raises(ShapeError, match=r"gripper.*\[0, 1\]"):
        Trajectory(times_s=[0, 1, 2], positions_m=np.zeros((3, 3)), contact=[0, 0, 0], gripper=[0, 2, 0])


def test_arrays_are_frozen():
    t = Trajectory(times_s=[0, 1], positions_m=np.zeros((2, 3)), contact=[0, 1], gripper=[0, 1])
    with pytest.raises(ValueError):
        t.positions_m[0, 0] = 1.0
    assert t.contact.dtype == bool


def test_prior_requires_aligned_tracks():
    hand = Trajectory(times_s=[0, 1], positions_m=np.zeros((2, 3)), contact=[0, 1], gripper=[0, 1])
    obj = ObjectTrack(tag="cup", times_s=[0, 1, 2], positions_m=np.zeros((3, 3)))
    with pytest.raises(ShapeError, match="hand has 2 samples but obj has 3"):
        Prior(hand=hand, obj=obj)


def test_plan_grasp_rows_and_round_trip():
    plan = Plan(positions_m=np.zeros((4, 3)), gripper=[0, 1, 1, 0], index=[0, 1, 2, 3])
    assert plan.grasp_rows().tolist() == [1]
    again = Plan.from_dict(plan.to_dict())
    assert np.array_equal(again.gripper, plan.gripper) and np.array_equal(again.index, plan.index)
    with pytest.raises(ShapeError, match="missing field 'index'"):
        Plan.from_dict({"positions_m": [[0, 0, 0]], "gripper": [0]})


def test_box():
    b = Box(lower=[0, 0, 0], upper=[1, 2, 3])
    assert b.contains(np.array([[0.5, 1, 1], [2, 0, 0]])).tolist() == [True, False]
    assert np.allclose(b.clip(np.array([2.0, -1, 1])), [1, 0, 1])
    with pytest.raises(ShapeError, match="below lower"):
        Box(lower=[1, 0], upper=[0, 0])


def test_a_scene_has_no_other_objects_unless_given_and_checks_them():
    assert Scene(object_position_m=[0.5, 0.0, 0.05], object_yaw_rad=0.1).others == ()
    box = SceneObject(name="b", shape="box", size_m=[0.05, 0.04, 0.03], rgba=[1, 0.5, 0, 1], position_m=[0.4, 0, 0.015])
    scene = Scene(object_position_m=[0.5, 0.0, 0.05], others=[box])
    assert scene.others == (box,) and box.size_m == (0.05, 0.04, 0.03) and box.role == "distractor"
    assert not box.position_m.flags.writeable
    bad = {
        "shape": ({"shape": "cone"}, "shape: expected one of box"),
        "size": ({"size_m": (0.05,)}, "size_m: a box takes 3 positive sizes"),
        "rgba": ({"rgba": (1.5, 0, 0, 1)}, r"rgba: expected 4 numbers in \[0, 1\]"),
        "role": ({"role": "prop"}, "role: expected distractor or target"),
        "position": ({"position_m": [0.4, 0.0]}, "position_m"),
    }
    base = {
        "name": "b",
        "shape": "box",
        "size_m": (0.05, 0.04, 0.03),
        "rgba": (1, 0.5, 0, 1),
        "position_m": [0.4, 0, 0],
    }
    for edit, message in bad.values():
        with pytest.raises(ShapeError, match=message):
            SceneObject(**{**base, **edit})
    with pytest.raises(ShapeError, match="Scene.others: expected SceneObject"):
        Scene(object_position_m=[0.5, 0.0, 0.05], others=[base])


def test_a_rollouts_metres_per_pixel_are_per_row_and_positive_nan_where_unmeasured():
    base = dict(
        ee_positions_m=np.zeros((2, 3)),
        object_positions_m=np.zeros((2, 3)),
        holding=[False, False],
        object_start_m=np.zeros(3),
        object_final_m=np.zeros(3),
        object_upright=True,
    )
    r = RolloutResult(**base, object_m_per_px=[0.004, np.nan])
    assert r.object_m_per_px.dtype == np.float64 and np.isnan(r.object_m_per_px[1])
    with pytest.raises(ShapeError, match="object_m_per_px"):
        RolloutResult(**base, object_m_per_px=[0.004])
    with pytest.raises(ShapeError, match="object_m_per_px: metres per pixel must be > 0"):
        RolloutResult(**base, object_m_per_px=[0.004, 0.0])
