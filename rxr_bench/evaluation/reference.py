"""Reference policies that learn nothing, evaluated beside every method.

A benchmark's table tells methods apart only when a reader can see what learning nothing
scores on the same start states: ``hold`` keeps the setpoints (zero actions: the grasp the
start state holds, which every handed-out start state keeps for a whole episode), ``random``
draws actions uniformly from the action space. A method registers one with
``MethodSpec(reference_policy=...)``; such a run trains nothing and is evaluated by the same
protocols on the same evaluation set as any other.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rxr_bench.errors import UsageError

Policy = Callable[[np.ndarray], np.ndarray]
REFERENCE_POLICIES = ("hold", "random")
RANDOM_SEED_OFFSET = 7_919
"""The random policy of a run with seed ``s`` draws from ``default_rng([RANDOM_SEED_OFFSET,
s])``, afresh for each evaluation, so every evaluation of that run sees the same actions."""


def reference_policy(name: str, n_joints: int, seed: int = 0) -> Policy:
    """The reference policy ``name``: observations (..., obs) -> actions (..., n_joints)."""
    if name == "hold":

        def hold(observations: np.ndarray) -> np.ndarray:
            return np.zeros((*np.shape(observations)[:-1], n_joints))

        return hold
    if name == "random":
        rng = np.random.default_rng([RANDOM_SEED_OFFSET, seed])

        def random(observations: np.ndarray) -> np.ndarray:
            return rng.uniform(-1.0, 1.0, size=(*np.shape(observations)[:-1], n_joints))

        return random
    raise UsageError(f"unknown reference policy {name!r}; valid: {', '.join(REFERENCE_POLICIES)}")
