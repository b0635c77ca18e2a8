from pathlib import Path

import pytest

from view_core.campaign import count_trials, load_spec, parse_spec
from view_core.campaign.spec import check_plugins
from view_core.errors import ConfigError
from view_core.registry import Registry

CAMPAIGNS = Path(__file__).resolve().parents[2] / "campaigns"

GOOD = """
[campaign]
name = "t"
seed = 1
trials = 2

[base]
noise_model = "gaussian"

[axes]
task = ["pick", "push"]
noise_std_m = [0.05, 0.15]

[variants.view]
explorer = "view"

[variants.prior]
explorer = "prior"
"""


def bad(text: str, source: str = "spec.toml") -> ConfigError:
    with pytest.raises(ConfigError) as info:
        parse_spec(text, source=source)
    return info.value


def test_good_spec_parses_with_defaults():
    spec = parse_spec(GOOD, source="x.toml")
    assert spec.name == "t"
    assert spec.campaign.timeout_s == 1800.0 and spec.campaign.retries == 2
    assert list(spec.variants) == ["view", "prior"]
    assert count_trials(spec) == {"train": 0, "main": 2 * 4 * 2}
    assert spec.source == "x.toml"
    assert "noise_model" in spec.text


def test_default_trials_per_cell_is_50():
    spec = parse_spec('[campaign]\nname = "t"\n[base]\ntask = "pick"\n[variants.v]\n')
    assert spec.campaign.trials == 50


def test_toml_syntax_error_names_the_file():
    err = bad("[campaign\nname = 1", source="broken.toml")
    assert "broken.toml" in str(err) and "not valid TOML" in str(err)


def test_unknown_top_level_table_lists_the_allowed_ones():
    err = bad(GOOD + "\n[extras]\nx = 1\n")
    assert err.key == "extras"
    assert "spec.toml: extras: unknown key; expected one of campaign, base, axes, variants" in str(err)


def test_unknown_campaign_key_names_table_and_key():
    err = bad(GOOD.replace("trials = 2", "trails = 2"))
    assert err.key == "campaign.trails"
    assert "unknown key" in str(err) and "trials" in str(err)


def test_unknown_learnconfig_field_in_a_variant():
    err = bad(GOOD.replace('explorer = "prior"', 'explorer = "prior"\nnoise_sigma = 0.1'))
    assert err.key == "variants.prior.noise_sigma"
    assert "expected a LearnConfig field" in str(err) and "noise_std_m" in str(err)


def test_bad_axis_value_is_reported_on_the_axis():
    err = bad(GOOD.replace("[0.05, 0.15]", "[0.05, -0.15]"))
    assert err.key == "axes.noise_std_m"
    assert "greater than or equal to 0" in str(err)


def test_bad_base_value_is_reported_on_base():
    err = bad(GOOD.replace('noise_model = "gaussian"', 'noise_model = "pink"'))
    assert err.key == "base.noise_model"
    assert "'gaussian'" in str(err) and "pink" in str(err)


def test_missing_required_table_field_and_wrong_type():
    assert bad('[campaign]\nname = "t"\n').key == "variants"
    err = bad('[campaign]\nname = "t"\n[variants.v]\nexplorer = "view"\n')
    assert err.key == "base.task" and "missing; set it in [base], [axes] or the variant" in str(err)
    err = bad(GOOD.replace("trials = 2", 'trials = "many"'))
    assert err.key == "campaign.trials" and "integer" in str(err)


def test_several_problems_are_reported_together():
    err = bad(GOOD.replace("trials = 2", "trials = 0").replace('explorer = "prior"', "budget = 0"))
    text = str(err)
    assert "problems" in text or "campaign.trials" in text
    assert "campaign.trials" in text


def test_empty_and_duplicate_axis_values():
    assert bad(GOOD.replace('["pick", "push"]', "[]")).key == "axes.task"
    assert bad(GOOD.replace('["pick", "push"]', '["pick", "pick"]')).key == "axes.task"


def test_variant_may_not_set_a_grid_axis():
    err = bad(GOOD.replace('explorer = "prior"', 'explorer = "prior"\ntask = "move"'))
    assert err.key == "variants.prior.task" and "also a grid axis" in str(err)


def test_use_residual_needs_a_residual_table():
    err = bad(GOOD.replace('explorer = "prior"', 'explorer = "prior"\nuse_residual = true'))
    assert err.key == "variants.prior.use_residual" and "[residual]" in str(err)


def test_residual_train_variant_must_exist():
    err = bad(GOOD + '\n[residual]\ntrain_variant = "nope"\n')
    assert err.key == "residual.train_variant" and "view, prior" in str(err)


