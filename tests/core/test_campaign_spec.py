from pathlib import Path

import pytest
from viewil_explore.params import VIEWIL_DEPARTURES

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
    def arms(spec):
        return {
            name: (
                v.get("explorer", spec.base.get("explorer")),
                v.get("reward_unit", spec.base.get("reward_unit", "px")),
            )
            for name, v in spec.variants.items()
        }

    noise = load_spec(CAMPAIGNS / "noise.toml")
    assert noise.axes["noise_std_m"] == [0.05, 0.10, 0.15, 0.20, 0.25]
    assert noise.axes["task"] == ["pick", "push", "move"] and noise.campaign.trials == 50
    # the paper arm on the 3-D simulation reward, viewil on its pixel reward
    assert arms(noise) == {"view": ("view", "m"), "viewil": ("viewil", "px"), "prior": ("prior", "m")}
    comp = load_spec(CAMPAIGNS / "compression.toml")
    for arm, unit in (("view", "m"), ("viewil", "px")):
        rates = sorted(
            v["compressor_params"]["rate_hz"]
            for name, v in comp.variants.items()
            if v["compressor"] == "uniform" and name.endswith(f"-{arm}")
        )
        assert rates == [5.0, 10.0, 20.0] and arms(comp)[f"squishe-{arm}"] == (arm, unit)
    assert comp.base["noise_std_m"] == 0.15
    expl = load_spec(CAMPAIGNS / "exploration.toml")
    assert {e for e, _ in arms(expl).values()} == {"view", "viewil", "unified-bo", "ours-bo"}
    assert {u for name, (e, u) in arms(expl).items() if e != "viewil"} == {"m"}  # baselines on the paper arm's reward
    assert expl.variants["uniform-sampler"]["explorer_params"] == {"sampler": "uniform"}
    res = load_spec(CAMPAIGNS / "residual.toml")
    assert res.base["noise_model"] == "tanh" and res.residual is not None and res.residual.train_trials == 50
    assert res.report.compare == ["view", "view-residual"] and res.uses_residual("view-residual")
    assert res.residual.params == {"lr": 0.1} and res.base["explorer"] == "view"  # the paper appendix's rate
    res_v = load_spec(CAMPAIGNS / "residual-viewil.toml")
    assert res_v.base["explorer"] == "viewil" and res_v.campaign.seed == res.campaign.seed  # the same cup positions
    for study in (noise, comp, expl, res):  # the paper's simulations knew the object's track; viewil's camera does not
        bias = {
            name: v.get("object_noise_std_m", study.base.get("object_noise_std_m"))
            for name, v in study.variants.items()
        }
        assert bias == {name: 0.01 if e == "viewil" else 0.0 for name, (e, _) in arms(study).items()}, (
            study.campaign.name
        )
    dep = load_spec(CAMPAIGNS / "departures.toml")
    assert dep.axes["noise_std_m"] == [0.15, 0.25] and dep.campaign.trials == 50
    switched = {k for v in dep.variants.values() for k in v.get("explorer_params", {})}
    assert switched == set(VIEWIL_DEPARTURES)  # every departure has its own arm
    assert arms(dep)["viewil"] == ("viewil", "px") and arms(dep)["view"] == ("view", "m")
    probes = dep.variants["object-first-probes"]["explorer_params"]  # the probes need the probe they lie around
    assert probes["object_first"] is True
    assert all(tuple(probes[k]) == VIEWIL_DEPARTURES[k] for k in ("probe_steps_m", "probe_side_steps_m"))
    obj = load_spec(CAMPAIGNS / "object-noise.toml")
    assert {0.01, 0.02, 0.03, 0.05} <= set(obj.axes["object_noise_std_m"]) and set(arms(obj)) == {"view", "viewil"}
    quick = load_spec(CAMPAIGNS / "quick.toml")
    assert count_trials(quick)["main"] == 3 * 2 * 5 and quick.base["explorer"] == "viewil"
    whirl = load_spec(CAMPAIGNS / "whirl.toml")
    params = whirl.variants["whirl"]["explorer_params"]
    assert params["latent_dim"] == 4 and params["batch_size"] == 30 and whirl.base["budget"] == 100


