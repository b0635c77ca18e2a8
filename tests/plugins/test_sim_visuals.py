"""What the robot camera draws: the low-poly arm and the cut floor keep the physics, the images and the cup's pixels."""

import re
from pathlib import Path

import numpy as np
import pybullet_data
import pytest
from test_sim_world_others import OTHERS
from viewil_sim import PandaWorld
from viewil_sim.arm_mesh import ARM_LINKS, simplify_obj, write_low_poly_panda
from viewil_sim.camera import FAR_M, NEAR_M, CameraRig
from viewil_sim.floor import visible_tiles
from viewil_sim.stage import TABLE_HEIGHT_M, TABLE_TOP_M

from view_core.model import Plan, Scene
from view_core.registry import Registry

CUP = np.array([0.52, 0.04, 0.05])
#: the original visuals: pybullet_data's Panda meshes and its whole floor
DETAILED = {"arm_visual_cell_m": 0.0, "floor_tile_m": 0.0}
#: a move: approach, grasp, carry past the arm's front (where it hides part of the cup), place, release, retreat
PLAN = Plan(
    positions_m=[
        [0.44, 0.04, 0.30],
        [0.52, 0.04, 0.07],
        [0.50, -0.06, 0.16],
        [0.42, -0.12, 0.08],
        [0.42, -0.12, 0.07],
        [0.40, -0.10, 0.25],
    ],
    gripper=[0, 1, 1, 1, 0, 0],
    index=[0, 1, 2, 3, 4, 5],
)
SIM_FIELDS = ("ee_positions_m", "object_positions_m", "holding", "object_start_m", "object_final_m")


def warm(world):
    """Connect and draw one image to throw away: pybullet draws a client's first image a pixel off (measured: one
    pixel, one grey level), which the layered camera throws away itself."""
    world.connect()
    world.render()


def rollout(**params):
    with PandaWorld(**params) as world:
        warm(world)
        world.reset(scene=Scene(object_position_m=CUP))
        return world.execute(PLAN, waypoint_frames=True)


@pytest.fixture(scope="module")
def detailed():
    return rollout(**DETAILED)


@pytest.fixture(scope="module")
def default():
    return rollout()


def cube_obj(n: int) -> str:
    """A unit square subdivided n x n (v/vt/vn corners), one v//vn face, a material switch half way."""
    lines = ["mtllib m.mtl", "o sheet", "usemtl a"]
    for i in range(n + 1):
        for j in range(n + 1):
            lines += [f"v {i / n} {j / n} 0", f"vt {i / n} {j / n}"]
    lines.append("vn 0 0 1")
    k = 0
    for i in range(n):
        for j in range(n):
            a, d = i * (n + 1) + j + 1, i * (n + 1) + j + 2
            b, c = a + n + 1, d + n + 1
            if k == n * n // 2:
                lines.append("usemtl b")
            lines += [f"f {a}/{a}/1 {b}/{b}/1 {c}/{c}/1", f"f {a}//1 {c}//1 {d}//1"]
            k += 1
    return "\n".join(lines) + "\n"


# simplify_obj -------------------------------------------------------------------------------------------------
def test_a_cell_finer_than_the_mesh_keeps_every_face_and_corner():
    text = cube_obj(4)
    out = simplify_obj(text, 0.01)
    faces = [line for line in out.splitlines() if line.startswith("f ")]
    assert len(faces) == 32
    assert sum("//" in f for f in faces) == 16  # a corner without a texture coordinate stays without one
    assert [line for line in out.splitlines() if line.startswith(("mtllib", "o ", "usemtl"))] == [
        "mtllib m.mtl",
        "o sheet",
        "usemtl a",
        "usemtl b",
    ]


def test_a_coarse_cell_merges_vertices_drops_collapsed_faces_and_is_deterministic():
    text = cube_obj(8)
    out = simplify_obj(text, 0.26)
    faces = [line for line in out.splitlines() if line.startswith("f ")]
    verts = [line for line in out.splitlines() if line.startswith("v ")]
    assert 0 < len(faces) < 128 // 4 and len(verts) <= 25  # 5 x 5 cells at most
    for face in faces:  # every index points at a written vertex
        assert all(1 <= int(c.split("/")[0]) <= len(verts) for c in face.split()[1:])
    assert simplify_obj(text, 0.26) == out


def test_simplify_obj_refuses_polygons_and_a_bad_cell():
    with pytest.raises(ValueError, match="triangles"):
        simplify_obj("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1 4/1/1\n", 0.01)
    with pytest.raises(ValueError, match="cell_m"):
        simplify_obj(cube_obj(2), 0.0)


