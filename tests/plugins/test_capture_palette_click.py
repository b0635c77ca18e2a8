"""``palette pick --click``: the click picker driven by matplotlib events on the (non-interactive) Agg canvas."""

from __future__ import annotations

import json

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.backend_bases import CloseEvent, KeyEvent, MouseEvent
from matplotlib.figure import Figure
from test_capture_cli import capture_commands  # noqa: F401  (the viewil.commands fixture)
from test_capture_show import MAGENTA
from test_capture_show import write as write_recording
from test_vision_images import RED, canvas, rect
from viewil_capture import palette_click
from viewil_capture.palette_click import ClickPicker, require_interactive_backend
from viewil_capture.palette_pick import pick_hsv, picked_pixels

from view_core import cli
from view_core.errors import ConfigError

MUG_BOX = (20, 20, 60, 60)
CUP_BOX = (100, 70, 130, 100)


def frame() -> np.ndarray:
    img = canvas(160, 120)
    rect(img, MUG_BOX, MAGENTA)
    rect(img, CUP_BOX, RED)
    return img


def click(fig: Figure, u: float, v: float, button: int = 1) -> None:
    x, y = fig.axes[0].transData.transform((u, v))
    fig.canvas.callbacks.process("button_press_event", MouseEvent("button_press_event", fig.canvas, x, y, button))


def key(fig: Figure, name: str) -> None:
    fig.canvas.callbacks.process("key_press_event", KeyEvent("key_press_event", fig.canvas, name))


def attached(tmp_path, **kw) -> tuple[ClickPicker, Figure]:
    picker = ClickPicker(rgb=frame(), name="mug", palette_path=tmp_path / "p.json", **kw)
    fig = Figure()
    fig.canvas.draw()  # an Agg canvas, so transforms and events work without a display
    picker.attach(fig)
    return picker, fig


def test_clicks_on_the_object_preview_its_detection_and_enter_accepts(tmp_path):
    picker, fig = attached(tmp_path)
    assert picker.preview.hsv_range is None and "left click" in fig.axes[0].get_title()
    click(fig, 30, 30)
    click(fig, 50, 45)
    assert np.allclose(picker.points, [(30, 30), (50, 45)])
    expected = pick_hsv(picked_pixels(frame(), points=picker.points, radius_px=2))
    assert picker.preview.hsv_range == expected and picker.preview.error is None
    mug = picker.preview.picked("mug")
    assert mug is not None and mug.mask is not None
    x0, y0, x1, y1 = MUG_BOX
    assert mug.mask.sum() == (x1 - x0) * (y1 - y0) and mug.mask[y0:y1, x0:x1].all()
    assert "hsv" in fig.axes[0].get_title() and "covers" in fig.axes[0].get_title()
    key(fig, "enter")
    assert picker.accepted is True and picker.result() == expected
    click(fig, 100, 80)  # after accepting, the pick no longer changes
    assert len(picker.points) == 2


def test_undo_by_right_click_or_backspace_and_clicks_outside_are_ignored(tmp_path):
    picker, fig = attached(tmp_path)
    click(fig, 30, 30)
    click(fig, 110, 80)  # on the red cup: the range now spans magenta to red
    wide = picker.preview.hsv_range
    click(fig, 110, 80, button=3)
    assert np.allclose(picker.points, [(30, 30)]) and picker.preview.hsv_range != wide
    click(fig, 40, 40)
    key(fig, "backspace")
    assert np.allclose(picker.points, [(30, 30)])
    _, y = fig.axes[0].transData.transform((30, 30))
    outside = MouseEvent("button_press_event", fig.canvas, -50.0, y, 1)
    fig.canvas.callbacks.process("button_press_event", outside)
    assert np.allclose(picker.points, [(30, 30)])


def test_a_grey_pick_is_shown_as_the_error_and_enter_is_refused(tmp_path):
    picker, fig = attached(tmp_path)
    click(fig, 80, 10)  # the grey background
    assert picker.preview.hsv_range is None and "grey" in (picker.preview.error or "")
    assert fig.axes[0].title.get_color() == "red"
    key(fig, "enter")
    assert picker.accepted is None and "nothing to accept" in fig.axes[0].get_title()


def test_a_range_that_overlaps_another_object_names_the_palette_and_is_refused(tmp_path):
    palette = tmp_path / "p.json"
    red = pick_hsv(picked_pixels(frame(), points=[(110, 80)], radius_px=2))
    palette.write_text(json.dumps({"format": "viewil-palette", "version": 1, "objects": {"cup": {"hsv": [red]}}}))
    picker, fig = attached(tmp_path)
    click(fig, 30, 30)
    assert picker.preview.error is None
    cup = picker.preview.picked("cup")
    assert cup is not None and "cup" in [t.get_text() for t in fig.axes[0].texts]  # the other object is boxed
    click(fig, 110, 80)  # now the mug's range holds the cup's hues
    assert picker.preview.error is not None and str(palette) in picker.preview.error
    key(fig, "enter")
    assert picker.accepted is None


def test_escape_or_closing_the_window_cancels(tmp_path):
    picker, fig = attached(tmp_path)
    click(fig, 30, 30)
    key(fig, "escape")
    assert picker.accepted is False and picker.result() is None
    picker, fig = attached(tmp_path)
    click(fig, 30, 30)
    fig.canvas.callbacks.process("close_event", CloseEvent("close_event", fig.canvas))
    assert picker.accepted is False and picker.result() is None


def test_without_a_display_click_says_what_to_use_instead():
    assert plt.get_backend().lower() == "agg"
    with pytest.raises(ConfigError, match="--points"):
        require_interactive_backend()


def _run_cli(tmp_path, monkeypatch, events) -> int:
    write_recording(tmp_path / "rec", [frame()])
    monkeypatch.setattr(palette_click, "require_interactive_backend", lambda: None)

    def show() -> None:  # the user: clicks on the mug, then a key
        fig = plt.gcf()
        fig.canvas.draw()
        events(fig)

    monkeypatch.setattr(plt, "show", show)
    args = ["palette", "pick", str(tmp_path / "rec"), "--frame", "0", "--object", "mug", "--click"]
    return cli.main([*args, "--palette", str(tmp_path / "p.json")])


def test_the_command_writes_the_clicked_range(tmp_path, monkeypatch, capsys):
    def events(fig):
        click(fig, 30, 30)
        click(fig, 50, 50)
        key(fig, "enter")

    assert _run_cli(tmp_path, monkeypatch, events) == 0
    assert "from 2 clicked points" in capsys.readouterr().out
    written = json.loads((tmp_path / "p.json").read_text())["objects"]["mug"]["hsv"]
    assert written == [list(pick_hsv(picked_pixels(frame(), points=[(30, 30), (50, 50)], radius_px=2)))]


def test_a_cancelled_command_leaves_the_palette_as_it_was(tmp_path, monkeypatch, capsys):
    before = json.dumps({"format": "viewil-palette", "version": 1, "objects": {}})
    (tmp_path / "p.json").write_text(before)

    def events(fig):
        click(fig, 30, 30)
        key(fig, "escape")

    assert _run_cli(tmp_path, monkeypatch, events) == 1
    assert "cancelled" in capsys.readouterr().out and (tmp_path / "p.json").read_text() == before
