import atexit
import importlib.util
import logging
import os
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest

# torch's default thread pool is ~25x slower on this shared 2-core machine; every test runs single-threaded
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

#: the session's exit status once pytest has finished, read by ``_exit_before_native_teardown``
_exit_status: list[int] = []


@pytest.hookimpl(trylast=True)
def pytest_sessionfinish(session: pytest.Session) -> None:
    _exit_status.append(int(session.exitstatus))


def _exit_before_native_teardown() -> None:
    """End the test process after the other exit handlers, before the interpreter's teardown.

    One fresh-clone run in four on 2026-12-25 printed "1313 passed" and then died of SIGSEGV while the interpreter
    was tearing down (no faulthandler output: it came after pytest's own teardown), so CI failed on passing tests. It
    did not recur under gdb. The process holds the native libraries the suite loads (ray's gRPC threads, zenoh's
    runtime, pybullet, torch), and one of them crashed while being finalized. Registered at conftest import, this
    handler runs after every exit handler registered later (ray's shutdown among them). It then leaves with pytest's
    own status. A usage error (no session) keeps the normal teardown.
    """
    if not _exit_status:
        return
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_exit_status[-1])


atexit.register(_exit_before_native_teardown)


@pytest.fixture(scope="session")
def load_benchmark() -> Callable[[str], ModuleType]:
    """Import a script of ``benchmarks/`` by its stem (they are scripts run by path, not a package)."""
    folder = Path(__file__).resolve().parents[1] / "benchmarks"

    def load(stem: str) -> ModuleType:
        spec = importlib.util.spec_from_file_location(stem, folder / f"{stem}.py")
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load
