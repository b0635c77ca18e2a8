"""Simulated human demonstrations: a gloved hand doing pick, push, move (or two moves) on camera, with clutter.

``record_human`` builds a world of its own (its own pybullet client; the robot is not loaded, so it cannot appear
in any frame), with the table, the manipulated object(s), ``clutter`` distractors (``viewil_sim.clutter``) and the
demonstrator's hand (``viewil_sim.hand``), and writes into ``out_dir``:

- the video, a ``viewil-rgbd`` recording (``view_core.recording``): colour, depth (the renderer's depth buffer in
  metres along the optical axis), the camera's intrinsics and its pose in the robot base frame, and with
  ``labels`` the simulator's segmentation (for the ``sim-truth`` detectors only): ids named ``hand`` (1: the
  glove's fingers and thumb), ``hand_palm`` (2: the palm and its patch) and, per object in ``scene.json``'s
  order, the object's palette label (3, 4, ...: each object its own id); the sleeve, the table and the floor are 0;
- ``scene.json``: what a person sets up before the robot tries: the objects, their shapes and start poses (only a
  simulated robot's reset may read it: ``view_core.video_prior.scene_from_json``);
- ``truth.json``, for evaluation only (the pipeline never reads it): ``tag`` (the manipulated object's palette
  label; for ``sequence`` the first one, ``tags`` lists both), ``times_s`` (N,), ``wrist_m`` (N, 3) the palm's
  centre, base frame, ``contact`` (N,) whether the hand holds an object, ``objects`` (name, label and (N, 3) centre
  positions of every object), ``subtasks`` (tag, grasp and release frames), ``waypoints_m`` (the wrist's script
  corners) and ``hand_offset_m`` (the wrist minus the robot's equivalent grasp point at a grasp).

The motion follows the scripted robot demonstrations' task semantics (``viewil_sim.demos.make_script``: grasp, lift
15 cm / slide 10-20 cm over the table / carry 15-30 cm via an apex and set down), with the wrist at
``HAND_OFFSET_M`` from the robot's grasp point: a side grasp from behind the cup, palm towards the camera, fingers
and thumb round its sides, their tips partly hiding its front (``viewil_sim.hand``). Human-like timing: the hand
rests ``PRE_ROLL_S`` at the start, each straight segment follows a minimum-jerk profile (zero speed at its ends)
at a mean speed drawn per recording from ``MEAN_SPEED_MPS``, the fingers close over ``CLOSE_S`` at the grasp and
open over ``OPEN_S`` at a release, after which the hand rises ``RETREAT_M``; the video ends ``POST_ROLL_S`` later.

Holding: the hand has no collision shapes. At the end of the fingers' closing the object is attached to the hand
at the offset it has then, and from that step until the fingers start to open it is carried kinematically: after
every physics step its pose is set to the wrist's plus that offset and its velocity to the wrist's (a fixed
constraint, tried first, lagged ~1 cm behind a lift). It moves exactly with the hand from grasp to release, and its
physics takes over again at the release (it settles on the table). ``contact`` is true exactly while it is held.

Rendering: ``viewil_sim.renderer`` (EGL where it loads, its shadow map ``SHADOW_MAP_PX`` texels a side; else the
tiny renderer with a warning), with the body-and-link segmentation mask where ``labels`` asks for it (a second
render pass). A recording is made in two steps:
``HumanWorld.simulate`` runs the physics and keeps, per frame, every body's pose vector (``viewil_sim.poses``);
then the frames are drawn from those vectors, labelled, encoded and written, in this process (``workers=1``) or
shared with helper processes that rebuild the same world (``viewil_sim.human_render``), one per core by default
where the recording is long enough to pay for them. Both ways write the same bytes. In each process one
background thread encodes while the next frame renders.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from view_core.demo_record import HumanDemo as DemoRequest
from view_core.errors import ConfigError, RecordingError, ShapeError
from view_core.model import Box, TaskKind
from view_core.recording import HAND_LABEL, HAND_PALM_LABEL, RecordingWriter
from view_core.video_prior import SCENE_FILE, TRUTH_FILE, scene_from_json
from viewil_sim.camera import CameraRig
from viewil_sim.clutter import COLOURS, ObjectSpec, load, path_distance, place_distractors
from viewil_sim.config import TIME_STEP_S, SimConfig
from viewil_sim.cup import TAG, CupSpec
from viewil_sim.demos import CUP_REGION, make_script
from viewil_sim.hand import GLOVE_RGBA, PALM_RGBA, GloveHand
from viewil_sim.human_render import (
    CHUNK_FRAMES,
    PARTS_DIR,
    PNG_COMPRESSION,
    FrameFailed,
    RenderPool,
    auto_workers,
    draw_frames,
    make_chunks,
    merge_parts,
    remove_partial,
    world_key,
)
from viewil_sim.poses import PoseLayout
from viewil_sim.renderer import FrameGrabber, RendererChoice
from viewil_sim.stage import TABLE_HEIGHT_M

__all__ = [
    "HUMAN_TASKS",
    "HAND_OFFSET_M",
    "HumanDemo",
    "HumanWorld",
    "Timeline",
    "make_rig",
    "plan_demo",
    "record_human",
    "scene_from_json",
    "SCENE_FILE",
    "TRUTH_FILE",
]

HUMAN_TASKS = ("pick", "push", "move", "sequence")
#: wrist (palm centre) minus the robot's grasp point (the cup's centre + grasp_height_m) at a grasp, metres: the palm
#: 2 mm behind the 5 cm cup, its centre 2.5 cm above the cup's, the closed fingers along its +y side, the thumb along
#: its -y side, their tips at its front edges
HAND_OFFSET_M = (-0.039, -0.0165, 0.005)
MEAN_SPEED_MPS = (0.22, 0.30)
MIN_SEGMENT_S = 0.5
PRE_ROLL_S = 0.5
CLOSE_S = 0.35
OPEN_S = 0.3
RETREAT_M = 0.10
POST_ROLL_S = 0.4
#: a second target (``sequence``) stands this far from the first's path, and the first's goal this far from its path
SEQUENCE_CLEARANCE_M = 0.10
#: the second target of ``sequence`` (a cup-sized cylinder in the palette's blue)
SECOND_TARGET = "blue"
MAX_CLUTTER = 12
#: the EGL renderer's shadow map, texels a side (``viewil_sim.renderer``; the plugin's own is 4096): ~18 ms less
#: CPU per 640 x 480 frame, shadows still cast, softer (docs/decisions.md, demo_record.shadow_map_px)
SHADOW_MAP_PX = 1024


@dataclass
class Timeline:
    """The hand's motion: piecewise segments of wrist position (minimum-jerk) and finger curl (linear) in time.

    Each segment runs from its start time to the next one's; events are (time, "attach" | "detach", object name).
    """

    times: list[float] = field(default_factory=lambda: [0.0])
    wrists: list[np.ndarray] = field(default_factory=list)
    curls: list[float] = field(default_factory=list)
    events: list[tuple[float, str, str]] = field(default_factory=list)
    corners: list[np.ndarray] = field(default_factory=list)

    def start(self, wrist_m: np.ndarray) -> None:
        self.wrists, self.curls, self.corners = [np.asarray(wrist_m, dtype=np.float64)], [0.0], [np.asarray(wrist_m)]

    @property
    def end_s(self) -> float:
        return self.times[-1]

    def move(self, to_m: np.ndarray, speed_mps: float) -> None:
        """A straight minimum-jerk segment to ``to_m`` at mean ``speed_mps`` (at least ``MIN_SEGMENT_S``)."""
        to = np.asarray(to_m, dtype=np.float64)
        d = float(np.linalg.norm(to - self.wrists[-1]))
        self._append(max(d / speed_mps, MIN_SEGMENT_S), to, self.curls[-1])
        self.corners.append(to)

    def hold(self, duration_s: float, curl: float | None = None) -> None:
        """Stay put for ``duration_s``, the fingers going to ``curl`` (unchanged when None)."""
        self._append(duration_s, self.wrists[-1], self.curls[-1] if curl is None else curl)

    def event(self, kind: str, name: str) -> None:
        self.events.append((self.end_s, kind, name))

    def _append(self, duration_s: float, wrist: np.ndarray, curl: float) -> None:
        self.times.append(self.end_s + float(duration_s))
        self.wrists.append(wrist)
        self.curls.append(float(curl))

    def at(self, t_s: float) -> tuple[np.ndarray, float]:
        """(wrist (3,), curl) at time ``t_s``."""
        times = self.times
        if t_s >= times[-1]:
            return self.wrists[-1], self.curls[-1]
        k = max(int(np.searchsorted(times, t_s, side="right")) - 1, 0)
        s = (t_s - times[k]) / (times[k + 1] - times[k])
        jerk = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
        wrist = self.wrists[k] + jerk * (self.wrists[k + 1] - self.wrists[k])
        curl = self.curls[k] + s * (self.curls[k + 1] - self.curls[k])
        return wrist, curl


@dataclass(frozen=True, kw_only=True)
class HumanDemo:
    """A planned demonstration: the objects, the manipulated ones' names in order, their goals and the motion."""

    task: str
    objects: list[ObjectSpec]
    targets: list[str]
    goals_m: list[np.ndarray]
    timeline: Timeline

    def n_frames(self, fps: float) -> int:
        """Frames of the recording at ``fps``: 0, 1/fps, ... up to the end of the motion."""
        return math.floor(self.timeline.end_s * fps + 1e-9) + 1

    def fingerprint(self) -> str:
        """A digest of the whole plan (objects, goals, motion): two processes that plan alike get the same."""
        tl = self.timeline
        blob = {
            "task": self.task,
            "objects": [o.to_json() for o in self.objects],
            "targets": self.targets,
            "goals_m": [np.asarray(g).tolist() for g in self.goals_m],
            "times": tl.times,
            "wrists": [np.asarray(w).tolist() for w in tl.wrists],
            "curls": tl.curls,
            "events": tl.events,
            "corners": [np.asarray(w).tolist() for w in tl.corners],
        }
        return hashlib.sha256(json.dumps(blob, allow_nan=False).encode()).hexdigest()


