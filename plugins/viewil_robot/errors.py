"""The robot host's and client's exceptions.

Each subclasses ``view_core.errors.ViewilError`` (so ``viewil``'s command line prints it as one line) and the built-in
a caller would catch: a message that fails validation is a ``ValueError`` naming its ``field``, a host that does not
answer is a ``TimeoutError`` / ``ConnectionError``, a busy robot a ``RuntimeError``.
"""

from __future__ import annotations

from view_core.errors import ViewilError

__all__ = [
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


class WireError(ViewilError, ValueError):
    """A message could not be decoded or does not match its schema; ``field`` is the offending one ("(message)"
    when the bytes are not a message at all).
    """

    def __init__(self, message: str, *, field: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.reason = message


class LimitError(ViewilError, ValueError):
    """A command is well formed but breaks the host's limits (workspace, forbidden zone, speed, plan size)."""

    def __init__(self, message: str, *, field: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.reason = message


class RemoteRobotError(ViewilError, RuntimeError):
    """The host answered a command with an error; ``code`` says which kind, ``field`` what it is about."""

    def __init__(self, message: str, *, code: str, field: str | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.field = field


class RequestRefusedError(RemoteRobotError, ValueError):
    """The host refused a command as malformed (code "invalid") or outside its limits ("limit"); nothing moved."""


class RobotBusyError(RemoteRobotError):
    """The host refused a command because another one is running (one command at a time)."""


class MotionAbortedError(RemoteRobotError):
    """The host stopped a motion before it finished (its client vanished, it ran past its time, a stop)."""


class RobotHostUnreachableError(ViewilError, ConnectionError, TimeoutError):
    """No robot host answered under the configured name and endpoints within the connect timeout."""


class RobotHostLostError(ViewilError, ConnectionError):
    """The robot host went away (its liveliness token vanished) while a command was waiting for it."""


class RobotRequestTimeoutError(ViewilError, TimeoutError):
    """A command got no answer within its timeout."""


class RequestDeniedError(ViewilError, PermissionError):
    """The host is up but this client's identity may not send the command (its access control hides the command
    from it: an observer, or an identity the policy does not list); nothing moved.
    """


class RobotFaultError(MotionAbortedError):
    """The arm is in (or went into) a protective or emergency stop (code "fault"); a person must clear it."""


class RunLogError(ViewilError, ValueError):
    """A run's rollout log cannot be used: it exists without ``resume``, is not one, or the resumed run asks for
    other plans than the ones it holds (other settings or seed than the run it continues).
    """


class RunLockedError(RunLogError):
    """Another learner holds the run directory's lock (``lock_path``), held by ``holder`` (pid and host, as it
    wrote them); one learner per run directory.
    """

    def __init__(self, message: str, *, lock_path: str, holder: dict[str, object]) -> None:
        super().__init__(message)
        self.lock_path = lock_path
        self.holder = holder


class CameraError(ViewilError, ConnectionError):
    """The host's camera cannot be opened (no device, a playback file that is missing or unreadable, streams the
    device does not offer) or stopped delivering frames; ``field`` is the ``[camera]`` setting involved.
    """

    def __init__(self, message: str, *, field: str = "camera") -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.reason = message
