"""The pretraining interface: a warm start for the actor and critic before PPO.

A pretraining plugin's factory is called as ``factory(context, **options)`` and returns a
:class:`Pretrainer`, whose :meth:`Pretrainer.run` changes ``context.net`` in place and
returns the figures it measured (stored in the run directory).

A scheme may find that nothing it produced beats the networks it was given (IPT's
closed-loop check keeping the untrained actor). It then returns ``{KEPT_NOTHING: True,
...}`` and the harness undoes everything it did (the networks, the training environment's
episodes, random streams and reset source), so PPO trains exactly as the same method
without pre-training: the method's figures are then the figures without it, not the same
training run from random streams the pre-training moved on.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

from rxr_bench.budgets import Budget
from rxr_bench.envs.torch_env import RxrTorchEnv
from rxr_bench.simulator import Simulator
from rxr_bench.task import Task
from rxr_bench.training.ppo import ActorCritic, PPOConfig


@dataclass
class PretrainContext:
    sim: Simulator
    task: Task
    task_name: str
    env: RxrTorchEnv
    net: ActorCritic
    config: PPOConfig
    budget: Budget
    seed: int
    progress: bool = False


KEPT_NOTHING = "kept_nothing"
"""Key of :meth:`Pretrainer.run`'s figures: True when the networks it was given are kept
(the harness then restores the state from before pre-training)."""


class Pretrainer(ABC):
    @abstractmethod
    def run(self, context: PretrainContext) -> dict[str, Any]:
        """Pre-train ``context.net`` in place; return measured figures (with
        ``KEPT_NOTHING: True`` when it keeps the networks it was given)."""
