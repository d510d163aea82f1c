"""The env's trajectories are bit for bit those of the record ``tests/golden/trajectories.json``.

``scripts/golden_trajectories.py`` wrote the record and holds the cases (every registered
scenario x action mode x backend, two seeded episodes each) and their digests. The digests
are exact, so they hold only on the machine and library versions that wrote them: every
test here skips, naming the difference, where ``machine_fingerprint()`` differs.

By default every case runs to its first checkpoint (20 steps of a 1,500-step mission); the
whole record (~15 min of CPU) is compared with ``python -m pytest tests/test_golden.py --golden-full``.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[1]
RECORD = REPO / "tests" / "golden" / "trajectories.json"


def _load_script() -> Any:
    path = REPO / "scripts" / "golden_trajectories.py"
    spec = importlib.util.spec_from_file_location("golden_trajectories", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


golden = _load_script()
CASES = [pytest.param(s, m, b, id=f"{s}-{m}-{b}") for s, m, b in golden.cases()]
FULL = pytest.mark.skipif("not config.getoption('golden_full')", reason="the full golden comparison runs with --golden-full")


@pytest.fixture(scope="module", name="record")
def _record() -> dict[str, Any]:
    """The stored record, where it was written on this machine (else the test skips)."""
    if not RECORD.is_file():
        pytest.skip(f"no golden record at {RECORD}: write it with `python scripts/golden_trajectories.py --write`")
    record = json.loads(RECORD.read_text())
    here = golden.machine_fingerprint()
    differ = {k: (record["machine"].get(k), here.get(k)) for k in sorted(set(here) | set(record["machine"]))}
    differ = {k: v for k, v in differ.items() if v[0] != v[1]}
    if differ:
        pytest.skip(
            "the golden digests are exact, valid only where they were recorded; this machine differs in "
            + "; ".join(f"{k}: recorded {a!r}, here {b!r}" for k, (a, b) in differ.items())
        )
    return record


def _stored(record: dict[str, Any], key: str) -> dict[str, Any]:
    if key not in record["env"]:
        pytest.skip(
            f"{key} is not in the golden record (a scenario registered since): `python scripts/golden_trajectories.py --add-missing`"
        )
    return record["env"][key]


@pytest.mark.parametrize(("scenario", "mode", "backend"), CASES)
def test_first_steps_match_the_record(record, scenario, mode, backend):
    key = f"{scenario}/{mode}/{backend}"
    stored = _stored(record, key)
    if "first" not in stored:
        pytest.skip(f"{key} was recorded without its first checkpoint: `python scripts/golden_trajectories.py --add-missing`")
    result = golden.run_case(scenario, mode, backend, max_steps=golden.FIRST_CHECKPOINT)
    assert result["first"] == stored["first"], (
        f"{key}: the first {golden.FIRST_CHECKPOINT} steps (observations, rewards, flags or infos) differ from the golden record"
    )


@pytest.mark.slow
@FULL
@pytest.mark.parametrize(("scenario", "mode", "backend"), CASES)
def test_whole_episodes_match_the_record(record, scenario, mode, backend):
    key = f"{scenario}/{mode}/{backend}"
    result = golden.run_case(scenario, mode, backend)
    stored = _stored(record, key)
    diverged = next((k for k, (a, b) in enumerate(zip(result["checkpoints"], stored["checkpoints"])) if a != b), None)
    where = (
        ""
        if diverged is None
        else f" (first differing checkpoint: steps {diverged * golden.CHECKPOINT_EVERY}-{(diverged + 1) * golden.CHECKPOINT_EVERY})"
    )
    assert result["digest"] == stored["digest"], f"{key}: the episodes differ from the golden record{where}"
    assert result["final_metrics"] == stored["final_metrics"]


@pytest.mark.slow
@FULL
@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_run_mission_matches_the_record(record, backend):
    key = f"paper2006/{backend}"
    assert golden.run_mission_case("paper2006", backend) == record["run_mission"][key], (
        f"run_mission {key} differs from the golden record"
    )


def test_a_new_record_refuses_to_replace_episodes_that_changed(tmp_path):
    """``--write`` compares the record it would replace (same machine): a case whose episodes changed is named (its
    digest covers everything the env returned, the final metrics included), a changed checkpoint list alone is not."""
    here = golden.machine_fingerprint()
    case = {"digest": "a" * 64, "first": "a" * 16, "checkpoints": ["a" * 16], "final_metrics": {"return": [-1.0]}}
    record = tmp_path / "trajectories.json"
    record.write_text(json.dumps({"machine": here, "env": {"x/velocity/numba": case}, "run_mission": {"paper2006/numba": 1}}))
    same = {"machine": here, "env": {"x/velocity/numba": dict(case, checkpoints=[])}, "run_mission": {"paper2006/numba": 1}}
    assert golden._changed_cases(record, same) == []
    changed = {**same, "env": {"x/velocity/numba": dict(case, digest="b" * 64)}, "run_mission": {}}
    assert golden._changed_cases(record, changed) == ["x/velocity/numba"]
    elsewhere = {**changed, "machine": {**here, "cpu": "another CPU"}}
    assert golden._changed_cases(record, elsewhere) == [], "another machine's digests are not compared"