def test_the_low_poly_panda_has_a_tenth_of_the_triangles_and_the_same_links(tmp_path):
    path = write_low_poly_panda(pybullet_data.getDataPath(), tmp_path, 0.012)
    low = sum(p.read_text().count("\nf ") for p in path.parent.glob("*.obj"))
    src = Path(pybullet_data.getDataPath()) / "franka_panda"
    full = sum(p.read_text().count("\nf ") for p in (src / "meshes" / "visual").glob("*.obj"))
    assert full > 100_000 and low < full / 8
    original = (src / "panda.urdf").read_text()
    copy = path.read_text()
    # only mesh paths differ: the same lines once every filename attribute is blanked
    blank = re.compile(r'filename="[^"]*"')
    assert blank.sub("", copy) == blank.sub("", original)


def test_the_shoulder_to_forearm_links_take_their_own_cell(tmp_path):
    data = pybullet_data.getDataPath()
    fine = write_low_poly_panda(data, tmp_path / "fine", 0.012).parent
    mixed = write_low_poly_panda(data, tmp_path / "mixed", 0.012, link_cell_m=0.03).parent
    faces = lambda folder, name: (folder / name).read_text().count("\nf ")  # noqa: E731
    assert ARM_LINKS and all(faces(mixed, name) < faces(fine, name) / 3 for name in ARM_LINKS)
    for name in ("hand.obj", "finger.obj", "link6.obj"):  # what may cover an object keeps the fine cell
        assert (mixed / name).read_text() == (fine / name).read_text()


# the cut floor ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("eye", [(1.25, 0.0, 0.80), (1.2, 0.7, 0.5), (0.9, 0.1, 2.0)])
def test_the_cut_floor_draws_the_same_image_as_the_whole_plane(eye):
    views = {}
    for name, tile in (("whole", 0.0), ("cut", 0.25)):
        with PandaWorld(floor_tile_m=tile, camera_eye_m=eye, camera_layers=False) as world:
            warm(world)
            views[name] = world.render()
    (rgb_w, depth_w), (rgb_c, depth_c) = views["whole"], views["cut"]
    assert np.array_equal(rgb_w, rgb_c)
    # the same surface interpolated over smaller triangles: float noise, far below a millimetre
    assert float(np.max(np.abs(depth_w - depth_c))) < 1e-3


def test_floor_tiles_the_table_hides_or_the_camera_cannot_see_are_dropped():
    rig = CameraRig(width_px=320, height_px=240, fov_deg=50.0, eye_m=(1.25, 0.0, 0.8), target_m=(0.5, 0.0, 0.12))
    kw = {"floor_z_m": -TABLE_HEIGHT_M, "tile_m": 0.25, "near_m": NEAR_M, "far_m": FAR_M}
    tiles = visible_tiles(rig.camera, table_top_m=TABLE_TOP_M, **kw)
    centres = tiles + 0.125
    x0, x1, _, y1, _ = TABLE_TOP_M
    under = (centres[:, 0] > x0 + 0.2) & (centres[:, 0] < x1 - 0.2) & (np.abs(centres[:, 1]) < y1 - 0.2)
    assert not under.any()  # the middle of the table's footprint is hidden by its top
    assert not (centres[:, 0] > 1.25 + 0.25).any()  # behind the camera
    # without a table, the floor under it is kept
    no_table = visible_tiles(rig.camera, table_top_m=(0.0, 0.0, 0.0, 0.0, 0.0), **kw)
    assert len(no_table) > len(tiles)


def test_the_table_top_constant_is_the_loaded_table():
    with PandaWorld() as world:
        world.connect()
        x0, x1, y0, y1 = world._stage.table_xy
    # the AABB holds pybullet's collision margin; the visual top is the constant
    assert (x0, x1, y0, y1) == pytest.approx(TABLE_TOP_M[:4], abs=0.01)


# the low-poly arm against pybullet_data's ---------------------------------------------------------------------
def test_the_simplified_visuals_leave_the_physics_bit_identical(detailed, default):
    for name in SIM_FIELDS:
        assert np.array_equal(getattr(detailed, name), getattr(default, name)), name
    assert detailed.sim_steps == default.sim_steps and detailed.info == default.info


