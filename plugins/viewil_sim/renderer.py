"""Frames from pybullet's renderers: the EGL plugin (OpenGL, ``ER_BULLET_HARDWARE_OPENGL``) or the tiny renderer.

``open_renderer(client, "auto")`` loads pybullet's ``eglRenderer`` plugin into a client (its file is found with
``importlib.util.find_spec``, loaded with ``loadPlugin(path, "_eglRendererPlugin")``; it runs headless, on a GPU's
EGL or on Mesa's llvmpipe in software) and falls back, with an ``EglUnavailableWarning``, to the tiny CPU renderer
where the plugin does not load. ``"egl"`` insists (an error where it does not load), ``"tiny"`` never tries it.
The plugin draws only the bodies loaded after it: open it first.

Measured on the 2-core development machine (Mesa llvmpipe), 640 x 480 without a segmentation mask: EGL ~32 ms a
frame, tiny ~158 ms. The segmentation mask is a second render pass in EGL: +6 ms (40 -> 46 ms median, 640 x 480,
``viewil demo record``'s move scene with 4 distractors, 2026-12-18), so frames skip it unless asked. About 25 ms of
an EGL frame's CPU time does not depend on its size (64 x 48 costs 25-27 ms, 2026-12-21): most of it is the shadow
map (below).

The EGL plugin's first two frames. Its renderer draws shadows (from the light above) whether or not
``getCameraImage(shadow=...)`` asks for them, but not in the first two frames a client renders: those come out
without them (at 640 x 480, ~4000 pixels differ, by ~20 levels). From the third frame on a frame depends only on the
bodies' poses, not on what was drawn before (checked on 90 frames in shuffled order, 2026-12-21). ``warm_up()`` draws
and discards those two frames, so that the frames a caller keeps are alike however many clients draw them (the
tiny renderer needs none: its first frame is like any other). It draws them at an eighth of the size, with the same
matrices: the frames after them are the same bytes as after full-size ones, for ~0.1 s less per world.

The EGL shadow map. The plugin's renderer makes a 4096 x 4096 16-bit shadow map at its first frame and clears and
fills it every frame (by ``perf``, half of a small frame is llvmpipe's 16-bit fill loop): ~18 ms of a 640 x 480
frame's CPU on llvmpipe, ~20 of the 27 ms a 64 x 48 frame costs (2026-12-21). No pybullet
setting reaches it; ``FrameGrabber(shadow_map_px=N)`` makes it N x N through ``viewil_sim.egl_shadow`` (where that
cannot be done safely, it stays 4096 and ``shadow_map_px_drawn`` says so: None). Shadows stay, softer.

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
from viewil_sim.egl_shadow import ShadowClamp, answered, clamp_shadow_map

__all__ = [
    "EGL_WARM_UP_FRAMES",
    "WARM_UP_SCALE",
    "EglUnavailableWarning",
    "FrameGrabber",
    "RendererChoice",
    "label_image",
    "open_renderer",
]

RendererChoice = Literal["auto", "egl", "tiny"]


#: frames the EGL plugin draws differently from all later ones in a client (without shadows; module docstring)
EGL_WARM_UP_FRAMES = 2
#: the warm-up frames' sides are the image's divided by this (at least 8 pixels)
WARM_UP_SCALE = 8


class EglUnavailableWarning(RuntimeWarning):
    """The EGL renderer plugin did not load; frames come from the (slower) tiny renderer."""


def _egl_path() -> str | None:
    """The EGL plugin's file (pybullet's ``eglRenderer`` module), or None where it is not installed."""
    spec = importlib.util.find_spec("eglRenderer")
    return None if spec is None else spec.origin


def _load_egl(client: Any) -> tuple[int | None, str]:
    """(plugin id, "") when the EGL plugin loads into ``client``; (None, why not) otherwise."""
    path = _egl_path()
    if path is None:
        return None, "pybullet's eglRenderer module is not installed with this pybullet"
    plugin = int(client.loadPlugin(path, "_eglRendererPlugin"))
    if plugin < 0:
        return None, f"loadPlugin({path!r}, '_eglRendererPlugin') failed (no EGL display or driver)"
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
    The EGL renderer draws them either way (module docstring). shadow_map_px: the EGL shadow map's side in texels
    (None: the plugin's 4096); ``shadow_map_px_drawn`` is what the first frame made (None: the plugin's own, or
    the tiny renderer).
    """

    client: Any
    rig: CameraRig
    choice: RendererChoice = "auto"
    shadows: bool = False
    shadow_map_px: int | None = None
    kind: str = field(init=False, default="tiny")
    shadow_map_px_drawn: int | None = field(init=False, default=None)
    _plugin: int | None = field(init=False, default=None, repr=False)
    _clamp: ShadowClamp | None = field(init=False, default=None, repr=False)
    _drawn: int = field(init=False, default=0, repr=False)

    def __post_init__(self) -> None:
        self.kind, self._plugin = open_renderer(self.client, self.choice)
        path = _egl_path()
        if self.kind == "egl" and self.shadow_map_px is not None and path is not None:
            self._clamp = clamp_shadow_map(path, self.shadow_map_px)

    def _draw(self, width_px: int, height_px: int, flags: int) -> tuple[Any, Any, Any]:
        """The rig's view at ``width_px`` x ``height_px``: pybullet's (rgba, depth buffer, segmentation)."""
        c = self.client
        view, proj = self.rig.matrices(c)
        renderer = c.ER_BULLET_HARDWARE_OPENGL if self.kind == "egl" else c.ER_TINY_RENDERER
        answers = answered()[0]
        try:
            _, _, rgba, zbuf, seg = c.getCameraImage(
                width_px,
                height_px,
                viewMatrix=view,
                projectionMatrix=proj,
                renderer=renderer,
                flags=flags,
                shadow=int(self.shadows),
            )
        finally:
            self._drawn += 1
            clamp, self._clamp = self._clamp, None
            if clamp is not None:  # the first frame made the shadow map, with a replacement's size if one answered
                clamp.restore()
                now, px = answered()
                self.shadow_map_px_drawn = px if now > answers else None
        return rgba, zbuf, seg

    def _flags(self, segmentation: bool, links: bool) -> int:
        c = self.client
        if links:
            return int(c.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX)
        return 0 if segmentation else int(c.ER_NO_SEGMENTATION_MASK)

    def grab(
        self, *, segmentation: bool = False, links: bool = False
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(rgb, depth, seg): (H, W, 3) uint8; (H, W) float32 metres along the optical axis; (H, W) int32 body
        ids (-1: background) when ``segmentation``, pybullet's body-and-link values when ``links`` (module
        docstring), else None.
        """
        cam = self.rig.camera
        segmentation = segmentation or links
        rgba, zbuf, seg = self._draw(cam.width_px, cam.height_px, self._flags(segmentation, links))
        rgb = _rgb(np.asarray(rgba, dtype=np.uint8).reshape(cam.height_px, cam.width_px, 4))
        depth = depth_from_zbuffer(zbuf, cam.height_px, cam.width_px)
        ids = np.asarray(seg, dtype=np.int32).reshape(cam.height_px, cam.width_px) if segmentation else None
        return rgb, depth, ids

    @property
    def warm_up_frames(self) -> int:
        """How many frames ``warm_up`` draws: the EGL plugin's first two differ from later ones (module docstring)."""
        return EGL_WARM_UP_FRAMES if self.kind == "egl" else 0

    def warm_up(self) -> None:
        """Draw (with the segmentation pass, at 1 / ``WARM_UP_SCALE`` of the size) and discard the frames after
        which every frame depends only on the poses: call before the first frame that is kept. Where that is done
        already, it draws nothing.
        """
        cam = self.rig.camera
        size = (max(8, cam.width_px // WARM_UP_SCALE), max(8, cam.height_px // WARM_UP_SCALE))
        while self._drawn < self.warm_up_frames:
            self._draw(*size, self._flags(True, True))

    def close(self) -> None:
        """Unload the EGL plugin (if loaded). Safe to call twice."""
        clamp, self._clamp = self._clamp, None
        if clamp is not None:
            clamp.restore()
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
