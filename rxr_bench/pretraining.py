"""The pretraining interface: a warm start for the actor and critic before PPO.

A pretraining plugin's factory is called as ``factory(context, **options)`` and returns a
:class:`Pretrainer`, whose :meth:`Pretrainer.run` changes ``context.net`` in place and
returns the figures it measured (stored in the run directory).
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


class Pretrainer(ABC):
    @abstractmethod
    def run(self, context: PretrainContext) -> dict[str, Any]:
        """Pre-train ``context.net`` in place; return measured figures."""
