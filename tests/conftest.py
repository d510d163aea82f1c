"""Fixtures shared by every test (the simulation backends) and the ``--golden-full`` option.

A test that takes ``backend`` (or ``backend_config``) runs once per backend: "numpy" (the
core install, numpy + scipy only) and "numba" (the compiled kernels; skipped where numba
is missing). To run a test on some backends only, or to mark one of them slow,
parametrise it indirectly::

    @pytest.mark.parametrize("backend", ["numba", pytest.param("numpy", marks=pytest.mark.slow)], indirect=True)

Under pytest-xdist (``-n``, the README's test command) the controller fills numba's on-disk
cache with the compiled loops while the workers start and collect (:class:`KernelWarmUp`), and
hands out the first test once it is full, so that no worker and no subprocess compiles its own
copy; the workers run the checks marked ``slow`` first, handed out one at a time (see
:func:`pytest_configure` and :func:`pytest_collection_modifyitems`).

Every process of the tests runs one numba and one torch thread (``NUMBA_NUM_THREADS`` and ``OMP_NUM_THREADS`` are 1
unless the environment sets them): the workers share the cores.

With ``--durations=N`` (the README's command gives 20), the summary also lists the N test files
that took longest, their tests' seconds summed (:class:`FileDurations`): where a run's time goes
beyond its slowest single tests.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import time
from typing import Any

import pytest

for _variable in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")
"""One thread per process, in the tests and every process they start (set before numba or torch is imported; a value
in the environment wins). The README's command runs one xdist worker per core: two busy workers whose numba parallel
loops or torch intra-op threads each wanted both cores would make their threads wait for each other. Seen here: the
batched replay of a shipped model on two ``funnel_faults`` seeds (16 observers with degraded sensing, so numba's
parallel loops) took 21 s beside a training against 7 s one seed at a time. The parallel loops still run, on one
chunk; ``tests/test_kernels.py`` runs them on several chunks."""

BACKENDS = ("numpy", "numba")

_KERNEL_WARM_UP = """
import numpy as np
import usv_formation_env as usv
from usv_formation_env.kernels import PARALLEL_MIN_BATCH
for batch in (1, PARALLEL_MIN_BATCH):
    env = usv.batched_env(num_envs=batch, action_mode="residual", max_time=0.2)
    env.reset(seed=0)
    env.step(np.zeros((batch, env.n_vessels, 2), np.float32))
