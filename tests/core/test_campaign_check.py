"""``check_plugins``: every plugin a campaign's trials will create is loaded and its parameter values validated,
before the first trial, with the place in the spec, the plugin, the field and the value named."""

import pytest
from plugin_fakes import FAKE_PLUGINS_TOML, fake_registry_all

from view_core.campaign import parse_spec
from view_core.campaign.spec import check_plugins
from view_core.errors import ConfigError

SPEC = f"""
[campaign]
name = "check"
trials = 1

[base]
{FAKE_PLUGINS_TOML}{{base}}

[axes]
task = ["pick", "push"]
{{axes}}

[variants.v]
{{variant}}

[variants.w]
explorer_params = {{{{ patience = 2 }}}}
"""


def spec(*, base="", axes="", variant="", tail=""):
    return parse_spec(SPEC.format(base=base, axes=axes, variant=variant) + tail, source="c.toml")


def problem(s) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        check_plugins(s, fake_registry_all())
    return info.value


def test_a_spec_with_good_values_for_every_plugin_passes(tmp_path):
    model = tmp_path / "r.json"
    model.write_text('{"fake_residual": [0, 0, 0], "seed": 1}')
    good = spec(
        base="robot_params = { chain = true }\ncompressor_params = { stride_samples = 5 }",
        variant=f'explorer_params = {{ sampler_params = {{ temperature = 0.5 }} }}\nresidual = "fake"\n'
        f'residual_path = "{model}"',
        tail='\n[residual]\nplugin = "fake"\nparams = { scale = 2.0 }\ntrain_variant = "w"\n',
    )
    check_plugins(good, fake_registry_all())


def test_a_bad_robot_value_names_the_variant_plugin_field_and_value():
    err = problem(spec(variant='robot_params = { chain = "yes" }'))
    assert err.key == "variants.v.robot_params.chain" and err.source == "c.toml"
    text = str(err)
    assert text.startswith("c.toml: variants.v.robot_params: robot 'fake-world'.chain: ")
    assert "'yes'" in text


def test_a_bad_compressor_value_on_an_axis_is_reported_on_the_axis():
    err = problem(spec(axes="compressor_params = [{ stride_samples = 5 }, { stride_samples = 0 }]"))
    assert err.key == "axes.compressor_params.stride_samples"
    assert "axes.compressor_params: compressor 'keep-every-k'.stride_samples: " in str(err)
    assert "got 0" in str(err) and "greater than or equal to 1" in str(err)


def test_a_bad_explorer_value_in_base_is_reported_on_base_even_when_the_variant_adds_to_the_table():
    err = problem(spec(base="explorer_params = { patience = -1 }", variant='explorer_params = { sampler = "fake" }'))
    assert err.key == "base.explorer_params.patience"
    assert "base.explorer_params: explorer 'fake'.patience: " in str(err) and "got -1" in str(err)
    # the variant that overrides it is fine; the one that inherits it fails: one problem, not one per cell
    assert "problems" not in str(err)


def test_an_unknown_explorer_parameter_lists_the_accepted_ones():
    err = problem(spec(variant="explorer_params = { patiense = 3 }"))
    assert err.key == "variants.v.explorer_params.patiense"
    assert "explorer 'fake'.patiense: unknown parameter" in str(err) and "patience" in str(err)


def test_a_bad_value_of_a_nested_sampler_is_reported_through_the_explorer():
    err = problem(spec(variant="explorer_params = { sampler_params = { temperature = 0 } }"))
    assert err.key == "variants.v.explorer_params.sampler.temperature"
    assert "c.toml: variants.v.explorer_params.sampler: sampler 'fake'.temperature: " in str(err)
    assert "got 0" in str(err)


def test_an_unknown_nested_sampler_is_reported_with_the_available_ones():
    err = problem(spec(variant='explorer_params = { sampler = "fak" }'))
    assert err.key == "variants.v.explorer_params.sampler"
    assert "unknown sampler 'fak'" in str(err) and "available: fake" in str(err)


def test_the_residual_stage_parameters_are_validated():
    err = problem(spec(tail='\n[residual]\nplugin = "fake"\nparams = { scale = -2.0 }\ntrain_variant = "w"\n'))
    assert err.key == "residual.params.scale"
    assert "residual.params: residual 'fake'.scale: " in str(err) and "got -2.0" in str(err)


def test_a_variant_residual_needs_an_existing_model_file(tmp_path):
    missing = tmp_path / "absent.json"
    err = problem(spec(variant=f'residual = "fake"\nresidual_path = "{missing}"'))
    assert err.key == "variants.v.residual_path"
    assert f"no such model file {str(missing)!r}" in str(err)
    err = problem(spec(variant='residual = "fake"'))
    assert err.key == "variants.v.residual" and "needs residual_path" in str(err)
    err = problem(spec(variant='residual = "nope"'))
    assert "variants.v.residual: unknown residual 'nope'; available: fake" in str(err)


def test_a_plugin_that_does_not_import_is_reported_where_it_is_named():
    err = problem(spec(variant='robot = "needs-a-missing-module"'))
    assert err.key == "variants.v.robot"
    assert "failed to import" in str(err) and "no_such_module_xyz" in str(err)


def test_every_problem_is_reported_at_once():
    err = problem(
        spec(
            base="compressor_params = { stride_samples = 0 }",
            variant='robot_params = { chain = 1 }\nexplorer_params = { behaviour = "explode" }',
        )
    )
    text = str(err)
    assert "c.toml: 3 problems" in text
    assert "variants.v.robot_params: robot 'fake-world'.chain" in text
    assert "base.compressor_params: compressor 'keep-every-k'.stride_samples" in text
    assert "variants.v.explorer_params: explorer 'fake'.behaviour" in text and "'explode'" in text


def test_only_the_axes_that_set_plugin_fields_are_walked(monkeypatch):
    from view_core.campaign.spec import CampaignSpec

    values = ", ".join(str(i / 1000) for i in range(300))
    s = spec(
        axes=f"noise_std_m = [{values}]\nobject_noise_std_m = [{values}]\n"
        "robot_params = [{ chain = true }, { chain = 2 }]",
        tail="\n[limits]\ntotal_trials = 1000000\n",
    )  # 2 x 300 x 300 x 2 cells; only robot_params changes a plugin
    calls = []
    original = CampaignSpec.config_dict
    monkeypatch.setattr(CampaignSpec, "config_dict", lambda self, v, c: calls.append(1) or original(self, v, c))
    err = problem(s)
    assert err.key == "axes.robot_params.chain" and "got 2" in str(err)
    assert len(calls) < 50  # a few per variant and robot_params value, not one per cell of the grid
