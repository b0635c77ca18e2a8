"""``viewil palette pick --click``: an object's pixels picked by clicking on a frame, with a live preview of what the
``color`` detector then finds.

A matplotlib window shows the frame. Left click: a point (the square of ``radius_px`` around it is picked); right
click or backspace: undo the last point; enter: accept; escape, or closing the window: cancel (nothing is written).
After each change the points' range (``palette_pick.pick_hsv``) is merged into the palette in memory and the
registry's ``color`` detector runs on the frame with it, so a range that leaks into the table or a neighbour shows
before it is written: the picked object's detection is tinted, the palette's other objects are boxed, and the
status line gives the range and the share of the frame the object's detection covers. A range the detector would
refuse (overlapping another object's, or too grey) shows as the error, and enter is refused until it is fixed.

``ClickPicker`` holds the state and the event handlers; ``pick_by_clicking`` opens the window. The handlers take
matplotlib's events, so tests drive them with synthetic ones on the non-interactive Agg canvas.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from view_core.errors import ConfigError
from view_core.interfaces import ObjectDetection
from view_core.registry import Registry
from viewil_capture.palette_pick import DEFAULT_MARGIN, HsvRange, merged_palette, pick_hsv, picked_pixels

__all__ = ["ClickPicker", "Preview", "pick_by_clicking", "require_interactive_backend"]

#: tint of the picked object's detection in the preview (RGB, 0-1) and its opacity
_TINT = (0.1, 1.0, 0.3)
_ALPHA = 0.45


@dataclass(frozen=True)
class Preview:
    """What the points so far give: the range (None before the first point or on an error), the color detector's
    detections with the merged palette, and the error that stops accepting (None when the range can be written).
    """

    hsv_range: HsvRange | None
    detections: tuple[ObjectDetection, ...] = ()
    error: str | None = None

    def picked(self, name: str) -> ObjectDetection | None:
        """The detection of object ``name``, or None when the detector does not find it."""
        return next((d for d in self.detections if d.tag == name), None)


@dataclass(kw_only=True)
class ClickPicker:
    """The interactive pick of object ``name`` in ``rgb`` (H, W, 3) uint8, to be merged into ``palette_path``."""

    rgb: np.ndarray
    name: str
    palette_path: Path
    append: bool = False
    radius_px: int = 2
    margin: tuple[int, int, int] = DEFAULT_MARGIN
    trim: float = 0.01
    registry: Registry = field(default_factory=Registry)
    points: list[tuple[float, float]] = field(init=False, default_factory=list)
    preview: Preview = field(init=False, default=Preview(None))
    #: True after enter, False after escape or closing the window, None while picking
    accepted: bool | None = field(init=False, default=None)
    _figure: Any = field(init=False, default=None, repr=False)
    _artists: list[Any] = field(init=False, default_factory=list, repr=False)

    def __post_init__(self) -> None:
        self.palette_path = Path(self.palette_path)

    # the pick ------------------------------------------------------------------------------------------------------
    def add(self, u_px: float, v_px: float) -> Preview:
        """Add the point (u, v) and recompute the preview."""
        h, w = self.rgb.shape[:2]
        if 0 <= u_px < w and 0 <= v_px < h:
            self.points.append((float(u_px), float(v_px)))
        return self._update()

    def undo(self) -> Preview:
        """Drop the last point (if any) and recompute the preview."""
        if self.points:
            self.points.pop()
        return self._update()

    def result(self) -> HsvRange | None:
        """The range to write: the preview's, once accepted; None otherwise."""
        return self.preview.hsv_range if self.accepted else None

    def _update(self) -> Preview:
        self.preview = self._compute()
        self._redraw()
        return self.preview

    def _compute(self) -> Preview:
        if not self.points:
            return Preview(None)
        with tempfile.TemporaryDirectory(prefix="viewil-palette-") as scratch:
            trial = Path(scratch) / "palette.json"
            try:
                pixels = picked_pixels(self.rgb, points=self.points, radius_px=self.radius_px)
                hsv = pick_hsv(pixels, margin=self.margin, trim=self.trim)
                data = merged_palette(self.palette_path, self.name, hsv, append=self.append)
                trial.write_text(json.dumps(data), encoding="utf-8")
                detector = self.registry.create("object_detectors", "color", palette_path=str(trial))
            except ConfigError as exc:
                return Preview(None, error=str(exc).replace(str(trial), str(self.palette_path)))
        return Preview(hsv, tuple(detector.detect(self.rgb)))

    # the window ----------------------------------------------------------------------------------------------------
    def attach(self, figure: Any) -> None:
        """Draw the frame into ``figure`` (a matplotlib Figure) and connect the handlers."""
        self._figure = figure
        ax = figure.add_subplot(1, 1, 1)
        ax.imshow(self.rgb)
        ax.set_axis_off()
        figure.canvas.mpl_connect("button_press_event", self.on_click)
        figure.canvas.mpl_connect("key_press_event", self.on_key)
        figure.canvas.mpl_connect("close_event", self.on_close)
        self._redraw()

    def on_click(self, event: Any) -> None:
        """Left button: a point at the click; right button: undo. Clicks outside the image are ignored."""
        if self.accepted is not None or event.inaxes is None or event.xdata is None:
            return
        if event.button == 1:
            self.add(event.xdata, event.ydata)
        elif event.button == 3:
            self.undo()

    def on_key(self, event: Any) -> None:
        """enter: accept (refused while there is no range or an error); backspace: undo; escape: cancel."""
        if self.accepted is not None:
            return
        if event.key == "enter":
            if self.preview.hsv_range is None:
                self._status("nothing to accept: " + (self.preview.error or "click on the object first"), error=True)
                return
            self._finish(True)
        elif event.key == "backspace":
            self.undo()
        elif event.key == "escape":
            self._finish(False)

    def on_close(self, event: Any) -> None:
        """Closing the window without enter cancels."""
        if self.accepted is None:
            self.accepted = False

    def _finish(self, accepted: bool) -> None:
        self.accepted = accepted
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)

    def _redraw(self) -> None:
        if self._figure is None:
            return
        ax = self._figure.axes[0]
        for artist in self._artists:
            artist.remove()
        self._artists = []
        p = self.preview
        picked = p.picked(self.name)
        if picked is not None and picked.mask is not None:
            tint = np.zeros((*picked.mask.shape, 4))
            tint[picked.mask] = (*_TINT, _ALPHA)
            self._artists.append(ax.imshow(tint))
        for det in p.detections:
            if det.tag != self.name:
                x0, y0, x1, y1 = (float(v) for v in det.box_px)
                self._artists.append(ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="orange", lw=1)[0])
                self._artists.append(ax.text(x0, y0 - 2, det.tag, color="orange", fontsize=8))
        if self.points:
            u, v = zip(*self.points, strict=True)
            self._artists.append(ax.scatter(u, v, marker="+", color="cyan", s=60))
        if p.error is not None:
            self._status(p.error, error=True)
        elif p.hsv_range is None:
            self._status(f"{self.name}: left click on the object; right click or backspace: undo; escape: cancel")
        else:
            share = 0.0 if picked is None or picked.mask is None else 100.0 * float(picked.mask.mean())
            found = "not found by the detector" if picked is None else f"detection covers {share:.1f}% of the frame"
            self._status(f"{self.name}: hsv {list(p.hsv_range)} from {len(self.points)} points, {found}; enter: save")

    def _status(self, text: str, *, error: bool = False) -> None:
        if self._figure is None:
            return
        ax = self._figure.axes[0]
        ax.set_title(text, fontsize=8, color="red" if error else "black", wrap=True)
        self._figure.canvas.draw_idle()


def require_interactive_backend() -> None:
    """Raise ConfigError unless matplotlib can open a window here (a display and an interactive backend)."""
    import matplotlib.pyplot as plt
    from matplotlib.backends import BackendFilter, backend_registry

    backend = str(plt.get_backend()).lower()
    if backend in backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE):
        raise ConfigError(
            f"--click needs a window, but matplotlib's backend here is {backend!r} (no display, or no GUI toolkit: "
            "set DISPLAY or MPLBACKEND, e.g. MPLBACKEND=TkAgg with python3-tk); without one, pick with --points U,V "
            "or --mask MASK.png",
            key="click",
        )


def pick_by_clicking(picker: ClickPicker) -> HsvRange | None:
    """Open the window for ``picker`` and block until the user accepts (the range) or cancels (None)."""
    require_interactive_backend()
    import matplotlib.pyplot as plt

    figure = plt.figure(f"viewil palette pick: {picker.name}")
    picker.attach(figure)
    plt.show()
    return picker.result()