def _target(name: str, xy: np.ndarray, cfg: SimConfig) -> ObjectSpec:
    return ObjectSpec(
        name=name,
        label=name,
        shape="cylinder",
        size_m=(cfg.cup_radius_m, cfg.cup_height_m),
        rgba=COLOURS[name],
        position_m=(float(xy[0]), float(xy[1]), cfg.cup_rest_z_m),
        role="target",
    )


def _sub_task(
    tl: Timeline, kind: str, obj: ObjectSpec, way: np.ndarray, gripper: np.ndarray, speed: float, *, first: bool
) -> None:
    """Append one sub-task's motion: (to the start,) grasp, carry, (release and retreat)."""
    offset = np.asarray(HAND_OFFSET_M)
    wrist = way + offset
    if first:
        tl.start(wrist[0])
        tl.hold(PRE_ROLL_S)
    else:
        tl.move(wrist[0], speed)
    tl.move(wrist[1], speed)
    tl.hold(CLOSE_S, curl=1.0)
    tl.event("attach", obj.name)
    for k in range(2, len(wrist)):
        tl.move(wrist[k], speed)
    if gripper[-1] < 0.5:
        tl.event("detach", obj.name)
        tl.hold(OPEN_S, curl=0.0)
        tl.move(wrist[-1] + np.array([0.0, 0.0, RETREAT_M]), speed)


