"""``revolutions``: the paper's real-hand protocol (sec. 6.2), run in simulation.

The policy runs ``trials`` consecutive times (paper: ten); each trial counts the whole object
revolutions about +z completed before a drop (five revolutions = 1,800 degrees), and the
protocol reports their median and the mean rotation speed over the trials (the rotation
before the drops divided by the time held, all trials together). A real trial lasts until the
object falls; here a trial ends at a drop or after ``trial_seconds``. Every trial starts
from the start grasp, as on the real hand, with its own seeded placement error (up to 2 mm
and 3°,
:func:`rxr_bench.grasp.placed`): trial ``i`` is the same in ``evaluate``, in a run's own
evaluation and on the ``sim`` target.

Only rotation turned in the hand counts: a step's turn counts when it ends with at least two
fingertips on the object (``HELD_TIPS``), so an object flung out of the fingers and spinning
before it has fallen the drop margin adds nothing (measured before this rule: a policy
flung the cube and was credited 4 revolutions at 7.6 rad/s in 3.6 s).

Version 3 (this): the mean speed is all the trials' rotation over all their time held
(:func:`rxr_bench.hardware.revolution_summary`), so a trial weighs as long as it held.
Version 2 averaged the trials' own speeds, and a trial that flicked the cube 0.95 rad in
0.3 s before it dropped counted 3.2 rad/s: the medium budget's cube run read 0.851 rad/s from
four such flicks while it turned 0.033 rad/s over the time it held. The episodes and what
they record are version 2's, so ``rxr-bench rescore`` brings stored version 2 results to
version 3 without running anything.

Version 2: trials from the placed start grasp, rotation counted while held. Version 1
started them from the first ten evaluation-set states, half of which fell by themselves, so
every table read 0 revolutions whatever a policy did.
"""

from __future__ import annotations

import numpy as np

from rxr_bench.hardware import revolution_summary
from rxr_bench.protocols import EpisodePlan, EpisodeRecords, Protocol
from rxr_bench.task import Task


class Revolutions(Protocol):
    name = "revolutions"
    version = "3"
    rescores = ("2",)
    metrics = ("median_revolutions", "mean_speed", "mean_rotation_z")
    leaderboard = ("median_revolutions", "mean_speed")

    def __init__(self, trials: int = 10, trial_seconds: float = 60.0) -> None:
        if trials < 1 or trial_seconds <= 0:
            raise ValueError("revolutions needs trials >= 1 and trial_seconds > 0")
        self.trials = trials
        self.trial_seconds = trial_seconds

    def plan(self, task: Task, control_dt: float) -> EpisodePlan:
        steps = max(1, round(self.trial_seconds / control_dt))
        return EpisodePlan(starts=self.trials, horizon=steps, from_grasp=True)

    def score(self, records: EpisodeRecords) -> dict[str, float]:
        return _summary(records.held_rotation_z, records.held_steps, records.control_dt)

    def score_stored(self, per_episode: dict[str, list], control_dt: float) -> dict[str, float]:
        return _summary(
            np.asarray(per_episode["held_rotation_z"], dtype=float),
            np.asarray(per_episode["held_steps"], dtype=float),
            control_dt,
        )


def _summary(held_rotation: np.ndarray, held_steps: np.ndarray, dt: float) -> dict[str, float]:
    seconds = np.maximum(held_steps, 1) * dt
    return revolution_summary(held_rotation, seconds)
