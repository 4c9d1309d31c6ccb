"""``fi`` (one fixed initial grasp) and ``gc`` (the same with a gravity curriculum)."""

from __future__ import annotations

import numpy as np

from rxr_bench.resets import ResetSource
from rxr_bench.simulator import STANDARD_GRAVITY, Simulator


class FixedInit(ResetSource):
    """Every episode starts from the object's documented initial grasp."""

    name = "fi"

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return np.repeat(self.sim.initial_state()[None], n, axis=0)

    def states(self) -> np.ndarray:
        return self.sim.initial_state()[None].copy()


class GravityCurriculum(FixedInit):
    """Fixed init, with gravity annealed linearly from 0 to -9.81 m/s² over ``anneal_steps``
    environment steps (paper: 50M; budgets scale it)."""

    name = "gc"

    def __init__(
        self, sim: Simulator, task: str, seed: int = 0, anneal_steps: int = 50_000_000
    ) -> None:
        super().__init__(sim, task, seed)
        if anneal_steps <= 0:
            raise ValueError(f"anneal_steps must be positive, got {anneal_steps}")
        self.anneal_steps = anneal_steps

    def gravity(self, env_steps: int) -> float:
        return STANDARD_GRAVITY * min(1.0, max(0, env_steps) / self.anneal_steps)