# strict, finite, bounded values ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("old", "new", "key", "says"),
    [
        ("trials = 2", 'trials = "5"', "campaign.trials", "valid integer"),
        ("trials = 2", "trials = 1e9", "campaign.trials", "valid integer"),
        ("trials = 2", "trials = true", "campaign.trials", "valid integer"),
        ("trials = 2", "trials = 2000000", "campaign.trials", "less than or equal to 1000000"),
        ("trials = 2", "trials = 2\ntimeout_s = inf", "campaign.timeout_s", "finite number"),
        ("trials = 2", "trials = 2\ntimeout_s = nan", "campaign.timeout_s", "finite number"),
        ("trials = 2", "trials = 2\ntimeout_s = true", "campaign.timeout_s", "valid number"),
        ("trials = 2", "trials = 2\nretries = -1", "campaign.retries", "greater than or equal to 0"),
        ("seed = 1", f"seed = {2**63}", "campaign.seed", "less than or equal to 9223372036854775807"),
        ("seed = 1", "seed = -1", "campaign.seed", "greater than or equal to 0"),
        ("seed = 1", "seed = 1.0", "campaign.seed", "valid integer"),
        ("[0.05, 0.15]", "[true]", "axes.noise_std_m", "valid number"),
        ("[0.05, 0.15]", "[0.05, inf]", "axes.noise_std_m", "finite number"),
        ("[0.05, 0.15]", "[0.05, nan]", "axes.noise_std_m", "finite number"),
        ("[0.05, 0.15]", '[0.05, "0.1"]', "axes.noise_std_m", "valid number"),
        ('noise_model = "gaussian"', "noise_model = true", "base.noise_model", "'gaussian'"),
        ('noise_model = "gaussian"', "budget = 10.0", "base.budget", "valid integer"),
        ('noise_model = "gaussian"', "budget = 10000000", "base.budget", "less than or equal to 1000000"),
        ('explorer = "view"', 'explorer = ""', "variants.view.explorer", "at least 1 character"),
        ('explorer = "view"', "explorer = 3", "variants.view.explorer", "valid string"),
        ('explorer = "view"', 'explorer = "view"\nlabel = 3', "variants.view.label", "expected a string"),
        ('explorer = "view"', 'explorer = "view"\nlabel = ""', "variants.view.label", "expected a string"),
        ('name = "t"', 'name = "t\\n"', "campaign.name", "expected a slug"),
        ('name = "t"', f'name = "{"x" * 65}"', "campaign.name", "at most 64 characters"),
        ('name = "t"', 'name = "../../x"', "campaign.name", "expected a slug"),
        ('name = "t"', "name = 1", "campaign.name", "valid string"),
        ('task = ["pick", "push"]', 'task = ["pick", 1979-05-27]', "axes.task[1]", "date or time"),
    ],
)
def test_wrong_type_sign_size_or_finiteness_is_refused_naming_the_field(old, new, key, says):
    assert old in GOOD
    err = bad(GOOD.replace(old, new, 1))
    assert err.key == key, str(err)
    assert says in str(err)


def test_dates_are_refused_inside_plugin_tables_too():
    err = bad(GOOD.replace('explorer = "prior"', "explorer_params = { at = 2024-01-01T10:00:00 }"))
    assert err.key == "variants.prior.explorer_params.at" and "date or time" in str(err)


def test_deeply_nested_values_are_refused_without_a_traceback():
    deep = "[" * 20 + "]" * 20
    assert "nested more than 16" in str(bad(GOOD.replace("[0.05, 0.15]", deep)))
    very_deep = "[" * 5000 + "]" * 5000
    assert "nested too deeply" in str(bad(GOOD.replace("[0.05, 0.15]", very_deep)))


def test_a_huge_value_is_named_in_a_short_message():
    err = bad(GOOD.replace("trials = 2", f'trials = "{"9" * 100_000}"'))
    assert err.key == "campaign.trials" and len(str(err)) < 300


def test_seed_by_and_compare_need_distinct_names():
    assert bad(GOOD.replace("trials = 2", 'trials = 2\nseed_by = ["task", "task"]')).key == "campaign.seed_by"
    err = bad(GOOD + '\n[report]\ncompare = ["view", "view"]\n')
    assert err.key == "report.compare" and "two different variants" in str(err)


# limits ---------------------------------------------------------------------------------------------------------------
def test_values_over_the_default_limits_say_how_to_raise_them():
    err = bad(GOOD.replace("trials = 2", "trials = 5000"))
    assert err.key == "campaign.trials" and "over the limit of 1000" in str(err)
    assert "[limits] trials = 5000" in str(err)
    err = bad(GOOD.replace('noise_model = "gaussian"', "budget = 5000"))
    assert err.key == "base.budget" and "[limits] budget = 5000" in str(err)
    err = bad(GOOD.replace("trials = 2", "trials = 2\ntimeout_s = 100000"))
    assert err.key == "campaign.timeout_s" and "[limits] timeout_s = 100000" in str(err)
    err = bad(GOOD.replace("trials = 2", "trials = 2\nretries = 50"))
    assert err.key == "campaign.retries" and "[limits] retries = 50" in str(err)


