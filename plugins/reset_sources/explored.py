"""``er``: explored restarts, Tavakoli et al. 2018, "uniform restart" scheme.

Resets are drawn uniformly over the states the policy itself visited during training. The
training loop hands visited (non-terminal) states to :meth:`observe`; a reservoir keeps a
uniform sample of all of them within ``capacity``. Until anything has been visited, episodes
start from the fixed initial grasp.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rxr_bench.resets import ResetSource
from rxr_bench.simulator import Simulator


class ExploredRestarts(ResetSource):
    name = "er"

    def __init__(self, sim: Simulator, task: str, seed: int = 0, capacity: int = 100_000) -> None:
        super().__init__(sim, task, seed)
        self.capacity = capacity
        self.buffer = np.empty((capacity, sim.state_size))
        self.size = 0
        self.seen = 0
        self.rng = np.random.default_rng(seed)

    def observe(self, states: np.ndarray) -> None:
        for state in np.asarray(states):
            if not np.all(np.isfinite(state)):
                continue
            if self.size < self.capacity:
                self.buffer[self.size] = state
                self.size += 1
            else:
                slot = self.rng.integers(0, self.seen + 1)
                if slot < self.capacity:
                    self.buffer[slot] = state
            self.seen += 1

    def state_dict(self) -> dict[str, Any]:
        return {
            "buffer": self.buffer[: self.size].copy(),
            "seen": self.seen,
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        stored = np.asarray(state["buffer"], dtype=float)
        if (
            stored.ndim != 2
            or stored.shape[1] != self.sim.state_size
            or len(stored) > self.capacity
        ):
            raise ValueError(
                f"er: a saved buffer of shape {stored.shape} does not fit "
                f"({self.capacity}, {self.sim.state_size})"
            )
        self.size = len(stored)
        self.buffer[: self.size] = stored
        self.seen = int(state["seen"])
        self.rng.bit_generator.state = state["rng"]

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.size == 0:
            return np.repeat(self.sim.initial_state()[None], n, axis=0)
        return self.buffer[rng.integers(0, self.size, size=n)].copy()

    def states(self) -> np.ndarray:
        return self.buffer[: self.size].copy() if self.size else self.sim.initial_state()[None]
