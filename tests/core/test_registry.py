import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from view_core.cli import main
from view_core.errors import (
    DuplicatePluginError,
    PluginInterfaceError,
    PluginLoadError,
    PluginNotFoundError,
)
from view_core.interfaces import Compressor
from view_core.model import Trajectory
from view_core.registry import Registry


def write_dist(root: Path, dist: str, module: str, source: str, entry_points: str) -> None:
    """A throwaway installed distribution: <dist>.dist-info with METADATA + entry_points.txt, plus its module."""
    info = root / f"{dist}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(textwrap.dedent(entry_points))
    (root / f"{module}.py").write_text(textwrap.dedent(source))


GOOD = """
import numpy as np
from view_core.interfaces import Compressor

class EveryOther(Compressor):
    def compress(self, trajectory):
        return np.arange(0, len(trajectory), 2)
"""


@pytest.fixture
def third_party(tmp_path, monkeypatch):
    write_dist(
        tmp_path,
        "viewil_thirdparty",
        "tp_every_other",
        GOOD,
        """
        [viewil.compressors]
        every-other = tp_every_other:EveryOther
        """,
    )
    write_dist(
        tmp_path,
        "viewil_broken",
        "tp_broken",
        "raise RuntimeError('this plugin is broken on purpose')\n",
        """
        [viewil.compressors]
        kaput = tp_broken:Thing
        """,
    )
    write_dist(
        tmp_path,
        "viewil_wrongshape",
        "tp_wrong",
        "class NotACompressor:\n    pass\n",
        """
        [viewil.compressors]
        wrong = tp_wrong:NotACompressor
        """,
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def traj(n: int) -> Trajectory:
    t = np.arange(n) * 0.05
    return Trajectory(times_s=t, positions_m=np.zeros((n, 3)), contact=np.zeros(n, bool), gripper=np.zeros(n))


def test_third_party_plugin_is_discovered_and_usable(third_party):
    reg = Registry()
    assert "every-other" in reg.names("compressors")
    assert "squishe" in reg.names("compressors")  # the built-in ones are found the same way
    comp = reg.create("compressors", "every-other")
    assert isinstance(comp, Compressor)
    assert comp.compress(traj(7)).tolist() == [0, 2, 4, 6]


def test_broken_plugin_is_reported_and_does_not_break_others(third_party):
    reg = Registry()
    with pytest.raises(PluginLoadError, match="kaput.*broken on purpose"):
        reg.load("compressors", "kaput")
    assert reg.load("compressors", "every-other") is not None
    broken = reg.broken()
    assert "kaput" in broken["compressors"]
    assert "every-other" not in broken.get("compressors", {})
    report = reg.report()
    assert "every-other" in report["plugins"]["compressors"]
    assert "kaput" not in report["plugins"]["compressors"]


def test_interface_violation_names_the_interface(third_party):
    with pytest.raises(PluginInterfaceError, match="wrong.*Compressor.*missing compress"):
        Registry().load("compressors", "wrong")


def test_unknown_name_suggests_and_lists(third_party):
    with pytest.raises(PluginNotFoundError) as err:
        Registry().load("compressors", "squish")
    msg = str(err.value)
    assert "did you mean 'squishe'" in msg
    assert "every-other" in msg and "uniform" in msg
    assert "squishe" in err.value.available


def test_unknown_family():
    with pytest.raises(PluginNotFoundError, match="did you mean 'explorers'"):
        Registry().names("explorer")


class FakeEP:
    def __init__(self, name, value, dist, obj):
        self.name, self.value, self.obj = name, value, obj
        self.dist = type("D", (), {"name": dist})()

    def load(self):
        return self.obj


class Dummy(Compressor):
    def compress(self, trajectory):
        return np.arange(len(trajectory))


def test_duplicate_names_are_an_error():
    def eps(group):
        if group == "viewil.compressors":
            return [FakeEP("dup", "a:Dummy", "dist-a", Dummy), FakeEP("dup", "b:Dummy", "dist-b", Dummy)]
        return []

    reg = Registry(entry_points=eps)
    with pytest.raises(DuplicatePluginError, match="dist-a.*dist-b"):
        reg.load("compressors", "dup")


def test_same_entry_point_twice_is_one_plugin():
    def eps(group):
        if group == "viewil.compressors":
            return [FakeEP("one", "a:Dummy", "dist-a", Dummy), FakeEP("one", "a:Dummy", "dist-a", Dummy)]
        return []

    assert Registry(entry_points=eps).load("compressors", "one") is Dummy


def test_bad_constructor_parameter_names_the_plugin():
    with pytest.raises(PluginInterfaceError, match="compressors plugin 'uniform'.*bogus"):
        Registry().create("compressors", "uniform", bogus=1)


def test_cli_plugins_list_json(third_party, capsys):
    assert main(["plugins", "list", "--json"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(report["plugins"]) == {
        "compressors",
        "samplers",
        "optimizers",
        "explorers",
        "robots",
        "hand_detectors",
        "object_detectors",
        "residuals",
    }
    assert "every-other" in report["plugins"]["compressors"]
    assert "kaput" in report["broken"]["compressors"]


def test_cli_plugins_list_table(third_party, capsys):
    assert main(["plugins", "list"]) == 0
    out = capsys.readouterr().out
    assert "viewil.compressors" in out and "broken" in out and "kaput" in out


def test_cli_reports_a_missing_model_file_in_one_line(capsys, tmp_path):
    missing = tmp_path / "no-such-model.pt"
    rc = main(["learn", "--task", "pick", "--residual", "mlp", "--residual-path", str(missing), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "no-such-model.pt" in err and "Traceback" not in err
