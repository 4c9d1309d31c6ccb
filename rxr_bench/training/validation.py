"""Validation during training: the deterministic policy on states no method trains on, and
the checkpoint a run is evaluated with.

Every ``budget.validation_every`` PPO steps (and once before the first update) the trainer
runs the current deterministic policy for one episode from each of the budget's
``validation_states`` validation states (:data:`rxr_bench.evaluation.evalset.VALIDATION`: drawn as
the evaluation set is, from trees grown with seeds of their own) and scores them as the
``returns`` protocol does (mean return and drop rate, with the mean rotation). The run
keeps the weights that scored the highest mean validation return (the earliest on a tie)
and is evaluated with those, so a policy that overfits its own training resets late in
training does not replace a better one. The validation states
are never evaluation states, so the choice never looks at the evaluation set.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rxr_bench.evaluation.evalset import EvalSet
from rxr_bench.protocols import EpisodePlan, run_episodes
from rxr_bench.simulator import Simulator
from rxr_bench.task import Task

ValidationRow = dict[str, float]


@dataclass
class Validator:
    """Scores a deterministic policy (numpy observations -> actions) on ``states``."""

    task: Task
    sim: Simulator
    states: EvalSet

    def __call__(self, policy: Any, steps: int) -> ValidationRow:
        gravity = self.sim.params.gravity  # a gravity curriculum's current value
        try:
            records = run_episodes(policy, self.task, self.sim, self.states, EpisodePlan())
        finally:
            self.sim.set_gravity(gravity)
        return {
            "steps": float(steps),
            "mean_return": float(np.mean(records.returns)),
            "drop_rate": float(np.mean(records.dropped)),
            "mean_rotation_z": float(np.mean(records.rotation_z)),
        }


def better(row: ValidationRow, best: ValidationRow | None) -> bool:
    """Whether ``row`` replaces ``best``: a strictly higher mean validation return."""
    return best is None or row["mean_return"] > best["mean_return"]
