"""Host and client configuration: frozen pydantic models (``view_core.params.Params``: strict, finite, no unknown
keys), read from TOML files.

``ZenohSettings`` is the ``[zenoh]`` table both sides share: peer (default) or client mode, the endpoints to listen on
and connect to ("tcp/127.0.0.1:7447"; a router's address in client mode), multicast scouting (off by default, so a
host is only reached where its endpoints say) and the link lease: a peer that stops answering for ``lease_ms`` is
dropped, so a vanished or frozen client stops the arm within about that time.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field

from view_core.errors import ConfigError
from view_core.params import Params, parse_params
from viewil_robot.limits import Limits

__all__ = [
    "ZenohSettings",
    "SimBackendConfig",
    "ResetSettings",
    "HostConfig",
    "ClientConfig",
    "read_toml",
    "load_host_config",
    "load_client_config",
    "ID_PATTERN",
]

#: an id: what a robot, a client or a person is called (also part of zenoh key expressions)
ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"
#: a zenoh locator: protocol/address (tcp/127.0.0.1:7447, tcp/[::1]:7447, tls/host:7447, udp/..., quic/...)
ENDPOINT_PATTERN = r"^(tcp|udp|tls|quic|ws|unixsock-stream)/[^\s]{1,250}$"
Endpoint = Annotated[str, Field(pattern=ENDPOINT_PATTERN)]


class ZenohSettings(Params):
    """The zenoh session: ``mode``, ``listen`` / ``connect`` endpoints, ``multicast_scouting``, ``lease_ms``."""

    mode: Literal["peer", "client"] = Field("peer", description="peer-to-peer, or client of a zenoh router")
    listen: tuple[Endpoint, ...] = Field((), max_length=16, description="endpoints to listen on")
    connect: tuple[Endpoint, ...] = Field((), max_length=16, description="endpoints to connect to")
    multicast_scouting: bool = Field(False, description="find peers by UDP multicast (off: only the endpoints)")
    lease_ms: int = Field(1000, ge=100, le=60_000, description="a silent peer is dropped after this long")

    def zenoh_json(self) -> dict[str, str]:
        """The zenoh config keys and their JSON5 values (``zenoh.Config.insert_json5``)."""
        return {
            "mode": json.dumps(self.mode),
            "listen/endpoints": json.dumps(list(self.listen)),
            "connect/endpoints": json.dumps(list(self.connect)),
            "scouting/multicast/enabled": json.dumps(self.multicast_scouting),
            "transport/link/tx/lease": json.dumps(self.lease_ms),
        }


class SimBackendConfig(Params):
    """The ``sim`` backend: a Robot created through the registry by name, with its parameters.

    pace_real_time: hold each execution's reply until its simulated duration has passed on the clock, in 20 ms
    steps, so a client sees the timing of a real arm and a stop (client lost, time exceeded) lands mid-motion.
    """

    kind: Literal["sim"] = "sim"
    robot: str = Field("pybullet-panda", min_length=1, max_length=200, description="a registered robot plugin")
    robot_params: dict[str, Any] = Field(default_factory=dict, description="its parameters")
    pace_real_time: bool = Field(False, description="deliver results no faster than the simulated motion")


class ResetSettings(Params):
    """auto: the backend sets the scene itself (sim); person: the host homes the arm and waits for a person's
    ``reset-done`` (at most ``wait_s``).
    """

    mode: Literal["auto", "person"] = "auto"
    wait_s: float = Field(900.0, gt=0, le=86_400)


class HostConfig(Params):
    """``viewil robot-host --config host.toml``: the robot's ``name`` (key prefix ``viewil/robots/<name>``), the
    zenoh session, the backend, the limits, the reset mode.
    """

    name: str = Field(pattern=ID_PATTERN)
    zenoh: ZenohSettings = Field(default_factory=lambda: ZenohSettings(listen=("tcp/127.0.0.1:7447",)))
    backend: SimBackendConfig = Field(default_factory=SimBackendConfig)
    limits: Limits
    reset: ResetSettings = Field(default_factory=ResetSettings)


class ClientConfig(Params):
    """The ``ur10-zenoh`` client: which robot, how to reach it, how long to wait.

    connect_timeout_s: for the host's first answer in ``connect()``; request_timeout_s: state, info, home;
    execute_timeout_s: one plan's execution; reset_timeout_s: a reset (a person may take minutes).
    speed_mps / accel_mps2: asked of the host for every plan (None: the host's defaults).
    """

    robot_name: str = Field("sim", pattern=ID_PATTERN)
    zenoh: ZenohSettings = Field(default_factory=lambda: ZenohSettings(connect=("tcp/127.0.0.1:7447",)))
    connect_timeout_s: float = Field(10.0, gt=0, le=3600)
    request_timeout_s: float = Field(5.0, gt=0, le=3600)
    execute_timeout_s: float = Field(300.0, gt=0, le=86_400)
    reset_timeout_s: float = Field(900.0, gt=0, le=86_400)
    speed_mps: float | None = Field(None, gt=0)
    accel_mps2: float | None = Field(None, gt=0)


def read_toml(path: str | Path) -> dict[str, Any]:
    """The TOML file's table; ConfigError naming the file when it is missing or not TOML."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}", source=str(p)) from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}", source=str(p)) from exc


def load_host_config(path: str | Path) -> HostConfig:
    """The host config in ``path``; ConfigError naming the file and the field."""
    return parse_params(str(path), HostConfig, read_toml(path), source=str(path))


def load_client_config(path: str | Path | None, overrides: dict[str, Any] | None = None) -> ClientConfig:
    """The client config in ``path`` (None: the defaults) with ``overrides`` (top-level keys) applied."""
    values = read_toml(path) if path is not None else {}
    values.update(overrides or {})
    return parse_params(str(path) if path else "ClientConfig", ClientConfig, values, source=str(path) if path else None)
