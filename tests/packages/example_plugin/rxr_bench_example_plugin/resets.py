"""The reset source's implementation, imported only when it is used."""

from __future__ import annotations

import numpy as np

from rxr_bench.resets import ResetSource
from rxr_bench.simulator import Simulator


class JitteredFixedInit(ResetSource):
    """The object's initial grasp with every joint's position and setpoint jittered by
    Gaussian noise of ``sigma`` radians (the physics settles the rest)."""

    name = "jittered_fi"

    def __init__(self, sim: Simulator, task: str, seed: int = 0, sigma: float = 0.05) -> None:
        super().__init__(sim, task, seed)
        self.sigma = sigma
        self.grasp = sim.readout(sim.initial_state())

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        states = []
        for _ in range(n):
            noise = rng.normal(0.0, self.sigma, size=self.grasp.q.shape[1])
            states.append(
                self.sim.make_state(
                    self.grasp.q[0] + noise,
                    self.grasp.object_pos[0],
                    self.grasp.object_quat[0],
                    setpoint=self.grasp.setpoint[0] + noise,
                )
            )
        return np.stack(states)
