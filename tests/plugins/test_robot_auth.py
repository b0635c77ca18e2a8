"""Authentication and access control over real zenoh on loopback: mutual TLS and user/password, each alone and both
together, with the host's ``[access]`` policy (operator commands, observer reads).

Every host's backend records the commands it is given, so "nothing moved" is checked where it matters: the backend
never saw the plan. Credentials come from ``viewil_robot.certs`` (a second, unrelated CA for the wrong-CA case).
Unreachable cases use a 2 s connect timeout; each time bound below says what it bounds.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from viewil_robot import RobotHost, SimBackend, ZenohRobot, load_host_config
from viewil_robot.certs import write_credentials
from viewil_robot.config import AccessSettings, HostConfig, TlsSettings, UserPasswordSettings, ZenohSettings
from viewil_robot.errors import RequestDeniedError, RobotHostUnreachableError
from viewil_robot.transport import access_control

from view_core.errors import ConfigError
from view_core.model import Plan, RolloutResult

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "robot" / "host-sim.toml"
PLAN = Plan(positions_m=np.array([[0.45, 0.0, 0.3]]), gripper=np.zeros(1), index=np.arange(1))
#: an unreachable host is reported after the client's connect timeout; this is that timeout
UNREACHABLE_S = 2.0


class RecordingSim(SimBackend):
    """The sim backend, recording every command it is given (what would have moved an arm)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.commands: list[str] = []

    def execute(self, plan: Plan, **kwargs: Any) -> RolloutResult:
        self.commands.append("execute")
        return super().execute(plan, **kwargs)

    def home(self) -> None:
        self.commands.append("home")
        super().home()

    def reset(self, **kwargs: Any) -> None:
        self.commands.append("reset")
        super().reset(**kwargs)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def creds(tmp_path_factory) -> Path:
    return write_credentials(tmp_path_factory.mktemp("creds"))["ca.pem"].parent


@pytest.fixture(scope="module")
def other_ca(tmp_path_factory) -> Path:
    return write_credentials(tmp_path_factory.mktemp("other"), ca_name="another CA")["ca.pem"].parent


def _host(zenoh: ZenohSettings, access: AccessSettings) -> tuple[RobotHost, RecordingSim]:
    base = load_host_config(EXAMPLE)
    config = HostConfig.model_validate({**base.model_dump(), "zenoh": zenoh.model_dump(), "access": access})
    backend = RecordingSim(config.backend)
    return RobotHost(config, backend=backend), backend


ACCESS = AccessSettings(operators=("operator",), observers=("observer",))


@pytest.fixture(scope="module")
def tls_host(creds) -> Iterator[tuple[RobotHost, RecordingSim, int]]:
    port = free_port()
    tls = TlsSettings(
        root_ca_certificate=str(creds / "ca.pem"),
        listen_certificate=str(creds / "host.pem"),
        listen_private_key=str(creds / "host-key.pem"),
    )
    host, backend = _host(ZenohSettings(listen=(f"tls/127.0.0.1:{port}",), tls=tls), ACCESS)
    with host:
        yield host, backend, port


@pytest.fixture(scope="module")
def pw_host(creds) -> Iterator[tuple[RobotHost, RecordingSim, int]]:
    port = free_port()
    auth = UserPasswordSettings(dictionary_file=str(creds / "credentials.txt"))
    host, backend = _host(ZenohSettings(listen=(f"tcp/127.0.0.1:{port}",), auth=auth), ACCESS)
    with host:
        yield host, backend, port


def tls_client(tmp_path: Path, port: int, ca: Path, cert: tuple[Path, str] | None, **over: Any) -> ZenohRobot:
    lines = [
        'robot_name = "sim"',
        f"connect_timeout_s = {UNREACHABLE_S}",
        "[zenoh]",
        f'connect = ["tls/127.0.0.1:{port}"]',
    ]
    lines += ["[zenoh.tls]", f'root_ca_certificate = "{ca / "ca.pem"}"']
    if cert is None:
        lines.append("enable_mtls = false")
    else:
        folder, who = cert
        lines += [
            f'connect_certificate = "{folder / f"{who}.pem"}"',
            f'connect_private_key = "{folder / f"{who}-key.pem"}"',
        ]
    path = tmp_path / f"client-{time.monotonic_ns()}.toml"
    path.write_text("\n".join(lines) + "\n")
    return ZenohRobot(robot_config=str(path), **over)


