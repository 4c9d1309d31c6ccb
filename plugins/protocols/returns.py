"""``returns``: mean episode return over the evaluation set (every task)."""

from __future__ import annotations

import numpy as np

from rxr_bench.protocols import EpisodePlan, EpisodeRecords, Protocol
from rxr_bench.task import Task


class Returns(Protocol):
    name = "returns"
    version = "1"
    metrics = ("mean_return", "drop_rate", "mean_episode_length")
    leaderboard = ("mean_return",)

    def plan(self, task: Task, control_dt: float) -> EpisodePlan:
        return EpisodePlan()

    def score(self, records: EpisodeRecords) -> dict[str, float]:
        return {
            "mean_return": float(np.mean(records.returns)),
            "drop_rate": float(np.mean(records.dropped)),
            "mean_episode_length": float(np.mean(records.length)),
        }
