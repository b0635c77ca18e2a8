"""What a run records about where it ran: package versions and the machine (for reports and reproducibility).

Versions come from installed distribution metadata, so recording them imports none of the heavy packages.
"""

from __future__ import annotations

import importlib.metadata as md
import os
import platform
import socket
import sys
from typing import Any

__all__ = ["versions", "machine", "run_metadata"]

PACKAGES = (
    "viewil",
    "numpy",
    "scipy",
    "pydantic",
    "ray",
    "pybullet",
    "torch",
    "bayesian-optimization",
    "scikit-learn",
    "matplotlib",
)


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _memory_gib() -> float | None:
    try:
        pages, size = os.sysconf("SC_PHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None
    return round(pages * size / 2**30, 1)


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict[str, Any]:
    return {
        "host": socket.gethostname(),
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "cpus": os.cpu_count(),
        "memory_gib": _memory_gib(),
    }


def run_metadata(**extra: Any) -> dict[str, Any]:
    """Versions, machine and the command line, plus whatever the caller adds (backend, workers, ...)."""
    return {"versions": versions(), "machine": machine(), "argv": list(sys.argv), **extra}