def test_views_of_the_low_poly_arm_keep_the_silhouette_and_the_cup(detailed, default):
    rgb_d, rgb_l = detailed.waypoint_rgb, default.waypoint_rgb
    depth_d, depth_l = detailed.waypoint_depth_m, default.waypoint_depth_m
    assert rgb_d.shape == rgb_l.shape == (len(PLAN), 240, 320, 3)
    # the arm's silhouette: what is nearer than the table and floor behind it (depth moved by more than 2 cm)
    moved = np.abs(depth_d - depth_l) > 0.02
    assert moved.mean() < 0.01  # at most 1% of the pixels of a view (measured 0.2-0.5%)
    detector = Registry().create("object_detectors", "color")
    for a, b in zip(rgb_d, rgb_l, strict=True):
        (da,), (db,) = detector.detect(a), detector.detect(b)
        assert da.tag == db.tag == "cup"
        # the cup's centroid within half a pixel, its mask within 5% (the arm hides a little more or less of it)
        assert np.linalg.norm(np.asarray(da.centroid_px) - np.asarray(db.centroid_px)) < 0.5
        assert abs(int(da.mask.sum()) - int(db.mask.sum())) <= 0.05 * da.mask.sum()


#: the moving bodies' window is drawn through another projection matrix: depth buffers agree to float rounding
#: (~1e-7 of the buffer, tens of micrometres at the far end of the table), colours exactly
DEPTH_TOL_M = 1e-4


def test_the_layered_views_are_the_single_pass_views(default):
    single = rollout(camera_layers=False)
    for name in SIM_FIELDS:
        assert np.array_equal(getattr(single, name), getattr(default, name)), name
    assert np.array_equal(single.waypoint_rgb, default.waypoint_rgb)
    assert float(np.max(np.abs(single.waypoint_depth_m - default.waypoint_depth_m))) < DEPTH_TOL_M


def test_layers_follow_the_cup_across_resets_and_match_a_single_pass_render():
    """Two resets (the cup re-loaded elsewhere), each viewed layered and in one pass."""
    views = {}
    for layers in (True, False):
        with PandaWorld(camera_layers=layers) as world:
            warm(world)
            got = []
            for xy in ((0.45, -0.1), (0.58, 0.15)):
                world.reset(scene=Scene(object_position_m=np.array([*xy, 0.05])))
                got.append(world.render())
            views[layers] = got
    for (rgb_a, depth_a), (rgb_b, depth_b) in zip(views[True], views[False], strict=True):
        assert np.array_equal(rgb_a, rgb_b) and float(np.max(np.abs(depth_a - depth_b))) < DEPTH_TOL_M
    assert not np.array_equal(views[True][0][0], views[True][1][0])  # the cup moved


def test_layers_with_distractors_the_arm_pushes_match_a_single_pass_render():
    """The distractors are movers: pushed by the open hand, each view layered is the view drawn in one pass."""
    others = OTHERS[:3]  # the three distractors (a box, a cylinder, a sphere)
    sweep = Plan(
        positions_m=[[0.45, 0.0, 0.2], [0.45, 0.0, 0.03], [0.45, -0.2, 0.03], [0.45, -0.2, 0.2]],
        gripper=[0, 0, 0, 0],
        index=[0, 1, 2, 3],
    )
    views = {}
    for layers in (True, False):
        with PandaWorld(camera_layers=layers) as world:
            warm(world)
            world.reset(scene=Scene(object_position_m=np.array([0.45, 0.1, 0.05])))  # none, then three
            world.render()
            world.reset(scene=Scene(object_position_m=CUP, others=others))
            views[layers] = world.execute(sweep, waypoint_frames=True)
    a, b = views[True], views[False]
    assert np.array_equal(a.waypoint_rgb, b.waypoint_rgb)
    assert float(np.max(np.abs(a.waypoint_depth_m - b.waypoint_depth_m))) < DEPTH_TOL_M
    assert not np.array_equal(a.waypoint_rgb[0], a.waypoint_rgb[-1])  # the box was pushed out of its place


def test_the_same_plan_gives_bit_identical_views(default):
    again = rollout()
    assert np.array_equal(again.waypoint_rgb, default.waypoint_rgb)
    assert np.array_equal(again.waypoint_depth_m, default.waypoint_depth_m)


def test_the_low_poly_arm_draws_its_dark_parts(detailed, default):
    # the collision meshes would draw the arm in one grey; the simplified visuals keep the dark joints at the 12 mm
    # cell, and the shoulder to forearm drawn coarser (docs/decisions.md#sim.arm_link_visual_cell_m) keep fewer
    dark = lambda rgb: int((rgb.max(axis=-1) < 70).sum())  # noqa: E731
    fine = rollout(arm_link_visual_cell_m=0.0)
    assert dark(fine.waypoint_rgb[0]) > 0.6 * dark(detailed.waypoint_rgb[0]) > 0
    assert dark(fine.waypoint_rgb[0]) > dark(default.waypoint_rgb[0]) > 0
