"""``success_rate``: share of evaluation episodes that reach the goal (goal tasks)."""

from __future__ import annotations

import numpy as np

from rxr_bench.protocols import EpisodePlan, EpisodeRecords, Protocol
from rxr_bench.task import Task


class SuccessRate(Protocol):
    name = "success_rate"
    version = "1"
    metrics = ("success_rate",)
    leaderboard = ("success_rate",)

    def plan(self, task: Task, control_dt: float) -> EpisodePlan:
        return EpisodePlan()

    def score(self, records: EpisodeRecords) -> dict[str, float]:
        return {"success_rate": float(np.mean(records.success))}
