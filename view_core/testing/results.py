"""What a conformance check returns: one ``CheckResult`` per rule, gathered in a ``CheckReport``.

A checker runs each rule as a small function; the rule passes when the function returns, fails with the reason of a
``Violation`` it raises, and fails with "raised TYPE: message" when the plugin raised anything else. A rule whose
precondition was not met (an explorer that never reported done cannot be checked for its solution) is skipped: it
counts as passed and says why it was not exercised.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from view_core.errors import PluginContractError

__all__ = ["CheckResult", "CheckReport", "Rules", "Violation", "ensure", "expect_raises"]


@dataclass(frozen=True, kw_only=True)
class CheckResult:
    """One rule's outcome. rule: a dotted name ("order.ask_twice"); reason: why it failed or was skipped."""

    rule: str
    passed: bool
    reason: str = ""
    skipped: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {"rule": self.rule, "passed": self.passed, "reason": self.reason, "skipped": self.skipped}


@dataclass(kw_only=True)
class CheckReport:
    """Every rule checked for one plugin. subject: "group:name" or the class's name; group: its plugin family."""

    subject: str
    group: str
    results: list[CheckResult] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when no rule failed (skipped rules count as passed)."""
        return all(r.passed for r in self.results)

    @property
    def failures(self) -> list[CheckResult]:
        return [r for r in self.results if not r.passed]

    @property
    def rules(self) -> list[str]:
        """The names of every rule checked, in order."""
        return [r.rule for r in self.results]

    def result(self, rule: str) -> CheckResult:
        """The outcome of ``rule``; KeyError naming the rules checked when it was not."""
        for r in self.results:
            if r.rule == rule:
                return r
        raise KeyError(f"{self.subject}: no rule {rule!r} was checked; checked: {', '.join(self.rules)}")

    def summary(self) -> str:
        """One line per failed rule after a headline, e.g. for an assertion message."""
        failed = self.failures
        head = f"{self.subject}: {len(self.results) - len(failed)} of {len(self.results)} rules passed"
        return "\n".join([head, *(f"  {r.rule}: {r.reason}" for r in failed)])

    def raise_on_failure(self) -> None:
        """Raise PluginContractError listing every failed rule and its reason; return quietly when all passed."""
        failed = self.failures
        if failed:
            listed = "; ".join(f"{r.rule}: {r.reason}" for r in failed)
            raise PluginContractError(f"{self.subject} breaks {len(failed)} rule(s) of {self.group}: {listed}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "subject": self.subject,
            "group": self.group,
            "ok": self.ok,
            "results": [r.to_dict() for r in self.results],
        }


class Violation(Exception):
    """Raised by a rule's check when the plugin breaks the rule; the message is the reason."""


def ensure(condition: bool, reason: str) -> None:
    """Raise ``Violation(reason)`` unless ``condition`` holds."""
    if not condition:
        raise Violation(reason)


def expect_raises(expected: tuple[type[BaseException], ...], call: Callable[[], object], what: str) -> None:
    """``call()`` must raise one of ``expected``; Violation naming ``what`` and what happened otherwise."""
    names = " or ".join(e.__name__ for e in expected)
    try:
        call()
    except expected:
        return
    except Exception as exc:
        raise Violation(f"{what}: expected {names}, got {type(exc).__name__}: {exc}") from None
    raise Violation(f"{what}: expected {names}, nothing was raised")


def _describe(exc: BaseException) -> str:
    text = str(exc)
    return f"raised {type(exc).__name__}: {text}" if text else f"raised {type(exc).__name__}"


class Rules:
    """Collects the results of one checker run."""

    def __init__(self, subject: str, group: str) -> None:
        self.subject = subject
        self.group = group
        self.results: list[CheckResult] = []

    def check(self, rule: str, body: Callable[[], object], *, reraise: tuple[type[Exception], ...] = ()) -> bool:
        """Run ``body``; record ``rule`` as passed, or failed with the reason. Returns whether it passed.

        Exceptions of the types in ``reraise`` are not recorded: they propagate to the caller, which decides.
        """
        try:
            body()
        except reraise:
            raise
        except Violation as exc:
            self.results.append(CheckResult(rule=rule, passed=False, reason=str(exc)))
            return False
        except Exception as exc:  # the plugin broke in some other way: that fails the rule, not the checker
            self.results.append(CheckResult(rule=rule, passed=False, reason=_describe(exc)))
            return False
        self.results.append(CheckResult(rule=rule, passed=True))
        return True

    def fail(self, rule: str, reason: str) -> None:
        self.results.append(CheckResult(rule=rule, passed=False, reason=reason))

    def skip(self, rule: str, reason: str) -> None:
        self.results.append(CheckResult(rule=rule, passed=True, reason=reason, skipped=True))

    def report(self) -> CheckReport:
        return CheckReport(subject=self.subject, group=self.group, results=list(self.results))
