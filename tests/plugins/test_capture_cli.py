"""The ``recording``, ``calibrate`` and ``palette`` commands through ``viewil``'s ``viewil.commands`` hook.

The entry points are given by a fake entry-point lookup (the distribution's metadata is the packaging's business,
checked by ``viewil plugins list``); everything behind them runs for real.
"""

from __future__ import annotations

import importlib.metadata as md
import json

import cv2
import numpy as np
import pytest
from test_capture_calibrate import BASE_FROM_BOARD, CAMERA, inv, render
from test_capture_show import MAGENTA, scene
from test_capture_show import write as write_recording
from test_capture_tum import INTR, make_tum
from test_vision_images import canvas, rect

from view_core import cli
from view_core.recording import open_recording

COMMANDS = [
    md.EntryPoint(name="recording", value="viewil_capture.cli:add_recording_parser", group="viewil.commands"),
    md.EntryPoint(name="calibrate", value="viewil_capture.cli:add_calibrate_parser", group="viewil.commands"),
    md.EntryPoint(name="palette", value="viewil_capture.cli:add_palette_parser", group="viewil.commands"),
]


@pytest.fixture(autouse=True)
def capture_commands(monkeypatch):
    real = md.entry_points

    def entry_points(**kw):
        if kw.get("group") == "viewil.commands":
            return md.EntryPoints(COMMANDS)
        return real(**kw)

    monkeypatch.setattr(cli.md, "entry_points", entry_points)


def test_import_tum_then_show(tmp_path, capsys):
    make_tum(tmp_path / "tum", 4, extra_rgb=False)
    k = tmp_path / "k.json"
    k.write_text(json.dumps({"fx": INTR.fx, "fy": INTR.fy, "cx": INTR.cx, "cy": INTR.cy}))
    rc = cli.main(
        [
            "recording",
            "import",
            "tum",
            str(tmp_path / "tum"),
            "--out",
            str(tmp_path / "rec"),
            "--intrinsics",
            str(k),
            "--json",
        ]
    )
    out, err = capsys.readouterr()
    assert rc == 0 and "identity" in err
    assert json.loads(out.splitlines()[-1])["n_frames"] == 4
    assert len(open_recording(tmp_path / "rec")) == 4
    with pytest.raises(SystemExit) as exc:
        cli.main(["recording", "import", "tum", str(tmp_path / "tum"), "--out", str(tmp_path / "rec2")])
    assert exc.value.code == 2 and "carry no intrinsics" in capsys.readouterr().err


def test_show_prints_and_writes(tmp_path, capsys):
    write_recording(tmp_path / "rec", [scene(i) for i in range(3)])
    assert cli.main(["recording", "show", str(tmp_path / "rec"), "--frames", "0-1", "--json"]) == 0
    lines = [json.loads(ln) for ln in capsys.readouterr().out.splitlines()]
    assert [d["frame"] for d in lines] == [0, 1] and lines[0]["objects"][0]["tag"] == "cup"
    assert cli.main(["recording", "show", str(tmp_path / "rec"), "--out", str(tmp_path / "s.mp4")]) == 0
    assert "wrote" in capsys.readouterr().out and (tmp_path / "s.mp4").stat().st_size > 0
    bad = ["recording", "show", str(tmp_path / "rec"), "--object-detector-params", '{"min_area_px": -1}']
    assert cli.main(bad) == 2
    assert "min_area_px" in capsys.readouterr().err


def test_calibrate_writes_extrinsics(tmp_path, capsys):
    rng = np.random.default_rng(5)
    from test_capture_calibrate import record

    path = record(tmp_path, [render(inv(CAMERA.world_from_camera) @ BASE_FROM_BOARD, rng) for _ in range(2)])
    other = record(tmp_path, [np.zeros((480, 640, 3), np.uint8)], name="other")
    board = tmp_path / "board.json"
    board.write_text(json.dumps({"base_from_board": BASE_FROM_BOARD.tolist()}))
    rc = cli.main(["calibrate", str(path), "--board-pose", str(board), "--also", str(other), "--json"])
    out = capsys.readouterr().out
    assert rc == 0 and "reprojection RMS" in out and "backup: recording.json.orig" in out
    for p in (path, other):
        T = open_recording(p).camera.world_from_camera
        assert np.linalg.norm(T[:3, 3] - CAMERA.world_from_camera[:3, 3]) < 0.005
    assert json.loads(out.splitlines()[-1])["method"] == "board_pose"
    rc = cli.main(["calibrate", str(path), "--board-pose", str(board), "--board", "5,7"])
    assert rc == 2 and "SX,SY" in capsys.readouterr().err


def test_palette_pick_from_a_mask_file(tmp_path, capsys):
    img = canvas(160, 120)
    rect(img, (20, 20, 60, 60), MAGENTA)
    write_recording(tmp_path / "rec", [img])
    mask = np.zeros((120, 160), np.uint8)
    mask[25:55, 25:55] = 255
    cv2.imwrite(str(tmp_path / "mask.png"), mask)
    args = ["palette", "pick", str(tmp_path / "rec"), "--frame", "0", "--object", "mug"]
    rc = cli.main([*args, "--mask", str(tmp_path / "mask.png"), "--palette", str(tmp_path / "p.json")])
    assert rc == 0 and "mug: hsv" in capsys.readouterr().out
    assert "mug" in json.loads((tmp_path / "p.json").read_text())["objects"]
    with pytest.raises(SystemExit):
        cli.main(
            [
                "palette",
                "pick",
                str(tmp_path / "rec"),
                "--frame",
                "3",
                "--object",
                "mug",
                "--points",
                "1,1",
                "--palette",
                "p.json",
            ]
        )
    assert "--frame 3" in capsys.readouterr().err
