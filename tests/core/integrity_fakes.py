"""Trial functions for the campaign integrity tests: results that cannot be stored, and a driver that is signalled.

Lives beside the tests (importable by module name, like ``campaign_fakes``), never in the library.
"""

from __future__ import annotations

import dataclasses
import os
import signal
from pathlib import Path
from typing import Any

from campaign_fakes import fake_trial

from view_core.config import LearnConfig
from view_core.learn import TrialResult

NAN_TRIAL = "integrity_fakes:nan_trial"
SIGNAL_TRIAL = "integrity_fakes:signal_trial"


def nan_trial(config: LearnConfig, seed: int, **kwargs: Any) -> TrialResult:
    """``fake_trial``, but a variant with ``explorer_params.nan`` reports a NaN score for its first rollout and one
    with ``explorer_params.huge`` a rollout count no SQLite integer holds.
    """
    result = fake_trial(config, seed, **kwargs)
    if config.explorer_params.get("nan"):
        log = list(result.log)
        log[0] = dataclasses.replace(log[0], score=float("nan"))
        result = dataclasses.replace(result, log=log)
    if config.explorer_params.get("huge"):
        result = dataclasses.replace(result, grasp_rollouts=2**70)
    return result


def signal_trial(config: LearnConfig, seed: int, **kwargs: Any) -> TrialResult:
    """``fake_trial``; the ``signal_after``-th call in this process (counted in ``marker_dir``) sends this process
    the signal named by ``signal`` (default SIGTERM), once.
    """
    params = config.explorer_params
    folder = Path(params["marker_dir"])
    calls = len(list(folder.glob("call-*")))
    (folder / f"call-{calls}").touch()
    if calls + 1 == int(params.get("signal_after", 3)) and not (folder / "signalled").exists():
        (folder / "signalled").touch()
        os.kill(os.getpid(), getattr(signal, str(params.get("signal", "SIGTERM"))))
    return fake_trial(config, seed, **kwargs)
