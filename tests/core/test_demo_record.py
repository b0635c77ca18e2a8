"""view_core.demo_record: the HumanDemoRecorder interface, record() through the Registry, and the demo parser."""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path
from typing import ClassVar

import pytest
from fake_world import FakeWorld
from plugin_fakes import registry_with

from view_core import demo_record
from view_core.demo_record import HUMAN_TASKS, HumanDemo, HumanDemoRecorder, add_parser, record
from view_core.errors import PluginInterfaceError
from view_core.recording import open_recording


class RecordingFakeWorld(FakeWorld, HumanDemoRecorder):
    """A fake robot that 'records' by writing its arguments into the folder."""

    calls: ClassVar[list[dict]] = []
    closed = 0

    def record_human(self, demo, out_dir) -> Path:
        out = Path(out_dir)
        out.mkdir(parents=True)
        d = demo
        RecordingFakeWorld.calls.append(
            dict(
                task=d.task,
                clutter=d.clutter,
                seed=d.seed,
                fps=d.fps,
                size=(d.width_px, d.height_px),
                renderer=d.renderer,
            )
        )
        return out

    def close(self) -> None:
        RecordingFakeWorld.closed += 1
        super().close()


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="viewil")
    add_parser(p.add_subparsers(dest="command", required=True))
    return p


def test_record_creates_the_robot_through_the_registry_and_closes_it(tmp_path):
    RecordingFakeWorld.calls.clear()
    reg = registry_with("robots", fake_recorder=RecordingFakeWorld)
    out = record(HumanDemo(task="push", clutter=3, seed=7), tmp_path / "d", robot="fake-recorder", registry=reg)
    assert out == tmp_path / "d" and out.is_dir()
    assert RecordingFakeWorld.calls == [
        dict(task="push", clutter=3, seed=7, fps=20.0, size=(640, 480), renderer="auto")
    ]
    assert RecordingFakeWorld.closed >= 1


def test_a_robot_that_cannot_record_human_demos_is_a_clear_error(tmp_path):
    reg = registry_with("robots", plain_fake=FakeWorld)
    with pytest.raises(PluginInterfaceError, match="cannot record human demonstrations.*HumanDemoRecorder"):
        record(HumanDemo(task="pick"), tmp_path / "d", robot="plain-fake", registry=reg)
    assert not (tmp_path / "d").exists()


def test_the_parser_has_the_documented_defaults_and_choices():
    args = parser().parse_args(["demo", "record", "--task", "sequence", "--out", "D"])
    assert (args.task, args.clutter, args.seed, args.fps, args.width, args.height, args.robot, args.out) == (
        "sequence",
        0,
        0,
        20,
        640,
        480,
        "pybullet-panda",
        "D",
    )
    assert args.labels is False  # what a camera gives; the segmentation only on request
    assert parser().parse_args(["demo", "record", "--task", "pick", "--labels", "--out", "D"]).labels is True
    assert args.func is demo_record._cmd_record
    assert HUMAN_TASKS == ("pick", "push", "move", "sequence")
    for bad in (["--task", "wave"], ["--task", "pick", "--clutter", "-1"], ["--task", "pick", "--fps", "1.5"]):
        with pytest.raises(SystemExit):
            parser().parse_args(["demo", "record", *bad, "--out", "D"])


@pytest.mark.parametrize("labels", [False, True])
def test_the_command_records_with_the_simulated_panda(tmp_path, capsys, labels):
    out = tmp_path / "rec"
    args = parser().parse_args(
        ["demo", "record", "--task", "pick", "--width", "32", "--height", "24", "--renderer", "tiny", "--out", str(out)]
        + ["--labels"] * labels
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert args.func(args) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert {"recording.json", "scene.json", "truth.json"} <= {p.name for p in out.iterdir()}
    assert open_recording(out).has_segmentation is labels


def test_the_core_module_imports_no_plugin():
    import subprocess
    import sys

    code = "import sys, view_core.demo_record; print(any(m.startswith('viewil_') for m in sys.modules))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "False"