def pw_client(tmp_path: Path, port: int, user: str | None, password: str | None) -> ZenohRobot:
    lines = [
        'robot_name = "sim"',
        f"connect_timeout_s = {UNREACHABLE_S}",
        "[zenoh]",
        f'connect = ["tcp/127.0.0.1:{port}"]',
    ]
    if user is not None:
        lines += ["[zenoh.auth]", f'user = "{user}"', f'password = "{password}"']
    path = tmp_path / f"client-{time.monotonic_ns()}.toml"
    path.write_text("\n".join(lines) + "\n")
    return ZenohRobot(robot_config=str(path))


def password(creds: Path, who: str) -> str:
    return (creds / f"{who}.password").read_text().strip()


def assert_unreachable(robot: ZenohRobot) -> None:
    t0 = time.monotonic()
    with pytest.raises(RobotHostUnreachableError, match="credentials"):
        robot.connect()
    # the connect timeout plus a probe's worth of slack on a shared machine
    assert time.monotonic() - t0 < UNREACHABLE_S + 3.0
    robot.close()


def assert_observer_denied(robot: ZenohRobot, backend: RecordingSim) -> None:
    before = list(backend.commands)
    with robot:
        assert robot.state().busy is False  # observers read state
        assert robot.workspace.lower.shape == (3,)  # and info
        for command in (lambda: robot.execute(PLAN), robot.home, lambda: robot.reset(seed=0)):
            t0 = time.monotonic()
            with pytest.raises(RequestDeniedError, match="operators"):
                command()
            assert time.monotonic() - t0 < 1.0  # refused at once, not after the execute timeout
    assert backend.commands == before  # the backend never saw a command


# mutual TLS ---
def test_tls_operator_commands_the_arm(tls_host, creds, tmp_path):
    _, backend, port = tls_host
    before = len(backend.commands)
    with tls_client(tmp_path, port, creds, (creds, "operator")) as robot:
        robot.reset(seed=0)
        result = robot.execute(PLAN)
    assert result.ee_positions_m.shape == (1, 3)
    assert backend.commands[before:] == ["reset", "execute"]


def test_tls_observer_reads_but_cannot_command(tls_host, creds, tmp_path):
    assert_observer_denied(tls_client(tmp_path, tls_host[2], creds, (creds, "observer")), tls_host[1])


def test_tls_without_a_certificate_gets_no_session(tls_host, creds, tmp_path):
    before = list(tls_host[1].commands)
    assert_unreachable(tls_client(tmp_path, tls_host[2], creds, None))
    assert tls_host[1].commands == before


def test_tls_certificate_from_another_ca_gets_no_session(tls_host, creds, other_ca, tmp_path):
    before = list(tls_host[1].commands)
    # an operator certificate of another CA, trusting the right CA
    assert_unreachable(tls_client(tmp_path, tls_host[2], creds, (other_ca, "operator")))
    # and a client that trusts only the other CA does not accept the host
    assert_unreachable(tls_client(tmp_path, tls_host[2], other_ca, (other_ca, "operator")))
    assert tls_host[1].commands == before


def test_tls_plain_tcp_peer_gets_nothing(tls_host, tmp_path):
    before = list(tls_host[1].commands)
    assert_unreachable(pw_client(tmp_path, tls_host[2], None, None))
    assert tls_host[1].commands == before


# user / password ---
def test_password_operator_commands_the_arm(pw_host, creds, tmp_path):
    _, backend, port = pw_host
    before = len(backend.commands)
    with pw_client(tmp_path, port, "operator", password(creds, "operator")) as robot:
        robot.execute(PLAN)
    assert backend.commands[before:] == ["execute"]


def test_password_observer_reads_but_cannot_command(pw_host, creds, tmp_path):
    assert_observer_denied(pw_client(tmp_path, pw_host[2], "observer", password(creds, "observer")), pw_host[1])


@pytest.mark.parametrize(
    "user, secret",
    [("operator", "not-the-password"), ("operator", None), (None, None), ("intruder", "whatever")],
    ids=["wrong-password", "observer-password", "no-credentials", "unknown-user"],
)
def test_password_refused_without_the_right_password(pw_host, creds, tmp_path, user, secret):
    if user == "operator" and secret is None:
        secret = password(creds, "observer")  # another user's password
    before = list(pw_host[1].commands)
    assert_unreachable(pw_client(tmp_path, pw_host[2], user, secret))
    assert pw_host[1].commands == before


