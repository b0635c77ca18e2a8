"""Frames from pybullet's renderers: the EGL plugin (OpenGL, ``ER_BULLET_HARDWARE_OPENGL``) or the tiny renderer.

``open_renderer(client, "auto")`` loads pybullet's ``eglRenderer`` plugin into a client (its file is found with
``importlib.util.find_spec``, loaded with ``loadPlugin(path, "_eglRendererPlugin")``; it runs headless, on a GPU's
EGL or on Mesa's llvmpipe in software) and falls back, with an ``EglUnavailableWarning``, to the tiny CPU renderer
where the plugin does not load. ``"egl"`` insists (an error where it does not load), ``"tiny"`` never tries it.
The plugin draws only the bodies loaded after it: open it first.

Measured on the 2-core development machine (Mesa llvmpipe), 640 x 480 without a segmentation mask: EGL ~32 ms a
frame, tiny ~158 ms; asking for the segmentation mask roughly doubles EGL's time, so frames skip it unless asked.
"""

from __future__ import annotations

import importlib.util
import warnings
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from view_core.errors import ConfigError
from viewil_sim.camera import CameraRig, depth_from_zbuffer

__all__ = ["EglUnavailableWarning", "FrameGrabber", "RendererChoice", "open_renderer"]

RendererChoice = Literal["auto", "egl", "tiny"]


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

    shadows: cast shadows (off by default: on llvmpipe they cost about a third more per frame).
    """

    client: Any
    rig: CameraRig
    choice: RendererChoice = "auto"
    shadows: bool = False
    kind: str = field(init=False, default="tiny")
    _plugin: int | None = field(init=False, default=None, repr=False)

    def __post_init__(self) -> None:
        self.kind, self._plugin = open_renderer(self.client, self.choice)

    def grab(self, *, segmentation: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(rgb, depth, seg): (H, W, 3) uint8; (H, W) float32 metres along the optical axis; (H, W) int32 body
        ids (-1: background) when ``segmentation``, else None.
        """
        c = self.client
        cam = self.rig.camera
        view, proj = self.rig.matrices(c)
        renderer = c.ER_BULLET_HARDWARE_OPENGL if self.kind == "egl" else c.ER_TINY_RENDERER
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
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(cam.height_px, cam.width_px, 4)[:, :, :3].copy()
        depth = depth_from_zbuffer(zbuf, cam.height_px, cam.width_px)
        ids = np.asarray(seg, dtype=np.int32).reshape(cam.height_px, cam.width_px) if segmentation else None
        return rgb, depth, ids

    def close(self) -> None:
        """Unload the EGL plugin (if loaded). Safe to call twice."""
        plugin, self._plugin = self._plugin, None
        if plugin is not None:
            self.client.unloadPlugin(plugin)
