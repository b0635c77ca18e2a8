"""Frames from pybullet's renderers: the EGL plugin (OpenGL, ``ER_BULLET_HARDWARE_OPENGL``) or the tiny renderer.

``open_renderer(client, "auto")`` loads pybullet's ``eglRenderer`` plugin into a client (its file is found with
``importlib.util.find_spec``, loaded with ``loadPlugin(path, "_eglRendererPlugin")``; it runs headless, on a GPU's
EGL or on Mesa's llvmpipe in software) and falls back, with an ``EglUnavailableWarning``, to the tiny CPU renderer
where the plugin does not load. ``"egl"`` insists (an error where it does not load), ``"tiny"`` never tries it.
The plugin draws only the bodies loaded after it: open it first.

Measured on the 2-core development machine (Mesa llvmpipe), 640 x 480 without a segmentation mask: EGL ~32 ms a
frame, tiny ~158 ms. The segmentation mask is a second render pass in EGL: +6 ms (40 -> 46 ms median, 640 x 480,
``viewil demo record``'s move scene with 4 distractors, 2026-12-18), so frames skip it unless asked. About 25 ms of
an EGL frame's CPU time does not depend on its size (64 x 48 costs 25-27 ms, 2026-12-21): by ``perf``, half of it is
one 16-bit fill loop in llvmpipe, most likely clearing the renderer's shadow map (drawn whatever ``shadow`` says).

The EGL plugin's first two frames. Its renderer draws shadows (from the light above) whether or not
``getCameraImage(shadow=...)`` asks for them, but not in the first two frames a client renders: those come out
without them (at 640 x 480, ~4000 pixels differ, by ~20 levels). From the third frame on a frame depends only on the
bodies' poses, not on what was drawn before (checked on 90 frames in shuffled order, 2026-12-21). ``warm_up()`` draws
and discards those two frames, so that the frames a caller keeps are alike however many clients draw them (the
tiny renderer needs none: its first frame is like any other).

Segmentation. ``grab(segmentation=True)`` gives each pixel's body unique id (-1: nothing); with ``links=True``
pybullet's object-and-link encoding, ``body + ((link + 1) << 24)`` (link -1 is a body's base), which
``label_image`` turns into label ids through a (link + 1, body) table.
"""

from __future__ import annotations

import functools
import importlib.util
import warnings
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, Literal

import numpy as np

from view_core.errors import ConfigError
from viewil_sim.camera import CameraRig, depth_from_zbuffer

__all__ = [
    "EGL_WARM_UP_FRAMES",
    "EglUnavailableWarning",
    "FrameGrabber",
    "RendererChoice",
    "label_image",
    "open_renderer",
]

RendererChoice = Literal["auto", "egl", "tiny"]


#: frames the EGL plugin draws differently from all later ones in a client (without shadows; module docstring)
EGL_WARM_UP_FRAMES = 2


class EglUnavailableWarning(RuntimeWarning):
    """The EGL renderer plugin did not load; frames come from the (slower) tiny renderer."""


def _load_egl(client: Any) -> tuple[int | None, str]:
    """(plugin id, "") when the EGL plugin loads into ``client``; (None, why not) otherwise."""
    spec = importlib.util.find_spec("eglRenderer")
    if spec is None or spec.origin is None:
        return None, "pybullet's eglRenderer module is not installed with this pybullet"
    plugin = int(client.loadPlugin(spec.origin, "_eglRendererPlugin"))
    if plugin < 0:
        return None, f"loadPlugin({spec.origin!r}, '_eglRendererPlugin') failed (no EGL display or driver)"
    return plugin, ""


def open_renderer(client: Any, choice: RendererChoice) -> tuple[str, int | None]:
    """("egl" or "tiny", the EGL plugin's id or None) for ``client``, as ``choice`` says (module docstring)."""
    if choice not in ("auto", "egl", "tiny"):
        raise ConfigError(f"renderer: expected auto, egl or tiny, got {choice!r}", key="renderer")
    if choice == "tiny":
        return "tiny", None
    plugin, why = _load_egl(client)
    if plugin is not None:
        return "egl", plugin
    if choice == "egl":
        raise ConfigError(f"renderer egl: {why}", key="renderer")
    warnings.warn(
        f"the EGL renderer did not load ({why}); rendering with pybullet's tiny renderer (about 5x slower)",
        EglUnavailableWarning,
        stacklevel=2,
    )
    return "tiny", None


