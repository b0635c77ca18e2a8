"""A robot over Eclipse Zenoh: a host beside the arm, and the ``ur10-zenoh`` robot plugin that talks to it.

- ``RobotHost`` (``viewil robot-host --config host.toml``): serves one robot under ``viewil/robots/<name>/`` with
  the queryables info, state, execute, home, reset and reset-done; checks every command against its ``Limits`` before
  anything moves; one command at a time; stops the arm when the commanding client vanishes or a plan runs past its
  time. Backends: ``SimBackend`` (any Robot plugin through the registry, ``pybullet-panda`` by default) behind the
  ``Backend`` interface.
- ``ZenohRobot`` (entry point ``viewil.robots: ur10-zenoh``): the ``view_core`` Robot that talks to a host.
- ``wire``: the versioned msgpack messages and their strict schemas; ``limits``: the safety limits;
  ``config``: ``HostConfig`` and ``ClientConfig`` from TOML; ``errors``: what goes wrong, by kind.

zenoh and msgpack come with ``pip install 'viewil[host]'``; nothing here imports torch, ray or pybullet.
"""

from viewil_robot.backend import Backend, BackendState, SimBackend, StopSignal
from viewil_robot.client import ZenohRobot, ZenohRobotParams
from viewil_robot.config import ClientConfig, HostConfig, ZenohSettings, load_client_config, load_host_config
from viewil_robot.errors import (
    LimitError,
    MotionAbortedError,
    RemoteRobotError,
    RequestRefusedError,
    RobotBusyError,
    RobotHostLostError,
    RobotHostUnreachableError,
    RobotRequestTimeoutError,
    WireError,
)
from viewil_robot.host import RobotHost
from viewil_robot.limits import Limits, Zone, check_plan

__all__ = [
    "RobotHost",
    "ZenohRobot",
    "ZenohRobotParams",
    "Backend",
    "BackendState",
    "SimBackend",
    "StopSignal",
    "HostConfig",
    "ClientConfig",
    "ZenohSettings",
    "load_host_config",
    "load_client_config",
    "Limits",
    "Zone",
    "check_plan",
    "WireError",
    "LimitError",
    "RemoteRobotError",
    "RequestRefusedError",
    "RobotBusyError",
    "MotionAbortedError",
    "RobotHostUnreachableError",
    "RobotHostLostError",
    "RobotRequestTimeoutError",
]