def test_a_limit_can_be_raised_deliberately_up_to_its_ceiling():
    spec = parse_spec(
        GOOD.replace("trials = 2", "trials = 5000\ntimeout_s = 100000").replace(
            'noise_model = "gaussian"', "budget = 5000"
        )
        + "\n[limits]\ntrials = 5000\ntotal_trials = 200000\nbudget = 5000\ntimeout_s = 100000\n"
    )
    assert spec.campaign.trials == 5000 and spec.campaign.timeout_s == 100000.0
    err = bad(GOOD + "\n[limits]\ntrials = 2000000\n")
    assert err.key == "limits.trials" and "less than or equal to 1000000" in str(err)
    err = bad(GOOD + "\n[limits]\ntotal = 5\n")
    assert err.key == "limits.total" and "unknown key; expected one of trials, total_trials" in str(err)


def test_a_grid_over_the_total_limit_is_refused_by_its_count_at_once():
    axes = "\n".join(f"object_noise_std_m = [{', '.join(str(i / 1000) for i in range(1000))}]" for _ in range(1))
    text = GOOD.replace("trials = 2", "trials = 1000").replace("noise_std_m = [0.05, 0.15]", axes)
    text = text.replace('task = ["pick", "push"]', f"noise_std_m = [{', '.join(str(i / 1000) for i in range(1000))}]")
    text = text.replace('noise_model = "gaussian"', 'task = "pick"')
    err = bad(text)  # 1000 x 1000 x 1000 cells x 2 variants: counted, never built
    assert err.key == "campaign.trials"
    assert "2,000,000,000 trials (1000 per cell x 1,000,000 cells x 2 variants)" in str(err)
    assert "[limits] total_trials = 2000000000" in str(err)


def test_limits_change_neither_the_digest_nor_the_stored_form_of_a_spec():
    plain = parse_spec(GOOD)
    assert "limits" not in plain.to_json()
    raised = parse_spec(GOOD + "\n[limits]\ntrials = 3000\n")
    assert raised.digest() == plain.digest()
    assert raised.to_json()["limits"]["trials"] == 3000
    # the report reloads a stored spec with model_validate: the limits come back with it
    assert type(raised).model_validate(raised.to_json()).limits.trials == 3000
    assert type(plain).model_validate(plain.to_json()).to_json() == plain.to_json()


def test_with_trials_is_checked_against_the_limits():
    spec = parse_spec(GOOD)
    for trials in (0, -1, True, 2.0, 1001):
        with pytest.raises(ConfigError, match="trials per cell: expected an int in"):
            spec.with_trials(trials)
    wide = parse_spec(GOOD + "\n[limits]\ntrials = 100000\n")
    with pytest.raises(ConfigError, match=r"800,000 trials .*\[limits\] total_trials = 800000"):
        wide.with_trials(100_000)
    assert wide.with_trials(1000).campaign.trials == 1000


# spec files -----------------------------------------------------------------------------------------------------------
def test_a_non_utf8_spec_file_is_a_config_error_naming_the_file(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(GOOD.replace('name = "t"', 'name = "caf\xe9"').encode("latin-1"))
    with pytest.raises(ConfigError) as info:
        load_spec(path)
    assert str(info.value).startswith(f"{path}: not a campaign spec: not UTF-8 text (byte 0xe9 at offset ")
    assert info.value.source == str(path)


def test_an_unreadable_spec_is_a_config_error_naming_the_file(tmp_path):
    with pytest.raises(ConfigError, match=f"{tmp_path}: cannot read the campaign spec: Is a directory"):
        load_spec(tmp_path)
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * (16 * 2**20 + 1))
    with pytest.raises(ConfigError, match="larger than 16 MiB"):
        load_spec(big)


def test_each_axis_value_is_validated_as_its_field_without_walking_the_grid(monkeypatch):
    from view_core.campaign.spec import CampaignSpec

    values = ", ".join(str(i / 1000) for i in range(300))
    text = GOOD.replace("[0.05, 0.15]", f"[{values}]").replace(
        'task = ["pick", "push"]', f'task = ["pick", "push"]\nobject_noise_std_m = [{values}, 11.0]'
    )
    calls = []
    original = CampaignSpec.config_dict
    monkeypatch.setattr(CampaignSpec, "config_dict", lambda self, v, c: calls.append(1) or original(self, v, c))
    err = bad(text + "\n[limits]\ntotal_trials = 1000000\n")  # 2 x 300 x 301 cells x 2 variants x 2 trials
    assert err.key == "axes.object_noise_std_m" and "less than or equal to 10" in str(err) and "11.0" in str(err)
    assert len(calls) <= 2 * (1 + 1 + 299 + 300)  # per variant: the first cell and each other value once


def test_base_may_not_set_a_grid_axis_that_always_overrides_it():
    err = bad(GOOD.replace('noise_model = "gaussian"', 'noise_model = "gaussian"\ntask = 5'))
    assert err.key == "base.task" and "also a grid axis" in str(err)