@dataclass(kw_only=True)
class FrameGrabber:
    """Draws ``rig``'s view of ``client``'s world with the renderer ``open_renderer`` chose; ``close`` unloads it.

    shadows: ask for shadows (the tiny renderer's; off by default: they cost about a third more per frame there).
    The EGL renderer draws them either way (module docstring).
    """

    client: Any
    rig: CameraRig
    choice: RendererChoice = "auto"
    shadows: bool = False
    kind: str = field(init=False, default="tiny")
    _plugin: int | None = field(init=False, default=None, repr=False)
    _drawn: int = field(init=False, default=0, repr=False)

    def __post_init__(self) -> None:
        self.kind, self._plugin = open_renderer(self.client, self.choice)

    def grab(
        self, *, segmentation: bool = False, links: bool = False
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(rgb, depth, seg): (H, W, 3) uint8; (H, W) float32 metres along the optical axis; (H, W) int32 body
        ids (-1: background) when ``segmentation``, pybullet's body-and-link values when ``links`` (module
        docstring), else None.
        """
        c = self.client
        cam = self.rig.camera
        view, proj = self.rig.matrices(c)
        renderer = c.ER_BULLET_HARDWARE_OPENGL if self.kind == "egl" else c.ER_TINY_RENDERER
        segmentation = segmentation or links
        if links:
            flags = c.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX
        else:
            flags = 0 if segmentation else c.ER_NO_SEGMENTATION_MASK
        _, _, rgba, zbuf, seg = c.getCameraImage(
            cam.width_px,
            cam.height_px,
            viewMatrix=view,
            projectionMatrix=proj,
            renderer=renderer,
            flags=flags,
            shadow=int(self.shadows),
        )
        self._drawn += 1
        rgb = _rgb(np.asarray(rgba, dtype=np.uint8).reshape(cam.height_px, cam.width_px, 4))
        depth = depth_from_zbuffer(zbuf, cam.height_px, cam.width_px)
        ids = np.asarray(seg, dtype=np.int32).reshape(cam.height_px, cam.width_px) if segmentation else None
        return rgb, depth, ids

    @property
    def warm_up_frames(self) -> int:
        """How many frames ``warm_up`` draws: the EGL plugin's first two differ from later ones (module docstring)."""
        return EGL_WARM_UP_FRAMES if self.kind == "egl" else 0

    def warm_up(self) -> None:
        """Draw (with the segmentation pass) and discard the frames after which every frame depends only on the
        poses: call once, before the first frame that is kept. Where that is done already, it draws nothing.
        """
        while self._drawn < self.warm_up_frames:
            self.grab(links=True)

    def close(self) -> None:
        """Unload the EGL plugin (if loaded). Safe to call twice."""
        plugin, self._plugin = self._plugin, None
        if plugin is not None:
            self.client.unloadPlugin(plugin)


def label_image(raw: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Label ids (H, W) uint16 from pybullet's body-and-link segmentation (H, W) int32 (``grab(links=True)``).

    table: (max links + 1, max body id + 1) uint16, row link + 1 and column body the id of that link's pixels (0:
    unlabelled); it must cover every body and link in the world. Background (-1) is 0.
    """
    values = np.asarray(raw, dtype=np.int32)
    n_bodies = table.shape[1]
    flat = np.append(np.asarray(table, dtype=np.uint16).ravel(), np.uint16(0))  # the last entry: background
    index = values >> 24  # in place from here: a 640 x 480 mask in ~1.9 ms rather than ~2.4 (2026-12-21)
    index *= n_bodies
    index += values & 0xFFFFFF
    np.copyto(index, flat.size - 1, where=values < 0)
    return flat.take(index)


@functools.cache
def _cv2() -> ModuleType | None:
    """OpenCV where it is installed (the ``vision`` extra), else None: only a faster copy depends on it."""
    if importlib.util.find_spec("cv2") is None:
        return None
    import cv2

    return cv2


def _rgb(rgba: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 copy of an (H, W, 4) RGBA image: OpenCV drops the channel in ~0.04 ms at 640 x 480, numpy's
    strided copy (without OpenCV) takes ~2.8 ms (2026-12-21); the same bytes either way.
    """
    cv2 = _cv2()
    if cv2 is not None:
        return np.asarray(cv2.cvtColor(np.ascontiguousarray(rgba), cv2.COLOR_RGBA2RGB))
    return rgba[:, :, :3].copy()