def plan_demo(task: str, cfg: SimConfig, *, clutter: int, workspace: Box, camera: Any, seed: int) -> HumanDemo:
    """The objects and the hand's motion for ``task``, all drawn from ``seed`` (same seed, same plan)."""
    if task not in HUMAN_TASKS:
        raise ShapeError(f"demo record: task must be one of {', '.join(HUMAN_TASKS)}; got {task!r}")
    if not 0 <= clutter <= MAX_CLUTTER:
        raise ShapeError(f"demo record: clutter must be 0-{MAX_CLUTTER} distractors, got {clutter!r}")
    motion_seed, clutter_seed = np.random.SeedSequence(seed).spawn(2)
    rng = np.random.default_rng(motion_seed)
    grasp_z = cfg.cup_rest_z_m + cfg.grasp_height_m
    x0, x1, y0, y1 = CUP_REGION
    speed = float(rng.uniform(*MEAN_SPEED_MPS))
    cup_xy = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
    kind: TaskKind = "move" if task == "sequence" else task  # type: ignore[assignment]  # checked above
    cup = _target(TAG, cup_xy, cfg)
    script = make_script(kind, np.array([*cup_xy, cfg.cup_rest_z_m]), grasp_z_m=grasp_z, workspace=workspace, rng=rng)
    targets, scripts = [cup], [script]
    if task == "sequence":
        a_path = np.array([script.waypoints_m[1, :2], script.waypoints_m[-1, :2]])
        for _ in range(2000):
            b_xy = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
            if path_distance(b_xy, a_path)[0] < SEQUENCE_CLEARANCE_M:
                continue
            b_script = make_script(
                "move", np.array([*b_xy, cfg.cup_rest_z_m]), grasp_z_m=grasp_z, workspace=workspace, rng=rng
            )
            b_path = np.array([b_script.waypoints_m[1, :2], b_script.waypoints_m[-1, :2]])
            if path_distance(a_path[-1], b_path)[0] >= SEQUENCE_CLEARANCE_M:
                targets.append(_target(SECOND_TARGET, b_xy, cfg))
                scripts.append(b_script)
                break
        else:  # pragma: no cover - the region is large enough that this never happens in practice
            raise ShapeError("demo record sequence: found no place for the second object")
    tl = Timeline()
    goals = []
    for k, (obj, s) in enumerate(zip(targets, scripts, strict=True)):
        _sub_task(tl, s.task, obj, s.waypoints_m, s.gripper, speed, first=k == 0)
        goals.append(s.waypoints_m[-1] - np.array([0.0, 0.0, cfg.grasp_height_m]))
    tl.hold(POST_ROLL_S)
    # each target's centre along its path over the table (start, goal), for the distractors to keep clear of
    paths = []
    for obj, goal in zip(targets, goals, strict=True):
        paths.append(np.linspace(np.asarray(obj.position_m), goal, 8))
    distractors = place_distractors(
        clutter,
        targets=targets,
        paths_m=paths,
        camera=camera,
        rng=np.random.default_rng(clutter_seed),
        exclude_labels=(SECOND_TARGET,) if task == "sequence" else (),
    )
    return HumanDemo(
        task=task, objects=[*targets, *distractors], targets=[t.name for t in targets], goals_m=goals, timeline=tl
    )


