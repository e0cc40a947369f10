"""Shared helpers of the test suite."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load_script(relative: str) -> ModuleType:
    """A script of the project that is not part of the package (``examples/…``, ``tools/…``), imported as a
    module from its file, so that a test exercises exactly what the script runs."""
    path = ROOT / relative
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: The smallest training env the learning tests use: 3 single integrators on a ring, 12 control steps.
TINY = dict(n_followers=3, order=1, dt=0.1, t_f=1.0, horizon=1.2, integrator="exact", initial_range=(-2.0, 2.0))


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray of one CPU for the module's tests: started if none runs, and then shut down."""
    ray = pytest.importorskip("ray")
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    yield
    if started:
        ray.shutdown()
