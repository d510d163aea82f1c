"""The case study's acceptance checks, as a function of recorded missions.

Each check is named, with its bound; :func:`check_mission` evaluates all of them for
every episode of a :class:`~usv_formation_env.rollout.MissionRecord`. Used by the
``usv-formation check`` command and the tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .rollout import MissionRecord, summarize

__all__ = ["AcceptanceBounds", "check_mission", "expected_station_offset"]


@dataclass(frozen=True, kw_only=True)
class AcceptanceBounds:
    """Bounds of the acceptance checks.

    Attributes:
        max_final_formation_error_m: the formation has re-formed, m.
        offset_tolerance: relative tolerance on the final barycenter offset against
            |w| / (k_p1 lambda_b).
        max_offset_angle_deg: the offset points along w within this angle.
        max_heading_error_deg: final headings face into w within this angle.
        max_final_yaw_rate_rad_s: final mean |r| of every vessel (no spin).
    """

    max_final_formation_error_m: float = 0.5
    offset_tolerance: float = 0.25
    max_offset_angle_deg: float = 10.0
    max_heading_error_deg: float = 10.0
    max_final_yaw_rate_rad_s: float = 0.05


def expected_station_offset(record: MissionRecord) -> float:
    """|w| / (k_p1 lambda_b), m: where station keeping with k_i1 = 0 settles downstream."""
    cfg = record.config
    return float(np.linalg.norm(cfg.current) / (cfg.controller.k_p1 * cfg.guidance.lambda_b))


def check_mission(record: MissionRecord, bounds: AcceptanceBounds | None = None) -> list[dict[str, Any]]:
    """Per-episode summary plus a ``checks`` dict of name -> passed, and ``passed``."""
    bounds = bounds or AcceptanceBounds()
    expected = expected_station_offset(record)
    w = np.asarray(record.config.current, dtype=float)
    results = []
    for b in range(len(record.seeds)):
        s = summarize(record, b)
        offset = np.asarray(s["final_barycenter_offset_m"])
        norm = float(np.linalg.norm(offset))
        if norm > 0.0 and np.linalg.norm(w) > 0.0:
            cos = float(np.dot(offset, w) / (norm * np.linalg.norm(w)))
            angle = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
        else:
            angle = 0.0
        s["expected_offset_m"] = expected
        s["offset_angle_to_w_deg"] = angle
        checks = {
            "no_collisions": s["collisions"] == 0,
            "formation_reformed": s["final_formation_error_m"] < bounds.max_final_formation_error_m,
            "barycenter_offset": abs(norm - expected) <= bounds.offset_tolerance * expected,
            "offset_along_w": angle <= bounds.max_offset_angle_deg,
            "heading_into_w": s["final_heading_error_deg"] <= bounds.max_heading_error_deg,
            "no_spin": s["final_max_yaw_rate_rad_s"] < bounds.max_final_yaw_rate_rad_s,
        }
        s["checks"] = checks
        s["passed"] = all(checks.values())
        results.append(s)
    return results
