"""``viewil learn`` end to end in the simulated world: both arms from the command line, with their reward units."""

import json

from view_core.cli import main


def _learn(capsys, *args: str) -> dict:
    assert main(["learn", "--task", "pick", "--noise", "0.15", "--seed", "3", "--json", "--quiet", *args]) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_learn_defaults_to_viewil_and_runs_the_paper_arm_on_the_3d_reward(capsys):
    viewil = _learn(capsys)
    paper = _learn(capsys, "--explorer", "view", "--reward", "m")
    assert viewil["success"] and paper["success"]
    # measured 2026-12-24: viewil 2 rollouts (rollout 1 replays the prior grasping at the object probe, which
    # holds; rollout 2 is the corrected task); VIEW as published 15 (7 grasp)
    assert viewil["rollouts"] == 2 and viewil["grasp_rollouts"] == 1
    assert paper["rollouts"] > viewil["rollouts"] and paper["grasp_rollouts"] > 2
