"""The reset source's implementation, imported only when it is used."""

from __future__ import annotations

import random
from collections.abc import Sequence


class JitteredFixedInit:
    """Returns the fixed initial joint positions plus Gaussian noise of ``sigma`` radians."""

    def __init__(self, initial_joints: Sequence[float], sigma: float = 0.05, seed: int = 0):
        self.initial_joints = list(initial_joints)
        self.sigma = sigma
        self.rng = random.Random(seed)

    def sample(self) -> list[float]:
        return [q + self.rng.gauss(0.0, self.sigma) for q in self.initial_joints]
