import importlib.util
import os
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest

# torch's default thread pool is ~25x slower on this shared 2-core machine; every test runs single-threaded
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")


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
