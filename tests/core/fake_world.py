"""The analytic point-cup world, now part of the library (``view_core.testing.fake_world``); re-exported here so
the tests that import it from this directory keep working."""

from view_core.testing.fake_world import HOME, SLAB, TABLE_Z, FakeWorld, FakeWorldParams, down_camera

__all__ = ["HOME", "SLAB", "TABLE_Z", "FakeWorld", "FakeWorldParams", "down_camera"]
