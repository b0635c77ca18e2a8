import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from view_core.cli import main
from view_core.errors import (
    ConfigError,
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


def test_bad_parameter_names_the_plugin_and_field_before_construction():
    with pytest.raises(
        ConfigError, match=r"compressor 'uniform'\.bogus: unknown parameter; compressor 'uniform' accepts rate_hz"
    ):
        Registry().create("compressors", "uniform", bogus=1)
    with pytest.raises(ConfigError, match=r"compressor 'uniform'\.rate_hz: .*greater than 0, got -5"):
        Registry().create(Compressor, "uniform", rate_hz=-5)
    with pytest.raises(ConfigError, match=r"robot 'pybullet-panda'\.speed_mps: .*valid number, got True"):
        Registry().validate("robots", "pybullet-panda", {"speed_mps": True})


def test_create_is_typed_by_group_and_validates_nested_plugins():
    reg = Registry()
    comp = reg.create(Compressor, "squishe", mu_m=0.01)
    assert isinstance(comp, Compressor) and comp.params.mu_m == 0.01
    with pytest.raises(PluginNotFoundError, match="not a plugin interface"):
        reg.create(int, "squishe")
    with pytest.raises(
        ConfigError, match=r"variants\.v: explorer 'view'\.sampler: unknown sampler 'veiw'; did you mean"
    ):
        reg.validate("explorers", "view", {"sampler": "veiw"}, where="variants.v")
    with pytest.raises(ConfigError, match=r"sampler: sampler 'view'\.k: .*greater than or equal to 1, got 0"):
        reg.validate("explorers", "view", {"sampler_params": {"k": 0}})
    assert reg.validate("explorers", "view", {"alpha": 0.01}).alpha == 0.01


def test_schema_lists_parameters_with_defaults_and_descriptions():
    schema = Registry().schema("explorers", "view")
    alpha = schema["properties"]["alpha"]
    assert alpha["default"] == 0.1 and "p_explore" in alpha["description"]
    # viewil's schema is the same model with its departures as defaults, descriptions kept
    viewil = Registry().schema("explorers", "viewil")["properties"]
    assert viewil["alpha"]["default"] == 0.005 and viewil["alpha"]["description"] == alpha["description"]
    assert viewil["object_first"]["default"] is True and schema["properties"]["object_first"]["default"] is False
    assert schema["properties"]["sampler"]["plugin_group"] == "samplers"
    assert Registry().schema("explorers", "prior") == {
        "additionalProperties": False,
        "description": "A plugin that takes no parameters.",
        "properties": {},
        "title": "NoParams",
        "type": "object",
    }


def test_a_plugin_missing_an_optional_library_names_the_extra_to_install(tmp_path, monkeypatch):
    write_dist(
        tmp_path,
        "viewil_needs_torch",
        "tp_needs_lib",
        "import definitely_not_installed_zz\n",
        """
        [viewil.compressors]
        needs = tp_needs_lib:Thing
        """,
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    import view_core.registry as registry_module

    monkeypatch.setitem(registry_module.INSTALL_HINTS, "definitely_not_installed_zz", "viewil[sim]")
    with pytest.raises(
        PluginLoadError,
        match=r"No module named 'definitely_not_installed_zz'; install it with: pip install 'viewil\[sim\]'",
    ):
        Registry().load("compressors", "needs")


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
