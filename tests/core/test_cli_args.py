"""``viewil learn`` / ``viewil bench`` arguments: a bad value is a one-line error naming the flag, exit status 2."""

import pytest

from view_core.cli import main


def usage_error(capsys, *argv: str) -> str:
    with pytest.raises(SystemExit) as info:
        main(list(argv))
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    return err


@pytest.mark.parametrize(
    ("flag", "value"),
    [
        ("--seed", "-5"),
        ("--seed", "1e3"),
        ("--seed", "1.0"),
        ("--seed", "true"),
        ("--seed", str(2**63)),
        ("--budget", "0"),
        ("--budget", "1e9"),
        ("--budget", "10000000"),
        ("--noise", "inf"),
        ("--noise", "nan"),
        ("--noise", "1e400"),
        ("--noise", "-0.1"),
        ("--noise", "100"),
        ("--noise", "0.1m"),
    ],
)
def test_learn_refuses_bad_numbers_naming_the_flag(capsys, flag, value):
    err = usage_error(capsys, "learn", "--task", "pick", flag, value)
    assert err.startswith(f"viewil learn: error: argument {flag}: expected ")
    assert "see viewil learn --help" in err


def test_learn_usage_errors_are_one_line_too(capsys):
    assert "--task" in usage_error(capsys, "learn")
    assert "invalid choice: 'pik'" in usage_error(capsys, "learn", "--task", "pik")


@pytest.mark.parametrize(
    ("flag", "value"),
    [("--rollouts", "0"), ("--rollouts", "30.5"), ("--trials", "-1"), ("--trials", "100001"), ("--seed", "-1")],
)
def test_bench_refuses_bad_numbers_naming_the_flag(capsys, flag, value):
    err = usage_error(capsys, "bench", flag, value)
    assert err.startswith(f"viewil bench: error: argument {flag}: expected ")


def test_an_empty_plugin_name_is_a_one_line_configuration_error(capsys):
    assert main(["learn", "--task", "pick", "--robot", "", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("viewil: invalid configuration: robot: ") and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(("flag", "field"), [("--run-dir", "run_dir"), ("--robot-config", "robot_config")])
def test_learn_refuses_a_robot_flag_the_robot_has_no_field_for(capsys, tmp_path, flag, field):
    # pybullet-panda stores no run and reads no config file: the error names the flag, not a robot parameter
    err = usage_error(capsys, "learn", "--task", "pick", flag, str(tmp_path / "x"))
    assert err.startswith(f"viewil learn: error: {flag}: robot 'pybullet-panda' takes no {field}"), err
    assert "ur10-zenoh" in err
    assert not (tmp_path / "x").exists()