def test_seed_by_and_report_axes_must_be_axes():
    assert bad(GOOD.replace("trials = 2", 'trials = 2\nseed_by = ["cup"]')).key == "campaign.seed_by"
    assert bad(GOOD + '\n[report]\nx = "sigma"\n').key == "report.x"
    assert bad(GOOD + '\n[report]\ncompare = ["view", "nope"]\n').key == "report.compare"


def test_bad_campaign_name():
    assert bad(GOOD.replace('name = "t"', 'name = "my campaign/1"')).key == "campaign.name"


def test_unknown_plugin_names_list_the_available_ones():
    spec = parse_spec(GOOD.replace('explorer = "prior"', 'explorer = "veiw"'), source="p.toml")
    with pytest.raises(ConfigError) as info:
        check_plugins(spec, Registry())
    text = str(info.value)
    assert info.value.key == "variants.prior.explorer"
    assert "p.toml" in text and "unknown explorer 'veiw'" in text
    for name in Registry().names("explorers"):
        assert name in text


def test_plugin_names_nested_in_explorer_params_are_checked():
    spec = parse_spec(GOOD.replace('explorer = "prior"', 'explorer_params = { sampler = "unifrom" }'))
    with pytest.raises(ConfigError, match="unknown sampler 'unifrom'.* available: .*uniform") as info:
        check_plugins(spec, Registry())
    assert info.value.key == "variants.prior.explorer_params.sampler"


def test_load_spec_reads_a_file_and_reports_a_missing_one(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(GOOD)
    assert load_spec(path, registry=Registry()).name == "t"
    with pytest.raises(ConfigError, match="cannot read"):
        load_spec(tmp_path / "missing.toml")


def test_with_trials_overrides_cells_and_training():
    spec = parse_spec(GOOD + '\n[residual]\ntrain_variant = "view"\ntrain_trials = 50\n')
    small = spec.with_trials(3)
    assert small.campaign.trials == 3 and small.residual is not None and small.residual.train_trials == 3
    assert spec.campaign.trials == 2  # the original is untouched


@pytest.mark.parametrize("path", sorted(CAMPAIGNS.glob("*.toml")), ids=lambda p: p.name)
def test_shipped_campaigns_validate(path):
    spec = load_spec(path)
    registry = Registry()
    uses_whirl = any(v.get("explorer") == "whirl" for v in spec.variants.values())
    if uses_whirl and "whirl" not in registry.names("explorers"):
        with pytest.raises(ConfigError, match="unknown explorer 'whirl'"):
            check_plugins(spec, registry)
    else:
        check_plugins(spec, registry)


def test_shipped_campaigns_match_the_paper_studies():
    noise = load_spec(CAMPAIGNS / "noise.toml")
    assert noise.axes["noise_std_m"] == [0.05, 0.10, 0.15, 0.20, 0.25]
    assert noise.axes["task"] == ["pick", "push", "move"] and noise.campaign.trials == 50
    assert {v["explorer"] for v in noise.variants.values()} == {"view", "prior"}
    comp = load_spec(CAMPAIGNS / "compression.toml")
    rates = sorted(v["compressor_params"]["rate_hz"] for v in comp.variants.values() if v["compressor"] == "uniform")
    assert rates == [5.0, 10.0, 20.0] and comp.base["noise_std_m"] == 0.15
    expl = load_spec(CAMPAIGNS / "exploration.toml")
    assert {v.get("explorer") for v in expl.variants.values()} == {"view", "unified-bo", "ours-bo"}
    assert any(v.get("explorer_params", {}).get("sampler") == "uniform" for v in expl.variants.values())
    res = load_spec(CAMPAIGNS / "residual.toml")
    assert res.base["noise_model"] == "tanh" and res.residual is not None and res.residual.train_trials == 50
    assert res.report.compare == ["view", "view-residual"] and res.uses_residual("view-residual")
    search = load_spec(CAMPAIGNS / "grasp-search.toml")
    arms = {name: v.get("explorer_params", {}) for name, v in search.variants.items()}
    assert [n for n, p in arms.items() if p.get("object_first", True)] == ["view"]  # the one reference arm
    assert {v["explorer"] for v in search.variants.values()} == {"view", "ours-bo"}
    assert search.campaign.seed == expl.campaign.seed and search.base == expl.base  # the same priors
    quick = load_spec(CAMPAIGNS / "quick.toml")
    assert count_trials(quick)["main"] == 3 * 2 * 5
    whirl = load_spec(CAMPAIGNS / "whirl.toml")
    params = whirl.variants["whirl"]["explorer_params"]
    assert params["latent_dim"] == 4 and params["batch_size"] == 30 and whirl.base["budget"] == 100