"""
"""One step of a batched env in residual mode, of one episode and of PARALLEL_MIN_BATCH: it runs every compiled loop
(NSB, advance, observation, score) in its serial version (as the PettingZoo env) and then its parallel one, which
calls the serial loop on each chunk of episodes (and so compiles after it)."""


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--golden-full",
        action="store_true",
        help="compare whole episodes with the golden record (tests/test_golden.py; ~15 min of CPU)",
    )
    parser.addoption(
        "--extended",
        action="store_true",
        help="also run the checks marked extended (the numpy backend on every scenario, the many-seed runs, "
        "a second run of each training recipe; docs/architecture.md#tests)",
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


class KernelWarmUp:
    """Fills numba's on-disk cache with the compiled loops, in a process of its own, as the workers start.

    A process that finds the cache empty compiles each of the eight loops it calls (the four serial
    loops, about 50 s of CPU together, and their parallel versions, about 30 s more); two xdist
    workers started on an empty cache (a clean clone) would both compile all of them, and so would
    every training or CLI subprocess a test starts meanwhile. Compiled here first, they are loaded
    from the cache (under a second) by every later process.

    The process starts in the controller's :func:`pytest_configure`; the workers start and collect
    the tests meanwhile (importing torch, Ray and the rest, on the other core), and the controller
    waits for it when the first worker has collected (``pytest_xdist_node_collection_finished``),
    before it hands out any test. One process, not one per kind of loop: the parallel versions
    call the serial loops, which a second process would compile again. A failure is reported,
    not raised: the tests that call the loops then fail with the error.
    """

    def __init__(self, config: pytest.Config) -> None:
        self.config = config
        self.start = time.perf_counter()
        self.run = subprocess.Popen(
            [sys.executable, "-c", _KERNEL_WARM_UP],
            cwd=config.invocation_params.dir,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.report: str | None = None

    def wait(self) -> str:
        """Wait for the process (once); the line that reports it: wall seconds since it started, or the failure."""
        if self.report is None:
            err = self.run.communicate()[1].strip().splitlines()
            self.report = (
                f"numba kernels: compiling them while the workers started failed "
                f"(exit {self.run.returncode}: {err[-1] if err else 'no output'})"
                if self.run.returncode
                else f"numba kernels: compiled (or loaded from the cache) while the workers started and collected, "
                f"{time.perf_counter() - self.start:.0f} s before the first test"
            )
        return self.report

    def pytest_xdist_node_collection_finished(self, node: Any, ids: list[str]) -> None:
        if self.report is None:
            self.wait()
            reporter = self.config.pluginmanager.get_plugin("terminalreporter")
            if reporter is not None:
                reporter.write_line(self.report)

    def pytest_unconfigure(self, config: pytest.Config) -> None:
        self.wait()  # no worker collected (an error): leave no compiling process behind


def pytest_configure(config: pytest.Config) -> None:
    """In the xdist controller: hand tests out one at a time, and compile the numba kernels as the workers start.

    In the process that reports (the controller, or the only process), ``--durations`` also
    registers :class:`FileDurations`.

    The README's command distributes with ``--dist loadgroup``: one test at a time, but the tests
    that share a session- or module-scoped fixture (see :func:`pytest_collection_modifyitems`) as
    one unit, so that one worker computes the fixture once. Under plain ``-n`` (``--dist load``),
    ``--maxschedchunk=1`` unless given: xdist's load scheduling otherwise sends each worker a
    first block of a quarter of its share of the tests, which would hold every slow check that
    :func:`pytest_collection_modifyitems` puts first.
    """
    if hasattr(config, "workerinput"):
        return  # an xdist worker
    if config.getoption("durations", None) is not None:
        config.pluginmanager.register(FileDurations(), "usv-file-durations")
    if config.getoption("dist", "no") == "no":
        return  # no xdist distribution
    if config.getoption("dist") == "load" and config.getoption("maxschedchunk") is None:
        config.option.maxschedchunk = 1
    if not config.getoption("collectonly") and importlib.util.find_spec("numba") is not None:
        config.pluginmanager.register(KernelWarmUp(config), "usv-kernel-warm-up")


class FileDurations:
    """The seconds of each test file (setup, call and teardown of its tests, summed), after ``--durations``' table.

    Registered in the process that reports (the xdist controller, or the only process), so
    that the sums hold every worker's tests. ``--durations=N`` lists the N longest files,
    ``--durations=0`` all of them; the last line is the total over the files (worker-seconds:
    compare it with the wall time times the number of workers to see the idle time).
    """

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.tests: dict[str, set[str]] = {}

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        path = report.nodeid.split("::")[0]
        self.seconds[path] = self.seconds.get(path, 0.0) + report.duration
        self.tests.setdefault(path, set()).add(report.nodeid)

    def pytest_terminal_summary(self, terminalreporter: Any, exitstatus: int, config: pytest.Config) -> None:
        count = config.getoption("durations")
        ranked = sorted(self.seconds, key=self.seconds.__getitem__, reverse=True)
        shown = ranked[:count] if count else ranked
        terminalreporter.write_sep("=", f"durations by test file ({'all' if not count else f'longest {len(shown)}'})")
        for path in shown:
            terminalreporter.write_line(f"{self.seconds[path]:8.1f} s {len(self.tests[path]):5d} tests  {path}")
        total = sum(self.seconds.values())
        tests = sum(len(nodeids) for nodeids in self.tests.values())
        terminalreporter.write_line(
            f"{total:8.1f} s {tests:5d} tests  in {len(ranked)} file{'s' if len(ranked) != 1 else ''} (setup + call + teardown)"
        )


def _shared_fixture_group(item: pytest.Item) -> str | None:
    """The ``xdist_group`` that ``item`` joins, so that a fixture it shares with other tests is computed on one worker.

    The name of a session-scoped fixture of this suite that it requests (one computation, such as
    a trained model, shared by the tests of several files), else its module's path if it requests
    a module-scoped fixture (set up once per module and process), else None. Session-scoped
    fixtures of plugins (``tmp_path_factory``) have an empty ``baseid`` and form no group.
    """
    fixture_info = getattr(item, "_fixtureinfo", None)  # test functions have one, other items (doctests) may not
    if fixture_info is None:
        return None
    fixtures = [defs[-1] for defs in fixture_info.name2fixturedefs.values() if defs]
    shared = sorted(f.argname for f in fixtures if f.scope == "session" and f.baseid)
    if shared:
        return shared[0]
    if any(f.scope == "module" for f in fixtures):
        return item.nodeid.split("::")[0]
    return None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The checks marked ``extended`` skipped unless ``--extended``; in an xdist worker, the checks marked ``slow`` first.

    ``extended`` marks a check that runs a path other checks cover on more backends, scenarios,
    seeds or learners (the numpy backend of every scenario, where numba against numpy is checked
    on its own; the 20-seed acceptance runs, where CI runs a few seeds): CI (the README's command)
    leaves them out to stay well under 15 minutes, ``--extended`` runs the whole matrix.

    Every worker collects and sorts alike, so the controller sees one order; handed out one at a
    time from the front, the long checks start while the many short ones remain to fill the
    other worker, rather than one of them starting last and running alone at the end. The tests
    that request a session- or module-scoped fixture of this suite (a trained model, a finished
    grid) form one ``xdist_group`` per fixture (:func:`_shared_fixture_group`; used by
    ``--dist loadgroup``), so that the fixture is computed once, not on every worker that draws
    one of them.
    """
    if not config.getoption("extended"):
        skip = pytest.mark.skip(reason="an extended check: runs with --extended (docs/architecture.md#tests)")
        for item in items:
            if item.get_closest_marker("extended") is not None:
                item.add_marker(skip)
    if not hasattr(config, "workerinput"):
        return
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
    for item in items:
        group = _shared_fixture_group(item)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