def _check_fps(fps: float) -> int:
    steps = 1.0 / TIME_STEP_S / fps if fps > 0 else math.inf
    if not (math.isfinite(steps) and abs(steps - round(steps)) < 1e-9 and 10 <= fps <= 60):
        raise ConfigError(
            f"demo record: fps must divide the 240 Hz physics rate and lie in 10-60 (e.g. 20, 24, 30); got {fps!r}",
            key="fps",
        )
    return round(steps)


def _json(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n", encoding="utf-8")


def make_rig(cfg: SimConfig, width_px: int, height_px: int) -> CameraRig:
    """The recording's camera: the world's fixed camera pose and field of view at ``width_px`` x ``height_px``."""
    return CameraRig(
        width_px=int(width_px),
        height_px=int(height_px),
        fov_deg=cfg.camera_fov_deg,
        eye_m=cfg.camera_eye_m,
        target_m=cfg.camera_target_m,
    )


def record_human(
    cfg: SimConfig,
    request: DemoRequest,
    *,
    out_dir: str | Path,
    workspace: Box,
    robot: str = "pybullet-panda",
    workers: int | None = None,
    chunk_frames: int = CHUNK_FRAMES,
    draw_in_main: bool = True,
) -> Path:
    """Record ``request`` into ``out_dir`` (module docstring); returns ``out_dir``.

    workers: processes that draw frames: 1 draws them in this process after the simulation; N > 1 adds N - 1
    helper processes (``viewil_sim.human_render``); None: ``auto_workers`` (one per available core where the
    recording is long enough to pay for a helper's start). The files are the same whichever. chunk_frames: frames a
    process takes at a time; draw_in_main=False leaves all the drawing to ``workers`` helpers (for tests: every
    frame then comes from another interpreter). A failure leaves ``out_dir`` as it was (absent, or empty).
    """
    task, clutter, seed, fps = request.task, request.clutter, request.seed, request.fps
    width_px, height_px, renderer = request.width_px, request.height_px, cast(RendererChoice, request.renderer)
    per = _check_fps(fps)
    if width_px < 16 or height_px < 12:
        raise ConfigError(f"demo record: the image must be at least 16 x 12 pixels, got {width_px} x {height_px}")
    if not isinstance(request.labels, bool):
        raise ConfigError(f"demo record: labels must be true or false, got {request.labels!r}", key="labels")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(
            f"demo record: workers must be an integer >= 1 (or None: auto), got {workers!r}", key="workers"
        )
    out = Path(out_dir)
    rig = make_rig(cfg, width_px, height_px)
    demo = plan_demo(task, cfg, clutter=clutter, workspace=workspace, camera=rig.camera, seed=seed)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise RecordingError("already exists and is not an empty folder; choose a new one", path=out)
    n_frames = demo.n_frames(fps)
    n = auto_workers(n_frames, width_px, height_px) if workers is None else workers
    helpers = n if not draw_in_main else n - 1
    existed = out.exists()
    try:
        pool = None
        if helpers > 0:
            (out / PARTS_DIR).mkdir(parents=True)
            setup = {
                "config": cfg.model_dump_json(),
                "workspace": {"lower": workspace.lower.tolist(), "upper": workspace.upper.tolist()},
                "request": {
                    "task": task,
                    "clutter": clutter,
                    "seed": seed,
                    "fps": fps,
                    "width_px": width_px,
                    "height_px": height_px,
                    "renderer": renderer,
                    "labels": request.labels,
                },
                "parts": str(out / PARTS_DIR),
            }
            # started first: their interpreters and worlds come up while this process builds its own and simulates
            pool = RenderPool(helpers, setup=setup, parts=out / PARTS_DIR, out=out)
        try:
            world = HumanWorld(cfg, rig, demo, renderer, labels=request.labels)
            try:
                world.grabber.warm_up()  # before world_key: the first frame makes the EGL shadow map
                truth, poses = world.simulate(per, fps)
                finite = np.isfinite(poses).all(axis=1)
                if not finite.all():
                    raise FrameFailed("the simulation gave a non-finite pose", frame=int(np.argmin(finite)))
                times_s = np.arange(n_frames) / fps
                provenance = {
                    "source": "viewil demo record",
                    "robot": robot,
                    "task": task,
                    "seed": int(seed),
                    "clutter": int(clutter),
                    "fps": float(fps),
                    "renderer": world.grabber.kind,
                    "shadow_map_px": world.grabber.shadow_map_px_drawn,  # None: the renderer's own (or none)
                    "truth": TRUTH_FILE,
                    "scene": SCENE_FILE,
                }
                if pool is None:
                    recording = RecordingWriter(
                        path=out,
                        camera=rig.camera,
                        provenance=provenance,
                        png_compression=PNG_COMPRESSION,
                        segmentation_labels=world.segmentation_labels if world.labels else None,
                    )
                    draw_frames(world, recording, start=0, times_s=times_s, poses=poses)
                else:
                    chunks = make_chunks(times_s, poses, chunk_frames, processes=n)
                    key = world_key(world, fingerprint=demo.fingerprint(), config_json=cfg.model_dump_json())
                    pool.run(chunks, expected=key, provenance=provenance, world=world if draw_in_main else None)
                    merge_parts(out / PARTS_DIR, len(chunks), out)
            finally:
                world.close()
        finally:
            if pool is not None:
                pool.close()
        if pool is not None:
            shutil.rmtree(out / PARTS_DIR)
        scene = {
            "format": "viewil-scene",
            "version": 1,
            "task": task,
            "table_top_z_m": 0.0,
            "targets": demo.targets,
            "objects": [o.to_json() for o in demo.objects],
        }
        _json(out / SCENE_FILE, scene)
        _json(out / TRUTH_FILE, truth)
    except FrameFailed as exc:
        remove_partial(out, existed=existed)
        raise RecordingError(exc.reason, path=out, frame=exc.frame) from exc
    except BaseException:
        remove_partial(out, existed=existed)
        raise
    return out


class HumanWorld:
    """The pybullet world of one human demonstration (no robot): table, objects, hand, renderer.

    Built the same way from the same plan in any process: the same body ids, joints and segmentation table
    (``layout``, ``segmentation_table``), which is what lets another process draw its frames (``simulate``'s poses).
    labels: its frames carry the segmentation (``segmentation_labels`` names the ids either way).
    """

    def __init__(
        self, cfg: SimConfig, rig: CameraRig, demo: HumanDemo, renderer: RendererChoice, *, labels: bool = False
    ) -> None:
        try:
            import pybullet
            import pybullet_data
            from pybullet_utils.bullet_client import BulletClient
        except ModuleNotFoundError as exc:
            raise ModuleNotFoundError(
                f"human demonstrations need pybullet ({exc}): pip install 'viewil[sim]'", name=exc.name
            ) from exc
        self.cfg, self.rig, self.demo, self.labels = cfg, rig, demo, labels
        self._folder = tempfile.mkdtemp(prefix="viewil_human_")
        c = self.client = BulletClient(connection_mode=pybullet.DIRECT)
        try:
            # first: the EGL plugin draws only the bodies loaded after it
            self.grabber = FrameGrabber(client=c, rig=rig, choice=renderer, shadow_map_px=SHADOW_MAP_PX)
            c.setAdditionalSearchPath(pybullet_data.getDataPath())
            c.setGravity(0.0, 0.0, -9.81)
            c.setTimeStep(TIME_STEP_S)
            c.loadURDF("plane.urdf", [0.0, 0.0, -TABLE_HEIGHT_M])
            table = c.loadURDF(
                "table/table.urdf",
                [0.5, 0.0, -TABLE_HEIGHT_M],
                c.getQuaternionFromEuler([0.0, 0.0, math.pi / 2]),
                useFixedBase=True,
            )
            c.changeDynamics(table, -1, lateralFriction=cfg.table_friction)
            cup = CupSpec(
                radius_m=cfg.cup_radius_m,
                height_m=cfg.cup_height_m,
                mass_kg=cfg.cup_mass_kg,
                friction=cfg.cup_friction,
            )
            self.bodies = {o.name: load(c, o, Path(self._folder), cup=cup) for o in demo.objects}
            self.hand = GloveHand(c)
            self.segmentation_labels, self.segmentation_table = self._segmentation()
            self.layout = PoseLayout.of(c)
        except BaseException:
            self.close()
            raise

    def _segmentation(self) -> tuple[dict[int, str], np.ndarray]:
        """The recording's label names (id -> name) and the (link + 1, body) -> id table of ``label_image``."""
        c = self.client
        labels = {1: HAND_LABEL, 2: HAND_PALM_LABEL}
        bodies = [c.getBodyUniqueId(i) for i in range(c.getNumBodies())]
        links = max(c.getNumJoints(b) for b in bodies)
        table = np.zeros((links + 1, max(bodies) + 1), dtype=np.uint16)
        for o in self.demo.objects:
            labels[len(labels) + 1] = o.label
            table[:, self.bodies[o.name]] = len(labels)
        hand = self.hand.body
        for shape in c.getVisualShapeData(hand):  # (body, link, geometry, dimensions, file, position, orn, rgba)
            link, rgba = int(shape[1]), tuple(shape[7])
            if link == -1 or np.allclose(rgba, PALM_RGBA):
                table[link + 1, hand] = 2  # the palm (the hand's base) and the patch on its inside
            elif np.allclose(rgba, GLOVE_RGBA):
                table[link + 1, hand] = 1  # a finger or the thumb; the sleeve stays 0
        return labels, table

    def close(self) -> None:
        grabber = getattr(self, "grabber", None)
        if grabber is not None:
            grabber.close()
        if self.client is not None:
            self.client.disconnect()
            self.client = None
        shutil.rmtree(self._folder, ignore_errors=True)

    def simulate(self, per: int, fps: float) -> tuple[dict[str, Any], np.ndarray]:
        """Step and pose the demonstration, ``per`` physics steps a frame: (the truth as ``truth.json`` holds it,
        (N, ``layout.size``) every frame's pose vector, ``viewil_sim.poses``). Nothing is drawn: a frame's pixels
        depend only on its pose vector, so any world built from the same plan can draw it (``human_render``).
        """
        c, tl, demo = self.client, self.demo.timeline, self.demo
        n_frames = demo.n_frames(fps)
        total = (n_frames - 1) * per
        events: dict[int, list[tuple[str, str]]] = {}
        for t, kind, name in tl.events:
            events.setdefault(math.ceil(t / TIME_STEP_S - 1e-9), []).append((kind, name))
        names = [o.name for o in demo.objects]
        wrist = np.zeros((n_frames, 3))
        contact = np.zeros(n_frames, dtype=bool)
        positions = np.zeros((len(names), n_frames, 3))
        poses = np.zeros((n_frames, self.layout.size))
        held: tuple[int, np.ndarray, Any] | None = None  # (body, offset from the wrist, orientation)
        grasp_frames: dict[str, int] = {}
        release_frames: dict[str, int] = {}
        for s in range(total + 1):
            t = s * TIME_STEP_S
            w, curl = tl.at(t)
            for kind, name in events.get(s, []):
                body = self.bodies[name]
                if kind == "attach":
                    pos, orn = c.getBasePositionAndOrientation(body)
                    held = (body, np.asarray(pos) - w, orn)
                    grasp_frames[name] = math.ceil(s / per)
                else:
                    held = None
                    release_frames[name] = math.ceil(s / per)
            if s % per == 0:
                i = s // per
                self.hand.pose(w, curl)
                wrist[i] = w
                contact[i] = held is not None
                for k, name in enumerate(names):
                    positions[k, i] = c.getBasePositionAndOrientation(self.bodies[name])[0]
                poses[i] = self.layout.capture(c)
            if s < total:
                c.stepSimulation()
                if held is not None:
                    w_next = tl.at(t + TIME_STEP_S)[0]
                    body, offset, orn = held
                    c.resetBasePositionAndOrientation(body, list(w_next + offset), orn)
                    c.resetBaseVelocity(body, list((w_next - w) / TIME_STEP_S), [0.0, 0.0, 0.0])
        labels = {o.name: o.label for o in demo.objects}
        truth = {
            "format": "viewil-truth",
            "version": 1,
            "task": demo.task,
            "tag": labels[demo.targets[0]],
            "tags": [labels[n] for n in demo.targets],
            "times_s": (np.arange(n_frames) / fps).tolist(),
            "wrist_m": wrist.tolist(),
            "contact": contact.tolist(),
            "objects": [
                {"name": n, "label": labels[n], "positions_m": positions[k].tolist()} for k, n in enumerate(names)
            ],
            "subtasks": [
                {"tag": labels[n], "grasp_frame": grasp_frames.get(n), "release_frame": release_frames.get(n)}
                for n in demo.targets
            ],
            "goals_m": [g.tolist() for g in demo.goals_m],
            "waypoints_m": [p.tolist() for p in tl.corners],
            "hand_offset_m": list(HAND_OFFSET_M),
            "frame": "robot base, metres; table top at z = 0",
        }
        return truth, poses
