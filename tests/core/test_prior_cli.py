"""``viewil prior extract`` through ``view_core.prior_cli``: the printed prior, the JSON line and the overlay video."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_prior_extract import H, W, write_scene

from view_core import prior_cli
from view_core.errors import PluginNotFoundError, RecordingError


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="viewil")
    sub = parser.add_subparsers(dest="command", required=True)
    prior_cli.add_parser(sub)
    args = parser.parse_args(argv)
    return int(args.func(args))


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    path = tmp_path_factory.mktemp("prior-cli") / "demo"
    return path, write_scene(path)


def test_extract_prints_the_tag_waypoints_and_track_and_ends_with_json(recording, capsys):
    path, truth = recording
    assert run(["prior", "extract", str(path), "--json"]) == 0
    out = capsys.readouterr().out
    lines = out.strip().splitlines()
    assert "tag: cup" in out and "waypoints (" in out and "object track (cup)" in out and "occluded" in out
    data = json.loads(lines[-1])
    assert data["tag"] == "cup"
    assert {"tag", "waypoints", "object_track"} <= set(data)
    wp = data["waypoints"]
    assert wp and all({"t_s", "position_m", "contact"} <= set(w) and len(w["position_m"]) == 3 for w in wp)
    assert any(w["contact"] for w in wp) and not wp[0]["contact"]
    track = data["object_track"]
    n = len(truth["wrist"])
    assert len(track["times_s"]) == len(track["pixels"]) == len(track["positions_m"]) == n
    assert np.asarray(track["positions_m"]).shape == (n, 3) and np.asarray(track["pixels"]).shape == (n, 2)


def test_plain_output_has_no_json_line(recording, capsys):
    path, _ = recording
    assert run(["prior", "extract", str(path)]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert not last.startswith("{")


def test_overlay_writes_a_readable_video_with_every_frame(recording, tmp_path, capsys):
    import av  # the vision extra, part of `all`: never skipped

    path, truth = recording
    out = tmp_path / "overlay.mp4"
    assert run(["prior", "extract", str(path), "--overlay", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert data["overlay"] == str(out)
    with av.open(str(out)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(frames) == len(truth["wrist"])
    assert frames[0].shape == (H, W, 3)
    # the drawing is there: the hand box's green and the cup's red outline in a contact frame
    first_contact = int(np.flatnonzero(truth["contact"])[0]) + 5
    img = frames[first_contact].astype(int)
    assert np.any((img[..., 1] > 180) & (img[..., 0] < 120) & (img[..., 2] < 120))
    assert np.any((img[..., 2] > 180) & (img[..., 1] > 160) & (img[..., 0] < 100))  # anchor boxes (cyan)


def test_errors_name_the_recording_or_the_plugin(recording, tmp_path):
    path, _ = recording
    with pytest.raises(RecordingError, match="not a folder"):
        run(["prior", "extract", str(tmp_path / "nothing")])
    with pytest.raises(PluginNotFoundError, match="colour"):
        run(["prior", "extract", str(path), "--object-detector", "colour"])
    with pytest.raises(SystemExit):
        run(["prior"])
