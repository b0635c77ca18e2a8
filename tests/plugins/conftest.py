"""Fixtures the plugin tests share."""

import pytest
from viewil_sim import PandaWorld


@pytest.fixture(scope="module")
def world():
    """A connected default ``PandaWorld``, one per test module (a module that needs another defines its own)."""
    w = PandaWorld()
    w.connect()
    yield w
    w.close()
