"""The zenoh side of the host and the client: sessions from ``ZenohSettings`` and the key expressions of one robot.

Under ``viewil/robots/<name>/``: one queryable per request kind (``info``, ``state``, ``execute``, ``home``,
``reset``, ``reset-done``, ``stop``), the host's liveliness token ``host`` and each client's ``clients/<client id>``.

``access_control`` turns a host's ``[access]`` table into Zenoh's ``access_control`` config (default deny): the
observers' subject may query ``info`` and ``state`` (and see the host's token); the operators' subject may also
query the commands and hold client tokens. The host does not even declare the command queryables towards an observer
(``declare_queryable`` egress is denied), so an observer's command finds no queryable and ends at once with no
answer; its query would be dropped on arrival (``query`` ingress) anyway.
"""

from __future__ import annotations

import json
from typing import Any

import zenoh

from viewil_robot.config import AccessSettings, ZenohSettings, check_files

__all__ = [
    "KINDS",
    "READ_KINDS",
    "COMMAND_KINDS",
    "open_session",
    "prefix",
    "key",
    "host_token",
    "client_token",
    "clients_glob",
    "access_control",
]

KINDS = ("info", "state", "execute", "home", "reset", "reset-done", "stop")
#: what an observer may ask
READ_KINDS = ("info", "state")
#: what only an operator may ask
COMMAND_KINDS = tuple(k for k in KINDS if k not in READ_KINDS)
_LIVELINESS = ["liveliness_token", "declare_liveliness_subscriber", "liveliness_query", "reply"]
_QUERIES = ["query", "reply", "declare_queryable"]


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


def access_control(name: str, access: AccessSettings, settings: ZenohSettings) -> dict[str, Any]:
    """Zenoh's ``access_control`` table for robot ``name``: identities matched by certificate common name when
    ``settings`` has mutual TLS, by user name when it has a user/password dictionary (both: both must match).
    """
    by_cert = settings.tls is not None and settings.tls.enable_mtls
    by_user = settings.auth is not None and settings.auth.dictionary_file is not None
    both = ["ingress", "egress"]
    rules = [
        {"id": "read", "permission": "allow", "flows": both, "messages": _QUERIES,
         "key_exprs": [key(name, k) for k in READ_KINDS]},
        {"id": "host-liveliness", "permission": "allow", "flows": both, "messages": _LIVELINESS,
         "key_exprs": [host_token(name)]},
        {"id": "command", "permission": "allow", "flows": both, "messages": _QUERIES,
         "key_exprs": [key(name, k) for k in COMMAND_KINDS]},
        {"id": "client-liveliness", "permission": "allow", "flows": both, "messages": _LIVELINESS,
         "key_exprs": [clients_glob(name)]},
    ]  # fmt: skip
    subjects, policies = [], []
    for role, ids, allowed in (
        ("operators", access.operators, ["read", "host-liveliness", "command", "client-liveliness"]),
        ("observers", access.observers, ["read", "host-liveliness"]),
    ):
        if not ids:  # a subject with no attribute would match every peer
            continue
        subject: dict[str, Any] = {"id": role}
        if by_cert:
            subject["cert_common_names"] = list(ids)
        if by_user:
            subject["usernames"] = list(ids)
        subjects.append(subject)
        policies.append({"id": role, "rules": allowed, "subjects": [role]})
    return {
        "enabled": access.enabled,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def open_session(settings: ZenohSettings, *, acl: dict[str, Any] | None = None) -> zenoh.Session:
    """A zenoh session configured by ``settings`` and, on a host, the ``access_control`` table ``acl``
    (everything else at zenoh's defaults); ConfigError first when a credential file is missing.
    """
    check_files(settings)
    config = zenoh.Config()
    for k, value in settings.zenoh_json().items():
        config.insert_json5(k, value)
    if acl is not None:
        config.insert_json5("access_control", json.dumps(acl))
    return zenoh.open(config)