# mutual TLS and user / password together ---
@pytest.fixture(scope="module")
def both_host(creds) -> Iterator[tuple[RobotHost, RecordingSim, int]]:
    """A host that asks for both: a certificate from its CA and a password from its dictionary."""
    port = free_port()
    tls = TlsSettings(
        root_ca_certificate=str(creds / "ca.pem"),
        listen_certificate=str(creds / "host.pem"),
        listen_private_key=str(creds / "host-key.pem"),
    )
    auth = UserPasswordSettings(dictionary_file=str(creds / "credentials.txt"))
    host, backend = _host(ZenohSettings(listen=(f"tls/127.0.0.1:{port}",), tls=tls, auth=auth), ACCESS)
    with host:
        yield host, backend, port


def both_client(
    tmp_path: Path, port: int, ca: Path, cert: tuple[Path, str] | None, user: str, secret: str
) -> ZenohRobot:
    """A client with a certificate (``cert``: folder and identity; None: none) and a user / password."""
    robot = tls_client(tmp_path, port, ca, cert)
    path = Path(str(robot.params.robot_config))
    path.write_text(path.read_text() + f'[zenoh.auth]\nuser = "{user}"\npassword = "{secret}"\n')
    return ZenohRobot(robot_config=str(path))


def test_both_operator_with_the_right_certificate_and_password_commands_the_arm(both_host, creds, tmp_path):
    _, backend, port = both_host
    before = len(backend.commands)
    with both_client(tmp_path, port, creds, (creds, "operator"), "operator", password(creds, "operator")) as robot:
        assert robot.config.zenoh.auth is not None and robot.config.zenoh.tls is not None
        robot.reset(seed=0)
        assert robot.execute(PLAN).ee_positions_m.shape == (1, 3)
    assert backend.commands[before:] == ["reset", "execute"]


def test_both_observer_reads_but_cannot_command(both_host, creds, tmp_path):
    robot = both_client(tmp_path, both_host[2], creds, (creds, "observer"), "observer", password(creds, "observer"))
    assert_observer_denied(robot, both_host[1])


@pytest.mark.parametrize(
    "case", ["wrong-password", "other-ca-certificate", "no-certificate", "operator-certificate-observer-password"]
)
def test_both_refused_unless_certificate_and_password_are_right(both_host, creds, other_ca, tmp_path, case):
    _, backend, port = both_host
    right = password(creds, "operator")
    cert, user, secret = {
        "wrong-password": ((creds, "operator"), "operator", "not-the-password"),
        "other-ca-certificate": ((other_ca, "operator"), "operator", right),
        "no-certificate": (None, "operator", right),
        # each half is valid, but no identity has both: the policy matches a peer on both, so it may do nothing
        "operator-certificate-observer-password": ((creds, "operator"), "observer", password(creds, "observer")),
    }[case]
    before = list(backend.commands)
    assert_unreachable(both_client(tmp_path, port, creds, cert, user, secret))
    assert backend.commands == before


# configuration ---
def test_policy_matches_identities_by_the_authentication_in_use(creds):
    tls = TlsSettings(
        root_ca_certificate=str(creds / "ca.pem"),
        listen_certificate=str(creds / "host.pem"),
        listen_private_key=str(creds / "host-key.pem"),
    )
    auth = UserPasswordSettings(dictionary_file=str(creds / "credentials.txt"))
    both = ZenohSettings(listen=("tls/127.0.0.1:7447",), tls=tls, auth=auth)
    acl = access_control("sim", ACCESS, both)
    assert acl["default_permission"] == "deny"
    subjects = {s["id"]: s for s in acl["subjects"]}
    assert subjects["operators"] == {"id": "operators", "cert_common_names": ["operator"], "usernames": ["operator"]}
    policies = {p["id"]: p["rules"] for p in acl["policies"]}
    assert "command" in policies["operators"] and "command" not in policies["observers"]
    # no observers: no subject at all (an empty subject would match every peer)
    alone = access_control("sim", AccessSettings(operators=("operator",)), both)
    assert [s["id"] for s in alone["subjects"]] == ["operators"]


def test_config_refuses_a_policy_without_authentication_and_a_missing_file(tmp_path):
    base = load_host_config(EXAMPLE)
    with pytest.raises(ValueError, match="authenticated identities"):
        HostConfig.model_validate({**base.model_dump(), "access": {"operators": ["operator"]}})
    with pytest.raises(ValueError, match="needs a \\[zenoh.tls\\] table"):
        ZenohSettings(listen=("tls/127.0.0.1:7447",))
    with pytest.raises(ValueError, match="come together"):
        UserPasswordSettings(user="operator")
    missing = ZenohSettings(
        connect=("tcp/127.0.0.1:7447",), auth=UserPasswordSettings(user="operator", password_file="nope.txt")
    )
    from viewil_robot.transport import open_session

    with pytest.raises(ConfigError, match="zenoh.auth.password_file: no such file"):
        open_session(missing)
