"""A simulated Franka Panda, table and red cup in pybullet: viewil's ``pybullet-panda`` robot and demonstrator.

- ``PandaWorld`` (entry point ``viewil.robots: pybullet-panda``): connect / reset / execute / close, the fixed
  camera, ``sample_scene`` and scripted ``demonstrate`` for pick, push and move, ``time_bare_physics`` for the bench.
- ``SimConfig``: its keyword parameters, validated, with units in the names.
- ``ObjectState``: what ``PandaWorld.observe()`` reports about the cup.

Coordinates are the robot base frame with the table top at z = 0. ``viewil_sim.rollout`` documents how a plan is
executed, ``viewil_sim.demos`` how demonstrations are scripted and timed. Why each setting and constant is what it
is, with the measurements: the ``sim.*`` and ``demo.*`` entries of docs/decisions.md.
"""

from viewil_sim.config import TIME_STEP_S, SimConfig
from viewil_sim.stage import ObjectState
from viewil_sim.world import PandaWorld

__all__ = ["PandaWorld", "SimConfig", "ObjectState", "TIME_STEP_S"]
