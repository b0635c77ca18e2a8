"""Drawing and writing a simulated demonstration's frames from stored poses, in this process or in helper processes.

``viewil_sim.human`` records in two steps: it simulates the demonstration (physics, truth, and at every frame the
pose vector of every body, ``viewil_sim.poses``; cheap), then draws and encodes the frames (most of the time). The
second step runs here, either

- in the simulating process (``draw_frames`` into one ``RecordingWriter``), or
- split into chunks of consecutive frames that the simulating process and ``RenderPool``'s helper processes take in
  turn as each becomes free. A helper (``python -m viewil_sim.render_worker``, a fresh interpreter) rebuilds the
  world from the same request, plans it again, and reports its world's key (renderer, body ids and joints, the
  segmentation table and labels, the plan's fingerprint, the configuration); the simulating process compares it
  with its own before it hands the helper any frame. Each chunk is written as a small recording of its own under
  ``out/.render-parts/`` (frames numbered from 0) by the same ``RecordingWriter``; ``merge_parts`` then moves the
  frame files to their numbers in ``out`` and writes the sidecar: the parts' sidecars, which must agree in
  everything else, with their frame counts summed and their times joined.

Every world draws ``FrameGrabber.warm_up`` first, after which a frame depends on the poses alone, so both ways give
the same files, byte for byte (``tests/plugins/test_sim_human_parallel.py``).

Protocol (one JSON object per line; nothing is unpickled): the simulating process writes to a helper's stdin
``{"setup": ...}``, later ``{"begin": {"provenance": ...}}``, then ``{"chunk": ...}`` lines and ``{"stop": true}``;
the helper answers on the pipe whose descriptor is its argument (its stdout and stderr go to
``.render-parts/worker-J.log``, since pybullet and EGL print there) ``{"ready": key}``, ``{"done": k}`` per chunk,
or ``{"error": reason, "frame": i or null}``. An error in any process stops the others; it surfaces as a
``RecordingError`` naming the recording and the frame, and nothing of the recording is left behind.
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Protocol

import numpy as np

from view_core.errors import RecordingError
from view_core.recording import SIDECAR, RecordingWriter, color_name, depth_name, segmentation_name
from viewil_sim.camera import CameraRig
from viewil_sim.poses import PoseLayout
from viewil_sim.renderer import FrameGrabber, label_image

__all__ = [
    "CHUNK_FRAMES",
    "FRAME_FIXED_S",
    "FRAME_PER_PIXEL_S",
    "PARTS_DIR",
    "PNG_COMPRESSION",
    "WORKER_START_S",
    "Chunk",
    "FrameFailed",
    "FrameWriter",
    "RenderPool",
    "RenderWorld",
    "auto_workers",
    "available_cores",
    "draw_frames",
    "make_chunks",
    "merge_parts",
    "remove_partial",
    "write_chunk",
    "world_key",
]

#: frames per chunk: small enough that a helper that starts late still gets its share, large enough that the
#: per-chunk cost (three folders, a sidecar) stays below 1% of drawing it
CHUNK_FRAMES = 6
#: the folder, inside the recording's, that holds the chunks while they are drawn
PARTS_DIR = ".render-parts"
#: zlib level of the recording's PNGs (1: the fastest that compresses: 640 x 480 colour ~240 KB a frame)
PNG_COMPRESSION = 1
#: chunks a helper holds at once (the one it draws and the next), so that it never waits for the simulating
#: process, whose thread answering it may wait for the GIL behind a render (~50 ms)
_PREFETCH = 2
#: a helper's start in CPU seconds: interpreter and imports (~0.4 s on the 2-core machine), its world and EGL
#: (~0.5 s), the two warm-up frames at an eighth of the size (~0.08 s): 0.97-0.99 s to ready (2026-12-21, with the
#: 1024-texel shadow map; 1.2-1.5 s before it)
WORKER_START_S = 1.0
#: what drawing and writing one frame costs with EGL on llvmpipe, for ``auto_workers``: a fixed part and a part per
#: pixel (2-core machine, 2026-12-21, the 1024-texel shadow map: ~7 ms at 64 x 48; ~54 ms of CPU at 640 x 480 with
#: the segmentation and PNGs: grab ~40, write ~14; without the segmentation, the default, ~15% less: an overestimate)
FRAME_FIXED_S = 0.007
FRAME_PER_PIXEL_S = 1.5e-7
log = logging.getLogger("viewil_sim.human_render")
#: a helper that reports nothing for this long is taken for hung
_STALL_S = 300.0
_CLOSE_S = 30.0


def available_cores() -> int:
    """The CPU cores this process may run on (``os.sched_getaffinity``; ``os.cpu_count`` where that is missing)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def auto_workers(n_frames: int, width_px: int, height_px: int, cores: int | None = None) -> int:
    """Render processes for a recording when the caller does not say: one per core, but only as many as the
    estimated work pays for (a helper costs ``WORKER_START_S`` to start; each must save more than that), so a short
    or small recording is drawn in the simulating process alone.
    """
    cores = available_cores() if cores is None else cores
    work_s = n_frames * (FRAME_FIXED_S + FRAME_PER_PIXEL_S * width_px * height_px)
    return max(1, min(cores, math.ceil(n_frames / CHUNK_FRAMES), int(work_s // WORKER_START_S)))


class RenderWorld(Protocol):
    """What drawing needs of a world (``viewil_sim.human.HumanWorld``)."""

    client: Any
    rig: CameraRig
    grabber: FrameGrabber
    layout: PoseLayout
    labels: bool
    segmentation_labels: dict[int, str]
    segmentation_table: np.ndarray


def world_key(world: RenderWorld, *, fingerprint: str, config_json: str) -> dict[str, Any]:
    """What must be equal between the simulating process's world and a helper's for their frames to be alike
    (after ``FrameGrabber.warm_up``, whose first frame makes the EGL shadow map).
    """
    return {
        "renderer": world.grabber.kind,
        "shadow_map_px": world.grabber.shadow_map_px_drawn,
        "labels": world.labels,
        "config": config_json,
        "plan": fingerprint,
        "layout": world.layout.to_json(),
        "segmentation_labels": {str(k): v for k, v in world.segmentation_labels.items()},
        "segmentation_table": np.asarray(world.segmentation_table).tolist(),
    }


class FrameFailed(RuntimeError):
    """Drawing or writing frame ``frame`` failed; ``reason`` says why (the caller adds the recording's path)."""

    def __init__(self, reason: str, *, frame: int | None) -> None:
        super().__init__(reason if frame is None else f"frame {frame}: {reason}")
        self.reason = reason
        self.frame = frame


class _Cancelled(Exception):
    """Another process failed; this one stops drawing."""


@dataclass(frozen=True, kw_only=True)
class Chunk:
    """Frames ``start`` .. ``start + n - 1``: times_s (n,) seconds, poses (n, pose size) (``PoseLayout``)."""

    index: int
    start: int
    times_s: np.ndarray
    poses: np.ndarray

    def to_json(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "start": self.start,
            "times_s": self.times_s.tolist(),
            "poses": self.poses.tolist(),
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Chunk:
        times, poses = np.asarray(data["times_s"], dtype=np.float64), np.asarray(data["poses"], dtype=np.float64)
        if times.ndim != 1 or poses.ndim != 2 or poses.shape[0] != times.shape[0]:
            raise ValueError(f"chunk: times_s (n,) and poses (n, k) expected, got {times.shape} and {poses.shape}")
        return cls(index=int(data["index"]), start=int(data["start"]), times_s=times, poses=poses)


def make_chunks(
    times_s: np.ndarray, poses: np.ndarray, size: int = CHUNK_FRAMES, *, processes: int | None = None
) -> list[Chunk]:
    """Consecutive chunks of ``size`` frames (the last may be shorter) of times_s (N,) and poses (N, k).

    processes: how many processes draw them; then the chunks shrink towards the end, each at most the frames
    left divided by 2 x processes (rounded up), so that the processes finish within about a frame of each other
    instead of one drawing its last full chunks (a helper holds two) while the others wait.
    """
    if size < 1:
        raise ValueError(f"chunk size must be >= 1 frame, got {size}")
    if processes is not None and processes < 1:
        raise ValueError(f"processes must be >= 1, got {processes}")
    chunks: list[Chunk] = []
    a, n = 0, len(times_s)
    while a < n:
        b = a + (size if processes is None else min(size, -(-(n - a) // (2 * processes))))
        chunks.append(Chunk(index=len(chunks), start=a, times_s=times_s[a:b], poses=poses[a:b]))
        a = b
    return chunks


class FrameWriter:
    """A RecordingWriter fed by one background thread (order kept; at most ``depth`` frames pending), which also
    turns the renderer's body-and-link mask, where a frame has one, into label ids through ``table``
    (``viewil_sim.renderer.label_image``): PNG encoding and the mask lookup release the GIL, so they run beside
    the next render.
    """

    def __init__(self, writer: RecordingWriter, table: np.ndarray, depth: int = 6) -> None:
        self.writer = writer
        self.table = table
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="viewil-demo-writer")
        self.pending: deque[Future[None]] = deque()
        self.depth = depth

    def _write(self, index: int, time_s: float, rgb: np.ndarray, depth_m: np.ndarray, raw: np.ndarray | None) -> None:
        try:
            self.writer.write(time_s, rgb, depth_m, None if raw is None else label_image(raw, self.table))
        except Exception as exc:
            raise FrameFailed(f"writing failed: {type(exc).__name__}: {exc}", frame=index) from exc

    def put(self, index: int, time_s: float, rgb: np.ndarray, depth_m: np.ndarray, raw: np.ndarray | None) -> None:
        """Queue frame ``index`` (it must be the writer's next; ``raw``: its mask, or None without labels); waits
        while ``depth`` frames are pending.
        """
        while len(self.pending) >= self.depth:
            self.pending.popleft().result()
        self.pending.append(self.pool.submit(self._write, index, time_s, rgb, depth_m, raw))

    def close(self, *, ok: bool) -> None:
        """Wait for the pending frames; with ``ok``, close the writer (its sidecar). The first error is raised."""
        try:
            while self.pending:
                self.pending.popleft().result()
            if ok:
                self.writer.close()
        finally:
            for f in self.pending:
                f.cancel()
            self.pool.shutdown(wait=True)


def draw_frames(
    world: RenderWorld,
    writer: RecordingWriter,
    *,
    start: int,
    times_s: np.ndarray,
    poses: np.ndarray,
    stop: Callable[[], bool] | None = None,
) -> None:
    """Draw frames ``start`` .. (times_s (n,), poses (n, k)) of ``world`` into ``writer`` and close it.

    The world's renderer is warmed up first (``FrameGrabber.warm_up``); frames carry the segmentation where
    ``world.labels`` says (``writer`` must have ``segmentation_labels`` exactly then). ``stop``: asked before each
    frame; true stops drawing (another process failed). A failure raises ``FrameFailed`` with the frame's number.
    """
    frames = FrameWriter(writer, world.segmentation_table)
    ok = False
    try:
        world.grabber.warm_up()
        for j, (t, pose) in enumerate(zip(times_s, poses, strict=True)):
            if stop is not None and stop():
                raise _Cancelled
            i = start + j
            try:
                world.layout.apply(world.client, pose)
                rgb, depth, raw = world.grabber.grab(links=world.labels)
            except Exception as exc:
                raise FrameFailed(f"drawing failed: {type(exc).__name__}: {exc}", frame=i) from exc
            frames.put(i, float(t), rgb, depth, raw)
        ok = True
    finally:
        frames.close(ok=ok)


def _part(parts: Path, index: int) -> Path:
    return parts / f"{index:05d}"


def write_chunk(
    world: RenderWorld,
    chunk: Chunk,
    *,
    parts: Path,
    provenance: dict[str, Any],
    stop: Callable[[], bool] | None = None,
) -> None:
    """Draw ``chunk`` into its own small recording under ``parts`` (``merge_parts`` joins them)."""
    writer = RecordingWriter(
        path=_part(parts, chunk.index),
        camera=world.rig.camera,
        provenance=provenance,
        png_compression=PNG_COMPRESSION,
        segmentation_labels=world.segmentation_labels if world.labels else None,
    )
    draw_frames(world, writer, start=chunk.start, times_s=chunk.times_s, poses=chunk.poses, stop=stop)


def merge_parts(parts: Path, n_chunks: int, out: Path) -> None:
    """Move the frames of chunks 0 .. n_chunks - 1 under ``parts`` to their numbers in ``out`` and write its sidecar.

    The parts' sidecars must be equal but for ``n_frames`` and ``times_s``: the merged one is the first's with the
    frame count summed and the times joined, written as ``RecordingWriter.close`` writes one (the same bytes).
    """
    sidecars = []
    for k in range(n_chunks):
        path = _part(parts, k) / SIDECAR
        try:
            sidecars.append(json.loads(path.read_text(encoding="utf-8")))
        except (OSError, ValueError) as exc:
            raise RecordingError(f"chunk {k} of the recording is missing or unreadable ({exc})", path=path) from exc
    first = sidecars[0]
    same = {key: v for key, v in first.items() if key not in ("n_frames", "times_s")}
    names: tuple[Callable[[int], str], ...] = (color_name, depth_name)
    if "segmentation_labels" in first:
        names += (segmentation_name,)
    index = 0
    for k, data in enumerate(sidecars):
        if {key: v for key, v in data.items() if key not in ("n_frames", "times_s")} != same:
            raise RecordingError(f"chunk {k}'s sidecar differs from chunk 0's", path=_part(parts, k) / SIDECAR)
        for j in range(int(data["n_frames"])):
            for name in names:
                target = out / name(index)
                if index == 0:
                    target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(_part(parts, k) / name(j), target)
            index += 1
    merged = dict(first)
    merged["n_frames"] = index
    merged["times_s"] = [t for data in sidecars for t in data["times_s"]]
    tmp = out / (SIDECAR + ".tmp")
    tmp.write_text(json.dumps(merged, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, out / SIDECAR)


# helper processes ---------------------------------------------------------------------------------------------------
@dataclass(eq=False)
class _Helper:
    number: int
    proc: subprocess.Popen[str]
    messages: IO[str]
    log: Path
    started: float = field(default_factory=time.monotonic)
    ready_after_s: float | None = None
    in_flight: deque[int] = field(default_factory=deque)
    chunks_done: int = 0
    stopped: bool = False
    send_lock: threading.Lock = field(default_factory=threading.Lock)

    def send(self, message: dict[str, Any]) -> None:
        stdin = self.proc.stdin
        assert stdin is not None
        with self.send_lock:
            stdin.write(json.dumps(message, allow_nan=False) + "\n")
            stdin.flush()

    def log_tail(self, lines: int = 8) -> str:
        try:
            text = self.log.read_text(encoding="utf-8", errors="replace").strip().splitlines()
        except OSError:
            return "(no log)"
        return " | ".join(text[-lines:]) or "(empty log)"


class RenderPool:
    """``n`` helper processes that draw chunks of a recording's frames beside the simulating process.

    Lifecycle: the constructor starts them (they rebuild the world meanwhile); ``run`` hands out the chunks, draws
    some in this process too when given its world, and returns when every chunk is written under ``parts`` (or
    raises ``RecordingError`` for the first failure, after stopping everyone); ``close`` stops the helpers and
    waits for them (each closes its pybullet client and unloads its EGL plugin); safe twice; a context manager.
    """

    def __init__(self, n: int, *, setup: dict[str, Any], parts: Path, out: Path) -> None:
        if n < 1:
            raise ValueError(f"RenderPool: expected at least one helper, got {n}")
        self.parts, self.out = Path(parts), Path(out)
        self.chunks_by_main = 0
        self._cond = threading.Condition()
        self._queue: deque[Chunk] = deque()
        self._n_chunks = 0
        self._frames: dict[int, tuple[int, int]] = {}  # chunk -> its first and last frame
        self._done: set[int] = set()
        self._begun = False
        self._closing = False
        self._expected: dict[str, Any] = {}
        self._provenance: dict[str, Any] = {}
        self._error: RecordingError | None = None
        self._last_progress = time.monotonic()
        self.helpers: list[_Helper] = []
        self._threads: list[threading.Thread] = []
        try:
            for j in range(n):
                self.helpers.append(self._spawn(j + 1, setup))
        except BaseException:
            self.close()
            raise
        for h in self.helpers:
            thread = threading.Thread(target=self._serve, args=(h,), name=f"viewil-render-{h.number}", daemon=True)
            thread.start()
            self._threads.append(thread)

    def _spawn(self, number: int, setup: dict[str, Any]) -> _Helper:
        log = self.parts / f"worker-{number}.log"
        read_fd, write_fd = os.pipe()
        try:
            with log.open("wb") as log_file:
                proc = subprocess.Popen(
                    [sys.executable, "-m", "viewil_sim.render_worker", str(write_fd)],
                    stdin=subprocess.PIPE,
                    stdout=log_file,
                    stderr=subprocess.STDOUT,
                    pass_fds=(write_fd,),
                    text=True,
                    encoding="utf-8",
                )
        except BaseException:
            os.close(read_fd)
            raise
        finally:
            os.close(write_fd)
        helper = _Helper(number=number, proc=proc, messages=os.fdopen(read_fd, "r", encoding="utf-8"), log=log)
        helper.send({"setup": setup})
        return helper

    def __enter__(self) -> RenderPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # the simulating process's side ----------------------------------------------------------------------------------
    def run(
        self,
        chunks: Sequence[Chunk],
        *,
        expected: dict[str, Any],
        provenance: dict[str, Any],
        world: RenderWorld | None = None,
    ) -> None:
        """Draw ``chunks`` into ``parts``: the helpers take them in turn, and so does this process with ``world``
        (None: only the helpers draw). ``expected``: this process's ``world_key``, which every helper's must equal.
        """
        with self._cond:
            self._queue.extend(chunks)
            self._n_chunks = len(chunks)
            self._frames = {c.index: (c.start, c.start + len(c.times_s) - 1) for c in chunks}
            self._expected, self._provenance = expected, provenance
            self._begun = True
            self._last_progress = time.monotonic()
            self._cond.notify_all()
        if world is not None:
            while (chunk := self._take()) is not None:
                try:
                    write_chunk(world, chunk, parts=self.parts, provenance=provenance, stop=self._failed)
                except _Cancelled:
                    break
                except FrameFailed as exc:
                    self._fail(RecordingError(exc.reason, path=self.out, frame=exc.frame))
                    break
                except BaseException as exc:  # anything else (Ctrl-C): stop the helpers too, and pass it on
                    self._fail(RecordingError(f"stopped: {type(exc).__name__}: {exc}", path=self.out))
                    raise
                with self._cond:
                    self._done.add(chunk.index)
                    self.chunks_by_main += 1
                    self._last_progress = time.monotonic()
                    self._cond.notify_all()
        with self._cond:
            while self._error is None and len(self._done) < self._n_chunks:
                if time.monotonic() - self._last_progress > _STALL_S:
                    self._error = RecordingError(
                        f"no render worker finished a chunk for {_STALL_S:.0f} s; "
                        f"{self._n_chunks - len(self._done)} of {self._n_chunks} chunks remain",
                        path=self.out,
                    )
                    break
                self._cond.wait(timeout=1.0)
            if self._error is not None:
                raise self._error
        log.info(
            "%d chunks drawn: %d in this process; %s",
            self._n_chunks,
            self.chunks_by_main,
            "; ".join(
                f"helper {h.number}: {h.chunks_done}"
                + ("" if h.ready_after_s is None else f" (ready after {h.ready_after_s:.2f} s)")
                for h in self.helpers
            ),
        )

    def _take(self) -> Chunk | None:
        with self._cond:
            if self._error is not None or not self._queue:
                return None
            return self._queue.popleft()

    def _failed(self) -> bool:
        return self._error is not None

    def _fail(self, error: RecordingError) -> None:
        with self._cond:
            if self._error is None and not self._closing:
                self._error = error
            self._cond.notify_all()

    # a helper's side --------------------------------------------------------------------------------------------------
    def _serve(self, h: _Helper) -> None:
        """Answer helper ``h``'s messages until it exits (runs in a thread of its own)."""
        try:
            for line in h.messages:
                message = json.loads(line)
                if "ready" in message:
                    self._on_ready(h, message["ready"])
                elif "done" in message:
                    self._on_done(h, int(message["done"]))
                elif "error" in message:
                    frame = message.get("frame")
                    where = " while building its world" if h.ready_after_s is None else ""
                    self._fail(
                        RecordingError(
                            f"render worker {h.number} failed{where}: {message['error']}", path=self.out, frame=frame
                        )
                    )
                    return
        except OSError:  # it went while we wrote to it: say how it ended (below)
            pass
        except Exception as exc:  # a message out of turn: the helper is of no more use
            self._fail(RecordingError(f"render worker {h.number}: {type(exc).__name__}: {exc}", path=self.out))
            return
        code = h.proc.wait()
        with self._cond:
            if h.stopped and not h.in_flight and code == 0:
                return
            frames = ", ".join("{}-{}".format(*self._frames[k]) for k in h.in_flight)
        self._fail(
            RecordingError(
                f"render worker {h.number} exited (code {code}) before it was done"
                + (f" (frames {frames} unfinished)" if frames else "")
                + f"; its log ends: {h.log_tail()}",
                path=self.out,
            )
        )

    def _on_ready(self, h: _Helper, key: dict[str, Any]) -> None:
        h.ready_after_s = time.monotonic() - h.started
        with self._cond:
            while not self._begun and self._error is None and not self._closing:
                self._cond.wait(timeout=1.0)
            if self._error is not None or self._closing:
                return
            expected, provenance = self._expected, self._provenance
        differ = sorted(k for k in set(expected) | set(key) if expected.get(k) != key.get(k))
        if differ:
            self._fail(
                RecordingError(
                    f"render worker {h.number} rebuilt a different world ({', '.join(differ)} differ): "
                    "the recording is not deterministic across processes",
                    path=self.out,
                )
            )
            return
        h.send({"begin": {"provenance": provenance}})
        self._feed(h)

    def _on_done(self, h: _Helper, index: int) -> None:
        with self._cond:
            if not h.in_flight or h.in_flight[0] != index:
                raise ValueError(f"finished chunk {index}, but was drawing {list(h.in_flight)}")
            h.in_flight.popleft()
            h.chunks_done += 1
            self._done.add(index)
            self._last_progress = time.monotonic()
            self._cond.notify_all()
        self._feed(h)

    def _feed(self, h: _Helper) -> None:
        """Keep ``_PREFETCH`` chunks with helper ``h``; stop it when none are left for it."""
        send: list[dict[str, Any]] = []
        with self._cond:
            if self._error is not None:
                return
            while len(h.in_flight) < _PREFETCH and self._queue:
                chunk = self._queue.popleft()
                h.in_flight.append(chunk.index)
                send.append({"chunk": chunk.to_json()})
            if not self._queue and not h.in_flight and not h.stopped:
                h.stopped = True
                send.append({"stop": True})
        for message in send:
            h.send(message)

    def close(self) -> None:
        """Stop every helper (after its current frame), wait for it to exit (killed after 30 s), join the threads."""
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        for h in self.helpers:
            try:
                if not h.stopped:
                    h.stopped = True
                    h.send({"stop": True})
            except (OSError, ValueError):  # it has exited already
                pass
            try:
                if h.proc.stdin is not None:
                    h.proc.stdin.close()
            except (OSError, ValueError):
                pass
        deadline = time.monotonic() + _CLOSE_S
        for h in self.helpers:
            try:
                h.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                h.proc.kill()
                h.proc.wait()
        for thread in self._threads:
            thread.join(timeout=_CLOSE_S)
        for h in self.helpers:
            h.messages.close()
        self.helpers, self._threads = [], []


def remove_partial(out: Path, *, existed: bool) -> None:
    """Remove what a failed recording wrote into ``out``: the folder itself unless it ``existed`` (empty) before."""
    if existed:
        for child in out.iterdir() if out.is_dir() else ():
            if child.is_dir():
                shutil.rmtree(child, ignore_errors=True)
            else:
                child.unlink(missing_ok=True)
    else:
        shutil.rmtree(out, ignore_errors=True)
