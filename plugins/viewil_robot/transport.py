"""The zenoh side of the host and the client: sessions from ``ZenohSettings`` and the key expressions of one robot.

Under ``viewil/robots/<name>/``: one queryable per request kind (``info``, ``state``, ``execute``, ``home``,
``reset``, ``reset-done``), the host's liveliness token ``host`` and each client's ``clients/<client id>``.
"""

from __future__ import annotations

import zenoh

from viewil_robot.config import ZenohSettings

__all__ = ["KINDS", "open_session", "prefix", "key", "host_token", "client_token", "clients_glob"]

KINDS = ("info", "state", "execute", "home", "reset", "reset-done")


def prefix(name: str) -> str:
    return f"viewil/robots/{name}"


def key(name: str, kind: str) -> str:
    """The key expression of request ``kind`` on robot ``name``."""
    return f"{prefix(name)}/{kind}"


def host_token(name: str) -> str:
    return f"{prefix(name)}/host"


def client_token(name: str, client_id: str) -> str:
    return f"{prefix(name)}/clients/{client_id}"


def clients_glob(name: str) -> str:
    return f"{prefix(name)}/clients/*"


def open_session(settings: ZenohSettings) -> zenoh.Session:
    """A zenoh session configured by ``settings`` (everything else at zenoh's defaults)."""
    config = zenoh.Config()
    for k, value in settings.zenoh_json().items():
        config.insert_json5(k, value)
    return zenoh.open(config)
