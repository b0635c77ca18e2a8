"""A robot over Eclipse Zenoh: a host beside the arm, and the ``ur10-zenoh`` robot plugin that talks to it.

- ``RobotHost`` (``viewil robot-host --config host.toml``): serves one robot under ``viewil/robots/<name>/`` with
  the queryables info, state, execute, home, reset and reset-done; checks every command against its ``Limits`` before
  anything moves; one command at a time; stops the arm when the commanding client vanishes or a plan runs past its
  time; ``stop`` stops a motion at once. Backends behind the ``Backend`` interface: ``SimBackend`` (any Robot plugin
  through the registry, ``pybullet-panda`` by default) and ``UrRtdeBackend`` (``ur_rtde_backend``: a UR arm and a
  Robotiq gripper and a RealSense camera; ur_rtde imported on connect, ``pip install 'viewil[ur]'``).
- Authentication and access (``config``, ``transport.access_control``): Zenoh user/password and mutual TLS on both
  sides; the host's ``[access]`` lets operators command and observers only read. ``python -m viewil_robot.certs DIR``
  writes a test CA, host and client certificates and passwords.
- Resumable runs (``runlog``): ``ZenohRobot(run_dir=..., resume=...)`` stores each executed rollout and, resumed,
  hands the stored ones back without moving the arm; an OS lock on the run directory refuses a second concurrent
  learner (``RunLockedError``). Ctrl-C during a command sends ``stop`` before it propagates.
- The camera (``realsense_camera``): an ``ur-rtde`` host's RealSense (``[camera]``; pyrealsense2 imported on open,
  ``pip install 'viewil[realsense]'``), or a recording played back in its place: aligned, hole-filled RGB-D views at
  the waypoints a plan asks for and a video of the execution, in the fields the sim backend fills.
- ``ZenohRobot`` (entry point ``viewil.robots: ur10-zenoh``): the ``view_core`` Robot that talks to a host.
- ``wire``: the versioned msgpack messages and their strict schemas; ``limits``: the safety limits;
  ``config``: ``HostConfig`` and ``ClientConfig`` from TOML; ``errors``: what goes wrong, by kind.

zenoh and msgpack come with ``pip install 'viewil[host]'``; nothing here imports torch, ray or pybullet.
"""

from viewil_robot.backend import Backend, BackendState, SimBackend, StopSignal
from viewil_robot.client import ZenohRobot, ZenohRobotParams
from viewil_robot.config import ClientConfig, HostConfig, ZenohSettings, load_client_config, load_host_config
from viewil_robot.errors import (
    CameraError,
    LimitError,
    MotionAbortedError,
    RemoteRobotError,
    RequestDeniedError,
    RequestRefusedError,
    RobotBusyError,
    RobotFaultError,
    RobotHostLostError,
    RobotHostUnreachableError,
    RobotRequestTimeoutError,
    RunLockedError,
    RunLogError,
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
    "RequestDeniedError",
    "RobotFaultError",
    "RunLogError",
    "RunLockedError",
    "CameraError",
]
