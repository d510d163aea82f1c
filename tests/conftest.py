"""Fixtures shared by every test (the simulation backends) and the ``--golden-full`` option.

A test that takes ``backend`` (or ``backend_config``) runs once per backend: "numpy" (the
core install, numpy + scipy only) and "numba" (the compiled kernels; skipped where numba
is missing). To run a test on some backends only, or to mark one of them slow,
parametrise it indirectly::

    @pytest.mark.parametrize("backend", ["numba", pytest.param("numpy", marks=pytest.mark.slow)], indirect=True)
"""

from __future__ import annotations

import importlib.util
from typing import Any

import pytest

BACKENDS = ("numpy", "numba")


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--golden-full",
        action="store_true",
        help="compare whole episodes with the golden record (tests/test_golden.py; ~15 min of CPU)",
    )


@pytest.fixture(name="backend", params=BACKENDS)
def _backend_fixture(request: pytest.FixtureRequest) -> str:
    """The ``SimulationConfig.backend`` under test: "numpy" or "numba"."""
    if request.param not in BACKENDS:
        raise ValueError(f"backend={request.param!r} is not a test backend: use one of {BACKENDS}")
    if request.param == "numba" and importlib.util.find_spec("numba") is None:
        pytest.skip("numba is not installed (the core-only install runs the numpy backend)")
    return request.param


@pytest.fixture(name="backend_config")
def _backend_config_fixture(backend: str) -> dict[str, Any]:
    """The nested override that selects ``backend``, for ``make_config(config=...)`` and the env constructors."""
    return {"simulation": {"backend": backend}}
